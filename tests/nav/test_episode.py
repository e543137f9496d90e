"""End-to-end episodes on a small hand-written world (tests/nav/worlds.py), one per method."""
import json
import math
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from chungus_bullet.errors import UserError
from chungus_bullet.nav.episode import EpisodeConfig, config_mismatch, config_record, run_episode

from .worlds import corridor_spec, corridor_world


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
    # the map's occlusion-shadow setting, where there is a camera map
    assert data["shadow_px"] == (None if data["method"] in ("blind", "lidar") else EpisodeConfig().shadow_px)
    # the config that ran it, which a cached result is checked against
    assert data["config"]["method"] == data["method"] and data["config"]["seed"] == data["seed"]


def test_blind_drives_straight_into_the_low_block(tmp_path):
    r = run_episode(corridor_spec(), EpisodeConfig(method="blind", status=False), out=tmp_path)
    assert r.outcome == "crash" and "parking_block" in r.failure_reason
    assert 3.0 < r.trajectory[-1][1] < 4.2                          # at the block (x = 4)
    assert r.images_annotated == 0 and r.labels == 0
    check_folder(tmp_path, r)


def test_lidar_misses_the_low_block(tmp_path):
    r = run_episode(corridor_spec(), EpisodeConfig(method="lidar", status=False), out=tmp_path)
    assert r.outcome == "crash" and "parking_block" in r.failure_reason
    assert r.stage_ms_per_call["render"] > 0 and r.stage_ms_per_call["mapping"] > 0
    check_folder(tmp_path, r)


def test_episode_is_deterministic():
    a = run_episode(corridor_spec(), EpisodeConfig(method="lidar", status=False, seed=4))
    b = run_episode(corridor_spec(), EpisodeConfig(method="lidar", status=False, seed=4))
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
    stuck = run_episode(spec, EpisodeConfig(method="blind", status=False, stuck_time=4.0),
                        sim_factory=lambda s, c: FakeSim(s, c))
    assert stuck.outcome == "stuck" and 1.9 < stuck.trajectory[-1][1] < 3.0
    timeout = run_episode(spec, EpisodeConfig(method="blind", status=False, stuck_time=100.0, timeout_s=5.0),
                          sim_factory=lambda s, c: FakeSim(s, c))
    assert timeout.outcome == "timeout"
    ok = run_episode(spec, EpisodeConfig(method="blind", status=False),
                     sim_factory=lambda s, c: FakeSim(s, c, mud=False))
    assert ok.success and ok.waypoints_reached == 1
    assert abs(ok.trajectory[-1][1] - 10.0) <= 0.8 + 0.15
    # the default timeout is 60 s + 3x the shortest feasible route at top speed: around the block
    assert ok.route_length_m == pytest.approx(10.0)
    assert 10.3 < ok.shortest_path_m < 12.0
    assert ok.timeout_s == pytest.approx(60.0 + 3.0 * ok.shortest_path_m / EpisodeConfig().max_speed, abs=0.01)
    assert timeout.timeout_s == 5.0


def test_bad_method_is_a_user_error():
    with pytest.raises(UserError):
        EpisodeConfig(method="wvn")
    with pytest.raises(UserError, match="shadow-px"):
        EpisodeConfig(shadow_px=-1)


def test_a_stored_result_is_checked_against_the_config_asked_for():
    cfg = EpisodeConfig(method="chungus", selection="smart-both", second_gap=3, status=False)
    rec = config_record(cfg)
    assert rec["selection"] == "smart-both" and rec["second_gap"] == 3
    assert "status" not in rec and "record_novelty" not in rec       # they cannot change an episode
    stored = {"method": "chungus", "seed": 0, "config": rec}
    assert config_mismatch(stored, cfg) == []
    assert config_mismatch(stored, EpisodeConfig(method="chungus", selection="smart-both", second_gap=3,
                                                 record_novelty=True)) == []
    diff = config_mismatch(stored, EpisodeConfig(method="chungus", status=False))
    assert diff == ["selection: 'smart-both', not 'smart'", "second_gap: 3, not 1"]
    # a result written before the config was recorded: checked on what it did record
    old = {"method": "chungus", "seed": 2, "alpha": 1.0, "selection": "smart", "shadow_px": 8}
    assert config_mismatch(old, EpisodeConfig(method="chungus", seed=2)) == []
    assert config_mismatch(old, EpisodeConfig(method="chungus", seed=2, alpha=2.0)) == ["alpha: 1.0, not 2.0"]


