"""Grid planner on the ground-truth traversability (task checks, previews, oracle routes).

    grid = plan_grid(spec)                        # terrain traversability + solid object footprints
    path = plan_route(grid, task.route())         # (N, 2) world points through every waypoint, or None
    hit = straight_line_hit(grid, task.route())   # what driving straight at the waypoints runs into

Cells whose traversability is below `blocked_below` (deep mud, water) and cells within
`robot_radius` of a solid object are blocked. The search is A* on the 8-connected grid with
step cost = length * (1 + cost_weight * (1 - traversability)), so a route prefers good ground.
"""
from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import cv2
import numpy as np

from .classes import CLASSES
from .worldspec import TerrainMap, WorldSpec

ROBOT_RADIUS = 0.3        # [m] inflation of solid obstacles for routes
BLOCKED_BELOW = 0.3       # traversability under this is impassable
ROBOT_HALF_WIDTH = 0.25   # [m] swept half width of the robot driving a straight line


@dataclass
class PlanGrid:
    traversability: np.ndarray    # (H, W) float32 ground truth of the terrain (objects not included)
    solid: np.ndarray             # (H, W) bool cells covered by a solid object's footprint
    blocked: np.ndarray           # (H, W) bool impassable for a route (inflated obstacles, bad ground)
    xmin: float
    ymin: float
    resolution: float
    robot_radius: float = ROBOT_RADIUS
    blocked_below: float = BLOCKED_BELOW
    owner: np.ndarray | None = None   # (H, W) int32 index of the object covering the cell, -1 none

    @property
    def shape(self) -> tuple[int, int]:
        return self.traversability.shape

    def to_cell(self, xy) -> np.ndarray:
        """World (x, y) -> integer (row, col), clipped to the grid."""
        xy = np.asarray(xy, float)
        c = np.floor((xy[..., 0] - self.xmin) / self.resolution).astype(int)
        r = np.floor((xy[..., 1] - self.ymin) / self.resolution).astype(int)
        h, w = self.shape
        return np.stack([np.clip(r, 0, h - 1), np.clip(c, 0, w - 1)], -1)

    def to_world(self, rc) -> np.ndarray:
        rc = np.asarray(rc, float)
        return np.stack([self.xmin + (rc[..., 1] + 0.5) * self.resolution,
                         self.ymin + (rc[..., 0] + 0.5) * self.resolution], -1)

    def free(self, xy) -> bool:
        r, c = self.to_cell(xy)
        return not bool(self.blocked[r, c])


def object_footprints(spec: WorldSpec, solid_only: bool = True, max_z: float = 0.6) -> list[tuple[int, np.ndarray]]:
    """(object index, world footprint polygon (N, 2)) of each object; grass patches give one
    polygon per tuft. Solid objects only unless `solid_only` is False."""
    from .meshes import build_mesh, load_file_mesh

    cache: dict[str, object] = {}
    out = []
    for i, o in enumerate(spec.objects):
        solid = CLASSES[o.cls].solid
        if solid_only and not solid:
            continue
        if o.mesh not in cache:
            entry = spec.meshes[o.mesh]
            asset = build_mesh(entry) if "procedural" in entry else load_file_mesh(spec.mesh_path(o.mesh))
            cache[o.mesh] = (asset.footprint(max_z), asset.piece_footprints(max_z) if asset.passable else None)
        fp, pieces = cache[o.mesh]
        x, y, z, yaw = o.pose
        if z > max_z:                           # e.g. a ceiling
            continue
        c, s = math.cos(yaw), math.sin(yaw)
        R = np.array([[c, -s], [s, c]]) * o.scale
        for poly in (pieces if pieces is not None else [fp]):
            if len(poly):
                out.append((i, poly @ R.T + np.array([x, y])))
    return out


