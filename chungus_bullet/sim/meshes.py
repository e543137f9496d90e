"""Procedural meshes (trimesh) for every name in `worldspec.PROCEDURAL_MESHES`.

    asset = build_mesh({"procedural": "tree", "seed": 7, "params": {"kind": "pine"}})
    asset.mesh        # trimesh.Trimesh in the object's frame (z up, base at z = 0), with UVs
    asset.texture     # RGB uint8 atlas the UVs point into (one image per mesh)
    asset.collision   # list of collision pieces (see `CollisionPiece`)
    asset.footprint() # (N, 2) convex footprint of the solid part near the ground

Every builder is deterministic from the entry's `seed` and `params` (no global RNG). Parts of a
mesh (trunk, canopy, wheels, glass...) get their own material; the materials of one mesh are
packed side by side into one texture atlas, so a mesh is one OBJ with one texture (what pybullet
renders reliably, instanced by many bodies).
"""
from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import trimesh

from . import textures
from .meshparts import ATLAS_CELL, CollisionPiece, MeshAsset, Parts, blob, box, frustum, param, rotate

ROCK_MAX_HEIGHT = 0.36   # [m] rocks stay under the 2D LiDAR's scan plane (~0.40 m)


# ----------------------------------------------------------------------------- builders

TREE_KINDS = ("oak", "pine", "birch", "maple")


def _tree(seed: int, params: dict) -> MeshAsset:
    rng = np.random.default_rng(seed)
    kind = params.get("kind", TREE_KINDS[seed % len(TREE_KINDS)])
    if kind not in TREE_KINDS:
        raise ValueError(f"unknown tree kind {kind!r} (known: {', '.join(TREE_KINDS)})")
    P = Parts(seed)
    height = param(params, "height", {"oak": 7.0, "pine": 9.0, "birch": 8.0, "maple": 6.5}[kind])
    height *= rng.uniform(0.9, 1.1)
    r_trunk = param(params, "trunk_radius", {"oak": 0.22, "pine": 0.18, "birch": 0.12, "maple": 0.2}[kind])
    bark = {"oak": "bark", "pine": "pine_bark", "birch": "birch_bark", "maple": "bark"}[kind]
    if kind == "pine":
        trunk_h = height * 0.95
        V, F, UV = frustum(r_trunk * 1.15, r_trunk * 0.3, trunk_h, 8, -0.1, rng=rng, wobble=0.04, rings=2)
        P.add(V, F, UV, bark)
        tiers = int(rng.integers(3, 5))
        z = height * 0.22
        for k in range(tiers):
            frac = k / tiers
            rad = (1.0 - 0.75 * frac) * param(params, "canopy_radius", 1.8) * rng.uniform(0.9, 1.1)
            th = (height - z) / (tiers - k) * 1.6
            V, F, UV = frustum(rad, 0.05, th, 9, z, caps=False, rng=rng, wobble=0.08, rings=2)
            P.add(V, F, UV, "needles")
            # underside: a shallow cone closing the tier from below
            V, F, UV = frustum(rad, rad * 0.15, 0.25, 9, z - 0.05, caps=False, rng=rng, wobble=0.05)
            P.add(V, F[:, ::-1], UV, "needles")
            z += th * 0.5
    else:
        trunk_h = height * (0.55 if kind != "birch" else 0.75)
        V, F, UV = frustum(r_trunk * 1.2, r_trunk * 0.7, trunk_h, 8, -0.1, rng=rng, wobble=0.05, rings=2)
        P.add(V, F, UV, bark)
        leaves = {"oak": "leaves", "birch": "leaves", "maple": "autumn_leaves"}[kind]
        if kind == "oak" and rng.random() < 0.4:
            leaves = "dark_leaves"
        crown_r = param(params, "canopy_radius", {"oak": 2.4, "birch": 1.4, "maple": 2.0}[kind])
        n_blobs = int(rng.integers(2, 5))
        for _ in range(n_blobs):
            a = rng.uniform(0, 2 * math.pi)
            off = rng.uniform(0.0, 0.6) * crown_r
            cz = trunk_h + rng.uniform(0.2, 0.9) * (height - trunk_h) * 0.6
            rr = crown_r * rng.uniform(0.6, 0.85)
            rz = rr * (1.4 if kind == "birch" else rng.uniform(0.7, 0.95))
            V, F, UV = blob((rr, rr, rz), 9, rng, 0.25, (off * math.cos(a), off * math.sin(a), cz))
            P.add(V, F, UV, leaves)
            # a branch from the trunk top towards the blob
            if off > 0.2 * crown_r:
                ln = math.hypot(off, cz - trunk_h * 0.85)
                V, F, UV = frustum(r_trunk * 0.45, r_trunk * 0.2, ln, 6, 0, caps=False)
                tilt = math.atan2(off, cz - trunk_h * 0.85)
                V = rotate(rotate(V, "y", tilt), "z", a) + np.array([0, 0, trunk_h * 0.85])
                P.add(V, F, UV, bark)
    # roots flare: a low wide frustum
    V, F, UV = frustum(r_trunk * 1.9, r_trunk * 1.1, 0.35, 8, -0.05, caps=False, rng=rng, wobble=0.1)
    P.add(V, F, UV, bark)
    coll = [CollisionPiece("cylinder", pos=(0, 0, 1.5), radius=r_trunk * 1.25, height=3.0)]
    return P.build("tree", coll)


