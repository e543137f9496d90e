"""The HiL loop against the real perception model on small real scenes."""
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from chungus_bullet.errors import UserError
from chungus_bullet.hil.annotators import HUMAN_COST_MANUAL_S, HUMAN_COST_S, OracleAnnotator, ReplayAnnotator
from chungus_bullet.hil.asks import AskRequest, Reason
from chungus_bullet.hil.config import HilConfig, Triggers
from chungus_bullet.hil.loop import HilLearner
from chungus_bullet.hil.selection import valid_mask
from chungus_bullet.hil.session import SessionStore
from chungus_bullet.perception.head import HeadConfig
from chungus_bullet.perception.model import TraversabilityModel

from .conftest import W as W_IMG
from .conftest import scene

FAST_HEAD = HeadConfig(steps=50)     # fewer Adam steps: same code path, a quarter of the retrain time


def camera_frame(**fields):
    """A CameraFrame's fields (sim/simulator.py) for HilLearner.assess_frame: those not given are None."""
    base = dict.fromkeys(("rgb", "depth", "segmentation", "class_ids", "traversability", "sky", "K",
                          "T_world_cam", "t"))
    return SimpleNamespace(**{**base, **fields})


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="module")
def frames():
    return [scene(i % 3) for i in range(6)] + [scene(i % 3, dark=True) for i in range(3)]


class Spy:
    """An oracle that records the requests and whether the learner was paused while asked."""

    def __init__(self, learner_ref, **kw):
        self.inner = OracleAnnotator(**kw)
        self.cost_per_label = self.inner.cost_per_label
        self.requests = []
        self.paused_seen = []
        self.ref = learner_ref

    def annotate_image(self, requests, on_confirm=None, on_undo=None):
        self.requests.append(list(requests))
        self.paused_seen.append(self.ref[0].paused)
        return self.inner.annotate_image(requests, on_confirm, on_undo)


def _learner(selection="smart", store=None, alpha=1.0, second_gap=1, **kw):
    ref = []
    spy = Spy(ref, **kw)
    events = []
    L = HilLearner(TraversabilityModel(head_config=FAST_HEAD, seed=0), spy,
                   HilConfig(alpha=alpha, selection=selection, second_gap=second_gap, seed=0), store=store,
                   on_pause=lambda f: events.append(("pause", f)), on_resume=lambda f: events.append(("resume", f)))
    ref.append(L)
    return L, spy, events


def _run(L, frames):
    out = []
    for i, (rgb, gt, sky, seg) in enumerate(frames):
        out.append(L.observe(i, rgb, gt=gt, sky=sky, segments=seg))
    return out


def test_asks_first_frame_stops_asking_for_known_scenes_and_asks_again_in_the_dark(frames):
    L, spy, events = _learner()
    res = _run(L, frames)
    asked = [r.asked for r in res]
    assert asked[0] and len(res[0].labels) == 1 and res[0].labels[0].intra   # first image: intra pair only
    assert not any(asked[3:6])                                                # the same scenes again: no
    assert any(asked[6:])                                                     # dark: novel again
    second = next(r for r in res[1:] if r.asked)
    assert len(second.labels) == 2 and not second.labels[1].intra            # then intra + cross
    assert all(spy.paused_seen)                                               # stopped while asking
    n = sum(asked)
    assert events == [e for r in res if r.asked for e in (("pause", r.frame_id), ("resume", r.frame_id))]
    assert len(L.pauses) == n and L.retrain_count == n


def test_second_gap_asks_the_second_image_that_many_frames_after_the_first(frames):
    from chungus_bullet.perception.novelty import replay

    for gap in (1, 3):
        L, _, _ = _learner(second_gap=gap)
        res = _run(L, frames)
        asked = [i for i, r in enumerate(res) if r.asked]
        assert asked[:2] == [0, gap]                       # every frame in between is let through
        assert not any(r.asked for r in res[1:gap])
        tokens = np.stack([r.prediction.class_token for r in res])
        assert replay(tokens, 1.0, second_gap=gap) == asked      # the replay knows the rule
    with pytest.raises(UserError, match="second_gap"):
        HilConfig(second_gap=0)