def plan_grid(spec: WorldSpec, resolution: float = 0.2, robot_radius: float = ROBOT_RADIUS,
              blocked_below: float = BLOCKED_BELOW, terrain: TerrainMap | None = None) -> PlanGrid:
    terrain = terrain or TerrainMap(spec)
    xmin, ymin, xmax, ymax = spec.bounds
    w = int(math.ceil((xmax - xmin) / resolution))
    h = int(math.ceil((ymax - ymin) / resolution))
    ys = ymin + (np.arange(h) + 0.5) * resolution
    xs = xmin + (np.arange(w) + 0.5) * resolution
    X, Y = np.meshgrid(xs, ys)
    from .classes import traversability_lut

    lut = np.asarray(traversability_lut(), np.float32)
    # worst terrain over the cell (sample the terrain raster at the cell's corners and centre)
    trav = np.ones((h, w), np.float32)
    q = resolution * 0.45
    for dx, dy in ((0, 0), (-q, -q), (q, -q), (-q, q), (q, q)):
        trav = np.minimum(trav, lut[terrain.class_at(X + dx, Y + dy)])
    solid = np.zeros((h, w), np.uint8)
    owner = np.full((h, w), -1, np.int32)
    for idx, poly in object_footprints(spec):
        pts = np.stack([(poly[:, 0] - xmin) / resolution - 0.5, (poly[:, 1] - ymin) / resolution - 0.5], -1)
        pts = (pts * 16).round().astype(np.int32).reshape(-1, 1, 2)
        m = np.zeros((h, w), np.uint8)
        cv2.fillConvexPoly(m, pts, 1, cv2.LINE_8, 4)
        # thin objects (a pole seen at this resolution) still mark their centre cell
        if not m.any():
            r, c = int((poly[:, 1].mean() - ymin) / resolution), int((poly[:, 0].mean() - xmin) / resolution)
            if 0 <= r < h and 0 <= c < w:
                m[r, c] = 1
        solid |= m
        owner[m.astype(bool)] = idx
    blocked = _inflate(solid.astype(bool), robot_radius, resolution) | (trav < blocked_below)
    return PlanGrid(trav, solid.astype(bool), blocked, xmin, ymin, resolution, robot_radius, blocked_below, owner)


def _inflate(mask: np.ndarray, radius: float, resolution: float) -> np.ndarray:
    k = int(math.ceil(radius / resolution))
    if k <= 0 or not mask.any():
        return mask.copy()
    yy, xx = np.mgrid[-k:k + 1, -k:k + 1]
    disk = ((xx * xx + yy * yy) * resolution * resolution <= radius * radius + 1e-9).astype(np.uint8)
    return cv2.dilate(mask.astype(np.uint8), disk) > 0


_NEIGH = [(-1, 0, 1.0), (1, 0, 1.0), (0, -1, 1.0), (0, 1, 1.0),
          (-1, -1, math.sqrt(2)), (-1, 1, math.sqrt(2)), (1, -1, math.sqrt(2)), (1, 1, math.sqrt(2))]


def plan(grid: PlanGrid, start, goal, cost_weight: float = 2.0, snap: float = 0.6) -> np.ndarray | None:
    """A* from `start` to `goal` (world x, y); (N, 2) world path or None when unreachable.

    A start or goal inside a blocked cell is moved to the nearest free cell within `snap` metres."""
    s = _snap(grid, grid.to_cell(start), snap)
    g = _snap(grid, grid.to_cell(goal), snap)
    if s is None or g is None:
        return None
    h, w = grid.shape
    blocked = grid.blocked
    step = (1.0 + cost_weight * (1.0 - np.clip(grid.traversability, 0, 1))).astype(np.float64)
    gr, gc = g
    best = np.full((h, w), np.inf)
    parent = np.full((h, w), -1, np.int64)
    best[s] = 0.0
    heap = [(_octile(s[0], s[1], gr, gc), 0.0, s[0], s[1])]
    while heap:
        f, cost, r, c = heapq.heappop(heap)
        if cost > best[r, c]:
            continue
        if r == gr and c == gc:
            break
        for dr, dc, ln in _NEIGH:
            nr, nc = r + dr, c + dc
            if nr < 0 or nc < 0 or nr >= h or nc >= w or blocked[nr, nc]:
                continue
            if dr and dc and (blocked[r, nc] or blocked[nr, c]):   # no corner cutting
                continue
            ncost = cost + ln * 0.5 * (step[r, c] + step[nr, nc])
            if ncost < best[nr, nc]:
                best[nr, nc] = ncost
                parent[nr, nc] = r * w + c
                heapq.heappush(heap, (ncost + _octile(nr, nc, gr, gc), ncost, nr, nc))
    if not np.isfinite(best[gr, gc]):
        return None
    cells = []
    k = gr * w + gc
    while k >= 0:
        cells.append(divmod(int(k), w))
        if cells[-1] == tuple(s):
            break
        k = parent[cells[-1]]
    cells.reverse()
    return grid.to_world(np.array(cells))


