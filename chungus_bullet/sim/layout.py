"""The layout a world generator builds (sim/generate.py): objects, terrain zones and tasks with
keep-out areas, and the small geometric helpers the generators share.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .worldspec import SCHEMA_VERSION, Task, WorldObject, WorldSpec

# ----------------------------------------------------------------------------- builder

@dataclass
class Layout:
    kind: str
    seed: int
    bounds: tuple[float, float, float, float]
    base: str
    rng: np.random.Generator
    zones: list[dict] = field(default_factory=list)
    markings: list[dict] = field(default_factory=list)
    meshes: dict[str, dict] = field(default_factory=dict)
    objects: list[WorldObject] = field(default_factory=list)
    occupied: list[tuple[float, float, float]] = field(default_factory=list)   # x, y, r
    keepout: list[tuple[float, float, float]] = field(default_factory=list)
    tasks: list[Task] = field(default_factory=list)
    lighting: dict = field(default_factory=dict)

    def mesh(self, name: str, proc: str, params: dict | None = None) -> str:
        if name not in self.meshes:
            self.meshes[name] = {"procedural": proc, "seed": int(self.rng.integers(1 << 31)),
                                 "params": dict(params or {})}
        return name

    def add(self, cls: str, mesh: str, x: float, y: float, yaw: float = 0.0, z: float = 0.0,
            scale: float = 1.0, radius: float | None = None) -> None:
        self.objects.append(WorldObject(cls, mesh, (float(x), float(y), float(z), float(wrap_angle(yaw))), float(scale)))
        if radius is not None:
            self.occupied.append((float(x), float(y), float(radius)))

    def zone(self, cls: str, shape: str, **kw) -> dict:
        z = {"class": cls, "shape": shape, **kw}
        self.zones.append(z)
        return z

    def is_free(self, x: float, y: float, r: float, margin: float = 0.0) -> bool:
        xmin, ymin, xmax, ymax = self.bounds
        if x - r < xmin + margin or x + r > xmax - margin or y - r < ymin + margin or y + r > ymax - margin:
            return False
        for ox, oy, orad in self.occupied:
            if (x - ox) ** 2 + (y - oy) ** 2 < (r + orad) ** 2:
                return False
        for ox, oy, orad in self.keepout:
            if (x - ox) ** 2 + (y - oy) ** 2 < (r + orad) ** 2:
                return False
        return True

    def scatter(self, n: int, r: float, region: Callable[[], tuple[float, float]],
                accept: Callable[[float, float], bool] = lambda x, y: True, tries: int = 40):
        """Up to n free positions (rejection sampling); yields (x, y)."""
        out = []
        for _ in range(n):
            for _ in range(tries):
                x, y = region()
                if self.is_free(x, y, r) and accept(x, y):
                    out.append((x, y))
                    self.occupied.append((x, y, r))
                    break
        # the caller adds objects; remove the provisional occupancy marks it will re-add
        del self.occupied[len(self.occupied) - len(out):]
        return out

    def spec(self, name: str) -> WorldSpec:
        return WorldSpec(
            name=name, kind=self.kind, seed=self.seed, bounds=self.bounds,
            terrain={"base": self.base, "resolution": 0.1, "zones": self.zones, "markings": self.markings},
            meshes=self.meshes, objects=list(self.objects), lighting=self.lighting, tasks=list(self.tasks),
            schema_version=SCHEMA_VERSION,
        )


def wrap_angle(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def rnd(v: float, nd: int = 3) -> float:
    return round(float(v), nd)


def along(a, b, t: float, off: float = 0.0) -> tuple[float, float, float]:
    """Point at fraction t of segment a->b, shifted `off` to the left; and the segment's heading."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = b - a
    h = math.atan2(d[1], d[0])
    p = a + t * d + off * np.array([-math.sin(h), math.cos(h)])
    return float(p[0]), float(p[1]), h


def dist_to_polyline(x: float, y: float, pts) -> float:
    pts = np.asarray(pts, float)
    best = np.inf
    p = np.array([x, y])
    for a, b in zip(pts[:-1], pts[1:]):
        d = b - a
        t = np.clip(np.dot(p - a, d) / max(np.dot(d, d), 1e-12), 0, 1)
        best = min(best, float(np.linalg.norm(a + t * d - p)))
    return best


def route_keepout(L: Layout, route, r: float = 2.0) -> None:
    for x, y in np.asarray(route, float):
        L.keepout.append((float(x), float(y), r))


def grass_patch(L: Layout, name: str, cx: float, cy: float, sx: float, sy: float, yaw: float,
                 density: float = 2.5) -> None:
    """A tall-grass terrain zone with a patch of grass tufts over it (one body)."""
    L.zone("tall_grass", "rect", center=[rnd(cx), rnd(cy)], size=[rnd(sx), rnd(sy)], yaw=rnd(yaw, 4))
    mesh = L.mesh(name, "grass_tuft", {"size": [rnd(sx - 0.3), rnd(sy - 0.3)], "density": density,
                                       "height": rnd(L.rng.uniform(0.7, 0.95))})
    L.add("grass_tuft", mesh, rnd(cx), rnd(cy), yaw)
    L.occupied.append((cx, cy, 0.5 * math.hypot(sx, sy) * 0.8))


def mud_pit(L: Layout, cx: float, cy: float, r: float, deep: bool = True, water: bool = False) -> None:
    """Mud (slows) around a deep-mud or water core (stuck): soft ground that looks flat."""
    rng = L.rng
    # an irregular outline of mud: a polygon of noisy radius
    n = 14
    ang = np.linspace(0, 2 * math.pi, n, endpoint=False)
    rad = r * (1 + 0.18 * rng.standard_normal(n)).clip(0.7, 1.3)
    pts = [[rnd(cx + a * math.cos(t)), rnd(cy + a * math.sin(t))] for a, t in zip(rad, ang)]
    L.zone("mud", "polygon", points=pts)
    if deep:
        L.zone("water" if water else "deep_mud", "circle", center=[rnd(cx), rnd(cy)], radius=rnd(r * rng.uniform(0.45, 0.6)))
    L.occupied.append((cx, cy, r))
