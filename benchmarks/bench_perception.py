#!/usr/bin/env python
"""Perception benchmark: per-stage tables, medians of several runs, variants alternated.

    .venv/bin/python benchmarks/bench_perception.py [--repeats 15] [--worlds lot,forest,warehouse]
        [--no-deferred] [--deferred-frames 4] [--no-predict] [--no-accuracy] [--no-alternatives] [--no-training] [--dataset DIR]
        [--train-repeats 7] [--episode WORLDS] [--episode-s 60]

The machine is shared and absolute times swing by +-20% or more, so every table runs its
variants in turn (one repeat of each, then the next repeat): the ratios in a row are measured
under the same load. The header prints the load average.

0. One prediction as an episode makes it now, per path (the default backbone, DINOv2 with random
   weights): the backbone forward, the JBU plan, the traversability and the novelty evaluated at
   the pixels the map reads (rendered lot frames, the map built along the drive), the total and
   the whole-frame prediction it replaced, alternated; each total / the backbone forward.
1. One whole-frame prediction at 240x424 as an episode ran it before the deferred prediction (torch
   at 1 thread, the prediction split across the perception workers, perception/workers.py), per
   stage, for the default backbone
   (embedded-geo: unchanged, bit-identical) and DINOv2 ViT-S/14 with random weights (the same
   FLOPs as the real ones): "before" is the pipeline as it was before issue 29 (fp32 ViT in one
   pass, then the JBU plan, the 128-D hidden layer through all four JBU stages), "after" the
   current default (bf16 ViT where the CPU has native bf16, beside the plan; the head's logit
   through the last JBU stage). Stages overlap (the plan runs beside
   the backbone), so the parts do not add up to the total.
2. Accuracy of the adopted approximations against the exact fp32 path, on rendered frames of
   --worlds (or synthetic scenes with --worlds none): traversability max / mean / p99 abs diff,
   novelty and class token relative error. The head is trained on sparse ground-truth pairs.
3. Alternatives measured and not adopted (DINOv2): int8 dynamic quantization of the ViT's Linear
   layers, the ViT on two torch threads, an aspect-kept 224x392 input (16x28 grid), and the default
   path with last_stage="logit".
4. HiL retrain (30 images x 2 pairs), training on the 4000-image split (--dataset's cached pixel
   features, else a synthetic cache of the same size) and a novelty query (4000-entry index).
5. --episode WORLDS: one CHUNGUS episode per backbone per world (oracle annotator, --episode-s of
   driving, a fresh `chungus-bullet run` process each), its per-call stage times (render,
   perception, mapping, control, physics) and its real-time factor. DINOv2 runs from a random
   checkpoint in a temporary torch hub cache, twice: with the settings configs/paper.toml uses
   (fp32 ViT, the 128-D hidden layer through every JBU stage: the numerics before issue 29) and
   with the defaults.
"""
from __future__ import annotations

import argparse
import copy
import os
import statistics
import sys
import tempfile
import time
import warnings
from contextlib import contextmanager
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


def alternated(fns: dict, repeats: int, warmup: int = 1, clock=time.perf_counter) -> dict:
    """Median seconds of each callable, run in turn (one call of each per round). clock
    time.thread_time: this thread's CPU time (with one perception worker: all of the work),
    which a loaded machine inflates far less than the wall clock."""
    for _ in range(warmup):
        for f in fns.values():
            f()
    ts = {k: [] for k in fns}
    for _ in range(repeats):
        for k, f in fns.items():
            t0 = clock()
            f()
            ts[k].append(clock() - t0)
    return {k: statistics.median(v) for k, v in ts.items()}


@contextmanager
def split_workers(n: int):
    """The prediction split across `n` threads (perception.workers) in the block."""
    from chungus_bullet.perception.workers import using
    with using(n):
        yield


@contextmanager
def torch_threads(n: int):
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def ms(sec: float) -> str:
    return f"{sec * 1000:8.1f}"


def table(title: str, cols: list[str], rows: list[tuple[str, list, str]]) -> None:
    print(f"\n{title}")
    w = max(len(r[0]) for r in rows) + 2
    print(f"{'stage':{w}s}" + "".join(f"{c:>16s}" for c in cols) + "  note")
    for name, vals, note in rows:
        cells = "".join(f"{v:>16s}" if isinstance(v, str) else f"{ms(v):>14s}ms" for v in vals)
        print(f"{name:{w}s}{cells}  {note}")


