import numpy as np
import pytest
import torch

from chungus_bullet.errors import UserError
from chungus_bullet.labels import PairLabel, relation_from_values
from chungus_bullet.perception.backbone import EmbeddedBackbone
from chungus_bullet.perception.cache import FeatureCache
from chungus_bullet.perception.dinov2 import DinoV2Backbone
from chungus_bullet.perception.metrics import hdr
from chungus_bullet.perception.model import TraversabilityModel

from .synth import scene


@pytest.fixture(scope="module")
def model():
    return TraversabilityModel(EmbeddedBackbone(), seed=0)


def test_predict_shapes_and_range(model):
    rgb, _, _ = scene(0)
    pred = model.predict(rgb)
    assert pred.traversability.shape == (240, 424) and pred.traversability.dtype == np.float32
    assert pred.novelty.shape == (240, 424) and pred.class_token.shape == (384,)
    assert 0 <= pred.traversability.min() and pred.traversability.max() <= 1
    assert (pred.novelty >= 0).all()
    with pytest.raises(UserError):
        model.predict(np.zeros((240, 424), np.uint8))


def test_embedded_backbone_deterministic():
    rgb, _, _ = scene(1)
    a, b = EmbeddedBackbone()(rgb), EmbeddedBackbone()(rgb)
    assert torch.equal(a.grid, b.grid) and np.array_equal(a.class_token, b.class_token)
    assert a.full_grid().shape == (384, 56, 56)


def test_embedded_class_token_is_unit_length_whatever_the_scene():
    """The token's norm would otherwise follow how concentrated the image's histograms are (a
    uniform wall vs. a cluttered lot), which L2 novelty reads as a change of scene."""
    bb = EmbeddedBackbone()
    flat = np.full((240, 424, 3), 128, np.uint8)
    norms = [np.linalg.norm(bb(rgb).class_token) for rgb in (scene(0)[0], scene(5)[0], flat)]
    assert np.allclose(norms, 1.0, atol=1e-5)
    assert bb.token_signature != bb.signature          # cached tokens of the raw token are not reused


@pytest.mark.parametrize("which", ["embedded", "dinov2"])
def test_first_layer_on_coarse_grid_is_identical(which):
    """Applying 384->128 before upsampling (or upsampling d coefficients) equals upsampling all
    384 channels first and then applying the head."""
    bb = EmbeddedBackbone() if which == "embedded" else DinoV2Backbone.random(0)
    m = TraversabilityModel(bb, seed=1)
    rgb, _, _ = scene(2)
    f = m.features(rgb)
    fast = m._hidden_pre(f)
    full = m.upsampler.apply(f.plan, f.coarse.full_grid())          # (384, H', W')
    c, H, W = full.shape
    ref = (m.head.W1() @ full.reshape(c, H * W) + m.head.fc1.bias[:, None]).reshape(-1, H, W)
    assert torch.allclose(fast, ref, atol=1e-4, rtol=1e-4)
    # and the traversability from the full per-pixel head
    p_ref, _ = m.head.forward_pixels(full.reshape(c, H * W).T)
    p_fast = m.head.traversability_from_hidden_pre(fast).reshape(-1)
    assert torch.allclose(p_fast, p_ref, atol=1e-5)


def test_features_at_matches_dense(model):
    rgb, _, _ = scene(3)
    f = model.features(rgb)
    xy = np.array([[5, 7], [211, 120], [423, 239], [300, 200]])
    got = model.features_at(f, xy)
    dense = model.dense_features(rgb)
    assert np.allclose(got, dense[:, xy[:, 1], xy[:, 0]].T, atol=1e-4)
    with pytest.raises(ValueError):
        model.features_at(f, [[424, 0]])


def _label_scenes(model, seeds, n_pairs, rng, dark=False):
    cache = FeatureCache()
    prev = None
    for s in seeds:
        rgb, gt, sky = scene(s, dark=dark)
        f = model.features(rgb)
        iid = f"img{s}"
        ground = np.argwhere(~sky)
        for _ in range(n_pairs):
            (ya, xa), (yb, xb) = ground[rng.integers(0, len(ground), 2)]
            lab = PairLabel(iid, int(xa), int(ya), iid, int(xb), int(yb), relation_from_values(gt[ya, xa], gt[yb, xb]))
            model.add_label(cache, lab, f)
        if prev is not None:
            pf, pgt, pid, pground = prev
            (ya, xa) = ground[rng.integers(0, len(ground))]
            (yb, xb) = pground[rng.integers(0, len(pground))]
            lab = PairLabel(iid, int(xa), int(ya), pid, int(xb), int(yb), relation_from_values(gt[ya, xa], pgt[yb, xb]))
            model.add_label(cache, lab, f, pf)
        prev = (f, gt, iid, ground)
    return cache


