"""A prediction evaluated only at the pixels that are read (docs/ARCHITECTURE.md, "Perception speed").

    pred = model.predict_deferred(feats)      # DeferredPrediction: nothing evaluated yet
    trav, nov = pred.at(pixels)               # (N,) each, at flat pixel indices (row * W + col)
    pred.traversability, pred.novelty         # the whole frame, on first read (predict_features)

The map reads a frame at about 2 % of its pixels (the projected cells within `map.trav_range`,
nav/elevation.py `trav_reads`). `at` computes the outputs there, as the whole-frame path does
them up to rounding: the image pixel is the bilinear (cv2 INTER_LINEAR) mix of four pixels of the
output grid; those pixels' values come from the JBU run backwards as far as it pays - each stage
needs its source only in the 7x7 windows of the pixels it must give (`JBU.window_sources`),
evaluated with `JBU.stage_rows`; a stage whose needed pixels are more than DENSE_FRACTION of its
grid runs on the whole grid (`JBU.apply_stage`, its plan weights) and so do all before it. The
head runs on the needed pixels only. Upsamplers other than the JBU take the whole-frame path.
"""
from __future__ import annotations

import copy

import numpy as np
import torch
import torch.nn.functional as F

from .upsample import JBU
from .workers import run_all

DENSE_FRACTION = 0.9   # a stage whose needed pixels are more than this share of its grid runs whole
WEIGHTS_AT_FRACTION = 0.15   # below this share a stage's weights are computed at its pixels only


def grid_taps(pixels: np.ndarray, image_size, grid_size) -> tuple[torch.Tensor, torch.Tensor]:
    """cv2.resize(INTER_LINEAR)'s taps for image pixels (flat) of an `image_size` (H, W) image
    resized from a `grid_size` (h, w) grid: (N, 4) flat grid indices (y0x0, y0x1, y1x0, y1x1) and
    (N, 4) float32 weights (x0, x1, y0, y1)."""
    H, W = image_size
    h, w = grid_size
    v, u = np.divmod(np.asarray(pixels, dtype=np.int64), W)

    def axis(d, n_dst, n_src):
        f = ((d + 0.5) * (n_src / n_dst) - 0.5).astype(np.float32)
        s = np.floor(f).astype(np.int64)
        f = f - s.astype(np.float32)
        low, high = s < 0, s >= n_src - 1
        s = np.where(low, 0, np.where(high, n_src - 1, s))
        f = np.where(low | high, np.float32(0.0), f)
        return s, np.minimum(s + 1, n_src - 1), f

    y0, y1, fy = axis(v, H, h)
    x0, x1, fx = axis(u, W, w)
    idx = np.stack([y0 * w + x0, y0 * w + x1, y1 * w + x0, y1 * w + x1], axis=1)
    wts = np.stack([np.float32(1.0) - fx, fx, np.float32(1.0) - fy, fy], axis=1)
    return torch.from_numpy(idx), torch.from_numpy(np.ascontiguousarray(wts, dtype=np.float32))


def _mix(values: torch.Tensor, inv: torch.Tensor, wts: torch.Tensor) -> np.ndarray:
    """Σ_taps weight x value: values (Q,) at the distinct grid pixels, inv (N, 4) into them.
    Each row's two taps first, then the rows (cv2's order)."""
    g = values[inv]
    top = g[:, 0] * wts[:, 0] + g[:, 1] * wts[:, 1]
    bottom = g[:, 2] * wts[:, 0] + g[:, 3] * wts[:, 1]
    return (top * wts[:, 2] + bottom * wts[:, 3]).numpy()


