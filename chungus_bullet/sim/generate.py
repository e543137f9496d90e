"""Procedural world generators: forest, warehouse, lot, dark_lot (paper Sec. III-E).

    spec = generate_world("lot", seed=0)          # a checked WorldSpec (save it with save_world)

Every random draw comes from `SeedTree(seed)` streams (no global RNG), so the same kind and seed
give the same spec, byte for byte once saved. Each world is built around its tasks: hazards are
put on the straight lines between the start and the waypoints (low solid obstacles under the
LiDAR's scan plane, tall grass, soft and impassable ground), then the scenery is scattered.
Every task is checked (`check_task`): a route exists on the ground truth, and driving straight at
the waypoints meets a solid obstacle or impassable ground, with a low obstacle (and tall grass and
soft ground, where the world has them) near the straight line; a route also exists with obstacles
inflated by CLEARANCE_RADIUS (room to steer, not only to squeeze through). A layout that fails is re-sampled
from the next attempt's sub-seed; an unchecked task is never returned.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..errors import UserError
from ..seeding import SeedTree
from .classes import CLASSES
from .worldspec import SCHEMA_VERSION, Task, TerrainMap, WorldObject, WorldSpec

GENERATED_KINDS = ("forest", "warehouse", "lot", "dark_lot")
MAX_ATTEMPTS = 24
SOFT = ("mud", "deep_mud", "water", "spill")
LOW_OBSTACLES = tuple(n for n, c in CLASSES.items() if c.kind == "object" and c.solid and not c.lidar_visible)


# ----------------------------------------------------------------------------- builder

@dataclass
class _Layout:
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
        self.objects.append(WorldObject(cls, mesh, (float(x), float(y), float(z), float(_wrap(yaw))), float(scale)))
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


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _r(v: float, nd: int = 3) -> float:
    return round(float(v), nd)


def _along(a, b, t: float, off: float = 0.0) -> tuple[float, float, float]:
    """Point at fraction t of segment a->b, shifted `off` to the left; and the segment's heading."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = b - a
    h = math.atan2(d[1], d[0])
    p = a + t * d + off * np.array([-math.sin(h), math.cos(h)])
    return float(p[0]), float(p[1]), h


def _dist_to_polyline(x: float, y: float, pts) -> float:
    pts = np.asarray(pts, float)
    best = np.inf
    p = np.array([x, y])
    for a, b in zip(pts[:-1], pts[1:]):
        d = b - a
        t = np.clip(np.dot(p - a, d) / max(np.dot(d, d), 1e-12), 0, 1)
        best = min(best, float(np.linalg.norm(a + t * d - p)))
    return best


def _route_keepout(L: _Layout, route, r: float = 2.0) -> None:
    for x, y in np.asarray(route, float):
        L.keepout.append((float(x), float(y), r))


def _grass_patch(L: _Layout, name: str, cx: float, cy: float, sx: float, sy: float, yaw: float,
                 density: float = 2.5) -> None:
    """A tall-grass terrain zone with a patch of grass tufts over it (one body)."""
    L.zone("tall_grass", "rect", center=[_r(cx), _r(cy)], size=[_r(sx), _r(sy)], yaw=_r(yaw, 4))
    mesh = L.mesh(name, "grass_tuft", {"size": [_r(sx - 0.3), _r(sy - 0.3)], "density": density,
                                       "height": _r(L.rng.uniform(0.7, 0.95))})
    L.add("grass_tuft", mesh, _r(cx), _r(cy), yaw)
    L.occupied.append((cx, cy, 0.5 * math.hypot(sx, sy) * 0.8))


def _mud_pit(L: _Layout, cx: float, cy: float, r: float, deep: bool = True, water: bool = False) -> None:
    """Mud (slows) around a deep-mud or water core (stuck): soft ground that looks flat."""
    rng = L.rng
    # an irregular outline of mud: a polygon of noisy radius
    n = 14
    ang = np.linspace(0, 2 * math.pi, n, endpoint=False)
    rad = r * (1 + 0.18 * rng.standard_normal(n)).clip(0.7, 1.3)
    pts = [[_r(cx + a * math.cos(t)), _r(cy + a * math.sin(t))] for a, t in zip(rad, ang)]
    L.zone("mud", "polygon", points=pts)
    if deep:
        L.zone("water" if water else "deep_mud", "circle", center=[_r(cx), _r(cy)], radius=_r(r * rng.uniform(0.45, 0.6)))
    L.occupied.append((cx, cy, r))


# ----------------------------------------------------------------------------- checks

@dataclass
class TaskCheck:
    ok: bool
    reason: str
    route_length: float = 0.0
    straight_hits: list[str] = field(default_factory=list)
    path: np.ndarray | None = None


CLEARANCE_RADIUS = 0.5    # [m] a route must also exist with obstacles inflated this much (room to steer)


