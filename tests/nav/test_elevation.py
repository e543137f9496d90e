import math

import numpy as np
import pytest

from chungus_bullet.errors import UserError
from chungus_bullet.nav.elevation import ElevationMap, MapConfig, erode_traversability

H, W = 120, 160


def camera(x=0.0, y=0.0, z=0.5, yaw=0.0, pitch=0.3):
    """K and T_world_cam for a camera at (x, y, z) looking along yaw, pitched down by `pitch`."""
    K = np.array([[100.0, 0, W / 2], [0, 100.0, H / 2], [0, 0, 1]])
    # OpenCV camera axes in a body frame with x forward, y left, z up: cam z = forward, x = -left, y = -up
    R_body_cam = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], float)
    cp, sp = math.cos(pitch), math.sin(pitch)
    R_pitch = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])          # nose down
    cy, sy = math.cos(yaw), math.sin(yaw)
    R_yaw = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    T = np.eye(4)
    T[:3, :3] = R_yaw @ R_pitch @ R_body_cam
    T[:3, 3] = (x, y, z)
    return K, T


def render_depth(K, T, box=None):
    """z-depth of the ground plane z=0 (and an optional box (xmin, xmax, ymin, ymax, top)) by ray casting."""
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    rays_c = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u, float)], -1)
    R, t = T[:3, :3], T[:3, 3]
    rays_w = rays_c @ R.T
    depth = np.full((H, W), 50.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -t[2] / rays_w[..., 2]                                      # ray scale to ground
    ground = (s > 0) & np.isfinite(s)
    depth[ground] = np.minimum(depth[ground], s[ground])               # z-depth = scale (rays_c z = 1)
    if box is not None:
        with np.errstate(divide="ignore", invalid="ignore"):
            x0, x1, y0, y1, top = box
            # front face x = x0 (camera looks along +x)
            s = (x0 - t[0]) / rays_w[..., 0]
            p = t + s[..., None] * rays_w
            hit = (s > 0) & (p[..., 1] >= y0) & (p[..., 1] <= y1) & (p[..., 2] >= 0) & (p[..., 2] <= top)
            depth[hit] = np.minimum(depth[hit], s[hit])
            s = (top - t[2]) / rays_w[..., 2]
            p = t + s[..., None] * rays_w
            hit = (s > 0) & (p[..., 0] >= x0) & (p[..., 0] <= x1) & (p[..., 1] >= y0) & (p[..., 1] <= y1)
            depth[hit] = np.minimum(depth[hit], s[hit])
    return depth.astype(np.float32)


def test_variance_fusion_matches_formula():
    m = ElevationMap(MapConfig(bounds=(-5, -5, 5, 5), margin=0.0, depth_stride=1))
    K, T = camera()
    depth = render_depth(K, T)
    m.update_depth(depth, K, T)
    known = m.known_mask()
    assert known.sum() > 100
    assert np.abs(m.elevation[known]).max() < 1e-3             # flat ground at z = 0
    # one cell, by hand: fusing a second identical frame halves the variance
    i, j = np.argwhere(known)[len(np.argwhere(known)) // 2]
    v1 = float(m.variance[i, j])
    m.update_depth(depth, K, T)
    assert m.variance[i, j] == pytest.approx(max(v1 / 2, m.config.min_variance), rel=1e-4)


def test_kalman_update_single_point():
    m = ElevationMap(MapConfig(bounds=(-1, -1, 1, 1), margin=0.0, depth_stride=1))
    h, v = 0.2, 0.01
    m.elevation[10, 10], m.variance[10, 10] = h, v
    # a point at depth d has variance 0.05 d^2; put it in cell (10, 10) with height z
    z, d = 0.5, 1.0
    s2 = 0.05 * d * d
    K = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1]])
    T = np.eye(4)
    T[:3, :3] = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1]])     # camera z along world z
    cx, cy = m._cx[10], m._cy[10]
    T[:3, 3] = (cx, cy, z - d)                                  # pixel (0, 0) -> point straight above
    depth = np.zeros((1, 1), np.float32)
    depth[0, 0] = d
    m.update_depth(depth, K, T)
    assert m.elevation[10, 10] == pytest.approx((h * s2 + z * v) / (s2 + v), rel=1e-5)
    assert m.variance[10, 10] == pytest.approx(s2 * v / (s2 + v), rel=1e-5)