class DeferredPrediction:
    """The prediction of one image by the model as it is now (a later retrain gives the model
    a new head; this keeps the one it had), evaluated where it is asked for."""

    def __init__(self, model, feats):
        self._model = copy.copy(model)
        self.feats = feats
        self.class_token = feats.class_token.astype(np.float32)
        self._full = None
        self._dense: dict = {}

    # -- the whole frame, for whoever shows or selects from it -------------------------------
    @property
    def full(self):
        if self._full is None:
            self._full = self._model.predict_features(self.feats)
        return self._full

    @property
    def traversability(self) -> np.ndarray:
        return self.full.traversability

    @property
    def novelty(self) -> np.ndarray:
        return self.full.novelty

    # -- where it is read ---------------------------------------------------------------------
    def at(self, pixels) -> tuple[np.ndarray, np.ndarray]:
        """(traversability (N,), novelty (N,)) at flat pixel indices of the image."""
        pixels = np.asarray(pixels, dtype=np.int64).reshape(-1)
        m, f = self._model, self.feats
        if self._full is not None or not isinstance(m.upsampler, JBU) or not f.plan.stage_sizes:
            return (self.full.traversability.reshape(-1)[pixels], self.full.novelty.reshape(-1)[pixels])
        if pixels.size == 0:
            return np.zeros(0, np.float32), np.zeros(0, np.float32)
        with torch.no_grad():            # the two at once on two perception workers (each op as alone)
            trav, nov = run_all([lambda: self._traversability_at(pixels), lambda: self._novelty_at(pixels)])
        return np.clip(trav, 0.0, 1.0).astype(np.float32), np.maximum(nov, 0.0).astype(np.float32)

    def _at_grid(self, pixels, grid_size, fn) -> np.ndarray:
        """The image pixels' bilinear mix of fn(q) (Q,) at the distinct grid pixels q they need."""
        idx, wts = grid_taps(pixels, self.feats.image_size, grid_size)
        q, inv = torch.unique(idx.reshape(-1), return_inverse=True)
        vals = fn(q)
        return _mix(vals, inv.reshape(-1, 4), wts)

    def _needed(self, q: torch.Tensor, last: int) -> dict:
        """{stage: flat output pixels it must give}, from stage `last` (giving q) back to the
        first stage that is cheaper to run whole."""
        plan = self.feats.plan
        sizes = [tuple(self.feats.coarse.grid.shape[-2:])] + list(plan.stage_sizes)
        needed = {}
        for k in range(last, -1, -1):
            H, W = sizes[k + 1]
            if q.numel() > DENSE_FRACTION * H * W:
                break
            needed[k] = q
            q = JBU.window_sources(q, sizes[k + 1], sizes[k])
        return needed

    def _chain(self, x: torch.Tensor, stages: range, needed: dict, key) -> torch.Tensor:
        """Run JBU `stages` on the dense grid x (C, h, w): the whole-grid stages first (their
        result kept under `key` for the next call), then the sparse ones, each from the rows of
        the pixels the one before gave (JBU.stage_rows). Returns (N, C) values at needed[last]
        when the last stage is sparse, else the dense (C, H, W) output."""
        plan = self.feats.plan
        dense_until = stages.start
        while dense_until < stages.stop and dense_until not in needed:
            dense_until += 1
        ck = (key, dense_until)
        if ck not in self._dense:
            for k in range(stages.start, dense_until):
                x = JBU.apply_stage(x, plan.stage_sizes[k], plan.stage_weights[k])
            self._dense[ck] = x
        x = self._dense[ck]
        if dense_until == stages.stop:
            return x
        c, h, w = x.shape
        rows, row_of, src_size = x.reshape(c, h * w).T.contiguous(), None, (h, w)
        for k in range(dense_until, stages.stop):
            size, q = plan.stage_sizes[k], needed[k]
            rows = JBU.stage_rows(rows, src_size, size, self._weights(k, q), q, row_of)     # (N, C)
            row_of = torch.full((size[0] * size[1],), -1, dtype=torch.int64)
            row_of[q] = torch.arange(q.numel())
            src_size = size
        return rows

    def _weights(self, k: int, q: torch.Tensor) -> torch.Tensor:
        """Stage k's weights (49, N) at its output pixels q: computed there for a few pixels (the
        last stage's whole-grid weights are then never needed), else read from the plan's."""
        plan = self.feats.plan
        H, W = plan.stage_sizes[k]
        if q.numel() < WEIGHTS_AT_FRACTION * H * W:
            return self._model.upsampler.weights_at(plan.stage_guides[k], q)
        return plan.stage_weights[k].reshape(49, -1)[:, q]

    @staticmethod
    def _take(out: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
        """(N, C) rows of q from a chain's result: already (N, C) when sparse, else a dense grid."""
        if out.dim() == 2:
            return out
        return out.reshape(out.shape[0], -1)[:, q].T

    def _traversability_at(self, pixels) -> np.ndarray:
        m, f = self._model, self.feats
        head, cf, plan = m.head, f.coarse, f.plan
        n = len(plan.stage_sizes)
        W1, b1 = head.W1(), head.fc1.bias
        factored = cf.basis is not None and cf.grid.shape[0] < W1.shape[0]
        if "x0" not in self._dense:      # the chain's input: coefficients, or W1 x + b1 on the coarse grid
            if factored:
                self._dense["x0"] = cf.grid
            else:
                c, h, w = cf.grid.shape
                W = W1 @ cf.basis if cf.basis is not None else W1
                self._dense["x0"] = torch.addmm(b1[:, None], W, cf.grid.reshape(c, h * w)).reshape(-1, h, w)
        x0 = self._dense["x0"]

        def hidden(q):                   # the head on the last stage's output (exact path)
            out = self._take(self._chain(x0, range(n), self._needed(q, n - 1), "hp"), q)
            hp = torch.addmm(b1[None, :], out, (W1 @ cf.basis).T) if factored else out
            return torch.sigmoid(F.linear(F.relu(hp), head.W2(), head.fc2.bias))[:, 0]

        def logit_last(q):               # the logit on the last-but-one stage, through the last
            needed = self._needed(q, n - 1)
            if n - 1 not in needed:      # the last stage runs whole: so do all
                return self._take(self._logit_grid_dense(x0, n)[None], q)[:, 0]
            s = JBU.window_sources(q, plan.stage_sizes[-1], plan.stage_sizes[-2])
            hp = self._take(self._chain(x0, range(n - 1), self._needed(s, n - 2), "hp"), s)
            lg = F.linear(F.relu(hp), head.W2(), head.fc2.bias)                 # (S, 1)
            h, w = plan.stage_sizes[-2]
            row_of = torch.full((h * w,), -1, dtype=torch.int64)
            row_of[s] = torch.arange(s.numel())
            v = JBU.stage_rows(lg, (h, w), plan.stage_sizes[-1], self._weights(n - 1, q), q, row_of)[:, 0]
            return torch.sigmoid(v)

        fn = logit_last if m._logit_last_stage(f) else hidden
        return self._at_grid(pixels, plan.stage_sizes[-1], fn)

    def _logit_grid_dense(self, x0, n) -> torch.Tensor:
        """The whole (H, W) logit-path traversability (the last stage needs most of its grid)."""
        head, plan = self._model.head, self.feats.plan
        hp = self._chain(x0, range(n - 1), {}, "hp")
        c, H, W = hp.shape
        logit = torch.addmm(head.fc2.bias[:, None], head.W2(), F.relu(hp).reshape(c, H * W)).reshape(1, H, W)
        return torch.sigmoid(JBU.apply_stage(logit, plan.stage_sizes[-1], plan.stage_weights[-1])[0])

    def _novelty_at(self, pixels) -> np.ndarray:
        from .model import NOVELTY_MIN_GRID
        m, f = self._model, self.feats
        cf, plan = f.coarse, f.plan
        if min(cf.grid.shape[-2:]) >= NOVELTY_MIN_GRID:
            k = -1
        else:
            k = next((i for i, s in enumerate(plan.stage_sizes) if min(s) >= NOVELTY_MIN_GRID), None)
            if k is None:                # no stage reaches it: the whole-frame path
                return self.full.novelty.reshape(-1)[pixels]
        size = tuple(cf.grid.shape[-2:]) if k < 0 else plan.stage_sizes[k]

        def nov(q):
            if k < 0:
                x = cf.grid.reshape(cf.grid.shape[0], -1)[:, q].T
            else:
                x = self._take(self._chain(cf.grid, range(k + 1), self._needed(q, k), "x"), q)
            x = x @ cf.basis.T if cf.basis is not None else x
            return m.head.pixel_mse(x.contiguous())

        return self._at_grid(pixels, size, nov)


class DeferredNavigation:
    """What the map fuses of a DeferredPrediction (`TraversabilityModel.navigation_traversability`:
    the calibrated value, unfamiliar pixels capped), evaluated where it is read: `.at(pixels)`;
    `np.asarray(nav)` is the whole (H, W) image (a video frame, a caller that wants it all).
    Calibration and familiarity are per pixel, so `at` equals the whole image's values there."""

    def __init__(self, model, pred: DeferredPrediction, familiarity_gate: bool = True):
        self._model = copy.copy(model)       # the calibration as it is now (a retrain replaces it)
        self.prediction = pred
        self.gate = familiarity_gate
        self._full = None

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.prediction.feats.image_size)

    def _nav(self, trav, novelty) -> np.ndarray:
        from .model import Prediction
        return self._model.navigation_traversability(Prediction(trav, novelty, self.prediction.class_token), self.gate)

    def at(self, pixels) -> np.ndarray:
        """(N,) float32 at flat pixel indices (row * W + col)."""
        if self._full is not None:
            return self._full.reshape(-1)[np.asarray(pixels, dtype=np.int64).reshape(-1)]
        return self._nav(*self.prediction.at(pixels))

    def __array__(self, dtype=None, copy=None):
        if self._full is None:
            self._full = self._nav(self.prediction.traversability, self.prediction.novelty)
        return self._full if dtype is None else self._full.astype(dtype)