def test_a_higher_alpha_asks_fewer_images_on_the_same_frames():
    """tau = mu + alpha sigma (paper Sec. III-B, Table III): with three labelled images (sigma > 0) a
    frame 1.3 from the nearest is novel at alpha 1 (tau 1.12) and not at alpha 3 (tau 2.33)."""
    from chungus_bullet.perception.novelty import replay

    dim = lambda rgb, b: (rgb.astype(float) * b).astype(np.uint8)
    frames = [scene(0), scene(1), scene(0), scene(0)]
    frames = [(rgb if i < 2 else dim(rgb, (0.15, 0.3)[i - 2]), gt, sky) for i, (rgb, gt, sky, _) in enumerate(frames)]
    asked = {}
    for alpha in (1.0, 3.0):
        L = HilLearner(TraversabilityModel(head_config=HeadConfig(steps=5), seed=0), OracleAnnotator(),
                       HilConfig(alpha=alpha, seed=0))      # the class token does not need a good head
        res = [L.observe(i, rgb, gt=gt, sky=sky) for i, (rgb, gt, sky) in enumerate(frames)]
        asked[alpha] = [i for i, r in enumerate(res) if r.asked]
        tokens = np.stack([r.prediction.class_token for r in res])
        assert asked[alpha] == replay(tokens, alpha)
    assert asked == {1.0: [0, 1, 2, 3], 3.0: [0, 1, 2]}


def test_the_threshold_is_mu_plus_alpha_sigma_of_the_labelled_tokens():
    L, _, _ = _learner(alpha=3.0)
    e = np.zeros((3, 384), np.float32)
    e[1, 0], e[2, 0] = 1.0, 3.0                 # nearest-other distances 1, 1, 2
    L.index.add(e)
    mu, sigma = 4 / 3, np.sqrt(2) / 3
    assert L.threshold == pytest.approx(mu + 3 * sigma, rel=1e-6)     # 2.7475; alpha 1 would be 1.8047


def test_time_accounting_charges_the_papers_human_cost(frames):
    L, _, _ = _learner()
    res = _run(L, frames[:2])
    for r in res:
        if r.asked:
            assert r.annotation_s == pytest.approx(HUMAN_COST_S * len(r.labels))
            assert r.retrain_s > 0 and r.pause_s == pytest.approx(r.annotation_s + r.retrain_s)
    Lm, _, _ = _learner("manual")
    r = _run(Lm, frames[:1])[0]
    assert r.annotation_s == pytest.approx(HUMAN_COST_MANUAL_S)
    p = L.pauses[0]
    assert p.annotation_s == pytest.approx(1.5) and p.retrain_s > 0 and p.annotation_wall_s < 1.0


def test_pixels_are_never_sky_and_smart_cross_is_new_max_vs_old_min_error(frames):
    L, spy, _ = _learner("smart")
    model = L.model
    for i, (rgb, gt, sky, seg) in enumerate(frames[:4]):
        before = model.predict(rgb) if L.known else None
        olds = {k: model.predict(v.rgb).novelty for k, v in L.known.items()}
        r = L.observe(i, rgb, gt=gt, sky=sky, segments=seg)
        if not r.asked:
            continue
        reqs = spy.requests[-1]
        m = valid_mask(rgb.shape[:2], sky, 16)
        assert m[reqs[0].ya, reqs[0].xa] and m[reqs[0].yb, reqs[0].xb]
        assert seg[reqs[0].ya, reqs[0].xa] != seg[reqs[0].yb, reqs[0].xb]       # not one region
        if len(reqs) == 2:
            c = reqs[1]
            assert before.novelty[c.ya, c.xa] == before.novelty[m].max()
            old_sky = L.known[c.image_b].valid
            assert olds[c.image_b][c.yb, c.xb] == olds[c.image_b][old_sky].min()


@pytest.mark.slow
def test_resume_from_store_gives_the_same_head_bit_for_bit(frames, tmp_path):
    frames = frames[:3] + frames[6:8]
    with SessionStore.create(tmp_path / "s") as st:
        L, _, _ = _learner(store=st, label_noise=0.2, seed=3)
        _run(L, frames)
        head = {k: v.clone() for k, v in L.model.head.state_dict().items()}
        labels = list(L.labels)
    with SessionStore.open(tmp_path / "s") as st:
        R, spy, _ = _learner(store=st, label_noise=0.2, seed=3)
        assert R.restore() == len(L.known)
        assert R.labels == labels
        for k, v in R.model.head.state_dict().items():
            assert torch.equal(v, head[k])
        assert R.threshold == L.threshold
        res = _run(R, frames)                      # the same frames again: all known, nothing asked
        assert not any(r.asked for r in res) and spy.requests == []