def _rock(seed: int, params: dict) -> MeshAsset:
    rng = np.random.default_rng(seed)
    P = Parts(seed)
    r = param(params, "radius", 0.4) * rng.uniform(0.85, 1.15)
    h = param(params, "height", 0.3)
    mat = params.get("material", ["rock", "granite", "sandstone"][seed % 3])
    sink = 0.25 * h
    V, F, UV = blob((r, r * rng.uniform(0.6, 1.0), h + sink), 16, rng, 0.28,
                     (0, 0, -sink), flatten_bottom=-sink, lumps=4)
    # keep the top under the 2D LiDAR's scan plane whatever the noise did (a "low obstacle")
    top = min(1.2 * h, ROCK_MAX_HEIGHT)
    if V[:, 2].max() > top:
        V[:, 2] = np.where(V[:, 2] > 0, V[:, 2] * (top / V[:, 2].max()), V[:, 2])
    P.add(V, F, UV, mat)
    hull = V[V[:, 2] >= -sink - 1e-9]
    return P.build("rock", [CollisionPiece("hull", vertices=np.unique(np.round(hull, 6), axis=0))])


def _log(seed: int, params: dict) -> MeshAsset:
    rng = np.random.default_rng(seed)
    P = Parts(seed)
    L = param(params, "length", 2.5) * rng.uniform(0.85, 1.15)
    r = param(params, "radius", 0.15) * rng.uniform(0.9, 1.1)
    V, F, UV = frustum(r * 1.08, r * 0.92, L, 12, -L / 2, caps=False, rng=rng, wobble=0.04, rings=4)
    V = rotate(V, "y", math.pi / 2) + np.array([0, 0, r * 0.95])
    P.add(V, F, UV, "log_bark")
    for sgn, rr in ((-1, r * 1.08), (1, r * 0.92)):
        a = np.linspace(0, 2 * math.pi, 13)[:-1]
        cV = np.vstack([[0, 0, 0], np.c_[np.zeros(12), rr * np.cos(a), rr * np.sin(a)]])
        cV[:, 0] = sgn * L / 2
        cV[:, 2] += r * 0.95
        cUV = np.vstack([[0.5, 0.5], np.c_[0.5 + 0.5 * np.cos(a), 0.5 + 0.5 * np.sin(a)]])
        cF = np.array([[0, 1 + j, 1 + (j + 1) % 12] for j in range(12)])
        P.add(cV, cF if sgn > 0 else cF[:, ::-1], cUV, "wood")
    # a broken branch stub
    if rng.random() < 0.7:
        V, F, UV = frustum(r * 0.3, r * 0.15, r * 2.2, 6, 0)
        tilt = rng.uniform(1.05, 1.35) * (1 if rng.random() < 0.5 else -1)     # mostly sideways
        V = rotate(V, "x", tilt) + np.array([rng.uniform(-L / 3, L / 3), 0, r * 0.95])
        P.add(V, F, UV, "log_bark")
    pts = np.array([[x, y, z] for x in (-L / 2, L / 2) for y in (-r, r) for z in (0, 2 * r * 0.95)])
    return P.build("log", [CollisionPiece("hull", vertices=pts)])


