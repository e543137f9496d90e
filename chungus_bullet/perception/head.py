"""Traversability head, its loss and from-scratch training (DESIGN.md section 2).

Head (1x1 convolutions): 384 -> 128, ReLU -> 1, sigmoid = traversability p_t; branch from the
128-D hidden: 128 -> 384 = reconstruction p_r. Per-pixel novelty = MSE(p_r, x) over the 384 dims.

Loss over a set of pairs (a, b) with ordinal labels t (t = +1: b more traversable):
    d = p_b - p_a
    L_RIZZ = mean_{t != 0} max(0, m - t d)^2 + mean_{t = 0} d^2       (m = 0.5; empty term = 0)
    L = L_RIZZ + gamma * (mean_pairs MSE(x_a, p_r_a) + mean_pairs MSE(x_b, p_r_b))   (gamma = 0.1)

Training sees only the features at labelled pixels: `train_head(X, ia, ib, t)` with X (P, 384) the
unique labelled pixels and (ia, ib) each pair's row indices into X. Adam, seeded init and batch
order (torch.Generator), deterministic. When the features lie in a known subspace
(`basis` (384, d), orthogonal columns, as for the embedded backbone), the same loss is evaluated in
factored form - mathematically identical, ~4x fewer FLOPs:
    W1 x = (W1 B) phi,  |Wr h + br - x|^2 = h'Gh + 2h'(Wr'br) - 2h'(Wr'B)phi - 2 br'B phi + |br|^2 + |x|^2.
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from ..seeding import SeedTree

FEATURE_DIM = 384


@dataclass(frozen=True)
class HeadConfig:
    in_dim: int = FEATURE_DIM
    hidden: int = 128
    margin: float = 0.5          # L_RIZZ margin m
    gamma: float = 0.1           # weight of the reconstruction MSE
    steps: int = 200             # Adam steps per (re)training
    lr: float = 1e-2
    weight_decay: float = 0.0
    batch_pairs: int = 4096      # full batch when there are at most this many pairs

    def __post_init__(self):
        if self.in_dim <= 0 or self.hidden <= 0:
            raise ValueError("in_dim and hidden must be positive")
        if self.margin < 0 or self.gamma < 0:
            raise ValueError("margin and gamma must be non-negative")
        if self.steps < 0 or self.lr <= 0 or self.batch_pairs <= 0:
            raise ValueError("steps >= 0, lr > 0, batch_pairs > 0 required")

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class TrainStats:
    steps: int
    pairs: int
    pixels: int
    loss_first: float
    loss_last: float
    seconds: float


class TraversabilityHead(nn.Module):
    def __init__(self, config: HeadConfig = HeadConfig()):
        super().__init__()
        self.config = config
        self.fc1 = nn.Conv2d(config.in_dim, config.hidden, 1)
        self.fc2 = nn.Conv2d(config.hidden, 1, 1)
        self.recon = nn.Conv2d(config.hidden, config.in_dim, 1)

    def init_seeded(self, generator: torch.Generator) -> "TraversabilityHead":
        """PyTorch's default conv init (uniform +-1/sqrt(fan_in)), drawn from `generator`."""
        with torch.no_grad():
            for conv in (self.fc1, self.fc2, self.recon):
                bound = 1.0 / np.sqrt(conv.in_channels)
                conv.weight.copy_((torch.rand(conv.weight.shape, generator=generator) * 2 - 1) * bound)
                conv.bias.copy_((torch.rand(conv.bias.shape, generator=generator) * 2 - 1) * bound)
        return self

    # weights as matrices
    def W1(self):
        return self.fc1.weight.view(self.fc1.out_channels, self.fc1.in_channels)

    def W2(self):
        return self.fc2.weight.view(1, self.fc2.in_channels)

    def Wr(self):
        return self.recon.weight.view(self.recon.out_channels, self.recon.in_channels)

    def forward(self, x: torch.Tensor):
        """x (B, 384, H, W) -> (p_t (B, 1, H, W), p_r (B, 384, H, W))."""
        h = F.relu(self.fc1(x))
        return torch.sigmoid(self.fc2(h)), self.recon(h)

    def forward_pixels(self, x: torch.Tensor):
        """x (N, 384) -> (p_t (N,), p_r (N, 384))."""
        h = F.relu(F.linear(x, self.W1(), self.fc1.bias))
        p = torch.sigmoid(F.linear(h, self.W2(), self.fc2.bias))[:, 0]
        return p, F.linear(h, self.Wr(), self.recon.bias)

    def pixel_mse(self, x: torch.Tensor) -> torch.Tensor:
        """Per-pixel reconstruction MSE (novelty), x (N, 384) -> (N,)."""
        _, r = self.forward_pixels(x)
        return ((r - x) ** 2).mean(1)

    def traversability_from_hidden_pre(self, hpre: torch.Tensor) -> torch.Tensor:
        """hpre (128, H, W) = W1 x + b1 (already upsampled) -> p_t (H, W)."""
        c, H, W = hpre.shape
        h = F.relu(hpre).reshape(c, H * W)
        return torch.sigmoid(self.W2() @ h + self.fc2.bias[:, None])[0].reshape(H, W)


def rizz_loss(pa: torch.Tensor, pb: torch.Tensor, t: torch.Tensor, margin: float = 0.5) -> torch.Tensor:
    """L_RIZZ: mean squared hinge over unequal pairs + mean squared difference over equal pairs."""
    d = pb - pa
    t = t.to(d.dtype)
    ineq = t != 0
    zero = d.sum() * 0.0
    l_ineq = (torch.clamp(margin - t[ineq] * d[ineq], min=0.0) ** 2).mean() if bool(ineq.any()) else zero
    eq = ~ineq
    l_eq = (d[eq] ** 2).mean() if bool(eq.any()) else zero
    return l_ineq + l_eq


