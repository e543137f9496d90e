"""What the procedural meshes are made of (sim/meshes.py builds them): MeshAsset and its
collision pieces, a part collector that packs materials into one atlas, and primitives
(boxes, frusta, blobs) with UVs.
"""
from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import trimesh

from . import textures

ATLAS_CELL = 128         # texels per material cell in a mesh's atlas
MATERIAL_VARIANTS = 3    # distinct seeds per object material


# ----------------------------------------------------------------------------- data

@dataclass
class CollisionPiece:
    """One collision shape in the mesh frame.

    kind: "box" (half_extents, pos, yaw) | "cylinder" (radius, height, pos; axis z) |
          "hull" (vertices) | "concave" (vertices, faces; static bodies only)."""
    kind: str
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw: float = 0.0
    half_extents: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius: float = 0.0
    height: float = 0.0
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None

    def points(self) -> np.ndarray:
        """Points spanning the piece (for footprints and bounds), mesh frame."""
        if self.kind in ("hull", "concave"):
            return np.asarray(self.vertices, float)
        if self.kind == "box":
            hx, hy, hz = self.half_extents
            c, s = math.cos(self.yaw), math.sin(self.yaw)
            pts = np.array([[x, y, z] for x in (-hx, hx) for y in (-hy, hy) for z in (-hz, hz)])
            rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
            return pts @ rot.T + np.asarray(self.pos)
        a = np.linspace(0, 2 * math.pi, 16, endpoint=False)
        ring = np.stack([self.radius * np.cos(a), self.radius * np.sin(a)], -1)
        lo = np.c_[ring, np.full(16, -self.height / 2)]
        hi = np.c_[ring, np.full(16, self.height / 2)]
        return np.vstack([lo, hi]) + np.asarray(self.pos)


@dataclass
class MeshAsset:
    name: str                           # procedural kind
    mesh: trimesh.Trimesh               # visual mesh, with `mesh.visual.uv`
    uv: np.ndarray                      # (V, 2) texture coordinates into `texture` (v up, OBJ style)
    paint: Callable[[], np.ndarray]     # makes the (H, W, 3) uint8 RGB atlas (lazy: see `texture`)
    collision: list[CollisionPiece] = field(default_factory=list)
    passable: bool = False              # grass: visible, hit by rays, not a crash
    _texture: np.ndarray | None = None

    @property
    def texture(self) -> np.ndarray:
        """(H, W, 3) uint8 RGB atlas the UVs point into (painted on first use)."""
        if self._texture is None:
            self._texture = self.paint()
        return self._texture

    def footprint(self, max_z: float = 0.6) -> np.ndarray:
        """Convex footprint (N, 2) of collision points below `max_z` (plus the pieces that reach
        below it), for planners and maps; empty (0, 2) without collision."""
        pts = []
        for piece in self.collision:
            p = piece.points()
            if p[:, 2].min() <= max_z:
                pts.append(p[:, :2])
        if not pts:
            return np.zeros((0, 2))
        return hull2d(np.vstack(pts))

    def piece_footprints(self, max_z: float = 0.6) -> list[np.ndarray]:
        """One convex footprint per collision piece (grass patches: one per tuft)."""
        out = []
        for piece in self.collision:
            if piece.kind == "concave":
                v = np.asarray(piece.vertices)
                # concave pieces are built from 8-vertex boxes (see _grass): one hull per box
                for k in range(0, len(v), 8):
                    out.append(hull2d(v[k:k + 8, :2]))
                continue
            p = piece.points()
            if p[:, 2].min() <= max_z:
                out.append(hull2d(p[:, :2]))
        return out


def hull2d(pts: np.ndarray) -> np.ndarray:
    import cv2

    pts = np.asarray(pts, np.float32).reshape(-1, 2)
    if len(pts) < 3:
        return pts.astype(float)
    return cv2.convexHull(pts).reshape(-1, 2).astype(float)


