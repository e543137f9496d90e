"""Noise and drawing helpers of the procedural textures (sim/textures.py): tileable noise,
stones, strokes, cracks - all periodic, so textures tile.
"""
from __future__ import annotations

import math

import cv2
import numpy as np

# ----------------------------------------------------------------------------- noise helpers

def periodic_noise(shape: tuple[int, int], rng: np.random.Generator, beta: float = 2.0,
                   cutoff: float = 0.0) -> np.ndarray:
    """Tileable fractal noise, zero mean and unit std: white noise shaped by 1/f^(beta/2) amplitude.

    `cutoff` (cycles per texel) removes frequencies above it when > 0 (smoother fields)."""
    h, w = shape
    white = rng.standard_normal((h, w))
    fy = np.fft.fftfreq(h)[:, None]
    fx = np.fft.rfftfreq(w)[None, :]
    f = np.sqrt(fx * fx + fy * fy)
    f[0, 0] = 1.0
    amp = f ** (-beta / 2.0)
    amp[0, 0] = 0.0
    if cutoff > 0:
        amp *= np.exp(-(f / cutoff) ** 2)
    out = np.fft.irfft2(np.fft.rfft2(white) * amp, s=(h, w))
    std = out.std()
    return out / std if std > 0 else out


def band(shape, rng, lo_period: float, beta: float = 1.5) -> np.ndarray:
    """Noise with features no smaller than about `lo_period` texels."""
    return periodic_noise(shape, rng, beta=beta, cutoff=1.0 / max(lo_period, 1.0))


