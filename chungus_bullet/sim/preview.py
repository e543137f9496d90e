"""World previews: a top-down map and the start views of every task.

    files = write_preview(spec, "out/")      # out/<name>_map.png, out/<name>_start_<task>.png

The map has two panels side by side: terrain classes (with painted markings and object
footprints coloured by class) and the ground-truth traversability (solid objects black, the
robot-radius inflation shaded); both show every task's straight line (dashed), waypoints
(numbered), start pose (arrow) and the planner's route (solid). A legend runs along the bottom.
Each start view is RGB | depth | ground-truth traversability from `Simulator.camera_at(start)`.
"""
from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from .classes import CLASSES, CLASSES_BY_ID
from .worldspec import TerrainMap, WorldSpec

# map colours (RGB) per class: readable rather than photographic
CLASS_COLOURS = {
    "asphalt": (70, 70, 74), "concrete": (178, 176, 170), "gravel": (150, 138, 118), "dirt": (150, 108, 66),
    "short_grass": (110, 170, 80), "tall_grass": (196, 204, 70), "mud": (112, 78, 48), "deep_mud": (60, 36, 22),
    "water": (50, 110, 200), "spill": (150, 70, 170),
    "tree": (20, 90, 30), "rock": (120, 120, 130), "log": (130, 80, 40), "bush": (40, 130, 60),
    "shelf": (50, 80, 170), "pallet": (210, 160, 90), "box": (200, 140, 60), "car": (200, 40, 40),
    "parking_block": (250, 220, 40), "curb": (235, 235, 235), "pole": (30, 30, 30), "wall": (90, 60, 60),
    "grass_tuft": (170, 190, 40),
}
ROUTE_COLOURS = [(255, 0, 200), (0, 200, 255), (255, 140, 0), (120, 255, 120)]


def _turbo(values: np.ndarray, vmin: float, vmax: float) -> np.ndarray:
    v = np.clip((np.asarray(values, np.float32) - vmin) / max(vmax - vmin, 1e-9), 0, 1)
    bgr = cv2.applyColorMap((v * 255).astype(np.uint8), cv2.COLORMAP_TURBO)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def _trav_colours(trav: np.ndarray) -> np.ndarray:
    """Traversability 0 (red) .. 1 (green) through yellow."""
    t = np.clip(np.asarray(trav, np.float32), 0, 1)[..., None]
    lo, mid, hi = np.array([170, 20, 20]), np.array([240, 210, 40]), np.array([30, 160, 60])
    return np.where(t < 0.5, lo + (mid - lo) * (t / 0.5), mid + (hi - mid) * ((t - 0.5) / 0.5)).astype(np.uint8)


class _Canvas:
    def __init__(self, spec: WorldSpec, ppm: float):
        self.xmin, self.ymin, self.xmax, self.ymax = spec.bounds
        self.ppm = ppm
        self.w = int(round((self.xmax - self.xmin) * ppm))
        self.h = int(round((self.ymax - self.ymin) * ppm))

    def px(self, xy) -> np.ndarray:
        xy = np.asarray(xy, float)
        return np.stack([(xy[..., 0] - self.xmin) * self.ppm, (self.ymax - xy[..., 1]) * self.ppm], -1)

    def ipx(self, xy, shift: int = 3) -> np.ndarray:
        return (self.px(xy) * (1 << shift)).round().astype(np.int32)

    def grid_image(self, grid: np.ndarray, xmin: float, ymin: float, res: float) -> np.ndarray:
        """Resample a world grid (row = y up) into canvas pixels (nearest)."""
        cols = ((self.xmin + (np.arange(self.w) + 0.5) / self.ppm - xmin) / res).astype(int)
        rows = ((self.ymax - (np.arange(self.h) + 0.5) / self.ppm - ymin) / res).astype(int)
        cols = np.clip(cols, 0, grid.shape[1] - 1)
        rows = np.clip(rows, 0, grid.shape[0] - 1)
        return grid[rows[:, None], cols[None, :]]


