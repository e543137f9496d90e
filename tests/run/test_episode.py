"""End-to-end episodes on a small hand-written world (tests/nav/worlds.py), one per method."""
import io
import json
import math
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from chungus_bullet.errors import UserError
from chungus_bullet.run import RunConfig, run_episode

from ..nav.worlds import corridor_spec, corridor_world

DATA = Path(__file__).parent / "data"
REPO = Path(__file__).resolve().parents[2]


def cfg(method="chungus", out=None, **keys):
    """A RunConfig for the tests: no status line; `keys` as dotted config keys (hil__alpha -> hil.alpha)."""
    values = {"method": method, "output.status": False, "output.dir": None if out is None else str(out)}
    values.update({k.replace("__", "."): v for k, v in keys.items()})
    return RunConfig().updated(values)


def check_folder(out, result):
    data = json.loads((out / "result.json").read_text())
    assert data["outcome"] == result.outcome and data["method"] == result.method
    assert (out / "trajectory.png").stat().st_size > 1000
    for key in ("drive_time_s", "labelling_time_s", "retrain_time_s", "images_annotated", "labels",
                "path_length_m", "trajectory", "stage_ms_per_tick", "real_time_factor"):
        assert key in data
    assert len(data["trajectory"]) == result.ticks + 1 or len(data["trajectory"]) >= result.ticks
    # what it was made on (episodes are deterministic within one machine and install only)
    assert "numpy " + np.__version__ in data["environment"] and "pybullet" in data["environment"]
    # the full resolved config that ran it, which a cached result is checked against
    assert data["config"]["method"] == data["method"] and data["config"]["seed"] == data["seed"]
    assert data["config"]["map"]["shadow_px"] == RunConfig().map.shadow_px
    assert set(data["config"]) == {"world", "task", "method", "seed", "sim", "perception", "hil", "map", "mppi",
                                   "wvn", "limits", "output"}
    assert sum(data["asks"].values()) == data["images_annotated"]


@pytest.mark.parametrize("method", ["blind", "lidar"])
def test_the_same_episode_as_before_the_run_package(method):
    """The trajectory, point for point, that the episode runner gave before the config tree and the
    run/ package (tests/run/data, made at 9a458e3 with the default config): the redesign changed no
    episode. (Within 1e-6: the physics and the controller's numpy may round differently on
    another CPU.) Then the episode replayed as JackalNavEnv's."""
    want = json.loads((DATA / f"corridor_{method}_trajectory.json").read_text())
    r = run_episode(cfg(method), corridor_spec())
    assert r.outcome == want["outcome"] and len(r.trajectory) == len(want["trajectory"])
    assert np.allclose(np.array(r.trajectory), np.array(want["trajectory"]), atol=1e-6, rtol=0)
    # and it is JackalNavEnv's own episode: its commands replayed in a bare env give the same
    # poses bit for bit, and the env ends it the same way (envs/endings.py)
    from chungus_bullet.envs import JackalNavEnv

    c = cfg(method)
    env = JackalNavEnv(world_spec=corridor_spec(), config=c, sensors={})
    try:
        env.reset(seed=c.seed)
        for row in r.trajectory[1:]:
            _, _, terminated, truncated, info = env.step((row[4], row[5]))
            assert [float(v) for v in env.state.pose[:3]] == row[1:4]
        assert terminated or truncated
        assert info["outcome"] == r.outcome and info["reason"] == r.failure_reason and env.tick == r.ticks
    finally:
        env.close()


def test_blind_drives_straight_into_the_low_block(tmp_path):
    r = run_episode(cfg("blind", tmp_path), corridor_spec())
    assert r.outcome == "crash" and "parking_block" in r.failure_reason
    assert 3.0 < r.trajectory[-1][1] < 4.2                          # at the block (x = 4)
    assert r.images_annotated == 0 and r.labels == 0
    check_folder(tmp_path, r)


def test_lidar_misses_the_low_block(tmp_path):
    r = run_episode(cfg("lidar", tmp_path), corridor_spec())
    assert r.outcome == "crash" and "parking_block" in r.failure_reason
    assert r.stage_ms_per_call["render"] > 0 and r.stage_ms_per_call["mapping"] > 0
    check_folder(tmp_path, r)