def to_u8(img: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def tint(base: tuple[float, float, float], field: np.ndarray, amount: float) -> np.ndarray:
    """Base colour modulated by a scalar field (brightness), float (H, W, 3)."""
    b = np.asarray(base, float)[None, None, :]
    return b * (1.0 + amount * field[..., None])


def wrap_positions(x: float, y: float, r: float, w: int, h: int):
    """(x, y) and its copies shifted by the period where a shape of radius r crosses an edge."""
    xs = [x] + ([x + w] if x - r < 0 else []) + ([x - w] if x + r >= w else [])
    ys = [y] + ([y + h] if y - r < 0 else []) + ([y - h] if y + r >= h else [])
    return [(a, b) for a in xs for b in ys]


def stones(img: np.ndarray, rng: np.random.Generator, count: int, rmin: float, rmax: float,
            palette: np.ndarray, shade: float = 0.35) -> None:
    """Draw shaded elliptical stones with wrap-around (in place, float image)."""
    h, w = img.shape[:2]
    for _ in range(count):
        x, y = rng.uniform(0, w), rng.uniform(0, h)
        a = rng.uniform(rmin, rmax)
        b = a * rng.uniform(0.55, 1.0)
        ang = rng.uniform(0, 180)
        col = palette[rng.integers(len(palette))] * rng.uniform(0.8, 1.15)
        dark = col * (1 - shade)
        light = np.minimum(col * (1 + shade * 0.6), 255)
        for px, py in wrap_positions(x, y, a + 2, w, h):
            c = (int(round(px * 4)), int(round(py * 4)))
            ax = (max(1, int(round(a * 4))), max(1, int(round(b * 4))))
            # shadow, body, highlight (light from the top-left)
            cv2.ellipse(img, (c[0] + 3, c[1] + 3), ax, ang, 0, 360, dark.tolist(), -1, cv2.LINE_AA, 2)
            cv2.ellipse(img, c, ax, ang, 0, 360, col.tolist(), -1, cv2.LINE_AA, 2)
            hl = (max(1, ax[0] // 2), max(1, ax[1] // 2))
            cv2.ellipse(img, (c[0] - ax[0] // 4, c[1] - ax[1] // 4), hl, ang, 0, 360,
                        light.tolist(), -1, cv2.LINE_AA, 2)


def strokes(img: np.ndarray, rng: np.random.Generator, count: int, length: tuple[float, float],
             palette: np.ndarray, thickness: int = 1, angle_center: float | None = None,
             angle_spread: float = math.pi) -> None:
    """Short line strokes (grass blades, straw, twigs), tileable, in place.

    Vectorised: random coloured impulses are smeared along a line kernel per orientation bin
    (cv2.filter2D on a wrap-padded canvas), then composited over the image by coverage."""
    h, w = img.shape[:2]
    if count < 400:
        strokes_direct(img, rng, count, length, palette, thickness, angle_center, angle_spread)
        return
    n_bins = 8 if angle_center is None else 4
    lmax = int(math.ceil(length[1])) + 1
    pad = lmax + 2
    acc_col = np.zeros((h + 2 * pad, w + 2 * pad, 3), np.float32)
    acc_cov = np.zeros((h + 2 * pad, w + 2 * pad), np.float32)
    per_bin = max(1, count // n_bins)
    for b in range(n_bins):
        if angle_center is None:
            ang = math.pi * (b + rng.random()) / n_bins
        else:
            ang = angle_center + angle_spread * (2 * (b + rng.random()) / n_bins - 1)
        for ln in (length[0] + (length[1] - length[0]) * f for f in (0.3, 0.8)):
            k = 2 * pad + 1
            ker = np.zeros((k, k), np.float32)
            dx, dy = math.cos(ang) * ln, math.sin(ang) * ln
            cv2.line(ker, (pad * 4, pad * 4), (int((pad + dx) * 4), int((pad + dy) * 4)), 1.0, thickness,
                     cv2.LINE_AA, 2)
            m = per_bin // 2
            ys, xs = rng.integers(0, h, m), rng.integers(0, w, m)
            shade = rng.uniform(0.75, 1.2, m)[:, None]
            c = palette[rng.integers(len(palette), size=m)] * shade
            src = np.zeros((h, w, 4), np.float32)       # colour (3) + coverage (1), one filter pass
            src[ys, xs, :3] = c
            src[ys, xs, 3] = 1.0
            src = np.pad(src, ((pad, pad), (pad, pad), (0, 0)), mode="wrap")
            out = cv2.filter2D(src, -1, ker, borderType=cv2.BORDER_CONSTANT)
            acc_cov += out[..., 3]
            acc_col += out[..., :3]
    cov = acc_cov[pad:pad + h, pad:pad + w]
    colr = acc_col[pad:pad + h, pad:pad + w] / np.maximum(cov, 1e-6)[..., None]
    a = np.clip(cov, 0, 1)[..., None]
    img[...] = img * (1 - a) + colr * a


def strokes_direct(img, rng, count, length, palette, thickness=1, angle_center=None, angle_spread=math.pi):
    h, w = img.shape[:2]
    for _ in range(count):
        x, y = rng.uniform(0, w), rng.uniform(0, h)
        ln = rng.uniform(*length)
        ang = rng.uniform(0, 2 * math.pi) if angle_center is None else \
            angle_center + rng.uniform(-angle_spread, angle_spread)
        col = (palette[rng.integers(len(palette))] * rng.uniform(0.75, 1.2)).tolist()
        dx, dy = math.cos(ang) * ln, math.sin(ang) * ln
        for px, py in wrap_positions(x, y, ln + 1, w, h):
            cv2.line(img, (int(px * 4), int(py * 4)), (int((px + dx) * 4), int((py + dy) * 4)),
                     col, thickness, cv2.LINE_AA, 2)


def cracks(img: np.ndarray, rng: np.random.Generator, count: int, color, steps: int = 40) -> None:
    h, w = img.shape[:2]
    for _ in range(count):
        x, y = rng.uniform(0, w), rng.uniform(0, h)
        ang = rng.uniform(0, 2 * math.pi)
        for _ in range(steps):
            ang += rng.normal(0, 0.5)
            nx, ny = x + 3 * math.cos(ang), y + 3 * math.sin(ang)
            for ox in (-w, 0, w):
                for oy in (-h, 0, h):
                    cv2.line(img, (int((x + ox) * 4), int((y + oy) * 4)),
                             (int((nx + ox) * 4), int((ny + oy) * 4)), color, 1, cv2.LINE_AA, 2)
            x, y = nx % w, ny % h


def blur_wrap(img: np.ndarray, k: int) -> np.ndarray:
    if k <= 1:
        return img
    pad = k
    big = np.pad(img, ((pad, pad), (pad, pad)) + ((0, 0),) * (img.ndim - 2), mode="wrap")
    return cv2.GaussianBlur(big, (0, 0), k / 3.0)[pad:-pad, pad:-pad]
