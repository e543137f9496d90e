"""The view-invariant projection of backbone "embedded-inv" (docs/ARCHITECTURE.md, "Backbones").

embedded-geo's 47 channels change with distance: a texture filter sized in pixels sees a finer
texture on far ground, its 16-px context and the geometry net's hidden units mix in the horizon
(`chungus-bullet eval features`: 35-76 % of the free ground at 4-6 m reads closer to the
obstacles than to near ground). This module keeps only what does not change when the *same
world point* is seen from another place, learned from the robot's own RGB-D drives with no
class ids and no traversability:

    input    the 47 channels x (1, row, row^2) = 141 values per cell, standardised (the row
             terms let a linear map undo what perspective does to a texture: on the ground a
             row is a distance)
    pairs    cell i of frame A and the cell of frame B its world point projects to (depth +
             pose, visible in B: depth agrees within 3 % + 5 cm), frames 1-6 m apart along
             routes in worlds no evaluation uses (tools/train_invariant.py)
    fit      the generalised eigenproblem S_view w = lambda S_total w, where S_total is the
             cells' covariance and S_view half the covariance of a pair's difference: lambda is
             the share of a direction's variance that changes between two views of one point
             (a slow-feature / linear discriminant analysis with points as classes)
    output   the directions with lambda <= MAX_VIEW_SHARE, each of unit variance

The projection is linear and applied per cell, so it costs one small matrix product and the
backbone hands fewer channels to the upsampler than embedded-geo does.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import UserError

ROW_DEGREE = 2            # input terms: channels x row^p, p = 0..ROW_DEGREE
MAX_VIEW_SHARE = 0.3      # keep directions whose variance changes at most this much between views
RIDGE = 1e-3              # added to S_total (standardised inputs: unit variance each)
N_TOTAL = 300_000         # cells sampled for S_total
N_PAIRS = 400_000         # pairs sampled for S_view


def default_weights_path() -> Path:
    return Path(__file__).resolve().parents[2] / "assets" / "embedded_inv" / "projection.npz"


def expand(X: np.ndarray, row_index: int, degree: int = ROW_DEGREE) -> np.ndarray:
    """(N, C) channels -> (N, C * (degree + 1)): the channels times row^0..row^degree."""
    r = X[:, row_index:row_index + 1]
    return np.concatenate([X * r ** p for p in range(degree + 1)], axis=1)


@dataclass
class InvariantProjection:
    mean: np.ndarray          # (P,) float64 mean of the expanded inputs
    std: np.ndarray           # (P,) float64 their std
    W: np.ndarray             # (P, k) float64 the kept directions (W^T S_total W = I)
    view_share: np.ndarray    # (k,) lambda of each kept direction
    row_index: int            # which input channel is the image row
    n_in: int                 # input channels (before expansion)

    @property
    def k(self) -> int:
        return int(self.W.shape[1])

    def __post_init__(self):
        # the standardisation folded into the map: y = X_exp @ A + c
        self._A = (self.W / self.std[:, None]).astype(np.float32)
        self._c = (-(self.mean / self.std) @ self.W).astype(np.float32)

    def apply(self, ch: np.ndarray) -> np.ndarray:
        """(n_in, h, w) channels -> (k, h, w) float32."""
        C, h, w = ch.shape
        if C != self.n_in:
            raise UserError(f"the invariant projection takes {self.n_in} channels, got {C}")
        X = expand(ch.reshape(C, h * w).T, self.row_index)
        return np.ascontiguousarray((X @ self._A + self._c).T.reshape(self.k, h, w))

    def save(self, path: str | Path) -> None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, mean=self.mean, std=self.std, W=self.W, view_share=self.view_share,
                 row_index=np.int64(self.row_index), n_in=np.int64(self.n_in))

    @classmethod
    def load(cls, path: str | Path | None = None) -> InvariantProjection:
        path = Path(path) if path is not None else default_weights_path()
        if not path.is_file():
            raise UserError(f"{path}: invariant projection missing (make it with tools/train_invariant.py)")
        try:
            with np.load(path, allow_pickle=False) as z:
                return cls(z["mean"], z["std"], z["W"], z["view_share"], int(z["row_index"]), int(z["n_in"]))
        except Exception as exc:          # a file that is not ours: one line, not a traceback
            raise UserError(f"{path}: not an invariant projection file ({type(exc).__name__})") from None


def fit_projection(X: np.ndarray, a: np.ndarray, b: np.ndarray, row_index: int, rng: np.random.Generator,
                   max_view_share: float = MAX_VIEW_SHARE, n_total: int = N_TOTAL, n_pairs: int = N_PAIRS,
                   ridge: float = RIDGE) -> InvariantProjection:
    """Fit on cells X (N, C) and pairs (a[i], b[i]) of rows of X that show one world point."""
    from scipy.linalg import eigh

    if len(a) == 0 or len(X) < 2:
        raise UserError("no correspondences to fit the invariant projection on")
    cells = rng.choice(len(X), min(n_total, len(X)), replace=False)
    E = expand(X[cells].astype(np.float64), row_index)
    mean, std = E.mean(0), E.std(0) + 1e-6
    Z = (E - mean) / std
    S_total = Z.T @ Z / len(Z) + ridge * np.eye(Z.shape[1])
    pairs = rng.choice(len(a), min(n_pairs, len(a)), replace=False)
    D = (expand(X[a[pairs]].astype(np.float64), row_index) - expand(X[b[pairs]].astype(np.float64), row_index)) / std
    S_view = D.T @ D / (2 * len(D))
    lam, V = eigh(S_view, S_total)                  # ascending; V^T S_total V = I
    keep = lam <= max_view_share
    if not keep.any():
        raise UserError(f"no direction changes less than {max_view_share:.0%} between views")
    return InvariantProjection(mean, std, V[:, keep], lam[keep], row_index, X.shape[1])


# ---------------------------------------------------------------- correspondences (the training tool)

def cell_points(depth: np.ndarray, sky: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray, n: int,
                max_depth: float = 15.0) -> tuple[np.ndarray, np.ndarray]:
    """The world point at the centre of each cell of an n x n grid over the image: (n*n, 3), and
    which cells have one (not sky, depth in (0, max_depth))."""
    H, W = depth.shape
    v = ((np.arange(n) + 0.5) * H / n).astype(int)
    u = ((np.arange(n) + 0.5) * W / n).astype(int)
    vv, uu = np.meshgrid(v, u, indexing="ij")
    d = depth[vv, uu].astype(np.float64)
    ok = ~sky[vv, uu] & np.isfinite(d) & (d > 0) & (d < max_depth)
    x = (uu - K[0, 2]) / K[0, 0] * d
    y = (vv - K[1, 2]) / K[1, 1] * d
    Pc = np.stack([x, y, d], -1).reshape(-1, 3)
    T = np.asarray(T_world_cam, np.float64)
    return Pc @ T[:3, :3].T + T[:3, 3], ok.ravel()


def project_cells(P: np.ndarray, depth: np.ndarray, sky: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray,
                  n: int, tol: float = 0.03, tol_abs: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Where world points P (M, 3) fall on another frame's n x n grid: (M,) cell index, and whether
    the point is visible there (in the image, not sky, its depth within tol * z + tol_abs of the
    frame's depth: not hidden behind something)."""
    T = np.linalg.inv(np.asarray(T_world_cam, np.float64))
    Pc = P @ T[:3, :3].T + T[:3, 3]
    z = Pc[:, 2]
    zs = np.maximum(z, 1e-6)
    u = K[0, 0] * Pc[:, 0] / zs + K[0, 2]
    v = K[1, 1] * Pc[:, 1] / zs + K[1, 2]
    H, W = depth.shape
    inside = (z > 0.1) & (u >= 0) & (u < W) & (v >= 0) & (v < H)
    ui = np.clip(u, 0, W - 1).astype(int)
    vi = np.clip(v, 0, H - 1).astype(int)
    seen = depth[vi, ui]
    vis = inside & ~sky[vi, ui] & np.isfinite(seen) & (np.abs(seen - z) < tol * z + tol_abs)
    return np.minimum(vi * n // H, n - 1) * n + np.minimum(ui * n // W, n - 1), vis