# ------------------------------------------------------------------------------------------ 1
class Before:
    """The DINOv2 pipeline as it was before issue 29, from today's pieces: fp32 ViT in one pass
    (no split), then the JBU plan (not beside it), the 128-D hidden layer through every stage."""

    def __init__(self, model):
        self.m = model

    def backbone(self, r224):
        with split_workers(1):
            return self.m.backbone(r224)

    def features(self, rgb):
        from chungus_bullet.perception.model import ImageFeatures
        m = self.m
        r224 = m.backbone.prepare(rgb)
        coarse = self.backbone(r224)
        guide = torch.from_numpy(r224).permute(2, 0, 1).float().div_(255.0)
        return ImageFeatures(coarse, m.upsampler.plan(guide, tuple(coarse.grid.shape[-2:])), tuple(rgb.shape[:2]))

    def predict(self, rgb):
        return self.m.predict_features(self.features(rgb))


def stage_fns(m, rgb, before: Before | None = None) -> dict:
    r224 = m.backbone.prepare(rgb)
    guide = torch.from_numpy(r224).permute(2, 0, 1).float().div_(255.0)
    f = (before or m).features(rgb)
    shape = tuple(f.coarse.grid.shape[-2:])
    k = m._shared_stage(f)

    def both():          # DINOv2 after: one pass from the 64x64 stage (model._both_from_stage)
        if k is not None:
            return m._both_from_stage(f, k)
        return m._traversability_grid(f), m._novelty_grid(f)

    def nograd(fn):
        def g():
            with torch.no_grad():
                return fn()
        return g

    return {
        "network input (area resize)": lambda: m.backbone.prepare(rgb),
        "backbone forward": (lambda: before.backbone(r224)) if before else (lambda: m.backbone(r224)),
        "JBU plan (weights of every stage)": lambda: m.upsampler.plan(guide, shape),
        "features (backbone, plan)": lambda: (before or m).features(rgb),
        "traversability (head + JBU)": nograd(lambda: m._traversability_grid(f)),
        "novelty (reconstruction error)": nograd(lambda: m._novelty_grid(f)),
        "both maps, as predict makes them": nograd(both),
        "predict, given features": lambda: m.predict_features(f),
        "predict (full)": lambda: (before or m).predict(rgb),
    }


def section_predict(rgb, repeats: int) -> None:
    from chungus_bullet.perception.backbone import EmbeddedGeoBackbone
    from chungus_bullet.perception.dinov2 import DinoV2Backbone
    from chungus_bullet.perception.model import TraversabilityModel
    from chungus_bullet.perception.workers import n_workers

    geo = TraversabilityModel(EmbeddedGeoBackbone(), seed=0)
    dino_old = TraversabilityModel(DinoV2Backbone.random(0, precision="fp32"), seed=0, last_stage="hidden")
    dino = TraversabilityModel(DinoV2Backbone.random(0), seed=0)
    variants = {"geo": stage_fns(geo, rgb), "dino before": stage_fns(dino_old, rgb, Before(dino_old)),
                "dino after": stage_fns(dino, rgb)}
    res = {}
    with torch_threads(1):
        for stage in variants["geo"]:
            t = alternated({k: v[stage] for k, v in variants.items()}, repeats)
            res[stage] = t
    rows = []
    for stage, t in res.items():
        note = f"{t['dino before'] / t['dino after']:.2f}x" if stage != "network input (area resize)" else ""
        rows.append((stage, [t["geo"], t["dino before"], t["dino after"]], note))
    p = res["predict (full)"]
    rows.append(("rate (full predict)", [f"{1 / p['geo']:.1f} Hz", f"{1 / p['dino before']:.1f} Hz",
                                         f"{1 / p['dino after']:.1f} Hz"], "goal: DINOv2 >= 7.7 Hz"))
    table(f"1. one prediction at 240x424 as in an episode: torch 1 thread, {n_workers()} perception workers "
          f"(DINOv2 precision {dino.backbone.precision})",
          ["embedded-geo", "DINOv2 before", "DINOv2 after"], rows)