def test_episode_is_deterministic():
    a = run_episode(cfg("lidar", seed=4), corridor_spec())
    b = run_episode(cfg("lidar", seed=4), corridor_spec())
    assert a.trajectory == b.trajectory


# ----------------------------------------------------------------------------- runner logic, fake sim

class FakeSim:
    """Kinematic unicycle with a 'mud' band of traction 0 (stuck) at x in [2, 3]."""

    def __init__(self, spec, cfg, mud=True):
        self.t, self.pose, self.mud = 0.0, np.zeros(3), mud

    def reset(self, pose):
        self.pose = np.array(pose, float)
        return self.state((0, 0))

    def state(self, cmd, vel=(0.0, 0.0)):
        return SimpleNamespace(t=self.t, pose=self.pose.copy(), cmd=np.array(cmd), vel=np.array(vel),
                               crashed=False, crash_with=None, stuck=False, terrain="asphalt")

    def step(self, v, w, dt):
        mu = 0.0 if (self.mud and 2.0 <= self.pose[0] <= 3.0) else 1.0
        self.pose += [mu * v * math.cos(self.pose[2]) * dt, mu * v * math.sin(self.pose[2]) * dt, w * dt]
        self.t += dt
        return self.state((v, w), (mu * v, w))

    def close(self):
        pass


def test_stuck_and_timeout_and_success_with_fake_sim():
    spec = corridor_spec()
    stuck = run_episode(cfg("blind", limits__stuck_time=4.0), spec, sim_factory=lambda s, c: FakeSim(s, c))
    assert stuck.outcome == "stuck" and 1.9 < stuck.trajectory[-1][1] < 3.0
    timeout = run_episode(cfg("blind", limits__stuck_time=100.0, limits__timeout_s=5.0), spec,
                          sim_factory=lambda s, c: FakeSim(s, c))
    assert timeout.outcome == "timeout"
    ok = run_episode(cfg("blind"), spec, sim_factory=lambda s, c: FakeSim(s, c, mud=False))
    assert ok.success and ok.waypoints_reached == 1
    assert abs(ok.trajectory[-1][1] - 10.0) <= 0.8 + 0.15
    # the default timeout is 60 s + 3x the shortest feasible route at top speed: around the block
    assert ok.route_length_m == pytest.approx(10.0)
    assert 10.3 < ok.shortest_path_m < 12.0
    assert ok.timeout_s == pytest.approx(60.0 + 3.0 * ok.shortest_path_m / RunConfig().sim.max_speed, abs=0.01)
    assert timeout.timeout_s == 5.0


def test_run_command_writes_folder(tmp_path):
    from chungus_bullet.cli import main

    world = tmp_path / "corridor.json"
    world.write_text(json.dumps(corridor_world()))
    out = tmp_path / "run"
    rc = main(["run", "--world", str(world), "--method", "blind", "--set", "output.status=false", "-o", str(out)])
    assert rc == 1                                                  # the blind robot crashes
    assert json.loads((out / "result.json").read_text())["outcome"] == "crash"
    assert main(["run", "--world", str(tmp_path / "nope.json"), "--method", "blind"]) == 2
    assert main(["run", "--world", str(world), "--set", "hil.second_gap=0", "-o", str(tmp_path / "gap")]) == 2
    assert not (tmp_path / "gap").exists()                          # refused before anything ran


@pytest.mark.slow
def test_wvn_learns_from_its_own_drive(tmp_path):
    r = run_episode(cfg("wvn", tmp_path), corridor_spec())
    check_folder(tmp_path, r)
    st = r.method_stats
    assert r.images_annotated == 0 and r.labelling_time_s == 0.0
    assert st["supervision_nodes"] > 20 and st["labelled_nodes"] >= 6 and st["train_steps"] > 0
    assert st["loss"] is not None and "demo" not in st
    assert json.loads((tmp_path / "result.json").read_text())["method_stats"]["train_steps"] == st["train_steps"]


def test_wvn_5min_drives_its_demonstration_first(tmp_path):
    r = run_episode(cfg("wvn-5min", tmp_path, wvn__demo_s=15.0), corridor_spec())
    demo = r.method_stats["demo"]
    assert demo["time_s"] == pytest.approx(15.0, abs=0.2) and demo["path_m"] > 3.0
    assert demo["train_steps"] > 0 and not demo["crashed"]
    assert r.drive_time_s < r.timeout_s + 1 and r.trajectory[0][0] == 0.0    # the task's clock is its own
    assert r.method_stats["train_steps"] > demo["train_steps"]