def check_task(spec: WorldSpec, task: Task, grid=None, terrain: TerrainMap | None = None,
               near: float = 3.0, wide_grid=None) -> TaskCheck:
    """The generation-time checks of one task (see the module docstring). With `wide_grid`
    (a plan grid inflated by CLEARANCE_RADIUS), the route must also exist on it."""
    from . import planner

    terrain = terrain or TerrainMap(spec)
    grid = grid or planner.plan_grid(spec, terrain=terrain)
    route = task.route()
    for p in route:
        if not grid.free(p):
            return TaskCheck(False, f"point {p.round(2).tolist()} is blocked")
    path = planner.plan_route(grid, route, snap=0.0)
    if path is None:
        return TaskCheck(False, "no route on the ground truth")
    if wide_grid is not None and planner.plan_route(wide_grid, route, snap=0.3) is None:
        return TaskCheck(False, f"no route with {CLEARANCE_RADIUS} m clearance")
    hit = planner.straight_line_hit(grid, route, terrain=terrain)
    hits = [spec.objects[i].cls for i in hit.solid_objects] + (["impassable ground"] if hit.bad_ground else [])
    if not hit.blocked:
        return TaskCheck(False, "the straight line is clear", planner.path_length(path), hits, path)
    # low obstacle near the straight line
    low = [o for o in spec.objects if o.cls in LOW_OBSTACLES]
    if not any(_dist_to_polyline(o.pose[0], o.pose[1], route) < near for o in low):
        return TaskCheck(False, "no low obstacle near the straight line", planner.path_length(path), hits, path)
    kinds = set(int(v) for v in np.unique(terrain.class_ids))
    samples = _strip_samples(route, near)
    cls_near = set(int(v) for v in np.unique(terrain.class_at(samples[:, 0], samples[:, 1])))
    if CLASSES["tall_grass"].id in kinds and CLASSES["tall_grass"].id not in cls_near:
        return TaskCheck(False, "no tall grass near the straight line", planner.path_length(path), hits, path)
    soft_ids = {CLASSES[n].id for n in SOFT}
    if kinds & soft_ids and not (cls_near & soft_ids):
        return TaskCheck(False, "no soft ground near the straight line", planner.path_length(path), hits, path)
    return TaskCheck(True, "ok", planner.path_length(path), hits, path)


def _strip_samples(route, half: float, step: float = 0.25) -> np.ndarray:
    pts = []
    route = np.asarray(route, float)
    for a, b in zip(route[:-1], route[1:]):
        d = b - a
        ln = np.linalg.norm(d)
        if ln < 1e-9:
            continue
        u = d / ln
        nrm = np.array([-u[1], u[0]])
        for t in np.arange(0, ln + 1e-9, step):
            for o in np.arange(-half, half + 1e-9, step):
                pts.append(a + t * u + o * nrm)
    return np.array(pts)


# ----------------------------------------------------------------------------- forest