def _dashed(img, pts: np.ndarray, colour, thick: int, dash: float = 10.0) -> None:
    for a, b in zip(pts[:-1], pts[1:]):
        d = b - a
        ln = float(np.linalg.norm(d))
        n = max(1, int(ln / dash))
        for k in range(0, n, 2):
            p0 = a + d * (k / n)
            p1 = a + d * (min(k + 1, n) / n)
            cv2.line(img, tuple(int(v) for v in p0), tuple(int(v) for v in p1), colour, thick, cv2.LINE_AA)


def render_map(spec: WorldSpec, ppm: float | None = None, checks=None) -> np.ndarray:
    """The two-panel top-down map as an RGB uint8 image."""
    from . import planner

    extent = max(spec.bounds[2] - spec.bounds[0], spec.bounds[3] - spec.bounds[1])
    ppm = ppm or max(6.0, min(14.0, 840.0 / extent))
    cv = _Canvas(spec, ppm)
    terrain = TerrainMap(spec)
    ids = cv.grid_image(terrain.class_ids, terrain.xmin, terrain.ymin, terrain.resolution)
    lut = np.zeros((256, 3), np.uint8)
    for name, col in CLASS_COLOURS.items():
        lut[CLASSES[name].id] = col
    left = lut[ids].copy()
    # markings
    for mk in spec.terrain.get("markings", []):
        col = np.asarray(mk.get("color", (0.9, 0.9, 0.9)), float)
        col = tuple(int(v) for v in (col * 255 if col.max() <= 1 else col))
        pts = cv.ipx(np.asarray(mk["points"], float)).reshape(-1, 1, 2)
        cv2.polylines(left, [pts], False, col, max(1, int(round(mk.get("width", 0.1) * ppm))), cv2.LINE_AA, 3)
    grid = planner.plan_grid(spec, terrain=terrain)
    trav = cv.grid_image(grid.traversability, grid.xmin, grid.ymin, grid.resolution)
    right = _trav_colours(trav)
    blocked = cv.grid_image(grid.blocked, grid.xmin, grid.ymin, grid.resolution)
    right[blocked] = (right[blocked] * 0.55).astype(np.uint8)
    # tree canopies and bushes: translucent discs (what a satellite view shows), under the footprints
    _canopies(spec, cv, left)
    # object footprints
    for idx, poly in planner.object_footprints(spec, solid_only=False):
        o = spec.objects[idx]
        col = CLASS_COLOURS.get(o.cls, (255, 0, 255))
        pts = cv.ipx(poly).reshape(-1, 1, 2)
        if o.cls == "grass_tuft":
            cv2.fillConvexPoly(left, pts, tuple(int(c * 0.8) for c in col), cv2.LINE_AA, 3)
            continue
        cv2.fillConvexPoly(left, pts, col, cv2.LINE_AA, 3)
        cv2.polylines(left, [pts], True, (0, 0, 0), 1, cv2.LINE_AA, 3)
        cv2.fillConvexPoly(right, pts, (0, 0, 0), cv2.LINE_AA, 3)
    # tasks
    if checks is None:
        from .taskcheck import check_task

        checks = [check_task(spec, t, grid, terrain) for t in spec.tasks]
    for panel in (left, right):
        _draw_tasks(panel, spec, checks, cv)
    # scale bar (10 m)
    for panel in (left, right):
        y0 = cv.h - 12
        cv2.line(panel, (10, y0), (10 + int(10 * ppm), y0), (0, 0, 0), 4)
        cv2.line(panel, (10, y0), (10 + int(10 * ppm), y0), (255, 255, 255), 2)
        cv2.putText(panel, "10 m", (12, y0 - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
    sep = np.full((cv.h, 6, 3), 255, np.uint8)
    body = np.hstack([left, sep, right])
    # header and legend
    W = body.shape[1]
    head = np.full((28, W, 3), 255, np.uint8)
    n_solid = sum(1 for o in spec.objects if CLASSES[o.cls].solid)
    title = (f"{spec.name} ({spec.kind}, seed {spec.seed}): {len(spec.objects)} objects ({n_solid} solid), "
             f"{len(spec.meshes)} meshes  |  left: terrain, objects, canopies   right: ground-truth traversability")
    cv2.putText(head, title, (8, 19), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    present = {CLASSES_BY_ID[int(c)].name for c in np.unique(terrain.class_ids)} | {o.cls for o in spec.objects}
    names = [n for n in CLASS_COLOURS if n in present]
    legend = _legend(names, W, spec, checks)
    return np.vstack([head, body, legend])


def _draw_tasks(panel: np.ndarray, spec: WorldSpec, checks, cv: _Canvas) -> None:
    """Each task on a panel: its route (dashed), its feasible path, the start arrow and numbered waypoints."""
    ppm = cv.ppm
    for k, (task, chk) in enumerate(zip(spec.tasks, checks)):
        col = ROUTE_COLOURS[k % len(ROUTE_COLOURS)]
        route = cv.px(task.route())
        _dashed(panel, route, (255, 255, 255), 4)
        _dashed(panel, route, col, 2)
        if chk is not None and chk.path is not None:
            pth = cv.ipx(chk.path).reshape(-1, 1, 2)
            cv2.polylines(panel, [pth], False, (0, 0, 0), 4, cv2.LINE_AA, 3)
            cv2.polylines(panel, [pth], False, col, 2, cv2.LINE_AA, 3)
        sx, sy, syaw = task.start
        p0 = cv.px([sx, sy])
        p1 = cv.px([sx + 2.5 * math.cos(syaw), sy + 2.5 * math.sin(syaw)])
        cv2.circle(panel, tuple(int(v) for v in p0), 6, (255, 255, 255), -1, cv2.LINE_AA)
        cv2.circle(panel, tuple(int(v) for v in p0), 6, col, 2, cv2.LINE_AA)
        cv2.arrowedLine(panel, tuple(int(v) for v in p0), tuple(int(v) for v in p1), col, 2, cv2.LINE_AA, tipLength=0.35)
        cv2.putText(panel, task.name, (int(p0[0]) + 8, int(p0[1]) - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(panel, task.name, (int(p0[0]) + 8, int(p0[1]) - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    (255, 255, 255), 1, cv2.LINE_AA)
        for i, wp in enumerate(task.waypoints):
            q = tuple(int(v) for v in cv.px(wp))
            r = max(5, int(task.reach_tolerance * ppm))
            cv2.circle(panel, q, r, (255, 255, 255), -1, cv2.LINE_AA)
            cv2.circle(panel, q, r, col, 2, cv2.LINE_AA)
            cv2.putText(panel, str(i + 1), (q[0] - 4, q[1] + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1,
                        cv2.LINE_AA)


def _canopies(spec: WorldSpec, cv: _Canvas, img: np.ndarray, alpha: float = 0.35) -> None:
    from .meshes import build_mesh

    radius: dict[str, float] = {}
    layer = img.copy()
    for o in spec.objects:
        if o.cls != "tree" or "procedural" not in spec.meshes[o.mesh]:
            continue
        if o.mesh not in radius:
            v = np.asarray(build_mesh(spec.meshes[o.mesh]).mesh.vertices)
            radius[o.mesh] = float(np.percentile(np.hypot(v[:, 0], v[:, 1]), 95))
        c = tuple(int(v) for v in cv.px([o.pose[0], o.pose[1]]))
        cv2.circle(layer, c, max(2, int(radius[o.mesh] * o.scale * cv.ppm)), (34, 110, 40), -1, cv2.LINE_AA)
    img[:] = cv2.addWeighted(layer, alpha, img, 1 - alpha, 0)


def _legend(names: list[str], width: int, spec: WorldSpec, checks) -> np.ndarray:
    cell_w = 150
    per_row = max(1, width // cell_w)
    rows = int(math.ceil(len(names) / per_row))
    task_lines = len(spec.tasks)
    h = rows * 20 + 40 + task_lines * 18
    img = np.full((h, width, 3), 255, np.uint8)
    for k, n in enumerate(names):
        x = 8 + (k % per_row) * cell_w
        y = 6 + (k // per_row) * 20
        cv2.rectangle(img, (x, y), (x + 14, y + 14), CLASS_COLOURS[n], -1)
        cv2.rectangle(img, (x, y), (x + 14, y + 14), (0, 0, 0), 1)
        t = CLASSES[n].traversability
        cv2.putText(img, f"{n} ({t:.2f})", (x + 20, y + 12), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (0, 0, 0), 1, cv2.LINE_AA)
    y = rows * 20 + 10
    bar = _trav_colours(np.tile(np.linspace(0, 1, 200)[None, :], (12, 1)))
    img[y:y + 12, 8:208] = bar
    cv2.putText(img, "traversability 0 .. 1   (dark = blocked for a route: inflated obstacle or < 0.3)",
                (216, y + 11), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (0, 0, 0), 1, cv2.LINE_AA)
    for k, (task, chk) in enumerate(zip(spec.tasks, checks)):
        yy = y + 32 + 18 * k
        col = ROUTE_COLOURS[k % len(ROUTE_COLOURS)]
        cv2.line(img, (8, yy - 4), (40, yy - 4), col, 3)
        hits = ", ".join(sorted(set(chk.straight_hits))) if chk is not None else "?"
        txt = (f"{task.name}: straight {task.length():.1f} m, {len(task.waypoints)} waypoint(s); planner route "
               f"{chk.route_length:.1f} m (solid); straight line (dashed) hits: {hits}")
        cv2.putText(img, txt, (48, yy), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (0, 0, 0), 1, cv2.LINE_AA)
    return img


def render_start_view(frame, label: str = "") -> np.ndarray:
    """RGB | depth (turbo, 0..15 m) | ground-truth traversability, with captions."""
    rgb = np.asarray(frame.rgb, np.uint8)
    depth = np.asarray(frame.depth, np.float32)
    sky = np.asarray(frame.sky, bool)
    dep = _turbo(depth, 0.0, 15.0)
    dep[sky] = (0, 0, 0)
    trv = _trav_colours(frame.traversability)
    trv[sky] = (40, 40, 60)
    sep = np.full((rgb.shape[0], 4, 3), 255, np.uint8)
    row = np.hstack([rgb, sep, dep, sep, trv])
    cap = np.full((22, row.shape[1], 3), 255, np.uint8)
    W = rgb.shape[1]
    for k, t in enumerate((f"RGB {label}", "depth 0-15 m", "ground-truth traversability")):
        cv2.putText(cap, t, (6 + k * (W + 4), 15), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    return np.vstack([cap, row])


def _save(path: Path, rgb: np.ndarray) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
        raise OSError(f"cannot write {path}")
    return path


def write_preview(spec: WorldSpec, out_dir, views: bool = True, renderer: str = "auto") -> list[Path]:
    """Write the map and (with `views`) each task's start view; returns the files written."""
    from . import planner
    from .taskcheck import check_task

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    terrain = TerrainMap(spec)
    grid = planner.plan_grid(spec, terrain=terrain)
    checks = [check_task(spec, t, grid, terrain) for t in spec.tasks]
    files = [_save(out / f"{spec.name}_map.png", render_map(spec, checks=checks))]
    if views:
        from .simulator import SimConfig, Simulator

        with Simulator(spec, SimConfig(renderer=renderer)) as sim:
            rows = []
            for task in spec.tasks:
                frame = sim.camera_at(task.start)
                img = render_start_view(frame, f"{task.name} start")
                files.append(_save(out / f"{spec.name}_start_{task.name}.png", img))
                rows.append(img)
    return files
