"""Replay part of a CHUNGUS episode offline: what did its head make of a place?

Takes an episode folder (`run` or `campaign` output: result.json and session/), retrains the
session's head from its feature cache (all its labels), replays the robot's poses over a time
window, and fuses (a) the ground-truth traversability images and (b) the head's navigation values
into two fresh maps. Writes a PNG: ground truth | map from the ground-truth images | map from the
head, `--size` m around `--at`, the replayed poses in white; prints how many cells within 1.2 m
of `--at` each map calls an obstacle (< 0.3). Optionally also the camera at given poses: image |
raw head value | with the familiarity gate | ground truth.

    .venv/bin/python tools/diag_replay.py runs/lot4 --from 200 --to 225 --at 9.0 15.2 -o gap.png
    .venv/bin/python tools/diag_replay.py runs/lot4 --view 7.0,15.2,0 --view 7.5,12.5,1.0 -o views.png

What it found (docs/RESULTS.md): in lot seed 4 the map from the ground-truth images shows
the curb's gap open; the head's map closes it with an arc where the dirt footpath meets the
sidewalk just beyond the gap - the young head calls the footpath's edge an obstacle.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _pose(text: str) -> tuple[float, float, float]:
    try:
        x, y, yaw = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected x,y,yaw") from None
    return x, y, yaw


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="episode folder (result.json, session/)")
    ap.add_argument("--world", default=None, help="the world .json the episode ran in (default: the preset "
                                                  "its result.json names)")
    ap.add_argument("--from", dest="t0", type=float, default=None, help="[s] replay poses from")
    ap.add_argument("--to", dest="t1", type=float, default=None, help="[s] ... to")
    ap.add_argument("--at", type=float, nargs=2, default=None, metavar=("X", "Y"), help="map crop centre [m]")
    ap.add_argument("--size", type=float, default=8.0, help="[m] map crop side")
    ap.add_argument("--view", dest="views", type=_pose, action="append", default=[],
                    help="a camera pose x,y,yaw to render (repeatable; --view=-21,-5,0.5 when x < 0)")
    ap.add_argument("--shadow-px", type=int, default=None, metavar="N",
                    help="the maps' MapConfig.shadow_px (default: the episode's; 0 for an episode from "
                         "before result.json recorded it, which had no such rule)")
    ap.add_argument("-o", "--out", default="replay.png")
    args = ap.parse_args(argv)
    if args.shadow_px is not None and args.shadow_px < 0:
        ap.error(f"--shadow-px must be >= 0, got {args.shadow_px}")

    import cv2
    import torch

    from chungus_bullet.errors import UserError
    from chungus_bullet.nav.elevation import ElevationMap, MapConfig
    from chungus_bullet.perception.checkpoints import episode_head
    from chungus_bullet.run.observers import colour_map, ground_truth_on
    from chungus_bullet.perception.visibility import MIN_SNR, frame_visible
    from chungus_bullet.sim.simulator import Simulator

    torch.set_num_threads(1)
    run = Path(args.run)
    try:
        res, spec, model = episode_head(run, args.world)
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    traj = np.asarray(res["trajectory"], float)
    rows = []
    with Simulator(spec, seed=0) as sim:
        if args.t0 is not None or args.t1 is not None:
            t0 = traj[0, 0] if args.t0 is None else args.t0
            t1 = traj[-1, 0] if args.t1 is None else args.t1
            sel = traj[(traj[:, 0] >= t0) & (traj[:, 0] <= t1)][::3]      # the perception rate
            if len(sel) == 0:
                print(f"error: no poses between {t0:g} and {t1:g} s (the episode ran {traj[-1, 0]:.1f} s)",
                      file=sys.stderr)
                return 2
            sp = args.shadow_px if args.shadow_px is not None else int(res.get("shadow_px") or 0)
            maps = {k: ElevationMap(MapConfig(bounds=tuple(spec.bounds), shadow_px=sp)) for k in ("gt", "head")}
            for row in sel:
                fr = sim.camera_at((row[1], row[2], row[3]))
                vis = frame_visible(fr, MIN_SNR)
                nav = model.navigation_traversability(model.predict(fr.rgb), True)
                for k, tr in (("gt", fr.traversability), ("head", nav)):
                    m = maps[k]
                    m.update_depth(fr.depth, fr.K, fr.T_world_cam)
                    m.fuse_traversability(np.where(vis, tr, np.nan).astype(np.float32), fr.depth, fr.K, fr.T_world_cam)
            m = maps["gt"]
            cx, cy = args.at if args.at is not None else (float(sel[-1, 1]), float(sel[-1, 2]))
            gt, _ = ground_truth_on(spec, m.origin, m.resolution, m.shape)
            i0, j0 = (int(v) for v in m.world_to_cell(np.array([cx, cy])))
            h = max(int(args.size / 2 / m.resolution), 5)

            def crop(a):
                return a[max(i0 - h, 0): i0 + h, max(j0 - h, 0): j0 + h][::-1]

            px = 320 / (2 * h)
            tiles = [colour_map(crop(gt), None)] + [colour_map(crop(maps[k].traversability_map()), crop(maps[k].trav_seen))
                                                     for k in ("gt", "head")]
            img = np.concatenate([cv2.resize(t, (320, 320), interpolation=cv2.INTER_NEAREST) for t in tiles], 1)
            for row in sel:
                u, v = ((row[1] - cx) / m.resolution + h) * px, (h - (row[2] - cy) / m.resolution) * px
                for k in range(3):
                    cv2.circle(img, (int(u) + 320 * k, int(v)), 2, (255, 255, 255), -1)
            rows.append(img)
            r = int(1.2 / m.resolution)
            near = {k: int((crop(maps[k].traversability_map())[h - r: h + r, h - r: h + r] < 0.3).sum()) for k in maps}
            print(f"{len(sel)} poses {sel[0, 0]:.1f}-{sel[-1, 0]:.1f} s; cells < 0.3 within 1.2 m of "
                  f"({cx:g}, {cy:g}): from the ground-truth images {near['gt']}, from the head {near['head']}")
        for pose in args.views:
            fr = sim.camera_at(pose)
            pred = model.predict(fr.rgb)
            tiles = [cv2.cvtColor(fr.rgb, cv2.COLOR_RGB2BGR),
                     colour_map(model.navigation_traversability(pred, False), None)[::-1],
                     colour_map(model.navigation_traversability(pred, True), None)[::-1],
                     colour_map(fr.traversability.astype(np.float32), None)[::-1]]
            h_, w_ = fr.rgb.shape[:2]
            row = np.concatenate([cv2.resize(t, (w_, h_)) for t in tiles], 1)
            rows.append(cv2.resize(row, (960, int(960 * h_ / row.shape[1]))))
    if not rows:
        print("error: nothing to show: give --from/--to and/or --view", file=sys.stderr)
        return 2
    width = max(r.shape[1] for r in rows)
    rows = [np.pad(r, ((0, 0), (0, width - r.shape[1]), (0, 0))) for r in rows]
    cv2.imwrite(args.out, np.concatenate(rows, 0))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
