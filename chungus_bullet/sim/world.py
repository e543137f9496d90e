"""Build a world spec into a pybullet client: textured ground tiles and instanced static objects.

    handle = build_world(client_id, spec)            # cache_dir: $CHUNGUS_CACHE or ~/.cache/chungus_bullet
    handle.body_class[uid]     # class name of every body ("ground" for ground tiles)
    handle.ground_uids         # ground tile bodies (the first one carries the ground collision box)
    handle.passable_uids       # grass patches: rays hit them, the robot should not collide with them
    handle.terrain             # TerrainMap of the spec (ground truth under any x, y)

Meshes and ground textures are written once to a cache folder keyed by a content hash
(OBJ + MTL + PNG, which both pybullet renderers load with their texture); a second load of the
same world only reads files. Each mesh (at each scale it is used with) becomes one visual and one
collision shape, shared by all its bodies.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import pickle
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from . import meshes as M
from . import textures as T
from .classes import CLASSES
from .meshparts import entry_key
from .worldspec import TerrainMap, WorldSpec


def _code_version() -> str:
    """Hash of the asset-making code: a change to meshes/textures/world never reuses stale files."""
    h = hashlib.sha256()
    here = Path(__file__).resolve().parent
    for name in ("meshparts.py", "meshes.py", "texnoise.py", "textures.py", "world.py"):
        try:
            h.update((here / name).read_bytes())
        except OSError:
            h.update(name.encode())
    return h.hexdigest()[:10]


BUILD_VERSION = f"world-{_code_version()}"     # cache folder for the generated assets
TILE_SIZE = 10.0                # [m] target ground tile edge
TILE_TEXELS = 512               # texels per ground tile edge
GROUND_THICKNESS = 0.5          # [m] ground collision box below z = 0
WARP_AMPLITUDE = 0.05           # [m] texture-only wobble of terrain class borders


@dataclass
class WorldHandle:
    client_id: int
    spec: WorldSpec
    terrain: TerrainMap
    body_class: dict[int, str] = field(default_factory=dict)
    ground_uids: list[int] = field(default_factory=list)
    passable_uids: list[int] = field(default_factory=list)
    object_uids: list[int] = field(default_factory=list)      # aligned with spec.objects
    solid_uids: list[int] = field(default_factory=list)
    cache_dir: Path | None = None

    def class_id(self, uid: int) -> int | None:
        """Class id of an object body (None for ground tiles and unknown uids)."""
        name = self.body_class.get(uid)
        return CLASSES[name].id if name in CLASSES else None


def default_cache_dir() -> Path:
    env = os.environ.get("CHUNGUS_CACHE")
    if env:
        return Path(env)
    home = Path.home() / ".cache" / "chungus_bullet"
    try:
        home.mkdir(parents=True, exist_ok=True)
        return home
    except OSError:
        return Path(tempfile.gettempdir()) / "chungus_bullet_cache"


def _hash(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def _write_png(path: Path, rgb: np.ndarray) -> None:
    """PNG, or JPEG (quality 92: fast to encode, both renderers load it) for a .jpg path."""
    if path.suffix == ".jpg":
        ok, buf = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 92])
    else:
        ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        raise OSError(f"cannot encode {path}")
    _atomic_write_bytes(path, buf.tobytes())


def write_obj(path: Path, vertices: np.ndarray, faces: np.ndarray, uv: np.ndarray, texture_name: str) -> None:
    """OBJ + MTL (same stem) with one material whose map_Kd is `texture_name` (same folder)."""
    mtl = path.with_suffix(".mtl")
    _atomic_write_bytes(mtl, (f"newmtl m0\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\nNs 1\nmap_Kd {texture_name}\n").encode())
    lines = [f"mtllib {mtl.name}", "usemtl m0"]
    lines += [f"v {x:.5f} {y:.5f} {z:.5f}" for x, y, z in np.asarray(vertices, float)]
    lines += [f"vt {u:.5f} {v:.5f}" for u, v in np.asarray(uv, float)]
    f1 = np.asarray(faces, np.int64) + 1
    lines += [f"f {a}/{a} {b}/{b} {c}/{c}" for a, b, c in f1]
    _atomic_write_bytes(path, ("\n".join(lines) + "\n").encode())


# ----------------------------------------------------------------------------- mesh assets

@dataclass
class CachedMesh:
    obj_path: Path
    collision: list
    passable: bool
    footprint: np.ndarray
    piece_footprints: list


def mesh_asset_files(entry: dict, cache_dir: Path, name: str = "", base_dir: Path | None = None) -> CachedMesh:
    """Build (or read from the cache) a mesh entry's OBJ/MTL/PNG and its collision pieces."""
    if "procedural" in entry:
        key = entry_key(entry)
        src = None
    else:
        src = (Path(base_dir or ".") / entry["file"]).resolve()
        key = _hash({"file": str(src), "mtime": src.stat().st_mtime_ns, "size": src.stat().st_size})
    folder = cache_dir / BUILD_VERSION / "meshes"
    folder.mkdir(parents=True, exist_ok=True)
    obj = folder / f"{key}.obj"
    meta = folder / f"{key}.pkl"
    if obj.exists() and meta.exists():
        try:
            with open(meta, "rb") as fh:
                return pickle.load(fh)
        except Exception:
            pass
    asset = M.build_mesh(entry) if src is None else M.load_file_mesh(src)
    _write_png(folder / f"{key}.png", asset.texture)
    write_obj(obj, asset.mesh.vertices, asset.mesh.faces, asset.uv, f"{key}.png")
    cm = CachedMesh(obj, asset.collision, asset.passable, asset.footprint(), asset.piece_footprints())
    _atomic_write_bytes(meta, pickle.dumps(cm))
    return cm


