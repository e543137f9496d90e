"""TraversabilityModel: backbone + upsampler + head (the labels it trains on: perception/cache.py).

    model = TraversabilityModel(get_backbone("auto"))
    pred = model.predict(rgb)                  # rgb (240, 424, 3) uint8
    pred.traversability, pred.novelty, pred.class_token
    feats = model.features(rgb)                # per image: class token + what features_at needs
    f = model.features_at(feats, xy)           # (N, 384) at pixels xy (N, 2) = (x col, y row)
    cache.add_image(id, feats.class_token); cache.add_label(label, f_a, f_b)
    model.retrain(cache)                       # from scratch, seeded, deterministic
    model.save(path); TraversabilityModel.load(path)

The network runs at 224x224 (paper Sec. III-A); the outputs are resized back to the image.
Speed: the head's first layer is linear and the upsampler is a normalised linear combination of
source features, so the 384 -> 128 layer is applied on the coarse grid (or, for a factored
backbone, its d coefficient channels are upsampled and the layer applied after) - identical to
upsampling 384 channels first. Novelty (reconstruction MSE) is evaluated on a grid of at least
56x56 (the coarse grid, JBU-refined if coarser) and resized.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from ..errors import UserError
from ..labels import PairLabel
from ..seeding import SeedTree
from . import scale
from .backbone import FEATURE_DIM, Backbone, CoarseFeatures, get_backbone
from .cache import FeatureCache
from .head import HeadConfig, TrainStats, TraversabilityHead
from .train import train_head
from .upsample import JBU, UpsamplePlan, Upsampler, make_upsampler, sample_points
from .workers import n_workers, run_all, split

if TYPE_CHECKING:
    from .pointwise import DeferredPrediction

IMAGE_SIZE = (240, 424)
NOVELTY_MIN_GRID = 56
HEAD_CHUNK_PIXELS = 2048     # pixels per chunk of the head's dense pass: 128 x 2048 floats = 1 MB
                             # (the whole image's hidden layer at once was 2.5-4x slower)
CHECKPOINT_VERSION = 1


@dataclass
class Prediction:
    traversability: np.ndarray   # (H, W) float32 in [0, 1]
    novelty: np.ndarray          # (H, W) float32 reconstruction MSE per pixel
    class_token: np.ndarray      # (384,) float32


@dataclass
class ImageFeatures:
    coarse: CoarseFeatures
    plan: UpsamplePlan
    image_size: tuple[int, int]  # (H, W) of the original image

    @property
    def class_token(self) -> np.ndarray:
        return self.coarse.class_token


class TraversabilityModel:
    LAST_STAGES = ("auto", "hidden", "logit")
    evaluate = "reads"     # an episode's prediction (run/config.py perception.evaluate): reads | frame

    def __init__(self, backbone: Backbone | None = None, head_config: HeadConfig = HeadConfig(), seed: int = 0,
                 upsampler: str | Upsampler = "jbu", last_stage: str = "auto"):
        """last_stage: what the JBU's last stage upsamples for the dense traversability.
        "hidden": the head's 128-D first layer goes through every stage, the head runs at full
        resolution (exact: identical to upsampling the 384-D features). "logit": the head runs on
        the last-but-one stage's grid and its 1-channel logit goes through the last stage (the
        stage's edge-aware weights still place every boundary; the difference is ReLU not
        commuting with one 7x7 average). "auto": "logit" for a 384-D grid (DINOv2: its last
        stage on 128 channels at 256x256 was 3/4 of the prediction), "hidden" for a factored one
        (the embedded backbones: their d coefficients are already fewer than 128)."""
        if last_stage not in self.LAST_STAGES:
            raise UserError(f"last_stage must be one of {', '.join(self.LAST_STAGES)}, got {last_stage!r}")
        self.last_stage = last_stage
        self.backbone = backbone if backbone is not None else get_backbone("auto")
        self.head_config = head_config
        self.seed = int(seed)
        self.upsampler = make_upsampler(upsampler) if isinstance(upsampler, str) else upsampler
        self.head = TraversabilityHead(head_config).init_seeded(
            torch.Generator().manual_seed(SeedTree(self.seed).int_seed("head/init"))).eval()
        for p in self.head.parameters():
            p.requires_grad_(False)
        self.trained = False
        self.last_stats: TrainStats | None = None
        self.calibration: tuple[float, float] | None = None     # (lo, hi): see calibrated()
        self.labels_alike = False       # trained, but the labels fix no scale (no calibration)
        self.familiar_error: float | None = None                # see familiarity()

    # ------------------------------------------------------------------ features
    def _check_rgb(self, rgb) -> np.ndarray:
        rgb = np.asarray(rgb)
        if rgb.ndim != 3 or rgb.shape[2] != 3:
            raise UserError(f"expected an HxWx3 RGB image, got shape {rgb.shape}")
        if rgb.dtype != np.uint8:
            rgb = np.clip(rgb, 0, 255).astype(np.uint8)
        return rgb

    def features(self, rgb) -> ImageFeatures:
        rgb = self._check_rgb(rgb)
        rgb224 = self.backbone.prepare(rgb)          # the network input (224x224 unless the backbone says)
        guide = torch.from_numpy(rgb224).permute(2, 0, 1).float().div_(255.0)
        # the JBU's last (largest) stage weights are computed on first read (perception/pointwise.py)
        plan = partial(self.upsampler.plan, eager=-1) if isinstance(self.upsampler, JBU) else self.upsampler.plan
        shape = getattr(self.backbone, "grid_shape", None)
        if shape is None and getattr(self.backbone, "grid_size", None) is not None:
            shape = (self.backbone.grid_size, self.backbone.grid_size)
        if shape is not None:                        # known before the backbone runs: its pass
            shape = tuple(shape)                     # and the plan's in parallel
            coarse, plan = run_all([partial(self.backbone, rgb224),
                                    partial(plan, guide, shape)])
            if tuple(coarse.grid.shape[-2:]) != shape:
                raise RuntimeError(f"backbone {self.backbone.name} gave a {tuple(coarse.grid.shape[-2:])} "
                                   f"grid, not its grid shape {shape}")
        else:
            coarse = self.backbone(rgb224)
            plan = plan(guide, tuple(coarse.grid.shape[-2:]))
        return ImageFeatures(coarse, plan, tuple(rgb.shape[:2]))

    def features_at(self, feats: ImageFeatures, xy) -> np.ndarray:
        """(N, 384) upsampled features at pixels xy (N, 2) = (x col, y row) of the original image."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        H, W = feats.image_size
        if xy.size and (xy[:, 0].min() < 0 or xy[:, 0].max() > W - 1 or xy[:, 1].min() < 0 or xy[:, 1].max() > H - 1):
            raise ValueError(f"pixel coordinates outside the {W}x{H} image")
        vals = sample_points(self.upsampler, feats.plan, feats.coarse.grid, xy, feats.image_size)
        if feats.coarse.basis is not None:
            vals = vals @ feats.coarse.basis.T
        return vals.numpy().astype(np.float32)

    def dense_features(self, rgb) -> np.ndarray:
        """(384, H, W) per-pixel features at the image's resolution (slow; for inspection)."""
        feats = self.features(rgb)
        up = self.upsampler.apply(feats.plan, feats.coarse.grid)
        if feats.coarse.basis is not None:
            c, h, w = up.shape
            up = (feats.coarse.basis @ up.reshape(c, h * w)).reshape(FEATURE_DIM, h, w)
        up = F.interpolate(up[None], size=feats.image_size, mode="bilinear", align_corners=False)[0]
        return up.numpy()

    # ------------------------------------------------------------------ inference
    def _hidden_pre(self, feats: ImageFeatures) -> torch.Tensor:
        """W1 x + b1 upsampled to the upsampler's output size, (128, H', W')."""
        head, cf = self.head, feats.coarse
        W1, b1 = head.W1(), head.fc1.bias
        if cf.basis is not None and cf.grid.shape[0] < W1.shape[0]:
            up = self.upsampler.apply(feats.plan, cf.grid)              # (d, H', W')
            d, H, W = up.shape
            hp = torch.addmm(b1[:, None], W1 @ cf.basis, up.reshape(d, H * W))
            return hp.reshape(-1, H, W)
        grid = cf.full_grid()
        c, h, w = grid.shape
        hp = torch.addmm(b1[:, None], W1, grid.reshape(c, h * w)).reshape(-1, h, w)
        return self.upsampler.apply(feats.plan, hp)

    def _novelty_grid(self, feats: ImageFeatures) -> torch.Tensor:
        cf, plan = feats.coarse, feats.plan
        grid = cf.grid
        if isinstance(self.upsampler, JBU) and min(grid.shape[-2:]) < NOVELTY_MIN_GRID:
            for size, wts in zip(plan.stage_sizes, plan.stage_weights):
                grid = JBU.apply_stage(grid, size, wts)
                if min(size) >= NOVELTY_MIN_GRID:
                    break
        elif min(grid.shape[-2:]) < NOVELTY_MIN_GRID:
            grid = F.interpolate(grid[None], size=(NOVELTY_MIN_GRID, NOVELTY_MIN_GRID), mode="bilinear",
                                 align_corners=False)[0]
        c, h, w = grid.shape
        x = grid.reshape(c, h * w).T
        out = torch.empty(h * w)

        def pixels(p0: int, p1: int) -> None:      # shared among the perception workers (bit-identical)
            xs = x[p0:p1] @ cf.basis.T if cf.basis is not None else x[p0:p1]
            out[p0:p1] = self.head.pixel_mse(xs)

        run_all([partial(pixels, p0, p1) for p0, p1 in split(h * w, n_workers())])
        return out.reshape(h, w)

    def _logit_last_stage(self, feats: ImageFeatures) -> bool:
        if not (isinstance(self.upsampler, JBU) and len(feats.plan.stage_sizes) >= 2):
            return False
        if self.last_stage == "auto":
            return feats.coarse.basis is None
        return self.last_stage == "logit"

    def _traversability_logit_last(self, feats: ImageFeatures) -> torch.Tensor:
        """last_stage "logit": W1 x + b1 through all but the last JBU stage, the head's logit
        there, the logit through the last stage, the sigmoid at full resolution."""
        head, cf, plan = self.head, feats.coarse, feats.plan
        hp = torch.addmm(head.fc1.bias[:, None], head.W1() @ cf.basis if cf.basis is not None else head.W1(),
                         cf.grid.reshape(cf.grid.shape[0], -1)).reshape(-1, *cf.grid.shape[-2:])
        for size, wts in zip(plan.stage_sizes[:-1], plan.stage_weights[:-1]):
            hp = JBU.apply_stage(hp, size, wts)
        c, H, W = hp.shape
        logit = torch.addmm(head.fc2.bias[:, None], head.W2(), F.relu(hp).reshape(c, H * W)).reshape(1, H, W)
        return torch.sigmoid(JBU.apply_stage(logit, plan.stage_sizes[-1], plan.stage_weights[-1])[0])

    def _traversability_grid(self, feats: ImageFeatures) -> torch.Tensor:
        """The head's traversability on the upsampler's output grid, (H', W'). For a factored
        backbone the pixels are shared among the perception workers (workers.py): each share
        runs the same first layer, ReLU and output layer on its columns (bit-identical)."""
        head, cf = self.head, feats.coarse
        W1, b1 = head.W1(), head.fc1.bias
        if self._logit_last_stage(feats):
            return self._traversability_logit_last(feats)
        if not (cf.basis is not None and cf.grid.shape[0] < W1.shape[0]):
            return head.traversability_from_hidden_pre(self._hidden_pre(feats))
        up = self.upsampler.apply(feats.plan, cf.grid)                  # (d, H', W')
        d, H, W = up.shape
        W1b, flat = W1 @ cf.basis, up.reshape(d, H * W)
        out = torch.empty(H, W)
        chunk = max(1, HEAD_CHUNK_PIXELS // W)

        def rows(r0: int, r1: int) -> None:
            for a in range(r0, r1, chunk):       # a chunk's 128-D hidden layer stays in the cache
                b = min(a + chunk, r1)
                hp = torch.addmm(b1[:, None], W1b, flat[:, a * W:b * W]).reshape(-1, b - a, W)
                out[a:b] = head.traversability_from_hidden_pre(hp)

        run_all([partial(rows, r0, r1) for r0, r1 in split(H, n_workers())])
        return out

    def _shared_stage(self, feats: ImageFeatures) -> int | None:
        """For a 384-D grid with the logit last stage: the JBU stage whose output both maps can
        start from (the novelty grid's, when it comes before the last-but-one), else None."""
        plan = feats.plan
        if feats.coarse.basis is not None or not self._logit_last_stage(feats):
            return None
        if min(feats.coarse.grid.shape[-2:]) >= NOVELTY_MIN_GRID:
            return None
        for k, size in enumerate(plan.stage_sizes):
            if min(size) >= NOVELTY_MIN_GRID:
                return k if k < len(plan.stage_sizes) - 1 else None
        return None

    def _both_from_stage(self, feats: ImageFeatures, k: int) -> tuple[torch.Tensor, torch.Tensor]:
        """(traversability, novelty) when the novelty grid is JBU stage k < last (DINOv2: 64x64):
        the 384-D features go through stages 0..k once, the head's first layer runs there once
        for both maps - the novelty is the reconstruction error of those pixels (as
        _novelty_grid), and W1 x + b1 continues through the stages to the last-but-one, where the
        logit is taken and sent through the last (as _traversability_logit_last: equal up to
        rounding, the upsampler being linear with weights summing to one). The pixels are shared
        among the perception workers."""
        head, plan = self.head, feats.plan
        x = feats.coarse.grid
        for size, wts in zip(plan.stage_sizes[:k + 1], plan.stage_weights[:k + 1]):
            x = JBU.apply_stage(x, size, wts)
        c, h, w = x.shape
        px = x.reshape(c, h * w).T                   # (pixels, 384), as _novelty_grid reads them
        hpre = torch.empty(h * w, head.W1().shape[0])
        nov = torch.empty(h * w)

        def pixels(p0: int, p1: int) -> None:        # head.pixel_mse's operators, keeping W1 x + b1
            hpre[p0:p1] = F.linear(px[p0:p1], head.W1(), head.fc1.bias)
            r = F.linear(F.relu(hpre[p0:p1]), head.Wr(), head.recon.bias)
            nov[p0:p1] = ((r - px[p0:p1]) ** 2).mean(1)

        run_all([partial(pixels, p0, p1) for p0, p1 in split(h * w, n_workers())])
        hp = hpre.T.reshape(-1, h, w).contiguous()
        for size, wts in zip(plan.stage_sizes[k + 1:-1], plan.stage_weights[k + 1:-1]):
            hp = JBU.apply_stage(hp, size, wts)
        c, H, W = hp.shape
        logit = torch.addmm(head.fc2.bias[:, None], head.W2(), F.relu(hp).reshape(c, H * W)).reshape(1, H, W)
        trav = torch.sigmoid(JBU.apply_stage(logit, plan.stage_sizes[-1], plan.stage_weights[-1])[0])
        return trav, nov.reshape(h, w)

    def predict_features(self, feats: ImageFeatures) -> Prediction:
        H, W = feats.image_size
        with torch.no_grad():
            k = self._shared_stage(feats)
            if k is not None:
                trav, nov = (t.numpy() for t in self._both_from_stage(feats, k))
            else:
                trav = self._traversability_grid(feats).numpy()
                nov = self._novelty_grid(feats).numpy()
        trav = cv2.resize(np.ascontiguousarray(trav, dtype=np.float32), (W, H), interpolation=cv2.INTER_LINEAR)
        nov = cv2.resize(np.ascontiguousarray(nov, dtype=np.float32), (W, H), interpolation=cv2.INTER_LINEAR)
        return Prediction(np.clip(trav, 0.0, 1.0), np.maximum(nov, 0.0), feats.class_token.astype(np.float32))

    def predict(self, rgb) -> Prediction:
        return self.predict_features(self.features(rgb))

    def predict_deferred(self, feats: ImageFeatures) -> DeferredPrediction:
        """Evaluated where it is read (`.at(pixels)`; perception/pointwise.py)."""
        from .pointwise import DeferredPrediction
        return DeferredPrediction(self, feats)

    def navigation_deferred(self, pred, familiarity_gate: bool = True):
        """`navigation_traversability`, deferred for a DeferredPrediction (an array otherwise)."""
        from .pointwise import DeferredNavigation, DeferredPrediction
        if isinstance(pred, DeferredPrediction):
            return DeferredNavigation(self, pred, familiarity_gate)
        return self.navigation_traversability(pred, familiarity_gate)

    def predict_at(self, feats: ImageFeatures, xy) -> np.ndarray:
        """Head's traversability at pixels xy, from the exact upsampled features (N,)."""
        f = torch.from_numpy(self.features_at(feats, xy))
        with torch.no_grad():
            p, _ = self.head.forward_pixels(f)
        return p.numpy()

    # ------------------------------------------------------------------ training
    def retrain(self, cache: FeatureCache, config: HeadConfig | None = None) -> TrainStats:
        """Fresh head trained from scratch on the whole cache (seeded, deterministic)."""
        X, ia, ib, t = cache.training_arrays()
        basis = getattr(self.backbone, "basis", None)
        config = config or self.head_config
        head, stats = train_head(X, ia, ib, t, config, seed=self.seed, basis=basis)
        retries = 0
        while retries < self.COLLAPSE_RETRIES and self._collapsed(head, stats, X, t):
            # a fit that saturated (every output ~0 or ~1: dead units, no gradient left) - seen in 2
            # of 75 night-park episodes' last heads, both failures; half the step size fits them
            retries += 1
            config = replace(config, lr=config.lr / 2)
            head, stats = train_head(X, ia, ib, t, config, seed=self.seed, basis=basis)
        stats.retries = retries
        self.head = head
        self.trained = stats.pairs > 0
        self.last_stats = stats
        self.calibration = scale.fit_calibration(self._outputs(X), ia, ib, t) if self.trained else None
        self.labels_alike = self.trained and self.calibration is None
        self.familiar_error = self._fit_familiarity(X) if self.trained else None
        return stats

    COLLAPSE_RETRIES = 2

    def _collapsed(self, head, stats: TrainStats, X, t) -> bool:
        """The fit saturated (perception/scale.py collapsed); the head's outputs are computed only
        when the loss stayed high."""
        if stats.pairs == 0 or not stats.loss_last > scale.COLLAPSE_LOSS:
            return False
        return scale.collapsed(self._outputs(X, head), t, stats.loss_last)

    def _outputs(self, X, head=None) -> np.ndarray:
        """The head's outputs on cached feature rows X (N, 384)."""
        head = self.head if head is None else head
        with torch.no_grad():
            return head.forward_pixels(torch.as_tensor(np.asarray(X, dtype=np.float32)))[0].numpy()

    def _fit_familiarity(self, X) -> float | None:
        with torch.no_grad():
            e = self.head.pixel_mse(torch.as_tensor(np.asarray(X, dtype=np.float32))).numpy()
        return scale.fit_familiarity(e)

    def familiarity(self, novelty: np.ndarray) -> np.ndarray | None:
        """Per-pixel familiarity in [0, 1] from a novelty (reconstruction error) map; None
        without a reference (untrained). perception/scale.py familiarity."""
        return scale.familiarity(novelty, self.familiar_error)

    def navigation_traversability(self, pred: Prediction, familiarity_gate: bool = True) -> np.ndarray:
        """What the map fuses: the calibrated traversability, with unfamiliar pixels capped."""
        trav = self.calibrated(pred.traversability)
        return scale.cap_unfamiliar(trav, self.familiarity(pred.novelty) if familiarity_gate else None)

    def calibrated(self, trav: np.ndarray) -> np.ndarray:
        """Head output -> calibrated traversability in [0, 1] for the navigation map (identity
        without a calibration; perception/scale.py calibrate)."""
        return scale.calibrate(trav, self.calibration, self.labels_alike)

    def add_label(self, cache: FeatureCache, label: PairLabel, feats_a: ImageFeatures,
                  feats_b: ImageFeatures | None = None) -> None:
        """Cache the features of a label's two pixels (and both images' class tokens)."""
        feats_b = feats_a if feats_b is None else feats_b
        cache.add_image(label.image_a, feats_a.class_token)
        cache.add_image(label.image_b, feats_b.class_token)
        if label.intra:
            f = self.features_at(feats_a, [[label.xa, label.ya], [label.xb, label.yb]])
            fa, fb = f[0], f[1]
        else:
            fa = self.features_at(feats_a, [[label.xa, label.ya]])[0]
            fb = self.features_at(feats_b, [[label.xb, label.yb]])[0]
        cache.add_label(label, fa, fb)

    # ------------------------------------------------------------------ persistence
    def state_dict(self) -> dict:
        return {
            "version": CHECKPOINT_VERSION,
            "backbone": self.backbone.name,
            "backbone_signature": self.backbone.signature,
            "upsampler": self.upsampler.kind,
            "seed": self.seed,
            "trained": self.trained,
            "head_config": self.head_config.to_dict(),
            "head": {k: v.detach().clone() for k, v in self.head.state_dict().items()},
            "calibration": None if self.calibration is None else [float(v) for v in self.calibration],
            "familiar_error": self.familiar_error,
        }

    def load_state_dict(self, sd: dict) -> None:
        if sd.get("backbone") != self.backbone.name:
            raise UserError(f"checkpoint is for backbone {sd.get('backbone')!r}, model has {self.backbone.name!r}")
        sig = sd.get("backbone_signature")       # None: a checkpoint from before signatures
        if sig is not None and sig != self.backbone.signature:
            raise UserError(f"checkpoint was trained on features {sig!r}, this backbone gives {self.backbone.signature!r} "
                            f"(other geometry weights): train the head again")
        cfg = HeadConfig(**sd["head_config"])
        head = TraversabilityHead(cfg)
        head.load_state_dict(sd["head"])
        head.eval()
        for p in head.parameters():
            p.requires_grad_(False)
        self.head, self.head_config = head, cfg
        self.trained = bool(sd.get("trained", True))
        cal = sd.get("calibration")
        self.calibration = None if cal is None else (float(cal[0]), float(cal[1]))
        fe = sd.get("familiar_error")
        self.familiar_error = None if fe is None else float(fe)

    def save(self, path: str | os.PathLike) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        torch.save(self.state_dict(), path)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike, backbone_weights: str | None = None,
             backbone: Backbone | None = None) -> TraversabilityModel:
        path = Path(path)
        if not path.is_file():
            raise UserError(f"{path}: no such checkpoint")
        try:
            sd = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as exc:
            raise UserError(f"{path}: not a chungus-bullet checkpoint ({type(exc).__name__})") from None
        if not isinstance(sd, dict) or "head" not in sd or "backbone" not in sd:
            raise UserError(f"{path}: not a chungus-bullet checkpoint")
        if backbone is None:
            backbone = get_backbone(sd["backbone"], weights=backbone_weights)
        model = cls(backbone, HeadConfig(**sd["head_config"]), seed=int(sd.get("seed", 0)),
                    upsampler=sd.get("upsampler", "jbu"))
        model.load_state_dict(sd)
        return model
