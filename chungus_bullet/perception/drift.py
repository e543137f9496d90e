"""Does a backbone read the same surface the same way near and far? (`chungus-bullet eval features`)

Arrays in, arrays out; the frames come from perception/feature_eval.py. The ground truth (class
ids, traversability) is used for scoring only. Every figure is computed on the backbone's own
coarse cells: a cell is the part of the camera image its grid cell covers (the 224x224 input is
the whole frame resized), kept when at least `PURITY` of its pixels are one class; its distance is
the median z-depth of its pixels (the camera looks ahead, so this is the distance ahead).

- `probe`: a multinomial logistic regression (a linear probe) of the class, fit on the 0-3 m cells
  of half the frames (every other frame), its accuracy in each distance band on the other half;
  `probe_ratio_4_6` = accuracy at 4-6 m / at 0-3 m. Only classes the probe saw at least
  `PROBE_MIN_CELLS` times near are scored: a class met a handful of times at 0-3 m (a tree the
  route passes at a distance) cannot be learned by any probe, and scoring it would measure the
  route rather than the features.
- `confusion_4_6`: the share of 4-6 m free-ground cells whose feature is closer (cosine) to the
  centroid of the obstacle cells (0-10 m) than to the centroid of the 0-2 m free-ground cells.
- `head`: the traversability head (perception/head.py, L_RIZZ) trained on ground-truth pairs among
  the 0-3 m cells of the fit frames, scored by HDR (perception/metrics.py) on pairs within each
  farther band of the other frames.

Free ground: terrain classes the ground truth calls at least `FREE_MIN` traversable; obstacles:
solid objects (sim/classes.py).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ..labels import relation_from_values
from ..sim.classes import CLASSES_BY_ID
from .head import HeadConfig
from .metrics import HDR_DELTAS, hdr

BANDS = ((0.0, 2.0), (2.0, 4.0), (4.0, 6.0), (6.0, 10.0))
PROBE_NEAR = (0.0, 3.0)      # [m] the probe's and the head's training cells
PURITY = 0.95                # share of a cell's pixels of its majority class
FREE_MIN = 0.9               # free ground: terrain at least this traversable
HEAD_PAIRS_PER_FRAME = 40    # ground-truth pairs drawn per frame and band
PROBE_MIN_CELLS = 50         # a class is scored when the probe saw at least this many near cells of it
FREE_IDS = np.array(sorted(c.id for c in CLASSES_BY_ID.values() if c.kind == "terrain" and c.traversability >= FREE_MIN))
OBSTACLE_IDS = np.array(sorted(c.id for c in CLASSES_BY_ID.values() if c.kind == "object" and c.solid))


def band_name(band) -> str:
    return f"{band[0]:g}-{band[1]:g}"


@dataclass
class Cells:
    """One row per pure cell of every frame."""
    features: np.ndarray      # (N, D) float32, the backbone's feature at the cell
    cls: np.ndarray           # (N,) int class id
    dist: np.ndarray          # (N,) float [m] median z-depth
    trav: np.ndarray          # (N,) float ground-truth traversability (mean over the cell)
    frame: np.ndarray         # (N,) int frame index

    def where(self, mask) -> Cells:
        return Cells(self.features[mask], self.cls[mask], self.dist[mask], self.trav[mask], self.frame[mask])

    def band(self, band) -> np.ndarray:
        return (self.dist >= band[0]) & (self.dist < band[1])

    @staticmethod
    def concat(parts: list[Cells]) -> Cells:
        return Cells(*(np.concatenate([getattr(p, f) for p in parts]) for f in
                       ("features", "cls", "dist", "trav", "frame")))


def frame_cells(grid: np.ndarray, class_ids: np.ndarray, depth: np.ndarray, traversability: np.ndarray,
                sky: np.ndarray, frame: int = 0, purity: float = PURITY) -> Cells:
    """The pure cells of one frame. grid (D, h, w): the backbone's features over the whole image;
    class_ids, depth, traversability, sky (H, W): the frame's ground truth."""
    D, h, w = grid.shape
    H, W = class_ids.shape
    rows = np.minimum(np.arange(H) * h // H, h - 1)
    cols = np.minimum(np.arange(W) * w // W, w - 1)
    cell = (rows[:, None] * w + cols[None, :]).ravel()
    cid = np.asarray(class_ids).ravel().astype(np.int64)
    n_cls = int(cid.max()) + 1
    counts = np.zeros((h * w, n_cls), np.int64)
    np.add.at(counts, (cell, cid), 1)
    total = counts.sum(1)
    major = counts.argmax(1)
    pure = counts[np.arange(h * w), major] >= purity * np.maximum(total, 1)
    skyc = np.zeros(h * w, bool)
    np.logical_or.at(skyc, cell, np.asarray(sky).ravel().astype(bool))
    keep = pure & ~skyc & (total > 0)
    trav = np.bincount(cell, weights=np.asarray(traversability, np.float64).ravel(), minlength=h * w) / np.maximum(total, 1)
    z = np.asarray(depth, np.float64).ravel()
    order = np.lexsort((z, cell))                     # each cell's depths in order: the median
    starts = np.searchsorted(cell[order], np.arange(h * w))
    med = z[order[np.minimum(starts + total // 2, len(z) - 1)]]
    idx = np.flatnonzero(keep)
    feats = np.asarray(grid, np.float32).reshape(D, h * w)[:, idx].T
    return Cells(np.ascontiguousarray(feats), major[idx], med[idx], trav[idx], np.full(len(idx), frame))


# ------------------------------------------------------------------------------------ probe

def _standardise(X_fit: np.ndarray):
    mu = X_fit.mean(0)
    sd = X_fit.std(0) + 1e-6
    return lambda X: (X - mu) / sd


def fit_probe(X: np.ndarray, y: np.ndarray, l2: float = 1e-3, steps: int = 200):
    """Multinomial logistic regression (L-BFGS, L2 `l2` on the weights) on standardised features.
    Returns predict(X) -> class ids."""
    classes = np.unique(y)
    if len(classes) < 2:
        return lambda Z: np.full(len(Z), classes[0] if len(classes) else -1)
    std = _standardise(X)
    Xt = torch.from_numpy(std(X).astype(np.float32))
    yt = torch.from_numpy(np.searchsorted(classes, y))
    W = torch.zeros(X.shape[1], len(classes), requires_grad=True)
    b = torch.zeros(len(classes), requires_grad=True)
    opt = torch.optim.LBFGS([W, b], max_iter=steps, line_search_fn="strong_wolfe")

    def closure():
        opt.zero_grad()
        loss = torch.nn.functional.cross_entropy(Xt @ W + b, yt) + l2 * (W ** 2).sum()
        loss.backward()
        return loss

    opt.step(closure)
    W, b = W.detach(), b.detach()
    return lambda Z: classes[(torch.from_numpy(std(Z).astype(np.float32)) @ W + b).argmax(1).numpy()]


def probe(cells: Cells, fit_frames: np.ndarray) -> dict:
    """Accuracy per band (and at 0-3 m) of a probe fit on the fit frames' 0-3 m cells, scored on the rest."""
    fit = np.isin(cells.frame, fit_frames)
    near = cells.band(PROBE_NEAR)
    tr = cells.where(fit & near)
    out = {"cells_fit": int(len(tr.cls))}
    if len(tr.cls) == 0:
        return out
    predict = fit_probe(tr.features, tr.cls)
    ids, n = np.unique(tr.cls, return_counts=True)
    seen = np.isin(cells.cls, ids[n >= PROBE_MIN_CELLS])
    acc = {}
    for name, band in [(band_name(PROBE_NEAR), PROBE_NEAR)] + [(band_name(b), b) for b in BANDS]:
        m = ~fit & seen & cells.band(band)
        acc[name] = {"accuracy": float(np.mean(predict(cells.features[m]) == cells.cls[m])) if m.any() else float("nan"),
                     "cells": int(m.sum())}
    out["bands"] = acc
    out["probe_ratio_4_6"] = acc["4-6"]["accuracy"] / acc["0-3"]["accuracy"] if acc["0-3"]["accuracy"] > 0 else float("nan")
    return out


# ------------------------------------------------------------------------------------ confusion

def _unit(X: np.ndarray) -> np.ndarray:
    return X / np.maximum(np.linalg.norm(X, axis=1, keepdims=True), 1e-12)


def confusion(cells: Cells, band=(4.0, 6.0)) -> dict:
    """Share of the band's free-ground cells closer (cosine) to the obstacles' centroid than to
    the 0-2 m free ground's."""
    free = np.isin(cells.cls, FREE_IDS)
    obst = np.isin(cells.cls, OBSTACLE_IDS) & (cells.dist < BANDS[-1][1])
    near = free & cells.band(BANDS[0])
    far = free & cells.band(band)
    if not (obst.any() and near.any() and far.any()):
        return {"share": float("nan"), "far_cells": int(far.sum()), "obstacle_cells": int(obst.sum())}
    c_obst = _unit(cells.features[obst].mean(0, keepdims=True))[0]
    c_near = _unit(cells.features[near].mean(0, keepdims=True))[0]
    F = _unit(cells.features[far])
    return {"share": float(np.mean(F @ c_obst > F @ c_near)), "far_cells": int(far.sum()),
            "obstacle_cells": int(obst.sum())}


# ------------------------------------------------------------------------------------ head

def band_pairs(cells: Cells, mask: np.ndarray, rng: np.random.Generator, per_frame: int = HEAD_PAIRS_PER_FRAME):
    """Ground-truth pairs between cells of one frame within `mask`: (ia, ib, t) into cells' rows."""
    ia, ib = [], []
    for f in np.unique(cells.frame[mask]):
        rows = np.flatnonzero(mask & (cells.frame == f))
        if len(rows) < 2:
            continue
        a = rng.choice(rows, per_frame)
        b = rng.choice(rows, per_frame)
        ok = a != b
        ia.append(a[ok])
        ib.append(b[ok])
    if not ia:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.float32)
    ia, ib = np.concatenate(ia), np.concatenate(ib)
    t = np.array([relation_from_values(cells.trav[a], cells.trav[b]) for a, b in zip(ia, ib)], np.float32)
    return ia, ib, t


def head_hdr(cells: Cells, fit_frames: np.ndarray, seed: int = 0, basis: np.ndarray | None = None) -> dict:
    """HDR per far band of a head trained on pairs among the fit frames' 0-3 m cells. `basis`
    (384, d): the cells hold a factored backbone's d coefficients; the head reads basis @ them."""
    from .train import train_head

    rng = np.random.default_rng(seed)
    fit = np.isin(cells.frame, fit_frames)
    ia, ib, t = band_pairs(cells, fit & cells.band(PROBE_NEAR), rng)
    out = {"pairs_fit": int(len(t))}
    if len(t) == 0:
        return out
    X = torch.from_numpy(np.ascontiguousarray(cells.features, np.float32))
    if basis is not None:
        X = X @ torch.from_numpy(np.asarray(basis, np.float32)).T
    used = np.unique(np.concatenate([ia, ib]))
    remap = np.full(len(cells.cls), -1)
    remap[used] = np.arange(len(used))
    head, _ = train_head(X[used], remap[ia], remap[ib], t, HeadConfig(in_dim=X.shape[1]), seed=seed)
    with torch.no_grad():
        p = head.forward_pixels(X)[0].numpy()
    bands = {}
    for band in BANDS[1:]:
        ja, jb, tt = band_pairs(cells, ~fit & cells.band(band), rng)
        bands[band_name(band)] = {f"hdr_{d:g}": hdr(p[ja], p[jb], tt, d) for d in HDR_DELTAS}
        bands[band_name(band)]["pairs"] = int(len(tt))
    out["bands"] = bands
    return out


def evaluate_cells(cells: Cells, seed: int = 0, basis: np.ndarray | None = None) -> dict:
    """Every figure for one world kind's cells. A factored backbone's cells hold its d coefficients
    (`basis` (384, d) lifts them): its basis has orthogonal columns of one length, so cosines are
    the 384-D features' and a probe on them is a probe on those (an invertible linear map)."""
    frames = np.unique(cells.frame)
    fit_frames = frames[::2]
    pr = probe(cells, fit_frames)
    cf = confusion(cells, (4.0, 6.0))
    cf_far = confusion(cells, (6.0, 10.0))
    hd = head_hdr(cells, fit_frames, seed, basis)
    counts = {band_name(b): int(cells.band(b).sum()) for b in BANDS}
    return {"probe_ratio_4_6": pr.get("probe_ratio_4_6", float("nan")), "confusion_4_6": cf["share"],
            "confusion_6_10": cf_far["share"], "probe": pr, "head": hd, "cells": counts,
            "frames": int(len(frames))}