def _octile(r, c, gr, gc) -> float:
    dr, dc = abs(r - gr), abs(c - gc)
    return (dr + dc) + (math.sqrt(2) - 2) * min(dr, dc)


def _snap(grid: PlanGrid, rc, radius: float):
    r, c = int(rc[0]), int(rc[1])
    if not grid.blocked[r, c]:
        return (r, c)
    k = int(math.ceil(radius / grid.resolution))
    h, w = grid.shape
    best = None
    for dr in range(-k, k + 1):
        for dc in range(-k, k + 1):
            nr, nc = r + dr, c + dc
            if 0 <= nr < h and 0 <= nc < w and not grid.blocked[nr, nc]:
                d = dr * dr + dc * dc
                if best is None or d < best[0]:
                    best = (d, nr, nc)
    return None if best is None else (best[1], best[2])


def plan_route(grid: PlanGrid, points, **kw) -> np.ndarray | None:
    """Path through `points` in order ((K, 2): start then waypoints); None if any leg fails."""
    pts = np.asarray(points, float)
    legs = []
    for a, b in zip(pts[:-1], pts[1:]):
        leg = plan(grid, a, b, **kw)
        if leg is None:
            return None
        legs.append(leg if not legs else leg[1:])
    return np.vstack(legs)


def path_length(path: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(np.asarray(path), axis=0), axis=1).sum()) if len(path) > 1 else 0.0


@dataclass
class LineHit:
    blocked: bool              # the straight line meets a solid object or impassable ground
    solid_objects: list[int]   # indices of the objects the robot's swept strip touches (sorted)
    bad_ground: bool           # crosses terrain with traversability < blocked_below
    soft_ground: bool          # crosses mud/spill (slow ground, traversability < 0.5)
    tall_grass: bool


def straight_line_hit(grid: PlanGrid, points, half_width: float = ROBOT_HALF_WIDTH,
                      terrain: TerrainMap | None = None) -> LineHit:
    """What a robot of half width `half_width` meets driving straight through `points`."""
    pts = np.asarray(points, float)
    h, w = grid.shape
    strip = np.zeros((h, w), np.uint8)
    thick = max(1, int(round(2 * half_width / grid.resolution)))
    for a, b in zip(pts[:-1], pts[1:]):
        ca = grid.to_cell(a)[::-1]
        cb = grid.to_cell(b)[::-1]
        cv2.line(strip, (int(ca[0]), int(ca[1])), (int(cb[0]), int(cb[1])), 1, thick)
    m = strip.astype(bool)
    seen: list[int] = []
    if grid.owner is not None:
        seen = sorted(set(int(v) for v in grid.owner[m & grid.solid] if v >= 0))
    bad = bool((grid.traversability[m] < grid.blocked_below).any())
    soft = bool(((grid.traversability[m] < 0.5) & (grid.traversability[m] >= grid.blocked_below)).any())
    tg = False
    if terrain is not None:
        tall = CLASSES["tall_grass"].id
        wpts = grid.to_world(np.argwhere(m))
        tg = bool((terrain.class_at(wpts[:, 0], wpts[:, 1]) == tall).any())
    return LineHit(bool(seen) or bad, seen, bad, soft, tg)


def planned_route(spec, task=None) -> np.ndarray:
    """(N, 2) the route a scripted drive follows: the ground-truth planner's path through the task's
    waypoints (the straight line is blocked by design), thinned to ~1 m spacing; the straight
    route if the planner finds none."""
    t = spec.task(task)
    path = plan_route(plan_grid(spec), t.route())
    if path is None:
        return t.route()
    keep = [0]
    for i in range(1, len(path)):
        if np.hypot(*(path[i] - path[keep[-1]])) >= 1.0:
            keep.append(i)
    if keep[-1] != len(path) - 1:
        keep.append(len(path) - 1)
    return np.asarray(path)[keep]
