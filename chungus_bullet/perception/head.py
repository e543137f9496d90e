"""Traversability head and its loss (paper Sec. III-A); its training is perception/train.py.

Head (1x1 convolutions): 384 -> 128, ReLU -> 1, sigmoid = traversability p_t; branch from the
128-D hidden: 128 -> 384 = reconstruction p_r. Per-pixel novelty = MSE(p_r, x) over the 384 dims.

Loss over a set of pairs (a, b) with ordinal labels t (t = +1: b more traversable):
    d = p_b - p_a
    L_RIZZ = mean_{t != 0} max(0, m - t d)^2 + mean_{t = 0} d^2       (m = 0.5; empty term = 0)
    L = L_RIZZ + gamma * (mean_pairs MSE(x_a, p_r_a) + mean_pairs MSE(x_b, p_r_b))   (gamma = 0.1)

Training (perception/train.py) sees only the features at labelled pixels.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

FEATURE_DIM = 384


@dataclass(frozen=True)
class HeadConfig:
    in_dim: int = FEATURE_DIM
    hidden: int = 128
    margin: float = 0.5          # L_RIZZ margin m
    gamma: float = 0.1           # weight of the reconstruction MSE
    steps: int = 100             # Adam steps per (re)training (full batch)
    lr: float = 1e-2
    weight_decay: float = 0.0
    batch_pairs: int = 65536     # full batch when there are at most this many pairs

    def __post_init__(self):
        if self.in_dim <= 0 or self.hidden <= 0:
            raise ValueError("in_dim and hidden must be positive")
        if self.margin < 0 or self.gamma < 0:
            raise ValueError("margin and gamma must be non-negative")
        if self.steps < 0 or self.lr <= 0 or self.batch_pairs <= 0:
            raise ValueError("steps >= 0, lr > 0, batch_pairs > 0 required")

    def to_dict(self) -> dict:
        return asdict(self)


# The human-in-the-loop retrains (tens of images, ~100 pixels) take 60 Adam steps instead of 100:
# heads trained on 30-image x 2-pair subsets of the seed-1 dataset (4 environments x 6 subsets,
# scored on each environment's validation pairs) reach the same HDR_0.1 / 0.25 / 0.5 with 60 steps
# (0.172 / 0.126 / 0.144) as with 100 (0.167 / 0.127 / 0.142), at 60% of the cost. Offline
# training (thousands of images) keeps 100 (80 steps already cost HDR there).
HIL_STEPS = 60
HIL_HEAD_CONFIG = HeadConfig(steps=HIL_STEPS)


@dataclass
class TrainStats:
    steps: int
    pairs: int
    pixels: int
    loss_first: float
    loss_last: float
    seconds: float
    retries: int = 0             # refits at a lower learning rate after a collapsed fit (model.retrain)


class TraversabilityHead(nn.Module):
    def __init__(self, config: HeadConfig = HeadConfig()):
        super().__init__()
        self.config = config
        self.fc1 = nn.Conv2d(config.in_dim, config.hidden, 1)
        self.fc2 = nn.Conv2d(config.hidden, 1, 1)
        self.recon = nn.Conv2d(config.hidden, config.in_dim, 1)

    def init_seeded(self, generator: torch.Generator) -> TraversabilityHead:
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


def evaluate_loss(head: TraversabilityHead, X, ia, ib, t, config: HeadConfig = HeadConfig()) -> float:
    X = torch.as_tensor(np.asarray(X, dtype=np.float32))
    with torch.no_grad():
        p, r = head.forward_pixels(X)
        mse = ((r - X) ** 2).mean(1)
        ia = torch.as_tensor(np.asarray(ia, dtype=np.int64))
        ib = torch.as_tensor(np.asarray(ib, dtype=np.int64))
        tt = torch.as_tensor(np.asarray(t, dtype=np.float32))
        return float(head_loss(p[ia], p[ib], tt, mse[ia], mse[ib], config.margin, config.gamma))
