"""WVN beside Big CHUNGUS after WVN's demonstration in a world: a picture and a band table.

    chungus-bullet inspect wvn lot --seed 0 -o docs/img/wvn.png

Runs the WVN (5 min) teleoperation tour (wvn/demo.py) as an episode would, with WVN learning
online, takes the demonstration's mission node whose footprint labels cover the most pixels, and
draws: the frame with the footprint labels WVN projected into it, WVN's traversability and
confidence, Big CHUNGUS's traversability (the shipped head) and the ground truth. Prints, per
class seen within 6 m in the mission nodes' frames, the mean of each; per distance band, WVN's
mean on free ground and the share below the controller's lethal 0.2; and that share on solid
objects.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from ..errors import UserError

LETHAL = 0.2          # the controller treats traversability below this as an obstacle
BANDS = ((0, 2), (2, 3), (3, 4), (4, 6))     # [m] of camera depth
NEAR_M = 6.0


def colour(t: np.ndarray) -> np.ndarray:
    """Traversability -> BGR, red 0 -> yellow -> green 1 (NaN as 0)."""
    t = np.clip(np.nan_to_num(t, nan=0.0), 0, 1)
    return (np.stack([np.zeros_like(t), np.clip(2 * t, 0, 1), np.clip(2 * (1 - t), 0, 1)], -1) * 255).astype(np.uint8)


def panel(img_bgr: np.ndarray, title: str) -> np.ndarray:
    import cv2

    out = cv2.resize(img_bgr, (424, 240), interpolation=cv2.INTER_AREA)
    bar = np.full((30, out.shape[1], 3), 30, np.uint8)
    cv2.putText(bar, title, (8, 21), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    return np.vstack([bar, out])


def demonstrate(world: str, seed: int, demo_s: float | None):
    """(config, predictor, {node id: frame}, demonstration stats): WVN's demonstration in `world`
    as a WVN (5 min) episode with this seed runs it, the frame of each mission node kept."""
    from ..envs.jackal_nav import JackalNavEnv
    from ..perception.backbone import get_backbone
    from ..run.config import RunConfig
    from ..seeding import SeedTree
    from ..sim.presets import resolve_world
    from ..wvn.demo import demo_tour, run_demo
    from ..wvn.online import WvnPredictor

    cfg = RunConfig(world=world, method="wvn-5min", seed=seed)
    if demo_s is not None:
        cfg = cfg.updated({"wvn.demo_s": demo_s})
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

    seeds, pc, sc, wc = SeedTree(cfg.seed), cfg.perception, cfg.sim, cfg.wvn
    pred = Keeping(wc, get_backbone(pc.backbone, **pc.backbone_options()), seeds.int_seed("wvn"))
    env = JackalNavEnv(world_spec=spec, config=cfg, sensors={"camera": sc.perception_every})
    try:
        env.reset(seed=cfg.seed)
        tour = demo_tour(spec, task, cfg.seed, 1.2 * wc.demo_s * wc.demo_speed)
        stats = run_demo(env, pred, tour, wc.demo_s, wc.demo_speed, wc.demo_yaw_rate)
    finally:
        env.close()
    pred.learner.sync(0.0, force=True)
    return cfg, pred, frames, stats


def draw(path: Path, cfg, pred, node, frame) -> Path:
    """The picture of one mission node's frame: labels | WVN, confidence | Big CHUNGUS, truth | camera."""
    import cv2

    from ..perception.checkpoints import load_big_chungus

    H, W = frame.rgb.shape[:2]
    trav, _ = pred.assess(frame, 0)
    conf = pred.confidence_image((H, W))
    model, _ = load_big_chungus(None, print, cfg.perception.backbone, cfg.perception.backbone_options())
    big = model.navigation_traversability(model.predict(frame.rgb), True)
    mask = cv2.resize(node.mask, (W, H), interpolation=cv2.INTER_NEAREST)
    rgb = cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR)
    over = rgb.copy()
    lab = np.isfinite(mask)
    over[lab] = (0.4 * over[lab] + 0.6 * colour(mask)[lab]).astype(np.uint8)
    seg = cv2.resize(node.seg.astype(np.uint8), (W, H), interpolation=cv2.INTER_NEAREST)
    over[cv2.Canny(seg * 12, 1, 1) > 0] = (255, 255, 255)
    top = np.hstack([panel(over, f"camera, WVN segments + footprint labels ({lab.mean():.1%} of pixels)"),
                     panel(colour(trav), "WVN traversability")])
    mid = np.hstack([panel(colour(conf), "WVN confidence"), panel(colour(big), "Big CHUNGUS traversability")])
    bot = np.hstack([panel(colour(frame.traversability), "ground truth"), panel(rgb, "camera")])
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), np.vstack([top, mid, bot])):
        raise UserError(f"{path}: cannot write the picture (a .png path in a writable folder?)")
    return path


