"""Camera (D435-like intrinsics, projection, ground truth per pixel) and the 2D LiDAR."""
from __future__ import annotations

import math

import numpy as np
import pytest

from chungus_bullet.errors import UserError
from chungus_bullet.sim.classes import CLASSES, CLASSES_BY_ID, SKY_ID
from chungus_bullet.sim.sensors import Camera, CameraConfig, Lidar2D, LidarConfig, pixels_to_world
from chungus_bullet.sim.simulator import SimConfig, Simulator

from .test_simulator import LANE, lanes_spec, small_spec

BOX_POSE = (4.0, 0.6, 0.0, 0.4)      # x, y, z, yaw of a 0.6 x 0.5 x 0.5 box
TREE_XY = (6.0, -1.5)


def test_intrinsics_are_d435_like():
    cam = Camera(CameraConfig())
    K = cam.K
    assert cam.shape == (240, 424)
    hfov = math.degrees(2 * math.atan(424 / 2 / K[0, 0]))
    assert hfov == pytest.approx(69.0, abs=0.01)
    assert K[0, 0] == pytest.approx(K[1, 1])
    assert (K[0, 2], K[1, 2]) == (211.5, 119.5)
    assert cam.vfov_deg == pytest.approx(42.5, abs=0.5)
    with pytest.raises(UserError):
        CameraConfig(hfov_deg=200)


def test_view_matrix_inverts_the_camera_pose():
    T = np.eye(4)
    T[:3, :3] = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]])   # looking along +x, level
    T[:3, 3] = (1.0, 2.0, 0.3)
    V = np.array(Camera.view_matrix(T)).reshape(4, 4).T       # world -> OpenGL camera
    p_world = np.array([5.0, 2.0, 0.3, 1.0])                  # 4 m straight ahead
    assert np.allclose(V @ p_world, [0, 0, -4.0, 1], atol=1e-9)


def test_pixels_to_world_handles_bad_pixels():
    depth = np.full((4, 6), 2.0, np.float32)
    K = np.array([[3.0, 0, 2.5], [0, 3.0, 1.5], [0, 0, 1]])
    pts = pixels_to_world(depth, K, np.eye(4), [2.5, 99], [1.5, 0])
    assert np.allclose(pts[0], [0, 0, 2.0])
    assert np.isnan(pts[1]).all()
    with pytest.raises(UserError):
        pixels_to_world(depth, K, np.eye(4), [1, 2], [1])


@pytest.fixture(scope="module")
def scene():
    objects = [
        {"class": "box", "mesh": "box", "pose": list(BOX_POSE)},
        {"class": "tree", "mesh": "tree", "pose": [TREE_XY[0], TREE_XY[1], 0.0, 0.0]},
    ]
    zones = [{"class": "mud", "shape": "circle", "center": [3.0, -1.0], "radius": 0.8},
             {"class": "tall_grass", "shape": "rect", "center": [2.0, 1.5], "size": [1.0, 1.0]}]
    sim = Simulator(small_spec(objects, zones), SimConfig(renderer="tiny"), seed=0)
    sim.reset((0.0, 0.0, 0.0))
    frame = sim.camera()
    yield sim, frame
    sim.close()


def test_camera_frame_shapes_and_types(scene):
    sim, f = scene
    assert f.rgb.shape == (240, 424, 3) and f.rgb.dtype == np.uint8
    assert f.depth.shape == (240, 424) and f.depth.dtype == np.float32
    assert f.segmentation.dtype == np.int32 and f.class_ids.dtype == np.uint8
    assert f.traversability.dtype == np.float32 and f.sky.dtype == bool
    assert f.K.shape == (3, 3) and f.T_world_cam.shape == (4, 4)
    # the camera looks ahead and down: sky on top, ground at the bottom, robot not in view
    assert f.sky[0].mean() > 0.5 and not f.sky[-1].any()
    assert not (f.segmentation == sim.robot.uid).any()
    # mounted on the front ~0.30 m up, pitched down 10-15 deg
    T = f.T_world_cam
    assert 0.27 < T[2, 3] < 0.33 and 0.15 < T[0, 3] < 0.3
    pitch = math.degrees(math.asin(-T[2, 2]))
    assert 10 <= pitch <= 15


