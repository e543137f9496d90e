"""Rendering: renderer selection (auto | egl | tiny), camera images, sky and night lighting.

- `egl`: pybullet's EGL plugin (OpenGL; runs on the CPU through Mesa llvmpipe here).
- `tiny`: pybullet's built-in software TinyRenderer.
- `auto`: EGL when the plugin loads, else TinyRenderer; the fallback is logged once per process.

Once the EGL plugin is loaded in a client, getCameraImage ignores its `renderer=` flag, so the
two renderers need separate pybullet clients (one `Renderer` per client).

One EGL client per process: the plugin keeps one renderer for the whole process, so a second
client loading it corrupts the first one's images (measured: a third of the first client's
segmentation changed, the other robot appeared in it) and unloading it in one client kills the
other's context. So while one Renderer holds EGL, `auto` in another client falls back to
TinyRenderer (logged once) and `egl` is a UserError; `close()` releases it.

Lighting (spec.lighting, schema in sim/worldspec.py):
- day: pybullet's own light (direction, ambient/diffuse/specular coefficients), sky pixels
  painted with a gradient from `sky_color`;
- night (`night: true`): the image is rendered flat-lit (ambient 1: the surface colours) and a
  post-pass lights it: near-black `ambient`, a flashlight cone from the camera (`flashlight`),
  pools of street light (`street_lights`), each with distance falloff and Lambert shading from
  each pixel's world point and a normal estimated from the depth image, then seeded sensor
  noise (`noise`: shot + read). Deterministic given the generator passed in.
"""
from __future__ import annotations

import importlib.util
import logging
import os
from dataclasses import dataclass

import numpy as np
import pybullet as p

from ..errors import UserError
from .quiet import quiet_c_output

log = logging.getLogger(__name__)
RENDERERS = ("auto", "egl", "tiny")
_fallback_logged = False
_busy_logged = False
_egl_owner: tuple[int, int] | None = None     # (pid, client) holding the EGL plugin

DEFAULT_SKY = (0.62, 0.75, 0.90)
STREET_LIGHT_COLOR = np.array([1.0, 0.82, 0.55])   # sodium-ish warm white
FLASHLIGHT_COLOR = np.array([1.0, 0.97, 0.90])
FLASHLIGHT_GAIN = 3.0     # light at the cone's centre, close by, for intensity 1
STREET_POOL_GAIN = 1.5    # light under a street light (intensity 1), fading to 0 at its radius
STREET_GLOW_GAIN = 0.3    # inverse-square-like glow beyond the pool


def _load_egl_plugin(client: int) -> int:
    """Load the EGL renderer plugin into `client`; its plugin id, or RuntimeError."""
    spec = importlib.util.find_spec("eglRenderer")
    if spec is None or not spec.origin:
        raise RuntimeError("the eglRenderer module is not installed with pybullet")
    with quiet_c_output():
        plugin = p.loadPlugin(spec.origin, "_eglRendererPlugin", physicsClientId=client)
    if plugin < 0:
        raise RuntimeError("pybullet could not load the EGL plugin")
    return plugin


