"""WVN beside CHUNGUS on one camera frame, after WVN's 5-minute demonstration in a world.

    .venv/bin/python tools/picture_wvn.py lot --seed 0 -o docs/img/wvn.png

Runs the WVN (5 min) teleoperation tour (wvn/demo.py) with WVN learning online, takes the
demonstration's mission node whose footprint labels cover the most pixels, and draws: the frame
with the footprint labels WVN projected into it, WVN's traversability and confidence, Big
CHUNGUS's traversability (the shipped head) and the ground truth. Prints, per class seen in the
demonstration's mission-node frames, the mean of each; per distance band, WVN's mean on free
ground and the share below the controller's lethal 0.2; and that share on solid objects.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import cv2  # noqa: E402
import numpy as np  # noqa: E402


LETHAL = 0.2          # the controller treats traversability below this as an obstacle


def colour(t: np.ndarray) -> np.ndarray:
    t = np.clip(np.nan_to_num(t, nan=0.0), 0, 1)
    return (np.stack([np.zeros_like(t), np.clip(2 * t, 0, 1), np.clip(2 * (1 - t), 0, 1)], -1) * 255).astype(np.uint8)


def panel(img_bgr: np.ndarray, title: str) -> np.ndarray:
    out = cv2.resize(img_bgr, (424, 240), interpolation=cv2.INTER_AREA)
    bar = np.full((30, out.shape[1], 3), 30, np.uint8)
    cv2.putText(bar, title, (8, 21), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    return np.vstack([bar, out])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("world", nargs="?", default="lot")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--demo-s", type=float, default=300.0)
    ap.add_argument("-o", "--out", default="docs/img/wvn.png")
    args = ap.parse_args(argv)

    import torch

    from chungus_bullet.perception.checkpoints import load_big_chungus
    from chungus_bullet.run.config import RunConfig
    from chungus_bullet.seeding import SeedTree
    from chungus_bullet.sim.classes import CLASSES_BY_ID
    from chungus_bullet.sim.presets import resolve_world
    from chungus_bullet.sim.simulator import SimConfig, Simulator
    from chungus_bullet.wvn.demo import demo_tour, run_demo
    from chungus_bullet.wvn.online import WvnPredictor
    from chungus_bullet.perception.backbone import get_backbone

    torch.set_num_threads(1)
    cfg = RunConfig(world=args.world, method="wvn-5min", seed=args.seed).updated({"wvn.demo_s": args.demo_s})
    spec = resolve_world(cfg.world)
    task = spec.task(None)
    frames: dict[int, object] = {}

    class Keeping(WvnPredictor):
        def observe(self, frame):
            n = len(self.graph.nodes)
            out = super().observe(frame)
            if len(self.graph.nodes) > n:
                frames[id(self.graph.nodes[-1])] = frame
            return out

    seeds = SeedTree(cfg.seed)
    pred = Keeping(cfg.wvn, get_backbone(cfg.perception.backbone), seeds.int_seed("wvn"))
    sim = Simulator(spec, SimConfig(max_speed=cfg.sim.max_speed), seed=seeds.int_seed("sim"))
    try:
        wc = cfg.wvn
        tour = demo_tour(spec, task, cfg.seed, 1.2 * wc.demo_s * wc.demo_speed)
        stats = run_demo(sim, pred, tour, task.start, wc.demo_s, wc.demo_speed, wc.demo_yaw_rate,
                         cfg.sim.control_dt, cfg.sim.perception_every)
    finally:
        sim.close()
    print(f"demonstration: {stats}")
    pred.learner.sync(0.0, force=True)
    live = [n for n in pred.graph.nodes if n.mask is not None and id(n) in frames]
    best = max(live, key=lambda n: int(np.isfinite(n.mask).sum()))
    frame = frames[id(best)]
    H, W = frame.rgb.shape[:2]
    trav, _ = pred.assess(frame, 0)
    conf = pred.confidence_image((H, W))
    model, note = load_big_chungus(None, print, cfg.perception.backbone)
    big = model.navigation_traversability(model.predict(frame.rgb), True)
    mask = cv2.resize(best.mask, (W, H), interpolation=cv2.INTER_NEAREST)
    rgb = cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR)
    over = rgb.copy()
    lab = np.isfinite(mask)
    over[lab] = (0.4 * over[lab] + 0.6 * colour(mask)[lab]).astype(np.uint8)
    seg_edges = cv2.resize(best.seg.astype(np.uint8), (W, H), interpolation=cv2.INTER_NEAREST)
    edge = cv2.Canny(seg_edges * 12, 1, 1) > 0
    over[edge] = (255, 255, 255)
    top = np.hstack([panel(over, f"camera, WVN segments + footprint labels ({lab.mean():.1%} of pixels)"),
                     panel(colour(trav), "WVN traversability")])
    mid = np.hstack([panel(colour(conf), "WVN confidence"), panel(colour(big), "Big CHUNGUS traversability")])
    bot = np.hstack([panel(colour(frame.traversability), "ground truth"), panel(rgb, "camera")])
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), np.vstack([top, mid, bot]))
    print(f"wrote {out}")

    # per class over the frames of the last 30 s of the demonstration, and the ground by distance
    rows: dict[str, list] = {}
    bands = {b: [0, 0.0, 0.0, 0] for b in ((0, 2), (2, 3), (3, 4), (4, 6))}
    obstacles = [0, 0]                       # solid-object pixels within 6 m, of them below LETHAL
    SOLID_IDS = [c.id for c in CLASSES_BY_ID.values() if c.kind == "object" and c.solid]
    for n in live:
        f = frames[id(n)]
        t, _ = pred.assess(f, 0)
        c = pred.confidence_image((H, W))
        near = np.isfinite(f.depth) & (f.depth < 6.0)
        ground = f.traversability >= 0.6
        for (lo, hi), r in bands.items():
            m = ground & (f.depth >= lo) & (f.depth < hi)
            r[0] += int(m.sum())
            r[1] += float(t[m].sum())
            r[2] += float(c[m].sum())
            r[3] += int((t[m] < LETHAL).sum())
        solid = near & np.isin(f.class_ids, SOLID_IDS)
        obstacles[0] += int(solid.sum())
        obstacles[1] += int((t[solid] < LETHAL).sum())
        for cid in np.unique(f.class_ids[near]):
            m = near & (f.class_ids == cid)
            r = rows.setdefault(CLASSES_BY_ID[int(cid)].name, [0, 0.0, 0.0, 0.0])
            k = int(m.sum())
            r[0] += k
            r[1] += float(f.traversability[m].sum())
            r[2] += float(t[m].sum())
            r[3] += float(c[m].sum())
    print(f"{'class (pixels within 6 m)':28s} {'pixels':>8s} {'truth':>6s} {'WVN':>6s} {'conf':>6s}")
    for name, (k, g, t, c) in sorted(rows.items(), key=lambda kv: -kv[1][0]):
        print(f"{name:28s} {k:8d} {g / k:6.2f} {t / k:6.2f} {c / k:6.2f}")
    print(f"{'ground (truth >= 0.6) at depth':30s} {'pixels':>8s} {'WVN':>6s} {'conf':>6s} {'< 0.2':>6s}")
    for (lo, hi), (k, t, c, low) in bands.items():
        if k:
            print(f"{lo:g}-{hi:g} m{'':25s} {k:8d} {t / k:6.2f} {c / k:6.2f} {low / k:6.1%}")
    if obstacles[0]:
        print(f"{'solid objects within 6 m':30s} {obstacles[0]:8d} {'':6s} {'':6s} {obstacles[1] / obstacles[0]:6.1%}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
