"""What an episode records besides result.json. The path and the video are recorded by
Gymnasium wrappers around JackalNavEnv, outside the loop (as Gymnasium's RecordVideo is):

    env = RecordVideo(RecordTrajectory(env), method, ctrl, "episode.mp4", fps)   # run/episode.py
    env.trajectory                      # every physics step: t, x, y, yaw, v, w commanded, v, w achieved

trajectory.png (`write_trajectory_png`): the method's BEV map beside the ground truth, with the
path, the waypoints, where labels were asked and where it failed. episode.mp4: camera |
prediction | map around the robot. novelty.npz (`write_novelty_record`): every frame the HiL
learner looked at, with its class token, as its predictor recorded them (`chungus-bullet inspect
novelty` replays the novelty trigger over it).
"""
from __future__ import annotations

import math
import os
from pathlib import Path
from typing import NamedTuple

import gymnasium as gym
import numpy as np


class NoveltyRow(NamedTuple):
    """What novelty.npz keeps of one frame the learner looked at (not the prediction's images)."""
    tick: int                    # the frame's id (a slip ask's frame is an older one)
    t: float                     # episode driving time [s] when the learner looked at it
    pose: tuple                  # ... and the robot's (x, y, yaw)
    d_new: float
    tau: float                   # inf: fewer than two images
    asked: bool
    reason: str                  # "" when not asked; "novel" or another trigger's name
    known: bool                  # labelled already (a resumed run sees its session's frames again)
    token: np.ndarray | None     # the class token the novelty check used

    @classmethod
    def of(cls, tick: int, at, res, known: bool) -> NoveltyRow:
        token = None if res.prediction is None else np.asarray(res.prediction.class_token, np.float32).copy()
        return cls(tick, at[0], tuple(at[1:]), float(res.distance), float(res.threshold), bool(res.asked),
                   (res.reason or "") if res.asked else "", bool(known), token)


def write_novelty_record(path: Path, rows: list[NoveltyRow], alpha: float, prior=None, second_gap: int = 1) -> Path:
    """novelty.npz (record_novelty): the NoveltyRow fields as arrays, one row per frame the HiL
    learner looked at, in order; alpha and second_gap (HilConfig); prior: the tokens the index held
    before the first frame (a resumed session's images). `perception.novelty.replay` re-runs the trigger over it
    (`chungus-bullet inspect novelty`)."""
    n = len(rows)
    dim = next((len(r.token) for r in rows if r.token is not None), 0)
    tokens = np.zeros((n, dim), np.float32)
    for i, r in enumerate(rows):
        if r.token is not None:
            tokens[i] = r.token
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez_compressed(tmp, tick=np.array([r.tick for r in rows], np.int64),
                        t=np.array([r.t for r in rows], np.float64),
                        pose=np.array([r.pose for r in rows], np.float64).reshape(n, 3),
                        d_new=np.array([r.d_new for r in rows], np.float64),
                        tau=np.array([r.tau for r in rows], np.float64),
                        asked=np.array([r.asked for r in rows], bool),
                        known=np.array([r.known for r in rows], bool),
                        reason=np.array([r.reason for r in rows], dtype="U12"),
                        token=tokens, alpha=np.float64(alpha), second_gap=np.int64(second_gap),
                        prior=np.zeros((0, dim), np.float32) if prior is None else np.asarray(prior, np.float32))
    os.replace(tmp, path)
    return path


# ----------------------------------------------------------------------------- pictures

def colour_map(trav: np.ndarray, known: np.ndarray | None) -> np.ndarray:
    """Traversability (H, W) -> BGR image, red 0 -> yellow -> green 1, unknown darkened; y up."""
    t = np.clip(trav, 0, 1)
    b = np.zeros_like(t)
    g = np.clip(2 * t, 0, 1)
    r = np.clip(2 * (1 - t), 0, 1)
    img = (np.stack([b, g, r], -1) * 255).astype(np.uint8)
    if known is not None:
        img[~known] = (img[~known] * 0.35 + 40).astype(np.uint8)
    return img[::-1].copy()


def write_trajectory_png(path: Path, method, spec, task, result) -> Path:
    import cv2

    trav, origin, res = method.bev()
    known = method.known()
    H, W = trav.shape
    scale = max(1, int(math.ceil(900 / max(H, W))))
    panels = []
    gt = ground_truth_on(spec, origin, res, (H, W))
    for m, k in ((trav, known), gt or (None, None)):
        if m is None:
            continue
        panels.append(cv2.resize(colour_map(m, k), (W * scale, H * scale), interpolation=cv2.INTER_NEAREST))

    def px(x, y):
        return (int(round((x - origin[0]) / res * scale)), int(round((H - (y - origin[1]) / res) * scale)))

    for i, img in enumerate(panels):
        _draw_run(img, px, task, result, res, scale, "method map" if i == 0 else "ground truth")
    img = np.concatenate(panels, axis=1) if len(panels) > 1 else panels[0]
    cv2.imwrite(str(path), img)
    return path


def ground_truth_on(spec, origin, res: float, shape):
    """(traversability, inside-the-world mask) of the ground truth (terrain; solid objects = 0)
    sampled on a map grid."""
    from ..sim.planner import plan_grid

    g = plan_grid(spec, resolution=res)
    gt = np.where(g.solid, 0.0, g.traversability).astype(np.float32)
    H, W = shape
    xs = origin[0] + (np.arange(W) + 0.5) * res
    ys = origin[1] + (np.arange(H) + 0.5) * res
    j = np.floor((xs - g.xmin) / g.resolution).astype(int)
    i = np.floor((ys - g.ymin) / g.resolution).astype(int)
    inside = (i[:, None] >= 0) & (i[:, None] < gt.shape[0]) & (j[None, :] >= 0) & (j[None, :] < gt.shape[1])
    out = gt[np.clip(i, 0, gt.shape[0] - 1)[:, None], np.clip(j, 0, gt.shape[1] - 1)[None, :]]
    return np.where(inside, out, 0.5).astype(np.float32), inside


