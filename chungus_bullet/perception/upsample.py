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

import threading
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import partial

import numpy as np
import torch
import torch.nn.functional as F

from .workers import n_workers, run_all, split

# the sparse-dense product of JBU.stage_rows is all this uses of torch's sparse CSR tensors
warnings.filterwarnings("ignore", message="Sparse CSR tensor support is in beta")

RADIUS = 3          # 7x7 window
_OFFSETS = [(dy, dx) for dy in range(-RADIUS, RADIUS + 1) for dx in range(-RADIUS, RADIUS + 1)]
SPLIT_MIN_ELEMENTS = 1 << 16    # smaller work runs in one pass: the split would cost more than it saves


def _shares(elements: int) -> int:
    """How many perception workers a piece of work of this many elements is split across."""
    return n_workers() if elements >= SPLIT_MIN_ELEMENTS else 1


class StageWeights(Sequence):
    """The (49, H_k, W_k) weights of each JBU stage, each computed from its guidance the first
    time it is read (a prediction read only where the map reads it never needs the last stage's
    whole-image weights: `JBU.stage_at` takes them at its pixels; docs/ARCHITECTURE.md,
    "Perception speed")."""

    def __init__(self, fn, guides: list, eager: int):
        self._fn, self._guides = fn, guides
        self._w = [fn(g) if k < eager else None for k, g in enumerate(guides)]
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._guides)

    def __getstate__(self) -> dict:
        """Picklable (a resume snapshot holds the last prediction): the lock is made anew."""
        state = dict(self.__dict__)
        del state["_lock"]
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._lock = threading.Lock()

    def __getitem__(self, k):
        if isinstance(k, slice):
            return [self[i] for i in range(*k.indices(len(self)))]
        k = range(len(self))[k]
        with self._lock:
            if self._w[k] is None:
                self._w[k] = self._fn(self._guides[k])
            return self._w[k]