def test_chungus_with_oracle_reaches_goal(tmp_path):
    """A success rate, as in the paper's table: HiL outcomes depend on the seed (which pixels are
    asked), so 2 of 3 seeds must reach the goal."""
    results = []
    for seed in (0, 1, 2):
        out = tmp_path / f"seed{seed}"
        r = run_episode(cfg("chungus", out, seed=seed, hil__annotator="oracle", output__video=seed == 0),
                        corridor_spec())
        results.append(r)
        assert 1 <= r.images_annotated <= 25 and r.labels >= r.images_annotated
        assert r.labelling_time_s == pytest.approx(1.5 * r.labels)
        assert (out / "session" / "labels.jsonl").exists()
        check_folder(out, r)
    assert (tmp_path / "seed0" / "episode.mp4").stat().st_size > 10000
    assert sum(r.success for r in results) >= 2, [r.summary() for r in results]


class QuitAfter:
    """Oracle that quits (returns None) once `n` images are labelled."""

    def __init__(self, n):
        from chungus_bullet.hil.annotators import OracleAnnotator

        self.oracle, self.n, self.images = OracleAnnotator(seed=0), n, 0
        self.cost_per_label = self.oracle.cost_per_label

    def annotate_image(self, requests, on_confirm=None, on_undo=None):
        if self.images >= self.n:
            return None
        self.images += 1
        return self.oracle.annotate_image(requests, on_confirm=on_confirm, on_undo=on_undo)


def test_the_robot_stands_still_whenever_it_is_asked(tmp_path):
    """The runner brakes between the learner's assessment of a frame and its ask (perception never
    steps physics): at every label event the robot stands still, and each reason is counted."""
    r = run_episode(cfg("chungus", tmp_path, seed=3), corridor_spec(), annotator=QuitAfter(4))
    assert r.images_annotated == 4 and sum(r.asks.values()) == 4 and r.asks.get("novel", 0) >= 2
    t = np.array([p[0] for p in r.trajectory])
    for ev in r.label_events:
        k = int(np.argmin(np.abs(t - ev["t"])))
        assert abs(r.trajectory[k][6]) < 0.05 and abs(r.trajectory[k][7]) < 0.1, ev
    check_folder(tmp_path, r)


def test_quitting_a_run_saves_exits_0_and_says_how_to_resume(tmp_path, monkeypatch, capsys):
    """`q` is the user's choice, not a failure: exit 0 and the exact command that continues; a
    resume in another world than the session's is a one-line error."""
    import chungus_bullet.hil.annotators as annotators
    from chungus_bullet.cli import main

    monkeypatch.setattr(annotators, "make_annotator", lambda *a, **k: QuitAfter(1))
    world = tmp_path / "corridor.json"
    world.write_text(json.dumps(corridor_world()))
    out = tmp_path / "run"
    assert main(["run", "--world", str(world), "--annotator", "oracle", "--set", "output.status=false",
                 "--seed", "3", "-o", str(out)]) == 0
    said = capsys.readouterr().out
    assert json.loads((out / "result.json").read_text())["outcome"] == "quit"
    assert (f"continue with: chungus-bullet run --resume {out} --world {world} --annotator oracle --seed 3 "
            f"--set output.status=false" in said)
    assert (out / "session" / "labels.jsonl").read_text().strip()          # the first image's label is kept
    assert main(["run", "--resume", str(out), "--world", "lot", "--seed", "3"]) == 2    # another world
    assert "the session was recorded in" in capsys.readouterr().err


