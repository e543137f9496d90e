"""Procedurally drawn scenes with a ground-truth traversability map (for tests without the sim)."""
from __future__ import annotations

import cv2
import numpy as np

H, W = 240, 424
# (rgb mean, texture std, gt traversability)
MATERIALS = {
    "asphalt": ((95, 95, 100), 10, 1.0),
    "grass": ((70, 140, 50), 25, 0.85),
    "mud": ((110, 80, 50), 6, 0.35),
    "water": ((40, 70, 120), 3, 0.0),
    "rock": ((130, 125, 120), 30, 0.0),
}


def scene(seed: int, dark: bool = False, materials=("asphalt", "grass", "mud", "rock")):
    rng = np.random.default_rng(seed)
    rgb = np.zeros((H, W, 3), np.float32)
    gt = np.zeros((H, W), np.float32)
    horizon = int(rng.integers(60, 90))
    rgb[:horizon] = (150, 190, 230)
    sky = np.zeros((H, W), bool)
    sky[:horizon] = True
    # ground base + random polygons
    names = list(materials)
    base = names[int(rng.integers(0, 2))]
    regions = [(base, np.ones((H, W), bool))]
    for _ in range(4):
        name = names[int(rng.integers(0, len(names)))]
        m = np.zeros((H, W), np.uint8)
        cx, cy = rng.integers(0, W), rng.integers(horizon, H)
        pts = np.stack([cx + rng.integers(-120, 120, 6), cy + rng.integers(-50, 50, 6)], 1).astype(np.int32)
        cv2.fillPoly(m, [cv2.convexHull(pts)], 1)
        regions.append((name, m.astype(bool)))
    for name, mask in regions:
        col, tex, trav = MATERIALS[name]
        mask = mask & ~sky
        noise = rng.normal(0, tex, (H, W, 1)).astype(np.float32)
        rgb[mask] = (np.asarray(col, np.float32) + noise[mask] * np.array([1.0, 1.0, 1.0], np.float32))
        gt[mask] = trav
    if dark:
        yy, xx = np.mgrid[0:H, 0:W]
        light = 0.06 + 0.5 * np.exp(-(((xx - W / 2) / 150.0) ** 2 + ((yy - H) / 120.0) ** 2))
        rgb = rgb * light[..., None] + rng.normal(0, 1.5, rgb.shape)
    return np.clip(rgb, 0, 255).astype(np.uint8), gt, sky