def _forest(rng: np.random.Generator, seed: int) -> _Layout:
    L = _Layout("forest", seed, (-30.0, -30.0, 30.0, 30.0), "short_grass", rng)
    j = lambda s: float(rng.uniform(-s, s))                       # noqa: E731
    S = (-20 + j(2), -19 + j(2))
    W = [(-8 + j(2), -8 + j(2)), (4 + j(2), 3 + j(2)), (16 + j(2), 13 + j(2))]
    route = [S, *W]
    # trails: a dirt track roughly along the route and one crossing it
    trail = [list(S)]
    for a, b in zip(route[:-1], route[1:]):
        mid = np.add(a, b) / 2 + rng.normal(0, 2.5, 2)
        trail += [mid.tolist(), list(b)]
    L.zone("dirt", "polyline", points=[[_r(x), _r(y)] for x, y in trail], width=_r(rng.uniform(1.4, 2.0)))
    cross = [[-28.0, _r(8 + j(4))], [_r(-8 + j(3)), _r(14 + j(3))], [_r(10 + j(3)), _r(26 + j(2))]]
    L.zone("dirt", "polyline", points=cross, width=1.4)
    # forest floor: irregular patches of leaf litter (dirt) under the trees, painted first
    for _ in range(6):
        cx, cy = rng.uniform(-26, 26, 2)
        n = 10
        ang = np.sort(rng.uniform(0, 2 * math.pi, n))
        rad = rng.uniform(3.0, 7.0) * rng.uniform(0.6, 1.2, n)
        L.zone("dirt", "polygon", points=[[_r(cx + a * math.cos(t)), _r(cy + a * math.sin(t))] for a, t in zip(rad, ang)])
    # off-route scenery zones (later zones paint on top)
    for _ in range(3):
        x, y = rng.uniform(-26, 26, 2)
        if _dist_to_polyline(x, y, route) > 8:
            L.zone("gravel" if rng.random() < 0.3 else "dirt", "circle", center=[_r(x), _r(y)], radius=_r(rng.uniform(1.5, 3.5)))
    _route_keepout(L, route, 2.2)

    tree_meshes = [L.mesh(f"tree_{k}_{i}", "tree", {"kind": k}) for k in ("oak", "pine", "birch", "maple") for i in range(2)]
    rock_meshes = [L.mesh(f"rock_{i}", "rock", {"radius": _r(rng.uniform(0.3, 0.55)), "height": _r(rng.uniform(0.2, 0.32))})
                   for i in range(4)]
    log_meshes = [L.mesh(f"log_{i}", "log", {"length": _r(rng.uniform(2.2, 3.2)), "radius": _r(rng.uniform(0.13, 0.17))})
                  for i in range(3)]
    bush_meshes = [L.mesh(f"bush_{i}", "bush", {"radius": _r(rng.uniform(0.55, 0.85)), "height": _r(rng.uniform(0.8, 1.2))})
                   for i in range(3)]

    # hazards on the legs (shuffled per seed): every leg gets two of them
    hazards = ["log", "grass", "mud", "rocks", "water", "log2"]
    order = [hazards[i] for i in rng.permutation(len(hazards))]
    if "grass" not in order[:4]:   # keep the clearing on one of the first two legs
        order.remove("grass")
        order.insert(int(rng.integers(0, 3)), "grass")
    slots = [(0, 0.33), (0, 0.7), (1, 0.35), (1, 0.72), (2, 0.35), (2, 0.7)]
    for (leg, t), hz in zip(slots, order):
        a, b = route[leg], route[leg + 1]
        x, y, h = _along(a, b, t + j(0.05), j(0.4))
        if hz in ("log", "log2"):
            m = log_meshes[int(rng.integers(len(log_meshes)))]
            L.add("log", m, x, y, h + math.pi / 2 + j(0.35), radius=1.4)
            if rng.random() < 0.6:   # a rock beside it
                ox, oy, _ = _along(a, b, t + 0.03, 1.8 * (1 if rng.random() < 0.5 else -1))
                L.add("rock", rock_meshes[int(rng.integers(4))], ox, oy, j(3), radius=0.5)
        elif hz == "rocks":
            for o in (-0.9, 0.0, 0.9)[: int(rng.integers(2, 4))]:
                ox, oy, _ = _along(a, b, t + j(0.01), o + j(0.15))
                L.add("rock", rock_meshes[int(rng.integers(4))], ox, oy, j(3), radius=0.5)
        elif hz == "grass":
            sx, sy = rng.uniform(5, 7), rng.uniform(7, 10)
            _grass_patch(L, f"grass_{leg}_{int(t * 100)}", x, y, sx, sy, h)
            # low obstacles hidden at the clearing's flanks, where a LiDAR detour goes
            for side in (-1, 1):
                ox, oy, _ = _along(a, b, t, side * (sy / 2 + 1.2))
                if rng.random() < 0.5:
                    L.add("log", log_meshes[int(rng.integers(3))], ox, oy, h + j(0.3), radius=1.2)
                else:
                    L.add("rock", rock_meshes[int(rng.integers(4))], ox, oy, j(3), radius=0.5)
        elif hz == "mud":
            _mud_pit(L, x, y, rng.uniform(2.2, 3.0))
        elif hz == "water":
            _mud_pit(L, x, y, rng.uniform(1.8, 2.5), water=True)
    # a tall-grass clearing off the route and another mud patch, as scenery
    for _ in range(2):
        for _ in range(30):
            x, y = rng.uniform(-25, 25, 2)
            if _dist_to_polyline(x, y, route) > 7 and L.is_free(x, y, 4):
                _grass_patch(L, f"grass_extra_{len(L.objects)}", x, y, rng.uniform(4, 7), rng.uniform(4, 7), rng.uniform(0, math.pi))
                break
    for _ in range(2):
        for _ in range(30):
            x, y = rng.uniform(-26, 26, 2)
            if _dist_to_polyline(x, y, route) > 5 and L.is_free(x, y, 3):
                _mud_pit(L, x, y, rng.uniform(1.5, 2.5), deep=rng.random() < 0.5)
                break

    region = lambda: (float(rng.uniform(-29, 29)), float(rng.uniform(-29, 29)))   # noqa: E731
    not_on_line = lambda x, y: _dist_to_polyline(x, y, route) > 1.6              # noqa: E731
    for x, y in L.scatter(85, 1.2, region, not_on_line):
        m = tree_meshes[int(rng.integers(len(tree_meshes)))]
        L.add("tree", m, x, y, rng.uniform(-math.pi, math.pi), scale=_r(rng.choice([0.85, 1.0, 1.15]), 2), radius=1.2)
    for x, y in L.scatter(24, 0.9, region, not_on_line):
        L.add("bush", bush_meshes[int(rng.integers(3))], x, y, rng.uniform(-math.pi, math.pi), radius=0.9)
    # undergrowth: small bushes at the feet of trees
    small = L.mesh("bush_small", "bush", {"radius": 0.45, "height": 0.6})
    trees_xy = [(o.pose[0], o.pose[1]) for o in L.objects if o.cls == "tree"]
    for k in rng.permutation(len(trees_xy))[:14]:
        tx, ty = trees_xy[int(k)]
        a = rng.uniform(0, 2 * math.pi)
        x, y = tx + 0.75 * math.cos(a), ty + 0.75 * math.sin(a)
        others = [(ox, oy, r) for ox, oy, r in L.occupied if (ox - tx) ** 2 + (oy - ty) ** 2 > 1e-6]
        free = all((x - ox) ** 2 + (y - oy) ** 2 >= (0.5 + r) ** 2 for ox, oy, r in others + L.keepout)
        if free and not_on_line(x, y):
            L.add("bush", small, x, y, rng.uniform(-math.pi, math.pi), radius=0.5)
    for x, y in L.scatter(14, 0.5, region):
        L.add("rock", rock_meshes[int(rng.integers(4))], x, y, rng.uniform(-math.pi, math.pi), radius=0.5)
    for x, y in L.scatter(5, 1.3, region):
        L.add("log", log_meshes[int(rng.integers(3))], x, y, rng.uniform(-math.pi, math.pi), radius=1.3)

    yaw0 = math.atan2(W[0][1] - S[1], W[0][0] - S[0])
    L.tasks.append(Task("forest", (_r(S[0]), _r(S[1]), _r(yaw0, 4)), tuple((_r(x), _r(y)) for x, y in W), 1.0))
    L.lighting = {"ambient": 0.5, "diffuse": 0.7, "specular": 0.05, "sun_direction": [0.4, 0.25, 1.0],
                  "sky_color": [0.62, 0.72, 0.84], "night": False, "flashlight": None, "street_lights": [],
                  "noise": {"read_std": 0.004, "shot": 0.004}}
    return L


