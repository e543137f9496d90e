from types import SimpleNamespace

import numpy as np
import pytest

from chungus_bullet.errors import UserError
from chungus_bullet.nav.occupancy import OccupancyConfig, OccupancyGrid


def scan_of_wall(x_wall=3.0, n=541, max_range=10.0):
    """Scan from the origin (yaw 0) of a wall x = x_wall spanning y in [-1, 1]; 270 deg FOV."""
    angles = np.linspace(-0.75 * np.pi, 0.75 * np.pi, n)
    ranges = np.full(n, max_range)
    c = np.cos(angles)
    with np.errstate(divide="ignore"):
        r = x_wall / c
    y = r * np.sin(angles)
    hit = (c > 0) & (np.abs(y) <= 1.0)
    ranges[hit] = r[hit]
    return SimpleNamespace(angles=angles, ranges=ranges, max_range=max_range)


def cell(g, x, y):
    return int((y - g.origin[1]) / g.resolution), int((x - g.origin[0]) / g.resolution)


def test_wall_is_occupied_inflated_and_free_space_is_free():
    g = OccupancyGrid(OccupancyConfig(bounds=(-6, -6, 6, 6), inflation_radius=0.3, unknown_prior=0.7))
    for _ in range(3):
        g.update(scan_of_wall(), (0.0, 0.0, 0.0))
    m = g.traversability_map()
    assert m[cell(g, 3.05, 0.0)] == 0.0                    # the wall
    assert m[cell(g, 2.8, 0.0)] == 0.0                     # inflated by the robot radius
    assert m[cell(g, 1.5, 0.0)] == 1.0                     # free space along the rays
    assert m[cell(g, 4.0, 0.0)] == pytest.approx(0.7)      # behind the wall: unknown
    assert m[cell(g, -1.0, 1.5)] == 1.0                    # seen free behind-left (270 deg FOV)
    assert m[cell(g, -3.0, 0.0)] == pytest.approx(0.7)     # straight behind: outside the FOV


def test_pose_transforms_the_scan():
    g = OccupancyGrid(OccupancyConfig(bounds=(-6, -6, 6, 6)))
    for _ in range(3):
        g.update(scan_of_wall(2.0), (1.0, 0.0, np.pi / 2))      # facing +y: wall at y = 2
    assert g.occupied()[cell(g, 1.0, 2.05)]
    assert not g.occupied()[cell(g, 3.05, 0.0)]


def test_no_hit_means_no_obstacle_and_bad_scan_rejected():
    g = OccupancyGrid(OccupancyConfig(bounds=(-6, -6, 6, 6)))
    s = scan_of_wall()
    s.ranges[:] = s.max_range
    g.update(s, (0, 0, 0))
    assert not g.occupied().any()
    with pytest.raises(UserError):
        g.update(SimpleNamespace(angles=np.zeros(3), ranges=np.zeros(4), max_range=5.0), (0, 0, 0))
