"""Per-pixel camera geometry without pybullet (the map and the HiL loop use it; importing
sim.sensors would load pybullet, which prints a banner).

    pixel_rays(shape, K) -> ((u - cx) / fx, (v - cy) / fy), cached per camera
    pixel_heights(depth, K, T_world_cam) -> world z of every pixel's 3-D point (NaN without depth)
"""
from __future__ import annotations

import numpy as np

_RAYS: dict = {}


def pixel_rays(shape, K) -> tuple[np.ndarray, np.ndarray]:
    """((u - cx) / fx, (v - cy) / fy) for every pixel of an image of `shape`; cached per camera."""
    K = np.asarray(K, dtype=np.float64)
    key = (tuple(shape), K.tobytes())
    if key not in _RAYS:
        H, W = shape
        v, u = np.mgrid[0:H, 0:W].astype(np.float32)
        if len(_RAYS) > 8:
            _RAYS.clear()
        _RAYS[key] = ((u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1])
    return _RAYS[key]


def pixel_heights(depth: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray) -> np.ndarray:
    """(H, W) float32 world height z of every pixel's 3-D point (NaN where the depth is not finite
    or not positive - the sky: it compares false with every height)."""
    ok = np.isfinite(depth) & (depth > 0)
    d = np.where(ok, depth, np.float32(0.0)).astype(np.float32)
    rx, ry = pixel_rays(d.shape, K)
    T = np.asarray(T_world_cam, np.float32)
    z = (T[2, 0] * rx + T[2, 1] * ry + T[2, 2]) * d + T[2, 3]
    return np.where(ok, z, np.float32(np.nan)).astype(np.float32)