def test_traversability_fusion_exponential_and_prior():
    cfg = MapConfig(bounds=(-5, -5, 10, 5), margin=0.0, trav_prior=0.42)
    m = ElevationMap(cfg)
    K, T = camera()
    depth = render_depth(K, T)
    n = m.fuse_traversability(np.full((H, W), 0.8, np.float32), depth, K, T)
    assert n > 100
    seen = m.trav_seen
    assert np.allclose(m.traversability[seen], 0.8)
    assert np.allclose(m.traversability[~seen], 0.42)           # unknown keeps the prior
    assert not seen[:, : m.world_to_cell(np.array([0.0, 0.0]))[1]].any()   # nothing behind the camera
    m.fuse_traversability(np.full((H, W), 0.0, np.float32), depth, K, T)
    assert np.allclose(m.traversability[seen], 0.3 * 0.8)       # new = 0.3 old + 0.7 pixel


def test_traversability_fusion_is_occlusion_aware():
    cfg = MapConfig(bounds=(-2, -5, 12, 5), margin=0.0, depth_stride=1)
    m = ElevationMap(cfg)
    K, T = camera(pitch=0.15)
    box = (3.0, 3.5, -1.0, 1.0, 0.3)                             # a low box (rock) ahead
    depth = render_depth(K, T, box)
    m.update_depth(depth, K, T)
    m.fuse_traversability(np.ones((H, W), np.float32), depth, K, T)
    r, c = m.world_to_cell(np.array([[5.0, 0.0], [2.0, 0.0], [3.2, 0.0]]))
    assert not m.trav_seen[r[0], c[0]]                           # behind the box: occluded
    assert m.trav_seen[r[1], c[1]]                               # in front: seen
    assert m.elevation[r[2], c[2] - 2 : c[2] + 3].max() > 0.2    # the box raised its cells
    assert m.trav_seen[r[2], c[2] - 2 : c[2] + 1].all()          # its front cells take its pixels


def test_erode_and_bad_config():
    t = np.ones((21, 21), np.float32)
    t[10, 10] = 0.0
    e = erode_traversability(t, 0.3, 0.1)
    assert e[10, 13] == 0 and e[10, 14] == 1 and e[13, 10] == 0
    with pytest.raises(UserError):
        MapConfig(bounds=(0, 0, -1, 1))
    with pytest.raises(UserError):
        MapConfig(bounds=(0, 0, 1, 1), trav_prior=2.0)


def test_points_above_max_height_are_not_ground():
    cfg = MapConfig(bounds=(-2, -5, 12, 5), margin=0.0, depth_stride=1, max_height=1.0)
    m = ElevationMap(cfg)
    K, T = camera(pitch=0.0)
    m.update_depth(render_depth(K, T, (3.0, 3.5, -1.0, 1.0, 3.0)), K, T)    # a 3 m wall
    assert m.elevation[m.known_mask()].max() <= 1.0 + 1e-6


def test_stale_cells_take_the_new_prediction_outright():
    """After a retrain (mark_stale) a cell seen again takes the new head's value, not a blend."""
    m = ElevationMap(MapConfig(bounds=(-5, -5, 10, 5), margin=0.0))
    K, T = camera()
    depth = render_depth(K, T)
    m.fuse_traversability(np.full((H, W), 0.1, np.float32), depth, K, T)
    seen = m.trav_seen.copy()
    m.mark_stale()
    assert np.allclose(m.traversability[seen], 0.1)            # kept until seen again
    m.fuse_traversability(np.full((H, W), 0.9, np.float32), depth, K, T)
    assert np.allclose(m.traversability[seen], 0.9)
    m.fuse_traversability(np.full((H, W), 0.0, np.float32), depth, K, T)
    assert np.allclose(m.traversability[seen], 0.3 * 0.9)      # blending again afterwards


def test_obstacle_cells_are_projected_at_their_top():
    """A wall's mean measured height is the camera's height, so at its mean it projects onto the
    horizon row - where an upsampled prediction bleeds from the floor in front. Read also at the
    top of what was measured (project_at_top, the default; the lower reading wins) its cells
    take the wall's own pixels."""
    K, T = camera(pitch=0.0)                                     # camera at 0.5 m, level
    depth = render_depth(K, T, (2.0, 2.5, -1.0, 1.0, 3.0))       # a wall 2 m ahead
    v = np.arange(H)[:, None]
    pred = np.where(v >= H / 2 - 8, 1.0, 0.0) * np.ones((1, W))   # "floor" bleeds 8 px up the wall
    pred = pred.astype(np.float32)
    out = {}
    for top in (True, False):
        m = ElevationMap(MapConfig(bounds=(-2, -5, 12, 5), margin=0.0, depth_stride=1, project_at_top=top))
        m.update_depth(depth, K, T)
        m.fuse_traversability(pred, depth, K, T)
        r, c = m.world_to_cell(np.array([[2.05, 0.0], [1.0, 0.0]]))
        out[top] = (float(m.traversability[r[0], c[0]]), float(m.traversability[r[1], c[1]]))
        assert m.top[r[0], c[0]] == pytest.approx(1.0, abs=0.05)      # max_height caps the wall's top
    assert out[True][0] < 0.1 and out[False][0] > 0.9            # the wall cell: its top vs the bleed
    assert out[True][1] == out[False][1] == 1.0                  # the floor in front: unchanged