@pytest.mark.slow
def test_a_quit_at_a_prompt_resumes_into_the_uninterrupted_episode_twice_the_same(tmp_path):
    """Quit on the 3rd image with one of its pairs confirmed; resumed (twice, from copies): the
    episode, the labels (the quit image's confirmed pair too) and the trajectory of the run that
    was never interrupted, bit for bit."""
    import shutil

    spec = corridor_spec()
    full = run_episode(cfg("chungus", tmp_path / "full", hil__annotator="oracle"), spec)
    first = run_episode(cfg("chungus", tmp_path / "q"), spec, annotator=OracleQuitsMidImage(2))
    assert first.outcome == "quit" and first.labels == 4            # 1 + 2 + the quit image's one
    shutil.copytree(tmp_path / "q", tmp_path / "q2")
    runs = [run_episode(cfg("chungus", tmp_path / d, hil__annotator="oracle"), spec,
                        resume=str(tmp_path / d / "session")) for d in ("q", "q2")]
    for again in runs:
        assert any("resumed at t=" in n for n in again.notes)
        assert again.outcome == full.outcome and again.labels == full.labels
        assert again.images_annotated == full.images_annotated
        assert again.labelling_time_s == full.labelling_time_s
        assert again.trajectory == full.trajectory
    assert runs[0].trajectory == runs[1].trajectory


@pytest.mark.parametrize("backbone", ["embedded", "embedded-geo", "embedded-inv"])
def test_shipped_big_chungus_checkpoint_is_present_and_loads(backbone):
    from chungus_bullet.perception.checkpoints import load_big_chungus, shipped_checkpoint_path

    assert shipped_checkpoint_path(backbone).is_file()
    said = []
    model, note = load_big_chungus(None, said.append, backbone)
    assert model.backbone.name == backbone and model.trained
    assert "shipped default" in note and backbone in said[0]


def _frame():
    from ..nav.test_elevation import H, W, camera, render_depth

    K, T = camera()
    return SimpleNamespace(rgb=np.zeros((H, W, 3), np.uint8), depth=render_depth(K, T), K=K, T_world_cam=T), H, W


