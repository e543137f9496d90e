"""Big CHUNGUS without a given checkpoint: generate a labelled dataset from the preset worlds and
train the head offline on all of it (paper Sec. IV: "trained offline on labelled images
from all worlds"; the paper used 4858 images, here a CPU-sized set).

    path = train_big_chungus("~/.cache/chungus-bullet/big_chungus.pt", log=print)

Images: camera frames at poses along each preset task's ground-truth route (sim/planner.py,
A* on the ground truth) with random lateral offsets and heading noise, plus poses anywhere in the
world. Labels: per image `intra_pairs` pixel pairs and `cross_pairs` pairs against a random
earlier image, answered from the ground-truth traversability (the oracle's rule: equal within
0.1); pixels are drawn class-balanced and half of each image's pairs join two classes, so thin
obstacles (curbs, parking blocks, rocks) and bad ground are as well covered as the ground. The
head is then trained from scratch once on every pair (HeadConfig with more steps), seeded and
deterministic.
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..labels import EQUAL_TOLERANCE, PairLabel, relation_from_values
from ..seeding import SeedTree


def _route_poses(spec, task, rng, n: int) -> list[tuple[float, float, float]]:
    from ..sim.planner import plan_grid, plan_route

    path = None
    try:
        path = plan_route(plan_grid(spec), task.route())
    except Exception:  # noqa: BLE001 - fall back to the straight route
        path = None
    pts = np.asarray(path if path is not None and len(path) > 1 else task.route(), float)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    poses = []
    for s in rng.uniform(0.0, cum[-1], n):
        k = int(np.clip(np.searchsorted(cum, s) - 1, 0, len(seg) - 1))
        a = (s - cum[k]) / max(seg[k], 1e-9)
        p = pts[k] + a * (pts[k + 1] - pts[k])
        heading = math.atan2(*(pts[k + 1] - pts[k])[::-1])
        lat = rng.normal(0.0, 1.5)
        p = p + lat * np.array([-math.sin(heading), math.cos(heading)])
        poses.append((float(p[0]), float(p[1]), float(heading + rng.normal(0.0, 0.6))))
    return poses


def _pick_pairs(rng, gt, cls, valid, n: int):
    """n pixel pairs (xa, ya, xb, yb) in `valid`. Pixels are drawn class-balanced (a class present
    in the image uniformly, then a pixel of it), so thin or small obstacles (curbs, parking blocks,
    rocks) are labelled as often as the ground; every other pair spans two classes."""
    ys, xs = np.nonzero(valid)
    if len(xs) < 2:
        return []
    c = cls[ys, xs]
    classes = np.unique(c)
    members = {int(k): np.nonzero(c == k)[0] for k in classes}

    def draw(exclude=None):
        pool = [k for k in members if k != exclude] or list(members)
        k = pool[int(rng.integers(len(pool)))]
        idx = members[k]
        return int(idx[rng.integers(len(idx))])

    out = []
    for k in range(n):
        i = draw()
        j = draw(exclude=int(c[i])) if k % 2 == 1 else draw()
        out.append((int(xs[i]), int(ys[i]), int(xs[j]), int(ys[j])))
    return out


def train_big_chungus(path, worlds=("forest", "warehouse", "lot", "dark_lot"), images_per_task: int = 40,
                      images_anywhere: int = 10, intra_pairs: int = 24, cross_pairs: int = 8, seed: int = 0,
                      renderer: str = "auto", steps: int = 1500, log: Callable[[str], None] = print,
                      backbone: str = "auto") -> Path:
    """Generate the dataset, train the head, save the checkpoint at `path`; returns the path."""
    from ..sim.presets import resolve_world
    from ..sim.simulator import SimConfig, Simulator
    from .backbone import get_backbone
    from .cache import FeatureCache
    from .head import HeadConfig
    from .model import TraversabilityModel

    t0 = time.perf_counter()
    seeds = SeedTree(seed)
    model = TraversabilityModel(get_backbone(backbone), HeadConfig(steps=steps), seed=seeds.int_seed("big/head"))
    cache = FeatureCache()
    known: list[tuple[str, object, np.ndarray, np.ndarray]] = []     # id, feats, gt, valid
    n_images = n_labels = 0
    for w in worlds:
        spec = resolve_world(w)
        rng = seeds.generator(f"big/poses/{w}")
        poses = []
        for task in spec.tasks:
            poses += _route_poses(spec, task, rng, images_per_task)
        xmin, ymin, xmax, ymax = spec.bounds
        poses += [(float(rng.uniform(xmin + 2, xmax - 2)), float(rng.uniform(ymin + 2, ymax - 2)),
                   float(rng.uniform(-math.pi, math.pi))) for _ in range(images_anywhere)]
        with Simulator(spec, SimConfig(renderer=renderer), seed=seeds.int_seed(f"big/sim/{w}")) as sim:
            for k, pose in enumerate(poses):
                frame = sim.camera_at(pose)
                valid = ~frame.sky & (frame.depth > 0.3)
                valid[:8], valid[-8:], valid[:, :8], valid[:, -8:] = False, False, False, False
                if valid.mean() < 0.2 or np.median(frame.depth[valid]) < 0.6:
                    continue                                   # inside or against an object
                image = f"{w}-{k:04d}"
                feats = model.features(frame.rgb)
                gt = frame.traversability
                cls = frame.class_ids
                prng = seeds.generator(f"big/pairs/{image}")
                for xa, ya, xb, yb in _pick_pairs(prng, gt, cls, valid, intra_pairs):
                    t = relation_from_values(float(gt[ya, xa]), float(gt[yb, xb]), EQUAL_TOLERANCE)
                    model.add_label(cache, PairLabel(image, xa, ya, image, xb, yb, t), feats)
                    n_labels += 1
                if known:
                    for _ in range(cross_pairs):
                        oid, ofeats, ogt, ovalid = known[int(prng.integers(len(known)))]
                        ys, xs = np.nonzero(valid)
                        oys, oxs = np.nonzero(ovalid)
                        i, j = int(prng.integers(len(xs))), int(prng.integers(len(oxs)))
                        xa, ya, xb, yb = int(xs[i]), int(ys[i]), int(oxs[j]), int(oys[j])
                        t = relation_from_values(float(gt[ya, xa]), float(ogt[yb, xb]), EQUAL_TOLERANCE)
                        model.add_label(cache, PairLabel(image, xa, ya, oid, xb, yb, t), feats, ofeats)
                        n_labels += 1
                known.append((image, feats, gt, valid))
                if len(known) > 64:                      # bound memory: keep recent images for cross pairs
                    known.pop(int(prng.integers(len(known) - 1)))
                n_images += 1
        log(f"big-chungus dataset: {w}: {n_images} images, {n_labels} labels so far "
            f"({time.perf_counter() - t0:.0f} s)")
    stats = model.retrain(cache)
    path = Path(path).expanduser()
    model.save(path)
    log(f"big-chungus: trained on {n_images} images / {n_labels} pair labels "
        f"({stats.pairs} pairs, {time.perf_counter() - t0:.0f} s), saved {path}")
    return path
