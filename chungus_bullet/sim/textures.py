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
from collections.abc import Callable

import cv2
import numpy as np

from .texnoise import band, blur_wrap, cracks, periodic_noise, stones, strokes, tint, to_u8, wrap_positions

GROUND_TEXEL = 0.02          # [m] per texel of the ground materials (a 256 texture spans 5.12 m)


# ----------------------------------------------------------------------------- ground materials

def _asphalt(s, rng):
    base = tint((62, 62, 64), 0.10 * periodic_noise((s, s), rng, 0.5) +
                 0.12 * band((s, s), rng, 40), 1.0)
    img = base.copy()
    pal = np.array([[95, 95, 98], [45, 45, 48], [110, 104, 98], [78, 80, 84]], float)
    stones(img, rng, int(s * s / 90), 0.5, 1.6, pal, 0.2)
    stain = np.clip(band((s, s), rng, 60), 0.8, 3) - 0.8
    img *= (1 - 0.25 * stain)[..., None]
    cracks(img, rng, max(1, s // 128), (32, 32, 34), steps=30)
    return img


def _concrete(s, rng):
    img = tint((162, 160, 154), 0.05 * periodic_noise((s, s), rng, 0.8) +
                0.07 * band((s, s), rng, 50), 1.0)
    pal = np.array([[150, 148, 142], [175, 172, 165], [135, 133, 128]], float)
    stones(img, rng, int(s * s / 400), 0.3, 0.9, pal, 0.1)
    # slab joints every half period (tileable), slightly darker
    for k in (s // 4, 3 * s // 4):
        img[k:k + 1, :] *= 0.72
        img[:, k:k + 1] *= 0.72
    stain = np.clip(band((s, s), rng, 30), 1.2, 3) - 1.2
    img *= (1 - 0.18 * stain)[..., None]
    cracks(img, rng, 1, (120, 118, 114), steps=20)
    return img


def _gravel(s, rng):
    img = tint((120, 112, 100), 0.1 * band((s, s), rng, 20), 1.0)
    pal = np.array([[150, 145, 138], [118, 112, 104], [170, 165, 155], [95, 90, 85],
                    [135, 120, 100], [180, 175, 168]], float)
    stones(img, rng, int(s * s / 9), 0.9, 2.4, pal, 0.4)
    return img


def _dirt(s, rng):
    n = 0.18 * band((s, s), rng, 30) + 0.08 * periodic_noise((s, s), rng, 0.6)
    img = tint((118, 88, 60), n, 1.0)
    pal = np.array([[140, 118, 92], [96, 72, 50], [160, 140, 115]], float)
    stones(img, rng, int(s * s / 250), 0.4, 1.5, pal, 0.3)
    dry = np.clip(band((s, s), rng, 50), 0.5, 3) - 0.5
    img += (dry * 14)[..., None] * np.array([1.0, 0.9, 0.7])
    # a few twigs and leaves
    strokes(img, rng, s // 8, (2, 6), np.array([[70, 52, 36], [90, 70, 40]], float))
    return img


def _short_grass(s, rng):
    n = 0.14 * band((s, s), rng, 40) + 0.06 * periodic_noise((s, s), rng, 0.5)
    img = tint((74, 112, 46), n, 1.0)
    pal = np.array([[86, 134, 52], [62, 100, 38], [104, 146, 60], [120, 140, 70], [54, 86, 34]], float)
    strokes(img, rng, int(s * s / 5), (1.5, 4.0), pal)
    dry = np.clip(band((s, s), rng, 45), 1.0, 3) - 1.0
    img = img * (1 - 0.2 * dry[..., None]) + (dry[..., None] * 0.2) * np.array([150, 140, 85])
    return img


def _tall_grass(s, rng):
    n = 0.18 * band((s, s), rng, 35)
    img = tint((88, 104, 44), n, 1.0)
    pal = np.array([[120, 130, 60], [80, 104, 40], [150, 150, 80], [64, 86, 32], [170, 160, 96]], float)
    strokes(img, rng, int(s * s / 6), (3, 8), pal, angle_center=-math.pi / 2, angle_spread=0.6)
    return img


def _mud(s, rng):
    n = 0.16 * band((s, s), rng, 25) + 0.05 * periodic_noise((s, s), rng, 0.7)
    img = tint((78, 58, 40), n, 1.0)
    wet = np.clip(band((s, s), rng, 35), 0.3, 3) - 0.3
    img = img * (1 - 0.35 * wet[..., None]) + (wet[..., None] * 12) * np.array([1.0, 1.0, 1.1])
    # tyre ruts / foot prints: darker smeared strokes
    ruts = np.zeros((s, s, 3))
    strokes(ruts, rng, s // 16, (10, 30), np.array([[1.0, 1.0, 1.0]]), thickness=3)
    img *= 1 - 0.25 * blur_wrap(ruts, 5)
    return img


def _deep_mud(s, rng):
    n = 0.12 * band((s, s), rng, 30)
    img = tint((56, 42, 30), n, 1.0)
    puddle = np.clip(band((s, s), rng, 40), 0.2, 3) - 0.2
    sheen = np.clip(periodic_noise((s, s), rng, 2.5), 1.0, 4) - 1.0
    img = img * (1 - 0.3 * puddle[..., None]) + ((puddle * 0.5 + sheen) * 18)[..., None] * np.array(
        [0.9, 0.95, 1.1])
    return img


def _water(s, rng):
    n = band((s, s), rng, 60)
    img = tint((58, 76, 86), 0.12 * n, 1.0)
    yy, xx = np.mgrid[0:s, 0:s] / s * 2 * math.pi
    warp = 0.6 * band((s, s), rng, 20)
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
    n = band((s, s), rng, 60)
    img = tint((16, 21, 27), 0.12 * n, 1.0)
    glint = np.clip(periodic_noise((s, s), rng, 2.2), 1.6, 4) - 1.6
    img += (glint * 60)[..., None] * np.array([1.0, 1.0, 1.05])
    return img


def _spill(s, rng):
    # a dark, wet oil stain on concrete: darker where thicker, a faint oily sheen
    img = _concrete(s, rng)
    thick = 0.8 + 0.2 * np.tanh(1.5 * band((s, s), rng, 30))
    img *= (1.0 - 0.55 * thick)[..., None]
    img[..., 0] *= 1.06
    img[..., 2] *= 0.95
    ph = 3 * band((s, s), rng, 40)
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
    warp = 6 * band((s, s), rng, 12)
    grooves = np.sin((xx + warp) / s * 2 * math.pi * 10) ** 8
    n = 0.15 * band((s, s), rng, 6) + 0.08 * periodic_noise((s, s), rng, 0.7)
    img = tint(tone, n, 1.0) * (1 - 0.45 * grooves[..., None])
    moss = np.clip(band((s, s), rng, 20), 1.0, 3) - 1.0
    img = img * (1 - 0.5 * moss[..., None]) + moss[..., None] * 0.5 * np.array([70, 100, 45])
    return img


def _birch_bark(s, rng):
    img = tint((210, 206, 196), 0.05 * band((s, s), rng, 10), 1.0)
    for _ in range(s // 6):
        y = rng.uniform(0, s)
        x = rng.uniform(0, s)
        ln = rng.uniform(4, 18)
        for px, py in wrap_positions(x, y, ln, s, s):
            cv2.line(img, (int(px - ln), int(py)), (int(px + ln), int(py)),
                     (40, 38, 34), int(rng.integers(1, 3)), cv2.LINE_AA)
    return img


def _leaves(s, rng, tone=(58, 96, 40)):
    n = 0.25 * band((s, s), rng, 10)
    img = tint(tone, n, 1.0)
    base = np.asarray(tone, float)
    pal = np.stack([base * 0.7, base * 1.0, base * 1.3, base * np.array([1.2, 1.1, 0.8]),
                    base * 0.5]).clip(0, 255)
    stones(img, rng, int(s * s / 14), 1.0, 3.0, pal, 0.25)
    return img


def _needles(s, rng):
    img = tint((34, 62, 38), 0.2 * band((s, s), rng, 8), 1.0)
    pal = np.array([[40, 80, 46], [28, 52, 32], [56, 96, 56], [20, 40, 26]], float)
    strokes(img, rng, int(s * s / 4), (2, 5), pal)
    return img


def _rock(s, rng, tone=(118, 114, 108)):
    n = 0.16 * band((s, s), rng, 25) + 0.1 * periodic_noise((s, s), rng, 0.4)
    img = tint(tone, n, 1.0)
    speck = rng.random((s, s)) < 0.05
    img[speck] *= 0.6
    lichen = np.clip(band((s, s), rng, 12), 1.1, 3) - 1.1
    img = img * (1 - 0.6 * lichen[..., None]) + lichen[..., None] * 0.6 * np.array([150, 160, 100])
    cracks(img, rng, 2, tuple(float(c) * 0.55 for c in tone), steps=15)
    return img


def _wood(s, rng, tone=(176, 140, 96)):
    yy, xx = np.mgrid[0:s, 0:s].astype(float)
    warp = 4 * band((s, s), rng, 20)
    rings = np.sin((yy + warp + 0.15 * xx * 0) / s * 2 * math.pi * 14 + 2 * warp) * 0.5 + 0.5
    n = 0.05 * periodic_noise((s, s), rng, 0.8)
    img = tint(tone, n - 0.12 * rings, 1.0)
    # knots
    for _ in range(2):
        x, y = rng.uniform(0, s), rng.uniform(0, s)
        cv2.ellipse(img, (int(x), int(y)), (int(rng.uniform(2, 5)), int(rng.uniform(4, 9))), 0, 0, 360,
                    (np.asarray(tone) * 0.55).tolist(), -1, cv2.LINE_AA)
    return img


def _cardboard(s, rng):
    img = tint((176, 136, 90), 0.05 * band((s, s), rng, 20) + 0.03 * periodic_noise((s, s), rng, 0.6), 1.0)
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
    img = tint(color, 0.04 * band((s, s), rng, 30) + 0.02 * periodic_noise((s, s), rng, 0.6), 1.0)
    grime = np.clip(band((s, s), rng, 15), 0.8, 3) - 0.8
    img *= (1 - wear * grime)[..., None]
    strokes(img, rng, int(20 * wear * s / 64), (2, 8), np.array([[190, 190, 190], [90, 90, 90]], float))
    return to_u8(img)


def car_paint(color, size: int = 128, seed: int = 0) -> np.ndarray:
    """Glossy car paint: smooth colour, a soft vertical highlight gradient, a little dirt low down."""
    rng = np.random.default_rng(seed)
    s = size
    yy = np.linspace(0, 1, s)[:, None, None]
    img = np.asarray(color, float)[None, None, :] * (0.8 + 0.35 * np.clip(1 - yy * 1.4, 0, 1)) + \
        np.zeros((s, s, 3))
    img += 4 * band((s, s), rng, 20)[..., None]
    dirt = np.clip(yy - 0.7, 0, 1) * 2.5
    img = img * (1 - 0.4 * dirt) + dirt * 0.4 * np.array([110, 95, 75])
    return to_u8(img)


def _glass(s, rng):
    yy = np.linspace(0, 1, s)[:, None, None]
    img = np.array([40, 52, 64], float) * (0.7 + 0.8 * yy) + np.zeros((s, s, 3))
    img += (12 * band((s, s), rng, 30))[..., None]
    # reflected streak
    xx = np.arange(s)[None, :]
    streak = np.exp(-((xx - 0.35 * s - 0.4 * np.arange(s)[:, None]) / (0.05 * s)) ** 2)
    img += (50 * streak)[..., None]
    return img


def _rubber(s, rng):
    img = tint((34, 34, 36), 0.1 * band((s, s), rng, 8), 1.0)
    xx = np.arange(s)[None, :]
    img *= (1 - 0.25 * (np.sin(xx / 2.0) > 0.5))[..., None]
    return img


def _galvanized(s, rng):
    n = 0.1 * band((s, s), rng, 12) + 0.05 * periodic_noise((s, s), rng, 0.5)
    return tint((150, 154, 158), n, 1.0)


def _block_wall(s, rng, tone=(196, 192, 182)):
    img = tint(tone, 0.04 * band((s, s), rng, 20) + 0.03 * periodic_noise((s, s), rng, 0.5), 1.0)
    bh = s // 8
    for r in range(8):
        y = r * bh
        img[y:y + 1, :] *= 0.7
        off = (s // 8) if r % 2 else 0
        for c in range(4):
            x = (off + c * s // 4) % s
            img[y:y + bh, x:x + 1] *= 0.72
    stain = np.clip(band((s, s), rng, 25), 1.0, 3) - 1.0
    img *= (1 - 0.15 * stain)[..., None]
    return img


def _curb_concrete(s, rng):
    return _concrete(s, rng) * 1.05


def _curb_red(s, rng):
    """A red-painted curb ("no parking" / fire lane), the paint worn through to concrete in places."""
    img = tint((178, 40, 34), 0.05 * band((s, s), rng, 20), 1.0)
    wear = np.clip(band((s, s), rng, 8), 0.95, 3) - 0.95
    return img * (1 - 0.7 * wear[..., None]) + wear[..., None] * 0.7 * np.array([170, 166, 158])


def _safety_yellow(s, rng):
    img = tint((214, 178, 30), 0.05 * band((s, s), rng, 20), 1.0)
    wear = np.clip(band((s, s), rng, 8), 0.9, 3) - 0.9
    img = img * (1 - 0.6 * wear[..., None]) + wear[..., None] * 0.6 * np.array([150, 148, 140])
    return img


def _bush_leaves(s, rng):
    return _leaves(s, rng, tone=(50, 84, 38))


def _dry_grass(s, rng):
    img = tint((120, 128, 60), 0.15 * band((s, s), rng, 10), 1.0)
    pal = np.array([[150, 150, 80], [96, 120, 46], [70, 96, 36], [180, 170, 110]], float)
    strokes(img, rng, int(s * s / 4), (3, 10), pal, angle_center=-math.pi / 2, angle_spread=0.25)
    return img


def _lamp(s, rng):
    img = np.full((s, s, 3), 245.0)
    img += (5 * band((s, s), rng, 10))[..., None]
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
    img = to_u8(fn(size, rng))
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