def _draw_run(img, px, task, result, res: float, scale: int, title: str) -> None:
    import cv2

    pts = np.array([px(r[1], r[2]) for r in result.trajectory], np.int32)
    if len(pts) > 1:
        cv2.polylines(img, [pts.reshape(-1, 1, 2)], False, (255, 120, 0), 2, cv2.LINE_AA)
    sx, sy = task.start[:2]
    cv2.circle(img, px(sx, sy), 6, (255, 255, 255), 2, cv2.LINE_AA)
    for i, (wx, wy) in enumerate(task.waypoints):
        col = (255, 0, 255)
        cv2.circle(img, px(wx, wy), max(3, int(task.reach_tolerance / res * scale)), col, 2, cv2.LINE_AA)
        cv2.putText(img, str(i + 1), px(wx + 0.6, wy + 0.6), cv2.FONT_HERSHEY_SIMPLEX, 0.6, col, 2, cv2.LINE_AA)
    for ev in result.label_events:
        cv2.drawMarker(img, px(ev["x"], ev["y"]), (0, 255, 255), cv2.MARKER_DIAMOND, 12, 2)
    if result.failure_pose is not None and not result.success:
        cv2.drawMarker(img, px(*result.failure_pose[:2]), (0, 0, 255), cv2.MARKER_TILTED_CROSS, 22, 3)
    text = f"{title}: {result.world}/{result.task} {result.method} seed {result.seed}: {result.outcome}"
    if result.images_annotated:
        text += f", {result.images_annotated} images"
    if result.failure_reason:
        text += f" ({result.failure_reason})"
    cv2.rectangle(img, (0, 0), (img.shape[1], 34), (30, 30, 30), -1)
    cv2.putText(img, text, (10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1, cv2.LINE_AA)


class RecordTrajectory(gym.Wrapper):
    """`trajectory`: a row per physics step since the reset (the braking steps included), from the
    env's info["physics"]; `brake()` passes through."""

    def __init__(self, env):
        super().__init__(env)
        self.trajectory: list[list[float]] = []

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.trajectory = list(info["physics"])
        return obs, info

    def step(self, action):
        out = self.env.step(action)
        self.trajectory.extend(out[-1]["physics"])
        return out

    def brake(self):
        obs, info = self.env.brake()
        self.trajectory.extend(info["physics"])
        return obs, info


class RecordVideo(gym.Wrapper):
    """episode.mp4: camera | prediction | map around the robot, 240 px high, mp4v, one video frame
    per camera frame, drawn before the step that drives on from it."""

    def __init__(self, env, method, ctrl, path: Path, fps: float):
        super().__init__(env)
        self.method, self.ctrl, self.path, self.fps = method, ctrl, Path(path), fps
        self.writer = None

    def step(self, action):
        base = self.env.unwrapped
        if base.sensors.camera is not None and self.method.prediction is not None:
            self.add(base.sensors.camera, base.state, base.follower.current)
        return self.env.step(action)

    def brake(self):
        return self.env.brake()

    def add(self, frame, state, goal) -> None:
        import cv2

        method = self.method
        rgb = np.asarray(frame.rgb)
        h, w = rgb.shape[:2]
        cam = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
        pred_img = cv2.resize(colour_map(np.asarray(method.prediction), None)[::-1], (w, h))
        trav, origin, res = method.bev()
        half = int(6.0 / res)
        ci = int((state.pose[1] - origin[1]) / res)
        cj = int((state.pose[0] - origin[0]) / res)
        pad = np.pad(colour_map(trav, method.known())[::-1], ((half, half), (half, half), (0, 0)))
        crop = pad[ci : ci + 2 * half, cj : cj + 2 * half][::-1]
        crop = cv2.resize(np.ascontiguousarray(crop), (h, h), interpolation=cv2.INTER_NEAREST)
        s = h / (2 * half)

        def px(x, y):
            return (int((x - state.pose[0]) / res * s + h / 2), int(h / 2 - (y - state.pose[1]) / res * s))

        best = self.ctrl.info.best_states
        if best is not None:
            pts = np.array([px(x, y) for x, y, _ in best], np.int32)
            cv2.polylines(crop, [pts.reshape(-1, 1, 2)], False, (255, 200, 0), 1, cv2.LINE_AA)
        cv2.circle(crop, (h // 2, h // 2), max(2, int(0.3 / res * s)), (255, 255, 255), 1)
        end = px(state.pose[0] + 0.6 * math.cos(state.pose[2]), state.pose[1] + 0.6 * math.sin(state.pose[2]))
        cv2.line(crop, (h // 2, h // 2), end, (255, 255, 255), 2)
        cv2.drawMarker(crop, px(*goal), (255, 0, 255), cv2.MARKER_CROSS, 10, 2)
        img = np.concatenate([cam, pred_img, crop], axis=1)
        if self.writer is None:
            self.writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*"mp4v"), self.fps,
                                          (img.shape[1], img.shape[0]))
        self.writer.write(img)

    def close(self) -> None:
        if self.writer is not None:
            self.writer.release()
            self.writer = None
        super().close()