def head_loss(pa, pb, t, mse_a, mse_b, margin: float = 0.5, gamma: float = 0.1) -> torch.Tensor:
    """Total loss: L_RIZZ + gamma * (mean MSE_a + mean MSE_b)."""
    if pa.numel() == 0:
        return pa.sum() * 0.0
    return rizz_loss(pa, pb, t, margin) + gamma * (mse_a.mean() + mse_b.mean())


class _Factored:
    """Evaluates the head on features x = B phi from the coefficients phi (d per pixel)."""

    def __init__(self, basis: torch.Tensor, X: torch.Tensor):
        self.B = basis.float()
        s2 = float((self.B[:, 0] ** 2).sum())
        self.phi = (X @ self.B) / s2                          # (P, d)
        self.xx = (X * X).sum(1)                              # |x|^2 per pixel

    def forward(self, head: TraversabilityHead, idx: torch.Tensor | None = None):
        phi = self.phi if idx is None else self.phi[idx]
        xx = self.xx if idx is None else self.xx[idx]
        W1, Wr, br = head.W1(), head.Wr(), head.recon.bias
        h = F.relu(phi @ (W1 @ self.B).T + head.fc1.bias)
        p = torch.sigmoid(h @ head.W2().T + head.fc2.bias)[:, 0]
        G = Wr.T @ Wr
        M = Wr.T @ self.B                                      # (128, d)
        v = Wr.T @ br
        u = self.B.T @ br
        sq = ((h @ G) * h).sum(1) + 2 * (h @ v) - 2 * ((h @ M) * phi).sum(1) - 2 * (phi @ u) + (br * br).sum() + xx
        return p, sq.clamp_min(0.0) / self.B.shape[0]


def factorable(X: torch.Tensor, basis: torch.Tensor | None, tol: float = 1e-4) -> bool:
    """True when every row of X lies in the span of the basis' columns (checked numerically)."""
    if basis is None or X.shape[0] == 0:
        return False
    B = basis.float()
    s2 = float((B[:, 0] ** 2).sum())
    res = X - (X @ B) @ B.T / s2
    return float(res.abs().max()) <= tol * max(1.0, float(X.abs().max()))


def train_head(X, ia, ib, t, config: HeadConfig = HeadConfig(), seed: int = 0,
               basis: torch.Tensor | None = None) -> tuple[TraversabilityHead, TrainStats]:
    """Train a fresh head from scratch on pixel features X (P, 384) and pairs (ia, ib, t).

    Same inputs + seed -> bit-identical weights."""
    t0 = time.perf_counter()
    X = torch.as_tensor(np.asarray(X, dtype=np.float32)) if not torch.is_tensor(X) else X.float()
    ia = torch.as_tensor(np.asarray(ia, dtype=np.int64))
    ib = torch.as_tensor(np.asarray(ib, dtype=np.int64))
    t = torch.as_tensor(np.asarray(t, dtype=np.float32))
    rngs = SeedTree(int(seed))
    head = TraversabilityHead(config).init_seeded(torch.Generator().manual_seed(rngs.int_seed("head/init")))
    n = int(ia.numel())
    if n == 0 or config.steps == 0:
        return head, TrainStats(0, n, int(X.shape[0]), float("nan"), float("nan"), time.perf_counter() - t0)
    fact = _Factored(basis, X) if factorable(X, basis) else None
    opt = torch.optim.Adam(head.parameters(), lr=config.lr, weight_decay=config.weight_decay, foreach=True)
    gen = torch.Generator().manual_seed(rngs.int_seed("head/batches"))
    full = n <= config.batch_pairs
    perm, pos = None, 0
    first = last = float("nan")
    for step in range(config.steps):
        if full:
            if fact is not None:
                p, mse = fact.forward(head)
            else:
                p, r = head.forward_pixels(X)
                mse = ((r - X) ** 2).mean(1)
            pa, pb, ma, mb, tt = p[ia], p[ib], mse[ia], mse[ib], t
        else:
            if perm is None or pos + config.batch_pairs > n:
                perm, pos = torch.randperm(n, generator=gen), 0
            sel = perm[pos:pos + config.batch_pairs]
            pos += config.batch_pairs
            idx = torch.cat([ia[sel], ib[sel]])
            if fact is not None:
                p, mse = fact.forward(head, idx)
            else:
                p, r = head.forward_pixels(X[idx])
                mse = ((r - X[idx]) ** 2).mean(1)
            k = sel.numel()
            pa, pb, ma, mb, tt = p[:k], p[k:], mse[:k], mse[k:], t[sel]
        loss = head_loss(pa, pb, tt, ma, mb, config.margin, config.gamma)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        lv = float(loss.detach())
        if step == 0:
            first = lv
        last = lv
    head.eval()
    for prm in head.parameters():
        prm.requires_grad_(False)
    return head, TrainStats(config.steps, n, int(X.shape[0]), first, last, time.perf_counter() - t0)


def evaluate_loss(head: TraversabilityHead, X, ia, ib, t, config: HeadConfig = HeadConfig()) -> float:
    X = torch.as_tensor(np.asarray(X, dtype=np.float32))
    with torch.no_grad():
        p, r = head.forward_pixels(X)
        mse = ((r - X) ** 2).mean(1)
        ia = torch.as_tensor(np.asarray(ia, dtype=np.int64))
        ib = torch.as_tensor(np.asarray(ib, dtype=np.int64))
        tt = torch.as_tensor(np.asarray(t, dtype=np.float32))
        return float(head_loss(p[ia], p[ib], tt, mse[ia], mse[ib], config.margin, config.gamma))
