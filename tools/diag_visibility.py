"""How many pixels the visibility mask (perception/visibility.py) drops, per preset world.

Renders `--frames` camera views per world at poses spread along each world's first task (seeded
jitter), and prints per world and minimum SNR (the threshold in the camera's noise std, see the
module): the luminance threshold it means for that world's camera, the median and largest fraction
of non-sky pixels it drops, in how many frames it drops any, and (within `--near` metres) the
fraction of each class's pixels dropped - in daylight the mask must drop nothing; at night it
should drop the unlit surroundings, not what the flashlight shows.

    python tools/diag_visibility.py [--frames 40] [--snr 1 2 3]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worlds", nargs="+", default=["forest", "warehouse", "lot", "dark_lot"])
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--snr", type=float, nargs="+", default=[1.0, 2.0, 3.0])
    ap.add_argument("--near", type=float, default=4.5, help="[m] per-class table: pixels this close")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    from chungus_bullet.sim.presets import resolve_world
    from chungus_bullet.perception.visibility import brightness_threshold, frame_visible
    from chungus_bullet.sim.classes import CLASSES
    from chungus_bullet.sim.simulator import Simulator

    names = {c.id: n for n, c in CLASSES.items()}
    print("| world | min SNR | luminance threshold | frames with any dark pixel | median dark fraction | max dark fraction |")
    print("|---|---|---|---|---|---|")
    per_class = {}
    for w in args.worlds:
        spec = resolve_world(w)
        rng = np.random.default_rng(args.seed)
        frac = {th: [] for th in args.snr}
        noise = (0.0, 0.0)
        with Simulator(spec, seed=args.seed) as sim:
            route = spec.tasks[0].route()
            a, b = route[0], route[-1]
            heading = float(np.arctan2(b[1] - a[1], b[0] - a[0]))
            for k in range(args.frames):
                p = a + (b - a) * (k / args.frames) + rng.normal(0, 2, 2)
                try:
                    fr = sim.camera_at((float(p[0]), float(p[1]), heading + float(rng.normal(0, 0.8))))
                except Exception:           # a pose inside an obstacle: skip it
                    continue
                ok = ~np.asarray(fr.sky, bool)
                near = ok & (fr.depth < args.near)
                noise = fr.noise
                for th in args.snr:
                    dark = ~frame_visible(fr, th) & ok
                    frac[th].append(dark.sum() / max(ok.sum(), 1))
                    for cid in np.unique(fr.class_ids[near]):
                        m = near & (fr.class_ids == cid)
                        s = per_class.setdefault((w, th, names.get(int(cid), str(cid))), [0, 0])
                        s[0] += int(m.sum())
                        s[1] += int((m & dark).sum())
        for th in args.snr:
            f = np.array(frac[th])
            print(f"| {w} | {th:g} | {brightness_threshold(noise, th):.3f} | {int((f > 0).sum())}/{f.size} | "
                  f"{np.median(f):.3f} | {f.max():.3f} |")
    print(f"\n| world | min SNR | class (pixels within {args.near:g} m) | pixels | dark fraction |")
    print("|---|---|---|---|---|")
    for (w, th, cls), (n, d) in sorted(per_class.items()):
        if d:
            print(f"| {w} | {th:g} | {cls} | {n} | {d / n:.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