# ------------------------------------------------------------------------------------------ 0
def map_reads(world: str = "lot", frames: int = 4):
    """(name, rgb, ground truth, pixels the map reads) of rendered frames along `world`'s drive,
    the map built as an episode builds it (MapConfig's defaults, update_depth every frame)."""
    from chungus_bullet.hil.commands import load_world_arg, world_frames
    from chungus_bullet.nav.elevation import ElevationMap, MapConfig
    spec = load_world_arg(world)
    emap = ElevationMap(MapConfig(bounds=tuple(spec.bounds)))
    out = []
    for i, fr in world_frames(spec, frames=frames, frame_every=15):
        emap.update_depth(fr.depth, fr.K, fr.T_world_cam)
        out.append((f"{world}{i}", fr.rgb, fr.traversability, emap.trav_reads(fr.depth, fr.K, fr.T_world_cam).pixels))
    return out


def section_deferred(frames, repeats: int) -> None:
    """Per path, a prediction as an episode makes it now - the backbone and JBU plan, then the
    traversability and novelty evaluated at the pixels the map reads (perception/pointwise.py) -
    beside the whole-frame prediction it replaces, alternated; total / backbone forward. Then how
    far the deferred outputs are from the whole frame's at those pixels (a head trained on the
    frames' ground-truth pairs)."""
    from chungus_bullet.perception.backbone import get_backbone
    from chungus_bullet.perception.dinov2 import DinoV2Backbone
    from chungus_bullet.perception.model import TraversabilityModel
    from chungus_bullet.perception.workers import n_workers

    paths = {f"default ({get_backbone('auto').name})": TraversabilityModel(get_backbone("auto"), seed=0),
             "DINOv2 ViT-S/14": TraversabilityModel(DinoV2Backbone.random(0), seed=0)}
    for label, m in paths.items():
        res, cpu = {}, {}
        with torch_threads(1):
            for _, rgb, _, px in frames:
                r224 = m.backbone.prepare(rgb)
                guide = torch.from_numpy(r224).permute(2, 0, 1).float().div_(255.0)
                f = m.features(rgb)
                shape = tuple(f.coarse.grid.shape[-2:])
                fns = {
                    "backbone forward": lambda: m.backbone(r224),
                    "JBU plan (beside the backbone)": lambda: m.upsampler.plan(guide, shape, eager=-1),
                    "features (backbone, plan)": lambda: m.features(rgb),
                    "traversability at the map's pixels": lambda: m.predict_deferred(f)._traversability_at(px),
                    "novelty at the map's pixels": lambda: m.predict_deferred(f)._novelty_at(px),
                    "both at the map's pixels": lambda: m.predict_deferred(f).at(px),
                    "after: predict as the map reads it": lambda: m.predict_deferred(m.features(rgb)).at(px),
                    "before: predict, the whole frame": lambda: m.predict(rgb),
                }
                with torch.no_grad():
                    t = alternated(fns, repeats)
                    with split_workers(1):
                        c = alternated(fns, repeats, clock=time.thread_time)
                for k in t:
                    res.setdefault(k, []).append(t[k])
                    cpu.setdefault(k, []).append(c[k])
        t = {k: statistics.median(v) for k, v in res.items()}
        c = {k: statistics.median(v) for k, v in cpu.items()}
        after, before = "after: predict as the map reads it", "before: predict, the whole frame"
        rows = [(k, [t[k], c[k]], f"{t[k] / t['backbone forward']:.2f}x / {c[k] / c['backbone forward']:.2f}x forward"
                 if k in (after, before) else "") for k in t]
        rows.append(("before / after", [f"{t[before] / t[after]:.2f}x", f"{c[before] / c[after]:.2f}x"], ""))
        npx = int(statistics.median([f[3].size for f in frames]))
        table(f"0. {label}: one prediction as an episode makes it (torch 1 thread, {n_workers()} perception "
              f"workers; {len(frames)} rendered lot frames, median {npx} pixels read by the map; "
              f"medians of {repeats} alternated runs per frame, median over frames)",
              [f"wall, {n_workers()} workers", "CPU, 1 worker"], rows)
    rows = []
    with torch_threads(1):
        for label, m in paths.items():
            trained(m, [f[:3] for f in frames])
            dt, dn, dv = [], [], []
            for _, rgb, _, px in frames:
                f = m.features(rgb)
                full = m.predict_features(f)
                trav, nov = m.predict_deferred(f).at(px)
                dt.append(np.abs(trav - full.traversability.reshape(-1)[px]))
                ref = full.novelty.reshape(-1)[px]
                dn.append(float(np.abs(nov - ref).max() / max(float(ref.mean()), 1e-12)))
                nav = m.navigation_deferred(m.predict_deferred(f)).at(px)
                dv.append(np.abs(nav - m.navigation_traversability(full).reshape(-1)[px]))
            d, v = np.concatenate(dt), np.concatenate(dv)
            rows.append((label, [f"{d.max():.1e}", f"{d.mean():.1e}", f"{np.percentile(d, 99):.1e}", f"{max(dn):.1e}",
                                 f"{v.max():.1e}"], ""))
    table("0b. the deferred prediction against the whole frame at the map's pixels (trained heads)",
          ["trav max", "trav mean", "trav p99", "novelty rel", "fused max"], rows)


