"""WVN's per-image features and segments (docs/ARCHITECTURE.md, "WVN"; WVN fact sheet sec. 4).

    dense = dense_features(coarse, (60, 106))        # (D, h, w) bilinear from the backbone grid
    seg = kmeans_segments(dense_coarse, dense, 20, gen)   # (h, w) int64 segment per label-grid pixel
    feats = segment_means(dense, seg)                # (S, D) one vector per segment

k-means is STEGO's (cosine distance, random-sample initialisation, <= 100 iterations, tolerance
1e-3) run on the backbone's own grid; every label-grid pixel then takes its nearest centre.
"""
from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F


def dense_features(grid: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """(D, h, w) coarse features -> (D, H, W) at `size`, bilinear (WVN upsamples the same way)."""
    return F.interpolate(grid[None].float(), size=tuple(size), mode="bilinear", align_corners=False)[0]


def kmeans_centres(x: torch.Tensor, k: int, gen: torch.Generator, iters: int = 100, tol: float = 1e-3) -> torch.Tensor:
    """Cosine k-means on the rows of x (N, D): (k', D) unit centres, k' = min(k, N)."""
    xn = F.normalize(x, dim=1)
    n = xn.shape[0]
    k = min(int(k), n)
    c = xn[torch.randperm(n, generator=gen)[:k]].clone()
    for _ in range(int(iters)):
        assign = (xn @ c.T).argmax(1)
        new = torch.zeros_like(c).index_add_(0, assign, xn)
        counts = torch.bincount(assign, minlength=k)
        empty = counts == 0
        new[empty] = c[empty]                     # an empty cluster keeps its centre
        new = F.normalize(new, dim=1)
        shift = (1.0 - (new * c).sum(1)).max().item()
        c = new
        if shift < tol:
            break
    return c


def kmeans_segments(coarse: torch.Tensor, dense: torch.Tensor, k: int, gen: torch.Generator,
                    iters: int = 100) -> np.ndarray:
    """Segments of an image: k-means on its coarse grid (D, h, w), every dense pixel (D, H, W)
    to its most similar centre; renumbered 0..S-1."""
    D = coarse.shape[0]
    c = kmeans_centres(coarse.reshape(D, -1).T, k, gen, iters)
    H, W = dense.shape[-2:]
    seg = (F.normalize(dense.reshape(D, -1).T, dim=1) @ c.T).argmax(1).numpy()
    _, seg = np.unique(seg, return_inverse=True)
    return seg.reshape(H, W).astype(np.int64)


def grid_segments(size: tuple[int, int], cell: int) -> np.ndarray:
    """Square cells of `cell` label-grid pixels (WVN's `grid` segmentation)."""
    H, W = size
    rows, cols = np.arange(H) // cell, np.arange(W) // cell
    return (rows[:, None] * (cols.max() + 1) + cols[None, :]).astype(np.int64)


def segment_means(dense: torch.Tensor, seg: np.ndarray) -> torch.Tensor:
    """(S, D) mean feature of each segment."""
    D = dense.shape[0]
    s = torch.from_numpy(seg.reshape(-1))
    n = int(s.max()) + 1
    sums = torch.zeros(n, D).index_add_(0, s, dense.reshape(D, -1).T)
    counts = torch.bincount(s, minlength=n).clamp_min(1)[:, None]
    return sums / counts
