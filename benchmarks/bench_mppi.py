"""MPPI solve time on a synthetic map (lot-sized, obstacles), medians of many solves.

    .venv/bin/python benchmarks/bench_mppi.py [--samples 1024] [--horizon 30] [--solves 200] [--threads 2]

Prints one table: median / p90 solve time with the cost-to-go guide cached (9 of 10 ticks),
its process CPU time (what the solve costs when the 2 cores are not shared: wall time on a loaded
machine is several times larger), the guide recomputation time (1 of 10 ticks) and the amortised
per-tick time.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1024)
    ap.add_argument("--horizon", type=int, default=30)
    ap.add_argument("--solves", type=int, default=200)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--map", type=float, nargs=2, default=(70.0, 50.0), help="map size [m]")
    args = ap.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", str(args.threads))

    import numpy as np

    from chungus_bullet.nav.mppi import MPPI, MPPIConfig, cost_to_go

    res = 0.1
    h, w = int(args.map[1] / res), int(args.map[0] / res)
    rng = np.random.default_rng(0)
    trav = np.ones((h, w), np.float32)
    for _ in range(200):                                   # random obstacles and mud patches
        r, c = rng.integers(0, h), rng.integers(0, w)
        s = rng.integers(3, 20)
        trav[max(0, r - s) : r + s, max(0, c - s) : c + s] = rng.choice([0.0, 0.35, 0.6])
    origin = np.array([-args.map[0] / 2, -args.map[1] / 2])
    cfg = MPPIConfig(num_samples=args.samples, horizon=args.horizon)
    ctrl = MPPI(cfg)
    state = np.array([-30.0, 0.0, 0.0])
    goal = (30.0, 5.0)
    trav[int((0 - origin[1]) / res) - 5 : int((0 - origin[1]) / res) + 5,
         int((-30 - origin[0]) / res) - 5 : int((-30 - origin[0]) / res) + 5] = 1.0
    solve_ms, guide_ms, solve_cpu = [], [], []
    for _ in range(args.solves):
        t0, c0 = time.perf_counter(), time.process_time()
        v, wz = ctrl.solve(state, goal, trav, origin, res)
        dt = (time.perf_counter() - t0) * 1e3
        (guide_ms if ctrl.info.guide_recomputed else solve_ms).append(dt)
        if not ctrl.info.guide_recomputed:
            solve_cpu.append((time.process_time() - c0) * 1e3)
        # advance a simple unicycle so the problem changes every tick
        state = state + np.array([v * np.cos(state[2]) * 0.1, v * np.sin(state[2]) * 0.1, wz * 0.1])
    t_guide = []
    for _ in range(10):
        t0 = time.perf_counter()
        cost_to_go(trav, origin, res, goal, cfg)
        t_guide.append((time.perf_counter() - t0) * 1e3)
    s = np.array(solve_ms)
    g = np.array(guide_ms) if guide_ms else np.array([np.nan])
    amort = (s.sum() + g.sum()) / (len(s) + len(g))
    print(f"MPPI bench: K={args.samples} T={args.horizon} map {w}x{h} cells, {args.solves} solves, "
          f"{args.threads} threads")
    print(f"{'stage':<34}{'median ms':>10}{'p90 ms':>10}{'n':>6}")
    print(f"{'solve (guide cached)':<34}{np.median(s):>10.2f}{np.percentile(s, 90):>10.2f}{len(s):>6}")
    print(f"{'solve (guide cached), CPU time':<34}{np.median(solve_cpu):>10.2f}{np.percentile(solve_cpu, 90):>10.2f}"
          f"{len(solve_cpu):>6}")
    print(f"{'solve + guide recompute':<34}{np.median(g):>10.2f}{np.percentile(g, 90):>10.2f}{len(g):>6}")
    print(f"{'cost-to-go alone':<34}{np.median(t_guide):>10.2f}{np.percentile(t_guide, 90):>10.2f}{len(t_guide):>6}")
    print(f"{'all ticks (amortised mean)':<34}{amort:>10.2f}{'':>10}{len(s) + len(g):>6}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
