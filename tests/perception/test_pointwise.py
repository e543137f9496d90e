"""The prediction evaluated only where it is read (perception/pointwise.py) against the whole frame."""
import numpy as np
import pytest
import torch

from chungus_bullet.perception.backbone import EmbeddedGeoBackbone
from chungus_bullet.perception.model import TraversabilityModel
from chungus_bullet.perception.pointwise import DeferredNavigation, DeferredPrediction
from chungus_bullet.perception.upsample import JBU, _guidance

from .synth import scene


def _map_like_pixels(shape, seed=0):
    """Pixels as the map reads them: scattered over the ground half, denser towards the horizon,
    plus the image's corners and edges (the JBU's clamped borders)."""
    H, W = shape
    rng = np.random.default_rng(seed)
    v = np.concatenate([rng.integers(H // 3, H, 1500), [0, 0, H - 1, H - 1, H // 2, H - 1]])
    u = np.concatenate([rng.integers(0, W, 1500), [0, W - 1, 0, W - 1, W - 1, W // 2]])
    return np.unique(v * W + u)


@pytest.fixture(scope="module")
def geo_model():
    return TraversabilityModel(EmbeddedGeoBackbone(), seed=0)


def _check(model, rgb, tol_trav=1e-5, tol_nov=1e-4):
    f = model.features(rgb)
    full = model.predict_features(f)
    px = _map_like_pixels(f.image_size)
    trav, nov = model.predict_deferred(f).at(px)
    assert trav.shape == nov.shape == px.shape and trav.dtype == np.float32
    assert np.abs(trav - full.traversability.reshape(-1)[px]).max() < tol_trav
    ref = full.novelty.reshape(-1)[px]
    assert np.abs(nov - ref).max() < tol_nov * max(float(ref.max()), 1e-12)
    return f, full, px


def test_deferred_prediction_equals_the_whole_frame_at_its_pixels(geo_model):
    """The default (factored) path: the JBU stages run backwards from the pixels, exact up to
    rounding; the whole frame on first read is predict_features itself."""
    rgb = scene(3)[0]
    f, full, px = _check(geo_model, rgb)
    d = geo_model.predict_deferred(f)
    assert np.array_equal(d.traversability, full.traversability) and np.array_equal(d.novelty, full.novelty)
    assert np.array_equal(d.at(px)[0], full.traversability.reshape(-1)[px])   # after it: read from it
    assert d.at(np.zeros(0, np.int64))[0].size == 0


@pytest.mark.parametrize("backbone", ["embedded-inv", "embedded-geo"])
def test_the_two_outputs_at_once_are_bit_for_bit_those_of_one_thread(backbone):
    """`at` evaluates the traversability and the novelty side by side on the perception workers:
    every element as in one serial pass."""
    from chungus_bullet.perception.backbone import get_backbone
    from chungus_bullet.perception.workers import using

    model = TraversabilityModel(get_backbone(backbone), seed=0)
    f = model.features(scene(5)[0])
    px = _map_like_pixels(f.image_size, seed=1)
    out = {}
    for n in (1, 2, 3):
        with using(n):
            out[n] = model.predict_deferred(f).at(px)
    for n in (2, 3):
        assert np.array_equal(out[n][0], out[1][0]) and np.array_equal(out[n][1], out[1][1])


def test_deferred_prediction_dinov2_logit_path():
    """A 384-D grid through four stages, the logit through the last (DINOv2 with random weights)."""
    from chungus_bullet.perception.dinov2 import DinoV2Backbone
    model = TraversabilityModel(DinoV2Backbone.random(0), seed=0)
    _check(model, scene(4)[0])


def test_deferred_prediction_keeps_the_head_it_was_made_with(geo_model):
    """A retrain replaces the model's head; a prediction made before it keeps the old one."""
    import copy
    model = copy.copy(geo_model)
    rgb = scene(5)[0]
    f = model.features(rgb)
    d = model.predict_deferred(f)
    before = model.predict_features(f).traversability
    model.head = TraversabilityModel(geo_model.backbone, seed=1).head
    px = _map_like_pixels(f.image_size)
    assert np.abs(d.at(px)[0] - before.reshape(-1)[px]).max() < 1e-5


def test_deferred_navigation_is_what_the_map_fuses(geo_model):
    rgb = scene(6)[0]
    f = geo_model.features(rgb)
    d = geo_model.predict_deferred(f)
    nav = geo_model.navigation_deferred(d)
    assert isinstance(nav, DeferredNavigation) and nav.shape == f.image_size
    want = geo_model.navigation_traversability(geo_model.predict_features(f))
    px = _map_like_pixels(f.image_size)
    assert np.abs(nav.at(px) - want.reshape(-1)[px]).max() < 1e-5
    assert np.array_equal(np.asarray(nav), want)
    eager = geo_model.navigation_deferred(geo_model.predict_features(f))
    assert isinstance(eager, np.ndarray) and not isinstance(d, np.ndarray) and isinstance(d, DeferredPrediction)


@pytest.mark.parametrize("C,h", [(1, 16), (5, 12), (47, 8)])
def test_stage_rows_equals_the_dense_stage(C, h):
    """One x2 JBU stage at chosen output pixels (borders included), from the whole source grid or
    from the rows of only the source pixels their windows read (window_sources)."""
    H = 2 * h
    g = torch.Generator().manual_seed(C)
    src = torch.randn(C, h, h + 2, generator=g)
    size = (H, H + 4)
    jbu = JBU()
    guide = _guidance(torch.rand(3, *size, generator=g))
    w = jbu.stage_weights(guide)
    ref = JBU.apply_stage(src, size, w).reshape(C, -1)
    q = torch.unique(torch.cat([torch.randint(0, size[0] * size[1], (40,), generator=g),
                                torch.tensor([0, size[1] - 1, size[0] * size[1] - 1])]))
    wq = w.reshape(49, -1)[:, q]
    assert torch.allclose(jbu.weights_at(guide, q), wq, atol=1e-6)
    assert (JBU.stage_at(src, size, wq, q) - ref[:, q].T).abs().max() < 1e-5
    s = JBU.window_sources(q, size, (h, h + 2))
    row_of = torch.full((h * (h + 2),), -1, dtype=torch.int64)
    row_of[s] = torch.arange(s.numel())
    rows = src.reshape(C, -1).T[s].contiguous()
    assert (JBU.stage_rows(rows, (h, h + 2), size, wq, q, row_of) - ref[:, q].T).abs().max() < 1e-5