def _hdr_on(model, seeds, rng, dark=False):
    pa, pb, t = [], [], []
    for s in seeds:
        rgb, gt, sky = scene(s, dark=dark)
        pred = model.predict(rgb).traversability
        ground = np.argwhere(~sky)
        for _ in range(100):
            (ya, xa), (yb, xb) = ground[rng.integers(0, len(ground), 2)]
            pa.append(pred[ya, xa])
            pb.append(pred[yb, xb])
            t.append(relation_from_values(gt[ya, xa], gt[yb, xb]))
    return hdr(pa, pb, t, 0.1)


@pytest.mark.parametrize("dark", [False, True])
def test_learns_synthetic_terrain(dark):
    model = TraversabilityModel(EmbeddedBackbone(), seed=0)
    rng = np.random.default_rng(0)
    cache = _label_scenes(model, range(100, 130), 8, rng, dark=dark)
    before = _hdr_on(model, range(200, 205), np.random.default_rng(1), dark=dark)
    stats = model.retrain(cache)
    assert stats.pairs == len(cache) and model.trained
    after = _hdr_on(model, range(200, 205), np.random.default_rng(1), dark=dark)
    assert after < 0.25 and after < before


def test_retrain_deterministic_and_cache_roundtrip(tmp_path, model):
    rng = np.random.default_rng(5)
    cache = _label_scenes(model, range(10, 16), 2, rng)
    assert cache.n_images == 6 and len(cache) == 6 * 2 + 5
    cache.save(tmp_path / "cache.npz")
    back = FeatureCache.load(tmp_path / "cache.npz")
    assert back.labels == cache.labels and back.image_ids == cache.image_ids
    for a, b in zip(cache.training_arrays(), back.training_arrays()):
        assert np.array_equal(a, b)
    m1 = TraversabilityModel(EmbeddedBackbone(), seed=4)
    m2 = TraversabilityModel(EmbeddedBackbone(), seed=4)
    m1.retrain(cache)
    m2.retrain(back)
    for k, v in m1.head.state_dict().items():
        assert torch.equal(v, m2.head.state_dict()[k])
    # checkpoint
    m1.save(tmp_path / "head.pt")
    m3 = TraversabilityModel.load(tmp_path / "head.pt")
    rgb, _, _ = scene(99)
    assert np.array_equal(m1.predict(rgb).traversability, m3.predict(rgb).traversability)
    assert m3.backbone.name == "embedded" and m3.trained
    with pytest.raises(UserError):
        TraversabilityModel.load(tmp_path / "missing.pt")


def test_calibration_maps_labelled_range_onto_unit_interval(tmp_path):
    model = TraversabilityModel(EmbeddedBackbone(), seed=0)
    assert model.calibration is None
    p = np.linspace(0.2, 0.6, 11, dtype=np.float32)
    assert np.array_equal(model.calibrated(p), p)              # identity before training
    cache = _label_scenes(model, range(100, 112), 6, np.random.default_rng(0))
    model.retrain(cache)
    lo, hi = model.calibration
    assert 0.0 <= lo < hi <= 1.0
    X = cache.training_arrays()[0]
    with torch.no_grad():
        raw = model.head.forward_pixels(torch.as_tensor(X))[0].numpy()
    cal = model.calibrated(raw)
    assert cal.min() == 0.0 and cal.max() == 1.0               # the tails clip, the rest stretches
    order = np.argsort(raw)
    assert (np.diff(cal[order]) >= 0).all()                     # monotone: the ranking is kept
    # the scale comes from the labels: the more traversable sides' median -> 1, the less -> 0
    _, ia, ib, t = cache.training_arrays()
    better = np.concatenate([ib[t > 0], ia[t < 0]])
    worse = np.concatenate([ia[t > 0], ib[t < 0]])
    assert np.median(raw[better]) == pytest.approx(hi, abs=1e-6)
    assert np.median(raw[worse]) == pytest.approx(lo, abs=1e-6)
    assert np.mean(cal[better] >= 0.9) >= 0.5 and np.mean(cal[worse] <= 0.1) >= 0.5
    model.save(tmp_path / "head.pt")
    assert TraversabilityModel.load(tmp_path / "head.pt").calibration == pytest.approx((lo, hi))


