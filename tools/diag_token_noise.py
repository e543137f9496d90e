"""How much of the novelty check's class-token distance is the camera's noise, per preset world.

The novelty trigger (DESIGN.md section 3) asks when a frame's class token is farther than
tau = mu + alpha * sigma from every labelled one. Two frames of the same pose differ only in the
sensor noise; a token that moves with the noise makes frames of one place look novel. This
renders `--frames` poses spread along each world's first task (seeded jitter, as
tools/diag_visibility.py), each twice (new noise) and once `--step` metres further on, and prints
per world and colour SNR (the novelty check's `colour_snr`: the chroma histograms count only the
pixels at least that many noise stds bright; 0: the backbone's own token) the median token
distance between the two renders of one pose, to the pose further on, and their ratio (higher:
the token sees the place, not the noise).

    python tools/diag_token_noise.py [--worlds forest warehouse lot dark_lot] [--frames 30] [--snr 0 1 2 3]

Embedded backbones only (their token is built from per-cell statistics; a learned DINOv2 token is
not rebuilt).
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
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--snr", type=float, nargs="+", default=[0.0, 1.0, 2.0, 3.0])
    ap.add_argument("--step", type=float, default=1.0, help="[m] the pose further on")
    ap.add_argument("--backbone", default="embedded-geo", choices=["embedded", "embedded-geo"])
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    if args.frames < 1 or args.step <= 0 or any(not s >= 0 for s in args.snr):
        ap.error("--frames must be >= 1, --step > 0 and every --snr >= 0")

    from chungus_bullet.nav.episode import resolve_world
    from chungus_bullet.perception.backbone import get_backbone
    from chungus_bullet.perception.model import TraversabilityModel
    from chungus_bullet.perception.visibility import visible_mask
    from chungus_bullet.sim.simulator import Simulator

    model = TraversabilityModel(get_backbone(args.backbone), seed=0)
    print(f"class-token distance ({args.backbone}), median over the poses:\n")
    print(f"| world | camera noise (shot, read) | colour SNR | frames | same pose, new noise | {args.step:g} m on | ratio |")
    print("|---|---|---|---|---|---|---|")
    for w in args.worlds:
        spec = resolve_world(w)
        rng = np.random.default_rng(args.seed)
        triples = []
        with Simulator(spec, seed=args.seed) as sim:
            route = spec.tasks[0].route()
            a, b = route[0], route[-1]
            heading = float(np.arctan2(b[1] - a[1], b[0] - a[0]))
            for k in range(args.frames):
                p = a + (b - a) * (k / args.frames) + rng.normal(0, 2, 2)
                yaw = heading + float(rng.normal(0, 0.8))
                q = p + args.step * np.array([np.cos(yaw), np.sin(yaw)])
                try:
                    frs = [sim.camera_at((float(p[0]), float(p[1]), yaw)), sim.camera_at((float(p[0]), float(p[1]), yaw)),
                           sim.camera_at((float(q[0]), float(q[1]), yaw))]
                except Exception:           # a pose inside an obstacle: skip it
                    continue
                triples.append([(fr, model.features(fr.rgb)) for fr in frs])
        noise = triples[0][0][0].noise if triples else (0.0, 0.0)
        for snr in args.snr:
            same, on = [], []
            for t in triples:
                tok = [model.class_token(f, fr.rgb, visible_mask(fr.rgb, fr.noise, snr) if snr > 0 else None)
                       for fr, f in t]
                same.append(np.linalg.norm(tok[0] - tok[1]))
                on.append(np.linalg.norm(tok[0] - tok[2]))
            s, o = float(np.median(same)), float(np.median(on))
            print(f"| {w} | ({noise[0]:g}, {noise[1]:g}) | {snr:g} | {len(triples)} | {s:.3f} | {o:.3f} | "
                  f"{o / s if s > 0 else float('inf'):.1f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
