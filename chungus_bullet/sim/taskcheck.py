"""The task check of every generated world (sim/generate.py): a route exists on the ground truth
(also with obstacles inflated by CLEARANCE_RADIUS), and driving straight at the waypoints meets
what the world is about: a solid obstacle or impassable ground, a low obstacle near the line.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .classes import CLASSES
from .layout import dist_to_polyline
from .worldspec import Task, TerrainMap, WorldSpec

SOFT = ("mud", "deep_mud", "water", "spill")
LOW_OBSTACLES = tuple(n for n, c in CLASSES.items() if c.kind == "object" and c.solid and not c.lidar_visible)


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
    if not any(dist_to_polyline(o.pose[0], o.pose[1], route) < near for o in low):
        return TaskCheck(False, "no low obstacle near the straight line", planner.path_length(path), hits, path)
    kinds = set(int(v) for v in np.unique(terrain.class_ids))
    samples = strip_samples(route, near)
    cls_near = set(int(v) for v in np.unique(terrain.class_at(samples[:, 0], samples[:, 1])))
    if CLASSES["tall_grass"].id in kinds and CLASSES["tall_grass"].id not in cls_near:
        return TaskCheck(False, "no tall grass near the straight line", planner.path_length(path), hits, path)
    soft_ids = {CLASSES[n].id for n in SOFT}
    if kinds & soft_ids and not (cls_near & soft_ids):
        return TaskCheck(False, "no soft ground near the straight line", planner.path_length(path), hits, path)
    return TaskCheck(True, "ok", planner.path_length(path), hits, path)


def strip_samples(route, half: float, step: float = 0.25) -> np.ndarray:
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