class Renderer:
    """One renderer bound to one pybullet client. `active` is "egl" or "tiny"."""

    def __init__(self, client: int, mode: str = "auto"):
        global _fallback_logged, _busy_logged, _egl_owner
        if mode not in RENDERERS:
            raise UserError(f"unknown renderer {mode!r} (choose from {', '.join(RENDERERS)})")
        self.client = client
        self.requested = mode
        self.plugin = -1
        self.active = "tiny"
        self._rendered = 0
        if mode in ("auto", "egl"):
            if _egl_owner is not None and _egl_owner[0] == os.getpid():
                if mode == "egl":
                    raise UserError("the EGL renderer is already used by another simulator in this process "
                                    "(one per process); close it or use --renderer tiny")
                if not _busy_logged:
                    log.warning("EGL renderer already in use in this process; this simulator uses TinyRenderer")
                    _busy_logged = True
                return
            try:
                self.plugin = _load_egl_plugin(client)
                self.active = "egl"
                _egl_owner = (os.getpid(), client)
            except Exception as exc:  # noqa: BLE001 - any failure of the plugin means fallback
                if mode == "egl":
                    raise UserError(f"the EGL renderer is not available ({exc}); use --renderer tiny") from None
                if not _fallback_logged:
                    log.warning("EGL renderer unavailable (%s); falling back to TinyRenderer", exc)
                    _fallback_logged = True

    def render(self, width: int, height: int, view: list, projection: tuple,
               light: dict | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """-> rgb (H, W, 3) uint8, OpenGL depth buffer (H, W) float32, segmentation (H, W) int32
        (raw pybullet values: uid + ((link + 1) << 24), -1 background)."""
        light = light or {}
        if self.active == "tiny":
            # TinyRenderer samples pixel corners where OpenGL samples pixel centres: shift its
            # frustum by half a pixel so both renderers agree with the same K (measured: ground
            # points off by ~0.1 % of their range and objects by 0.5 px without this)
            projection = list(projection)
            projection[8] += 1.0 / width
            projection[9] += 1.0 / height
        kwargs = dict(
            width=width, height=height, viewMatrix=view, projectionMatrix=projection,
            flags=p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX,
            renderer=p.ER_BULLET_HARDWARE_OPENGL if self.active == "egl" else p.ER_TINY_RENDERER,
            physicsClientId=self.client,
        )
        for key in ("lightDirection", "lightColor", "lightAmbientCoeff", "lightDiffuseCoeff",
                    "lightSpecularCoeff", "shadow"):
            if key in light:
                kwargs[key] = light[key]
        if self.active == "egl" and self._rendered < 3:   # the plugin prints on its first frames
            with quiet_c_output():
                _, _, rgba, zbuf, seg = p.getCameraImage(**kwargs)
            self._rendered += 1
        else:
            _, _, rgba, zbuf, seg = p.getCameraImage(**kwargs)
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)
        zbuf = np.asarray(zbuf, dtype=np.float32).reshape(height, width)
        seg = np.asarray(seg, dtype=np.int32).reshape(height, width)
        return np.ascontiguousarray(rgba[..., :3]), zbuf, seg

    def close(self) -> None:
        """Unload the EGL plugin (call before disconnecting the client)."""
        global _egl_owner
        if self.plugin >= 0:
            try:
                with quiet_c_output():
                    p.unloadPlugin(self.plugin, physicsClientId=self.client)
            except Exception:  # noqa: BLE001 - client already gone
                pass
            self.plugin = -1
            if _egl_owner == (os.getpid(), self.client):
                _egl_owner = None


# ----------------------------------------------------------------------------- lighting

@dataclass(frozen=True)
class Lighting:
    """spec.lighting, read once, with defaults."""
    ambient: float = 0.6
    diffuse: float = 0.6
    specular: float = 0.1
    sun_direction: tuple = (0.4, 0.3, 1.0)
    sky_color: tuple = DEFAULT_SKY
    night: bool = False
    flashlight: dict | None = None
    street_lights: tuple = ()
    read_std: float = 0.0
    shot: float = 0.0
    shadow: bool = True

    @classmethod
    def from_spec(cls, lighting: dict) -> Lighting:
        lighting = lighting or {}
        noise = lighting.get("noise") or {}
        try:
            out = cls(
                ambient=float(lighting.get("ambient", 0.6)),
                diffuse=float(lighting.get("diffuse", 0.6)),
                specular=float(lighting.get("specular", 0.1)),
                sun_direction=tuple(float(v) for v in lighting.get("sun_direction", (0.4, 0.3, 1.0))),
                sky_color=tuple(float(v) for v in lighting.get("sky_color", DEFAULT_SKY)),
                night=bool(lighting.get("night", False)),
                flashlight=dict(lighting["flashlight"]) if lighting.get("flashlight") else None,
                street_lights=tuple(dict(s) for s in lighting.get("street_lights", ()) or ()),
                read_std=float(noise.get("read_std", 0.0)),
                shot=float(noise.get("shot", 0.0)),
                shadow=bool(lighting.get("shadow", True)),
            )
            for s in out.street_lights:
                if len(s["position"]) != 3:
                    raise ValueError("street light position needs x, y, z")
        except (TypeError, ValueError, KeyError) as exc:
            raise UserError(f"world lighting is malformed ({exc})") from None
        if len(out.sun_direction) != 3 or len(out.sky_color) != 3:
            raise UserError("world lighting: sun_direction and sky_color need 3 numbers")
        return out

    def pybullet_light(self) -> dict:
        """Light arguments for getCameraImage."""
        if self.night:   # flat-lit albedo; the post-pass does the lighting
            return dict(lightDirection=list(self.sun_direction), lightColor=[1, 1, 1],
                        lightAmbientCoeff=1.0, lightDiffuseCoeff=0.0, lightSpecularCoeff=0.0, shadow=0)
        return dict(lightDirection=list(self.sun_direction), lightColor=[1, 1, 1],
                    lightAmbientCoeff=self.ambient, lightDiffuseCoeff=self.diffuse,
                    lightSpecularCoeff=self.specular, shadow=int(self.shadow))


