"""Jackal: skid-steer kinematics, odometry, velocity tracking on flat ground, URDF numbers."""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from chungus_bullet.errors import UserError
from chungus_bullet.sim.robot import JACKAL_URDF, Odometry, RobotConfig, twist_to_wheels
from chungus_bullet.sim.simulator import SimConfig, Simulator

from .test_simulator import small_spec


def test_twist_to_wheels_is_skid_steer_kinematics():
    left, right = twist_to_wheels(1.0, 0.0, 0.37, 0.098)
    assert left == right == pytest.approx(1.0 / 0.098)
    left, right = twist_to_wheels(0.0, 2.0, 0.37, 0.098)
    assert left == pytest.approx(-2.0 * 0.185 / 0.098) and right == pytest.approx(-left)
    left, right = twist_to_wheels(0.5, 1.0, 0.37, 0.098)
    assert (right - left) * 0.098 / 0.37 == pytest.approx(1.0)        # w back
    assert (right + left) / 2 * 0.098 == pytest.approx(0.5)           # v back


def test_odometry_integrates_a_circle():
    odo = Odometry((0.0, 0.0, 0.0))
    v, w = 0.5, 0.5                       # radius 1 m, full circle in 4 pi s
    n = 1000
    for _ in range(n):
        odo.update(v, w, 4 * math.pi / n)
    assert np.allclose(odo.pose[:2], 0.0, atol=1e-3)
    odo = Odometry((0.0, 0.0, 0.0))
    for _ in range(n // 2):
        odo.update(v, w, 4 * math.pi / n)
    assert np.allclose(odo.pose, [0.0, 2.0, math.pi], atol=1e-3) or \
        np.allclose(odo.pose, [0.0, 2.0, -math.pi], atol=1e-3)


def test_config_is_checked():
    with pytest.raises(UserError):
        RobotConfig(max_speed=0.0)
    with pytest.raises(UserError):
        RobotConfig(axle_friction_ratio=1.5)


def test_urdf_matches_the_published_numbers():
    root = ET.parse(JACKAL_URDF).getroot()
    mass = sum(float(m.get("value")) for m in root.iter("mass"))
    assert mass == pytest.approx(17.0, abs=0.2)
    joints = {j.get("name"): j for j in root.iter("joint")}
    wheels = [j for n, j in joints.items() if n.endswith("wheel_joint")]
    assert len(wheels) == 4 and all(j.get("type") == "continuous" for j in wheels)
    xyz = np.array([[float(v) for v in j.find("origin").get("xyz").split()] for j in wheels])
    assert np.ptp(xyz[:, 0]) == pytest.approx(0.262)         # wheelbase
    assert np.ptp(xyz[:, 1]) == pytest.approx(0.37)          # track
    radii = {float(s.get("radius")) for s in root.iter("sphere")}
    assert radii == {0.098}


@pytest.fixture(scope="module")
def flat():
    s = Simulator(small_spec(), SimConfig(renderer="tiny"), seed=0)
    yield s
    s.close()


@pytest.mark.parametrize("v,w", [(1.0, 0.0), (0.5, 1.0), (0.0, 1.0), (0.0, 2.0), (1.0, 2.0), (0.3, -0.5)])
def test_achieved_twist_tracks_the_command_on_flat_ground(flat, v, w):
    flat.reset((0.0, 0.0, 0.0))
    vel = np.array([flat.step(v, w).vel for _ in range(30)])[10:]     # skip the first second
    mean = vel.mean(axis=0)
    assert mean[0] == pytest.approx(v, abs=0.05 + 0.05 * abs(v))
    assert mean[1] == pytest.approx(w, abs=0.03 + 0.05 * abs(w))
    assert vel[:, 1].std() < 0.05 + 0.04 * abs(w)                   # no large oscillation


def test_robot_settles_on_the_ground(flat):
    st = flat.reset((1.0, 2.0, 0.5))
    for _ in range(10):
        st = flat.step(0.0, 0.0)
    z = flat.robot.position()[2]
    assert z == pytest.approx(0.098, abs=0.01)
    assert np.allclose(st.pose, [1.0, 2.0, 0.5], atol=0.01)
