#!/usr/bin/env python
"""Perception benchmark: medians of several runs, printed as a table.

    .venv/bin/python tools/bench_perception.py [--repeats 20] [--threads N] [--dataset DIR] [--no-dinov2] [--train-repeats 7]

Rows: full predict at 240x424 (embedded and embedded-geo backbones; DINOv2 ViT-S/14 with random weights), their
parts, the prediction as an episode runs it (one torch thread) split across the perception workers or not, features_at, HiL retrain (30 images x 2 pairs), training on the 4000-image train split
(the dataset's cached pixel features with --dataset, else a synthetic cache of the same size:
16000 pixels, 32000 pairs) and a novelty query against a 4000-entry index.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import torch  # noqa: E402


def med(fn, repeats: int, warmup: int = 2) -> float:
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def med_alternating(fa, fb, repeats: int, warmup: int = 2) -> tuple[float, float]:
    """Medians of fa and fb run in turn (the same machine load for both)."""
    for _ in range(warmup):
        fa(), fb()
    ta, tb = [], []
    for _ in range(repeats):
        for fn, ts in ((fa, ta), (fb, tb)):
            t0 = time.perf_counter()
            fn()
            ts.append(time.perf_counter() - t0)
    return statistics.median(ta), statistics.median(tb)


def with_workers(n: int, fn, *args):
    from chungus_bullet.perception.workers import ENV
    before = os.environ.get(ENV)
    os.environ[ENV] = str(n)
    try:
        return fn(*args)
    finally:
        if before is None:
            del os.environ[ENV]
        else:
            os.environ[ENV] = before


def scene(seed: int) -> np.ndarray:
    from tests.perception.synth import scene as synth
    return synth(seed)[0]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    ap.add_argument("--dataset", default=None, help="dataset folder with cache_train_embedded.npz")
    ap.add_argument("--no-dinov2", action="store_true")
    ap.add_argument("--train-repeats", type=int, default=7, help="runs of the 4000-image training (median)")
    args = ap.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    from chungus_bullet.perception.backbone import EmbeddedBackbone, EmbeddedGeoBackbone
    from chungus_bullet.perception.dinov2 import DinoV2Backbone
    from chungus_bullet.perception.head import HIL_HEAD_CONFIG, HeadConfig
    from chungus_bullet.perception.train import train_head
    from chungus_bullet.perception.model import FeatureCache, TraversabilityModel
    from chungus_bullet.perception.novelty import NoveltyIndex

    R = args.repeats
    rows = []
    rgb = scene(0)
    emb = TraversabilityModel(EmbeddedBackbone(), seed=0)
    t = med(lambda: emb.predict(rgb), R)
    rows.append(("predict 240x424, embedded + JBU (full)", t, "10 Hz floor"))
    t_bb = med(lambda: emb.backbone(emb.backbone.prepare(rgb)), R)
    rows.append(("  embedded backbone (filter bank + token)", t_bb, ""))
    t_f = med(lambda: emb.features(rgb), R)
    rows.append(("  features (backbone + JBU weights)", t_f, ""))
    f = emb.features(rgb)
    rows.append(("  head + upsampling + novelty, given features", med(lambda: emb.predict_features(f), R), ""))
    xy = np.array([[10, 120], [200, 200], [300, 150], [400, 230]])
    rows.append(("features_at, 4 pixels", med(lambda: emb.features_at(f, xy), R), ""))
    geo = TraversabilityModel(EmbeddedGeoBackbone(), seed=0)
    rows.append(("predict 240x424, embedded-geo + JBU (full)", med(lambda: geo.predict(rgb), R), "10 Hz floor"))
    rows.append(("  embedded-geo backbone (filter bank + geometry net + token)",
                 med(lambda: geo.backbone(geo.backbone.prepare(rgb)), R), ""))
    # as in an episode: one torch thread, the prediction split across the perception workers
    # (perception/workers.py; bit-identical) or not - alternated, so both see the same machine
    from chungus_bullet.perception import workers
    n_split = workers.n_workers()
    threads_before = torch.get_num_threads()
    torch.set_num_threads(1)
    for name, m in (("embedded", emb), ("embedded-geo", geo)):
        t1, tn = med_alternating(lambda: with_workers(1, m.predict, rgb), lambda: with_workers(n_split, m.predict, rgb), R)
        rows.append((f"predict, {name}, 1 torch thread, not split", t1, "as in an episode before"))
        rows.append((f"predict, {name}, 1 torch thread, split across {n_split} workers", tn,
                     f"{t1 / tn:.2f}x; as in an episode"))
    torch.set_num_threads(threads_before)
    if not args.no_dinov2:
        dino = TraversabilityModel(DinoV2Backbone.random(0), seed=0)
        rows.append(("predict 240x424, DINOv2 ViT-S/14 (random weights) + JBU", med(lambda: dino.predict(rgb), max(5, R // 4)), ""))
        rows.append(("  DINOv2 forward at 224", med(lambda: dino.backbone(dino.backbone.prepare(rgb)), max(5, R // 4)), ""))

    # HiL retrain: 30 images x 2 pairs (1 intra + 1 cross), real features of synthetic scenes
    rng = np.random.default_rng(0)
    cache = FeatureCache()
    feats = []
    from chungus_bullet.labels import PairLabel
    for i in range(30):
        im = scene(100 + i)
        fi = emb.features(im)
        feats.append(fi)
        pts = rng.integers([0, 100], [424, 240], size=(2, 2))
        emb.add_label(cache, PairLabel(f"i{i}", *map(int, pts[0]), f"i{i}", *map(int, pts[1]), int(rng.integers(-1, 2))), fi)
        if i:
            j = int(rng.integers(0, i))
            q = rng.integers([0, 100], [424, 240], size=(2, 2))
            emb.add_label(cache, PairLabel(f"i{i}", *map(int, q[0]), f"i{j}", *map(int, q[1]), int(rng.integers(-1, 2))),
                          fi, feats[j])
    model = TraversabilityModel(EmbeddedBackbone(), HIL_HEAD_CONFIG, seed=0)
    rows.append((f"HiL retrain, 30 images / {len(cache)} pairs ({HIL_HEAD_CONFIG.steps} steps, as in HiL)",
                 med(lambda: model.retrain(cache), max(5, R // 2)), "0.1 s floor"))
    rows.append((f"  the same with {HeadConfig().steps} steps (offline training's count)",
                 med(lambda: model.retrain(cache, HeadConfig()), max(5, R // 2)), ""))

    # training on the 4000-image split
    big = None
    if args.dataset:
        p = Path(args.dataset) / "cache_train_embedded.npz"
        if p.is_file():
            big = FeatureCache.load(p)
    if big is not None:
        X, ia, ib, t = big.training_arrays()
        what = f"dataset cache, {len(X)} px / {len(ia)} pairs"
    else:
        g = torch.Generator().manual_seed(0)
        B = emb.backbone.basis
        X = (torch.randn(16000, B.shape[1], generator=g) @ B.T).numpy()
        ia = rng.integers(0, 16000, 32000)
        ib = rng.integers(0, 16000, 32000)
        t = rng.integers(-1, 2, 32000)
        what = "synthetic, 16000 px / 32000 pairs"
    basis = emb.backbone.basis
    rows.append((f"train on 4000-image split ({what})", med(lambda: train_head(X, ia, ib, t, HeadConfig(), 0, basis), args.train_repeats, 1),
                 "2 s floor"))

    idx = NoveltyIndex()
    idx.add(rng.normal(size=(4000, 384)).astype(np.float32))
    idx.threshold(2)
    q = rng.normal(size=384).astype(np.float32)
    rows.append(("novelty query, 4000-entry index", med(lambda: idx.is_novel(q, 2.0), 200), "1 ms floor"))

    load = os.getloadavg()[0]
    print(f"perception benchmark: torch threads {torch.get_num_threads()}, {os.cpu_count()} CPUs, "
          f"load average {load:.1f}, median of {R} runs")
    print(f"{'what':62s} {'median':>10s} {'rate':>9s}  note")
    for name, sec, note in rows:
        print(f"{name:62s} {sec * 1000:8.1f}ms {1.0 / sec:8.1f}/s  {note}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
