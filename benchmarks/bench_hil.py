"""Labels asked over a scripted drive, for alpha = 1, 2, 3 (CHUNGUS novelty threshold).

    .venv/bin/python benchmarks/bench_hil.py [--world lot] [--frames 100] [--frame-every 5]
                                        [--night-from K] [--alphas 1 2 3] [--selection smart]

One drive (pure pursuit along the ground-truth path), rendered and passed through the backbone
once; one HilLearner per alpha sees the same frames in lockstep (oracle annotator, no noise).
Prints, per alpha: novel images asked, labels, asked per 100 frames, asks per quarter of the
drive, the charged annotation time (1.5 s per label) and the measured retrain time (median and
total).
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--world", default="lot")
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--frame-every", type=int, default=5)
    ap.add_argument("--night-from", type=int, default=None, help="render frames >= K in the dark lot")
    ap.add_argument("--alphas", type=float, nargs="+", default=[1.0, 2.0, 3.0])
    ap.add_argument("--selection", default="smart")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    import torch
    torch.set_num_threads(1)
    from chungus_bullet.hil.annotators import OracleAnnotator
    from chungus_bullet.hil.commands import load_world_arg, world_frames
    from chungus_bullet.hil.config import HilConfig, Triggers
    from chungus_bullet.hil.loop import HilLearner
    from chungus_bullet.perception.head import HIL_HEAD_CONFIG
    from chungus_bullet.perception.model import TraversabilityModel

    spec = load_world_arg(args.world, args.seed)
    night = load_world_arg("dark_lot", args.seed) if args.night_from is not None else None
    learners = {a: HilLearner(TraversabilityModel(head_config=HIL_HEAD_CONFIG, seed=args.seed), OracleAnnotator(seed=args.seed),
                              HilConfig(alpha=a, selection=args.selection, seed=args.seed,
                                        triggers=Triggers(unfamiliar="off", reroute=False))) for a in args.alphas}
    feature_model = next(iter(learners.values())).model      # the backbone is frozen: features are shared
    asked = {a: [] for a in args.alphas}
    t0 = time.monotonic()
    n = 0
    for i, frame in world_frames(spec, seed=args.seed, frames=args.frames, frame_every=args.frame_every,
                                 night_spec=night, night_from=args.night_from):
        feats = feature_model.features(frame.rgb)
        for a, L in learners.items():
            if L.observe_frame(i, frame, feats=feats).asked:
                asked[a].append(i)
        n += 1
    wall = time.monotonic() - t0
    q = max(1, n // 4)
    print(f"world {args.world}, {n} frames (one every {args.frame_every * 0.1:.1f} s of driving), selection "
          f"{args.selection}, oracle" + (f", dark lot from frame {args.night_from}" if night else "")
          + f"; wall {wall:.0f} s")
    print(f"{'alpha':>5} {'images':>6} {'labels':>6} {'asked/100fr':>11} {'asks per quarter':>18} "
          f"{'annot s':>7} {'retrain med s':>13} {'retrain tot s':>13}  asked frames")
    for a, L in learners.items():
        tot = L.totals()
        quarters = [sum(1 for f in asked[a] if k * q <= f < (k + 1) * q) for k in range(4)]
        rts = [p.retrain_s for p in L.pauses] or [0.0]
        print(f"{a:>5g} {tot['images_labelled']:>6} {tot['labels']:>6} {100.0 * len(asked[a]) / n:>11.1f} "
              f"{str(quarters):>18} {tot['annotation_s']:>7.1f} {statistics.median(rts):>13.3f} "
              f"{tot['retrain_s']:>13.2f}  {asked[a]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
