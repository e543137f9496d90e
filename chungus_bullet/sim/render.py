"""Rendering: renderer selection (auto | egl | tiny), camera images, sky and night lighting.

- `egl`: pybullet's EGL plugin (OpenGL; runs on the CPU through Mesa llvmpipe here).
- `tiny`: pybullet's built-in software TinyRenderer.
- `auto`: EGL when the plugin loads, else TinyRenderer; the fallback is logged once per process.

Once the EGL plugin is loaded in a client, getCameraImage ignores its `renderer=` flag, so the
two renderers need separate pybullet clients (one `Renderer` per client).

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
from dataclasses import dataclass

import numpy as np
import pybullet as p

from ..errors import UserError

log = logging.getLogger(__name__)
RENDERERS = ("auto", "egl", "tiny")
_fallback_logged = False

DEFAULT_SKY = (0.62, 0.75, 0.90)
STREET_LIGHT_COLOR = np.array([1.0, 0.82, 0.55])   # sodium-ish warm white
FLASHLIGHT_COLOR = np.array([1.0, 0.97, 0.90])


def _load_egl_plugin(client: int) -> int:
    """Load the EGL renderer plugin into `client`; its plugin id, or RuntimeError."""
    spec = importlib.util.find_spec("eglRenderer")
    if spec is None or not spec.origin:
        raise RuntimeError("the eglRenderer module is not installed with pybullet")
    plugin = p.loadPlugin(spec.origin, "_eglRendererPlugin", physicsClientId=client)
    if plugin < 0:
        raise RuntimeError("pybullet could not load the EGL plugin")
    return plugin


class Renderer:
    """One renderer bound to one pybullet client. `active` is "egl" or "tiny"."""

    def __init__(self, client: int, mode: str = "auto"):
        global _fallback_logged
        if mode not in RENDERERS:
            raise UserError(f"unknown renderer {mode!r} (choose from {', '.join(RENDERERS)})")
        self.client = client
        self.requested = mode
        self.plugin = -1
        self.active = "tiny"
        if mode in ("auto", "egl"):
            try:
                self.plugin = _load_egl_plugin(client)
                self.active = "egl"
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
        _, _, rgba, zbuf, seg = p.getCameraImage(**kwargs)
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)
        zbuf = np.asarray(zbuf, dtype=np.float32).reshape(height, width)
        seg = np.asarray(seg, dtype=np.int32).reshape(height, width)
        return np.ascontiguousarray(rgba[..., :3]), zbuf, seg

    def close(self) -> None:
        if self.plugin >= 0:
            try:
                p.unloadPlugin(self.plugin, physicsClientId=self.client)
            except Exception:  # noqa: BLE001 - client already gone
                pass
            self.plugin = -1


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
    def from_spec(cls, lighting: dict) -> "Lighting":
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


def normals_from_points(P: np.ndarray) -> np.ndarray:
    """Unit surface normals (H, W, 3) of a point image by central differences (edge-replicated)."""
    Pp = np.pad(P, ((1, 1), (1, 1), (0, 0)), mode="edge")
    dx = Pp[1:-1, 2:] - Pp[1:-1, :-2]
    dy = Pp[2:, 1:-1] - Pp[:-2, 1:-1]
    n = np.cross(dx, dy)
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    return n / np.maximum(norm, 1e-9)


def night_pass(albedo_rgb: np.ndarray, depth: np.ndarray, sky: np.ndarray, points_world: np.ndarray,
               cam_pos: np.ndarray, cam_axis: np.ndarray, lighting: Lighting,
               rng: np.random.Generator | None) -> np.ndarray:
    """Relight a flat-lit image for the night (see module docstring) -> uint8 RGB."""
    albedo = albedo_rgb.astype(np.float32) / 255.0
    P = points_world.astype(np.float32)
    n = normals_from_points(P).astype(np.float32)
    to_cam = cam_pos.astype(np.float32) - P
    dist_cam = np.linalg.norm(to_cam, axis=-1)
    view_dir = to_cam / np.maximum(dist_cam[..., None], 1e-6)
    # orient normals towards the camera (the cross product's sign depends on the pixel layout)
    flip = np.sum(n * view_dir, axis=-1) < 0
    n[flip] *= -1
    light = np.full(albedo.shape, max(lighting.ambient, 0.0), np.float32)

    fl = lighting.flashlight
    if fl:
        rng_m = float(fl.get("range", 8.0))
        half = float(fl.get("half_angle", 0.45))
        inten = float(fl.get("intensity", 1.0))
        cos_a = np.sum(-view_dir * cam_axis.astype(np.float32), axis=-1)
        cos_h = np.cos(half)
        cone = np.clip((cos_a - cos_h) / max(1.0 - cos_h, 1e-6), 0.0, 1.0) ** 0.6
        window = np.clip(1.0 - (dist_cam / rng_m) ** 4, 0.0, 1.0) ** 2
        fall = 1.0 / (1.0 + (dist_cam / (0.35 * rng_m)) ** 2)
        lam = np.clip(np.sum(n * view_dir, axis=-1), 0.0, 1.0)
        light += (inten * 1.6 * cone * window * fall * lam)[..., None] * FLASHLIGHT_COLOR

    for s in lighting.street_lights:
        pos = np.asarray(s["position"], np.float32)
        radius = float(s.get("radius", 6.0))
        inten = float(s.get("intensity", 1.0))
        to_l = pos - P
        d = np.linalg.norm(to_l, axis=-1)
        d_h = np.linalg.norm(to_l[..., :2], axis=-1)
        lam = np.clip(np.sum(n * to_l, axis=-1) / np.maximum(d, 1e-6), 0.0, 1.0)
        pool = np.clip(1.0 - (d_h / radius) ** 2, 0.0, 1.0) ** 2
        glow = 1.0 / (1.0 + (d / radius) ** 2)
        light += (inten * (0.9 * pool + 0.25 * glow) * lam)[..., None] * STREET_LIGHT_COLOR

    img = albedo * light
    img[sky] = np.asarray(lighting.sky_color, np.float32) * max(lighting.ambient, 0.0) * 0.5
    if rng is not None and (lighting.shot > 0 or lighting.read_std > 0):
        shot_std = np.sqrt(np.maximum(img, 0.0) * lighting.shot)
        noise = rng.standard_normal(img.shape, dtype=np.float32)
        img = img + shot_std * noise
        if lighting.read_std > 0:
            img = img + lighting.read_std * rng.standard_normal(img.shape, dtype=np.float32)
    return np.clip(np.rint(img * 255.0), 0, 255).astype(np.uint8)