# ----------------------------------------------------------------------------- ground

def ground_key(spec: WorldSpec) -> str:
    key = {"v": BUILD_VERSION, "bounds": list(spec.bounds), "terrain": spec.terrain, "seed": spec.seed,
           "tile": [TILE_SIZE, TILE_TEXELS]}
    if spec.lighting.get("night", False):
        key["night"] = True            # night ground looks different (textures.NIGHT_GROUND)
    return _hash(key)


def tile_grid(spec: WorldSpec) -> tuple[int, int, float, float]:
    xmin, ymin, xmax, ymax = spec.bounds
    nx = max(1, int(math.ceil((xmax - xmin) / TILE_SIZE - 1e-6)))
    ny = max(1, int(math.ceil((ymax - ymin) / TILE_SIZE - 1e-6)))
    return nx, ny, (xmax - xmin) / nx, (ymax - ymin) / ny


def _bilinear(field: np.ndarray, fx: np.ndarray, fy: np.ndarray) -> np.ndarray:
    """Sample a periodic 2D field at fractional (col, row) coordinates."""
    h, w = field.shape
    return cv2.remap(field.astype(np.float32), (fx % w).astype(np.float32), (fy % h).astype(np.float32),
                     cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)


def _field_tile(field: np.ndarray, x0: float, y1: float, tw: float, th: float, period: float, n: int) -> np.ndarray:
    """A periodic noise field (one cell = `period` metres) sampled over a tile at n x n texels
    (row 0 = the tile's +y edge): bilinear on a coarse grid, then resized."""
    m = 65
    xs = (x0 + np.linspace(0, tw, m)) / period
    ys = (y1 - np.linspace(0, th, m)) / period
    X, Y = np.meshgrid(xs, ys)
    coarse = _bilinear(field, X, Y)
    return cv2.resize(coarse, (n, n), interpolation=cv2.INTER_LINEAR)