def entry_key(entry: dict[str, Any]) -> str:
    """Content hash of a procedural mesh entry (cache key)."""
    blob = json.dumps({"procedural": entry.get("procedural"), "seed": int(entry.get("seed", 0)),
                       "params": entry.get("params", {})}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


# ----------------------------------------------------------------------------- part builder

class Parts:
    """Collects (vertices, faces, uv in [0,1], material) parts; packs materials into one atlas."""

    def __init__(self, seed: int):
        self.seed = seed
        self.parts: list[tuple[np.ndarray, np.ndarray, np.ndarray, str]] = []
        self.materials: list[str] = []
        self.custom: dict[str, Callable[[], np.ndarray]] = {}

    def add(self, v, f, uv, mat: str) -> None:
        if mat not in self.materials:
            self.materials.append(mat)
        self.parts.append((np.asarray(v, float), np.asarray(f, np.int64), np.asarray(uv, float), mat))

    def paint(self, name: str, fn: Callable[[], np.ndarray]) -> str:
        self.custom[name] = fn
        return name

    def build(self, name: str, collision: list[CollisionPiece], passable: bool = False) -> MeshAsset:
        n = len(self.materials)
        materials, custom, seed = list(self.materials), dict(self.custom), self.seed

        def paint() -> np.ndarray:
            cells = []
            for k, mat in enumerate(materials):
                if mat in custom:
                    cells.append(custom[mat]())
                else:
                    # three variants of each material: meshes share (and memoise) them
                    cells.append(textures.material(mat, ATLAS_CELL, (seed + k) % MATERIAL_VARIANTS))
            return np.concatenate(cells, axis=1)
        vs, fs, uvs = [], [], []
        off = 0
        eps = 1.5 / ATLAS_CELL
        for v, f, uv, mat in self.parts:
            slot = self.materials.index(mat)
            u = (slot + eps + np.clip(uv[:, 0], 0, 1) * (1 - 2 * eps)) / n
            w = eps + np.clip(uv[:, 1], 0, 1) * (1 - 2 * eps)
            vs.append(v)
            fs.append(f + off)
            uvs.append(np.stack([u, w], -1))
            off += len(v)
        V = np.vstack(vs)
        F = np.vstack(fs)
        UV = np.vstack(uvs)
        mesh = trimesh.Trimesh(V, F, process=False, validate=False)
        mesh.visual = trimesh.visual.TextureVisuals(uv=UV)
        return MeshAsset(name, mesh, UV, paint, collision, passable)


# ----------------------------------------------------------------------------- primitives

def box(size, center=(0, 0, 0), yaw: float = 0.0):
    """Axis box (with yaw) as 24 vertices (per-face UVs in [0, 1])."""
    sx, sy, sz = (np.asarray(size, float) / 2)
    faces_def = [  # normal, (u axis, v axis)
        ((1, 0, 0), (0, 1, 0), (0, 0, 1)), ((-1, 0, 0), (0, -1, 0), (0, 0, 1)),
        ((0, 1, 0), (-1, 0, 0), (0, 0, 1)), ((0, -1, 0), (1, 0, 0), (0, 0, 1)),
        ((0, 0, 1), (1, 0, 0), (0, 1, 0)), ((0, 0, -1), (1, 0, 0), (0, -1, 0)),
    ]
    half = np.array([sx, sy, sz])
    V, F, UV = [], [], []
    for n, u, w in faces_def:
        n, u, w = (np.array(a, float) for a in (n, u, w))
        base = len(V)
        for du, dv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            V.append((n + du * u + dv * w) * half)
            UV.append(((du + 1) / 2, (dv + 1) / 2))
        F += [[base, base + 1, base + 2], [base, base + 2, base + 3]]
    V = np.array(V)
    c, s = math.cos(yaw), math.sin(yaw)
    V = V @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T + np.asarray(center, float)
    return V, np.array(F), np.array(UV)


def frustum(r0: float, r1: float, h: float, n: int = 12, z0: float = 0.0, caps: bool = True,
             rng: np.random.Generator | None = None, wobble: float = 0.0, rings: int = 1,
             center=(0.0, 0.0), u_repeat: float = 1.0):
    """Vertical truncated cone from z0 to z0+h, UV u around (seam duplicated), v along height."""
    V, UV, F = [], [], []
    for i in range(rings + 1):
        t = i / rings
        r = r0 + (r1 - r0) * t
        z = z0 + h * t
        for j in range(n + 1):
            a = 2 * math.pi * j / n
            rr = r * (1 + (wobble * rng.standard_normal() if (rng is not None and j < n) else 0.0))
            V.append((center[0] + rr * math.cos(a), center[1] + rr * math.sin(a), z))
            UV.append((j / n * u_repeat % 1.0000001, t))
    for i in range(rings):
        for j in range(n):
            a = i * (n + 1) + j
            b = a + n + 1
            F += [[a, a + 1, b + 1], [a, b + 1, b]]
    V = np.array(V, float)
    if rng is not None and wobble > 0:
        for i in range(rings + 1):
            V[i * (n + 1) + n] = V[i * (n + 1)]
    UV = np.array(UV, float)
    F = np.array(F)
    if caps:
        base = len(V)
        cV = [(center[0], center[1], z0 + h)]
        cUV = [(0.5, 0.5)]
        top = rings * (n + 1)
        for j in range(n):
            cV.append(V[top + j])
            a = 2 * math.pi * j / n
            cUV.append((0.5 + 0.5 * math.cos(a), 0.5 + 0.5 * math.sin(a)))
        cF = [[base, base + 1 + j, base + 1 + (j + 1) % n] for j in range(n)]
        V = np.vstack([V, cV])
        UV = np.vstack([UV, cUV])
        F = np.vstack([F, cF])
    return V, F, UV


def blob(radii, n: int, rng: np.random.Generator, rough: float = 0.15, center=(0, 0, 0),
          flatten_bottom: float | None = None, lumps: int = 3):
    """Noisy ellipsoid (UV sphere mapping); `flatten_bottom`: clamp z below this (mesh frame)."""
    rings = max(4, n // 2)
    th = np.linspace(0, math.pi, rings + 1)
    ph = np.linspace(0, 2 * math.pi, n + 1)
    T, P = np.meshgrid(th, ph, indexing="ij")
    d = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], -1)
    # smooth random displacement: sum of a few random lobes (continuous over the seam)
    disp = np.zeros(T.shape)
    for _ in range(lumps * 3):
        axis = rng.standard_normal(3)
        axis /= np.linalg.norm(axis)
        k = rng.uniform(2.0, 6.0)
        disp += rng.uniform(-1, 1) * np.exp(k * (d @ axis - 1))
    disp += 0.25 * rng.standard_normal(T.shape)
    disp[:, -1] = disp[:, 0]
    disp[0, :] = disp[0, 0]
    disp[-1, :] = disp[-1, 0]
    r = 1 + rough * disp / max(1e-6, np.abs(disp).max())
    V = d * r[..., None] * np.asarray(radii, float) + np.asarray(center, float)
    if flatten_bottom is not None:
        V[..., 2] = np.maximum(V[..., 2], flatten_bottom)
    V = V.reshape(-1, 3)
    UV = np.stack([P / (2 * math.pi), 1 - T / math.pi], -1).reshape(-1, 2)
    F = []
    W = n + 1
    for i in range(rings):
        for j in range(n):
            a = i * W + j
            b = a + W
            F += [[a, b, b + 1], [a, b + 1, a + 1]]
    return V, np.array(F), UV


def rotate(V: np.ndarray, axis: str, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    if axis == "x":
        R = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    elif axis == "y":
        R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    else:
        R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    return np.asarray(V) @ R.T


def double_sided(V, F, UV):
    F = np.asarray(F)
    return V, np.vstack([F, F[:, ::-1]]), UV


def param(params: dict, key: str, default):
    v = params.get(key, default)
    return type(default)(v) if isinstance(default, (int, float)) and not isinstance(default, bool) else v