def test_labels_that_are_all_equal_give_a_neutral_map_not_the_raw_outputs():
    """Only "equal" answers (two asphalt pixels at night) fix no scale: the navigation value is
    neutral (0.5) instead of wherever training left the raw outputs."""
    model = TraversabilityModel(EmbeddedBackbone(), seed=0)
    rgb, gt, sky = scene(100)
    f = model.features(rgb)
    cache = FeatureCache()
    ys, xs = np.nonzero(~sky)
    for k in range(3):
        a, b = 10 * k, 10 * k + 5
        model.add_label(cache, PairLabel("i", int(xs[a]), int(ys[a]), "i", int(xs[b]), int(ys[b]), 0), f)
    model.retrain(cache)
    assert model.calibration is None and model.labels_alike
    raw = model.predict(rgb).traversability
    assert np.all(model.calibrated(raw) == 0.5)
    # one unequal pair later: calibrated as usual
    ya, xa = np.argwhere(gt < 0.1)[0]
    yb, xb = np.argwhere(gt > 0.9)[0]
    model.add_label(cache, PairLabel("i", int(xa), int(ya), "i", int(xb), int(yb), 1), f)
    model.retrain(cache)
    assert not model.labels_alike and model.calibration is not None


def test_unfamiliar_pixels_cannot_vouch_for_more_than_risky_ground(tmp_path):
    from chungus_bullet.perception import scale
    from chungus_bullet.perception.model import Prediction
    model = TraversabilityModel(EmbeddedBackbone(), seed=0)
    cache = _label_scenes(model, range(100, 106), 6, np.random.default_rng(0))
    model.retrain(cache)
    ref = model.familiar_error
    assert ref is not None and ref > 0
    trav = np.full((4, 4), 0.9, np.float32)
    trav[0, 0] = 0.1                                              # an obstacle stays an obstacle
    nov = np.full((4, 4), 0.5 * ref, np.float32)                  # familiar
    nov[:2] = 10.0 * ref                                          # unfamiliar top half
    nov[3, 3] = 0.5 * (scale.FAMILIAR_LO + scale.FAMILIAR_HI) * ref   # half familiar
    pred = Prediction(trav, nov, np.zeros(384, np.float32))
    nav = model.navigation_traversability(pred)
    cal = model.calibrated(trav)
    assert nav[0, 0] == pytest.approx(cal[0, 0])
    assert np.all(nav[:2][trav[:2] > 0.5] <= scale.UNFAMILIAR_CAP + 1e-6)
    assert np.allclose(nav[2], cal[2])
    assert nav[3, 3] == pytest.approx(scale.UNFAMILIAR_CAP + 0.5 * (cal[3, 3] - scale.UNFAMILIAR_CAP), abs=1e-5)
    assert np.array_equal(model.navigation_traversability(pred, familiarity_gate=False), cal)
    model.save(tmp_path / "m.pt")
    assert TraversabilityModel.load(tmp_path / "m.pt").familiar_error == pytest.approx(ref)


def test_a_collapsed_fit_is_refit_at_half_the_learning_rate():
    """A fit whose outputs all saturate (seen in 2 of 75 night-park episodes' last heads) is refit
    at a lower learning rate; a healthy fit is kept as it is, bit for bit."""
    import dataclasses

    from chungus_bullet.perception.head import HIL_HEAD_CONFIG
    from chungus_bullet.perception.train import train_head

    m = TraversabilityModel(EmbeddedBackbone(), HIL_HEAD_CONFIG, seed=0)
    cache = _label_scenes(m, [0, 1, 2, 3], 4, np.random.default_rng(0))
    X, ia, ib, t = cache.training_arrays()
    steep = dataclasses.replace(HIL_HEAD_CONFIG, lr=0.1)
    bad, bad_stats = train_head(X, ia, ib, t, steep, seed=0, basis=m.backbone.basis)
    assert m._collapsed(bad, bad_stats, X, t)                       # this step size saturates
    stats = m.retrain(cache, steep)
    assert stats.retries == 1 and not m._collapsed(m.head, stats, X, t) and m.calibration is not None
    stats = m.retrain(cache)                                        # the default: healthy, kept
    direct, _ = train_head(X, ia, ib, t, HIL_HEAD_CONFIG, seed=0, basis=m.backbone.basis)
    assert stats.retries == 0
    assert all(torch.equal(a, b) for a, b in zip(m.head.state_dict().values(), direct.state_dict().values()))