def test_bench_nav_refuses_a_cached_episode_from_another_config(tmp_path):
    """An --out folder whose episode ran with another selection is not tabulated as this one."""
    bench = Path(__file__).resolve().parents[2] / "tools" / "bench_nav.py"
    d = tmp_path / "forest-forest" / "chungusa1-unfr-sh8-rr" / "seed0"
    d.mkdir(parents=True)
    rec = config_record(EpisodeConfig(method="chungus", selection="random"))
    (d / "result.json").write_text(json.dumps({"world": "forest", "task": "forest", "method": "chungus",
                                               "seed": 0, "config": rec}))
    p = subprocess.run([sys.executable, str(bench), "--tasks", "forest:forest", "--methods", "chungus",
                        "--seeds", "0", "--out", str(tmp_path), "--report"], capture_output=True, text=True)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert "another config (selection: 'random', not 'smart')" in p.stderr and "--fresh" in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


def test_run_command_writes_folder(tmp_path):
    from chungus_bullet.cli import main

    world = tmp_path / "corridor.json"
    world.write_text(json.dumps(corridor_world()))
    out = tmp_path / "run"
    rc = main(["run", "--world", str(world), "--method", "blind", "--quiet", "-o", str(out)])
    assert rc == 1                                                  # the blind robot crashes
    assert json.loads((out / "result.json").read_text())["outcome"] == "crash"
    assert main(["run", "--world", str(tmp_path / "nope.json"), "--method", "blind"]) == 2
    assert main(["run", "--world", str(world), "--second-gap", "0", "-o", str(tmp_path / "gap")]) == 2
    assert not (tmp_path / "gap").exists()                          # refused before anything ran


@pytest.mark.slow
def test_chungus_with_oracle_reaches_goal(tmp_path):
    """A success rate, as in the paper's table: HiL outcomes depend on the seed (which pixels are
    asked; seed 0 gets stuck here after 8 images, seeds 1 and 2 succeed), so 2 of 3 seeds must."""
    results = []
    for seed in (0, 1, 2):
        out = tmp_path / f"seed{seed}"
        r = run_episode(corridor_spec(), EpisodeConfig(method="chungus", annotator="oracle", status=False,
                                                       video=seed == 0, seed=seed), out=out)
        results.append(r)
        assert 1 <= r.images_annotated <= 25 and r.labels >= r.images_annotated
        assert r.labelling_time_s == pytest.approx(1.5 * r.labels)
        assert (out / "session" / "labels.jsonl").exists()
        check_folder(out, r)
    assert (tmp_path / "seed0" / "episode.mp4").stat().st_size > 10000
    assert sum(r.success for r in results) >= 2, [r.summary() for r in results]


@pytest.mark.slow
def test_chungus_with_a_repredicted_map_reaches_goal():
    """--repredict-map end to end (the map's feature layer, every retrain re-valued): 2 of 3 seeds."""
    results = [run_episode(corridor_spec(), EpisodeConfig(method="chungus", annotator="oracle", status=False,
                                                          seed=seed, repredict_map=True), out=None)
               for seed in (0, 1, 2)]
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


def test_quitting_a_run_saves_exits_0_and_says_how_to_resume(tmp_path, monkeypatch, capsys):
    """`q` is the user's choice, not a failure: exit 0 and the exact command that continues; a
    resume in another world than the session's is a one-line error."""
    import chungus_bullet.hil.annotators as annotators
    from chungus_bullet.cli import main

    monkeypatch.setattr(annotators, "make_annotator", lambda *a, **k: QuitAfter(1))
    world = tmp_path / "corridor.json"
    world.write_text(json.dumps(corridor_world()))
    out = tmp_path / "run"
    assert main(["run", "--world", str(world), "--annotator", "oracle", "--quiet", "--seed", "3", "-o", str(out)]) == 0
    said = capsys.readouterr().out
    assert json.loads((out / "result.json").read_text())["outcome"] == "quit"
    assert f"continue with: chungus-bullet run --resume {out} --world {world} --seed 3" in said
    assert (out / "session" / "labels.jsonl").read_text().strip()          # the first image's label is kept
    assert main(["run", "--resume", str(out), "--seed", "3"]) == 2            # without --world: the lot, not its world
    assert "the session was recorded in world" in capsys.readouterr().err


