"""Train the embedded-geo backbone's surface-orientation net (chungus_bullet/perception/geometry.py).

Renders RGB-D frames along the dataset generator's scripted trajectories in one fresh world per
environment (world seeds from `--seed`, not the preset worlds), computes the groundness target
|n_z| (and with `--raised` the raisedness target, the height above the ground) from each depth
image, and fits the net from the embedded filter bank. No human labels, no
ground-truth traversability or class ids are read. Writes the weights file the backbone loads.

    .venv/bin/python tools/train_geometry.py                      # -> assets/embedded_geo/geometry.pt
    .venv/bin/python tools/train_geometry.py --frames 50 -o /tmp/geo.pt
    .venv/bin/python tools/train_geometry.py --raised -o /tmp/geo_raised.pt   # groundness + raisedness

Shipped file: `--frames 100 --steps 3000 --seed 77` (400 frames, 1.1 M cells; ~1.5 min of rendering
and ~3.5 min of training on 2 cores).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-o", "--out", default=None, help="weights file (default: the shipped asset path)")
    ap.add_argument("--frames", type=int, default=100, help="frames per environment")
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--seed", type=int, default=77)
    ap.add_argument("--raised", action="store_true",
                    help="also predict raisedness (height above the ground; 18 channels, not the shipped net: "
                         "better few-shot HDR, but more night episodes failed with it - docs/RESULTS.md)")
    args = ap.parse_args()
    if args.frames < 1 or args.steps < 1:
        print("error: --frames and --steps must be positive", file=sys.stderr)
        return 2

    import cv2
    import torch

    from chungus_bullet.perception.backbone import Backbone, EmbeddedBackbone
    from chungus_bullet.perception.dataset import ENVIRONMENTS, DatasetConfig, _plan_world, world_seed
    from chungus_bullet.perception.geometry import (
        default_weights_path,
        groundness_target,
        neighbourhood,
        raisedness_target,
        train_geometry,
    )
    from chungus_bullet.perception.train import torch_threads
    from chungus_bullet.sim.generate import generate_world
    from chungus_bullet.sim.planner import plan_grid
    from chungus_bullet.sim.sensors import pixels_to_world
    from chungus_bullet.sim.simulator import SimConfig, Simulator

    bb = EmbeddedBackbone()
    n = bb.grid_size
    cfg = DatasetConfig(seed=args.seed)
    X, Y = [], []
    t0 = time.perf_counter()
    for env in ENVIRONMENTS:
        ws = world_seed(args.seed, env, 0)
        spec = generate_world(env, ws)
        train, _ = _plan_world(cfg, env, 0, plan_grid(spec, robot_radius=0.6), args.frames, 1)
        sim = Simulator(spec, SimConfig(), seed=ws)
        try:
            sim.reset()
            for pose in (p for traj in train for p in traj):
                fr = sim.camera_at(pose)
                H, W = fr.depth.shape
                yy, xx = np.mgrid[:H, :W]
                P = pixels_to_world(fr.depth, fr.K, fr.T_world_cam, xx.ravel(), yy.ravel()).reshape(H, W, 3)
                invalid = np.asarray(fr.sky, bool) | ~np.isfinite(fr.depth)
                g = groundness_target(P, invalid)
                targets = (g, raisedness_target(P, invalid)) if args.raised else (g,)
                ok = np.logical_and.reduce([np.isfinite(t) for t in targets])
                ms = cv2.resize(ok.astype(np.float32), (n, n), interpolation=cv2.INTER_AREA)
                keep = ms > 0.9                       # cells that are (almost) all surface
                cells = [cv2.resize(np.where(ok, t, 0).astype(np.float32), (n, n), interpolation=cv2.INTER_AREA)
                         / np.maximum(ms, 1e-6) for t in targets]
                ch = bb.channels(Backbone.prepare(fr.rgb))
                X.append(neighbourhood(ch).reshape(-1, n * n).T[keep.ravel()])
                Y.append(np.stack([c[keep] for c in cells], 1))
        finally:
            sim.close()
        print(f"{env}: world seed {ws}, {sum(map(len, train))} frames ({time.perf_counter() - t0:.0f} s)", flush=True)
    X, Y = np.concatenate(X), np.concatenate(Y)
    means = ", ".join(f"{name} {m:.3f}" for name, m in zip(("groundness", "raisedness"), Y.mean(0)))
    print(f"{len(Y)} cells, mean {means}", flush=True)
    if not args.raised:
        Y = Y[:, 0]                           # one output, as the shipped net
    with torch_threads(1):
        net, st = train_geometry(X, Y, steps=args.steps, seed=args.seed, log=lambda s: print(s, flush=True))
    out = Path(args.out) if args.out else default_weights_path()
    out.parent.mkdir(parents=True, exist_ok=True)
    torch.save(net.state_dict(), out)
    fits = ", ".join(f"{name} mse {m:.5f} (variance {v:.4f}, R^2 {1.0 - m / max(v, 1e-12):.3f})"
                     for name, m, v in zip(("groundness", "raisedness"), np.atleast_1d(st["val_mse"]),
                                           np.atleast_1d(st["val_var"])))
    print(f"wrote {out}: held-out {fits}; {time.perf_counter() - t0:.0f} s in all")
    return 0


if __name__ == "__main__":
    sys.exit(main())