DATA = __import__("pathlib").Path(__file__).parent / "data"


def test_default_path_predictions_unchanged():
    """The default path (embedded-geo + JBU, a head trained on synthetic labels) gives the
    predictions it gave before the speed work of issue 29 (the navigation campaigns in results/
    were made with it): tests/perception/data/default_path_predictions.npz was written by the code
    at commit b8686b9 (every 4th pixel of 3 scenes). Bit-identical on the development machine;
    the tolerance only allows for another CPU's kernels."""
    from chungus_bullet.perception.backbone import get_backbone

    m = TraversabilityModel(get_backbone("embedded-geo"), seed=0)
    m.retrain(_label_scenes(m, [0, 1, 2], 6, np.random.default_rng(0)))
    ref = np.load(DATA / "default_path_predictions.npz")
    for s in (3, 4, 5):
        p = m.predict(scene(s)[0])
        assert np.abs(p.traversability[::4, ::4] - ref[f"s{s}_trav"]).max() <= 1e-6
        assert np.abs(p.novelty[::4, ::4] - ref[f"s{s}_nov"]).max() <= 1e-6 * max(1.0, float(ref[f"s{s}_nov"].max()))
        tok = ref[f"s{s}_tok"]                  # written before the token was scaled to unit length
        assert np.abs(p.class_token - tok / np.linalg.norm(tok)).max() <= 1e-6


def test_logit_through_the_last_stage_is_close_to_the_exact_path():
    """last_stage="logit" (DINOv2's default: the head on the 128x128 stage, its logit through the
    last JBU stage, the first layer shared with the novelty at 64x64) against "hidden" (the hidden
    layer through every stage): the same
    traversability up to ReLU not commuting with one 7x7 average (a trained, saturated head:
    pixels on a boundary can move a lot, the rest do not); novelty, class token and
    features_at are untouched. The embedded (factored) path keeps "hidden" under "auto"."""
    bb = DinoV2Backbone.random(0, precision="fp32")
    exact = TraversabilityModel(bb, seed=0, last_stage="hidden")
    exact.retrain(_label_scenes(exact, [0, 1, 2], 6, np.random.default_rng(0)))
    fast = TraversabilityModel(bb, seed=0)
    fast.load_state_dict(exact.state_dict())
    for s in (3, 4):
        rgb = scene(s)[0]
        f = fast.features(rgb)
        assert fast._logit_last_stage(f) and not exact._logit_last_stage(f)
        a, b = exact.predict_features(f), fast.predict_features(f)
        d = np.abs(a.traversability - b.traversability)
        # measured: mean 0.002, 0.4% of pixels (on boundaries) more than 0.1 apart
        assert d.mean() < 5e-3 and (d > 0.1).mean() < 0.02, (d.mean(), (d > 0.1).mean())
        # novelty: the same operators on the same pixels, in the pass both maps share
        assert np.array_equal(a.novelty, b.novelty) and np.array_equal(a.class_token, b.class_token)
        with torch.no_grad():     # the shared pass equals the two separate ones up to rounding
            k = fast._shared_stage(f)
            t, n = fast._both_from_stage(f, k)
            assert k == 1 and torch.allclose(t, fast._traversability_grid(f), atol=1e-5)
            assert torch.equal(n, fast._novelty_grid(f))
    emb = TraversabilityModel(EmbeddedBackbone(), seed=0)
    assert not emb._logit_last_stage(emb.features(scene(3)[0]))
    with pytest.raises(UserError):
        TraversabilityModel(EmbeddedBackbone(), last_stage="coarse")


def test_aspect_kept_dinov2_predicts_at_the_image_size():
    from chungus_bullet.perception.dinov2 import ASPECT_INPUT

    m = TraversabilityModel(DinoV2Backbone.random(0, input_shape=ASPECT_INPUT), seed=0)
    f = m.features(scene(3)[0])
    assert tuple(f.coarse.grid.shape[-2:]) == (16, 28) and f.plan.out_size == (256, 448)
    p = m.predict_features(f)
    assert p.traversability.shape == (240, 424) and p.novelty.shape == (240, 424)
    assert m.features_at(f, [[0, 0], [423, 239]]).shape == (2, 384)