@pytest.mark.slow
def test_replay_reproduces_a_recorded_session(frames, tmp_path):
    frames = frames[:2] + frames[6:8]
    with SessionStore.create(tmp_path / "s") as st:
        L, _, _ = _learner("random", store=st, label_noise=0.3, seed=5)
        _run(L, frames)
    R = HilLearner(TraversabilityModel(head_config=FAST_HEAD, seed=0), ReplayAnnotator(tmp_path / "s"),
                   HilConfig(selection="random"))
    _run(R, frames)
    assert R.labels == L.labels


def test_oracle_without_ground_truth_is_a_user_error(frames):
    L, _, _ = _learner()
    rgb, _, sky, _ = frames[0]
    with pytest.raises(UserError, match="ground-truth"):
        L.observe(0, rgb, gt=None, sky=sky)


def test_oracle_noise_is_seeded_and_roughly_the_asked_rate(frames):
    from chungus_bullet.hil.annotators import PairRequest
    rgb, gt, _, _ = frames[0]
    reqs = [PairRequest(f"{i}", rgb, 30, 150, f"{i}", rgb, 200, 150, 0, 0, 1, "random", gt_a=0.85, gt_b=1.0)
            for i in range(400)]
    a = [OracleAnnotator(label_noise=0.1, seed=1).annotate(r).t for r in reqs]
    b = [OracleAnnotator(label_noise=0.1, seed=1).annotate(r).t for r in reqs]
    assert a == b
    wrong = sum(t != 1 for t in a) / len(a)
    assert 0.05 < wrong < 0.16
    assert all(OracleAnnotator().annotate(r).t == 1 for r in reqs[:5])


@pytest.mark.slow
def test_world_drive_asks_first_then_less_then_again_when_the_lot_goes_dark():
    """A scripted session over the lot's drive; from frame 24 on the same poses are rendered in
    the dark lot (night lighting): the learner asks at frame 0, asks less as it learns, and asks
    again right after the scene changes."""
    from chungus_bullet.hil.commands import load_world_arg, world_frames
    lot, dark = load_world_arg("lot"), load_world_arg("dark_lot")
    L = HilLearner(TraversabilityModel(seed=0), OracleAnnotator(seed=0),
                   HilConfig(alpha=1.0, seed=0, triggers=Triggers(unfamiliar="off", reroute=False)))   # novelty alone
    asked = []
    night_from = 24
    for i, frame in world_frames(lot, frames=32, frame_every=5, night_spec=dark, night_from=night_from):
        if L.observe_frame(i, frame).asked:
            asked.append(i)
    assert asked[0] == 0
    first, second = [a for a in asked if a < 12], [a for a in asked if 12 <= a < night_from]
    assert len(second) < len(first)                                  # asks less as it learns
    assert any(night_from <= a <= night_from + 2 for a in asked)     # the dark is novel at once


def test_simulator_frames_never_get_labels_beyond_the_map_range(frames):
    """Pixels farther than max_label_depth are not picked (they never reach the map), unless too
    few near pixels are left."""
    L, spy, _ = _learner("random")
    rgb, gt, sky, seg = frames[0]
    depth = np.full(gt.shape, 20.0, np.float32)
    depth[170:] = 3.0                                     # only the bottom band is near
    for i in range(3):
        frame = camera_frame(rgb=frames[i][0], traversability=frames[i][1], sky=frames[i][2],
                                depth=depth, segmentation=None, class_ids=None)
        r = L.observe_frame(i, frame)
        for req in r.labels if r.asked else []:
            for img, x, y in ((req.image_a, req.xa, req.ya), (req.image_b, req.xb, req.yb)):
                assert y >= 170, (img, x, y)
    assert any(spy.requests)
    # nearly everything far: the far pixels stay pickable rather than nothing being asked
    L2, spy2, _ = _learner("random")
    far = np.full(gt.shape, 20.0, np.float32)
    far[235:] = 3.0
    r = L2.observe_frame(0, camera_frame(rgb=rgb, traversability=gt, sky=sky, depth=far,
                                            segmentation=None, class_ids=None))
    assert r.asked and any(req.ya < 235 or req.yb < 235 for req in r.labels)
    with pytest.raises(UserError):
        HilConfig(max_label_depth=0.0)