@pytest.mark.slow
def test_chungus_resume_continues_the_session(tmp_path):
    spec = corridor_spec()
    first = run_episode(spec, EpisodeConfig(method="chungus", status=False), out=tmp_path, annotator=QuitAfter(3))
    assert first.outcome == "quit" and first.images_annotated == 3
    again = run_episode(spec, EpisodeConfig(method="chungus", status=False), out=tmp_path,
                        resume=str(tmp_path / "session"))
    assert any("resumed" in n for n in again.notes)
    assert again.images_annotated >= 3
    # the first three images were not asked again: the resumed run asked for fewer new images
    assert len(again.label_events) <= again.images_annotated - 3 + 1


@pytest.mark.parametrize("backbone", ["embedded", "embedded-geo"])
def test_shipped_big_chungus_checkpoint_is_present_and_loads(backbone):
    from chungus_bullet.nav.episode import load_big_chungus, shipped_checkpoint_path

    assert shipped_checkpoint_path(backbone).is_file()
    said = []
    model, note = load_big_chungus(None, 0, said.append, backbone)
    assert model.backbone.name == backbone and model.trained
    assert "shipped default" in note and backbone in said[0]


def test_vision_map_does_not_fuse_pixels_too_dark_to_see():
    """The vision methods' map skips pixels that show nothing (perception/visibility.py): a head
    that calls the unlit half of a night view an obstacle leaves those cells unknown."""
    from types import SimpleNamespace

    from chungus_bullet.nav.methods import Timings, VisionMethod
    from .test_elevation import H, W, camera, render_depth

    K, T = camera()
    depth = render_depth(K, T)
    rgb = np.full((H, W, 3), 110, np.uint8)
    rgb[:, : W // 2] = 3                                   # the left half is unlit
    frame = SimpleNamespace(rgb=rgb, depth=depth, K=K, T_world_cam=T, noise=(0.04, 0.03))   # the dark lot's sensor
    sim = SimpleNamespace(camera=lambda: frame)
    pred = np.where(np.arange(W)[None, :] < W // 2, 0.0, 1.0).astype(np.float32) * np.ones((H, 1), np.float32)
    seen, lethal = {}, {}
    for mb in (0.0, 1.0):
        m = VisionMethod("chungus", lambda fr, tick, visible=None: (pred, None), (-5, -5, 10, 5), robot_radius=0.0,
                         trav_prior=0.5, min_snr=mb)
        m.update(sim, None, 0, Timings())
        seen[mb], lethal[mb] = m.map.trav_seen.copy(), m.traction() < 0.2
    assert seen[1.0].sum() < 0.7 * seen[0.0].sum()
    # what is left of the dark side is the few pixels at the light's edge that the blur lifts
    assert lethal[0.0].sum() > 200 and lethal[1.0].sum() < 0.1 * lethal[0.0].sum()


def test_only_a_blocked_ask_forces_a_frame_off_the_perception_cadence():
    """A blocked ask renders a frame on the next tick; a pending re-route ask waits for the next
    regular frame (every `every` ticks), so a trigger that then asks nothing leaves the episode's
    frames as they were. The light weighting reaches the map: a lit view's obstacle outlasts a
    dim view's ground."""
    from types import SimpleNamespace

    from chungus_bullet.nav.methods import Timings, VisionMethod
    from .test_elevation import H, W, camera, render_depth

    K, T = camera()
    depth = render_depth(K, T)
    frames = []
    frame = SimpleNamespace(rgb=np.full((H, W, 3), 200, np.uint8), depth=depth, K=K, T_world_cam=T, noise=(0.04, 0.03))
    sim = SimpleNamespace(camera=lambda: frames.append(1) or frame)

    from chungus_bullet.nav.episode import HilPredictor

    class Pred:
        pending = None
        value = 0.0
        needs_frame = HilPredictor.needs_frame          # the rule under test

        def __call__(self, fr, tick, visible=None):
            self.pending = None
            return np.full((H, W), self.value, np.float32), None

    for light in (False, True):
        p = Pred()
        m = VisionMethod("chungus", p, (-5, -5, 10, 5), robot_radius=0.0, every=3, light_weighting=light)
        frames.clear()
        m.update(sim, None, 0, Timings())                    # a regular frame: lit, obstacle
        p.pending = "reroute"
        assert m.update(sim, None, 1, Timings()) is None and len(frames) == 1
        p.pending = "blocked"
        m.update(sim, None, 2, Timings())
        assert len(frames) == 2 and p.pending is None
        seen = m.map.trav_seen.copy()
        frame.rgb = np.full((H, W, 3), 25, np.uint8)          # dim: confidence ~0.45
        p.value = 1.0
        m.update(sim, None, 3, Timings())
        frame.rgb = np.full((H, W, 3), 200, np.uint8)
        p.value = 0.0
        v = float(np.median(m.map.traversability[seen]))
        assert (v < 0.3) if light else (v == pytest.approx(0.7))


def test_a_step_ask_goes_to_the_learner_with_the_cells_pixel_and_waits_while_out_of_view():
    """HilPredictor with a pending "step" (nav/stepask.py): the learner gets force="step" and the
    pixel of the cell when the frame shows it; a cell out of view is looked for again in the next
    frames (up to `pending_until`), as a re-route ask's; neither forces a frame."""
    from types import SimpleNamespace

    from chungus_bullet.nav.episode import HilPredictor, project_point
    from .test_elevation import H, W, camera, render_depth

    K, T = camera()
    frame = SimpleNamespace(rgb=np.zeros((H, W, 3), np.uint8), depth=render_depth(K, T), K=K, T_world_cam=T)
    calls = []

    class Learner:
        known = {}

        def observe_frame(self, tick, fr, force=None, visible=None, target=None):
            calls.append((force, target))
            pred = SimpleNamespace(traversability=np.ones((H, W), np.float32))
            return SimpleNamespace(asked=False, prediction=pred)

    class Model:
        navigation_traversability = staticmethod(lambda pred, gate=True: pred.traversability)

    learner = Learner()
    learner.model = Model()
    p = HilPredictor(learner)
    ahead, behind = (2.0, 0.0, 0.0), (-2.0, 0.0, 0.0)
    p.pending, p.pending_target, p.pending_until = "step", ahead, 10
    assert not p.needs_frame
    p(frame, 0)
    assert calls[-1][0] == "step" and calls[-1][1] == pytest.approx(project_point(ahead, frame))
    p.pending, p.pending_target, p.pending_until = "step", behind, 10
    p(frame, 3)
    assert calls[-1] == (None, None) and p.waiting == ("step", behind)
    p(frame, 6)                                                     # still looking for it
    assert calls[-1] == (None, None) and p.waiting == ("step", behind)
    p(frame, 12)                                                    # past pending_until: given up
    assert calls[-1] == (None, None) and p.waiting is None


def test_the_terrain_ask_gets_the_route_ahead_in_pixels_and_never_asks_twice_at_one_place():
    """HilPredictor with a route (the terrain trigger, hil/terrain.py): the learner gets the route's
    points as pixels of this frame (NaN where out of view) and their metres along; once it asked
    about one of them, the route's points within `terrain_avoid` of it are no longer offered."""
    from types import SimpleNamespace

    from chungus_bullet.nav.episode import HilPredictor, project_point
    from .test_elevation import H, W, camera, render_depth

    K, T = camera()
    frame = SimpleNamespace(rgb=np.zeros((H, W, 3), np.uint8), depth=render_depth(K, T), K=K, T_world_cam=T)
    calls = []
    ask = {"index": None}

    class Learner:
        known = {}

        def observe_frame(self, tick, fr, force=None, visible=None, target=None, route=None):
            calls.append(route)
            pred = SimpleNamespace(traversability=np.ones((H, W), np.float32))
            k = ask["index"]
            return SimpleNamespace(asked=k is not None, reason="terrain", route_index=k, prediction=pred,
                                   frame_id=str(tick), labels=[1, 2] if k is not None else [], annotation_s=0.0,
                                   annotation_wall_s=0.0, retrain_s=0.0, quit=False)

    class Model:
        navigation_traversability = staticmethod(lambda pred, gate=True: pred.traversability)

    learner = Learner()
    learner.model = Model()
    p = HilPredictor(learner)
    p(frame, 0)
    assert calls[-1] is None                                        # no route function: nothing passed
    pts = np.stack([np.linspace(-1.0, 4.0, 51), np.zeros(51)], 1)  # a straight route, from behind the robot
    p.route_fn = lambda: pts
    p(frame, 3)
    pix, along = calls[-1]
    assert pix.shape == (51, 2) and along[-1] == pytest.approx(5.0)
    seen = np.isfinite(pix).all(1)
    assert not seen[0] and seen[-1]                                 # behind the camera: not in view
    k = int(np.nonzero(seen)[0][-1])
    assert pix[k] == pytest.approx(project_point((pts[k, 0], pts[k, 1], 0.0), frame))
    ask["index"] = k
    p(frame, 6)                                                     # the learner asks about point k
    assert p.terrain_asked == [tuple(pts[k])]
    ask["index"] = None
    p(frame, 9)
    pix2, _ = calls[-1]
    near = np.hypot(*(pts - pts[k]).T) < p.terrain_avoid
    assert not np.isfinite(pix2[near]).any() and np.isfinite(pix2[~near & seen]).all()


def test_episode_head_is_the_robots_own_head_bit_for_bit(tmp_path):
    """The diagnosis tools read an episode through `episode_head`: the session's labels retrained
    with the episode's own head seed give the head the robot ended with (session/head.pt)."""
    import torch

    from chungus_bullet.nav.episode import episode_head

    run_episode(corridor_spec(), EpisodeConfig(method="chungus", status=False, seed=3), out=tmp_path,
                annotator=QuitAfter(2))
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
    from chungus_bullet.perception.novelty import replay

    r = run_episode(corridor_spec(), EpisodeConfig(method="chungus", status=False, seed=3, record_novelty=True,
                                                   second_gap=3),    # not the default: the record must keep it
                    out=tmp_path, annotator=QuitAfter(4))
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
    out = subprocess.run([sys.executable, "tools/diag_novelty.py", str(tmp_path)], capture_output=True, text=True,
                         cwd=Path(__file__).resolve().parents[2])
    assert out.returncode == 0, out.stderr
    assert "| yes |" in out.stdout and "2nd at frame 3" in out.stdout
    bad = subprocess.run([sys.executable, "tools/diag_novelty.py", str(tmp_path / "nope")], capture_output=True,
                         text=True, cwd=Path(__file__).resolve().parents[2])
    assert bad.returncode == 2 and bad.stderr.startswith("error:") and "Traceback" not in bad.stderr
    # a resumed run records the session's images as the index it starts from
    again = tmp_path / "again"
    import shutil
    shutil.copytree(tmp_path / "session", again / "session")
    run_episode(corridor_spec(), EpisodeConfig(method="chungus", status=False, seed=3, record_novelty=True),
                out=again, resume=str(again / "session"), annotator=QuitAfter(2))
    with np.load(again / "novelty.npz") as z:
        rec2 = {k: z[k] for k in z.files}
    assert len(rec2["prior"]) == r.images_annotated
    asked2 = list(np.flatnonzero(rec2["asked"]))
    forced2 = [i for i in asked2 if rec2["reason"][i] != "novel"]
    assert rec2["known"].sum() == r.images_annotated and not (rec2["known"] & rec2["asked"]).any()
    assert replay(rec2["token"], 1.0, forced=forced2, prior=rec2["prior"], check=~rec2["known"], second_gap=gap) == asked2
    assert replay(rec2["token"], 1.0, forced=forced2, check=~rec2["known"], second_gap=gap) != asked2   # without: an empty index
    out = subprocess.run([sys.executable, "tools/diag_novelty.py", str(again)], capture_output=True, text=True,
                         cwd=Path(__file__).resolve().parents[2])
    assert out.returncode == 0 and "| yes |" in out.stdout, out.stdout + out.stderr


def test_max_images_caps_the_images_asked(tmp_path):
    """--max-images N: the learner stops asking after N images; the robot drives on that head."""
    cfg = EpisodeConfig(method="chungus", status=False, seed=3, timeout_s=8.0, max_labels_images=2)
    r = run_episode(corridor_spec(), cfg, out=tmp_path)
    assert r.images_annotated == 2 and r.labels >= 3                 # uncapped, these 8 s ask 6
    assert r.ticks >= 40                                            # it drove on after the cap
    assert json.loads((tmp_path / "result.json").read_text())["config"]["max_labels_images"] == 2
    for bad in (0, -1, 2.5):
        with pytest.raises(UserError, match="--max-images must be an integer >= 1"):
            EpisodeConfig(max_labels_images=bad)
    with pytest.raises(UserError, match="--max-images caps the images CHUNGUS asks; lidar asks none"):
        EpisodeConfig(method="lidar", max_labels_images=5)