def paint_ground(spec: WorldSpec, terrain: TerrainMap, ix: int, iy: int,
                 palette: dict[int, np.ndarray], fields: dict[str, np.ndarray]) -> np.ndarray:
    """RGB texture (TILE_TEXELS^2) of ground tile (ix, iy): row 0 is the tile's +y edge."""
    nx, ny, tw, th = tile_grid(spec)
    xmin, ymin = spec.bounds[0], spec.bounds[1]
    x0, y0 = xmin + ix * tw, ymin + iy * th
    n = TILE_TEXELS
    # texel k sits at k / (n - 1) of the tile (UVs are inset by half a texel), so the edge texels
    # of neighbouring tiles sample the same world line: no seams
    xs = x0 + np.arange(n) * (tw / (n - 1))
    ys = y0 + th - np.arange(n) * (th / (n - 1))
    X, Y = np.meshgrid(xs, ys)
    # texture-only border wobble
    wx = _field_tile(fields["warp_x"], x0, y0 + th, tw, th, 0.25, n) * WARP_AMPLITUDE
    wy = _field_tile(fields["warp_y"], x0, y0 + th, tw, th, 0.25, n) * WARP_AMPLITUDE
    cls = terrain.class_at(X + wx, Y + wy)
    # material texel indices (world-anchored so tiles join seamlessly)
    ti = np.floor(-ys / T.GROUND_TEXEL).astype(np.int64)
    tj = np.floor(xs / T.GROUND_TEXEL).astype(np.int64)
    out = np.empty((n, n, 3), np.float32)
    ids = np.unique(cls)
    for cid in ids:
        tex = palette[int(cid)]
        s = tex.shape[0]
        full = np.take(np.take(tex, ti % s, axis=0), tj % s, axis=1)
        if len(ids) == 1:
            out[:] = full
        else:
            np.copyto(out, full, where=(cls == cid)[..., None])
    # large-scale brightness and hue variation (breaks the material's period)
    lf = _field_tile(fields["tint"], x0, y0 + th, tw, th, 2.0, n)
    hue = _field_tile(fields["hue"], x0, y0 + th, tw, th, 3.0, n)
    out *= (1.0 + 0.10 * lf)[..., None]
    out[..., 0] *= 1.0 + 0.03 * hue
    out[..., 2] *= 1.0 - 0.03 * hue
    # painted markings (texture only), grouped by colour and width: one mask per group
    groups: dict[tuple, list[np.ndarray]] = {}
    for mk in spec.terrain.get("markings", []):
        pts = np.asarray(mk.get("points", []), float)
        if len(pts) < 2:
            continue
        width = float(mk.get("width", 0.1))
        px = np.stack([(pts[:, 0] - x0) / tw * (n - 1), (y0 + th - pts[:, 1]) / th * (n - 1)], -1)
        lo, hi = px.min(0), px.max(0)
        pad = width / tw * n + 2
        if hi[0] < -pad or lo[0] > n + pad or hi[1] < -pad or lo[1] > n + pad:
            continue
        col = np.asarray(mk.get("color", (0.9, 0.9, 0.85)), float)
        col = col * 255.0 if col.max() <= 1.0 else col
        key = (tuple(np.round(col, 3)), max(1, int(round(width / tw * n))), bool(mk.get("closed", False)))
        groups.setdefault(key, []).append((px * 16).round().astype(np.int32).reshape(-1, 1, 2))
    if groups:
        wear = 0.75 + 0.25 * np.clip(_field_tile(fields["wear"], x0, y0 + th, tw, th, 0.08, n), -1, 1)
        for (col, thick, closed), polys in groups.items():
            mask = np.zeros((n, n), np.uint8)
            cv2.polylines(mask, polys, closed, 255, thick, cv2.LINE_AA, 4)
            ys_, xs_ = np.nonzero(mask.any(1))[0], np.nonzero(mask.any(0))[0]
            if not len(ys_):
                continue
            r0, r1, c0, c1 = ys_[0], ys_[-1] + 1, xs_[0], xs_[-1] + 1     # blend only the lines' box
            a = (mask[r0:r1, c0:c1].astype(np.float32) / 255.0) * wear[r0:r1, c0:c1]
            c = np.asarray(col, np.float32)[None, None, :] * (0.9 + 0.1 * lf[r0:r1, c0:c1, None])
            win = out[r0:r1, c0:c1]
            win += a[..., None] * (c - win)
    return np.clip(out, 0, 255).astype(np.uint8)