def paint_sky(rgb: np.ndarray, sky: np.ndarray, ray_dirs_world: np.ndarray, sky_color) -> None:
    """Sky pixels <- gradient: a pale horizon to `sky_color` at ~35 deg elevation (in place)."""
    if not sky.any():
        return
    d = ray_dirs_world[sky]
    elev = d[:, 2] / np.linalg.norm(d, axis=1)
    s = np.clip(elev / 0.57, 0.0, 1.0)[:, None]
    top = np.asarray(sky_color, float)
    horizon = 0.55 * top + 0.45 * np.array([0.93, 0.93, 0.92])
    col = (horizon * (1 - s) + top * s) * 255.0
    rgb[sky] = np.clip(np.rint(col), 0, 255).astype(np.uint8)


class NoiseSource:
    """Seeded standard-normal noise images, cheap per frame: a bank of 2H x 2W x 3 values is drawn
    once (lazily), each frame takes a random window of it with a random channel order and sign
    (~0.5 ms instead of ~5 ms for fresh draws). Deterministic given the generator."""

    def __init__(self, rng: np.random.Generator):
        self.rng = rng
        self.bank: np.ndarray | None = None

    def sample(self, shape: tuple[int, int, int]) -> np.ndarray:
        H, W, C = shape
        if self.bank is None or self.bank.shape[0] < 2 * H or self.bank.shape[1] < 2 * W or self.bank.shape[2] != C:
            self.bank = self.rng.standard_normal((2 * H, 2 * W, C), dtype=np.float32)
        dy, dx = (int(v) for v in self.rng.integers(0, (self.bank.shape[0] - H + 1, self.bank.shape[1] - W + 1)))
        perm = self.rng.permutation(C)
        sign = np.float32(1.0 if self.rng.random() < 0.5 else -1.0)
        return self.bank[dy:dy + H, dx:dx + W][..., perm] * sign


def add_sensor_noise(img: np.ndarray, lighting: Lighting, noise: NoiseSource | None) -> np.ndarray:
    """Shot noise (variance `shot` * signal) + read noise (variance `read_std`^2) on a [0, 1]
    float image: one Gaussian value per pixel and channel with the summed variance."""
    if noise is None or (lighting.shot <= 0 and lighting.read_std <= 0):
        return img
    img = img.astype(np.float32, copy=False)
    std = np.sqrt(np.maximum(img, 0.0) * np.float32(lighting.shot) + np.float32(lighting.read_std) ** 2)
    return img + std * noise.sample(img.shape)


def noisy_day_image(rgb: np.ndarray, lighting: Lighting, noise: NoiseSource | None) -> np.ndarray:
    """The spec's sensor noise on a day image (uint8 in, uint8 out); unchanged without noise."""
    if noise is None or (lighting.shot <= 0 and lighting.read_std <= 0):
        return rgb
    img = add_sensor_noise(rgb.astype(np.float32) * np.float32(1 / 255.0), lighting, noise)
    return np.clip(img * 255.0 + 0.5, 0, 255).astype(np.uint8)


def normals_from_points(P: np.ndarray) -> np.ndarray:
    """Unit surface normals (H, W, 3) of a point image by central differences (edge-replicated)."""
    Pp = np.pad(P, ((1, 1), (1, 1), (0, 0)), mode="edge")
    dx = Pp[1:-1, 2:] - Pp[1:-1, :-2]
    dy = Pp[2:, 1:-1] - Pp[:-2, 1:-1]
    n = np.cross(dx, dy)
    norm = np.sqrt(np.einsum("...i,...i->...", n, n))[..., None]
    return n / np.maximum(norm, 1e-9)


