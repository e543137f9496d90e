"""Small real scenes for the HiL tests: a sky band, a road, grass, a rock (with ground truth)."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

H, W = 240, 424


def scene(variant: int = 0, dark: bool = False):
    """(rgb, gt traversability, sky mask, segments) of a synthetic camera image."""
    rng = np.random.default_rng(variant)
    rgb = np.zeros((H, W, 3), np.uint8)
    seg = np.zeros((H, W), np.int64)
    gt = np.zeros((H, W), np.float32)
    horizon = 80 + 10 * (variant % 3)
    rgb[:horizon] = (120, 170, 230)
    seg[:horizon] = 0
    sky = np.zeros((H, W), bool)
    sky[:horizon] = True
    # grass on the left, road in the middle, gravel right
    rgb[horizon:, : W // 3] = (60, 140, 50)
    gt[horizon:, : W // 3] = 0.85
    seg[horizon:, : W // 3] = 1
    rgb[horizon:, W // 3: 2 * W // 3] = (80, 80, 85)
    gt[horizon:, W // 3: 2 * W // 3] = 1.0
    seg[horizon:, W // 3: 2 * W // 3] = 2
    rgb[horizon:, 2 * W // 3:] = (150, 140, 120)
    gt[horizon:, 2 * W // 3:] = 0.8
    seg[horizon:, 2 * W // 3:] = 3
    cx = 100 + 40 * (variant % 5)
    cv2.circle(rgb, (cx, 180), 30, (110, 90, 70), -1)
    m = np.zeros((H, W), np.uint8)
    cv2.circle(m, (cx, 180), 30, 1, -1)
    gt[m > 0] = 0.0
    seg[m > 0] = 4
    noise = rng.normal(0, 6, rgb.shape)
    rgb = np.clip(rgb.astype(float) + noise, 0, 255).astype(np.uint8)
    if dark:
        rgb = (rgb.astype(float) * 0.15).astype(np.uint8)
    return rgb, gt, sky, seg


@pytest.fixture
def scenes():
    return [scene(i) for i in range(4)]