def test_a_pixel_of_a_known_object_projects_to_its_world_position(scene):
    sim, f = scene
    box_uid = sim.world.object_uids[0]
    ys, xs = np.nonzero(f.segmentation == box_uid)
    assert len(xs) > 200
    pts = sim.pixel_to_world(f, xs, ys)
    # into the box frame: every point lies on the box surface (0.6 x 0.5 x 0.5, base at z = 0)
    x0, y0, _, yaw = BOX_POSE
    c, s = math.cos(-yaw), math.sin(-yaw)
    local = np.stack([c * (pts[:, 0] - x0) - s * (pts[:, 1] - y0), s * (pts[:, 0] - x0) + c * (pts[:, 1] - y0),
                      pts[:, 2]], -1)
    tol = 0.03
    inside = ((np.abs(local[:, 0]) <= 0.3 + tol) & (np.abs(local[:, 1]) <= 0.25 + tol)
              & (local[:, 2] >= -tol) & (local[:, 2] <= 0.5 + tol))
    assert inside.mean() > 0.98
    # ground pixels land on z = 0
    gy, gx = np.nonzero(f.class_ids == CLASSES["asphalt"].id)
    g = sim.pixel_to_world(f, gx[::50], gy[::50])
    assert np.abs(g[:, 2]).max() < 0.02


def test_ground_truth_matches_the_segmentation_for_object_pixels(scene):
    sim, f = scene
    for uid, name in sim.body_class.items():
        m = f.segmentation == uid
        if not m.any():
            continue
        assert (f.class_ids[m] == CLASSES[name].id).all()
        assert np.allclose(f.traversability[m], CLASSES[name].traversability)
    assert (f.segmentation == sim.world.object_uids[0]).any()   # the box is in view
    assert (f.segmentation == sim.world.object_uids[1]).any()   # the tree is in view


def test_ground_truth_of_terrain_and_sky_pixels(scene):
    sim, f = scene
    assert (f.class_ids[f.sky] == SKY_ID).all() and (f.traversability[f.sky] == 0).all()
    assert np.allclose(f.depth[f.sky], 80.0)
    assert (f.segmentation[f.sky] == -1).all()
    ground = ~f.sky & ~np.isin(f.segmentation, list(sim.body_class))
    ys, xs = np.nonzero(ground)
    pts = sim.pixel_to_world(f, xs, ys)
    expect = sim.terrain.class_at(pts[:, 0], pts[:, 1])
    assert (f.class_ids[ys, xs] == expect).all()
    present = {CLASSES_BY_ID[int(c)].name for c in np.unique(f.class_ids[ground])}
    assert {"asphalt", "mud", "tall_grass"} <= present
    lut = np.array([CLASSES_BY_ID.get(i, CLASSES["sky"]).traversability for i in range(256)], np.float32)
    assert np.allclose(f.traversability, lut[f.class_ids])


def test_lidar_geometry():
    lid = Lidar2D(LidarConfig())
    assert len(lid.angles) == 1081
    assert math.degrees(lid.angles[0]) == pytest.approx(-135.0)
    assert math.degrees(lid.angles[-1]) == pytest.approx(135.0)
    assert np.allclose(np.degrees(np.diff(lid.angles)), 0.25)


@pytest.fixture(scope="module")
def lanes():
    sim = Simulator(lanes_spec(), SimConfig(renderer="tiny"), seed=0)
    yield sim
    sim.close()


def _ahead(scan, half_width_deg=8.0):
    return np.abs(np.degrees(scan.angles)) <= half_width_deg


def test_lidar_does_not_see_a_parking_block(lanes):
    sim = lanes
    block = next(u for u, c in sim.body_class.items() if c == "parking_block")
    sim.reset((0.0, LANE["block"], 0.0))
    scan = sim.lidar()
    assert not (scan.hit_uid == block).any()
    assert (scan.ranges[_ahead(scan)] == scan.max_range).all()
    # the scan plane is ~0.40 m above the ground
    assert scan.T_world_lidar[2, 3] == pytest.approx(0.40, abs=0.02)


def test_lidar_sees_tall_grass_and_trees(lanes):
    sim = lanes
    grass = next(u for u, c in sim.body_class.items() if c == "grass_tuft")
    tree = next(u for u, c in sim.body_class.items() if c == "tree")
    sim.reset((0.0, LANE["grass"], 0.0))
    scan = sim.lidar()
    ahead = _ahead(scan, 3.0)
    assert (scan.hit_uid[ahead] == grass).mean() > 0.5
    assert scan.ranges[ahead].min() < 2.5                       # patch starts at x = 2.0
    sim.reset((0.0, LANE["tree"], 0.0))
    scan = sim.lidar()
    mid = np.argmin(np.abs(scan.angles))
    assert scan.hit_uid[mid] == tree
    # trunk surface: 3.0 m minus the trunk radius, from the LiDAR at x = 0.02
    assert 2.5 < scan.ranges[mid] < 3.0
    pts = scan.points_world()
    assert len(pts) == (scan.hit_uid >= 0).sum() and np.allclose(pts[:, 2], 0.40, atol=0.02)