def ground_files(spec: WorldSpec, terrain: TerrainMap, cache_dir: Path) -> list[tuple[Path, tuple[int, int]]]:
    """Write (or reuse) the ground tile OBJ/MTL/PNGs; returns [(obj_path, (ix, iy)), ...]."""
    key = ground_key(spec)
    folder = cache_dir / BUILD_VERSION / "ground" / key
    nx, ny, tw, th = tile_grid(spec)
    out = [(folder / f"tile_{ix}_{iy}.obj", (ix, iy)) for iy in range(ny) for ix in range(nx)]
    done = folder / "done"
    if done.exists():
        return out
    folder.mkdir(parents=True, exist_ok=True)
    from ..seeding import SeedTree

    rngs = SeedTree(spec.seed)
    palette = {}
    for name in {terrain_name for terrain_name in _terrain_names(spec)}:
        palette[CLASSES[name].id] = T.material(name, 256, ground_material_seed(spec, name),
                                               night=bool(spec.lighting.get("night", False)))
    fields = {}
    for nm, shape in (("warp_x", 64), ("warp_y", 64), ("tint", 64), ("hue", 64), ("wear", 128)):
        fields[nm] = T.periodic_noise((shape, shape), rngs.generator(f"ground/field/{nm}"), beta=2.5
                                      if nm != "wear" else 1.0).astype(np.float32)
    xmin, ymin = spec.bounds[0], spec.bounds[1]
    for obj, (ix, iy) in out:
        img = paint_ground(spec, terrain, ix, iy, palette, fields)
        png = obj.with_suffix(".jpg")
        _write_png(png, img)
        x0, y0 = xmin + ix * tw, ymin + iy * th
        V = np.array([[x0, y0, 0.0], [x0 + tw, y0, 0.0], [x0 + tw, y0 + th, 0.0], [x0, y0 + th, 0.0]])
        e = 0.5 / TILE_TEXELS          # texel centres at the edges: no bleeding across tiles
        UV = np.array([[e, e], [1 - e, e], [1 - e, 1 - e], [e, 1 - e]], float)
        write_obj(obj, V, np.array([[0, 1, 2], [0, 2, 3]]), UV, png.name)
    _atomic_write_bytes(done, b"ok\n")
    return out


def ground_material_seed(spec: WorldSpec, name: str) -> int:
    from ..seeding import SeedTree

    return SeedTree(spec.seed).int_seed(f"ground/{name}") % (1 << 30)


def _terrain_names(spec: WorldSpec) -> list[str]:
    names = [spec.terrain["base"]] + [z["class"] for z in spec.terrain.get("zones", [])]
    return sorted(set(names))


# ----------------------------------------------------------------------------- build

def _collision_shape(p, cid: int, pieces: list, scale: float) -> int:
    if not pieces:
        return -1
    s = float(scale)
    if len(pieces) == 1:
        pc = pieces[0]
        if pc.kind == "box":
            q = p.getQuaternionFromEuler([0, 0, pc.yaw])
            return p.createCollisionShape(p.GEOM_BOX, halfExtents=[h * s for h in pc.half_extents],
                                          collisionFramePosition=[v * s for v in pc.pos],
                                          collisionFrameOrientation=q, physicsClientId=cid)
        if pc.kind == "cylinder":
            return p.createCollisionShape(p.GEOM_CYLINDER, radius=pc.radius * s, height=pc.height * s,
                                          collisionFramePosition=[v * s for v in pc.pos], physicsClientId=cid)
        if pc.kind == "hull":
            return p.createCollisionShape(p.GEOM_MESH, vertices=(np.asarray(pc.vertices) * s).tolist(),
                                          physicsClientId=cid)
        if pc.kind == "concave":
            return p.createCollisionShape(p.GEOM_MESH, vertices=(np.asarray(pc.vertices) * s).tolist(),
                                          indices=np.asarray(pc.faces, np.int64).reshape(-1).tolist(),
                                          flags=p.GEOM_FORCE_CONCAVE_TRIMESH, physicsClientId=cid)
    pts = np.vstack([pc.points() for pc in pieces]) * s
    return p.createCollisionShape(p.GEOM_MESH, vertices=pts.tolist(), physicsClientId=cid)