# ------------------------------------------------------------------------------------------ 2
def frames_for(worlds: str, per_world: int = 3):
    """(name, rgb, ground truth) of rendered frames along each world's scripted drive."""
    if worlds in ("", "none"):
        from tests.perception.synth import scene
        return [(f"synth{s}", *scene(s)[:2]) for s in range(6)]
    from chungus_bullet.hil.commands import load_world_arg, world_frames
    out = []
    for w in worlds.split(","):
        spec = load_world_arg(w)
        for i, fr in world_frames(spec, frames=per_world, frame_every=15):
            out.append((f"{w}{i}", fr.rgb, fr.traversability))
    return out


def trained(model, frames, pairs: int = 8, seed: int = 0):
    from chungus_bullet.labels import PairLabel, relation_from_values
    from chungus_bullet.perception.cache import FeatureCache
    rng = np.random.default_rng(seed)
    cache = FeatureCache()
    for name, rgb, gt in frames:
        f = model.features(rgb)
        ground = np.argwhere(gt > 0.05)
        ground = ground if len(ground) > 10 else np.argwhere(np.ones_like(gt, bool))
        for _ in range(pairs):
            (ya, xa) = ground[rng.integers(0, len(ground))]
            yb, xb = rng.integers(0, gt.shape[0]), rng.integers(0, gt.shape[1])
            model.add_label(cache, PairLabel(name, int(xa), int(ya), name, int(xb), int(yb),
                                             relation_from_values(gt[ya, xa], gt[yb, xb])), f)
    model.retrain(cache)
    return model


def drift(ref_model, model, frames) -> list:
    dt, dn, dc = [], [], []
    for _, rgb, _ in frames:
        a, b = ref_model.predict(rgb), model.predict(rgb)
        dt.append(np.abs(a.traversability - b.traversability))
        dn.append(float(np.abs(a.novelty - b.novelty).mean() / max(float(a.novelty.mean()), 1e-12)))
        dc.append(float(np.linalg.norm(a.class_token - b.class_token) / np.linalg.norm(a.class_token)))
    d = np.stack(dt)
    return [f"{d.max():.4f}", f"{d.mean():.5f}", f"{np.percentile(d, 99):.4f}", f"{100 * (d > 0.1).mean():.2f}%",
            f"{max(dn):.2e}", f"{max(dc):.2e}"]


def section_accuracy(frames, what: str) -> None:
    from chungus_bullet.perception.backbone import EmbeddedGeoBackbone
    from chungus_bullet.perception.dinov2 import DinoV2Backbone
    from chungus_bullet.perception.head import HIL_HEAD_CONFIG
    from chungus_bullet.perception.model import TraversabilityModel

    def dino(precision, last):
        return TraversabilityModel(DinoV2Backbone.random(0, precision=precision), HIL_HEAD_CONFIG, seed=0, last_stage=last)

    with torch_threads(1):
        ref = trained(dino("fp32", "hidden"), frames)
        sd = ref.state_dict()
        rows = []
        for label, precision, last in (("DINOv2 bf16 ViT", "bf16", "hidden"),
                                       ("DINOv2 logit through last stage", "fp32", "logit"),
                                       ("DINOv2 both (the default)", "auto", "auto")):
            m = dino(precision, last)
            m.load_state_dict(sd)
            rows.append((label, drift(ref, m, frames), ""))
        q = dino("fp32", "hidden")
        q.load_state_dict(sd)
        q.backbone.model = quantized(q.backbone.model)
        rows.append(("DINOv2 int8 dynamic ViT (not adopted)", drift(ref, q, frames), ""))
        geo_ref = trained(TraversabilityModel(EmbeddedGeoBackbone(), HIL_HEAD_CONFIG, seed=0), frames)
        g = TraversabilityModel(geo_ref.backbone, HIL_HEAD_CONFIG, seed=0, last_stage="logit")
        g.load_state_dict(geo_ref.state_dict())
        rows.append(("embedded-geo logit through last stage (not adopted)", drift(geo_ref, g, frames), ""))
    table(f"2. drift against the exact fp32 path ({what}; a head trained on sparse ground-truth pairs)",
          ["trav max", "trav mean", "trav p99", "px > 0.1", "novelty rel", "token rel"], rows)