# ----------------------------------------------------------------------------- warehouse

def _warehouse(rng: np.random.Generator, seed: int) -> _Layout:
    xmin, ymin, xmax, ymax = -22.0, -16.0, 22.0, 16.0
    L = _Layout("warehouse", seed, (xmin, ymin, xmax, ymax), "concrete", rng)
    j = lambda s: float(rng.uniform(-s, s))                      # noqa: E731
    wall_h, t = 6.0, 0.3
    # building shell: four walls and a ceiling (the ceiling is above everything, class wall)
    wx = L.mesh("wall_x", "wall", {"length": xmax - xmin, "height": wall_h, "thickness": t})
    wy = L.mesh("wall_y", "wall", {"length": ymax - ymin - 2 * t, "height": wall_h, "thickness": t})
    L.add("wall", wx, 0.0, ymin + t / 2, 0.0)
    L.add("wall", wx, 0.0, ymax - t / 2, math.pi)
    L.add("wall", wy, xmin + t / 2, 0.0, math.pi / 2)
    L.add("wall", wy, xmax - t / 2, 0.0, -math.pi / 2)
    ceil = L.mesh("ceiling", "cuboid", {"size": [xmax - xmin, ymax - ymin, 0.2], "material": "dark_steel"})
    L.add("wall", ceil, 0.0, 0.0, 0.0, z=wall_h)
    # shelving: 3 blocks along x of 5 rows; aisles between rows
    shelf_len, depth = 8.0, 1.1
    block_x = [-15.0, -4.5, 6.0]
    rows_y = [-11.0, -5.75, -0.5, 4.75, 10.0]
    shelves = [L.mesh(f"shelf_{i}", "shelf", {"length": shelf_len, "depth": depth, "height": 2.6 + 0.2 * i, "levels": 4})
               for i in range(3)]
    for bx in block_x:
        for ry in rows_y:
            L.add("shelf", shelves[int(rng.integers(3))], bx, ry, 0.0 if rng.random() < 0.5 else math.pi)
            L.occupied.append((bx, ry, 0.0))
    # painted lines: aisle edges (yellow), the staging area frame, walkway (white, dashed)
    yellow, white = [0.9, 0.75, 0.1], [0.92, 0.92, 0.9]
    for bx in block_x:
        for ry in rows_y:
            for s in (-1, 1):
                yl = ry + s * (depth / 2 + 0.35)
                L.markings.append({"shape": "polyline", "points": [[bx - shelf_len / 2, _r(yl)], [bx + shelf_len / 2, _r(yl)]],
                                   "width": 0.1, "color": yellow})
    L.markings.append({"shape": "polyline", "points": [[11.0, -14.5], [20.5, -14.5], [20.5, 14.5], [11.0, 14.5], [11.0, -14.5]],
                       "width": 0.12, "color": yellow})
    for k in range(14):
        y0 = -14 + 2.0 * k
        L.markings.append({"shape": "polyline", "points": [[-20.8, y0], [-20.8, y0 + 1.0]], "width": 0.1, "color": white})
    for x0 in np.arange(12.0, 20.0, 2.6):
        L.markings.append({"shape": "polyline", "points": [[_r(x0), -14.5], [_r(x0), -11.0]], "width": 0.08, "color": white})
    # task: along an aisle to the staging area, then up through it
    aisles = [(a + b) / 2 for a, b in zip(rows_y[:-1], rows_y[1:])]
    ia = int(rng.integers(0, 2))
    ya = aisles[ia] + j(0.2)
    S = (-19.5 + j(0.5), ya)
    W1 = (13.0 + j(1.0), ya + j(0.4))
    W2 = (17.5 + j(1.0), ya + 11.0 + j(1.0))
    route = [S, W1, W2]
    _route_keepout(L, route, 1.6)
    pallet = [L.mesh(f"pallet_{i}", "pallet", {}) for i in range(2)]
    boxes = [L.mesh(f"box_{i}", "box", {"size": [_r(rng.uniform(0.5, 0.8)), _r(rng.uniform(0.4, 0.6)), _r(rng.uniform(0.35, 0.55))],
                                        "stack": int(rng.integers(2, 4))}) for i in range(4)]   # >= 2 high: above the LiDAR plane (0.40 m)
    # hazards in the aisle on the straight line: a loaded pallet (its boxes rise into the LiDAR
    # plane), a spill, a box stack; an empty pallet (under the LiDAR plane) at the aisle's side, so
    # the aisle has a low obstacle but the LiDAR baseline can get through (as in the paper, LiDAR
    # succeeds in the warehouse and fails where low obstacles block the way)
    x, y, h = _along(S, W1, 0.2 + j(0.04), j(0.25))
    load = L.mesh("pallet_load", "box", {"size": [1.16, 0.78, 0.45], "stack": 2})     # a full-pallet load
    yaw = h + math.pi / 2 * int(rng.integers(2)) + j(0.1)
    L.add("pallet", pallet[int(rng.integers(2))], x, y, yaw, radius=0.8)
    L.add("box", load, x, y, yaw, z=0.144)
    side = 1.0 if rng.random() < 0.5 else -1.0
    x, y, h = _along(S, W1, 0.52 + j(0.04), side * (1.45 + j(0.05)))
    L.add("pallet", pallet[int(rng.integers(2))], x, y, h + j(0.1), radius=0.5)
    x, y, h = _along(S, W1, 0.36 + j(0.03), j(0.3))
    L.zone("spill", "circle", center=[_r(x), _r(y)], radius=_r(rng.uniform(0.7, 1.0)))
    x, y, h = _along(S, W1, 0.7 + j(0.03), j(0.3))
    L.add("box", boxes[int(rng.integers(4))], x, y, j(0.3), radius=0.6)
    x, y, h = _along(W1, W2, 0.45 + j(0.05), j(0.3))
    yaw = h + math.pi / 2 + j(0.1)
    L.add("pallet", pallet[0], x, y, yaw, radius=0.8)
    L.add("box", load, x, y, yaw, z=0.144)
    x, y, h = _along(W1, W2, 0.75 + j(0.05), j(0.3))
    L.zone("spill", "polygon", points=[[_r(x + 0.9 * math.cos(a) * rng.uniform(0.6, 1.3)), _r(y + 0.9 * math.sin(a) * rng.uniform(0.6, 1.3))]
                                        for a in np.linspace(0, 2 * math.pi, 9, endpoint=False)])
    # more clutter: pallets and boxes in other aisles and the staging area, spills
    def region_aisle():
        return float(rng.uniform(-19.5, 10.0)), float(aisles[int(rng.integers(len(aisles)))] + rng.uniform(-0.6, 0.6))
    def region_stage():
        return float(rng.uniform(12.0, 20.0)), float(rng.uniform(-14.0, 14.0))
    # (empty pallets stay off the task's straight line: what blocks it must be LiDAR-visible)
    for x, y in L.scatter(6, 0.8, region_aisle, lambda x, y: _dist_to_polyline(x, y, route) > 1.6):
        L.add("pallet", pallet[int(rng.integers(2))], x, y, math.pi / 2 * int(rng.integers(2)) + j(0.1), radius=0.8)
    for x, y in L.scatter(10, 0.9, region_stage):
        yaw = math.pi / 2 * int(rng.integers(2)) + j(0.1)
        L.add("pallet", pallet[int(rng.integers(2))], x, y, yaw, radius=0.9)
        if rng.random() < 0.6:
            L.add("box", boxes[int(rng.integers(4))], x, y, yaw + j(0.1), z=0.144)
    for x, y in L.scatter(6, 0.6, region_stage):
        L.add("box", boxes[int(rng.integers(4))], x, y, j(3), radius=0.6)
    for x, y in L.scatter(4, 0.6, region_aisle):
        L.add("box", boxes[int(rng.integers(4))], x, y, j(3), radius=0.6)
    for _ in range(4):
        x, y = region_aisle() if rng.random() < 0.6 else region_stage()
        L.zone("spill", "circle", center=[_r(x), _r(y)], radius=_r(rng.uniform(0.5, 1.1)))
    L.tasks.append(Task("warehouse", (_r(S[0]), _r(S[1]), 0.0), ((_r(W1[0]), _r(W1[1])), (_r(W2[0]), _r(W2[1]))), 1.0))
    # indoor: light from the ceiling panels, so no sun shadows (the roof would shadow everything)
    L.lighting = {"ambient": 0.6, "diffuse": 0.45, "specular": 0.15, "sun_direction": [0.1, 0.2, 1.0],
                  "sky_color": [0.25, 0.25, 0.27], "night": False, "flashlight": None, "street_lights": [],
                  "shadow": False, "noise": {"read_std": 0.008, "shot": 0.008}}
    return L