def night_light(points_world: np.ndarray, cam_pos: np.ndarray, cam_axis: np.ndarray,
                lighting: Lighting) -> np.ndarray:
    """Light reaching each point (H, W, 3) float32 at night: ambient + flashlight + street lights,
    each with distance falloff and Lambert shading on a normal estimated from the points."""
    P = points_world.astype(np.float32)
    n = normals_from_points(P).astype(np.float32)
    nx, ny, nz = n[..., 0], n[..., 1], n[..., 2]
    X, Y, Z = P[..., 0], P[..., 1], P[..., 2]
    cx, cy, cz = (np.float32(v) for v in cam_pos)
    vx, vy, vz = cx - X, cy - Y, cz - Z                       # towards the camera
    dist_cam = np.sqrt(vx * vx + vy * vy + vz * vz)
    inv = 1.0 / np.maximum(dist_cam, 1e-6)
    vx, vy, vz = vx * inv, vy * inv, vz * inv
    facing = nx * vx + ny * vy + nz * vz
    sign = np.where(facing < 0, -1.0, 1.0).astype(np.float32)  # orient normals towards the camera
    nx, ny, nz = nx * sign, ny * sign, nz * sign
    # softened Lambert (sqrt of the cosine): the ground seen at a grazing angle from 0.3 m up
    # stays readable, as with a real wide-beam robot light
    facing = np.sqrt(np.abs(facing))
    light = np.full(P.shape, max(lighting.ambient, 0.0), np.float32)
    fl = lighting.flashlight
    if fl:
        rng_m = float(fl.get("range", 8.0))
        half = float(fl.get("half_angle", 0.45))
        inten = float(fl.get("intensity", 1.0))
        ax, ay, az = (np.float32(v) for v in cam_axis)
        cos_a = -(vx * ax + vy * ay + vz * az)
        cos_h = np.float32(np.cos(half))
        cone = np.clip((cos_a - cos_h) / max(1.0 - cos_h, 1e-6), 0.0, 1.0) ** 0.6
        r = dist_cam / np.float32(rng_m)
        window = np.clip(1.0 - r ** 4, 0.0, 1.0) ** 2
        fall = 1.0 / (1.0 + (r / np.float32(0.35)) ** 2)
        s = np.float32(inten * FLASHLIGHT_GAIN) * cone * window * fall * facing
        light += s[..., None] * FLASHLIGHT_COLOR.astype(np.float32)
    for st in lighting.street_lights:
        lx, ly, lz = (np.float32(v) for v in st["position"])
        radius = np.float32(st.get("radius", 6.0))
        inten = np.float32(st.get("intensity", 1.0))
        tx, ty, tz = lx - X, ly - Y, lz - Z
        dh2 = tx * tx + ty * ty
        d = np.sqrt(dh2 + tz * tz)
        lam = np.clip((nx * tx + ny * ty + nz * tz) / np.maximum(d, 1e-6), 0.0, 1.0)
        pool = np.clip(1.0 - dh2 / (radius * radius), 0.0, 1.0) ** 2
        glow = 1.0 / (1.0 + (d / radius) ** 2)
        s = inten * (np.float32(STREET_POOL_GAIN) * pool + np.float32(STREET_GLOW_GAIN) * glow) * lam
        light += s[..., None] * STREET_LIGHT_COLOR.astype(np.float32)
    return light


def night_pass(albedo_rgb: np.ndarray, depth: np.ndarray, sky: np.ndarray, points_world: np.ndarray,
               cam_pos: np.ndarray, cam_axis: np.ndarray, lighting: Lighting,
               noise: NoiseSource | None) -> np.ndarray:
    """Relight a flat-lit image for the night (see module docstring) -> uint8 RGB.

    The light field is smooth, so it is computed on every second pixel and resized back
    (4x less work; illumination edges at depth discontinuities blur by a pixel)."""
    import cv2

    H, W = depth.shape
    light_half = night_light(points_world[::2, ::2], cam_pos, cam_axis, lighting)
    light = cv2.resize(light_half, (W, H), interpolation=cv2.INTER_LINEAR)
    img = albedo_rgb.astype(np.float32) * np.float32(1 / 255.0) * light
    img[sky] = np.asarray(lighting.sky_color, np.float32) * max(lighting.ambient, 0.0) * 0.5
    img = add_sensor_noise(img, lighting, noise)
    return np.clip(img * 255.0 + 0.5, 0, 255).astype(np.uint8)
