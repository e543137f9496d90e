"""2.5D elevation map with a traversability layer: the BEV map the controller reads.

paper Sec. III-D (after elevation_mapping_cupy):
- height layer, updated from the depth camera: each point's height z carries the variance
  s2 = 0.05 * d^2 (d = its depth); a cell (height h, variance v) fuses it Kalman-style
      h' = (h * v + z * s2) / (s2 + v),     v' = s2 * v / (s2 + v);
- traversability layer, fused from a per-pixel prediction by projecting every cell near the
  camera into the image (occlusion-aware: the cell's depth in the camera must match the depth
  image at its pixel), exponential update new = 0.3 * old + 0.7 * pixel; a cell never seen
  keeps the configured prior.

Grid convention (same as `sim.worldspec.TerrainMap`): world-fixed, cell (i, j) has its centre at
(origin_x + (j + 0.5) * res, origin_y + (i + 0.5) * res): row i grows with y, column j with x.
Everything is vectorised numpy; one depth update plus one traversability fusion of a 240x424
frame take a few milliseconds.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..errors import UserError
from ..settings import documented, setting
from ..sim.pixels import pixel_heights


@documented
@dataclass(frozen=True)
class MapConfig:
    """The elevation map and its traversability layer (paper Sec. III-D; this module's docstring)."""
    bounds: tuple[float, float, float, float] | None = setting(None, "[m] xmin, ymin, xmax, ymax of the world "
                                                                     "(set by the run from the world file)")
    resolution: float = setting(0.1, "[m] cell size")
    margin: float = setting(2.0, "[m] extra map around the bounds")
    noise_factor: float = setting(0.05, "per-point height variance = noise_factor * depth^2 [m^2]")
    min_variance: float = setting(1e-4, "[m^2] floor on a cell's variance (keeps it updatable)")
    max_depth: float = setting(10.0, "[m] depth points farther than this are ignored")
    min_depth: float = setting(0.2, "[m] depth points nearer than this are ignored")
    max_height: float = setting(1.0, "[m] points higher than this above ground_height are not heights of the "
                                     "ground (canopies, overhangs): ignored")
    depth_stride: int = setting(2, "use every n-th pixel row/column for the height update")
    trav_range: float = setting(6.0, "[m] cells farther from the camera keep their value (far predictions blur "
                                     "ground into the background; docs/RESULTS.md)")
    trav_old_weight: float = setting(0.3, "new = old_weight * old + (1 - old_weight) * pixel")
    trav_prior: float = setting(0.5, "traversability of a cell never seen")
    occlusion_tolerance: float = setting(0.15, "[m] + 0.03 * depth: cell depth vs depth image")
    occluder_radius: float = setting(0.3, "[m] an occluded cell takes the pixel of what hides it when that lies "
                                          "this close (the cell's own obstacle)")
    ground_height: float = setting(0.0, "[m] height assumed for cells the depth never hit")
    project_at_top: bool = setting(True, "ours: a cell is also read at the highest point measured in it (<= "
                                         "max_height) and the lower reading is fused: a wall's mean height lands on "
                                         "the camera's horizon at the wall's foot, where the upsampled prediction "
                                         "bleeds from the floor in front; its top is the obstacle itself")
    shadow_px: int = setting(8, "[px] ours: a pixel this close in the image to a nearer raised surface (an "
                                "occluding edge: a curb's or a block's top against the ground behind it) is not "
                                "fused; 0: off. The upsampled prediction bleeds across such edges onto the far "
                                "ground (occlusion_shadow in nav/elevation.py); 8 px is about one feature cell "
                                "across at the 424x240 camera (docs/RESULTS.md)")
    robot_radius: float = setting(0.35, "[m] the footprint the map is eroded by (the controller treats the robot "
                                        "as a point) and the LiDAR grid inflated by; the Jackal's half diagonal is "
                                        "0.33 m")
    refresh_on_retrain: bool = setting(True, "after a HiL retrain, a cell seen again takes the new head's value "
                                             "outright (no blend with what the old head said)")

    DERIVED: ClassVar[tuple[str, ...]] = ("bounds",)    # set by the run from the world

    def __post_init__(self):
        if self.bounds is not None and not (self.bounds[2] > self.bounds[0] and self.bounds[3] > self.bounds[1]):
            raise UserError(f"map bounds must be [xmin, ymin, xmax, ymax] with max > min, got {self.bounds}")
        if not self.resolution > 0:
            raise UserError(f"map resolution must be positive, got {self.resolution}")
        if not 0.0 <= self.trav_prior <= 1.0:
            raise UserError(f"traversability prior must be in [0, 1], got {self.trav_prior}")
        if not 0.0 <= self.trav_old_weight < 1.0:
            raise UserError(f"trav_old_weight must be in [0, 1), got {self.trav_old_weight}")
        if self.shadow_px < 0:
            raise UserError(f"shadow_px must be >= 0, got {self.shadow_px}")
        if self.depth_stride < 1:
            raise UserError(f"depth_stride must be >= 1, got {self.depth_stride}")
        if not self.robot_radius >= 0:
            raise UserError(f"robot_radius must be >= 0, got {self.robot_radius}")


TOP_ABOVE_MEAN = 0.05   # [m] a cell whose highest point is this far above its mean height is read twice
SHADOW_RAISED = 0.05    # [m] occluding edges: a pixel this far above ground_height stands up
SHADOW_JUMP = (0.3, 0.15)   # [m, fraction of depth] ... and is nearer than the pixel by more than both


def occlusion_shadow(depth: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray, radius_px: int,
                     ground_height: float = 0.0) -> np.ndarray:
    """(H, W) bool: pixels within `radius_px` of a pixel that stands up (its 3-D point at least
    SHADOW_RAISED above `ground_height`) and is nearer than them by more than SHADOW_JUMP - the
    far side of an occluding edge, where a prediction upsampled from a coarse feature grid mixes
    the occluder with what lies behind it. The ground's own depth gradient (nearer ground rows
    below) does not count: ground does not stand up."""
    import cv2

    d = np.where(np.isfinite(depth) & (depth > 0), depth, np.float32(1e6)).astype(np.float32)
    z = pixel_heights(depth, K, T_world_cam)               # NaN without a depth: never raised
    raised = np.where(z >= ground_height + SHADOW_RAISED, d, np.float32(1e6)).astype(np.float32)
    r = int(radius_px)
    nearest = cv2.erode(raised, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1)))
    ab, rel = SHADOW_JUMP
    return nearest < d - np.maximum(np.float32(ab), np.float32(rel) * d)


