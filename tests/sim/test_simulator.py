"""Simulator: crashes, tall grass, mud, deep mud, determinism, control-rate checks.

The worlds are hand-written specs (not the generator's), so these tests pin the physics alone.
`small_spec` and `lanes_spec` are shared with the other tests in tests/sim/.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from chungus_bullet.errors import UserError
from chungus_bullet.sim.classes import CLASSES
from chungus_bullet.sim.simulator import SimConfig, Simulator
from chungus_bullet.sim.worldspec import spec_from_dict

DAY = {"ambient": 0.6, "diffuse": 0.6, "specular": 0.1, "sun_direction": [0.4, 0.3, 1.0],
       "sky_color": [0.6, 0.75, 0.9]}
NIGHT = {"ambient": 0.02, "diffuse": 0.0, "specular": 0.0, "sun_direction": [0.0, 0.0, 1.0],
         "sky_color": [0.02, 0.02, 0.04], "night": True,
         "flashlight": {"range": 10.0, "half_angle": 0.45, "intensity": 1.0},
         "street_lights": [{"position": [6.0, 2.0, 6.0], "radius": 6.0, "intensity": 1.0}],
         "noise": {"read_std": 0.01, "shot": 0.01}}
MESHES = {
    "tree": {"procedural": "tree", "seed": 3, "params": {"kind": "oak"}},
    "block": {"procedural": "parking_block", "seed": 1},
    "grass": {"procedural": "grass_tuft", "seed": 2, "params": {"size": [2.0, 2.0]}},
    "box": {"procedural": "box", "seed": 5, "params": {"size": [0.6, 0.5, 0.5]}},
}


def small_spec(objects=(), zones=(), lighting=None, start=(0.0, 0.0, 0.0), waypoints=((10.0, 0.0),),
               base="asphalt"):
    data = {"schema_version": 1, "name": "test", "kind": "custom", "seed": 0,
            "bounds": [-20, -20, 20, 20],
            "terrain": {"base": base, "resolution": 0.1, "zones": [dict(z) for z in zones]},
            "meshes": MESHES, "objects": [dict(o) for o in objects],
            "lighting": dict(lighting or DAY),
            "tasks": [{"name": "test", "start": list(start), "waypoints": [list(w) for w in waypoints]}]}
    return spec_from_dict(data)


# one lane per hazard, robot starts at x = 0 heading +x
LANE = {"tree": 0.0, "block": 4.0, "grass": 8.0, "mud": -4.0, "deep_mud": -8.0, "free": -12.0}
LANES_OBJECTS = [
    {"class": "tree", "mesh": "tree", "pose": [3.0, LANE["tree"], 0.0, 0.0]},
    {"class": "parking_block", "mesh": "block", "pose": [2.5, LANE["block"], 0.0, math.pi / 2]},
    {"class": "grass_tuft", "mesh": "grass", "pose": [3.0, LANE["grass"], 0.0, 0.0]},
]
LANES_ZONES = [
    {"class": "mud", "shape": "rect", "center": [7.0, LANE["mud"]], "size": [10.0, 2.0]},
    {"class": "deep_mud", "shape": "rect", "center": [7.0, LANE["deep_mud"]], "size": [10.0, 2.0]},
]


def lanes_spec():
    return small_spec(LANES_OBJECTS, LANES_ZONES)


@pytest.fixture(scope="module")
def sim():
    s = Simulator(lanes_spec(), SimConfig(renderer="tiny"), seed=0)
    yield s
    s.close()


def drive(sim, lane, v=1.0, w=0.0, seconds=5.0, dt=0.1):
    sim.reset((0.0, LANE[lane], 0.0))
    states = [sim.step(v, w, dt) for _ in range(int(round(seconds / dt)))]
    return states


def test_driving_into_a_tree_is_a_crash(sim):
    states = drive(sim, "tree")
    assert states[-1].crashed and states[-1].crash_with == "tree"
    assert states[-1].pose[0] < 3.0 - 0.25            # stopped in front of the trunk
    assert "tree" in states[-1].contacts


def test_driving_into_a_parking_block_is_a_crash(sim):
    states = drive(sim, "block")
    first = next(s for s in states if s.crashed)
    assert first.crash_with == "parking_block"
    assert first.pose[0] < 2.5


def test_tall_grass_does_not_stop_the_robot(sim):
    states = drive(sim, "grass", seconds=6.0)
    end = states[-1]
    assert not end.crashed and not end.stuck
    assert end.pose[0] > 5.0                          # drove through the 2 m patch at x = 2..4
    assert end.vel[0] > 0.9


def test_mud_slows_the_robot_measurably(sim):
    free = drive(sim, "free", seconds=5.0)
    mud = drive(sim, "mud", seconds=5.0)
    v_free = np.mean([s.vel[0] for s in free[-10:]])
    v_mud = np.mean([s.vel[0] for s in mud[-10:]])
    assert mud[-1].terrain == "mud"
    assert v_free > 0.95
    assert v_mud == pytest.approx(CLASSES["mud"].traction * 1.0, abs=0.08)
    assert mud[-1].pose[0] < free[-1].pose[0] - 1.0
    # the wheel odometry integrates the wheels' speed: it drifts ahead of the truth in mud
    drift_mud = mud[-1].odom[0] - mud[-1].pose[0]
    drift_free = free[-1].odom[0] - free[-1].pose[0]
    assert drift_mud > drift_free + 1.0


def test_deep_mud_stops_the_robot(sim):
    states = drive(sim, "deep_mud", seconds=5.0)
    end = states[-1]
    assert end.terrain == "deep_mud"
    assert end.stuck and not end.crashed
    assert abs(end.vel[0]) < 0.02
    assert end.pose[0] < 2.5                          # the zone starts at x = 2


def test_reset_defaults_to_the_task_start_and_clears_flags(sim):
    drive(sim, "tree")
    st = sim.reset()
    assert np.allclose(st.pose, sim.spec.task().start, atol=1e-3)
    assert not st.crashed and st.crash_with is None and not st.stuck and st.t == 0.0
    assert np.allclose(st.odom, st.pose, atol=1e-3)


def test_control_dt_must_divide_into_physics_steps(sim):
    sim.reset((0.0, LANE["free"], 0.0))
    with pytest.raises(UserError):
        sim.step(0.5, 0.0, dt=0.013)
    with pytest.raises(UserError):
        sim.step(0.5, 0.0, dt=0.0)
    st = sim.step(0.5, 0.0, dt=1 / 48)                 # 5 physics steps
    assert st.t == pytest.approx(5 / 240)


def test_speed_limits_clamp_the_command(sim):
    sim.reset((0.0, LANE["free"], 0.0))
    st = sim.step(5.0, -9.0)
    assert st.cmd.tolist() == [1.0, -2.0]


def scripted(sim, script, pose, with_camera=False):
    sim.reset(pose)
    out = []
    for v, w, n in script:
        for _ in range(n):
            st = sim.step(v, w)
            if with_camera and len(out) % 4 == 0:
                sim.camera_at((st.pose[0] - 1.0, st.pose[1], 0.3))
            out.append(np.r_[st.pose, st.odom, st.vel])
    return np.array(out)


SCRIPT = [(0.8, 0.0, 10), (0.6, 1.2, 10), (1.0, -0.5, 10), (0.0, 2.0, 5)]


def test_scripted_drive_is_deterministic(sim):
    a = scripted(sim, SCRIPT, (0.0, LANE["free"], 0.0))
    b = scripted(sim, SCRIPT, (0.0, LANE["free"], 0.0))
    other = Simulator(lanes_spec(), SimConfig(renderer="tiny"), seed=0)
    try:
        c = scripted(other, SCRIPT, (0.0, LANE["free"], 0.0))
    finally:
        other.close()
    assert np.array_equal(a, b)
    assert np.array_equal(a, c)


def test_camera_at_leaves_the_physics_untouched(sim):
    a = scripted(sim, SCRIPT[:2], (0.0, LANE["free"], 0.0))
    b = scripted(sim, SCRIPT[:2], (0.0, LANE["free"], 0.0), with_camera=True)
    c = scripted(sim, SCRIPT[:2], (0.0, LANE["free"], 0.0), with_camera=True)
    assert np.allclose(a, b, rtol=0, atol=1e-9)          # robot put back (up to round-off)
    assert np.array_equal(b, c)                           # and still deterministic


def test_bad_settings_are_user_errors():
    with pytest.raises(UserError):
        SimConfig(renderer="vulkan")
    with pytest.raises(UserError):
        SimConfig(physics_hz=0)
    with pytest.raises(UserError):
        Simulator(small_spec(), SimConfig(renderer="tiny"), seed=-1)


def test_the_camera_does_not_see_through_a_parking_block():
    """Depth points inside a block's footprint lie on the block, not on the ground beneath it
    (an inside-out mesh let the camera see the ground through the block's near side)."""
    block_x, block_y = 3.0, 0.0
    spec = small_spec([{"class": "parking_block", "mesh": "block", "pose": [block_x, block_y, 0.0, math.pi / 2]}])
    with Simulator(spec, SimConfig(renderer="tiny"), seed=0) as sim:
        sim.reset((0.0, -0.5, 0.2))
        frame = sim.camera()
        P = sim.pixel_to_world(
            frame, *np.meshgrid(np.arange(frame.depth.shape[1]), np.arange(frame.depth.shape[0]))
        ).reshape(*frame.depth.shape, 3)
        inside = (np.abs(P[..., 0] - block_x) < 0.08) & (np.abs(P[..., 1] - block_y) < 0.8)
        assert inside.sum() > 50
        assert np.all(P[..., 2][inside] > 0.03), "the camera sees the ground through the block"
        assert np.all(frame.class_ids[inside] == CLASSES["parking_block"].id)
