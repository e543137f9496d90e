"""Make the embedded-inv backbone's view-invariant projection (chungus_bullet/perception/invariant.py).

Renders RGB-D frames along every task route (a frame a metre, facing along the route) in fresh
worlds of every kind with seeds no evaluation uses (the presets are seed 0, the fresh evaluation
worlds 1001-1002, the dataset worlds 1000-1,001,000), pairs each frame's cells with the cells of
the frames up to `--window` poses before and after it that see the same world point (depth +
pose), and solves for the directions of embedded-geo's channels that change least between two
views. No class ids, no traversability: only RGB, depth and poses. Deterministic (one seed).

    .venv/bin/python tools/train_invariant.py                 # -> assets/embedded_inv/projection.npz
    .venv/bin/python tools/train_invariant.py --seeds 2000001 --frames 30 -o /tmp/inv.npz

Shipped file: the defaults (8 worlds, 440 frames, 3.8 M pairs; ~5 min of rendering on 2 cores).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

TRAIN_SEEDS = (2000001, 2000002)     # >= 2,000,000: no evaluation, preset or dataset world uses these


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-o", "--out", default=None, help="projection file (default: the shipped asset path)")
    ap.add_argument("--seeds", type=int, nargs="+", default=list(TRAIN_SEEDS), help="world seeds, one world per kind each")
    ap.add_argument("--frames", type=int, default=60, help="frames per world along its routes")
    ap.add_argument("--window", type=int, default=6, help="pair a frame with this many route poses either side")
    ap.add_argument("--seed", type=int, default=0, help="the fit's sampling seed")
    args = ap.parse_args(argv)
    if args.frames < 2 or args.window < 1 or min(args.seeds) < 2_000_000:
        print("error: --frames >= 2, --window >= 1 and world seeds >= 2000000 (seeds below are evaluation worlds)",
              file=sys.stderr)
        return 2

    from chungus_bullet.perception.backbone import Backbone, EmbeddedGeoBackbone
    from chungus_bullet.perception.feature_eval import KINDS, route_poses
    from chungus_bullet.perception.invariant import cell_points, default_weights_path, fit_projection, project_cells
    from chungus_bullet.sim.generate import generate_world
    from chungus_bullet.sim.simulator import SimConfig, Simulator

    bb = EmbeddedGeoBackbone()
    n = bb.grid_size
    feats, A, B = [], [], []
    base, t0 = 0, time.perf_counter()
    for kind in KINDS:
        for ws in args.seeds:
            spec = generate_world(kind, ws)
            sim = Simulator(spec, SimConfig(), seed=ws)
            views = []
            try:
                sim.reset()
                for pose in route_poses(spec, args.frames):
                    fr = sim.camera_at(pose)
                    ch = bb.channels(Backbone.prepare(fr.rgb))
                    feats.append(ch.reshape(ch.shape[0], -1).T.astype(np.float32))
                    P, ok = cell_points(fr.depth, fr.sky, fr.K, fr.T_world_cam, n)
                    views.append((fr, P, ok))
            finally:
                sim.close()
            for i, (_, P, ok) in enumerate(views):
                for j in range(max(0, i - args.window), min(len(views), i + args.window + 1)):
                    if j == i:
                        continue
                    fb, _, ok_b = views[j]
                    cell_b, vis = project_cells(P, fb.depth, fb.sky, fb.K, fb.T_world_cam, n)
                    ia = np.flatnonzero(vis & ok & ok_b[cell_b])
                    A.append(base + i * n * n + ia)
                    B.append(base + j * n * n + cell_b[ia])
            base += len(views) * n * n
            print(f"{kind} seed {ws}: {len(views)} frames, {sum(map(len, A))} pairs so far "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)
    X = np.concatenate(feats)
    names = bb._channel_names()
    proj = fit_projection(X, np.concatenate(A), np.concatenate(B), names.index("row"), np.random.default_rng(args.seed))
    out = Path(args.out) if args.out else default_weights_path()
    proj.save(out)
    print(f"{proj.k} directions of {proj.W.shape[0]} (view share {proj.view_share.min():.3f}-{proj.view_share.max():.3f}); "
          f"wrote {out} ({out.stat().st_size / 1e3:.0f} KB, {time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