def quantized(vit):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return torch.ao.quantization.quantize_dynamic(copy.deepcopy(vit), {torch.nn.Linear}, dtype=torch.qint8)


# ------------------------------------------------------------------------------------------ 3
def section_alternatives(rgb, repeats: int) -> None:
    from chungus_bullet.perception.backbone import EmbeddedGeoBackbone
    from chungus_bullet.perception.dinov2 import ASPECT_INPUT, DinoV2Backbone
    from chungus_bullet.perception.model import TraversabilityModel

    fp32 = DinoV2Backbone.random(0, precision="fp32")
    bf16 = DinoV2Backbone.random(0, precision="bf16")
    int8 = DinoV2Backbone.random(0, precision="fp32")
    int8.model = quantized(int8.model)
    r224 = fp32.prepare(rgb)
    with torch_threads(1):
        with split_workers(1):
            t = alternated({"fp32": lambda: fp32(r224), "bf16": lambda: bf16(r224), "int8": lambda: int8(r224)}, repeats)
        rows = [("ViT forward at 224, one pass, 1 thread", [t["fp32"], t["bf16"], t["int8"]],
                 f"bf16 {t['fp32'] / t['bf16']:.2f}x, int8 {t['fp32'] / t['int8']:.2f}x of fp32")]

    def one_thread():
        with split_workers(1), torch_threads(1):
            return bf16(r224)

    def two_threads():
        with split_workers(1), torch_threads(2):
            return bf16(r224)

    t = alternated({"one": one_thread, "two": two_threads}, repeats)
    rows.append(("bf16 ViT: 1 torch thread / 2 torch threads", [t["one"], t["two"], ""],
                 f"2 threads {t['one'] / t['two']:.2f}x of 1"))
    dino = TraversabilityModel(bf16, seed=0)
    wide = TraversabilityModel(DinoV2Backbone.random(0, input_shape=ASPECT_INPUT), seed=0)
    geo = TraversabilityModel(EmbeddedGeoBackbone(), seed=0)
    geo_logit = TraversabilityModel(geo.backbone, seed=0, last_stage="logit")
    with torch_threads(1):
        t = alternated({"sq": lambda: dino.predict(rgb), "wide": lambda: wide.predict(rgb),
                        "geo": lambda: geo.predict(rgb), "geo_logit": lambda: geo_logit.predict(rgb)}, repeats)
    rows.append(("DINOv2 predict: 224x224 / 224x392 input (16x28)", [t["sq"], t["wide"], ""],
                 f"aspect kept costs {t['wide'] / t['sq']:.2f}x"))
    rows.append(("embedded-geo predict: exact / logit last stage", [t["geo"], t["geo_logit"], ""],
                 f"{t['geo'] / t['geo_logit']:.2f}x; not adopted (numerics of results/)"))
    table("3. alternatives (1 torch thread unless said)", ["a", "b", "c"], rows)