def test_nan_pixels_are_not_fused():
    """A pixel without a reading (NaN: too dark to show anything) leaves its cells as they were."""
    m = ElevationMap(MapConfig(bounds=(-5, -5, 10, 5), margin=0.0, trav_prior=0.5))
    K, T = camera()
    depth = render_depth(K, T)
    trav = np.full((H, W), 0.9, np.float32)
    trav[:, : W // 2] = np.nan                         # the image's left half (the world's +y side)
    m.fuse_traversability(trav, depth, K, T)
    seen = m.trav_seen
    assert seen.any() and np.allclose(m.traversability[seen], 0.9)
    iy = m.world_to_cell(np.array([2.0, 1.0]))[0]
    assert not seen[iy:].any()                          # nothing on the dark side was touched
    assert np.allclose(m.traversability[~seen], 0.5)


def test_occlusion_shadow_is_the_far_ground_just_beyond_a_raised_edge():
    from chungus_bullet.nav.elevation import occlusion_shadow

    K, T = camera(pitch=0.15)
    flat = render_depth(K, T)
    # the ground's own depth gradient (nearer rows below) is no occluding edge
    assert not occlusion_shadow(flat, K, T, 8).any()
    depth = render_depth(K, T, box=(2.0, 2.3, -0.5, 0.5, 0.15))    # a curb-like block 2 m ahead
    shadow = occlusion_shadow(depth, K, T, 8)
    beyond = depth > flat - 1e-3          # pixels that still see the ground (not the block)
    assert shadow.any() and (shadow <= beyond).all()              # never the block itself
    rows, cols = np.nonzero(shadow)
    block_rows, block_cols = np.nonzero(depth < flat - 1e-3)
    assert rows.min() >= block_rows.min() - 8 and rows.max() <= block_rows.max()   # within 8 px of it
    assert cols.min() >= block_cols.min() - 8 and cols.max() <= block_cols.max() + 8
    assert occlusion_shadow(depth, K, T, 3).sum() < shadow.sum()   # the radius sets the band


def test_shadow_px_keeps_the_edges_far_side_out_of_the_layer():
    K, T = camera(pitch=0.15)
    depth = render_depth(K, T, box=(2.0, 2.3, -0.5, 0.5, 0.15))
    trav = np.where(depth < render_depth(K, T) - 1e-3, 0.0, 1.0).astype(np.float32)
    # the prediction bleeds: the block's value spreads 4 px up into the ground beyond it
    bled = trav.copy()
    for k in range(1, 5):
        bled[:-k] = np.minimum(bled[:-k], trav[k:])
    out = {}
    for px in (0, 8):
        m = ElevationMap(MapConfig(bounds=(-5, -5, 5, 5), margin=0.0, shadow_px=px))
        m.update_depth(depth, K, T)
        m.fuse_traversability(bled, depth, K, T)
        # the block hides the ground up to x = 2.3 * 0.5 / 0.35 = 3.3 m; just beyond it:
        behind = np.array([[x, y] for x in np.arange(3.3, 4.0, 0.1) for y in np.linspace(-0.3, 0.3, 7)])
        out[px] = m.traversability[m.world_to_cell(behind)]
    assert (out[0] < 0.5).any()                       # without it the bleed is fused behind the block
    assert (out[8] >= 0.5).all()                      # with it those cells are not read (the prior) or read clean
    with pytest.raises(UserError):
        MapConfig(bounds=(-5, -5, 5, 5), shadow_px=-1)


def test_pixel_heights_are_the_world_height_of_each_pixels_point():
    from chungus_bullet.hil.config import Triggers
    from chungus_bullet.sim.pixels import pixel_heights

    K, T = camera(pitch=0.15)
    flat = render_depth(K, T)
    z = pixel_heights(flat.astype(np.float32), K, T)
    ground = flat < 50.0 - 1e-6                 # rays that meet the ground (the rest: far plane)
    assert np.abs(z[ground]).max() < 1e-4
    depth = render_depth(K, T, box=(2.0, 2.3, -0.5, 0.5, 0.15))
    block = depth < flat - 1e-3
    zb = pixel_heights(depth.astype(np.float32), K, T)[block]
    assert zb.min() > -1e-4 and zb.max() < 0.15 + 1e-4 and (zb >= 0.05).mean() > 0.5
    sky = depth.astype(np.float32).copy()
    sky[0, 0], sky[0, 1] = np.inf, 0.0
    assert not (pixel_heights(sky, K, T)[0, :2] >= 0.05).any()       # no depth: never raised
    with pytest.raises(UserError, match="unfamiliar must be off or raised"):
        Triggers(unfamiliar="flat")


def test_trav_reads_are_every_pixel_the_fusion_reads():
    """`trav_reads` names the pixels `fuse_traversability` reads (a prediction evaluated only there,
    perception/pointwise.py): whatever the image holds elsewhere, the layer is the same, and
    `fuse_reads` of the values there fuses what the whole image does - on a block (its top and the
    shadow beyond it, project_at_top and shadow_px at their defaults) with NaN pixels."""
    K, T = camera(pitch=0.15)
    depth = render_depth(K, T, box=(2.0, 2.3, -0.5, 0.5, 0.15))
    rng = np.random.default_rng(0)
    trav = rng.random((H, W)).astype(np.float32)
    trav[rng.random((H, W)) < 0.1] = np.nan
    maps = [ElevationMap(MapConfig(bounds=(-5, -5, 5, 5), margin=0.0)) for _ in range(3)]
    for m in maps:
        m.update_depth(depth, K, T)
    reads = maps[0].trav_reads(depth, K, T)
    assert 0 < reads.pixels.size < H * W // 4 and (np.diff(reads.pixels) > 0).all()
    other = rng.random((H, W)).astype(np.float32)               # garbage wherever it is not read
    other.reshape(-1)[reads.pixels] = trav.reshape(-1)[reads.pixels]
    n = [maps[0].fuse_traversability(trav, depth, K, T), maps[1].fuse_traversability(other, depth, K, T),
         maps[2].fuse_reads(reads, trav.reshape(-1)[reads.pixels])]
    assert n[0] > 0 and n[0] == n[1] == n[2]
    for m in maps[1:]:
        assert np.array_equal(m.traversability, maps[0].traversability)
        assert np.array_equal(m.trav_seen, maps[0].trav_seen)
    with pytest.raises(ValueError):
        maps[2].fuse_reads(reads, np.zeros(3, np.float32))


def test_a_7_cm_edge_stands_up_and_a_3_cm_one_does_not():
    """SHADOW_RAISED = 5 cm: a curb 7 cm high casts the shadow band, a 3 cm lip does not."""
    from chungus_bullet.nav.elevation import SHADOW_RAISED, occlusion_shadow

    K, T = camera(pitch=0.15)
    assert SHADOW_RAISED == pytest.approx(0.05)
    assert occlusion_shadow(render_depth(K, T, box=(2.0, 2.3, -0.5, 0.5, 0.07)), K, T, 8).sum() > 100
    assert not occlusion_shadow(render_depth(K, T, box=(2.0, 2.3, -0.5, 0.5, 0.03)), K, T, 8).any()


def _one_point(m, cell, z, d):
    """A 1-pixel camera looking straight up from d below a point at height z over `cell`."""
    K = np.eye(3)
    T = np.eye(4)
    T[:3, 3] = (m._cx[cell[1]], m._cy[cell[0]], z - d)
    return m.update_depth(np.full((1, 1), d, np.float32), K, T)


def test_a_first_point_sets_the_cell_to_its_height_and_its_depths_variance():
    """A never-measured cell takes the point's height and variance noise_factor d^2 (0.05 x 2^2 = 0.2);
    points beyond max_depth (10 m) are not used."""
    m = ElevationMap(MapConfig(bounds=(-1, -1, 1, 1), margin=0.0, depth_stride=1))
    assert _one_point(m, (10, 10), 0.3, 2.0) == 1
    assert m.elevation[10, 10] == pytest.approx(0.3, abs=1e-6) and m.variance[10, 10] == pytest.approx(0.2, rel=1e-6)
    assert _one_point(m, (5, 5), 0.3, 9.5) == 1 and _one_point(m, (6, 6), 0.3, 10.5) == 0
    assert not np.isfinite(m.variance[6, 6])


def test_a_camera_facing_plus_y_sees_the_ground_on_that_side():
    m = ElevationMap(MapConfig(bounds=(-5, -5, 5, 5), margin=0.0))
    K, T = camera(yaw=math.pi / 2)
    depth = render_depth(K, T)
    m.update_depth(depth, K, T)
    assert m.fuse_traversability(np.full((H, W), 0.8, np.float32), depth, K, T) > 100
    r0, _ = m.world_to_cell(np.array([0.0, 0.0]))
    seen = m.trav_seen
    assert seen[r0 + 5:].any() and not seen[: r0 - 1].any()          # y > 0 ahead, nothing behind
    assert np.allclose(m.traversability[seen], 0.8)
