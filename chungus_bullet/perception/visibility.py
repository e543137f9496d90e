"""Which pixels of a colour image show anything: the camera's own limit, not the head's.

At night (the dark lot) most of the image outside the flashlight cone and the street lights'
pools is sensor noise around black. A head trained on a few labels scores such pixels as
whatever the darkest labelled thing was (usually a car or a trunk: an obstacle), and fusing that
into the map turns everything unlit around the robot into a wall, so the cheapest way through is
over whatever *is* lit - a parking block included. A pixel darker than a human could make out in
the annotation view carries no appearance; it should say nothing about the ground.

    visible = blur(luminance, window) >= min_brightness          luminance = mean(R, G, B) / 255

The box blur (15 px) averages the sensor noise out (the dark lot's read noise is ~8/255 per
pixel) and keeps a small dark detail inside a lit region visible. min_brightness = 0.05 (~13/255):
measured on 40 frames of each preset world, no daylight pixel falls below it (the darkest are
~0.08: tyres, shadows under cars), while in the dark lot the unlit surroundings lie at ~0.02-0.04
and the lit ground at 0.1-0.5 (tools/diag_visibility.py prints the table).

Used by the navigation map (dark pixels are not fused: their cells keep what they had, the prior
if nothing) and by the HiL selection (dark pixels are not asked about, as with the sky).
"""
from __future__ import annotations

import numpy as np

MIN_BRIGHTNESS = 0.05    # blurred luminance in [0, 1] below which a pixel shows nothing
WINDOW = 15              # [px] box blur before the threshold


def visible_mask(rgb: np.ndarray, min_brightness: float = MIN_BRIGHTNESS, window: int = WINDOW) -> np.ndarray:
    """(H, W) bool: pixels bright enough to show something (see the module docstring).
    `min_brightness` <= 0: every pixel."""
    import cv2

    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"visible_mask expects an (H, W, 3) image, got shape {rgb.shape}")
    if min_brightness <= 0:
        return np.ones(rgb.shape[:2], bool)
    lum = rgb.astype(np.float32).mean(axis=2)
    if rgb.dtype == np.uint8:
        lum *= np.float32(1.0 / 255.0)
    if window > 1:
        lum = cv2.blur(lum, (int(window), int(window)), borderType=cv2.BORDER_REPLICATE)
    return lum >= np.float32(min_brightness)