def _bush(seed: int, params: dict) -> MeshAsset:
    rng = np.random.default_rng(seed)
    P = Parts(seed)
    r = param(params, "radius", 0.7) * rng.uniform(0.85, 1.15)
    h = param(params, "height", 0.9)
    pts = []
    for k in range(int(rng.integers(3, 6))):
        a = rng.uniform(0, 2 * math.pi)
        off = rng.uniform(0, 0.45) * r
        rr = r * rng.uniform(0.5, 0.75)
        rz = h * rng.uniform(0.45, 0.6)
        c = (off * math.cos(a), off * math.sin(a), rz * 0.8)
        V, F, UV = blob((rr, rr, rz), 10, rng, 0.3, c, flatten_bottom=0.0)
        P.add(V, F, UV, "bush_leaves" if k % 2 == 0 else "dark_leaves")
        pts.append(V)
    pts = np.vstack(pts)
    return P.build("bush", [CollisionPiece("hull", vertices=_decimate_hull(pts))])


def _decimate_hull(pts: np.ndarray, keep: int = 256) -> np.ndarray:
    """Points for a convex-hull collision shape (pybullet builds the hull): the 2D-hull extremes
    of horizontal slices, so no scipy is needed and the point count stays small."""
    import cv2

    pts = np.unique(np.round(np.asarray(pts, float), 5), axis=0)
    if len(pts) <= keep:
        return pts
    z = pts[:, 2]
    out = []
    for lo, hi in zip(np.linspace(z.min(), z.max(), 9)[:-1], np.linspace(z.min(), z.max(), 9)[1:]):
        sl = pts[(z >= lo) & (z <= hi)]
        if len(sl) < 3:
            out.append(sl)
            continue
        idx = cv2.convexHull(sl[:, :2].astype(np.float32), returnPoints=False).reshape(-1)
        out.append(sl[idx])
    return np.vstack(out)


def _grass(seed: int, params: dict) -> MeshAsset:
    """A patch of grass tufts (one body for many tufts). params: size [sx, sy] (rect patch) or
    radius (disc), density [tufts / m^2], height [m]. One tuft when neither size nor radius."""
    rng = np.random.default_rng(seed)
    P = Parts(seed)
    h = param(params, "height", 0.8)
    density = param(params, "density", 3.0)
    if "size" in params:
        sx, sy = (float(v) for v in params["size"])
        n = max(1, int(round(sx * sy * density)))
        centers = np.c_[rng.uniform(-sx / 2, sx / 2, n), rng.uniform(-sy / 2, sy / 2, n)]
    elif "radius" in params:
        R = float(params["radius"])
        n = max(1, int(round(math.pi * R * R * density)))
        rr = R * np.sqrt(rng.random(n))
        aa = rng.uniform(0, 2 * math.pi, n)
        centers = np.c_[rr * np.cos(aa), rr * np.sin(aa)]
    else:
        centers = np.zeros((1, 2))
    blades = int(param(params, "blades", 7))
    allV, allF, allUV = [], [], []
    cV, cF = [], []          # collision: one 8-corner box per tuft
    base = 0
    for cx, cy in centers:
        th = h * rng.uniform(0.7, 1.2)
        tr = rng.uniform(0.12, 0.22)
        for _ in range(blades):
            a = rng.uniform(0, math.pi)
            ox, oy = rng.normal(0, tr * 0.4, 2)
            lean = rng.normal(0, 0.25)
            w = rng.uniform(0.1, 0.19)
            bh = th * rng.uniform(0.7, 1.0)
            ca, sa = math.cos(a), math.sin(a)
            # a crossed card: a tapered quad (4 verts) leaning outwards
            tipx, tipy = cx + ox + lean * bh * -sa * 0.3, cy + oy + lean * bh * ca * 0.3
            quad = np.array([
                [cx + ox - ca * w / 2, cy + oy - sa * w / 2, -0.02],
                [cx + ox + ca * w / 2, cy + oy + sa * w / 2, -0.02],
                [tipx + ca * w * 0.15, tipy + sa * w * 0.15, bh],
                [tipx - ca * w * 0.15, tipy - sa * w * 0.15, bh],
            ])
            u0 = rng.uniform(0, 0.8)
            allV.append(quad)
            allUV.append(np.array([[u0, 0], [u0 + 0.2, 0], [u0 + 0.2, 1], [u0, 1]]))
            allF.append(np.array([[0, 1, 2], [0, 2, 3], [0, 2, 1], [0, 3, 2]]) + base)
            base += 4
        # collision box per tuft (LiDAR sees a wall; the robot drives through)
        corner = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
        corner = corner * np.array([tr + 0.05, tr + 0.05, th / 2]) + np.array([cx, cy, th / 2])
        k = len(cV) * 8
        cV.append(corner)
        cF.append(np.array(_BOX8_FACES) + k)
    P.add(np.vstack(allV), np.vstack(allF), np.vstack(allUV), "dry_grass")
    coll = CollisionPiece("concave", vertices=np.vstack(cV), faces=np.vstack(cF))
    return P.build("grass_tuft", [coll], passable=True)