# ------------------------------------------------------------------------------------------ 4
def section_training(args, repeats: int) -> None:
    from chungus_bullet.labels import PairLabel
    from chungus_bullet.perception.backbone import EmbeddedBackbone
    from chungus_bullet.perception.cache import FeatureCache
    from chungus_bullet.perception.head import HIL_HEAD_CONFIG, HeadConfig
    from chungus_bullet.perception.model import TraversabilityModel
    from chungus_bullet.perception.novelty import NoveltyIndex
    from chungus_bullet.perception.train import train_head
    from tests.perception.synth import scene

    rng = np.random.default_rng(0)
    emb = TraversabilityModel(EmbeddedBackbone(), seed=0)
    cache, feats, rows = FeatureCache(), [], []
    for i in range(30):
        fi = emb.features(scene(100 + i)[0])
        feats.append(fi)
        pts = rng.integers([0, 100], [424, 240], size=(2, 2))
        emb.add_label(cache, PairLabel(f"i{i}", *map(int, pts[0]), f"i{i}", *map(int, pts[1]), int(rng.integers(-1, 2))), fi)
        if i:
            j = int(rng.integers(0, i))
            q = rng.integers([0, 100], [424, 240], size=(2, 2))
            emb.add_label(cache, PairLabel(f"i{i}", *map(int, q[0]), f"i{j}", *map(int, q[1]), int(rng.integers(-1, 2))),
                          fi, feats[j])
    model = TraversabilityModel(EmbeddedBackbone(), HIL_HEAD_CONFIG, seed=0)
    rows.append((f"HiL retrain, 30 images / {len(cache)} pairs ({HIL_HEAD_CONFIG.steps} steps)",
                 [med(lambda: model.retrain(cache), max(5, repeats // 2))], "0.1 s floor"))
    from chungus_bullet.perception.backbone import get_backbone
    from chungus_bullet.perception.commands import cache_path

    default = get_backbone("auto")               # what `train` uses: embedded-geo without DINOv2 weights
    basis = default.basis
    big = None
    if args.dataset:
        p = cache_path(Path(args.dataset), "train", default)
        big = FeatureCache.load(p) if p.is_file() else None
        if big is None:
            print(f"({p} not found: a synthetic cache instead)")
    if big is not None:
        X, ia, ib, t = big.training_arrays()
        what = f"{default.name} dataset cache, {len(X)} px / {len(ia)} pairs"
    else:
        g = torch.Generator().manual_seed(0)
        X = (torch.randn(16000, basis.shape[1], generator=g) @ basis.T).numpy()
        ia, ib, t = rng.integers(0, 16000, 32000), rng.integers(0, 16000, 32000), rng.integers(-1, 2, 32000)
        what = f"synthetic in {default.name}'s span, 16000 px / 32000 pairs"
    cfg = HeadConfig()
    sec = med(lambda: train_head(X, ia, ib, t, cfg, 0, basis), args.train_repeats, 1)
    # what the training asks of the CPU: per step six GEMMs of P x H x (H or d + 1), i.e.
    # P H (2H + 4(d + 1)) multiply-adds (perception/train.py, the factored torch step)
    P, H, d = len(np.unique(np.concatenate([ia, ib]))), cfg.hidden, basis.shape[1]
    gflop = 2.0 * P * H * (2 * H + 4 * (d + 1)) * cfg.steps / 1e9
    rows.append((f"train on 4000-image split ({what}, {cfg.steps} steps)", [sec],
                 f"2 s floor; {gflop:.0f} GFLOP in the GEMMs = {gflop / sec:.0f} GFLOP/s"))
    a, b = torch.randn(2048, 2048), torch.randn(2048, 2048)
    best = min(med(lambda: a @ b, 1, 1) for _ in range(7))
    rows.append(("  this CPU: 2048^2 sgemm, best of 7", [best],
                 f"{2 * 2048 ** 3 / best / 1e9:.0f} GFLOP/s at {torch.get_num_threads()} threads: "
                 f"2 s would need {gflop / 2:.0f}"))
    idx = NoveltyIndex()
    idx.add(rng.normal(size=(4000, 384)).astype(np.float32))
    idx.threshold(2)
    qv = rng.normal(size=384).astype(np.float32)
    rows.append(("novelty query, 4000-entry index", [med(lambda: idx.is_novel(qv, 2.0), 200)], "1 ms floor"))
    table(f"4. training and novelty (torch {torch.get_num_threads()} threads)", ["median"], rows)


# ------------------------------------------------------------------------------------------ 5
def section_episode(worlds: str, timeout_s: float = 60.0) -> None:
    """Each episode is a fresh `chungus-bullet run` process, as a user runs it: in this process,
    after the sections above, the same episode ran 1.2x slower (torch's thread pools and caches
    as the benchmarks left them)."""
    import json
    import subprocess

    from chungus_bullet.perception.backbone import get_backbone
    from chungus_bullet.perception.dinov2 import DinoViTS14

    stages = ("render", "perception", "mapping", "control", "physics")
    default = get_backbone("auto").name
    # (label, method, backbone, extra settings)
    variants = ((f"CHUNGUS, {default} (default)", "chungus", default, {}),
                (f"Big CHUNGUS, {default}", "big-chungus", default, {}),
                ("CHUNGUS, DINOv2 before (fp32, whole frame)", "chungus", "dinov2-vits14",
                 {"perception.dinov2_precision": "fp32", "perception.last_stage": "hidden",
                  "perception.evaluate": "frame"}),
                ("CHUNGUS, DINOv2 (defaults)", "chungus", "dinov2-vits14", {}))
    cli = Path(sys.executable).with_name("chungus-bullet")
    for world in worlds.split(","):
        rows = []
        for label, method, backbone, extra in variants:
            with tempfile.TemporaryDirectory() as tmp:
                env = dict(os.environ)
                if backbone.startswith("dinov2"):            # random weights: the real ones' FLOPs
                    env["TORCH_HOME"] = tmp
                    ck = Path(tmp) / "hub" / "checkpoints"
                    ck.mkdir(parents=True)
                    torch.save(DinoViTS14().init_random(torch.Generator().manual_seed(0)).state_dict(),
                               ck / "dinov2_vits14_pretrain.pth")
                sets = {"perception.backbone": backbone, "limits.timeout_s": timeout_s, **extra}
                cmd = [str(cli), "run", "--world", world, "--method", method, "--annotator", "oracle",
                       "--seed", "0", "-o", str(Path(tmp) / "ep")]
                for k, v in sets.items():
                    cmd += ["--set", f"{k}={v}"]
                subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                res = Path(tmp) / "ep" / "result.json"
                if not res.is_file():
                    rows.append((label, [""] * (len(stages) + 1), "the episode wrote no result"))
                    continue
                r = json.loads(res.read_text())
            rows.append((f"{label}: ms per call", [r["stage_ms_per_call"].get(s, 0.0) / 1000 for s in stages]
                         + [f"RTF {r['real_time_factor']:.2f}"], f"{r['ticks']} ticks, {r['images_annotated']} asks"))
            rows.append((f"{label}: ms per tick", [r["stage_ms_per_tick"].get(s, 0.0) / 1000 for s in stages]
                         + [f"{r['stage_ms_per_tick'].get('total', 0.0):.1f} ms"], ""))
        table(f"5. one episode on {world} ({timeout_s:g} s of driving, oracle, seed 0; "
              "a fresh `run` process each)", list(stages) + ["episode"], rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--worlds", default="lot,forest,warehouse",
                    help="worlds whose rendered frames the accuracy table uses ('none': synthetic scenes)")
    ap.add_argument("--no-deferred", action="store_true", help="skip section 0")
    ap.add_argument("--deferred-frames", type=int, default=4, help="rendered lot frames of section 0")
    ap.add_argument("--no-predict", action="store_true", help="skip section 1")
    ap.add_argument("--no-accuracy", action="store_true")
    ap.add_argument("--no-alternatives", action="store_true")
    ap.add_argument("--no-training", action="store_true")
    ap.add_argument("--dataset", default=None, help="dataset folder with the default backbone's training cache "
                    "(cache_train_<signature>.npz, written by `train` / `campaign hdr`)")
    ap.add_argument("--train-repeats", type=int, default=7, help="runs of the 4000-image training (median)")
    ap.add_argument("--episode", default=None, metavar="WORLDS",
                    help="also run one CHUNGUS episode per backbone on each world (comma-separated)")
    ap.add_argument("--episode-s", type=float, default=60.0, help="the episodes' driving time")
    args = ap.parse_args(argv)
    from chungus_bullet.perception.dinov2 import bf16_supported
    from tests.perception.synth import scene

    print(f"perception benchmark: {os.cpu_count()} CPUs, native bf16 {bf16_supported()}, "
          f"load average {os.getloadavg()[0]:.1f}, medians of {args.repeats} alternated runs")
    rgb = scene(0)[0]
    if not args.no_deferred:
        section_deferred(map_reads("lot", args.deferred_frames), args.repeats)
    if not args.no_predict:
        section_predict(rgb, args.repeats)
    if not args.no_accuracy:
        section_accuracy(frames_for(args.worlds), "rendered frames of " + args.worlds if args.worlds != "none"
                         else "synthetic scenes")
    if not args.no_alternatives:
        section_alternatives(rgb, args.repeats)
    if not args.no_training:
        section_training(args, args.repeats)
    if args.episode:
        section_episode(args.episode, args.episode_s)
    print(f"\nload average at the end {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
