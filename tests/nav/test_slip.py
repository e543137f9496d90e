"""The slip trigger (nav/slip.py) and the predictor's slip ask (nav/episode.HilPredictor)."""
from collections import deque
from types import SimpleNamespace

import numpy as np
import pytest

from chungus_bullet.nav.slip import SlipDetector


def drive(det, speeds, xy=(0.0, 0.0), v_cmd=0.7, dt=0.1, t0=0.0):
    """Feed (commanded, achieved) forward speeds tick by tick; the ticks at which it fired."""
    return [k for k, v in enumerate(speeds) if det.update(t0 + k * dt, xy, v_cmd, v)]


def test_it_fires_after_hold_seconds_of_slip_and_not_on_good_ground():
    det = SlipDetector(ratio=0.6, min_cmd=0.3, hold=0.3)
    assert drive(det, [0.63] * 30) == []                       # short grass: 0.9 of the command
    assert drive(det, [0.49] * 30) == []                       # tall grass: 0.7
    fired = drive(det, [0.63] * 5 + [0.32] * 10)                # mud: 0.45
    assert fired == [8]                                         # 0.3 s after the slip began (ticks 5, 6, 7, 8)


def test_the_reference_is_gripping_ground_at_least_ref_back_before_the_slip_point():
    from chungus_bullet.nav.slip import REF_BACK
    det = SlipDetector(hold=0.3)
    xs = np.arange(20) * 0.1                                    # 0.1 m a tick along x
    speeds = [0.63] * 10 + [0.32] * 10                          # grips up to x = 0.9, slips from x = 1.0
    fired = [k for k in range(20) if det.update(0.1 * k, (xs[k], 0.0), 0.7, speeds[k])]
    assert fired == [13]                                        # at x = 1.3
    assert det.reference == pytest.approx((0.3, 0.0))           # 0.6 m before the last grip (x = 0.9)
    assert 0.9 - det.reference[0] >= REF_BACK - 1e-9
    det = SlipDetector(hold=0.3)
    assert drive(det, [0.32] * 10) == [3] and det.reference is None     # it never gripped: no reference


def test_while_another_ask_is_pending_it_keeps_track_and_fires_once_it_may():
    det = SlipDetector(hold=0.3)
    xs = np.arange(20) * 0.1
    speeds = [0.63] * 10 + [0.32] * 10
    fired = [k for k in range(20) if det.update(0.1 * k, (xs[k], 0.0), 0.7, speeds[k], can_ask=k >= 16)]
    assert fired == [16] and det.reference == pytest.approx((0.3, 0.0))


def test_a_short_slip_or_a_slow_command_does_not_fire():
    det = SlipDetector(hold=0.3)
    assert drive(det, [0.63, 0.32, 0.32, 0.63, 0.32, 0.32, 0.63] * 4) == []   # never 0.3 s in a row
    assert drive(det, [0.05] * 20, v_cmd=0.2) == []             # turning on the spot: commanded < min_cmd


def test_it_fires_once_per_place():
    det = SlipDetector(hold=0.3, avoid_radius=2.0)
    assert drive(det, [0.3] * 10 + [0.63], xy=(0.0, 0.0)) == [3]          # fires once, then not again here
    assert drive(det, [0.3] * 10 + [0.63], xy=(1.5, 0.0), t0=5.0) == []   # within 2 m of the first
    assert drive(det, [0.3] * 10, xy=(2.5, 0.0), t0=9.0) == [3]
    assert det.asked == [(0.0, 0.0), (2.5, 0.0)]
    with pytest.raises(ValueError):
        SlipDetector(ratio=1.5)