@dataclass
class UpsamplePlan:
    """Per-image upsampling weights: one (49, H_k, W_k) tensor per JBU stage (empty for bilinear)."""
    kind: str
    src_size: tuple[int, int]
    out_size: tuple[int, int]
    stage_sizes: list = field(default_factory=list)      # output (H, W) of each stage
    stage_weights: Sequence = field(default_factory=list)   # (49, H, W) float32, normalised over taps
    stage_guides: list = field(default_factory=list)     # (3, H, W) standardised guidance of each stage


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

    def plan(self, guidance_rgb: torch.Tensor, src_size, eager: int | None = None) -> UpsamplePlan:
        """eager: how many stages' weights are computed now (None: all, -1: all but the last); the
        rest when first read (StageWeights)."""
        guide = _guidance(guidance_rgb)
        gh, gw = guide.shape[-2:]
        n = self.n_stages(src_size, (gh, gw))
        h, w = src_size
        sizes, guides = [], []
        for _ in range(n):
            h, w = 2 * h, 2 * w
            if (h, w) == (gh, gw):
                g = guide
            elif h <= gh and w <= gw:
                g = F.interpolate(guide[None], size=(h, w), mode="area")[0]
            else:
                g = F.interpolate(guide[None], size=(h, w), mode="bilinear", align_corners=False)[0]
            sizes.append((h, w))
            guides.append(g)
        weights = StageWeights(self.stage_weights, guides, n if eager is None else (eager if eager >= 0 else n + eager))
        return UpsamplePlan("jbu", tuple(src_size), (h, w), sizes, weights, guides)

    def weights_at(self, guide: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
        """`stage_weights(guide)` at the output pixels q (N,) (flat indices), as (49, N): the same
        operators per element, computed only there."""
        _, H, W = guide.shape
        gp = F.pad(guide[None], (RADIUS,) * 4, mode="replicate")[0].reshape(3, -1)
        qy, qx = q // W, q % W
        base = (qy + RADIUS) * (W + 2 * RADIUS) + qx + RADIUS
        off = torch.tensor([dy * (W + 2 * RADIUS) + dx for dy, dx in _OFFSETS])
        taps = gp[:, base[None, :] + off[:, None]]                     # (3, 49, N)
        diff = taps - gp[:, base][:, None, :]
        logits = torch.sum(diff.mul_(diff), dim=0)
        logits.mul_(-1.0 / (2 * self.sigma_range ** 2)).add_(self._log_spatial.view(49, 1))
        w = logits.exp_()
        return w.div_(w.sum(0, keepdim=True))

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

    @staticmethod
    def window_sources(q: torch.Tensor, size, src_size) -> torch.Tensor:
        """The distinct flat source pixels (of a `src_size` grid), ascending, that `stage_rows`
        reads for the output pixels q of a `size` stage: each one's 7x7 source window. Source
        row r is read by output rows 2r - 6 .. 2r + 7 (`window_weights`' r0 = (y - 4) // 2 - 1;
        the clamped reads at the border fall in the same span), columns alike: one max-pool of
        the outputs' mask."""
        H, W = size
        h, w = src_size
        mask = torch.zeros(H * W)
        mask[q] = 1.0
        span = 4 * RADIUS + 2
        hit = F.max_pool2d(mask.view(1, 1, H, W), (span, 1), (2, 1), (2 * RADIUS, 0))
        hit = F.max_pool2d(hit, (1, span), (1, 2), (0, 2 * RADIUS))
        return torch.nonzero(hit.view(-1))[:, 0]

    @staticmethod
    def window_weights(size, weights: torch.Tensor, q: torch.Tensor):
        """The x2 stage to `size` as one linear map per output pixel: the bicubic x2
        (align_corners=False: output row y reads source rows (y - 1) // 2 - 1 .. + 2, clamped, with
        the cubic coefficients of its phase) then the 7x7 taps (the output clamped at its border:
        the replicate pad) weigh a 7x7 window of source pixels. For the output pixels q (N,) (flat)
        with the stage's weights there (49, N): (A (N, 49) over the window, its first source row
        r0 (N,), first column c0 (N,)); rows and columns outside the source are its clamped border."""
        H, W = size
        K = 2 * RADIUS + 1
        qy, qx = q // W, q % W
        r0 = torch.div(qy - RADIUS - 1, 2, rounding_mode="floor") - 1
        c0 = torch.div(qx - RADIUS - 1, 2, rounding_mode="floor") - 1
        # away from the border a window's source weights depend only on the output pixel's
        # parity: one GEMM per parity class (_WINDOW); at the border the taps are clamped
        inner = (qy >= RADIUS) & (qy < H - RADIUS) & (qx >= RADIUS) & (qx < W - RADIUS)
        group = torch.where(inner, (qy % 2) * 2 + qx % 2, 4)
        A = torch.empty(q.shape[0], K * K)
        Wt = weights.T
        for g in range(5):
            sel = torch.nonzero(group == g)[:, 0]
            if sel.numel() == 0:
                continue
            if g < 4:
                A[sel] = Wt[sel] @ _WINDOW[g]
            else:
                A[sel] = torch.bmm(_source_rows(qy[sel], H, r0[sel]).transpose(1, 2),
                                   torch.bmm(Wt[sel].reshape(-1, K, K), _source_rows(qx[sel], W, c0[sel]))
                                   ).reshape(-1, K * K)
        return A, r0, c0

    @staticmethod
    def stage_at(src: torch.Tensor, size, weights: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
        """`apply_stage(src, size, ...)` at the output pixels q (N,) (flat indices into `size`)
        only, (N, C); weights (49, N) are the stage's weights there (`weights_at`). Equal to the
        dense stage up to rounding (1e-6). See `stage_rows`."""
        C, h, w = src.shape
        return JBU.stage_rows(src.reshape(C, h * w).T.contiguous(), (h, w), size, weights, q)

    @staticmethod
    def stage_rows(rows: torch.Tensor, src_size, size, weights: torch.Tensor, q: torch.Tensor,
                   row_of: torch.Tensor | None = None) -> torch.Tensor:
        """`stage_at` from source pixels given as rows (M, C): the whole (h, w) source grid
        row-major, or with `row_of` (h * w,) the row of each source pixel (-1: not given; the
        pixels' windows must not read it, `window_sources`). Each output's 7x7 source window
        (`window_weights`) is applied as one sparse-dense product; the output pixels are shared
        among the perception workers. In CPU time 2-3x cheaper than the dense stage even at 90%
        of its pixels (C >= 47: the dense stage's 49 passes over the whole upsampled grid cost
        more than the gathers)."""
        H, W = size
        h, w = src_size
        if (H, W) != (2 * h, 2 * w):
            raise ValueError(f"stage_at needs a x2 stage, got {(h, w)} -> {(H, W)}")
        n, K, C = q.shape[0], 2 * RADIUS + 1, rows.shape[1]
        if C == 1:     # one channel (a logit): the bicubic on the whole grid costs less than composing
            return JBU._taps_at(rows, src_size, size, weights, q, row_of)
        out = torch.empty(n, C)
        k = torch.arange(K)

        def share(p0: int, p1: int) -> None:        # each output row computed as in one pass
            A, r0, c0 = JBU.window_weights(size, weights[:, p0:p1], q[p0:p1])
            rr = (r0[:, None] + k).clamp_(0, h - 1)                      # the bicubic's clamped reads
            cc = (c0[:, None] + k).clamp_(0, w - 1)
            idx = (rr[:, :, None] * w + cc[:, None, :]).reshape(-1)
            if row_of is not None:
                idx = row_of[idx]
            m = p1 - p0
            S = torch.sparse_csr_tensor(torch.arange(0, m * K * K + 1, K * K), idx, A.reshape(-1),
                                        size=(m, rows.shape[0]), check_invariants=False)
            out[p0:p1] = S @ rows

        run_all([partial(share, p0, p1) for p0, p1 in split(n, _shares(n * C * 4))])
        return out

    @staticmethod
    def _taps_at(rows, src_size, size, weights, q, row_of=None) -> torch.Tensor:
        """stage_rows for one channel as the dense stage computes it (the bicubic x2 of the
        source grid, its replicate pad, the 49 taps), the taps read at q only: (N, 1)."""
        H, W = size
        h, w = src_size
        if row_of is None:
            grid = rows[:, 0]
        else:
            grid = torch.zeros(h * w)
            given = torch.nonzero(row_of >= 0)[:, 0]
            grid[given] = rows[row_of[given], 0]
        up = F.interpolate(grid.view(1, 1, h, w), size=(H, W), mode="bicubic", align_corners=False)
        up = F.pad(up, (RADIUS,) * 4, mode="replicate").view(-1)
        Wp = W + 2 * RADIUS
        off = torch.tensor([dy * Wp + dx for dy, dx in _OFFSETS])
        base = (q // W + RADIUS) * Wp + q % W + RADIUS
        return (up[base[None, :] + off[:, None]] * weights).sum(0)[:, None]


def _cubic(t: float, A: float = -0.75) -> torch.Tensor:
    """torch's bicubic coefficients (A = -0.75) of the 4 source taps at fraction t."""
    def c1(x):
        return ((A + 2) * x - (A + 3)) * x * x + 1

    def c2(x):
        return ((A * x - 5 * A) * x + 8 * A) * x - 4 * A
    return torch.tensor([c2(t + 1.0), c1(t), c1(1.0 - t), c2(2.0 - t)], dtype=torch.float32)


def _source_matrix(parity: int) -> torch.Tensor:
    """(7 taps, 7 source offsets): the bicubic weights an interior output pixel of this parity
    gives its window's source pixels through each of the 7 tap offsets of one axis."""
    q = torch.tensor([2 * RADIUS + parity])
    return _source_rows(q, 4 * RADIUS, torch.div(q - RADIUS - 1, 2, rounding_mode="floor") - 1)[0]


def _source_rows(qc: torch.Tensor, size: int, start: torch.Tensor) -> torch.Tensor:
    """(N, 7 taps, 7 source offsets from `start`) bicubic weights along one axis for output
    coordinates qc, the taps clamped to [0, size) (the replicate pad of the upsampled source)."""
    K = 2 * RADIUS + 1
    yk = (qc[:, None] + torch.arange(-RADIUS, RADIUS + 1)).clamp_(0, size - 1)
    i0 = torch.div(yk - 1, 2, rounding_mode="floor")                    # floor(y / 2 - 1 / 4)
    cf = torch.where((yk % 2 == 0)[..., None], _cubic(0.75), _cubic(0.25))   # (N, 7, 4)
    R = torch.zeros(qc.shape[0], K, K)
    return R.scatter_add_(2, (i0 - 1 - start[:, None])[..., None] + torch.arange(4), cf)


_SOURCE = (_source_matrix(0), _source_matrix(1))
# (49 taps, 49 window pixels) for an interior output pixel of row parity g // 2, column parity g % 2
_WINDOW = tuple(torch.kron(_SOURCE[g // 2], _SOURCE[g % 2]).contiguous() for g in range(4))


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
