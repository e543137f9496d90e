"""WVN's graphs: mission nodes (images) every 0.2 m, supervision nodes (footprints) every 0.1 m,
and the footprint reprojection that labels the images (docs/ARCHITECTURE.md, "WVN"; WVN fact
sheet sec. 3).

    g = WvnGraph(WvnConfig(), image_size=(240, 424))
    g.move(t, pose)                                   # every tick: the odometer
    if g.wants_mission(pose): g.add_mission(t, pose, T_world_cam, K, seg, feats)
    g.add_supervision(t, pose, label)                 # footprint -> the images of the last 3 m

A footprint is the quad between the previous and the new supervision node's side points (robot
width apart, on the ground), each edge densified to 10 points. It is projected (pinhole, no
occlusion test: WVN has none) into every unfrozen mission node within `window` metres of path;
points behind the camera are dropped, the rest filled as a convex polygon on the label grid and
min-merged into the node's mask with the label as value. A segment's label is the mean of its
labelled mask pixels; any overlap labels it (WVN: no coverage threshold).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import cv2
import numpy as np
import torch

from .config import WvnConfig

EDGE_POINTS = 10
_SHIFT = 4                      # fillConvexPoly's sub-pixel bits


@dataclass
class MissionNode:
    t: float
    pose: np.ndarray            # (x, y, yaw)
    s: float                    # odometer [m] when it was taken
    T_world_cam: np.ndarray     # (4, 4)
    K: np.ndarray               # (3, 3) intrinsics on the label grid
    seg: np.ndarray             # (h, w) int64 segment per label-grid pixel
    feats: torch.Tensor         # (S, D) mean feature per segment
    mask: np.ndarray | None = None   # (h, w) float32 label per pixel, NaN unlabelled; None once frozen
    labels: np.ndarray = field(default=None)     # (S,) float32 mean label per segment, 0 unlabelled
    demo: bool = False          # taken during the WVN (5 min) demonstration

    def __post_init__(self):
        if self.mask is None:
            self.mask = np.full(self.seg.shape, np.nan, np.float32)
        if self.labels is None:
            self.labels = np.zeros(self.feats.shape[0], np.float32)

    @property
    def valid(self) -> bool:
        return bool((self.labels > 0).any())

    def relabel(self) -> None:
        m = self.mask
        ok = np.isfinite(m)
        n = self.feats.shape[0]
        cnt = np.bincount(self.seg[ok], minlength=n)
        tot = np.bincount(self.seg[ok], weights=m[ok], minlength=n)
        self.labels = np.where(cnt > 0, tot / np.maximum(cnt, 1), 0.0).astype(np.float32)


def scale_intrinsics(K: np.ndarray, image_size: tuple[int, int], grid: tuple[int, int]) -> np.ndarray:
    """K of an image of `image_size` (H, W) for the same view resized to `grid` (h, w)."""
    (H, W), (h, w) = image_size, grid
    sx, sy = w / W, h / H
    K = np.asarray(K, float)
    return np.array([[K[0, 0] * sx, 0.0, (K[0, 2] + 0.5) * sx - 0.5],
                     [0.0, K[1, 1] * sy, (K[1, 2] + 0.5) * sy - 0.5],
                     [0.0, 0.0, 1.0]])


def footprint_polygon(p0, p1, width: float, z: float = 0.0) -> np.ndarray:
    """(4 * EDGE_POINTS, 3) world points around the quad joining the side points of poses p0 and
    p1 (x, y, yaw), each edge densified."""
    def sides(p):
        x, y, yaw = (float(v) for v in p[:3])
        nx, ny = -math.sin(yaw) * width / 2, math.cos(yaw) * width / 2
        return np.array([x + nx, y + ny]), np.array([x - nx, y - ny])

    l0, r0 = sides(p0)
    l1, r1 = sides(p1)
    corners = [l0, l1, r1, r0]
    s = np.linspace(0.0, 1.0, EDGE_POINTS, endpoint=False)[:, None]
    pts = np.concatenate([a + s * (b - a) for a, b in zip(corners, corners[1:] + corners[:1])])
    return np.concatenate([pts, np.full((len(pts), 1), float(z))], 1)


def project_polygon(points: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """(h, w) bool: the convex fill of the world points' projections in front of the camera."""
    T = np.asarray(T_world_cam, float)
    pc = (points - T[:3, 3]) @ T[:3, :3]            # R^T (p - t)
    front = pc[:, 2] > 1e-3
    out = np.zeros(shape, np.uint8)
    if front.sum() < 3:
        return out.astype(bool)
    pc = pc[front]
    u = K[0, 0] * pc[:, 0] / pc[:, 2] + K[0, 2]
    v = K[1, 1] * pc[:, 1] / pc[:, 2] + K[1, 2]
    h, w = shape
    uv = np.stack([np.clip(u, -4 * w, 5 * w), np.clip(v, -4 * h, 5 * h)], 1)
    if uv[:, 0].max() < -0.5 or uv[:, 0].min() > w - 0.5 or uv[:, 1].max() < -0.5 or uv[:, 1].min() > h - 0.5:
        return out.astype(bool)
    hull = cv2.convexHull((uv * (1 << _SHIFT)).round().astype(np.int32).reshape(-1, 1, 2))
    cv2.fillConvexPoly(out, hull, 1, cv2.LINE_8, _SHIFT)
    return out.astype(bool)


