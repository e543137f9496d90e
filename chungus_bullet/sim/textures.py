"""Procedural textures (numpy + cv2): tileable material images for the ground and the objects.

Every function is deterministic from its `seed` and returns an RGB uint8 image (H, W, 3).
Ground materials are *tileable* (periodic noise from filtered white noise in the Fourier domain,
stones and strokes drawn with wrap-around), so the ground painter can sample them at world
coordinates modulo the period without visible seams.

    img = material("asphalt", size=256, seed=3)        # one of MATERIALS
    img = car_paint((200, 30, 30), size=128, seed=1)

`GROUND_TEXEL` is the world size of one texel of a ground material [m].
"""
from __future__ import annotations

import functools
import math
from typing import Callable

import cv2
import numpy as np

GROUND_TEXEL = 0.02          # [m] per texel of the ground materials (a 256 texture spans 5.12 m)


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


def _band(shape, rng, lo_period: float, beta: float = 1.5) -> np.ndarray:
    """Noise with features no smaller than about `lo_period` texels."""
    return periodic_noise(shape, rng, beta=beta, cutoff=1.0 / max(lo_period, 1.0))


def _to_u8(img: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def _tint(base: tuple[float, float, float], field: np.ndarray, amount: float) -> np.ndarray:
    """Base colour modulated by a scalar field (brightness), float (H, W, 3)."""
    b = np.asarray(base, float)[None, None, :]
    return b * (1.0 + amount * field[..., None])


def _wrap_positions(x: float, y: float, r: float, w: int, h: int):
    """(x, y) and its copies shifted by the period where a shape of radius r crosses an edge."""
    xs = [x] + ([x + w] if x - r < 0 else []) + ([x - w] if x + r >= w else [])
    ys = [y] + ([y + h] if y - r < 0 else []) + ([y - h] if y + r >= h else [])
    return [(a, b) for a in xs for b in ys]


def _stones(img: np.ndarray, rng: np.random.Generator, count: int, rmin: float, rmax: float,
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
        for px, py in _wrap_positions(x, y, a + 2, w, h):
            c = (int(round(px * 4)), int(round(py * 4)))
            ax = (max(1, int(round(a * 4))), max(1, int(round(b * 4))))
            # shadow, body, highlight (light from the top-left)
            cv2.ellipse(img, (c[0] + 3, c[1] + 3), ax, ang, 0, 360, dark.tolist(), -1, cv2.LINE_AA, 2)
            cv2.ellipse(img, c, ax, ang, 0, 360, col.tolist(), -1, cv2.LINE_AA, 2)
            hl = (max(1, ax[0] // 2), max(1, ax[1] // 2))
            cv2.ellipse(img, (c[0] - ax[0] // 4, c[1] - ax[1] // 4), hl, ang, 0, 360,
                        light.tolist(), -1, cv2.LINE_AA, 2)


def _strokes(img: np.ndarray, rng: np.random.Generator, count: int, length: tuple[float, float],
             palette: np.ndarray, thickness: int = 1, angle_center: float | None = None,
             angle_spread: float = math.pi) -> None:
    """Short line strokes (grass blades, straw, twigs), tileable, in place.

    Vectorised: random coloured impulses are smeared along a line kernel per orientation bin
    (cv2.filter2D on a wrap-padded canvas), then composited over the image by coverage."""
    h, w = img.shape[:2]
    if count < 400:
        _strokes_direct(img, rng, count, length, palette, thickness, angle_center, angle_spread)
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


def _strokes_direct(img, rng, count, length, palette, thickness=1, angle_center=None, angle_spread=math.pi):
    h, w = img.shape[:2]
    for _ in range(count):
        x, y = rng.uniform(0, w), rng.uniform(0, h)
        ln = rng.uniform(*length)
        ang = rng.uniform(0, 2 * math.pi) if angle_center is None else \
            angle_center + rng.uniform(-angle_spread, angle_spread)
        col = (palette[rng.integers(len(palette))] * rng.uniform(0.75, 1.2)).tolist()
        dx, dy = math.cos(ang) * ln, math.sin(ang) * ln
        for px, py in _wrap_positions(x, y, ln + 1, w, h):
            cv2.line(img, (int(px * 4), int(py * 4)), (int((px + dx) * 4), int((py + dy) * 4)),
                     col, thickness, cv2.LINE_AA, 2)


def _cracks(img: np.ndarray, rng: np.random.Generator, count: int, color, steps: int = 40) -> None:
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


def _blur_wrap(img: np.ndarray, k: int) -> np.ndarray:
    if k <= 1:
        return img
    pad = k
    big = np.pad(img, ((pad, pad), (pad, pad)) + ((0, 0),) * (img.ndim - 2), mode="wrap")
    return cv2.GaussianBlur(big, (0, 0), k / 3.0)[pad:-pad, pad:-pad]


# ----------------------------------------------------------------------------- ground materials

def _asphalt(s, rng):
    base = _tint((62, 62, 64), 0.10 * periodic_noise((s, s), rng, 0.5) +
                 0.12 * _band((s, s), rng, 40), 1.0)
    img = base.copy()
    pal = np.array([[95, 95, 98], [45, 45, 48], [110, 104, 98], [78, 80, 84]], float)
    _stones(img, rng, int(s * s / 90), 0.5, 1.6, pal, 0.2)
    stain = np.clip(_band((s, s), rng, 60), 0.8, 3) - 0.8
    img *= (1 - 0.25 * stain)[..., None]
    _cracks(img, rng, max(1, s // 128), (32, 32, 34), steps=30)
    return img


def _concrete(s, rng):
    img = _tint((162, 160, 154), 0.05 * periodic_noise((s, s), rng, 0.8) +
                0.07 * _band((s, s), rng, 50), 1.0)
    pal = np.array([[150, 148, 142], [175, 172, 165], [135, 133, 128]], float)
    _stones(img, rng, int(s * s / 400), 0.3, 0.9, pal, 0.1)
    # slab joints every half period (tileable), slightly darker
    for k in (s // 4, 3 * s // 4):
        img[k:k + 1, :] *= 0.72
        img[:, k:k + 1] *= 0.72
    stain = np.clip(_band((s, s), rng, 30), 1.2, 3) - 1.2
    img *= (1 - 0.18 * stain)[..., None]
    _cracks(img, rng, 1, (120, 118, 114), steps=20)
    return img


def _gravel(s, rng):
    img = _tint((120, 112, 100), 0.1 * _band((s, s), rng, 20), 1.0)
    pal = np.array([[150, 145, 138], [118, 112, 104], [170, 165, 155], [95, 90, 85],
                    [135, 120, 100], [180, 175, 168]], float)
    _stones(img, rng, int(s * s / 9), 0.9, 2.4, pal, 0.4)
    return img


def _dirt(s, rng):
    n = 0.18 * _band((s, s), rng, 30) + 0.08 * periodic_noise((s, s), rng, 0.6)
    img = _tint((118, 88, 60), n, 1.0)
    pal = np.array([[140, 118, 92], [96, 72, 50], [160, 140, 115]], float)
    _stones(img, rng, int(s * s / 250), 0.4, 1.5, pal, 0.3)
    dry = np.clip(_band((s, s), rng, 50), 0.5, 3) - 0.5
    img += (dry * 14)[..., None] * np.array([1.0, 0.9, 0.7])
    # a few twigs and leaves
    _strokes(img, rng, s // 8, (2, 6), np.array([[70, 52, 36], [90, 70, 40]], float))
    return img


def _short_grass(s, rng):
    n = 0.14 * _band((s, s), rng, 40) + 0.06 * periodic_noise((s, s), rng, 0.5)
    img = _tint((74, 112, 46), n, 1.0)
    pal = np.array([[86, 134, 52], [62, 100, 38], [104, 146, 60], [120, 140, 70], [54, 86, 34]], float)
    _strokes(img, rng, int(s * s / 5), (1.5, 4.0), pal)
    dry = np.clip(_band((s, s), rng, 45), 1.0, 3) - 1.0
    img = img * (1 - 0.2 * dry[..., None]) + (dry[..., None] * 0.2) * np.array([150, 140, 85])
    return img


def _tall_grass(s, rng):
    n = 0.18 * _band((s, s), rng, 35)
    img = _tint((88, 104, 44), n, 1.0)
    pal = np.array([[120, 130, 60], [80, 104, 40], [150, 150, 80], [64, 86, 32], [170, 160, 96]], float)
    _strokes(img, rng, int(s * s / 6), (3, 8), pal, angle_center=-math.pi / 2, angle_spread=0.6)
    return img


def _mud(s, rng):
    n = 0.16 * _band((s, s), rng, 25) + 0.05 * periodic_noise((s, s), rng, 0.7)
    img = _tint((78, 58, 40), n, 1.0)
    wet = np.clip(_band((s, s), rng, 35), 0.3, 3) - 0.3
    img = img * (1 - 0.35 * wet[..., None]) + (wet[..., None] * 12) * np.array([1.0, 1.0, 1.1])
    # tyre ruts / foot prints: darker smeared strokes
    ruts = np.zeros((s, s, 3))
    _strokes(ruts, rng, s // 16, (10, 30), np.array([[1.0, 1.0, 1.0]]), thickness=3)
    img *= 1 - 0.25 * _blur_wrap(ruts, 5)
    return img


def _deep_mud(s, rng):
    n = 0.12 * _band((s, s), rng, 30)
    img = _tint((56, 42, 30), n, 1.0)
    puddle = np.clip(_band((s, s), rng, 40), 0.2, 3) - 0.2
    sheen = np.clip(periodic_noise((s, s), rng, 2.5), 1.0, 4) - 1.0
    img = img * (1 - 0.3 * puddle[..., None]) + ((puddle * 0.5 + sheen) * 18)[..., None] * np.array(
        [0.9, 0.95, 1.1])
    return img


def _water(s, rng):
    n = _band((s, s), rng, 60)
    img = _tint((58, 76, 86), 0.12 * n, 1.0)
    yy, xx = np.mgrid[0:s, 0:s] / s * 2 * math.pi
    warp = 0.6 * _band((s, s), rng, 20)
    rip = np.sin(6 * yy + 3 * xx + 4 * warp) * np.sin(5 * xx - 2 * yy + 3 * warp)
    img += (rip * 10)[..., None]
    glint = np.clip(periodic_noise((s, s), rng, 2.2), 1.6, 4) - 1.6
    img += (glint * 40)[..., None] * np.array([1.0, 1.0, 1.05])
    return img


def _water_night(s, rng):
    # still water at night: a flat mirror of the black sky. The flashlight's glare reflects away
    # from the camera at these grazing angles, so little of it comes back; the diffuse day texture
    # came back like lit asphalt (docs/RESULTS.md). About a quarter of the day's brightness,
    # with brighter glints.
    n = _band((s, s), rng, 60)
    img = _tint((16, 21, 27), 0.12 * n, 1.0)
    glint = np.clip(periodic_noise((s, s), rng, 2.2), 1.6, 4) - 1.6
    img += (glint * 60)[..., None] * np.array([1.0, 1.0, 1.05])
    return img


def _spill(s, rng):
    # a dark, wet oil stain on concrete: darker where thicker, a faint oily sheen
    img = _concrete(s, rng)
    thick = 0.8 + 0.2 * np.tanh(1.5 * _band((s, s), rng, 30))
    img *= (1.0 - 0.55 * thick)[..., None]
    img[..., 0] *= 1.06
    img[..., 2] *= 0.95
    ph = 3 * _band((s, s), rng, 40)
    irid = np.stack([np.sin(ph + 0.0), np.sin(ph + 2.1), np.sin(ph + 4.2)], -1)
    img += 6 * irid * thick[..., None]
    gloss = np.clip(periodic_noise((s, s), rng, 2.2), 1.2, 4) - 1.2
    img += (gloss * 25 * thick)[..., None]
    return img


GROUND: dict[str, Callable[[int, np.random.Generator], np.ndarray]] = {
    "asphalt": _asphalt, "concrete": _concrete, "gravel": _gravel, "dirt": _dirt,
    "short_grass": _short_grass, "tall_grass": _tall_grass, "mud": _mud, "deep_mud": _deep_mud,
    "water": _water, "spill": _spill,
}


# ----------------------------------------------------------------------------- object materials

def _bark(s, rng, tone=(92, 70, 52)):
    yy, xx = np.mgrid[0:s, 0:s].astype(float)
    warp = 6 * _band((s, s), rng, 12)
    grooves = np.sin((xx + warp) / s * 2 * math.pi * 10) ** 8
    n = 0.15 * _band((s, s), rng, 6) + 0.08 * periodic_noise((s, s), rng, 0.7)
    img = _tint(tone, n, 1.0) * (1 - 0.45 * grooves[..., None])
    moss = np.clip(_band((s, s), rng, 20), 1.0, 3) - 1.0
    img = img * (1 - 0.5 * moss[..., None]) + moss[..., None] * 0.5 * np.array([70, 100, 45])
    return img


def _birch_bark(s, rng):
    img = _tint((210, 206, 196), 0.05 * _band((s, s), rng, 10), 1.0)
    for _ in range(s // 6):
        y = rng.uniform(0, s)
        x = rng.uniform(0, s)
        ln = rng.uniform(4, 18)
        for px, py in _wrap_positions(x, y, ln, s, s):
            cv2.line(img, (int(px - ln), int(py)), (int(px + ln), int(py)),
                     (40, 38, 34), int(rng.integers(1, 3)), cv2.LINE_AA)
    return img


def _leaves(s, rng, tone=(58, 96, 40)):
    n = 0.25 * _band((s, s), rng, 10)
    img = _tint(tone, n, 1.0)
    base = np.asarray(tone, float)
    pal = np.stack([base * 0.7, base * 1.0, base * 1.3, base * np.array([1.2, 1.1, 0.8]),
                    base * 0.5]).clip(0, 255)
    _stones(img, rng, int(s * s / 14), 1.0, 3.0, pal, 0.25)
    return img


def _needles(s, rng):
    img = _tint((34, 62, 38), 0.2 * _band((s, s), rng, 8), 1.0)
    pal = np.array([[40, 80, 46], [28, 52, 32], [56, 96, 56], [20, 40, 26]], float)
    _strokes(img, rng, int(s * s / 4), (2, 5), pal)
    return img


def _rock(s, rng, tone=(118, 114, 108)):
    n = 0.16 * _band((s, s), rng, 25) + 0.1 * periodic_noise((s, s), rng, 0.4)
    img = _tint(tone, n, 1.0)
    speck = rng.random((s, s)) < 0.05
    img[speck] *= 0.6
    lichen = np.clip(_band((s, s), rng, 12), 1.1, 3) - 1.1
    img = img * (1 - 0.6 * lichen[..., None]) + lichen[..., None] * 0.6 * np.array([150, 160, 100])
    _cracks(img, rng, 2, tuple(float(c) * 0.55 for c in tone), steps=15)
    return img


def _wood(s, rng, tone=(176, 140, 96)):
    yy, xx = np.mgrid[0:s, 0:s].astype(float)
    warp = 4 * _band((s, s), rng, 20)
    rings = np.sin((yy + warp + 0.15 * xx * 0) / s * 2 * math.pi * 14 + 2 * warp) * 0.5 + 0.5
    n = 0.05 * periodic_noise((s, s), rng, 0.8)
    img = _tint(tone, n - 0.12 * rings, 1.0)
    # knots
    for _ in range(2):
        x, y = rng.uniform(0, s), rng.uniform(0, s)
        cv2.ellipse(img, (int(x), int(y)), (int(rng.uniform(2, 5)), int(rng.uniform(4, 9))), 0, 0, 360,
                    (np.asarray(tone) * 0.55).tolist(), -1, cv2.LINE_AA)
    return img


def _cardboard(s, rng):
    img = _tint((176, 136, 90), 0.05 * _band((s, s), rng, 20) + 0.03 * periodic_noise((s, s), rng, 0.6), 1.0)
    yy = np.arange(s)[:, None]
    img *= (1 - 0.04 * (np.sin(yy / 3.0) > 0.6))[..., None]
    # packing tape across the middle and a printed label
    t0, t1 = int(s * 0.44), int(s * 0.56)
    img[t0:t1, :] = img[t0:t1, :] * 0.8 + np.array([200, 180, 140]) * 0.2 + 12
    x0, y0 = int(s * rng.uniform(0.1, 0.5)), int(s * rng.uniform(0.62, 0.75))
    cv2.rectangle(img, (x0, y0), (x0 + s // 4, y0 + s // 8), (235, 232, 225), -1)
    for k in range(3):
        cv2.line(img, (x0 + 3, y0 + 4 + 5 * k), (x0 + s // 4 - 4, y0 + 4 + 5 * k), (40, 40, 40), 1)
    if rng.random() < 0.5:
        cv2.arrowedLine(img, (s // 8, s // 5), (s // 8, s // 12), (30, 30, 30), 2, tipLength=0.4)
    return img


def painted_metal(color, size: int = 128, seed: int = 0, wear: float = 0.15) -> np.ndarray:
    """Painted metal in `color` (RGB 0..255) with grime and scratches."""
    rng = np.random.default_rng(seed)
    s = size
    img = _tint(color, 0.04 * _band((s, s), rng, 30) + 0.02 * periodic_noise((s, s), rng, 0.6), 1.0)
    grime = np.clip(_band((s, s), rng, 15), 0.8, 3) - 0.8
    img *= (1 - wear * grime)[..., None]
    _strokes(img, rng, int(20 * wear * s / 64), (2, 8), np.array([[190, 190, 190], [90, 90, 90]], float))
    return _to_u8(img)


def car_paint(color, size: int = 128, seed: int = 0) -> np.ndarray:
    """Glossy car paint: smooth colour, a soft vertical highlight gradient, a little dirt low down."""
    rng = np.random.default_rng(seed)
    s = size
    yy = np.linspace(0, 1, s)[:, None, None]
    img = np.asarray(color, float)[None, None, :] * (0.8 + 0.35 * np.clip(1 - yy * 1.4, 0, 1)) + \
        np.zeros((s, s, 3))
    img += 4 * _band((s, s), rng, 20)[..., None]
    dirt = np.clip(yy - 0.7, 0, 1) * 2.5
    img = img * (1 - 0.4 * dirt) + dirt * 0.4 * np.array([110, 95, 75])
    return _to_u8(img)


def _glass(s, rng):
    yy = np.linspace(0, 1, s)[:, None, None]
    img = np.array([40, 52, 64], float) * (0.7 + 0.8 * yy) + np.zeros((s, s, 3))
    img += (12 * _band((s, s), rng, 30))[..., None]
    # reflected streak
    xx = np.arange(s)[None, :]
    streak = np.exp(-((xx - 0.35 * s - 0.4 * np.arange(s)[:, None]) / (0.05 * s)) ** 2)
    img += (50 * streak)[..., None]
    return img


def _rubber(s, rng):
    img = _tint((34, 34, 36), 0.1 * _band((s, s), rng, 8), 1.0)
    xx = np.arange(s)[None, :]
    img *= (1 - 0.25 * (np.sin(xx / 2.0) > 0.5))[..., None]
    return img


def _galvanized(s, rng):
    n = 0.1 * _band((s, s), rng, 12) + 0.05 * periodic_noise((s, s), rng, 0.5)
    return _tint((150, 154, 158), n, 1.0)


def _block_wall(s, rng, tone=(196, 192, 182)):
    img = _tint(tone, 0.04 * _band((s, s), rng, 20) + 0.03 * periodic_noise((s, s), rng, 0.5), 1.0)
    bh = s // 8
    for r in range(8):
        y = r * bh
        img[y:y + 1, :] *= 0.7
        off = (s // 8) if r % 2 else 0
        for c in range(4):
            x = (off + c * s // 4) % s
            img[y:y + bh, x:x + 1] *= 0.72
    stain = np.clip(_band((s, s), rng, 25), 1.0, 3) - 1.0
    img *= (1 - 0.15 * stain)[..., None]
    return img


def _curb_concrete(s, rng):
    return _concrete(s, rng) * 1.05


def _curb_red(s, rng):
    """A red-painted curb ("no parking" / fire lane), the paint worn through to concrete in places."""
    img = _tint((178, 40, 34), 0.05 * _band((s, s), rng, 20), 1.0)
    wear = np.clip(_band((s, s), rng, 8), 0.95, 3) - 0.95
    return img * (1 - 0.7 * wear[..., None]) + wear[..., None] * 0.7 * np.array([170, 166, 158])


def _safety_yellow(s, rng):
    img = _tint((214, 178, 30), 0.05 * _band((s, s), rng, 20), 1.0)
    wear = np.clip(_band((s, s), rng, 8), 0.9, 3) - 0.9
    img = img * (1 - 0.6 * wear[..., None]) + wear[..., None] * 0.6 * np.array([150, 148, 140])
    return img


def _bush_leaves(s, rng):
    return _leaves(s, rng, tone=(50, 84, 38))


def _dry_grass(s, rng):
    img = _tint((120, 128, 60), 0.15 * _band((s, s), rng, 10), 1.0)
    pal = np.array([[150, 150, 80], [96, 120, 46], [70, 96, 36], [180, 170, 110]], float)
    _strokes(img, rng, int(s * s / 4), (3, 10), pal, angle_center=-math.pi / 2, angle_spread=0.25)
    return img


def _lamp(s, rng):
    img = np.full((s, s, 3), 245.0)
    img += (5 * _band((s, s), rng, 10))[..., None]
    return img


OBJECT: dict[str, Callable[[int, np.random.Generator], np.ndarray]] = {
    "bark": _bark, "birch_bark": _birch_bark, "pine_bark": lambda s, r: _bark(s, r, (78, 56, 44)),
    "leaves": _leaves, "autumn_leaves": lambda s, r: _leaves(s, r, (150, 104, 40)),
    "dark_leaves": lambda s, r: _leaves(s, r, (38, 70, 34)), "needles": _needles,
    "bush_leaves": _bush_leaves, "rock": _rock, "sandstone": lambda s, r: _rock(s, r, (150, 126, 96)),
    "granite": lambda s, r: _rock(s, r, (96, 96, 100)), "wood": _wood,
    "old_wood": lambda s, r: _wood(s, r, (130, 112, 88)), "log_bark": lambda s, r: _bark(s, r, (84, 66, 50)),
    "cardboard": _cardboard, "glass": _glass, "rubber": _rubber, "galvanized": _galvanized,
    "block_wall": _block_wall, "curb_concrete": _curb_concrete, "curb_red": _curb_red, "safety_yellow": _safety_yellow,
    "dry_grass": _dry_grass, "lamp": _lamp,
    "shelf_blue": lambda s, r: painted_metal((40, 70, 150), s, int(r.integers(1 << 30)), 0.1).astype(float),
    "shelf_orange": lambda s, r: painted_metal((220, 110, 30), s, int(r.integers(1 << 30)), 0.1).astype(float),
    "steel": lambda s, r: painted_metal((120, 124, 128), s, int(r.integers(1 << 30)), 0.2).astype(float),
    "dark_steel": lambda s, r: painted_metal((60, 62, 66), s, int(r.integers(1 << 30)), 0.2).astype(float),
}

MATERIALS = tuple(GROUND) + tuple(OBJECT)
# ground that looks different at night (a world with `lighting.night`): what the night pass's
# diffuse relighting cannot do by itself
NIGHT_GROUND: dict[str, Callable[[int, np.random.Generator], np.ndarray]] = {"water": _water_night}


def material(name: str, size: int = 256, seed: int = 0, night: bool = False) -> np.ndarray:
    """A named material as an RGB uint8 (size, size, 3) image (ground materials are tileable).
    `night`: its night look where it has one (NIGHT_GROUND), else the same image. Deterministic in
    (name, size, seed, night); results are memoised per process (a copy is returned)."""
    if name not in GROUND and name not in OBJECT:
        raise KeyError(f"unknown material {name!r} (known: {', '.join(MATERIALS)})")
    return _material_cached(name, int(size), int(seed), bool(night and name in NIGHT_GROUND)).copy()


# optional folder of already-painted materials (PNG), shared by every world built on this machine;
# set by sim/world.py to a folder keyed by the code's hash, None = paint in memory only
DISK_CACHE = None


@functools.lru_cache(maxsize=256)
def _material_cached(name: str, size: int, seed: int, night: bool = False) -> np.ndarray:
    path = None
    if DISK_CACHE is not None:
        from pathlib import Path

        path = Path(DISK_CACHE) / f"{name}{'_night' if night else ''}_{size}_{seed}.png"
        if path.is_file():
            img = cv2.imread(str(path), cv2.IMREAD_COLOR)
            if img is not None and img.shape == (size, size, 3):
                img = np.ascontiguousarray(img[:, :, ::-1])
                img.setflags(write=False)
                return img
    fn = (NIGHT_GROUND.get(name) if night else None) or GROUND.get(name) or OBJECT.get(name)
    rng = np.random.default_rng([seed, _stable_hash(name)])
    img = _to_u8(fn(size, rng))
    if path is not None:
        try:
            import os

            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp.png")
            cv2.imwrite(str(tmp), img[:, :, ::-1].copy())     # PNG: lossless, same bytes back
            os.replace(tmp, path)
        except OSError:
            pass
    img.setflags(write=False)
    return img


def _stable_hash(name: str) -> int:
    import hashlib

    return int.from_bytes(hashlib.sha256(name.encode()).digest()[:4], "little")


def ground_palette(size: int = 256, seed: int = 0) -> dict[str, np.ndarray]:
    """Every ground material, keyed by terrain class name."""
    return {name: material(name, size, seed) for name in GROUND}


def ground_colour(name: str) -> tuple[int, int, int]:
    """Mean colour of a ground material (for maps and legends)."""
    return tuple(int(v) for v in material(name, 64, 0).reshape(-1, 3).mean(0))
