"""`drive`: pure pursuit, scripts, key driving through prompt_toolkit, outputs, CLI errors."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from chungus_bullet.cli import main
from chungus_bullet.errors import UserError
from chungus_bullet.sim.drive import PurePursuit, ScriptedTwist, load_script, run_drive
from chungus_bullet.sim.worldspec import save_world

from .test_simulator import small_spec


@pytest.fixture()
def world(tmp_path):
    spec = small_spec([{"class": "tree", "mesh": "tree", "pose": [6.0, -4.0, 0.0, 0.0]}],
                      waypoints=((4.0, 1.0), (6.0, 3.0)))
    path = tmp_path / "w.json"
    save_world(spec, path)
    return path


def test_pure_pursuit_reaches_the_waypoints_on_a_unicycle():
    route = np.array([[0.0, 0.0], [5.0, 0.0], [5.0, 5.0], [0.0, 6.0]])
    pp = PurePursuit(route, tolerance=0.5)
    x, y, yaw = 0.0, 0.0, math.pi / 2          # starts facing away from the first leg
    dt = 0.1
    for _ in range(600):
        v, w = pp((x, y, yaw))
        if pp.done:
            break
        x, y, yaw = x + v * dt * math.cos(yaw), y + v * dt * math.sin(yaw), yaw + w * dt
    assert pp.done and pp.next_wp == 4


def test_scripts_are_validated(tmp_path):
    good = tmp_path / "s.json"
    good.write_text("[[0.5, 0.0, 1.0], [0.2, 1.0, 0.5]]")
    rows = load_script(good)
    sc = ScriptedTwist(rows)
    assert sc(0.0) == (0.5, 0.0) and sc(1.2) == (0.2, 1.0) and sc(1.5) is None
    for text in ("{}", "[]", "[[1, 2]]", "[[1, 2, -1]]", "[[1, true, 1]]", "not json"):
        bad = tmp_path / "bad.json"
        bad.write_text(text)
        with pytest.raises(UserError):
            load_script(bad)
    with pytest.raises(UserError):
        load_script(tmp_path / "missing.json")


def test_follow_reaches_the_task_and_saves_frames_and_a_trajectory(world, tmp_path):
    out = tmp_path / "out"
    s = run_drive(str(world), script="follow", seconds=30, out=str(out), renderer="tiny", frame_every=10)
    assert s["result"] == "reached" and s["waypoints_reached"] == 2 and not s["crashed"]
    data = json.loads((out / "trajectory.json").read_text())
    assert data["frames"] == len(list((out / "frames").glob("frame_*.png"))) >= 2
    assert len(data["records"]) > 20
    assert math.hypot(data["final_pose"][0] - 6.0, data["final_pose"][1] - 3.0) < 1.0


def test_scripted_drive_is_deterministic_and_stops_at_a_crash(tmp_path):
    spec = small_spec([{"class": "tree", "mesh": "tree", "pose": [3.0, 0.0, 0.0, 0.0]}])
    path = tmp_path / "w.json"
    save_world(spec, path)
    script = tmp_path / "s.json"
    script.write_text("[[0.5, 0.3, 1.0], [0.5, -0.3, 1.0], [1.0, 0.0, 10.0]]")
    a = run_drive(str(path), script=str(script), out=str(tmp_path / "a"), renderer="tiny", frame_every=0)
    run_drive(str(path), script=str(script), out=str(tmp_path / "b"), renderer="tiny", frame_every=0)
    ra = json.loads((tmp_path / "a" / "trajectory.json").read_text())["records"]
    rb = json.loads((tmp_path / "b" / "trajectory.json").read_text())["records"]
    assert ra == rb
    assert a["result"] == "crashed" and a["crash_with"] == "tree"


def test_keys_drive_the_robot(world, tmp_path):
    from prompt_toolkit.input import create_pipe_input
    from prompt_toolkit.output import DummyOutput

    with create_pipe_input() as inp:
        inp.send_text("ww")         # +0.5 m/s
        inp.send_text("a")          # +0.5 rad/s
        s = run_drive(str(world), keys=True, seconds=0.8, out=str(tmp_path / "k"), renderer="tiny",
                      frame_every=0, input=inp, output=DummyOutput())
    assert s["mode"] == "keys" and s["result"] == "timeout"
    rec = json.loads((tmp_path / "k" / "trajectory.json").read_text())["records"]
    assert rec[-1]["cmd"] == [0.5, 0.5]
    assert rec[-1]["pose"][0] > 0.1
    with create_pipe_input() as inp:
        inp.send_text("q")
        s = run_drive(str(world), keys=True, seconds=30, out=str(tmp_path / "q"), renderer="tiny",
                      frame_every=0, input=inp, output=DummyOutput())
    assert s["result"] == "quit" and s["sim_time"] < 5


def test_cli_errors_are_one_line_exit_2(world, tmp_path, capsys):
    assert main(["drive", str(tmp_path / "nope.json")]) == 2
    assert main(["drive", str(world), "--task", "nope"]) == 2
    assert main(["drive", str(world), "--script", str(tmp_path / "nope.json")]) == 2
    assert main(["drive", str(world), "--script", "follow", "--dt", "0.013", "--renderer", "tiny"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 4 and all(line.startswith("error: ") for line in err)


def test_cli_follow(world, tmp_path, capsys):
    assert main(["drive", str(world), "--script", "follow", "--renderer", "tiny", "-o", str(tmp_path / "c"),
                 "--seconds", "30", "--frame-every", "0"]) == 0
    assert "reached" in capsys.readouterr().out