def test_far_pixels_stay_pickable_when_the_near_ones_are_one_region(frames):
    rgb, gt, sky, seg = frames[0]
    depth = np.full(gt.shape, 20.0, np.float32)
    depth[200:] = 3.0
    one = np.where(np.arange(gt.shape[0])[:, None] >= 200, 2, seg)        # near band: one region
    L, spy, _ = _learner("random")
    r = L.observe_frame(0, camera_frame(rgb=rgb, traversability=gt, sky=sky, depth=depth,
                                           segmentation=one, class_ids=np.zeros_like(one)))
    assert r.asked and any(req.ya < 200 or req.yb < 200 for req in r.labels)


def _rock_frame(frames, flat=False):
    """frames[0] seen by a level camera 0.5 m up, with an unfamiliar blob that is a rock face 2 m
    ahead (or, `flat`, a patch of the ground), and that blob's familiarity map."""
    rgb, gt, sky, seg = frames[0]
    H, W = gt.shape
    K = np.array([[300.0, 0, (W - 1) / 2], [0, 300.0, (H - 1) / 2], [0, 0, 1]])
    T = np.eye(4)                                   # level camera 0.5 m up, looking along +x
    T[:3, :3] = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], float)
    T[2, 3] = 0.5
    rows = np.arange(H, dtype=np.float64)[:, None] - K[1, 2]
    with np.errstate(divide="ignore"):
        depth = np.where(rows > 0, 0.5 * K[1, 1] / rows, 50.0) * np.ones((1, W))   # flat ground
    if not flat:
        depth[150:200, 100:200] = 2.0               # a face 2 m ahead: up to ~0.3 m above the ground
    fam = np.ones(gt.shape, np.float32)
    fam[150:200, 100:200] = 0.0                     # something never labelled
    frame = camera_frame(rgb=rgb, traversability=gt, sky=sky, depth=depth.astype(np.float32),
                            segmentation=None, class_ids=None, K=K, T_world_cam=T)
    return frame, fam


def _unfamiliar_learner(frames, fam, unfamiliar="raised", interval=10):
    ref = []
    spy = Spy(ref)
    L = HilLearner(TraversabilityModel(head_config=FAST_HEAD, seed=0), spy,
                   HilConfig(selection="smart", seed=0, max_label_depth=None, second_gap=1,
                             triggers=Triggers(unfamiliar=unfamiliar, unfamiliar_interval=interval)))
    ref.append(L)
    _run(L, frames[:6])
    L.model.familiarity = lambda novelty: fam
    L.model.calibrated = lambda trav: np.full(fam.shape, 0.9, np.float32)
    L._last_unfamiliar = -10 ** 9          # (the warm-up frames may have used the interval)
    return L, spy


def test_unfamiliar_ask_asks_a_familiar_frame_about_the_thing_ahead(frames):
    """triggers.unfamiliar = "raised": a frame that is not novel as a whole, with a near raised blob
    the head cannot vouch for but calls ground, is asked about - intra pair on the blob's inside vs
    a familiar pixel; then not again for `unfamiliar_interval` frames. Off (the paper's trigger):
    not asked."""
    frame, fam = _rock_frame(frames)
    for on in ("off", "raised"):
        L, spy = _unfamiliar_learner(frames, fam, on, interval=3)
        r = L.observe_frame(100, frame)
        assert r.asked == (on == "raised") and not r.novel
        if on == "off":
            continue
        assert r.reason == "unfamiliar" and len(r.labels) == 2
        intra = spy.requests[-1][0]
        assert intra.reason == "unfamiliar" and 150 <= intra.ya < 200 and 100 <= intra.xa < 200
        assert fam[intra.yb, intra.xb] == 1.0
        assert not L.observe_frame(101, frame).asked              # within the interval
        assert not L.observe_frame(102, frame).asked
        assert L.observe_frame(103, frame).reason == "unfamiliar"


