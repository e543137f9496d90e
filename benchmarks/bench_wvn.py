#!/usr/bin/env python
"""WVN beside CHUNGUS: perception time per camera frame on the same frames, medians of several
runs, the two alternated so that their ratio is measured under the same load.

    .venv/bin/python benchmarks/bench_wvn.py [--world lot] [--frames 20] [--repeats 5] [--backbone auto]

WVN per frame: backbone features on the label grid, k-means segments when the frame becomes a
mission node (every 0.2 m: about every frame at 0.8 m/s), per-pixel inference; per control tick
its learning (label, footprint, one gradient step of 8 nodes): perception_every ticks per frame.
CHUNGUS per frame: the HiL model's predict (traversability and novelty) after 20 labelled images.
Hz = 1000 / ms per frame of perception alone (the paper: WVN 5.7 Hz, CHUNGUS 7.7 Hz end to end).
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", default="lot")
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--backbone", default="auto")
    args = ap.parse_args(argv)

    import numpy as np
    import torch

    from chungus_bullet.perception.backbone import get_backbone
    from chungus_bullet.perception.cache import FeatureCache
    from chungus_bullet.perception.checkpoints import hil_model
    from chungus_bullet.run.config import RunConfig
    from chungus_bullet.sim import planner
    from chungus_bullet.sim.presets import resolve_world
    from chungus_bullet.sim.simulator import SimConfig, Simulator
    from chungus_bullet.wvn.online import WvnPredictor

    torch.set_num_threads(1)
    cfg = RunConfig()
    spec = resolve_world(args.world)
    task = spec.task(None)
    path = planner.planned_route(spec, task.name)
    sim = Simulator(spec, SimConfig(), seed=0)
    frames, states = [], []
    try:
        st = sim.reset(task.start)
        for i in range(args.frames):          # frames ~0.25 m apart along the planned route
            p = path[min(i, len(path) - 1)]
            q = path[min(i + 1, len(path) - 1)]
            pose = (float(p[0]), float(p[1]), float(np.arctan2(q[1] - p[1], q[0] - p[0])))
            frames.append(sim.camera_at(pose))
            states.append((pose, st))
    finally:
        sim.close()

    wvn = WvnPredictor(cfg.wvn, get_backbone(args.backbone), seed=0)
    # give WVN a trained state: drive the frames once with a fake state stream
    from types import SimpleNamespace

    def state(i, t):
        return SimpleNamespace(t=t, pose=np.asarray(states[i][0]), cmd=np.array([0.8, 0.0]), vel=np.array([0.78, 0.0]))

    t = 0.0
    for i, f in enumerate(frames):
        for _ in range(cfg.sim.perception_every):
            wvn.on_tick(state(i, t))
            t += 0.1
        wvn.assess(f, i)
    model = hil_model(0, args.backbone)
    cache = FeatureCache()
    rng = np.random.default_rng(0)
    from chungus_bullet.labels import PairLabel
    for i, f in enumerate(frames):
        feats = model.features(f.rgb)
        cache.add_image(f"im{i}", feats.class_token)
        xy = rng.uniform([0, 120], [423, 239], size=(2, 2))
        fa, fb = model.features_at(feats, xy)
        ta, tb = f.traversability[int(xy[0, 1]), int(xy[0, 0])], f.traversability[int(xy[1, 1]), int(xy[1, 0])]
        cache.add_label(PairLabel(f"im{i}", *xy[0], f"im{i}", *xy[1], int(np.sign(tb - ta))), fa, fb)
    model.retrain(cache)

    res = {"wvn frame": [], "wvn learn tick": [], "chungus frame": []}
    for _ in range(args.repeats):
        a = time.perf_counter()
        for i, f in enumerate(frames):
            wvn.graph._last_mission = None           # every frame a mission node (k-means), as at 0.8 m/s
            wvn.assess(f, i)
        res["wvn frame"].append(1e3 * (time.perf_counter() - a) / len(frames))
        a = time.perf_counter()
        n = 0
        for i in range(len(frames)):
            for _ in range(cfg.sim.perception_every):
                wvn.on_tick(state(i, t))
                t += 0.1
                n += 1
        res["wvn learn tick"].append(1e3 * (time.perf_counter() - a) / n)
        a = time.perf_counter()
        for f in frames:
            model.predict(f.rgb)
        res["chungus frame"].append(1e3 * (time.perf_counter() - a) / len(frames))
    med = {k: statistics.median(v) for k, v in res.items()}
    wvn_total = med["wvn frame"] + cfg.sim.perception_every * med["wvn learn tick"]
    print(f"{args.world}, backbone {wvn.backbone.name}, {args.frames} frames x {args.repeats} repeats, "
          f"torch 1 thread, load {os.getloadavg()[0]:.1f}")
    print("| per frame | median ms | Hz |\n|---|---|---|")
    print(f"| WVN features + segments + inference | {med['wvn frame']:.1f} | |")
    print(f"| WVN learning ({cfg.sim.perception_every} ticks) | {cfg.sim.perception_every * med['wvn learn tick']:.1f} | |")
    print(f"| **WVN** | **{wvn_total:.1f}** | **{1e3 / wvn_total:.1f}** |")
    print(f"| **CHUNGUS** predict | **{med['chungus frame']:.1f}** | **{1e3 / med['chungus frame']:.1f}** |")
    print(f"WVN / CHUNGUS time per frame: {wvn_total / med['chungus frame']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