@dataclass(frozen=True)
class TravReads:
    """Where `ElevationMap.fuse_traversability` reads an image (`ElevationMap.trav_reads`)."""
    image_shape: tuple[int, int]       # (H, W) of the image
    window: tuple[int, int, int, int]  # (r0, r1, q0, q1): the map cells around the camera
    pixels: np.ndarray                 # (P,) int64 distinct flat pixel indices (row * W + col) read
    cells: np.ndarray                  # (M,) flat window cells read at their height ...
    index: np.ndarray                  # ... (M,) which of `pixels` each reads (-1: a shadowed pixel)
    top: tuple[np.ndarray, np.ndarray] | None   # the same for the readings at a cell's top

    @property
    def rows_cols(self) -> tuple[np.ndarray, np.ndarray]:
        return np.divmod(self.pixels, self.image_shape[1])


class ElevationMap:
    """World-fixed 2.5D grid: `elevation`, `variance` (inf = never measured), `traversability`."""

    def __init__(self, config: MapConfig):
        self.config = c = config
        if c.bounds is None:
            raise ValueError("ElevationMap needs MapConfig.bounds (the world's)")
        xmin, ymin, xmax, ymax = c.bounds
        self.resolution = float(c.resolution)
        self.origin = np.array([xmin - c.margin, ymin - c.margin], dtype=float)
        self.width = int(math.ceil((xmax - xmin + 2 * c.margin) / c.resolution))
        self.height = int(math.ceil((ymax - ymin + 2 * c.margin) / c.resolution))
        shape = (self.height, self.width)
        self.elevation = np.full(shape, c.ground_height, dtype=np.float32)
        self.variance = np.full(shape, np.inf, dtype=np.float32)
        self.top = np.full(shape, -np.inf, dtype=np.float32)     # highest point measured [m]
        self.traversability = np.full(shape, c.trav_prior, dtype=np.float32)
        self.trav_seen = np.zeros(shape, dtype=bool)
        self.trav_stale = np.zeros(shape, dtype=bool)     # fused by a model that has changed since
        # cell centres, for projecting cells into the image
        self._cx = (self.origin[0] + (np.arange(self.width) + 0.5) * c.resolution).astype(np.float32)
        self._cy = (self.origin[1] + (np.arange(self.height) + 0.5) * c.resolution).astype(np.float32)

    # ------------------------------------------------------------------ geometry helpers
    @property
    def shape(self) -> tuple[int, int]:
        return (self.height, self.width)

    def world_to_cell(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World points (..., 2) -> integer (row, col); may be outside the grid."""
        xy = np.asarray(xy, dtype=float)
        col = np.floor((xy[..., 0] - self.origin[0]) / self.resolution).astype(np.int64)
        row = np.floor((xy[..., 1] - self.origin[1]) / self.resolution).astype(np.int64)
        return row, col

    @staticmethod
    def _check_frame(depth: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray) -> None:
        if depth.ndim != 2:
            raise UserError(f"depth must be a (H, W) array, got shape {depth.shape}")
        if np.shape(K) != (3, 3) or np.shape(T_world_cam) != (4, 4):
            raise UserError("K must be 3x3 and T_world_cam 4x4")

    # ------------------------------------------------------------------ height layer
    def update_depth(self, depth: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray) -> int:
        """Fuse one depth image into the height layer; returns the number of points used."""
        c = self.config
        depth = np.asarray(depth, dtype=np.float32)
        self._check_frame(depth, K, T_world_cam)
        s = c.depth_stride
        d = depth[::s, ::s]
        rows, cols = np.mgrid[0 : depth.shape[0] : s, 0 : depth.shape[1] : s]
        valid = np.isfinite(d) & (d > c.min_depth) & (d < c.max_depth)
        d = d[valid]
        u = cols[valid].astype(np.float32)
        v = rows[valid].astype(np.float32)
        fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
        pc = np.stack([(u - cx) * d / fx, (v - cy) * d / fy, d], axis=0)      # (3, N) camera
        pw = T_world_cam[:3, :3].astype(np.float32) @ pc + T_world_cam[:3, 3:4].astype(np.float32)
        r, q = self.world_to_cell(pw[:2].T)
        inside = ((r >= 0) & (r < self.height) & (q >= 0) & (q < self.width)
                  & (pw[2] <= c.ground_height + c.max_height))
        if not inside.any():
            return 0
        flat = r[inside] * self.width + q[inside]
        z = pw[2][inside].astype(np.float64)
        s2 = c.noise_factor * d[inside].astype(np.float64) ** 2
        # several points in one cell: their inverse-variance mean is the same as fusing them
        # one after another with the Kalman update below.
        w = 1.0 / np.maximum(s2, 1e-9)
        cells, inv = np.unique(flat, return_inverse=True)
        w_sum = np.bincount(inv, weights=w)
        z_mean = np.bincount(inv, weights=w * z) / w_sum
        s2_meas = 1.0 / w_sum
        h = self.elevation.reshape(-1)
        var = self.variance.reshape(-1)
        h_old = h[cells].astype(np.float64)
        v_old = var[cells].astype(np.float64)
        known = np.isfinite(v_old)
        v_k = np.where(known, v_old, 1.0)                       # placeholder where never measured
        h_new = np.where(known, (h_old * s2_meas + z_mean * v_k) / (s2_meas + v_k), z_mean)
        v_new = np.where(known, s2_meas * v_k / (s2_meas + v_k), s2_meas)
        h[cells] = h_new
        var[cells] = np.maximum(v_new, c.min_variance)
        z_max = np.full(cells.size, -np.inf)
        np.maximum.at(z_max, inv, z)
        top = self.top.reshape(-1)
        top[cells] = np.maximum(top[cells], z_max.astype(np.float32))
        return int(inside.sum())

    # ------------------------------------------------------------------ traversability layer
    def fuse_traversability(self, trav: np.ndarray, depth: np.ndarray, K: np.ndarray,
                            T_world_cam: np.ndarray) -> int:
        """Fuse a per-pixel traversability image into the layer; returns the cells updated.

        Every cell within `trav_range` of the camera is projected into the image at its height
        (the fused elevation; `ground_height` if none) and, with `project_at_top`, also at the
        highest point measured in it when that is higher; the lower of the two readings is fused.
        A reading counts only when the cell lands in the image in front of the camera and is not
        occluded (its camera depth is at most the depth image's value there plus a tolerance).
        A NaN pixel is no reading (a pixel too dark to show anything, perception/visibility.py).
        With `shadow_px`, pixels just beyond an occluding edge (`occlusion_shadow`) are no reading
        either. The same as `fuse_reads(reads, trav.reshape(-1)[reads.pixels])` with
        `reads = trav_reads(depth, K, T_world_cam)`.
        """
        trav = np.asarray(trav, dtype=np.float32)
        depth = np.asarray(depth, dtype=np.float32)
        self._check_frame(depth, K, T_world_cam)
        if trav.shape != depth.shape:
            raise UserError(f"traversability image {trav.shape} and depth {depth.shape} differ in shape")
        reads = self.trav_reads(depth, K, T_world_cam)
        return self.fuse_reads(reads, trav.reshape(-1)[reads.pixels])

    def trav_reads(self, depth: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray) -> TravReads:
        """Where `fuse_traversability` reads the image for this camera pose and the current height
        layer (call it after `update_depth`): the pixels it reads, and which cell each reading
        goes to. A prediction need only be evaluated at `reads.pixels` (docs/ARCHITECTURE.md,
        "Perception speed")."""
        c = self.config
        depth = np.asarray(depth, dtype=np.float32)
        self._check_frame(depth, K, T_world_cam)
        H, W = depth.shape
        shadow = (occlusion_shadow(depth, K, T_world_cam, c.shadow_px, c.ground_height).reshape(-1)
                  if c.shadow_px > 0 else None)
        cam = T_world_cam[:3, 3]
        # window of cells around the camera
        r0, q0 = self.world_to_cell(cam[:2] - c.trav_range)
        r1, q1 = self.world_to_cell(cam[:2] + c.trav_range)
        r0, q0 = max(int(r0), 0), max(int(q0), 0)
        r1, q1 = min(int(r1) + 1, self.height), min(int(q1) + 1, self.width)
        empty = np.zeros(0, np.int64)
        if r0 >= r1 or q0 >= q1:
            return TravReads((H, W), (0, 0, 0, 0), empty, empty, empty, None)
        xs = self._cx[q0:q1]
        ys = self._cy[r0:r1]
        known = np.isfinite(self.variance[r0:r1, q0:q1])
        mean = np.where(known, self.elevation[r0:r1, q0:q1], np.float32(c.ground_height))
        X = np.broadcast_to(xs[None, :], mean.shape)
        Y = np.broadcast_to(ys[:, None], mean.shape)
        R = T_world_cam[:3, :3].astype(np.float32)
        t = T_world_cam[:3, 3].astype(np.float32)
        dx, dy = X - t[0], Y - t[1]
        in_range = dx * dx + dy * dy <= c.trav_range ** 2
        cells_m, pix_m = self._locate(depth, K, R, t, X, Y, mean, in_range)
        cells_t = pix_t = empty
        if c.project_at_top:
            top = self.top[r0:r1, q0:q1]
            raised = in_range & known & (top > mean + TOP_ABOVE_MEAN)
            if raised.any():
                # read again at the top; the lower (more cautious) reading wins (fuse_reads)
                zt = np.where(raised, top, mean)
                cells_t, pix_t = self._locate(depth, K, R, t, X, Y, zt, raised)
        pixels, inv = np.unique(np.concatenate([pix_m, pix_t]), return_inverse=True)
        inv = inv.reshape(-1)
        if shadow is not None:            # a shadowed pixel is no reading: it is not evaluated
            inv = np.where(shadow[pixels][inv], -1, inv)
            keep = ~shadow[pixels]
            remap = np.cumsum(keep) - 1
            inv = np.where(inv >= 0, remap[np.maximum(inv, 0)], -1)
            pixels = pixels[keep]
        n = pix_m.size
        top_reads = (cells_t, inv[n:]) if cells_t.size else None
        return TravReads((H, W), (r0, r1, q0, q1), pixels, cells_m, inv[:n], top_reads)

    def fuse_reads(self, reads: TravReads, values: np.ndarray) -> int:
        """Fuse `values` (P,), the prediction at `reads.pixels` (NaN: no reading), into the
        layer as `fuse_traversability` fuses a whole image; returns the cells updated."""
        c = self.config
        values = np.asarray(values, dtype=np.float32).reshape(-1)
        if values.size != reads.pixels.size:
            raise ValueError(f"{values.size} values for {reads.pixels.size} pixels")
        r0, r1, q0, q1 = reads.window
        if r0 >= r1 or q0 >= q1:
            return 0
        vals = np.clip(np.append(values, np.float32(np.nan)), 0.0, 1.0)   # index -1: no reading
        pix = np.full((r1 - r0) * (q1 - q0), np.nan, dtype=np.float32)
        pix[reads.cells] = vals[reads.index]
        if reads.top is not None:
            at_top = np.full(pix.shape, np.nan, dtype=np.float32)
            at_top[reads.top[0]] = vals[reads.top[1]]
            pix = np.fmin(pix, at_top)
        pix = pix.reshape(r1 - r0, q1 - q0)
        fused = ~np.isnan(pix)
        if not fused.any():
            return 0
        ii, jj = np.nonzero(fused)
        pix = pix[fused]
        ii, jj = ii + r0, jj + q0
        old = self.traversability[ii, jj]
        seen = self.trav_seen[ii, jj] & ~self.trav_stale[ii, jj]
        a = c.trav_old_weight
        w_new = np.full(ii.size, 1.0 - a, dtype=np.float32)
        self.traversability[ii, jj] = np.where(seen, (1.0 - w_new) * old + w_new * pix, pix)
        self.trav_seen[ii, jj] = True
        self.trav_stale[ii, jj] = False
        return int(ii.size)

    def _locate(self, depth, K, R, t, X, Y, zs, where) -> tuple[np.ndarray, np.ndarray]:
        """(flat window cells, flat image pixels) of the readings of the window cells projected
        at height zs that count: in the image, in front of the camera, not occluded, in `where`."""
        c = self.config
        H, W = depth.shape
        dx, dy, dz = X - t[0], Y - t[1], zs - t[2]
        # camera-frame coordinates: p_cam = R^T (p_world - t)
        xc = R[0, 0] * dx + R[1, 0] * dy + R[2, 0] * dz
        yc = R[0, 1] * dx + R[1, 1] * dy + R[2, 1] * dz
        zc = R[0, 2] * dx + R[1, 2] * dy + R[2, 2] * dz
        front = where & (zc > c.min_depth)
        zc_safe = np.where(front, zc, 1.0)
        u = np.rint(K[0, 0] * xc / zc_safe + K[0, 2]).astype(np.int64)
        v = np.rint(K[1, 1] * yc / zc_safe + K[1, 2]).astype(np.int64)
        ok = front & (u >= 0) & (u < W) & (v >= 0) & (v < H)
        if not ok.any():
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        ii, jj = np.nonzero(ok)
        uu, vv = u[ok], v[ok]
        z_img = depth[vv, uu]
        z_cell = zc[ok]
        visible = z_cell <= z_img + c.occlusion_tolerance + 0.03 * z_cell
        # a cell hidden behind something standing on the cell itself (the face of a rock whose
        # top the depth never hit) takes that pixel: the pixel's 3-D point lies over the cell
        hidden = np.nonzero(~visible)[0]
        if hidden.size:
            zi = z_img[hidden]
            ray = np.stack([(uu[hidden] - K[0, 2]) / K[0, 0], (vv[hidden] - K[1, 2]) / K[1, 1],
                            np.ones(hidden.size)], axis=0) * zi
            pw = R[:2].astype(np.float64) @ ray + t[:2, None]
            near = np.hypot(pw[0] - X[ok][hidden], pw[1] - Y[ok][hidden]) <= c.occluder_radius
            visible[hidden[near]] = True
        cells = ii[visible] * zs.shape[1] + jj[visible]
        return cells, vv[visible] * W + uu[visible]

    def height_at(self, xy) -> float:
        """Fused height [m] of the cell holding world point `xy` (`ground_height` if never measured
        or off the map)."""
        r, q = self.world_to_cell(np.asarray(xy, float)[:2])
        r, q = int(r), int(q)
        if 0 <= r < self.height and 0 <= q < self.width and np.isfinite(self.variance[r, q]):
            return float(self.elevation[r, q])
        return float(self.config.ground_height)

    def mark_stale(self) -> None:
        """The predictor changed (a HiL retrain): every cell fused so far keeps its value until it
        is seen again, and then takes the new prediction outright instead of averaging it with
        what the old head said."""
        self.trav_stale |= self.trav_seen

    # ------------------------------------------------------------------ outputs
    def traversability_map(self) -> np.ndarray:
        """(H, W) float32 in [0, 1]: the BEV traversability map (unknown cells = prior)."""
        return self.traversability.copy()

    def known_mask(self) -> np.ndarray:
        return np.isfinite(self.variance)


def erode_traversability(trav: np.ndarray, radius: float, resolution: float) -> np.ndarray:
    """Min-filter a traversability map with a disc of `radius` [m]: the worst cell under the
    robot's footprint, so the controller can treat the robot as a point."""
    import cv2

    n = int(math.ceil(radius / resolution))
    if n <= 0:
        return np.asarray(trav, np.float32).copy()
    yy, xx = np.mgrid[-n : n + 1, -n : n + 1]
    disc = ((xx * xx + yy * yy) * resolution ** 2 <= radius ** 2 + 1e-9).astype(np.uint8)
    return cv2.erode(np.asarray(trav, np.float32), disc, borderType=cv2.BORDER_REPLICATE)