def test_unfamiliar_raised_asks_about_what_stands_up_not_about_flat_ground(frames):
    """The same unfamiliar blob is asked about when the depth puts it above the ground (a rock 2 m
    ahead) and not when it lies flat on it (a patch of new ground)."""
    asked = {}
    for name in ("rock", "flat"):
        frame, fam = _rock_frame(frames, flat=name == "flat")
        L, _ = _unfamiliar_learner(frames, fam)
        r = L.observe_frame(100, frame)
        asked[name] = r.asked and r.reason == "unfamiliar"
    assert asked == {"rock": True, "flat": False}


def test_assess_decides_and_ask_asks_with_nothing_in_between(frames):
    """assess predicts and says why it would ask, without asking; ask then asks exactly that (the
    episode runner stops the robot in between)."""
    L, spy, events = _learner("smart")
    rgb, gt, sky, seg = frames[0]
    a = L.assess(0, rgb, gt=gt, sky=sky, segments=seg)
    assert a.reason is Reason.NOVEL and not spy.requests and not events and not L.known
    r = L.ask(a)
    assert r.asked and r.reason == "novel" and len(spy.requests) == 1 and "000000" in L.known
    with pytest.raises(ValueError):
        L.assess(1, rgb, gt=gt, sky=sky, request="reroute")