# ----------------------------------------------------------------------------- lot

LOT_BAY_W, LOT_BAY_D = 2.6, 5.2


def _lot(rng: np.random.Generator, seed: int, night: bool = False) -> _Layout:
    L = _Layout("dark_lot" if night else "lot", seed, (-30.0, -30.0, 30.0, 30.0), "short_grass", rng)
    j = lambda s: float(rng.uniform(-s, s))                      # noqa: E731
    curb_x = 9.0
    L.zone("asphalt", "rect", center=[-10.5, 0.0], size=[39.0, 60.0], yaw=0.0)
    L.zone("concrete", "rect", center=[curb_x + 1.2, 0.0], size=[2.1, 60.0], yaw=0.0)
    # two double rows of bays (back to back), bays along y, cars facing +-x; one cross gap each
    rows_x = [-19.0, -3.0]
    gaps = [(8.0 + j(3), 14.0), (-12.0 + j(3), 14.0)]
    gaps = [(g0, g0 + 5.6) for g0, _ in gaps]
    bay_y = np.arange(-24.7, 24.8, LOT_BAY_W)            # bay centres
    white = [0.93, 0.93, 0.9]
    block = L.mesh("parking_block", "parking_block", {})
    car_meshes = [L.mesh(f"car_{i}", "car", {}) for i in range(6)]
    pole = L.mesh("light_pole", "pole", {"height": 6.5})
    street_lights = []
    for rx, (g0, g1) in zip(rows_x, gaps):
        L.markings.append({"shape": "polyline", "points": [[rx, -26.0], [rx, _r(g0)]], "width": 0.12, "color": white})
        L.markings.append({"shape": "polyline", "points": [[rx, _r(g1)], [rx, 26.0]], "width": 0.12, "color": white})
        for side in (-1, 1):
            xo = rx + side * LOT_BAY_D
            for k, yc in enumerate(bay_y):
                y0, y1 = yc - LOT_BAY_W / 2, yc + LOT_BAY_W / 2
                if y1 > g0 and y0 < g1:
                    continue
                for yl in (y0, y1):
                    L.markings.append({"shape": "polyline", "points": [[_r(rx), _r(yl)], [_r(xo), _r(yl)]],
                                       "width": 0.1, "color": white})
                u = rng.random()
                bx = rx + side * 0.75
                if u < 0.8:
                    L.add("parking_block", block, _r(bx), _r(yc + j(0.1)), math.pi / 2 + j(0.04))
                if rng.random() < 0.55:
                    cx = rx + side * (0.8 + 2.3 + j(0.15))
                    L.add("car", car_meshes[int(rng.integers(len(car_meshes)))], _r(cx), _r(yc + j(0.15)),
                          (math.pi if side > 0 else 0.0) + j(0.05))
                    L.occupied.append((cx, yc, 1.2))
        for py in (-18.0, 0.0 if not (g0 < 0 < g1) else 4.0, 19.0):
            if g0 - 1 < py < g1 + 1:
                py = g1 + 2.0
            yaw = math.pi / 2
            L.add("pole", pole, rx, _r(py + 1.3), yaw)      # between two bays' blocks
            street_lights.append({"position": [rx + 1.2 * math.cos(yaw), _r(py + 1.3 + 1.2 * math.sin(yaw)), 6.74],
                                  "radius": 9.0, "intensity": 1.0})
    # lane markings: dashed white centre lines (the lot's paint is white; yellow is the parking
    # blocks' safety paint and the curb is painted red, so the low obstacles are visible as such)
    for lx in (-27.5, -11.0, 5.0):
        for y0 in np.arange(-27.0, 27.0, 3.0):
            L.markings.append({"shape": "polyline", "points": [[lx, _r(y0)], [lx, _r(y0 + 1.5)]], "width": 0.1, "color": white})
    # curb between the lot and the sidewalk, with two openings (ramps)
    opens = [(-19.0 + j(2), 2.6), (16.0 + j(2), 2.6)]
    edges = [-30.0]
    for oc, ow in opens:
        edges += [oc - ow / 2, oc + ow / 2]
    edges.append(30.0)
    for k in range(0, len(edges), 2):
        y0, y1 = edges[k], edges[k + 1]
        ln = y1 - y0
        n = max(1, int(math.ceil(ln / 12.0)))
        for i in range(n):
            a, b = y0 + i * ln / n, y0 + (i + 1) * ln / n
            m = L.mesh(f"curb_{_r(b - a, 2)}", "curb", {"length": _r(b - a, 2)})
            L.add("curb", m, curb_x, _r((a + b) / 2), math.pi / 2)
    # the park: footpaths from the curb openings, trees, bushes, tall grass, mud, a pond
    park = (11.5, 29.5)
    S = (-27.0 + j(1.0), -2.0 + j(4.0))
    G = (21.0 + j(2.0), S[1] + 7.0 + j(5.0))
    Ss = (-11.0 + j(1.0), 27.2 + j(0.6))       # north end of the middle lane, clear of the cars
    Gs = (20.0 + j(2.0), -6.0 + j(3.0))
    route, route_s = [S, G], [Ss, Gs]
    for oc, _ in opens:
        pts = [[curb_x + 1.0, _r(oc)], [_r(15 + j(1)), _r(oc + j(3))], [_r(22 + j(2)), _r(oc * 0.4 + j(3))], [_r(27.0), _r(j(6))]]
        L.zone("dirt", "polyline", points=pts, width=1.5)
    _route_keepout(L, route + route_s, 2.0)
    # hazards near the lot task's line in the park: tall grass across the line before the goal, mud beside it
    x, y, h = _along(S, G, 0.86 + j(0.03), j(0.3))
    _grass_patch(L, "grass_lot", min(x, 26.0), y, rng.uniform(3.5, 4.5), rng.uniform(7.0, 9.0), 0.0 + j(0.2))
    x, y, h = _along(S, G, 0.74 + j(0.02), (2.2 + j(0.5)) * (1 if rng.random() < 0.5 else -1))
    _mud_pit(L, max(x, park[0] + 2.5), y, rng.uniform(1.6, 2.1))
    # and for the star task
    x, y, h = _along(Ss, Gs, 0.86 + j(0.02), j(0.3))
    if x > park[0] + 2.5:
        _grass_patch(L, "grass_star", x, y, rng.uniform(4.0, 5.0), rng.uniform(6.0, 8.0), h + math.pi / 2)
    x, y, h = _along(Ss, Gs, 0.92 + j(0.02), j(0.3))
    _mud_pit(L, max(x, park[0] + 2.5), y, rng.uniform(1.5, 1.9))
    # pond somewhere else in the park
    for _ in range(30):
        x, y = rng.uniform(park[0] + 4, park[1] - 4), rng.uniform(-26, 26)
        if L.is_free(x, y, 3.5) and _dist_to_polyline(x, y, route) > 4 and _dist_to_polyline(x, y, route_s) > 4:
            _mud_pit(L, x, y, rng.uniform(2.5, 3.5), water=True)
            break
    rock_meshes = [L.mesh(f"rock_{i}", "rock", {"radius": _r(rng.uniform(0.3, 0.5)), "height": _r(rng.uniform(0.2, 0.32))}) for i in range(3)]
    # low obstacles in the park beside the lines (a LiDAR detour meets them)
    for rt in (route, route_s):
        for tt in (0.8, 0.93):
            for side in (-1, 1):
                x, y, _ = _along(rt[0], rt[1], tt + j(0.02), side * rng.uniform(1.5, 3.0))
                if x > park[0] + 0.5 and L.is_free(x, y, 0.5):
                    L.add("rock", rock_meshes[int(rng.integers(3))], x, y, j(3), radius=0.5)
    trees = [L.mesh(f"tree_{k}_{i}", "tree", {"kind": k}) for k in ("oak", "maple", "birch", "pine") for i in range(2)]
    bushes = [L.mesh(f"bush_{i}", "bush", {"radius": _r(rng.uniform(0.6, 0.8))}) for i in range(2)]
    logm = L.mesh("log_0", "log", {"length": 2.4})
    region = lambda: (float(rng.uniform(park[0] + 1.0, park[1])), float(rng.uniform(-29.0, 29.0)))   # noqa: E731
    away = lambda x, y: _dist_to_polyline(x, y, route) > 1.6 and _dist_to_polyline(x, y, route_s) > 1.6  # noqa: E731
    for x, y in L.scatter(34, 1.4, region, away):
        L.add("tree", trees[int(rng.integers(len(trees)))], x, y, rng.uniform(-math.pi, math.pi),
              scale=_r(rng.choice([0.9, 1.0, 1.1]), 2), radius=1.4)
    for x, y in L.scatter(10, 0.9, region, away):
        L.add("bush", bushes[int(rng.integers(2))], x, y, rng.uniform(-math.pi, math.pi), radius=0.9)
    for x, y in L.scatter(5, 0.5, region):
        L.add("rock", rock_meshes[int(rng.integers(3))], x, y, rng.uniform(-math.pi, math.pi), radius=0.5)
    for x, y in L.scatter(2, 1.3, region, away):
        L.add("log", logm, x, y, rng.uniform(-math.pi, math.pi), radius=1.3)
    # park light poles along the path
    for oc, _ in opens[:1]:
        L.add("pole", pole, curb_x + 1.6, _r(oc + 3.5), 0.0)
        street_lights.append({"position": [curb_x + 2.8, _r(oc + 3.5), 6.74], "radius": 9.0, "intensity": 1.0})

    def yaw(a, b):
        return _r(math.atan2(b[1] - a[1], b[0] - a[0]), 4)

    task = Task("dark_lot" if night else "lot", (_r(S[0]), _r(S[1]), yaw(S, G)), ((_r(G[0]), _r(G[1])),), 1.0)
    star = Task("dark_lot_star", (_r(Ss[0]), _r(Ss[1]), yaw(Ss, Gs)), ((_r(Gs[0]), _r(Gs[1])),), 1.0)
    L.tasks = [task, star]        # the lot keeps only the first (see generate_world)
    if night:
        L.lighting = {"ambient": 0.02, "diffuse": 0.05, "specular": 0.0, "sun_direction": [0.2, 0.1, 1.0],
                      "sky_color": [0.01, 0.012, 0.02], "night": True,
                      "flashlight": {"range": 10.0, "half_angle": 0.5, "intensity": 1.0},
                      "street_lights": street_lights, "noise": {"read_std": 0.03, "shot": 0.04}}
    else:
        L.lighting = {"ambient": 0.55, "diffuse": 0.65, "specular": 0.1, "sun_direction": [-0.3, 0.4, 1.0],
                      "sky_color": [0.6, 0.72, 0.9], "night": False, "flashlight": None,
                      "street_lights": [], "noise": {"read_std": 0.004, "shot": 0.004}}
    return L


