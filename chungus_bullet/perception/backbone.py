"""Backbones: RGB image -> coarse 384-D feature grid + 384-D global descriptor (class token).

Every backbone takes the network input (224x224 RGB uint8, paper Sec. III-A) and returns a
`CoarseFeatures`: a feature grid on its own coarse lattice (DINOv2: 16x16 patches) and the class
token. The model upsamples the grid to the image (upsample.py) to get per-pixel features.

A grid may come in factored form: `basis` (384, d) and `grid` (d, h, w), the 384-D feature being
`basis @ grid[:, i, j]`. The embedded backbone uses this (its 384-D feature is a fixed linear lift
of a d-dimensional filter bank), which lets the model upsample d channels instead of 128 - the
result is identical because the upsampler is linear.

Registry: `get_backbone("auto" | "embedded" | "embedded-geo" | "embedded-inv" | "dinov2-vits14",
weights=None)`. "auto" is DINOv2 when its weights are present locally (an explicit file or the
torch hub cache), else "embedded-geo": the filter bank plus the surface-orientation net
(geometry.py). "embedded" (the filter bank alone) and "embedded-inv" (embedded-geo's channels
projected onto the directions that read one world point the same near and far, invariant.py: it
passes `chungus-bullet eval features` and asks more images, docs/RESULTS.md section 2) are named
comparisons.
"""
from __future__ import annotations

import cv2
import numpy as np
import torch

from ..errors import UserError
from ..seeding import SeedTree
from .base import FEATURE_DIM, INPUT_SIZE, Backbone, CoarseFeatures  # noqa: F401 (re-exported)

BACKBONES = ("embedded", "embedded-geo", "embedded-inv", "dinov2-vits14")

# --------------------------------------------------------------------------------------------
# Embedded backbone: a fixed multi-scale colour + texture filter bank (no weights, no download).
# --------------------------------------------------------------------------------------------

def _blur(img: np.ndarray, sigma: float) -> np.ndarray:
    return cv2.GaussianBlur(img, (0, 0), sigmaX=sigma, sigmaY=sigma, borderType=cv2.BORDER_REFLECT)