# faces of a box given as the 8 corners ordered x-major (x, y, z in {-1, 1})
_BOX8_FACES = [
    [0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
    [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3],
]


def _shelf(seed: int, params: dict) -> MeshAsset:
    rng = np.random.default_rng(seed)
    P = Parts(seed)
    L = param(params, "length", 6.0)
    D = param(params, "depth", 1.0)
    H = param(params, "height", 2.6)
    levels = int(param(params, "levels", 4))
    bays = max(1, int(round(L / 2.0)))
    up = 0.08
    for i in range(bays + 1):
        x = -L / 2 + i * L / bays
        for y in (-D / 2 + up / 2, D / 2 - up / 2):
            P.add(*box((up, up, H), (x, y, H / 2)), "shelf_blue")
    for k in range(levels):
        z = 0.12 + k * (H - 0.2) / (levels - 1 if levels > 1 else 1)
        for y in (-D / 2 + up / 2, D / 2 - up / 2):
            P.add(*box((L, 0.06, 0.12), (0, y, z)), "shelf_orange")
        P.add(*box((L, D - 0.1, 0.03), (0, 0, z + 0.045)), "old_wood")
        if k < levels - 1:
            # goods on this level: boxes, some missing
            for i in range(bays):
                x0 = -L / 2 + i * L / bays
                bw = L / bays
                for _ in range(int(rng.integers(0, 4))):
                    sx = rng.uniform(0.3, 0.6) * bw * 0.6
                    sz = rng.uniform(0.25, 0.5)
                    cx = x0 + rng.uniform(sx / 2 + 0.05, bw - sx / 2 - 0.05)
                    P.add(*box((sx, D * rng.uniform(0.5, 0.85), sz), (cx, 0, z + 0.06 + sz / 2)),
                          "cardboard")
    coll = [CollisionPiece("box", pos=(0, 0, H / 2), half_extents=(L / 2, D / 2, H / 2))]
    return P.build("shelf", coll)


def _pallet(seed: int, params: dict) -> MeshAsset:
    rng = np.random.default_rng(seed)
    P = Parts(seed)
    L, W = param(params, "length", 1.2), param(params, "width", 0.8)
    H = param(params, "height", 0.144)
    wood = "wood" if rng.random() < 0.6 else "old_wood"
    bh, th = 0.022, 0.022
    for y in np.linspace(-W / 2 + 0.05, W / 2 - 0.05, 3):
        P.add(*box((L, 0.1, bh), (0, y, bh / 2)), wood)                  # bottom boards
        for x in (-L / 2 + 0.05, 0.0, L / 2 - 0.05):
            P.add(*box((0.1, 0.1, H - bh - th), (x, y, bh + (H - bh - th) / 2)), wood)   # blocks
    n_top = 7
    for i in range(n_top):
        x = -L / 2 + (i + 0.5) * L / n_top
        P.add(*box((0.12, W, th), (x, 0, H - th / 2), float(rng.normal(0, 0.005))), wood)
    coll = [CollisionPiece("box", pos=(0, 0, H / 2), half_extents=(L / 2, W / 2, H / 2))]
    return P.build("pallet", coll)


def _boxes(seed: int, params: dict) -> MeshAsset:
    """A cardboard box or a small stack of them (params: size [sx, sy, sz], stack)."""
    rng = np.random.default_rng(seed)
    P = Parts(seed)
    sx, sy, sz = (float(v) for v in params.get("size", (0.6, 0.5, 0.5)))
    stack = int(param(params, "stack", 1))
    z = 0.0
    pts = []
    for k in range(stack):
        f = 1.0 if k == 0 else rng.uniform(0.7, 0.95)
        bx, by, bz = sx * f, sy * f, sz * rng.uniform(0.8, 1.0)
        yaw = rng.normal(0, 0.08) if k else 0.0
        V, F, UV = box((bx, by, bz), (rng.normal(0, 0.02) * k, rng.normal(0, 0.02) * k, z + bz / 2), yaw)
        P.add(V, F, UV, "cardboard")
        pts.append(V)
        z += bz
    return P.build("box", [CollisionPiece("hull", vertices=np.vstack(pts))])


CAR_COLOURS = ((170, 30, 28), (30, 60, 140), (210, 210, 212), (40, 40, 44), (120, 124, 130),
               (28, 90, 60), (200, 160, 40), (230, 230, 225))


def _car(seed: int, params: dict) -> MeshAsset:
    rng = np.random.default_rng(seed)
    P = Parts(seed)
    L = param(params, "length", 4.4) * rng.uniform(0.92, 1.08)
    W = param(params, "width", 1.8)
    H = param(params, "height", 1.45) * rng.uniform(0.95, 1.08)
    col = params.get("color") or CAR_COLOURS[int(rng.integers(len(CAR_COLOURS)))]
    paint = P.paint("paint", lambda: textures.car_paint(col, ATLAS_CELL, seed))
    clear = 0.16
    body_h = H * 0.42
    r_wheel = 0.32
    # lower body: a box with slanted nose/tail made as a hull-like prism
    prof = np.array([[-L / 2, clear + 0.1], [-L / 2 + 0.1, clear], [L / 2 - 0.1, clear], [L / 2, clear + 0.12],
                     [L / 2 - 0.05, clear + body_h], [-L / 2 + 0.05, clear + body_h]])
    V, F, UV = _prism(prof, W)
    P.add(V, F, UV, paint)
    # cabin with glass: trapezoid prism
    c0, c1 = -L * rng.uniform(0.28, 0.34), L * rng.uniform(0.14, 0.2)
    top = clear + H - 0.02
    cab = np.array([[c0 - 0.25, clear + body_h], [c1 + 0.45, clear + body_h], [c1, top], [c0 + 0.2, top]])
    V, F, UV = _prism(cab, W * 0.86)
    P.add(V, F, UV, "glass")
    # roof
    P.add(*box((c1 - c0 - 0.25, W * 0.84, 0.05), ((c0 + 0.2 + c1) / 2, 0, top)), paint)
    # wheels
    for x in (-L / 2 + 0.8, L / 2 - 0.8):
        for y in (-W / 2 + 0.12, W / 2 - 0.12):
            V, F, UV = frustum(r_wheel, r_wheel, 0.24, 12, -0.12)
            V = rotate(V, "x", math.pi / 2) + np.array([x, y, r_wheel])
            P.add(V, F, UV, "rubber")
    # lights
    for y in (-W / 2 + 0.25, W / 2 - 0.25):
        P.add(*box((0.04, 0.3, 0.1), (L / 2 - 0.03, y, clear + body_h * 0.75)), "lamp")
        P.add(*box((0.04, 0.3, 0.1), (-L / 2 + 0.03, y, clear + body_h * 0.8)), "safety_yellow")
    pts = np.array([[x, y, z] for x in (-L / 2, L / 2) for y in (-W / 2, W / 2) for z in (0.0, clear + body_h)])
    cab_pts = np.array([[x, y, z] for x in (c0, c1) for y in (-W * 0.43, W * 0.43) for z in (clear + body_h, top)])
    return P.build("car", [CollisionPiece("hull", vertices=np.vstack([pts, cab_pts]))])


def _prism(profile_xz: np.ndarray, width: float):
    """Extrude a convex (x, z) profile along y (centred); sides and caps with UVs."""
    prof = np.asarray(profile_xz, float)
    n = len(prof)
    V, F, UV = [], [], []
    xmin, xmax = prof[:, 0].min(), prof[:, 0].max()
    zmin, zmax = prof[:, 1].min(), prof[:, 1].max()
    for y in (-width / 2, width / 2):
        base = len(V)
        for x, z in prof:
            V.append((x, y, z))
            UV.append(((x - xmin) / (xmax - xmin + 1e-9), (z - zmin) / (zmax - zmin + 1e-9)))
        tri = [[base, base + i, base + i + 1] for i in range(1, n - 1)]
        F += tri if y > 0 else [t[::-1] for t in tri]
    for i in range(n):
        j = (i + 1) % n
        base = len(V)
        for (x, z), y in ((prof[i], -width / 2), (prof[j], -width / 2), (prof[j], width / 2), (prof[i], width / 2)):
            V.append((x, y, z))
        UV += [(0, 0), (1, 0), (1, 1), (0, 1)]
        F += [[base, base + 1, base + 2], [base, base + 2, base + 3]]
    V, F = np.array(V), np.array(F)
    # outward normals whichever way the profile runs: the renderer culls back faces, so an
    # inside-out prism shows the ground beneath it through its near side (a parking block's
    # near half read as ground in the depth and the class images)
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    if np.einsum("ij,ij->i", a, np.cross(b, c)).sum() < 0:
        F = F[:, ::-1]
    return V, F, np.array(UV)


def _parking_block(seed: int, params: dict) -> MeshAsset:
    P = Parts(seed)
    L = param(params, "length", 1.8)
    W = param(params, "width", 0.22)
    H = param(params, "height", 0.12)
    prof = np.array([[-W / 2, 0], [W / 2, 0], [W / 2 - 0.04, H], [-W / 2 + 0.04, H]])
    V, F, UV = _prism(prof, L)
    V = rotate(V[:, [0, 1, 2]], "z", math.pi / 2)
    # prism is along y; rotate so the block's length is along x
    P.add(V, F, UV, "curb_concrete" if params.get("paint", "yellow") != "yellow" else "safety_yellow")
    pts = np.array([[x, y, z] for x in (-L / 2, L / 2) for y in (-W / 2, W / 2) for z in (0, H)])
    return P.build("parking_block", [CollisionPiece("hull", vertices=pts)])


def _curb(seed: int, params: dict) -> MeshAsset:
    P = Parts(seed)
    L = param(params, "length", 4.0)
    W = param(params, "width", 0.3)
    H = param(params, "height", 0.15)
    n = max(1, int(round(L / 1.0)))
    for i in range(n):  # 1 m segments (visible joints, untiled texture per segment)
        x = -L / 2 + (i + 0.5) * L / n
        P.add(*box((L / n - 0.01, W, H), (x, 0, H / 2)), "curb_red" if params.get("paint", "red") == "red" else "curb_concrete")
    return P.build("curb", [CollisionPiece("box", pos=(0, 0, H / 2), half_extents=(L / 2, W / 2, H / 2))])


def _pole(seed: int, params: dict) -> MeshAsset:
    P = Parts(seed)
    H = param(params, "height", 6.0)
    r = param(params, "radius", 0.09)
    V, F, UV = frustum(0.22, 0.22, 0.5, 10, 0.0)
    P.add(V, F, UV, "curb_concrete")                       # concrete footing
    V, F, UV = frustum(r * 1.2, r * 0.7, H, 10, 0.5)
    P.add(V, F, UV, "galvanized")
    arm = param(params, "arm", 1.2)
    P.add(*box((arm, 0.08, 0.08), (arm / 2, 0, H + 0.4)), "galvanized")
    P.add(*box((0.6, 0.3, 0.14), (arm, 0, H + 0.32)), "dark_steel")
    P.add(*box((0.5, 0.24, 0.02), (arm, 0, H + 0.24)), "lamp")
    coll = [CollisionPiece("cylinder", pos=(0, 0, (H + 0.5) / 2), radius=0.22, height=H + 0.5)]
    return P.build("pole", coll)


def _wall(seed: int, params: dict) -> MeshAsset:
    P = Parts(seed)
    L = param(params, "length", 10.0)
    H = param(params, "height", 4.0)
    T = param(params, "thickness", 0.2)
    mat = params.get("material", "block_wall")
    n = max(1, int(round(L / 2.5)))
    m = max(1, int(round(H / 2.5)))
    for i in range(n):
        for k in range(m):
            x = -L / 2 + (i + 0.5) * L / n
            z = (k + 0.5) * H / m
            P.add(*box((L / n, T, H / m), (x, 0, z)), mat)
    return P.build("wall", [CollisionPiece("box", pos=(0, 0, H / 2), half_extents=(L / 2, T / 2, H / 2))])


def _cylinder(seed: int, params: dict) -> MeshAsset:
    P = Parts(seed)
    r = param(params, "radius", 0.3)
    h = param(params, "height", 1.0)
    V, F, UV = frustum(r, r, h, 16, 0.0)
    P.add(V, F, UV, params.get("material", "steel"))
    return P.build("cylinder", [CollisionPiece("cylinder", pos=(0, 0, h / 2), radius=r, height=h)])


def _cuboid(seed: int, params: dict) -> MeshAsset:
    P = Parts(seed)
    sx, sy, sz = (float(v) for v in params.get("size", (1.0, 1.0, 1.0)))
    P.add(*box((sx, sy, sz), (0, 0, sz / 2)), params.get("material", "steel"))
    return P.build("cuboid", [CollisionPiece("box", pos=(0, 0, sz / 2), half_extents=(sx / 2, sy / 2, sz / 2))])


BUILDERS: dict[str, Callable[[int, dict], MeshAsset]] = {
    "tree": _tree, "rock": _rock, "log": _log, "bush": _bush, "grass_tuft": _grass,
    "shelf": _shelf, "pallet": _pallet, "box": _boxes, "car": _car,
    "parking_block": _parking_block, "curb": _curb, "pole": _pole, "wall": _wall,
    "cylinder": _cylinder, "cuboid": _cuboid,
}


def build_mesh(entry: dict[str, Any]) -> MeshAsset:
    """Build a procedural mesh entry {"procedural": kind, "seed": int, "params": {...}}."""
    kind = entry["procedural"]
    if kind not in BUILDERS:
        raise KeyError(f"unknown procedural mesh {kind!r} (known: {', '.join(BUILDERS)})")
    return BUILDERS[kind](int(entry.get("seed", 0)), dict(entry.get("params", {})))


def load_file_mesh(path) -> MeshAsset:
    """A mesh file from a world's folder: visual as is (its own UVs if any), convex-hull collision."""
    mesh = trimesh.load(str(path), force="mesh", process=False)
    closed = trimesh.Trimesh(np.asarray(mesh.vertices), np.asarray(mesh.faces), process=True)
    if closed.is_watertight and closed.volume < 0:
        # wound inside out: the renderer culls back faces, so it would show what lies behind it
        mesh.faces = np.ascontiguousarray(np.asarray(mesh.faces)[:, ::-1])
    uv = getattr(mesh.visual, "uv", None)
    if uv is None or len(uv) != len(mesh.vertices):
        uv = np.zeros((len(mesh.vertices), 2))
    hull = _decimate_hull(np.asarray(mesh.vertices))
    return MeshAsset("file", mesh, np.asarray(uv, float), lambda: textures.material("steel", ATLAS_CELL, 0),
                     [CollisionPiece("hull", vertices=hull)])
