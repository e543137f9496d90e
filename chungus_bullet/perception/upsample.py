"""Feature upsampling guided by the image (paper Sec. III-A).

`JBU`: FeatUp's joint bilateral upsampler with a fixed (non-learned) range kernel on the guidance
colour. Each stage doubles the resolution:

    src_up = bicubic(src, guidance size)
    out(p) = sum_{q in 7x7 window of p} k_s(p - q) k_r(I_p, I_q) src_up(q) / sum_q k_s k_r

with k_s a Gaussian over the window's coordinates in [-1, 1] (sigma_spatial) and
k_r = exp(-|I_p - I_q|^2 / (2 sigma_range^2)) on the guidance image resized to the stage's output
size (FeatUp's softmax over the 49 taps of a temperature-scaled similarity is this kernel up to
the normalisation, which cancels). The guidance is standardised per channel over the image, so
sigma_range is in units of the image's own colour spread (the dark lot gets the same edges as a
sunny lot).

The upsampler is linear in the source features and its weights sum to one, so
`U(W x + b) = W U(x) + b`: a model may apply a linear layer on the coarse grid and upsample the
(fewer) output channels instead. The weights depend only on the guidance; `plan(...)` computes them
once per image and `apply(plan, src)` reuses them (prediction and `features_at` share a plan).

`Bilinear`: plain bilinear resize to the target size (the option the JBU is compared with).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial

import numpy as np
import torch
import torch.nn.functional as F

from .workers import n_workers, run_all, split

RADIUS = 3          # 7x7 window
_OFFSETS = [(dy, dx) for dy in range(-RADIUS, RADIUS + 1) for dx in range(-RADIUS, RADIUS + 1)]
SPLIT_MIN_ELEMENTS = 1 << 16    # smaller work runs in one pass: the split would cost more than it saves


def _shares(elements: int) -> int:
    """How many perception workers a piece of work of this many elements is split across."""
    return n_workers() if elements >= SPLIT_MIN_ELEMENTS else 1


@dataclass
class UpsamplePlan:
    """Per-image upsampling weights: one (49, H_k, W_k) tensor per JBU stage (empty for bilinear)."""
    kind: str
    src_size: tuple[int, int]
    out_size: tuple[int, int]
    stage_sizes: list = field(default_factory=list)      # output (H, W) of each stage
    stage_weights: list = field(default_factory=list)    # (49, H, W) float32, normalised over taps


def _guidance(rgb: torch.Tensor) -> torch.Tensor:
    """(3, H, W) float in [0, 1] -> per-channel standardised guidance."""
    g = rgb.float()
    mean = g.mean(dim=(1, 2), keepdim=True)
    std = g.std(dim=(1, 2), keepdim=True).clamp_min(1e-3)
    return (g - mean) / std


class Upsampler:
    kind = "base"

    def plan(self, guidance_rgb: torch.Tensor, src_size: tuple[int, int]) -> UpsamplePlan:
        raise NotImplementedError

    def apply(self, plan: UpsamplePlan, src: torch.Tensor) -> torch.Tensor:
        """src (C, h, w) -> (C, H, W) at plan.out_size."""
        raise NotImplementedError

    def __call__(self, guidance_rgb: torch.Tensor, src: torch.Tensor) -> torch.Tensor:
        return self.apply(self.plan(guidance_rgb, tuple(src.shape[-2:])), src)


class Bilinear(Upsampler):
    kind = "bilinear"

    def __init__(self, out_size: tuple[int, int] | None = None):
        self.out_size = out_size

    def plan(self, guidance_rgb, src_size):
        out = self.out_size or tuple(guidance_rgb.shape[-2:])
        return UpsamplePlan("bilinear", tuple(src_size), tuple(out))

    def apply(self, plan, src):
        return F.interpolate(src[None], size=plan.out_size, mode="bilinear", align_corners=False)[0]


class JBU(Upsampler):
    """Stack of x2 joint bilateral upsampling stages (FeatUp's JBU, fixed range kernel).

    stages=None: as many x2 stages as needed for the source to reach the guidance size
    (16 -> 256 for DINOv2 at 224 needs 4, FeatUp's stack; 56 -> 224 needs 2).
    """
    kind = "jbu"

    def __init__(self, stages: int | None = None, sigma_spatial: float = 1.0, sigma_range: float = 0.4):
        if sigma_spatial <= 0 or sigma_range <= 0:
            raise ValueError("sigma_spatial and sigma_range must be positive")
        self.stages = stages
        self.sigma_spatial = float(sigma_spatial)
        self.sigma_range = float(sigma_range)
        c = torch.tensor([o[0] for o in _OFFSETS], dtype=torch.float32) / RADIUS
        d = torch.tensor([o[1] for o in _OFFSETS], dtype=torch.float32) / RADIUS
        self._log_spatial = (-(c ** 2 + d ** 2) / (2 * self.sigma_spatial ** 2)).view(49, 1, 1)

    def n_stages(self, src_size, guide_size) -> int:
        if self.stages is not None:
            return self.stages
        n, s = 0, min(src_size)
        while s < min(guide_size):
            s *= 2
            n += 1
        return max(n, 1)

    def stage_weights(self, guide: torch.Tensor) -> torch.Tensor:
        """guide (3, H, W) standardised -> (49, H, W) kernel weights, normalised over the taps.
        One pass: sharing the taps among the perception workers did not make it faster."""
        _, H, W = guide.shape
        gp = F.pad(guide[None], (RADIUS,) * 4, mode="replicate")[0]
        logits = torch.empty(49, H, W)
        for k, (dy, dx) in enumerate(_OFFSETS):
            diff = gp[:, RADIUS + dy:RADIUS + dy + H, RADIUS + dx:RADIUS + dx + W] - guide
            torch.sum(diff.mul_(diff), dim=0, out=logits[k])
        logits.mul_(-1.0 / (2 * self.sigma_range ** 2)).add_(self._log_spatial)
        # the centre tap has logit 0 = the maximum, so exp cannot overflow
        w = logits.exp_()
        return w.div_(w.sum(0, keepdim=True))

    def plan(self, guidance_rgb: torch.Tensor, src_size) -> UpsamplePlan:
        guide = _guidance(guidance_rgb)
        gh, gw = guide.shape[-2:]
        n = self.n_stages(src_size, (gh, gw))
        h, w = src_size
        sizes, weights = [], []
        for _ in range(n):
            h, w = 2 * h, 2 * w
            if (h, w) == (gh, gw):
                g = guide
            elif h <= gh and w <= gw:
                g = F.interpolate(guide[None], size=(h, w), mode="area")[0]
            else:
                g = F.interpolate(guide[None], size=(h, w), mode="bilinear", align_corners=False)[0]
            sizes.append((h, w))
            weights.append(self.stage_weights(g))
        return UpsamplePlan("jbu", tuple(src_size), (h, w), sizes, weights)

    @staticmethod
    def apply_stage(src: torch.Tensor, size, weights: torch.Tensor) -> torch.Tensor:
        """One x2 stage. The channels are shared among the perception workers (workers.py: each
        channel is computed exactly as in one pass); a source that needs gradients
        (`sample_points`) runs in one pass."""
        H, W = size
        if src.requires_grad and torch.is_grad_enabled():
            return JBU._stage(src, H, W, weights)
        out = torch.empty(src.shape[0], H, W, dtype=src.dtype)

        def share(c0: int, c1: int) -> None:
            JBU._stage(src[c0:c1], H, W, weights, out=out[c0:c1])

        run_all([partial(share, c0, c1) for c0, c1 in split(src.shape[0], _shares(src.shape[0] * H * W))])
        return out

    @staticmethod
    def _stage(src: torch.Tensor, H: int, W: int, weights: torch.Tensor, out: torch.Tensor | None = None):
        up = F.interpolate(src[None], size=(H, W), mode="bicubic", align_corners=False)
        up = F.pad(up, (RADIUS,) * 4, mode="replicate")[0]
        out = torch.zeros(src.shape[0], H, W, dtype=src.dtype) if out is None else out.zero_()
        for k, (dy, dx) in enumerate(_OFFSETS):
            out.addcmul_(up[:, RADIUS + dy:RADIUS + dy + H, RADIUS + dx:RADIUS + dx + W], weights[k])
        return out

    def apply(self, plan: UpsamplePlan, src: torch.Tensor) -> torch.Tensor:
        x = src
        for size, wts in zip(plan.stage_sizes, plan.stage_weights):
            x = self.apply_stage(x, size, wts)
        return x


def make_upsampler(name: str) -> Upsampler:
    from ..errors import UserError
    if name == "jbu":
        return JBU()
    if name == "bilinear":
        return Bilinear()
    raise UserError(f"unknown upsampler {name!r} (known: jbu, bilinear)")


def sample_points(upsampler: Upsampler, plan: UpsamplePlan, src: torch.Tensor, xy: np.ndarray,
                  image_size: tuple[int, int]) -> torch.Tensor:
    """Upsampled features of `src` (C, h, w) at pixels xy (N, 2) (x = col, y = row) of an image of
    `image_size` (H, W), sampled bilinearly from the upsampled map (which covers the same field of
    view). Exact, without upsampling all C channels: the upsampler is linear, so the feature at a
    point is sum_s A[p, s] src[:, s]; the rows A[p, :] are obtained as one vector-Jacobian product
    of the upsampler run on N channels (one per point)."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    n = xy.shape[0]
    if n == 0:
        return torch.zeros(0, src.shape[0])
    H, W = image_size
    grid = torch.empty(1, 1, n, 2, dtype=torch.float32)
    grid[0, 0, :, 0] = torch.from_numpy((2 * xy[:, 0] + 1) / W - 1)
    grid[0, 0, :, 1] = torch.from_numpy((2 * xy[:, 1] + 1) / H - 1)
    h, w = src.shape[-2:]
    with torch.enable_grad():
        z = torch.zeros(n, h, w, requires_grad=True)
        up = upsampler.apply(plan, z)                                  # (n, H', W')
        vals = F.grid_sample(up[None], grid, mode="bilinear", padding_mode="border", align_corners=False)
        vals = vals[0, :, 0, :]                                        # (n channels, n points)
        vals.diagonal().sum().backward()
    A = z.grad.reshape(n, h * w)                                       # (n, h*w)
    return A @ src.reshape(src.shape[0], h * w).T                      # (n, C)
