"""Which pixels of a colour image show anything: the camera's own limit, not the head's.

At night (the dark lot) most of the image outside the flashlight cone and the street lights'
pools is sensor noise around black. A head trained on a few labels scores such pixels as whatever
the darkest labelled thing was (a car, a trunk: an obstacle), and fusing that into the map turned
everything unlit around the robot into a wall (dark lot seed 9: a red disc of radius 6 m around
the start after the robot's first turn), so the cheapest way on was over whatever *was* lit - a
parking block included. A pixel the camera cannot resolve from its own noise says nothing about
the ground.

The camera's noise model (CameraFrame.noise: per-pixel variance = shot * L + read_std^2 for a
signal L in [0, 1], what a camera's gain calibration gives) sets the threshold:

    visible = blur(L, window) >= max(floor, L*),    L* / sqrt(shot L* + read_std^2) = min_snr
    L = mean(R, G, B) / 255

i.e. a pixel is visible where its expected brightness (the 15 px box blur averages the noise out)
is at least `min_snr` noise standard deviations. min_snr = 1: L* = 0.056 for the dark lot's
sensor (shot 0.04, read 0.03), and the floor 0.02 for the day worlds' (0.004, 0.004), where no
pixel of 40 frames per preset world falls below it (the darkest are ~0.08: tyres, shadows under
cars), so daylight runs are unchanged. A stricter min_snr = 2 (L* = 0.18 at night) also drops the
dim fringe of the flashlight cone, where the young head is worst (88-96% of free ground at 0.05 -
0.15 fused as an obstacle in the first 8 s) - but with it the dim flanks of parked cars and most
of a curb are dropped too, and the robot drove into cars (docs/RESULTS.md).
tools/diag_visibility.py (git 709ed89) printed the per-world and per-class table.

Used by the navigation map (a pixel that is not visible is not fused: its cells keep what they
had, the prior if nothing) and by the HiL selection (not visible: not asked about, like the sky).
"""
from __future__ import annotations

import math

import numpy as np

MIN_SNR = 1.0            # expected brightness / noise std below which a pixel shows nothing
FLOOR = 0.02             # threshold without a noise model (blurred luminance in [0, 1])
WINDOW = 15              # [px] box blur before the threshold


def blurred_luminance(rgb: np.ndarray, window: int = WINDOW) -> np.ndarray:
    """(H, W) float32: mean(R, G, B) in [0, 1] (uint8 input scaled by 1/255), box-blurred."""
    import cv2

    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"expected an (H, W, 3) image, got shape {rgb.shape}")
    lum = rgb.astype(np.float32).mean(axis=2)
    if rgb.dtype == np.uint8:
        lum *= np.float32(1.0 / 255.0)
    if window > 1:
        lum = cv2.blur(lum, (int(window), int(window)), borderType=cv2.BORDER_REPLICATE)
    return lum


def brightness_threshold(noise=(0.0, 0.0), min_snr: float = MIN_SNR, floor: float = FLOOR) -> float:
    """The luminance L* at which L / sqrt(shot L + read_std^2) = min_snr (at least `floor`);
    `noise` = (shot, read_std). min_snr <= 0: 0 (every pixel is visible)."""
    if min_snr <= 0:
        return 0.0
    shot, read = (max(float(v), 0.0) for v in noise)
    k2 = float(min_snr) ** 2
    l_star = 0.5 * (k2 * shot + math.sqrt((k2 * shot) ** 2 + 4.0 * k2 * read * read))
    return max(float(floor), l_star)


def visible_mask(rgb: np.ndarray, noise=(0.0, 0.0), min_snr: float = MIN_SNR, floor: float = FLOOR,
                 window: int = WINDOW, lum: np.ndarray | None = None) -> np.ndarray:
    """(H, W) bool: pixels bright enough to show something through the camera's noise (see the
    module docstring). min_snr <= 0: every pixel. `lum`: this image's `blurred_luminance` when the
    caller has it already."""
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"visible_mask expects an (H, W, 3) image, got shape {rgb.shape}")
    thr = brightness_threshold(noise, min_snr, floor)
    if thr <= 0:
        return np.ones(rgb.shape[:2], bool)
    return (blurred_luminance(rgb, window) if lum is None else lum) >= np.float32(thr)


def frame_visible(frame, min_snr: float = MIN_SNR, lum: np.ndarray | None = None) -> np.ndarray:
    """visible_mask of a camera frame with its own noise model (`frame.noise`, if it has one)."""
    return visible_mask(frame.rgb, getattr(frame, "noise", (0.0, 0.0)), min_snr, lum=lum)