def _pool(img: np.ndarray, cell: int) -> np.ndarray:
    h, w = img.shape[:2]
    return cv2.resize(img, (w // cell, h // cell), interpolation=cv2.INTER_AREA)


class EmbeddedBackbone(Backbone):
    """Multi-scale colour and texture filter bank on a 56x56 grid (stride 4 at 224), lifted to
    384-D by a fixed, seeded, scaled-orthonormal projection; class token = projected global
    statistics. Deterministic and needs no training.

    Full-resolution (224) maps: opponent log-chromaticities c1 = log R - log G,
    c2 = log B - (log R + log G)/2 (a multiplicative light level cancels: the dark lot's asphalt
    has the same chroma as the day lot's), log-intensity L, its gradients (structure tensor) and
    chroma gradients. They are pooled over 4x4 cells (means of values and of squares), and the
    remaining scales are computed on the 56x56 grid (Gaussian sigma 1.5 and 4 cells = 6 and 16 px):
    - colour: c1, c2 at three scales, their local std at two scales;
    - intensity: local contrast L - mean_16px(L) (removes flashlight / street-light fall-off),
      absolute level L - mean(L) (weak), local std of L at three scales;
    - texture: structure-tensor energies at 4 px and 16 px, chroma-gradient energy,
      difference-of-Gaussian bands (signed and energy);
    - position: the image row in [-1, 1] (a weak cue like DINOv2's position embedding).

    Class token: per-channel means and stds, and per horizontal third of the image an 8x8
    chroma histogram (weighted most), a log-brightness histogram and a gradient-energy histogram (what is on the
    horizon - cars, poles, shelves, tree trunks - separates look-alike grass views of the lot's park
    and the forest, so the top third's histograms count twice), lifted to 384-D by a second fixed
    orthonormal-scaled projection (angles are preserved) and scaled to unit length.
    """
    name = "embedded"
    grid_size = 56
    cell = INPUT_SIZE // 56
    seed = 20250101

    def __init__(self):
        d = len(self._channel_names())
        self.d = d
        rngs = SeedTree(self.seed)
        g = torch.Generator().manual_seed(rngs.int_seed("embedded/basis"))
        q, _ = torch.linalg.qr(torch.randn(FEATURE_DIM, d, generator=g, dtype=torch.float64))
        self.basis = (q * np.sqrt(FEATURE_DIM / d)).float().contiguous()      # (384, d), orthogonal columns
        self.n_global = self._n_global()
        g2 = torch.Generator().manual_seed(rngs.int_seed("embedded/class_token"))
        q2, _ = torch.linalg.qr(torch.randn(FEATURE_DIM, self.n_global, generator=g2, dtype=torch.float64))
        self.token_basis = (q2 * np.sqrt(FEATURE_DIM / self.n_global)).numpy().astype(np.float32)
        ys = (np.arange(self.grid_size, dtype=np.float32) + 0.5) / self.grid_size * 2 - 1
        self._row = np.repeat(ys[:, None], self.grid_size, axis=1)

    @staticmethod
    def _channel_names() -> list[str]:
        names = []
        for c in ("c1", "c2"):
            names += [f"{c}_0", f"{c}_1", f"{c}_2", f"{c}_s0", f"{c}_s1"]
        names += ["lc_0", "lc_1", "la_0", "la_1", "l_s0", "l_s1", "l_s2"]
        names += ["gxx_f", "gyy_f", "gxy_f", "gxx_c", "gyy_c", "gxy_c", "cgrad"]
        names += ["dog_f", "dog1", "dog2", "dog1e", "dog2e"]
        names += ["row"]
        return names

    # global descriptor: per-channel mean and std, and per horizontal band (top / middle / bottom
    # third) an 8x8 chroma histogram, a 12-bin log-brightness histogram and an 8-bin gradient
    # energy histogram. Block weights (applied to bin frequencies): the chroma histogram carries
    # most of the weight - the colour distribution per band (grey asphalt and painted lines vs.
    # bark, dirt and undergrowth) is what separates look-alike scenes; the 30 channel means, which
    # average everything, get less relative weight and the stds half of that.
    _W_MEAN, _W_STD = 1.0, 0.5
    _W_CHROMA, _W_BRIGHT, _W_GRAD = 32.0, 8.0, 2.0
    _BANDS = 3
    _BAND_W = (2.0, 1.0, 1.0)        # top third (the horizon) counts twice: see the class docstring
    _CHROMA_BINS = 8
    _CHROMA_LIM = 0.6
    _BRIGHT_BINS = 12
    _GRAD_BINS = 8

    def _n_global(self) -> int:
        d = len(EmbeddedBackbone._channel_names())      # the token is made from the filter bank alone
        return 2 * d + self._BANDS * (self._CHROMA_BINS ** 2 + self._BRIGHT_BINS + self._GRAD_BINS)

    def channels(self, rgb224: np.ndarray) -> np.ndarray:
        """(224, 224, 3) uint8 -> (d, 56, 56) float32 filter-bank responses."""
        n, k = self.grid_size, self.cell
        f = rgb224.astype(np.float32) * (1.0 / 255.0)
        logc = np.log(f + 0.02)
        c1 = logc[..., 0] - logc[..., 1]
        c2 = logc[..., 2] - 0.5 * (logc[..., 0] + logc[..., 1])
        gray = f @ np.array([0.299, 0.587, 0.114], dtype=np.float32)
        L = np.log(gray + 0.01)
        Lb = _blur(L, 1.0)
        gx = cv2.Sobel(Lb, cv2.CV_32F, 1, 0, ksize=3) * 0.25
        gy = cv2.Sobel(Lb, cv2.CV_32F, 0, 1, ksize=3) * 0.25
        cgx1 = cv2.Sobel(c1, cv2.CV_32F, 1, 0, ksize=3) * 0.25
        cgy1 = cv2.Sobel(c1, cv2.CV_32F, 0, 1, ksize=3) * 0.25
        cgx2 = cv2.Sobel(c2, cv2.CV_32F, 1, 0, ksize=3) * 0.25
        cgy2 = cv2.Sobel(c2, cv2.CV_32F, 0, 1, ksize=3) * 0.25
        fine = L - Lb
        full = np.stack([c1, c2, L, c1 * c1, c2 * c2, L * L, gx * gx, gy * gy, gx * gy,
                         cgx1 * cgx1 + cgy1 * cgy1 + cgx2 * cgx2 + cgy2 * cgy2, fine * fine])
        P = full.reshape(full.shape[0], n, k, n, k).mean(axis=(2, 4))          # 4x4 cell means
        pc1, pc2, pL, pc1s, pc2s, pLs, pgxx, pgyy, pgxy, pcg, pfine = P

        def b(x, s):
            return _blur(np.ascontiguousarray(x), s)

        def std(m_sq, m):
            return np.sqrt(np.maximum(m_sq - m * m, 0.0))

        out = []
        for pc, pcs in ((pc1, pc1s), (pc2, pc2s)):
            m1 = b(pc, 1.5)
            out += [pc * 2, m1 * 2, b(pc, 4.0) * 2, std(pcs, pc) * 6, std(b(pcs, 1.5), m1) * 5]
        L1, L4 = b(pL, 1.5), b(pL, 4.0)
        lc = pL - L4
        mean_l = float(pL.mean())
        out += [lc * 2, b(lc, 1.5) * 2, pL - mean_l, L1 - mean_l,
                std(pLs, pL) * 4, std(b(pLs, 1.5), L1) * 3, std(b(pLs, 4.0), L4) * 2]
        out += [np.sqrt(b(pgxx, 1.0)) * 8, np.sqrt(b(pgyy, 1.0)) * 8, b(pgxy, 1.0) * 40]
        Lc = b(pL, 1.0)
        cgx = cv2.Sobel(Lc, cv2.CV_32F, 1, 0, ksize=3) * 0.25
        cgy = cv2.Sobel(Lc, cv2.CV_32F, 0, 1, ksize=3) * 0.25
        out += [np.sqrt(b(cgx * cgx, 1.5)) * 8, np.sqrt(b(cgy * cgy, 1.5)) * 8, b(cgx * cgy, 1.5) * 40]
        out += [np.sqrt(b(pcg, 1.0)) * 4]
        L25 = b(pL, 2.5)
        d1, d2 = pL - Lc, Lc - L25
        out += [np.sqrt(pfine) * 10, d1 * 6, d2 * 6, np.sqrt(b(d1 * d1, 1.5)) * 8, np.sqrt(b(d2 * d2, 1.5)) * 8]
        out += [self._row]
        return np.stack(out).astype(np.float32)

    def class_token_from(self, ch: np.ndarray, rgb224: np.ndarray) -> np.ndarray:
        """The class token from the filter bank's own channels `ch` (every embedded backbone's)."""
        d, h, w = ch.shape
        names = EmbeddedBackbone._channel_names()
        flat = ch.reshape(d, -1)
        parts = [flat.mean(1) * self._W_MEAN, flat.std(1) * self._W_STD]
        c1 = ch[names.index("c1_0")] / 2
        c2 = ch[names.index("c2_0")] / 2
        ge = np.sqrt(ch[names.index("gxx_f")] ** 2 + ch[names.index("gyy_f")] ** 2)
        n, k = self.grid_size, self.cell
        gray = rgb224.astype(np.float32).mean(2).reshape(n, k, n, k).mean(axis=(1, 3)) / 255.0
        lim = self._CHROMA_LIM
        edges = np.linspace(0, h, self._BANDS + 1).astype(int)
        for i in range(self._BANDS):
            sl = slice(edges[i], edges[i + 1])
            a, b = c1[sl].ravel(), c2[sl].ravel()
            hc, _, _ = np.histogram2d(np.clip(a, -lim, lim), np.clip(b, -lim, lim), bins=self._CHROMA_BINS,
                                      range=[[-lim, lim], [-lim, lim]])
            hb, _ = np.histogram(np.log2(gray[sl].ravel() + 1.0 / 256), bins=self._BRIGHT_BINS, range=(-8.0, 0.0))
            hg, _ = np.histogram(ge[sl].ravel(), bins=self._GRAD_BINS, range=(0.0, 4.0))
            m = float(a.size) / self._BAND_W[i]
            parts += [hc.ravel() * (self._W_CHROMA / m), hb * (self._W_BRIGHT / m), hg * (self._W_GRAD / m)]
        t = self.token_basis @ np.concatenate(parts).astype(np.float32)
        # unit length: the raw token's norm grows with how concentrated the histograms are and
        # spreads 1.7x within one environment, which L2 novelty reads as scene change
        # (docs/RESULTS.md, Table II); only the direction is kept, as cosine would
        return t / max(float(np.linalg.norm(t)), 1e-12)

    @property
    def token_signature(self) -> str:
        return f"{self.signature}:unit-token"

    def __call__(self, rgb224: np.ndarray) -> CoarseFeatures:
        rgb224 = self.prepare(rgb224)
        ch = self.channels(rgb224)
        token = self.class_token_from(ch, rgb224)
        return CoarseFeatures(torch.from_numpy(np.ascontiguousarray(ch)), token.astype(np.float32), self.basis)


class EmbeddedGeoBackbone(EmbeddedBackbone):
    """The embedded filter bank plus 17 geometry channels (groundness and 16 hidden units; 18 with
    a weights file that predicts raisedness too) from a small net trained offline, self-supervised
    from rendered depth (geometry.py: what it predicts, how it was trained). Per-pixel features only: the class token is the
    embedded backbone's (computed from the same 30 filter-bank channels), so novelty detection is
    unchanged. RGB in, as every
    backbone; the depth camera is used only to make the shipped weights."""
    name = "embedded-geo"

    def __init__(self, weights: str | None = None):
        from .geometry import load_geometry

        self.geometry = load_geometry(weights, n_in=9 * len(EmbeddedBackbone._channel_names()))
        self._signature = None
        super().__init__()

    def _channel_names(self) -> list[str]:
        outs = ["ground", "raised"][: self.geometry.n_outputs]
        outs += [f"out{i}" for i in range(len(outs), self.geometry.n_outputs)]
        return EmbeddedBackbone._channel_names() + outs + [f"geo{i}" for i in range(self.geometry.n_channels - len(outs))]

    def __call__(self, rgb224: np.ndarray) -> CoarseFeatures:
        rgb224 = self.prepare(rgb224)
        base = EmbeddedBackbone.channels(self, rgb224)
        token = self.class_token_from(base, rgb224)
        return CoarseFeatures(torch.from_numpy(self._with_geometry(base)), token.astype(np.float32), self.basis)

    def channels(self, rgb224: np.ndarray) -> np.ndarray:
        return self._with_geometry(EmbeddedBackbone.channels(self, rgb224))

    @property
    def signature(self) -> str:
        """The name and a digest of the geometry weights: other weights give other features (and
        another basis when their channel count differs), so a head trained on one is wrong on the other."""
        if self._signature is None:          # the weights are frozen: hash them once
            import hashlib

            h = hashlib.sha1()
            for k, v in sorted(self.geometry.state_dict().items()):
                h.update(k.encode())
                h.update(v.detach().cpu().numpy().tobytes())
            self._signature = f"{self.name}:{h.hexdigest()[:12]}"
        return self._signature

    def _with_geometry(self, base: np.ndarray) -> np.ndarray:
        return np.concatenate([base, self.geometry.channels(base)])


class EmbeddedInvBackbone(EmbeddedGeoBackbone):
    """embedded-geo's 47 channels projected onto the directions that read one world point the same
    from near and far (invariant.py: learned from the robot's own RGB-D drives, no labels); the
    class token is the embedded backbone's, so novelty detection is unchanged. RGB in; the depth
    camera was used only to make the shipped projection."""
    name = "embedded-inv"

    def __init__(self, weights: str | None = None, geometry_weights: str | None = None):
        from .invariant import InvariantProjection

        self.projection = InvariantProjection.load(weights)
        super().__init__(weights=geometry_weights)
        if self.projection.n_in != len(EmbeddedGeoBackbone._channel_names(self)):
            raise UserError(f"the invariant projection takes {self.projection.n_in} channels, "
                            f"the geometry weights give {len(EmbeddedGeoBackbone._channel_names(self))}")

    def _channel_names(self) -> list[str]:
        return [f"inv{i}" for i in range(self.projection.k)]

    def geo_channels(self, rgb224: np.ndarray) -> np.ndarray:
        """embedded-geo's channels, the projection's input."""
        return EmbeddedGeoBackbone.channels(self, rgb224)

    def channels(self, rgb224: np.ndarray) -> np.ndarray:
        return self.projection.apply(self.geo_channels(rgb224))

    def __call__(self, rgb224: np.ndarray) -> CoarseFeatures:
        rgb224 = self.prepare(rgb224)
        base = EmbeddedBackbone.channels(self, rgb224)
        token = self.class_token_from(base, rgb224)
        inv = self.projection.apply(self._with_geometry(base))
        return CoarseFeatures(torch.from_numpy(inv), token.astype(np.float32), self.basis)

    @property
    def signature(self) -> str:
        """The name and a digest of the geometry weights and the projection."""
        if self._signature is None:
            import hashlib

            h = hashlib.sha1(EmbeddedGeoBackbone.signature.fget(self).encode())
            for a in (self.projection.mean, self.projection.std, self.projection.W):
                h.update(np.ascontiguousarray(a).tobytes())
            self._signature = f"{self.name}:{h.hexdigest()[:12]}"
        return self._signature


# --------------------------------------------------------------------------------------------
# registry
# --------------------------------------------------------------------------------------------

def resolve_name(name: str = "auto", weights: str | None = None) -> str:
    """The backbone `name` stands for on this machine: "auto" is "dinov2-vits14" when DINOv2
    weights are given or in the torch hub cache, else "embedded-geo" (what get_backbone builds)."""
    from . import dinov2

    if name == "auto":
        return "dinov2-vits14" if weights is not None or dinov2.cached_weights_path() is not None else "embedded-geo"
    return "dinov2-vits14" if name == "dinov2" else name


def get_backbone(name: str = "auto", weights: str | None = None, allow_download: bool = False,
                 dinov2_precision: str = "auto", dinov2_input: tuple[int, int] = (INPUT_SIZE, INPUT_SIZE)) -> Backbone:
    """Backbone by name. "auto": DINOv2 ViT-S/14 if weights are given or in the torch hub cache,
    else embedded-geo. `weights`: the DINOv2 file, for embedded-geo another geometry weights file,
    for embedded-inv another projection file. `dinov2_precision` (auto | bf16 | fp32) and
    `dinov2_input` ((H, W), multiples of 14): DinoV2Backbone's precision and input_shape."""
    from . import dinov2

    opts = dict(precision=dinov2_precision, input_shape=tuple(dinov2_input))
    if name == "auto":
        name = resolve_name(name, weights)
    if name == "embedded":
        return EmbeddedBackbone()
    if name == "embedded-geo":
        return EmbeddedGeoBackbone(weights=weights)
    if name == "embedded-inv":
        return EmbeddedInvBackbone(weights=weights)
    if name in ("dinov2-vits14", "dinov2"):
        return dinov2.DinoV2Backbone(weights=weights, allow_download=allow_download, **opts)
    raise UserError(f"unknown backbone {name!r} (known: auto, {', '.join(BACKBONES)})")