def tally(pred, frames: list) -> tuple[dict, dict, list]:
    """Over `frames`: per class within 6 m [pixels, truth sum, WVN sum, confidence sum]; per depth
    band on free ground (truth >= 0.6) [pixels, WVN sum, confidence sum, pixels below LETHAL];
    solid-object pixels within 6 m [all, below LETHAL]."""
    from ..sim.classes import CLASSES_BY_ID

    solid_ids = [c.id for c in CLASSES_BY_ID.values() if c.kind == "object" and c.solid]
    classes: dict[str, list] = {}
    bands = {b: [0, 0.0, 0.0, 0] for b in BANDS}
    solid = [0, 0]
    for f in frames:
        t, _ = pred.assess(f, 0)
        c = pred.confidence_image(f.depth.shape)
        near = np.isfinite(f.depth) & (f.depth < NEAR_M)
        ground = f.traversability >= 0.6
        for (lo, hi), r in bands.items():
            m = ground & (f.depth >= lo) & (f.depth < hi)
            r[0] += int(m.sum())
            r[1] += float(t[m].sum())
            r[2] += float(c[m].sum())
            r[3] += int((t[m] < LETHAL).sum())
        s = near & np.isin(f.class_ids, solid_ids)
        solid[0] += int(s.sum())
        solid[1] += int((t[s] < LETHAL).sum())
        for cid in np.unique(f.class_ids[near]):
            m = near & (f.class_ids == cid)
            r = classes.setdefault(CLASSES_BY_ID[int(cid)].name, [0, 0.0, 0.0, 0.0])
            r[0] += int(m.sum())
            r[1] += float(f.traversability[m].sum())
            r[2] += float(t[m].sum())
            r[3] += float(c[m].sum())
    return classes, bands, solid


def print_tally(classes: dict, bands: dict, solid: list, out) -> None:
    print(f"{'class (pixels within 6 m)':28s} {'pixels':>8s} {'truth':>6s} {'WVN':>6s} {'conf':>6s}", file=out)
    for name, (k, g, t, c) in sorted(classes.items(), key=lambda kv: -kv[1][0]):
        print(f"{name:28s} {k:8d} {g / k:6.2f} {t / k:6.2f} {c / k:6.2f}", file=out)
    print(f"{'ground (truth >= 0.6) at depth':30s} {'pixels':>8s} {'WVN':>6s} {'conf':>6s} {'< 0.2':>6s}", file=out)
    for (lo, hi), (k, t, c, low) in bands.items():
        if k:
            print(f"{lo:g}-{hi:g} m{'':25s} {k:8d} {t / k:6.2f} {c / k:6.2f} {low / k:6.1%}", file=out)
    if solid[0]:
        print(f"{'solid objects within 6 m':30s} {solid[0]:8d} {'':6s} {'':6s} {solid[1] / solid[0]:6.1%}", file=out)


def wvn_report(world: str, seed: int = 0, demo_s: float | None = None, picture="wvn.png", out=None) -> dict:
    """Run the demonstration, write the picture, print the tables; (classes, bands, solid) tallies."""
    from ..perception.train import torch_threads

    out = out or sys.stdout
    with torch_threads(1):
        cfg, pred, frames, stats = demonstrate(world, seed, demo_s)
        print(f"demonstration: {stats}", file=out)
        live = [n for n in pred.graph.nodes if n.mask is not None and id(n) in frames]
        if not live:
            raise UserError(f"WVN's demonstration in {world} (seed {seed}, {cfg.wvn.demo_s:g} s) labelled no "
                            "image: give it more time (--demo-s)")
        best = max(live, key=lambda n: int(np.isfinite(n.mask).sum()))
        path = draw(Path(picture), cfg, pred, best, frames[id(best)])
        print(f"wrote {path}", file=out)
        classes, bands, solid = tally(pred, [frames[id(n)] for n in live])
    print_tally(classes, bands, solid, out)
    return {"classes": classes, "bands": bands, "solid": solid, "demo": stats}
