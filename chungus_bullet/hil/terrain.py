"""Terrain-change trigger: ask when the route ahead crosses ground that looks unlike the ground
the robot is about to drive onto, and the head calls it as good (not a paper trigger; opt-in).

Why: at night the head maps a pond and the mud around it like the lawn (0.9-1.0), and the
familiarity gate does not help - its reconstruction error on them is that of the lawn
(familiarity 1.00 on dark lot* seed 1's mud and water, docs/RESULTS_NAV.md). No label ranks
them below the ground: the paper's triggers fire on whole images, whose class token at night is
mostly darkness, and a random intra pair rarely lands on a puddle. The features do tell them
apart from the lawn the robot stands on: the cosine distance of a mud or water pixel's feature to
the nearest feature of the ground 0.8-1.5 m ahead is 0.16-0.28 (median per frame), against
0.05-0.13 for lawn and asphalt pixels farther along the same route.

So, per frame (hil/loop.py), with the controller's route ahead projected into the image:

1. the reference: features of small patches around the route's pixels `REF` m along it (the
   ground the robot drives onto next);
2. along the route from `AHEAD[0]` to `AHEAD[1]` m, nearest first: a route pixel whose patch's
   median distance to the nearest reference feature is above `CHANGE`, and which the head calls
   traversable (calibrated above `VOUCHED`) - new ground that nothing has taught the head about;
3. the intra pair is that pixel against the reference pixel nearest it along the route: the
   annotator ranks the new terrain against the ground the robot is on;
4. when the answer is "equal", the asked patch's features join the reference for the rest of the
   session (`memory`, at most MEMORY rows): ground that only looks different under another light
   is asked about once.

Only what to ask about comes from this; the map's values still come from the head alone. The
thresholds are cosine distances of the embedded-geo backbone's features (measured on it).

Pure numpy; the features come from a callable (model.features_at on one frame's features).
"""
from __future__ import annotations

from typing import Callable

import numpy as np

REF = (0.8, 1.5)        # [m] along the route: the ground the robot drives onto next
AHEAD = (1.5, 4.0)      # [m] ... and what the route crosses after it
CHANGE = 0.22           # median cosine distance of a patch to the nearest reference feature
VOUCHED = 0.3           # the head's calibrated value at the pixel is above this (it calls it ground)
PATCH = 4               # [px] spacing of the 3 x 3 patch around a route pixel
MIN_SEPARATION = 20.0   # [px] the two pixels of the pair at least this far apart
MEMORY = 900            # features of "equal" terrain answers kept (100 asks' patches)


def _patch_points(pixels: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(M, 2) float points of the 3 x 3 patches around `pixels` ((N, 2) x, y) that fall on
    `valid` pixels, and (M,) the index of the route pixel each belongs to."""
    h, w = valid.shape
    off = np.array([(dx, dy) for dy in (-PATCH, 0, PATCH) for dx in (-PATCH, 0, PATCH)], float)
    pts = (pixels[:, None, :] + off[None, :, :]).reshape(-1, 2)
    owner = np.repeat(np.arange(len(pixels)), len(off))
    xi, yi = np.rint(pts[:, 0]).astype(int), np.rint(pts[:, 1]).astype(int)
    inside = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
    ok = np.zeros(len(pts), bool)
    ok[inside] = valid[yi[inside], xi[inside]]
    return pts[ok], owner[ok]


def _unit(f: np.ndarray) -> np.ndarray:
    f = np.asarray(f, np.float64)
    return f / np.maximum(np.linalg.norm(f, axis=1, keepdims=True), 1e-12)


def patch_features(features_at: Callable[[np.ndarray], np.ndarray], pixel, valid: np.ndarray) -> np.ndarray:
    """(M, D) unit features of the 3 x 3 patch around one pixel (x, y) (its valid pixels)."""
    pts, _ = _patch_points(np.asarray(pixel, float).reshape(1, 2), valid)
    return _unit(features_at(pts)) if len(pts) else np.zeros((0, 0))


def terrain_change(features_at: Callable[[np.ndarray], np.ndarray], pixels: np.ndarray, along: np.ndarray,
                   valid: np.ndarray, trav: np.ndarray, change: float = CHANGE, vouched: float = VOUCHED,
                   memory: np.ndarray | None = None) -> tuple[int, tuple[int, int, int, int]] | None:
    """(route index, intra pair (xa, ya, xb, yb)) of the first route pixel `AHEAD` that looks unlike
    the route's pixels `REF` m along and that the head calls ground (see the module docstring), or
    None. `pixels`: (N, 2) x, y of the route's points in the image (NaN: not in view); `along`:
    (N,) metres along the route; `valid`: (H, W) bool, pickable pixels; `trav`: (H, W) the head's
    calibrated traversability; `features_at`: (M, 2) float points -> (M, D) features; `memory`:
    (K, D) unit features that also count as the ground (terrain asks answered "equal" so far: a lit
    patch of asphalt, once answered, does not fire again)."""
    pixels = np.asarray(pixels, float).reshape(-1, 2)
    along = np.asarray(along, float).reshape(-1)
    h, w = valid.shape
    seen = np.isfinite(pixels).all(1)
    xi = np.clip(np.rint(np.nan_to_num(pixels[:, 0])).astype(int), 0, w - 1)
    yi = np.clip(np.rint(np.nan_to_num(pixels[:, 1])).astype(int), 0, h - 1)
    seen &= (pixels[:, 0] >= 0) & (pixels[:, 0] < w) & (pixels[:, 1] >= 0) & (pixels[:, 1] < h)
    seen &= valid[yi, xi]
    ref = np.nonzero(seen & (along >= REF[0]) & (along < REF[1]))[0]
    ahead = np.nonzero(seen & (along >= AHEAD[0]) & (along <= AHEAD[1]))[0]
    ahead = ahead[trav[yi[ahead], xi[ahead]] > vouched]
    if len(ref) < 2 or len(ahead) == 0:
        return None
    rpts, _ = _patch_points(pixels[ref], valid)
    apts, owner = _patch_points(pixels[ahead], valid)
    if len(rpts) < 4 or len(apts) == 0:
        return None
    f = features_at(np.concatenate([rpts, apts]))
    R, A = _unit(f[:len(rpts)]), _unit(f[len(rpts):])
    if memory is not None and len(memory) and memory.shape[1] == R.shape[1]:
        R = np.concatenate([R, memory])
    d = 1.0 - (A @ R.T).max(1)
    for k in range(len(ahead)):                      # nearest first (the route is in order)
        mine = d[owner == k]
        if len(mine) < 3 or float(np.median(mine)) <= change:
            continue
        i = ahead[k]
        # the reference pixel nearest it along the route, far enough apart in the image
        for j in ref[np.argsort(-along[ref])]:
            if np.hypot(xi[i] - xi[j], yi[i] - yi[j]) >= MIN_SEPARATION:
                return int(i), (int(xi[i]), int(yi[i]), int(xi[j]), int(yi[j]))
    return None