def build_world(client_id: int, spec: WorldSpec, cache_dir: str | os.PathLike | None = None) -> WorldHandle:
    """Create every static body of `spec` in pybullet client `client_id`."""
    import pybullet as p

    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    cache.mkdir(parents=True, exist_ok=True)
    T.DISK_CACHE = cache / BUILD_VERSION / "materials"      # painted materials, shared by worlds
    terrain = TerrainMap(spec)
    handle = WorldHandle(client_id=client_id, spec=spec, terrain=terrain, cache_dir=cache)

    # ground: textured tiles; the first tile also carries one collision box under the whole world
    xmin, ymin, xmax, ymax = spec.bounds
    margin = 20.0
    half = [(xmax - xmin) / 2 + margin, (ymax - ymin) / 2 + margin, GROUND_THICKNESS / 2]
    centre = [(xmin + xmax) / 2, (ymin + ymax) / 2, -GROUND_THICKNESS / 2]
    ground_col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, collisionFramePosition=centre,
                                        physicsClientId=client_id)
    for k, (obj, _) in enumerate(ground_files(spec, terrain, cache)):
        vis = p.createVisualShape(p.GEOM_MESH, fileName=str(obj), physicsClientId=client_id)
        uid = p.createMultiBody(0, ground_col if k == 0 else -1, vis, [0, 0, 0], physicsClientId=client_id)
        handle.ground_uids.append(uid)
        handle.body_class[uid] = "ground"
    # a skirt outside the bounds (the tiles end there): one plain textured quad per side
    _skirt(p, client_id, spec, handle, cache)
    p.changeDynamics(handle.ground_uids[0], -1, lateralFriction=1.0, physicsClientId=client_id)

    # objects: one visual + one collision shape per (mesh, scale)
    shapes: dict[tuple[str, float], tuple[int, int, bool]] = {}
    assets: dict[str, CachedMesh] = {}
    for obj in spec.objects:
        key = (obj.mesh, round(float(obj.scale), 6))
        if key not in shapes:
            if obj.mesh not in assets:
                assets[obj.mesh] = mesh_asset_files(spec.meshes[obj.mesh], cache, obj.mesh, spec.base_dir)
            cm = assets[obj.mesh]
            vis = p.createVisualShape(p.GEOM_MESH, fileName=str(cm.obj_path), meshScale=[obj.scale] * 3,
                                      physicsClientId=client_id)
            col = _collision_shape(p, client_id, cm.collision, obj.scale)
            shapes[key] = (vis, col, cm.passable or not CLASSES[obj.cls].solid)
        vis, col, passable = shapes[key]
        x, y, z, yaw = obj.pose
        uid = p.createMultiBody(0, col, vis, [x, y, z], p.getQuaternionFromEuler([0, 0, yaw]),
                                physicsClientId=client_id)
        handle.body_class[uid] = obj.cls
        handle.object_uids.append(uid)
        if passable:
            handle.passable_uids.append(uid)
        else:
            handle.solid_uids.append(uid)
    return handle


def _skirt(p, cid: int, spec: WorldSpec, handle: WorldHandle, cache: Path) -> None:
    """Ground outside the world's bounds (seen at the horizon): the base material, coarser."""
    base = spec.terrain["base"]
    folder = cache / BUILD_VERSION / "skirt"
    folder.mkdir(parents=True, exist_ok=True)
    seed = ground_material_seed(spec, base)
    png = folder / f"{base}_{seed}.png"
    if not png.exists():
        _write_png(png, T.material(base, 256, seed))
    xmin, ymin, xmax, ymax = spec.bounds
    m = 60.0
    rects = [(xmin - m, ymin - m, xmax + m, ymin), (xmin - m, ymax, xmax + m, ymax + m),
             (xmin - m, ymin, xmin, ymax), (xmax, ymin, xmax + m, ymax)]
    for k, (a, b, c, d) in enumerate(rects):
        obj = folder / f"skirt_{_hash([spec.bounds, base, seed])}_{k}.obj"
        if not obj.exists():
            V = np.array([[a, b, -0.002], [c, b, -0.002], [c, d, -0.002], [a, d, -0.002]])
            rep = 5.12
            UV = np.array([[a, b], [c, b], [c, d], [a, d]]) / rep
            UV -= np.floor(UV.min(0))
            write_obj(obj, V, np.array([[0, 1, 2], [0, 2, 3]]), UV, png.name)
        vis = p.createVisualShape(p.GEOM_MESH, fileName=str(obj), physicsClientId=cid)
        uid = p.createMultiBody(0, -1, vis, [0, 0, 0], physicsClientId=cid)
        handle.ground_uids.append(uid)
        handle.body_class[uid] = "ground"