# ----------------------------------------------------------------------------- entry point

_BUILDERS = {
    "forest": lambda rng, seed: _forest(rng, seed),
    "warehouse": lambda rng, seed: _warehouse(rng, seed),
    "lot": lambda rng, seed: _lot(rng, seed, night=False),
    "dark_lot": lambda rng, seed: _lot(rng, seed, night=True),
}


def generate_world(kind: str, seed: int = 0, return_checks: bool = False):
    """A checked world of `kind` from `seed` (deterministic). With `return_checks`, also the
    `TaskCheck` of every task (with the planner's path)."""
    from . import planner

    if kind not in GENERATED_KINDS:
        raise UserError(f"unknown world kind {kind!r} (known: {', '.join(GENERATED_KINDS)})")
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise UserError(f"seed must be a non-negative integer, got {seed!r}")
    layout_kind = "lot" if kind == "dark_lot" else kind     # the dark lot is the lot's layout
    tree = SeedTree(int(seed))
    reasons = []
    for attempt in range(MAX_ATTEMPTS):
        rng = tree.generator(f"worldgen/{layout_kind}/attempt{attempt}")
        L = _BUILDERS[kind](rng, int(seed))
        spec = L.spec(kind)
        terrain = TerrainMap(spec)
        grid = planner.plan_grid(spec, terrain=terrain)
        wide = planner.plan_grid(spec, robot_radius=CLEARANCE_RADIUS, terrain=terrain)
        checks = [check_task(spec, t, grid, terrain, wide_grid=wide) for t in spec.tasks]
        if all(c.ok for c in checks):
            if kind == "lot":
                spec.tasks = spec.tasks[:1]
                checks = checks[:1]
            return (spec, checks) if return_checks else spec
        reasons.append("; ".join(f"{t.name}: {c.reason}" for t, c in zip(spec.tasks, checks) if not c.ok))
    raise RuntimeError(f"no valid {kind} world for seed {seed} in {MAX_ATTEMPTS} attempts: {reasons[-1]}")