def test_pixels_too_dark_to_see_are_never_asked_about(frames):
    """With min_snr, pixels the camera cannot resolve from its noise join the sky as never picked
    (perception/visibility.py); without it, they may be."""
    rgb, gt, sky, seg = frames[0]
    rgb = rgb.copy()
    rgb[:, : 2 * W_IMG // 3] = 2                          # unlit: the left two thirds
    depth = np.full(gt.shape, 3.0, np.float32)
    picked = {}
    for snr in (0.0, 2.0):
        ref = []
        spy = Spy(ref)
        L = HilLearner(TraversabilityModel(head_config=FAST_HEAD, seed=0), spy,
                       HilConfig(selection="random", min_snr=snr, seed=0))
        ref.append(L)
        xs = []
        for i in range(4):                                 # every frame id is new: all novel at first
            frame = camera_frame(rgb=rgb, traversability=gt, sky=sky, depth=depth, segmentation=seg,
                                    class_ids=np.zeros_like(seg), noise=(0.04, 0.03))
            r = L.observe_frame(i, frame)
            xs += [x for req in (r.labels if r.asked else []) for x in (req.xa, req.xb)]
        picked[snr] = xs
    assert picked[2.0] and min(picked[2.0]) >= 2 * W_IMG // 3 - 8      # the blur lifts a few px at the edge
    assert min(picked[0.0]) < 2 * W_IMG // 3 - 8
    with pytest.raises(UserError):
        HilConfig(min_snr=-1.0)


def test_reroute_ask_asks_about_the_target_pixel(frames):
    """A re-route AskRequest with a target pixel asks a frame that is not novel, with the intra pair's first
    pixel on the target (what closed the robot's way) and the second on free ground."""

    from chungus_bullet.hil.selection import FREE_ABOVE
    L, spy, _ = _learner("smart")
    _run(L, frames[:6])
    rgb, gt, sky, seg = frames[0]
    depth = np.full(gt.shape, 3.0, np.float32)
    frame = camera_frame(rgb=rgb, traversability=gt, sky=sky, depth=depth, segmentation=None, class_ids=None)
    assert not L.observe_frame(100, frame).asked
    nav = np.full(gt.shape, 0.9, np.float32)
    nav[150:170, 200:220] = 0.1
    L.model.navigation_traversability = lambda pred, gate=True: nav
    r = L.observe_frame(101, frame, request=AskRequest(Reason.REROUTE), target=(210.4, 160.2))
    assert r.asked and r.reason == "reroute" and not r.novel and len(r.labels) == 2
    intra = spy.requests[-1][0]
    assert intra.reason == "reroute" and (intra.xa, intra.ya) == (210, 160)
    assert nav[intra.yb, intra.xb] > FREE_ABOVE


def test_every_request_says_which_image_how_many_labels_and_why(frames):
    L, spy, _ = _learner("smart")
    rgb, gt, sky, seg = frames[0]
    L.observe_frame(0, camera_frame(rgb=rgb, traversability=gt, sky=sky, t=12.34))
    L.observe(1, *frames[1])
    first, second = spy.requests[0][0], spy.requests[1][0]
    assert first.context == "image 1 (000000) | 0 labels so far | sim time 12.3 s | why: " + Reason.NOVEL.words
    assert second.context.startswith("image 2 (000001) | 1 label so far") and "sim time" not in second.context


def test_each_request_can_draw_fresh_points_without_changing_what_is_asked(frames):
    """The UI's `n`: a request's redraw gives a new valid pair of its slot from its own random
    stream; the learner's own draws (what an oracle session asks) stay as they were."""
    L, spy, _ = _learner("smart")
    L2, spy2, _ = _learner("smart")
    for k in range(3):
        L.observe(k, *frames[k])
        L2.observe(k, *frames[k])
    reqs = spy.requests[-1]
    assert len(reqs) == 2
    for r in reqs:
        again = r.redraw()
        assert again.index == r.index and again.image_b == r.image_b
        assert (again.xa, again.ya, again.xb, again.yb) != (r.xa, r.ya, r.xb, r.yb)
        assert r.valid_a[again.ya, again.xa] and r.valid_b[again.yb, again.xb]
        assert again.gt_a == float(r.gt_map_a[again.ya, again.xa])
    assert [(q.xa, q.ya, q.xb, q.yb) for q in spy2.requests[-1]] == [(q.xa, q.ya, q.xb, q.yb) for q in reqs]


def test_resume_frame_is_the_one_after_the_last_done(tmp_path):
    """A resumed session starts at the frame after its last fully labelled one; without a store, or
    with frame ids that are not integers, there is none (the restore itself: the slow tests)."""
    L, _, _ = _learner()
    assert L.restore() == 0 and L.resume_frame() is None                 # no store
    with SessionStore.create(tmp_path / "s") as st:
        L.store = st
        assert L.resume_frame() is None                                   # a fresh store
        st.mark_done("img_a", "7")
        st.mark_done("img_b", "12")
        assert L.resume_frame() == 13
        st.mark_done("img_c", "left")
        assert L.resume_frame() is None


def test_an_annotator_that_quits_pauses_without_a_retrain(frames):
    class Quits:
        cost_per_label = HUMAN_COST_S

        def annotate_image(self, requests, on_confirm=None, on_undo=None):
            return None

    L = HilLearner(TraversabilityModel(head_config=FAST_HEAD, seed=0), Quits(), HilConfig(seed=0))
    rgb, gt, sky, _ = frames[0]
    r = L.observe(0, rgb, gt=gt, sky=sky)
    assert r.asked and r.quit and r.labels == [] and L.retrain_count == 0 and not L.known
    p = L.pauses[-1]
    assert (p.n_labels, p.retrain_s, p.annotation_s) == (0, 0.0, 0.0)


def test_far_pixels_join_the_sky_only_with_min_near_pixels_left(frames):
    """Pixels beyond max_label_depth (6 m) are never picked unless that leaves fewer than
    MIN_NEAR_PIXELS (2000) near ones: 2000 near pixels are enough, 1999 are not."""

    rgb, gt, _, _ = frames[0]
    h, w = rgb.shape[:2]
    L, _, _ = _learner()
    for n_near, far_joins in ((2000, True), (1999, False)):
        depth = np.full((h, w), 20.0, np.float32)
        flat = depth[100:200, 50:350].reshape(-1)          # inside the 16 px margin
        flat[:n_near] = 2.0
        depth[100:200, 50:350] = flat.reshape(100, 300)
        cls = np.zeros((h, w), np.uint8)
        cls[100:200, 50:60] = 4                            # two regions among the near pixels
        frame = camera_frame(rgb=rgb, traversability=gt, sky=np.zeros((h, w), bool), depth=depth,
                                segmentation=np.zeros((h, w), np.int32), class_ids=cls)
        a = L.assess_frame(0, frame)
        assert a.sky.sum() == ((depth > 6.0).sum() if far_joins else 0), n_near