def test_the_slip_ask_asks_about_an_earlier_frame_that_saw_the_ground_under_the_robot():
    """HilPredictor with a pending "slip" ask: the learner is asked about the most recent kept frame
    that saw the robot's position from at least SEEN_FROM m away, with that point's pixel as the
    target, and the current frame's map values come from the learner's head afterwards."""
    from chungus_bullet.nav.episode import HilPredictor, project_point
    from chungus_bullet.nav.slip import SEEN_FROM
    from .test_elevation import H, W, camera, render_depth

    def frame_at(x):
        K, T = camera(x=x)
        return SimpleNamespace(rgb=np.full((H, W, 3), int(10 * x), np.uint8), depth=render_depth(K, T), K=K,
                               T_world_cam=T)

    calls = []

    class Learner:
        known = {}

        def observe_frame(self, tick, fr, force=None, visible=None, target=None, route=None):
            calls.append((tick, force, target))
            pred = SimpleNamespace(traversability=np.ones((H, W), np.float32))
            asked = force == "slip"
            return SimpleNamespace(asked=asked, reason=force, prediction=pred, frame_id=f"{tick:06d}",
                                   labels=[1, 2] if asked else [], annotation_s=3.0, annotation_wall_s=0.0,
                                   retrain_s=0.1, quit=False)

        def predict(self, rgb):
            calls.append(("predict", int(rgb[0, 0, 0])))
            return SimpleNamespace(traversability=np.zeros((H, W), np.float32))

    class Model:
        navigation_traversability = staticmethod(lambda pred, gate=True: pred.traversability)

    learner = Learner()
    learner.model = Model()
    p = HilPredictor(learner)
    p.recent = deque(maxlen=5)
    for k in range(8):                                          # the robot drives along +x, 0.2 m a frame
        p(frame_at(0.2 * k), 3 * k)
    here = (1.6, 0.0, 0.0)                                      # ... and slips where the last frame was taken
    p.pending, p.pending_target = "slip", (here, None)
    trav, event = p(frame_at(1.6), 24)
    tick, force, target = calls[-2]
    # the newest kept frame at least SEEN_FROM behind: x = 1.6 - 0.8 = 0.8 m, tick 12
    assert force == "slip" and tick == 12 and 1.6 - 0.2 * (tick // 3) >= SEEN_FROM
    assert target == pytest.approx(project_point(here, frame_at(0.2 * (tick // 3))))
    # with the gripping ground before it: the newest frame that shows both far enough apart
    q = HilPredictor(learner)
    q.recent = deque(maxlen=10)
    for k in range(8):
        q(frame_at(0.2 * k), 3 * k)
    slip, grip = (2.2, 0.0, 0.0), (1.6, 0.0, 0.0)
    q.pending, q.pending_target = "slip", (slip, grip)
    q(frame_at(1.6), 24)
    tick, force, target = calls[-2]
    f = frame_at(0.2 * (tick // 3))
    assert len(target) == 4 and target == pytest.approx((*project_point(slip, f), *project_point(grip, f)))
    assert 2.2 - 0.2 * (tick // 3) >= SEEN_FROM
    newer = [frame_at(0.2 * (t // 3)) for t in range(tick + 3, 24, 3)]      # ... the newest frame showing both
    assert newer and all(project_point(grip, g) is None for g in newer)
    assert calls[-1] == ("predict", 16)                         # the current frame, from the retrained head
    assert event.reason == "slip" and event.n_labels == 2 and (trav == 0).all()
    # nothing kept saw it (behind every kept frame's camera): the frame goes on as usual
    p.pending, p.pending_target = "slip", ((-5.0, 0.0, 0.0), None)
    p(frame_at(1.8), 27)
    assert calls[-1] == (27, None, None)
    # a kept frame already labelled is not asked about again
    learner.known = {"000012": None}
    p.pending, p.pending_target = "slip", ((2.2, 0.0, 0.0), None)
    p(frame_at(2.0), 30)
    assert calls[-2][1] == "slip" and calls[-2][0] not in (12,) and 2.2 - 0.2 * (calls[-2][0] // 3) >= SEEN_FROM


@pytest.mark.slow
def test_a_slip_ask_in_an_episode_ranks_the_mud_against_the_asphalt_before_it(tmp_path):
    """End to end (pybullet, oracle): a mud strip lies across the route; the wheels slip on it, and
    the slip ask's intra pair has its first pixel on the mud and its second on the asphalt the
    robot drove on before, in an earlier frame, answered "the asphalt is better"."""
    import json

    from chungus_bullet.nav.episode import EpisodeConfig, run_episode
    from chungus_bullet.sim.worldspec import spec_from_dict
    from .worlds import corridor_world

    w = corridor_world(8.0)
    w["objects"] = []
    w["bounds"] = [-3.0, -12.0, 11.0, 12.0]                        # the strip spans the whole world
    w["terrain"]["zones"] = [{"class": "mud", "shape": "rect", "center": [4.0, 0.0], "size": [2.0, 30.0]}]
    spec = spec_from_dict(w, base_dir=".", source="test_mud")
    r = run_episode(spec, EpisodeConfig(method="chungus", status=False, ask_on_slip=True, timeout_s=60.0),
                    out=tmp_path)
    slips = [e for e in r.label_events if e["reason"] == "slip"]
    assert r.slip_asks >= 1 and slips, r.summary()
    assert 3.0 <= slips[0]["x"] <= 5.0                              # asked while on the mud
    frame = slips[0]["frame"]
    assert int(frame) < int(round(slips[0]["t"] / 0.1))            # an earlier frame than the ask's tick
    labels = [json.loads(line) for line in (tmp_path / "session" / "labels.jsonl").read_text().splitlines()]
    intra = next(lab for lab in labels if lab.get("image_a", lab.get("label", {}).get("image_a")) == frame
                 and lab.get("pair") == 0)
    lab = intra.get("label", intra)
    gt = np.load(tmp_path / "session" / "images" / f"{frame}.gt.npy")
    assert gt[lab["ya"], lab["xa"]] == pytest.approx(0.35)         # mud
    assert gt[lab["yb"], lab["xb"]] == pytest.approx(1.0)          # the asphalt it gripped
    assert lab["t"] == 1                                            # b (the asphalt) is better
