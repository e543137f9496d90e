"""Pixel selection for HiL pair labels (paper Sec. III-C; paper Sec. III-C and Table III).

Strategies:
- ``random``: every pixel uniformly random among the valid pixels.
- ``smart`` (paper default): intra pair random; cross pair = the new image's pixel of highest
  reconstruction error (novelty) vs the old image's pixel of lowest reconstruction error.
- ``smart-both``: cross pair as smart; intra pair = highest vs lowest error pixel of the new image.
- ``manual``: the annotator picks every pixel; the selector only proposes starting positions
  (random, as for ``random``) that the annotator moves.

Valid pixels: never sky, never outside the image, at least ``margin`` pixels from the border.

Degenerate pairs (both pixels on one object or region, which teach the ranking loss nothing but
"equal"):
- an intra pair's two pixels are at least ``min_distance`` pixels apart;
- when a segment map is known (simulator frames: body uid x class id), the second pixel of a
  random intra pair is drawn from a *different* segment when such a pixel exists at that distance;
  otherwise the segment rule is relaxed first, then the distance rule (halved until it fits).
- smart-both's highest and lowest error pixels obey the same distance rule (the lowest-error pixel
  is searched among pixels far enough from the highest one).
Cross pairs compare two different images, so they cannot be degenerate in this sense.

Targeted asks (ours, not the paper's: docs/ARCHITECTURE.md, "Asks"): ``select_target`` puts the
intra pair's first pixel on what closed the robot's way (a re-route ask), ``select_unfamiliar``
on a near blob the head was never taught about.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import UserError

STRATEGIES = ("random", "smart", "smart-both", "manual")


@dataclass(frozen=True)
class SelectionConfig:
    strategy: str = "smart"
    margin: int = 16            # [px] keep away from the image border (room for the crosshair)
    min_distance: float = 40.0  # [px] minimum distance between the two pixels of an intra pair

    def __post_init__(self):
        if self.strategy not in STRATEGIES:
            raise UserError(f"unknown selection strategy {self.strategy!r}; choose one of {', '.join(STRATEGIES)}")
        if self.margin < 0:
            raise UserError(f"selection margin must be >= 0, got {self.margin}")
        if self.min_distance < 0:
            raise UserError(f"selection min_distance must be >= 0, got {self.min_distance}")


def valid_mask(shape: tuple[int, int], sky: np.ndarray | None = None, margin: int = 16) -> np.ndarray:
    """(H, W) bool: pixels that may be picked (inside the border margin, not sky)."""
    h, w = shape[:2]
    mask = np.zeros((h, w), dtype=bool)
    if h > 2 * margin and w > 2 * margin:
        mask[margin:h - margin, margin:w - margin] = True
    if sky is not None:
        if sky.shape[:2] != (h, w):
            raise ValueError(f"sky mask shape {sky.shape} does not match image {(h, w)}")
        mask &= ~sky.astype(bool)
    return mask


def _no_valid(what: str) -> UserError:
    return UserError(f"no pixel to label in {what}: the image is all sky or border")


def _random_pixel(rng: np.random.Generator, mask: np.ndarray) -> tuple[int, int]:
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        raise _no_valid("this image")
    i = int(rng.integers(len(xs)))
    return int(xs[i]), int(ys[i])


def _far_mask(mask: np.ndarray, x: int, y: int, min_distance: float) -> np.ndarray:
    h, w = mask.shape
    yy, xx = np.ogrid[:h, :w]
    return mask & ((xx - x) ** 2 + (yy - y) ** 2 >= min_distance ** 2)


def _second_pixel(rng, mask, x, y, min_distance, segments=None) -> tuple[int, int]:
    """A random valid pixel far from (x, y), on a different segment when one is known."""
    d = float(min_distance)
    while True:
        far = _far_mask(mask, x, y, d)
        if segments is not None:
            other = far & (segments != segments[y, x])
            if other.any():
                return _random_pixel(rng, other)
        if far.any():
            return _random_pixel(rng, far)
        if d < 1.0:
            break
        d /= 2.0
    # a single valid pixel: the pair is degenerate whatever we do; pick it twice
    return _random_pixel(rng, mask)


def _extreme_pixel(score: np.ndarray, mask: np.ndarray, highest: bool) -> tuple[int, int]:
    if not mask.any():
        raise _no_valid("this image")
    s = np.where(mask, score, -np.inf if highest else np.inf)
    idx = int(np.argmax(s) if highest else np.argmin(s))
    y, x = divmod(idx, score.shape[1])
    return int(x), int(y)


def select_intra(strategy: str, rng: np.random.Generator, mask: np.ndarray,
                 novelty: np.ndarray | None = None, segments: np.ndarray | None = None,
                 min_distance: float = 40.0) -> tuple[int, int, int, int]:
    """Pixels (xa, ya, xb, yb) of the intra-image pair in the new image."""
    if strategy == "smart-both":
        if novelty is None:
            raise ValueError("smart-both needs the novelty (reconstruction error) map")
        xa, ya = _extreme_pixel(novelty, mask, highest=True)
        d = float(min_distance)
        far = _far_mask(mask, xa, ya, d)
        while not far.any() and d >= 1.0:
            d /= 2.0
            far = _far_mask(mask, xa, ya, d)
        xb, yb = _extreme_pixel(novelty, far if far.any() else mask, highest=False)
        return xa, ya, xb, yb
    if strategy not in STRATEGIES:
        raise UserError(f"unknown selection strategy {strategy!r}")
    xa, ya = _random_pixel(rng, mask)
    xb, yb = _second_pixel(rng, mask, xa, ya, min_distance, segments)
    return xa, ya, xb, yb


def select_cross(strategy: str, rng: np.random.Generator, mask_new: np.ndarray, mask_old: np.ndarray,
                 novelty_new: np.ndarray | None = None, novelty_old: np.ndarray | None = None
                 ) -> tuple[int, int, int, int]:
    """Pixels (x_new, y_new, x_old, y_old) of the cross-image pair (new image vs old image)."""
    if strategy in ("smart", "smart-both"):
        if novelty_new is None or novelty_old is None:
            raise ValueError(f"{strategy} needs the novelty maps of both images")
        xn, yn = _extreme_pixel(novelty_new, mask_new, highest=True)
        xo, yo = _extreme_pixel(novelty_old, mask_old, highest=False)
        return xn, yn, xo, yo
    xn, yn = _random_pixel(rng, mask_new)
    xo, yo = _random_pixel(rng, mask_old)
    return xn, yn, xo, yo


FREE_ABOVE = 0.6            # predicted traversability of the free pixel a target is compared with
NEAR = 4.0                  # [m] ... within this depth (when a depth image is known)


def _near_pixels(mask: np.ndarray, depth: np.ndarray | None) -> np.ndarray:
    """`mask` within NEAR metres when a depth image is known and any pixel is that close."""
    if depth is not None:
        close = mask & (np.asarray(depth) <= NEAR)
        if close.any():
            return close
    return mask


def snap_pixel(mask: np.ndarray, target, snap: float = 8.0) -> tuple[int, int] | None:
    """The `mask` pixel (x, y) nearest the point `target` (x, y), if one is within `snap` px."""
    h, w = mask.shape
    tx, ty = int(round(float(target[0]))), int(round(float(target[1])))
    n = int(math.ceil(snap))
    y0, y1, x0, x1 = max(ty - n, 0), min(ty + n + 1, h), max(tx - n, 0), min(tx + n + 1, w)
    if y0 >= y1 or x0 >= x1:
        return None
    ys, xs = np.nonzero(mask[y0:y1, x0:x1])
    if xs.size == 0:
        return None
    d2 = (xs + x0 - tx) ** 2 + (ys + y0 - ty) ** 2
    k = int(np.argmin(d2))
    if d2[k] > snap ** 2:
        return None
    return int(xs[k] + x0), int(ys[k] + y0)


def select_target(rng: np.random.Generator, mask: np.ndarray, trav: np.ndarray, target,
                  depth: np.ndarray | None = None, min_distance: float = 40.0, snap: float = 8.0
                  ) -> tuple[int, int, int, int] | None:
    """Intra pair for a re-route ask (nav/reroute.py): the target pixel (x, y) - where the cell
    that closed the robot's way lands in this image - snapped to the nearest valid pixel within
    `snap` px, and a random near pixel predicted above FREE_ABOVE at least `min_distance` away
    (any valid pixel that far if none is). None when the target is not on a valid pixel."""
    snapped = snap_pixel(mask, target, snap)
    if snapped is None:
        return None
    xa, ya = snapped
    high = _far_mask(_near_pixels(mask, depth) & (trav > FREE_ABOVE), xa, ya, min_distance)
    if not high.any():
        high = _far_mask(mask, xa, ya, min_distance)
        if not high.any():
            return None
    xb, yb = _random_pixel(rng, high)
    return xa, ya, xb, yb


UNFAMILIAR_BELOW = 0.5      # familiarity of a pixel the head cannot vouch for
UNFAMILIAR_NEAR = 3.0       # [m] only what the robot is about to reach
UNFAMILIAR_MIN_PIXELS = 1500   # ... in one connected blob at least this big (~1.5% of 240x424)
UNFAMILIAR_VOUCHED = 0.3    # the head's calibrated value there is above this (it would call it ground)


def unfamiliar_blob(familiarity: np.ndarray | None, trav: np.ndarray, mask: np.ndarray,
                    depth: np.ndarray | None = None, near: float = UNFAMILIAR_NEAR,
                    min_pixels: int = UNFAMILIAR_MIN_PIXELS) -> np.ndarray | None:
    """The largest connected blob of near valid pixels that are unfamiliar to the head
    (familiarity below UNFAMILIAR_BELOW) and that it calls traversable (calibrated value above
    UNFAMILIAR_VOUCHED): (H, W) bool, or None when there is none of `min_pixels`. This is the
    "something I have not been taught about is right ahead" trigger (not a paper trigger)."""
    import cv2

    if familiarity is None:
        return None
    cand = mask & (np.asarray(familiarity) < UNFAMILIAR_BELOW) & (np.asarray(trav) > UNFAMILIAR_VOUCHED)
    if depth is not None:
        cand &= np.asarray(depth) <= near
    if cand.sum() < min_pixels:
        return None
    _, lab, stats, _ = cv2.connectedComponentsWithStats(cand.astype(np.uint8), connectivity=8)
    k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    if stats[k, cv2.CC_STAT_AREA] < min_pixels:
        return None
    return lab == k


def select_unfamiliar(rng: np.random.Generator, mask: np.ndarray, blob: np.ndarray,
                      familiarity: np.ndarray, depth: np.ndarray | None = None,
                      min_distance: float = 40.0) -> tuple[int, int, int, int] | None:
    """Intra pair for an unfamiliar ask: the blob's innermost pixel (farthest from its edge, so
    the crosshair is on the thing, not on the ground at its border) against a random familiar
    near pixel at least `min_distance` away. None without such a pixel."""
    import cv2

    dist = cv2.distanceTransform(blob.astype(np.uint8), cv2.DIST_L2, 5)
    ys, xs = np.nonzero(dist >= 0.9 * dist.max())           # the innermost ridge; of it, the pixel
    cy, cx = np.nonzero(blob)                               # nearest the blob's centroid
    k = int(np.argmin((ys - cy.mean()) ** 2 + (xs - cx.mean()) ** 2))
    ya, xa = int(ys[k]), int(xs[k])
    fam = mask & (np.asarray(familiarity) >= 0.9) & ~blob
    if depth is not None:
        close = fam & (np.asarray(depth) <= NEAR)
        if close.any():
            fam = close
    far = _far_mask(fam, xa, ya, min_distance)
    if not far.any():
        return None
    xb, yb = _random_pixel(rng, far)
    return xa, ya, xb, yb


def segment_map(segmentation: np.ndarray | None, class_ids: np.ndarray | None) -> np.ndarray | None:
    """One id per region: body uid x class id (the ground is one body with many terrain classes)."""
    if segmentation is None and class_ids is None:
        return None
    if segmentation is None:
        return class_ids.astype(np.int64)
    seg = segmentation.astype(np.int64) + 1
    if class_ids is None:
        return seg
    return seg * 256 + class_ids.astype(np.int64)