def test_vision_map_does_not_fuse_pixels_too_dark_to_see():
    """The vision methods' map skips pixels that show nothing (perception/visibility.py): a head
    that calls the unlit half of a night view an obstacle leaves those cells unknown."""
    from chungus_bullet.envs.jackal_nav import Sensors
    from chungus_bullet.nav.elevation import MapConfig
    from chungus_bullet.nav.methods import FixedPredictor, VisionMethod

    frame, H, W = _frame()
    rgb = np.full((H, W, 3), 110, np.uint8)
    rgb[:, : W // 2] = 3                                   # the left half is unlit
    frame.rgb, frame.noise = rgb, (0.04, 0.03)             # the dark lot's sensor
    pred = np.where(np.arange(W)[None, :] < W // 2, 0.0, 1.0).astype(np.float32) * np.ones((H, 1), np.float32)
    seen, lethal = {}, {}
    for mb in (0.0, 1.0):
        m = VisionMethod("chungus", FixedPredictor(lambda fr: pred), MapConfig((-5, -5, 10, 5), robot_radius=0.0),
                         min_snr=mb)
        assert m.update(Sensors(0, 0.0, frame), None) is None
        seen[mb], lethal[mb] = m.map.trav_seen.copy(), m.traction() < 0.2
    assert seen[1.0].sum() < 0.7 * seen[0.0].sum()
    # what is left of the dark side is the few pixels at the light's edge that the blur lifts
    assert lethal[0.0].sum() > 200 and lethal[1.0].sum() < 0.1 * lethal[0.0].sum()


def test_a_pending_ask_is_held_until_the_runner_has_stopped_the_robot():
    """VisionMethod.update returns the predictor's pending ask without fusing the frame (nor
    stepping anything); answer() asks, marks the old head's cells stale and fuses the new values."""
    from chungus_bullet.envs.jackal_nav import Sensors
    from chungus_bullet.nav.elevation import MapConfig
    from chungus_bullet.nav.methods import FixedPredictor, MethodEvent, VisionMethod

    frame, H, W = _frame()
    calls = []

    class Asking(FixedPredictor):
        def assess(self, fr, tick, visible=None, at=None):
            calls.append("assess")
            return None, "pending"

        def ask(self, pending):
            calls.append(("ask", pending))
            return np.zeros((H, W), np.float32), MethodEvent("000000", 2, 3.0, 0.01, 0.02)

    m = VisionMethod("chungus", Asking(None), MapConfig((-5, -5, 10, 5), robot_radius=0.0))
    ask = m.update(Sensors(0, 0.0, frame), None)
    assert ask.assessment == "pending" and ask.frame is frame and not m.map.trav_seen.any()
    assert m.update(Sensors(1, 0.1, frame), None) is None and calls == ["assess"]     # off the camera's cadence
    ev = m.answer(ask)
    assert ev.n_labels == 2 and calls[-1] == ("ask", "pending") and m.map.trav_seen.any()
    assert float(m.map.traversability[m.map.trav_seen].max()) == 0.0


def test_a_reroute_request_waits_for_a_frame_that_shows_its_cell():
    """HilPredictor's one pending request (hil/asks.py): the learner gets it with the cell's pixel in
    the first frame that shows the cell; while the cell is out of view it is looked for again, up
    to the request's `until` tick, and then dropped."""
    from chungus_bullet.hil.asks import AskRequest, Reason
    from chungus_bullet.run.predictors import HilPredictor, project_point

    frame, H, W = _frame()
    calls = []

    class Learner:
        known = {}

        def assess_frame(self, tick, fr, request=None, visible=None, target=None):
            calls.append((request, target))
            pred = SimpleNamespace(traversability=np.ones((H, W), np.float32))
            return SimpleNamespace(reason=None, prediction=pred, result=lambda: SimpleNamespace(threshold=1.0))

    class Model:
        navigation_deferred = staticmethod(lambda pred, gate=True: pred.traversability)

    learner = Learner()
    learner.model = Model()
    p = HilPredictor(learner)
    ahead, behind = (2.0, 0.0, 0.0), (-2.0, 0.0, 0.0)
    p.request(AskRequest(Reason.REROUTE, ahead, 10))
    assert not p.can_request
    p.assess(frame, 0)
    assert calls[-1][0].reason is Reason.REROUTE and calls[-1][1] == pytest.approx(project_point(ahead, frame))
    assert p.can_request
    p.request(AskRequest(Reason.REROUTE, behind, 10))
    p.assess(frame, 3)
    assert calls[-1] == (None, None) and p.pending is not None             # not in view: still looking
    p.assess(frame, 6)
    assert calls[-1] == (None, None) and p.pending is not None
    p.assess(frame, 12)                                                    # past `until`: given up
    assert calls[-1] == (None, None) and p.pending is None


def test_episode_head_is_the_robots_own_head_bit_for_bit(tmp_path):
    """The diagnosis tools read an episode through `episode_head`: the session's labels retrained
    with the episode's own head seed give the head the robot ended with (session/head.pt)."""
    import torch

    from chungus_bullet.perception.checkpoints import episode_head

    run_episode(cfg("chungus", tmp_path, seed=3), corridor_spec(), annotator=QuitAfter(2))
    with pytest.raises(UserError, match="unknown world 'test_corridor'"):
        episode_head(tmp_path)                  # not a preset: its world must be given
    res, spec, model = episode_head(tmp_path, corridor_spec())
    assert res["seed"] == 3 and spec.name == corridor_spec().name
    saved = torch.load(tmp_path / "session" / "head.pt", weights_only=False)["state"]["head"]
    mine = model.state_dict()["head"]
    assert saved.keys() == mine.keys() and all(torch.equal(saved[k], mine[k]) for k in saved)
    with pytest.raises(UserError, match="not a CHUNGUS episode folder"):
        episode_head(tmp_path / "session", corridor_spec())
    with pytest.raises(UserError, match="ran in world 'test_corridor', not 'lot'"):
        episode_head(tmp_path, "lot")


def test_novelty_record_replays_to_the_episodes_own_asks(tmp_path):
    """record_novelty writes every frame the learner looked at; replaying the trigger over its tokens
    (the other triggers' asks kept as they were) gives back the frames the robot asked about."""
    from chungus_bullet.cli import main
    from chungus_bullet.inspect.novelty import novelty_report
    from chungus_bullet.perception.novelty import replay

    r = run_episode(cfg("chungus", tmp_path, seed=3, output__record_novelty=True,
                        hil__second_gap=3),    # not the default: the record must keep it
                    corridor_spec(), annotator=QuitAfter(4))
    with np.load(tmp_path / "novelty.npz") as z:
        rec = {k: z[k] for k in z.files}
    n = len(rec["tick"])
    assert n >= 5 and rec["token"].shape == (n, 384) and rec["pose"].shape == (n, 3)
    assert np.all(np.diff(rec["tick"]) > 0) and np.all(np.diff(rec["t"]) >= 0)
    asked = list(np.flatnonzero(rec["asked"]))
    assert len(asked) == r.images_annotated + 1                 # + the frame the annotator quit on
    assert math.isinf(rec["tau"][0]) and rec["reason"][0] == "novel" and float(rec["alpha"]) == 1.0
    forced = [i for i in asked if rec["reason"][i] != "novel"]
    gap = int(rec["second_gap"])
    assert gap == 3
    assert replay(rec["token"], 1.0, forced=forced, second_gap=gap) == asked
    # the learner's own numbers: each frame after the second image was novel exactly when d_new >= tau
    late = np.isfinite(rec["tau"])
    assert np.array_equal((rec["d_new"] >= rec["tau"])[late], (rec["reason"] == "novel")[late])
    out = subprocess.run([sys.executable, "-m", "chungus_bullet.cli", "inspect", "novelty", str(tmp_path)],
                         capture_output=True, text=True, cwd=REPO)
    assert out.returncode == 0, out.stderr
    assert "| yes |" in out.stdout and "2nd at frame 3" in out.stdout
    assert main(["inspect", "novelty", str(tmp_path / "nope")]) == 2
    import shutil

    # a resumed drive (its snapshot) goes on recording: the quit frame's row once, then on
    cont = tmp_path / "cont"
    shutil.copytree(tmp_path / "session", cont / "session")
    run_episode(cfg("chungus", cont, seed=3, output__record_novelty=True, hil__second_gap=3), corridor_spec(),
                resume=str(cont / "session"), annotator=QuitAfter(1))
    with np.load(cont / "novelty.npz") as z:
        rec1 = {k: z[k] for k in z.files}
    assert len(rec1["tick"]) > n and np.array_equal(rec1["token"][:n], rec["token"])
    assert np.all(np.diff(rec1["tick"]) > 0) and len(rec1["prior"]) == 0
    asked1 = list(np.flatnonzero(rec1["asked"]))
    assert asked1[:len(asked)] == asked and len(asked1) == len(asked) + 1
    assert replay(rec1["token"], 1.0, forced=[i for i in asked1 if rec1["reason"][i] != "novel"],
                  second_gap=gap) == asked1
    # a session without its drive snapshot starts the drive again: the session's images are the index
    # it starts from
    again = tmp_path / "again"
    shutil.copytree(tmp_path / "session", again / "session")
    shutil.rmtree(again / "session" / "drive")
    run_episode(cfg("chungus", again, seed=3, output__record_novelty=True), corridor_spec(),
                resume=str(again / "session"), annotator=QuitAfter(2))
    with np.load(again / "novelty.npz") as z:
        rec2 = {k: z[k] for k in z.files}
    assert len(rec2["prior"]) == r.images_annotated
    asked2 = list(np.flatnonzero(rec2["asked"]))
    forced2 = [i for i in asked2 if rec2["reason"][i] != "novel"]
    assert rec2["known"].sum() == r.images_annotated and not (rec2["known"] & rec2["asked"]).any()
    assert replay(rec2["token"], 1.0, forced=forced2, prior=rec2["prior"], check=~rec2["known"], second_gap=gap) == asked2
    assert replay(rec2["token"], 1.0, forced=forced2, check=~rec2["known"], second_gap=gap) != asked2   # without: an empty index
    out = io.StringIO()
    assert novelty_report([again], out) == 0 and "| yes |" in out.getvalue(), out.getvalue()


def test_max_images_caps_the_images_asked(tmp_path):
    """hil.max_images N: the learner stops asking after N images; the robot drives on that head."""
    r = run_episode(cfg("chungus", tmp_path, seed=3, limits__timeout_s=8.0, hil__max_images=2), corridor_spec())
    assert r.images_annotated == 2 and r.labels >= 3                 # uncapped, these 8 s ask 6
    assert r.ticks >= 40                                            # it drove on after the cap
    assert json.loads((tmp_path / "result.json").read_text())["config"]["hil"]["max_images"] == 2
    for bad in (0, -1, 2.5):
        with pytest.raises(UserError, match="max_images must be an integer"):
            cfg("chungus", hil__max_images=bad)


def test_the_python_api_runs_an_episode_and_returns_what_result_json_holds(tmp_path):
    from chungus_bullet import EpisodeResult
    from chungus_bullet import RunConfig as TopConfig
    from chungus_bullet import run_episode as top_run

    cfg = TopConfig(method="lidar").updated({"output.status": False, "output.dir": str(tmp_path)})
    r = top_run(cfg, corridor_spec())
    assert isinstance(r, EpisodeResult) and r.outcome == "crash"
    assert EpisodeResult.load(tmp_path) == r


def test_run_refuses_an_output_that_is_a_file_and_takes_the_terminal_display_options(tmp_path):
    from chungus_bullet.cli import main

    f = tmp_path / "a_file"
    f.write_text("x")
    assert main(["run", "-o", str(f)]) == 2
    p = subprocess.run([sys.executable, "-m", "chungus_bullet.cli", "run", "--show-image", str(tmp_path / "v.png"),
                        "--ascii", "--print-config"], capture_output=True, text=True, cwd=REPO)
    assert p.returncode == 0 and f'show_image = "{tmp_path / "v.png"}"' in p.stdout and "ascii = true" in p.stdout


class ConfirmOneThenQuit(QuitAfter):
    """Labels `n` images, then confirms the first pair of the next one and quits."""

    def annotate_image(self, requests, on_confirm=None, on_undo=None):
        if self.images >= self.n:
            r = requests[0]
            on_confirm(r, r.label(0), 1.5)
            return None
        return super().annotate_image(requests, on_confirm, on_undo)


class OracleQuitsMidImage(QuitAfter):
    """The oracle for `n` images, then the oracle's answer to the next image's first pair, then quit."""

    def annotate_image(self, requests, on_confirm=None, on_undo=None):
        if self.images >= self.n:
            self.oracle.annotate_image(requests[:1], on_confirm=on_confirm, on_undo=on_undo)
            return None
        return super().annotate_image(requests, on_confirm, on_undo)


def test_a_quit_counts_every_confirmed_label_and_ctrl_c_while_driving_is_a_quit(tmp_path):
    r = run_episode(cfg("chungus", tmp_path / "q", seed=3), corridor_spec(), annotator=ConfirmOneThenQuit(2))
    journal = [json.loads(x) for x in (tmp_path / "q" / "session" / "labels.jsonl").read_text().splitlines()]
    # the image quit with one pair confirmed counts as labelled (its label is used); the asks that ended
    # in a label event are the two before it
    assert r.outcome == "quit" and r.labels == sum(1 for x in journal if x["op"] == "label") and r.images_annotated == 3
    assert sum(r.asks.values()) == 2

    import gymnasium as gym

    class CtrlC(gym.Wrapper):                       # presses Ctrl-C as tick 5 begins
        def step(self, action):
            out = self.env.step(action)
            if self.env.unwrapped.tick == 5:
                raise KeyboardInterrupt
            return out

        def brake(self):
            return self.env.brake()

    r = run_episode(cfg("lidar", tmp_path / "c"), corridor_spec(), wrappers=[CtrlC])
    assert r.outcome == "quit" and r.failure_reason == "interrupted (Ctrl-C)" and r.ticks == 5
    assert json.loads((tmp_path / "c" / "result.json").read_text())["outcome"] == "quit"
    assert (tmp_path / "c" / "trajectory.png").is_file()


def test_resume_without_a_drive_snapshot_keeps_the_earlier_result(tmp_path, monkeypatch):
    """An episode run with output.snapshots=false (or a session from before them): the drive starts
    again, the earlier result kept beside."""
    import chungus_bullet.hil.annotators as annotators
    from chungus_bullet.cli import main

    world = tmp_path / "corridor.json"
    world.write_text(json.dumps(corridor_world()))
    out = tmp_path / "run"
    monkeypatch.setattr(annotators, "make_annotator", lambda *a, **k: QuitAfter(1))
    base = ["run", "--world", str(world), "--annotator", "oracle", "--set", "output.status=false",
            "--set", "limits.timeout_s=3", "--set", "output.snapshots=false"]
    assert main([*base, "-o", str(out)]) == 0
    first = (out / "result.json").read_text()
    main([*base, "--resume", str(out)])
    assert (out / "result.1.json").read_text() == first and (out / "result.json").is_file()