class WvnGraph:
    def __init__(self, config: WvnConfig = WvnConfig(), image_size: tuple[int, int] = (240, 424)):
        self.config = config
        self.image_size = tuple(image_size)
        self.nodes: list[MissionNode] = []
        self.s = 0.0                        # odometer [m] of this chain
        self._last_xy = None
        self._last_sup = None               # (pose, label) of the last supervision node
        self._last_mission = None           # pose of the last mission node
        self.supervision_nodes = 0
        self.projections = 0                # footprint x image projections that hit the image
        self._valid: list[MissionNode] = [] # nodes with a labelled segment (labels only ever appear)
        self._live: deque[MissionNode] = deque()   # nodes that still have a mask, oldest first

    # ------------------------------------------------------------------ bookkeeping
    def move(self, t: float, pose) -> None:
        xy = np.asarray(pose[:2], float)
        if self._last_xy is not None:
            self.s += float(np.hypot(*(xy - self._last_xy)))
        self._last_xy = xy
        self.freeze(t)

    def freeze(self, t: float) -> None:
        """Nodes older than freeze_after_s keep their labels and drop their masks (WVN's 30 s
        memory rule, without its quirk of zeroing the labels of a slow robot's old nodes)."""
        while self._live and t - self._live[0].t > self.config.freeze_after_s:   # oldest first
            self._live.popleft().mask = None

    def new_chain(self) -> None:
        """Start a new path (the task after the demonstration): old nodes freeze, no footprint
        joins the two paths."""
        while self._live:
            self._live.popleft().mask = None
        self._last_xy = self._last_sup = self._last_mission = None
        self.s = 0.0

    # ------------------------------------------------------------------ nodes
    def wants_mission(self, pose) -> bool:
        return self._last_mission is None or \
            float(np.hypot(*(np.asarray(pose[:2], float) - self._last_mission[:2]))) >= self.config.mission_spacing

    def add_mission(self, t: float, pose, T_world_cam, K_image, seg: np.ndarray, feats: torch.Tensor,
                    demo: bool = False) -> MissionNode:
        K = scale_intrinsics(K_image, self.image_size, seg.shape)
        node = MissionNode(float(t), np.asarray(pose, float).copy(), self.s, np.asarray(T_world_cam, float).copy(),
                           K, seg, feats, demo=demo)
        self.nodes.append(node)
        self._live.append(node)
        self._last_mission = node.pose
        return node

    def add_supervision(self, t: float, pose, label: float) -> bool:
        """A supervision node if the robot moved supervision_spacing since the last one (else the
        last keeps the lower label); its footprint labels the recent images. True if added."""
        pose = np.asarray(pose, float)
        if self._last_sup is not None:
            p, lab = self._last_sup
            if float(np.hypot(*(pose[:2] - p[:2]))) < self.config.supervision_spacing:
                self._last_sup = (p, min(lab, float(label)))
                return False
            self._project(self._last_sup[0], pose, float(label))
        self._last_sup = (pose.copy(), float(label))
        self.supervision_nodes += 1
        return True

    def _project(self, p0, p1, label: float) -> None:
        c = self.config
        poly = footprint_polygon(p0, p1, c.footprint_width, c.footprint_z)
        for node in self._live:
            if self.s - node.s > c.window:
                continue
            hit = project_polygon(poly, node.K, node.T_world_cam, node.seg.shape)
            if not hit.any():
                continue
            self.projections += 1
            m = node.mask
            was = node.valid
            m[hit] = np.fmin(m[hit], np.float32(label))
            node.relabel()
            if node.valid and not was:
                self._valid.append(node)

    def valid_nodes(self) -> list[MissionNode]:
        return self._valid

    def drop_nodes(self) -> None:
        self.nodes, self._valid, self._live = [], [], deque()
