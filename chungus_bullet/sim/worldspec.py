"""World spec: one JSON file that fully describes a world (schema version 1).

Layout (all lengths in metres, angles in radians, world frame z up, origin at the centre):

{
  "schema_version": 1,
  "name": "forest", "kind": "forest" | "warehouse" | "lot" | "dark_lot", "seed": 0,
  "bounds": [xmin, ymin, xmax, ymax],
  "terrain": {
    "base": "short_grass",                      # class everywhere no zone covers
    "resolution": 0.1,                           # raster cell size for ground-truth lookup
    "zones": [                                   # painted in order, later zones on top
      {"class": "mud", "shape": "circle", "center": [x, y], "radius": r},
      {"class": "gravel", "shape": "rect", "center": [x, y], "size": [sx, sy], "yaw": 0.0},
      {"class": "dirt", "shape": "polygon", "points": [[x, y], ...]},
      {"class": "dirt", "shape": "polyline", "points": [[x, y], ...], "width": w}
    ],
    "markings": [ {"shape": "polyline", "points": [...], "width": 0.1, "color": [r, g, b]} ]
                                                 # painted lines: texture only, class unchanged
  },
  "meshes": {                                    # mesh library, built once, instanced by objects
    "tree_a": {"procedural": "tree", "seed": 123, "params": {...}},
    "my_rock": {"file": "meshes/rock.obj"}      # relative to the spec's folder, must stay inside
  },
  "objects": [
    {"class": "tree", "mesh": "tree_a", "pose": [x, y, z, yaw], "scale": 1.0}
  ],
  "lighting": {
    "ambient": 0.6, "diffuse": 0.6, "specular": 0.1,
    "sun_direction": [x, y, z], "sky_color": [r, g, b],
    "night": false,                              # dark lot: near-black ambient, lights below
    "flashlight": {"range": 8.0, "half_angle": 0.45, "intensity": 1.0} | null,
    "street_lights": [{"position": [x, y, z], "radius": 6.0, "intensity": 1.0}],
    "noise": {"read_std": 0.0, "shot": 0.0}     # sensor noise on the RGB image (0..1 scale)
  },
  "tasks": [
    {"name": "lot", "start": [x, y, yaw], "waypoints": [[x, y], ...], "reach_tolerance": 1.0}
  ]
}

`load_world(path)` validates everything and raises WorldSpecError with one clear line.
`save_world(spec, path)` writes canonical JSON (sorted keys, fixed float rounding) so the same
kind + seed gives the same bytes.
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import WorldSpecError
from .classes import CLASSES, OBJECT_CLASSES, TERRAIN_CLASSES

SCHEMA_VERSION = 1
WORLD_KINDS = ("forest", "warehouse", "lot", "dark_lot", "custom")
ZONE_SHAPES = ("circle", "rect", "polygon", "polyline")
PROCEDURAL_MESHES = (
    "tree", "rock", "log", "bush", "grass_tuft", "shelf", "pallet", "box", "car",
    "parking_block", "curb", "pole", "wall", "cylinder", "cuboid",
)


@dataclass(frozen=True)
class Task:
    name: str
    start: tuple[float, float, float]            # x, y, yaw
    waypoints: tuple[tuple[float, float], ...]
    reach_tolerance: float = 1.0                 # [m]

    def route(self) -> np.ndarray:
        """(K+1, 2) start followed by the waypoints."""
        return np.array([self.start[:2], *self.waypoints], dtype=float)

    def length(self) -> float:
        r = self.route()
        return float(np.linalg.norm(np.diff(r, axis=0), axis=1).sum())


@dataclass(frozen=True)
class WorldObject:
    cls: str
    mesh: str
    pose: tuple[float, float, float, float]      # x, y, z, yaw
    scale: float = 1.0


@dataclass
class WorldSpec:
    name: str
    kind: str
    seed: int
    bounds: tuple[float, float, float, float]
    terrain: dict[str, Any]
    meshes: dict[str, dict[str, Any]]
    objects: list[WorldObject]
    lighting: dict[str, Any]
    tasks: list[Task]
    base_dir: Path = field(default_factory=Path.cwd)   # folder mesh files are relative to
    schema_version: int = SCHEMA_VERSION

    def task(self, name: str | None = None) -> Task:
        if name is None:
            return self.tasks[0]
        for t in self.tasks:
            if t.name == name:
                return t
        from ..errors import UserError
        raise UserError(f"world {self.name!r} has no task {name!r} (tasks: {', '.join(t.name for t in self.tasks)})")

    def mesh_path(self, mesh_name: str) -> Path | None:
        entry = self.meshes[mesh_name]
        return (self.base_dir / entry["file"]) if "file" in entry else None

    def to_dict(self) -> dict[str, Any]:
        return {
            "schema_version": self.schema_version,
            "name": self.name,
            "kind": self.kind,
            "seed": self.seed,
            "bounds": list(self.bounds),
            "terrain": self.terrain,
            "meshes": self.meshes,
            "objects": [
                {"class": o.cls, "mesh": o.mesh, "pose": list(o.pose), "scale": o.scale}
                for o in self.objects
            ],
            "lighting": self.lighting,
            "tasks": [
                {"name": t.name, "start": list(t.start), "waypoints": [list(w) for w in t.waypoints],
                 "reach_tolerance": t.reach_tolerance}
                for t in self.tasks
            ],
        }


# ----------------------------------------------------------------------------- serialisation

def _canonical(obj: Any) -> Any:
    """Round floats (6 decimals, -0.0 -> 0.0) so equal worlds serialise to equal bytes."""
    if isinstance(obj, float) or isinstance(obj, np.floating):
        v = round(float(obj), 6)
        return 0.0 if v == 0 else v
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, dict):
        return {str(k): _canonical(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [_canonical(v) for v in obj]
    return obj


def dumps_world(spec: WorldSpec) -> str:
    return json.dumps(_canonical(spec.to_dict()), sort_keys=True, indent=1) + "\n"


def save_world(spec: WorldSpec, path: str | os.PathLike) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(dumps_world(spec))
    os.replace(tmp, path)
    return path


# ----------------------------------------------------------------------------- validation

def _fail(where: str, msg: str) -> WorldSpecError:
    return WorldSpecError(f"{where}: {msg}")


def _num_list(where: str, value: Any, n: int | None = None, what: str = "numbers") -> list[float]:
    if not isinstance(value, (list, tuple)) or (n is not None and len(value) != n) or not all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value
    ):
        size = f"{n} " if n is not None else ""
        raise _fail(where, f"expected a list of {size}{what}, got {json.dumps(value)[:60]}")
    return [float(v) for v in value]


def _points(where: str, value: Any, min_points: int) -> list[list[float]]:
    if not isinstance(value, list) or len(value) < min_points:
        raise _fail(where, f"expected a list of at least {min_points} [x, y] points")
    return [_num_list(f"{where}[{i}]", p, 2) for i, p in enumerate(value)]


def _positive(where: str, value: Any) -> float:
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not value > 0:
        raise _fail(where, f"expected a positive number, got {json.dumps(value)}")
    return float(value)


def _require(where: str, d: Any, key: str) -> Any:
    if not isinstance(d, dict):
        raise _fail(where, "expected an object")
    if key not in d:
        raise _fail(where, f"missing field {key!r}")
    return d[key]


def _check_zone(where: str, z: Any) -> None:
    cls = _require(where, z, "class")
    if cls not in TERRAIN_CLASSES:
        raise _fail(where, f"unknown terrain class {cls!r} (known: {', '.join(TERRAIN_CLASSES)})")
    shape = _require(where, z, "shape")
    if shape not in ZONE_SHAPES:
        raise _fail(where, f"unknown zone shape {shape!r} (known: {', '.join(ZONE_SHAPES)})")
    if shape == "circle":
        _num_list(f"{where}.center", _require(where, z, "center"), 2)
        _positive(f"{where}.radius", _require(where, z, "radius"))
    elif shape == "rect":
        _num_list(f"{where}.center", _require(where, z, "center"), 2)
        size = _num_list(f"{where}.size", _require(where, z, "size"), 2)
        if min(size) <= 0:
            raise _fail(f"{where}.size", "sizes must be positive")
    elif shape == "polygon":
        _points(f"{where}.points", _require(where, z, "points"), 3)
    else:
        _points(f"{where}.points", _require(where, z, "points"), 2)
        _positive(f"{where}.width", _require(where, z, "width"))


def _check_mesh(where: str, name: str, entry: Any, base_dir: Path) -> None:
    if not isinstance(entry, dict) or (("file" in entry) == ("procedural" in entry)):
        raise _fail(where, "a mesh needs exactly one of 'file' or 'procedural'")
    if "procedural" in entry:
        if entry["procedural"] not in PROCEDURAL_MESHES:
            raise _fail(where, f"unknown procedural mesh {entry['procedural']!r} "
                               f"(known: {', '.join(PROCEDURAL_MESHES)})")
        if "params" in entry and not isinstance(entry["params"], dict):
            raise _fail(f"{where}.params", "expected an object")
        return
    rel = entry["file"]
    if not isinstance(rel, str) or not rel:
        raise _fail(f"{where}.file", "expected a relative path")
    if os.path.isabs(rel):
        raise _fail(f"{where}.file", f"mesh path {rel!r} must be relative to the world's folder")
    base = base_dir.resolve()
    target = (base / rel).resolve()
    if target != base and base not in target.parents:
        raise _fail(f"{where}.file", f"mesh path {rel!r} leaves the world's folder {str(base)!r}")
    if not target.is_file():
        raise _fail(f"{where}.file", f"mesh file {str(target)!r} does not exist")


def spec_from_dict(data: Any, base_dir: str | os.PathLike = ".", source: str = "world") -> WorldSpec:
    base_dir = Path(base_dir)
    if not isinstance(data, dict):
        raise _fail(source, "the top level must be a JSON object")
    version = data.get("schema_version")
    if version is None:
        raise _fail(source, "missing 'schema_version' (this is not a chungus-bullet world file?)")
    if version != SCHEMA_VERSION:
        raise _fail(source, f"unknown schema_version {version!r} (this build reads version {SCHEMA_VERSION})")
    for key in ("name", "kind", "seed", "bounds", "terrain", "meshes", "objects", "lighting", "tasks"):
        _require(source, data, key)
    if data["kind"] not in WORLD_KINDS:
        raise _fail(f"{source}.kind", f"unknown kind {data['kind']!r} (known: {', '.join(WORLD_KINDS)})")
    if not isinstance(data["seed"], int) or isinstance(data["seed"], bool) or data["seed"] < 0:
        raise _fail(f"{source}.seed", "expected a non-negative integer")
    bounds = _num_list(f"{source}.bounds", data["bounds"], 4)
    if not (bounds[2] > bounds[0] and bounds[3] > bounds[1]):
        raise _fail(f"{source}.bounds", "expected [xmin, ymin, xmax, ymax] with xmax > xmin, ymax > ymin")

    terrain = data["terrain"]
    base_cls = _require(f"{source}.terrain", terrain, "base")
    if base_cls not in TERRAIN_CLASSES:
        raise _fail(f"{source}.terrain.base", f"unknown terrain class {base_cls!r}")
    _positive(f"{source}.terrain.resolution", _require(f"{source}.terrain", terrain, "resolution"))
    zones = terrain.get("zones", [])
    if not isinstance(zones, list):
        raise _fail(f"{source}.terrain.zones", "expected a list")
    for i, z in enumerate(zones):
        _check_zone(f"{source}.terrain.zones[{i}]", z)

    meshes = data["meshes"]
    if not isinstance(meshes, dict):
        raise _fail(f"{source}.meshes", "expected an object of name -> mesh")
    for name, entry in meshes.items():
        _check_mesh(f"{source}.meshes.{name}", name, entry, base_dir)

    if not isinstance(data["objects"], list):
        raise _fail(f"{source}.objects", "expected a list")
    objects = []
    for i, o in enumerate(data["objects"]):
        where = f"{source}.objects[{i}]"
        cls = _require(where, o, "class")
        if cls not in OBJECT_CLASSES:
            raise _fail(where, f"unknown object class {cls!r} (known: {', '.join(OBJECT_CLASSES)})")
        mesh = _require(where, o, "mesh")
        if mesh not in meshes:
            raise _fail(where, f"mesh {mesh!r} is not in the world's 'meshes'")
        pose = _num_list(f"{where}.pose", _require(where, o, "pose"), 4)
        _inside(f"{where}.pose", pose[:2], bounds, OBJECT_MARGIN)
        scale = _positive(f"{where}.scale", o.get("scale", 1.0))
        if scale > MAX_SCALE:
            raise _fail(f"{where}.scale", f"expected at most {MAX_SCALE:g}, got {scale:g}")
        objects.append(WorldObject(cls, mesh, tuple(pose), scale))

    if not isinstance(data["lighting"], dict):
        raise _fail(f"{source}.lighting", "expected an object")

    if not isinstance(data["tasks"], list) or not data["tasks"]:
        raise _fail(f"{source}.tasks", "expected a non-empty list")
    tasks = []
    for i, t in enumerate(data["tasks"]):
        where = f"{source}.tasks[{i}]"
        name = _require(where, t, "name")
        if not isinstance(name, str) or not name:
            raise _fail(f"{where}.name", "expected a non-empty string")
        start = _num_list(f"{where}.start", _require(where, t, "start"), 3)
        wps = _points(f"{where}.waypoints", _require(where, t, "waypoints"), 1)
        _inside(f"{where}.start", start[:2], bounds, 0.0)
        for k, w in enumerate(wps):
            _inside(f"{where}.waypoints[{k}]", w, bounds, 0.0)
        tol = _positive(f"{where}.reach_tolerance", t.get("reach_tolerance", 1.0))
        tasks.append(Task(name, tuple(start), tuple(tuple(w) for w in wps), tol))

    return WorldSpec(
        name=str(data["name"]), kind=data["kind"], seed=int(data["seed"]), bounds=tuple(bounds),
        terrain=terrain, meshes=meshes, objects=objects, lighting=data["lighting"], tasks=tasks,
        base_dir=base_dir,
    )


def load_world(path: str | os.PathLike) -> WorldSpec:
    """Load and validate a world file; every problem is one WorldSpecError line (exit 2)."""
    path = Path(path)
    if path.is_dir():
        raise WorldSpecError(f"{path}: is a folder, expected a world .json file")
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise WorldSpecError(f"{path}: no such world file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise WorldSpecError(f"{path}: cannot read ({exc.__class__.__name__})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise WorldSpecError(f"{path}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})") from None
    return spec_from_dict(data, base_dir=path.parent, source=str(path))


# ----------------------------------------------------------------------------- terrain raster

class TerrainMap:
    """Terrain classes rasterised on a world-aligned grid; the ground truth under any (x, y).

    `class_ids[i, j]` is the class of the cell whose centre is
    (xmin + (j + 0.5) * res, ymin + (i + 0.5) * res): row i grows with y, column j with x.
    """

    def __init__(self, spec: WorldSpec):
        import cv2

        self.resolution = float(spec.terrain["resolution"])
        self.xmin, self.ymin, self.xmax, self.ymax = spec.bounds
        self.width = int(math.ceil((self.xmax - self.xmin) / self.resolution))
        self.height = int(math.ceil((self.ymax - self.ymin) / self.resolution))
        ids = np.full((self.height, self.width), CLASSES[spec.terrain["base"]].id, dtype=np.uint8)
        for z in spec.terrain.get("zones", []):
            cid = CLASSES[z["class"]].id
            shape = z["shape"]
            if shape == "circle":
                c = self.to_cell_f(np.array(z["center"], float))
                r = z["radius"] / self.resolution
                cv2.circle(ids, (int(round(c[0] * 16)), int(round(c[1] * 16))), int(round(r * 16)),
                           int(cid), -1, lineType=cv2.LINE_8, shift=4)
            elif shape == "rect":
                cx, cy = z["center"]
                sx, sy = z["size"]
                yaw = z.get("yaw", 0.0)
                cs, sn = math.cos(yaw), math.sin(yaw)
                corners = np.array([[dx * cs - dy * sn + cx, dx * sn + dy * cs + cy]
                                    for dx, dy in ((-sx / 2, -sy / 2), (sx / 2, -sy / 2),
                                                   (sx / 2, sy / 2), (-sx / 2, sy / 2))])
                self._fill_poly(ids, corners, cid)
            elif shape == "polygon":
                self._fill_poly(ids, np.array(z["points"], float), cid)
            else:
                pts = (self.to_cell_f(np.array(z["points"], float)) * 16).round().astype(np.int32)
                thick = max(1, int(round(z["width"] / self.resolution)))
                cv2.polylines(ids, [pts.reshape(-1, 1, 2)], False, int(cid), thickness=thick,
                              lineType=cv2.LINE_8, shift=4)
        self.class_ids = ids

    def to_cell_f(self, xy: np.ndarray) -> np.ndarray:
        """World (x, y) -> continuous cell coordinates (col, row) with cell centres at +0.5."""
        xy = np.asarray(xy, float)
        return np.stack([(xy[..., 0] - self.xmin) / self.resolution - 0.5,
                         (xy[..., 1] - self.ymin) / self.resolution - 0.5], axis=-1)

    def _fill_poly(self, ids: np.ndarray, pts: np.ndarray, cid: int) -> None:
        import cv2

        cells = (self.to_cell_f(pts) * 16).round().astype(np.int32)
        cv2.fillPoly(ids, [cells.reshape(-1, 1, 2)], int(cid), lineType=cv2.LINE_8, shift=4)

    def class_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Class id of the terrain under world points (any shape); outside the bounds: the edge cell."""
        if isinstance(x, (float, int)) and isinstance(y, (float, int)):   # Python floats, np.float64
            fx, fy = (float(x) - self.xmin) / self.resolution, (float(y) - self.ymin) / self.resolution
            if math.isfinite(fx) and math.isfinite(fy):     # one point (traction, every physics step):
                j = min(max(int(fx), 0), self.width - 1)     # int() truncates like astype(int64)
                i = min(max(int(fy), 0), self.height - 1)
                return self.class_ids[i, j]
        j = np.clip(((np.asarray(x) - self.xmin) / self.resolution).astype(np.int64), 0, self.width - 1)
        i = np.clip(((np.asarray(y) - self.ymin) / self.resolution).astype(np.int64), 0, self.height - 1)
        return self.class_ids[i, j]

    def traversability_grid(self) -> np.ndarray:
        from .classes import traversability_lut

        return np.asarray(traversability_lut(), np.float32)[self.class_ids]


OBJECT_MARGIN = 10.0      # [m] an object's centre may lie this far outside the bounds (scenery at the edge)
MAX_SCALE = 100.0         # the largest object scale a world may ask for


def _inside(where: str, xy, bounds, margin: float) -> None:
    """A point (x, y) within the world's bounds (+ margin), or one error naming it."""
    x, y = float(xy[0]), float(xy[1])
    xmin, ymin, xmax, ymax = bounds
    if not (xmin - margin <= x <= xmax + margin and ymin - margin <= y <= ymax + margin):
        raise _fail(where, f"({x:g}, {y:g}) lies outside the world's bounds [{xmin:g}, {ymin:g}, {xmax:g}, {ymax:g}]"
                    + (f" (+{margin:g} m)" if margin else ""))
