import numpy as np
import pytest
import torch

from chungus_bullet.errors import UserError
from chungus_bullet.perception import workers
from chungus_bullet.perception.backbone import EmbeddedBackbone, get_backbone
from chungus_bullet.perception.dinov2 import DinoV2Backbone
from chungus_bullet.perception.model import TraversabilityModel

from .synth import scene
from .test_model import _label_scenes


def _outputs(model, images):
    out = []
    for rgb in images:
        f = model.features(rgb)
        pred = model.predict_features(f)
        out += [pred.traversability, pred.novelty, pred.class_token,
                np.stack([w.numpy() for w in f.plan.stage_weights[-1:]]),
                model.features_at(f, [[3.0, 5.0], [200.5, 117.25], [423.0, 239.0]])]
    return out


@pytest.mark.parametrize("backbone", ["embedded", "embedded-geo", "dinov2"])
def test_split_prediction_is_bit_identical_to_one_pass(backbone):
    """Splitting one image's prediction across threads changes no bit of it: a trained head, the
    factored (embedded) and the dense (DINOv2, random weights) paths, 1 vs 2 vs 3 workers."""
    torch.manual_seed(0)
    bb = DinoV2Backbone.random(0) if backbone == "dinov2" else get_backbone(backbone)
    model = TraversabilityModel(bb, seed=0)
    cache = _label_scenes(model, [0, 1, 2], 6, np.random.default_rng(0))
    model.retrain(cache)
    images = [scene(s)[0] for s in (3, 4)]
    with workers.using(1):
        one = _outputs(model, images)
    for n in (2, 3):
        with workers.using(n):
            many = _outputs(model, images)
        for a, b in zip(one, many):
            assert a.dtype == b.dtype and np.array_equal(a, b)


def test_chunked_head_is_the_heads_own_formula():
    """The split, chunked dense pass gives exactly what traversability_from_hidden_pre gives on the
    whole image's hidden layer (the one-pass code before the split); shares run in the caller's
    grad mode (torch's is thread-local)."""
    model = TraversabilityModel(get_backbone("embedded-geo"), seed=0)
    model.retrain(_label_scenes(model, [0, 1], 6, np.random.default_rng(1)))
    f = model.features(scene(5)[0])
    with workers.using(2):
        with torch.no_grad():
            whole = model.head.traversability_from_hidden_pre(model._hidden_pre(f))
            assert torch.equal(model._traversability_grid(f), whole)
            assert workers.run_all([torch.is_grad_enabled, torch.is_grad_enabled]) == [False, False]
        assert workers.run_all([torch.is_grad_enabled, torch.is_grad_enabled]) == [True, True]


def test_using_sets_the_count_for_its_block_and_restores_the_one_before():
    """perception.workers: a `using` block's count (None: the default) inside, the outer one after;
    its threads end with it; a bad count is one UserError."""
    default = workers.n_workers()
    assert default == workers.default_workers() and 1 <= default <= workers.MAX_DEFAULT
    with workers.using(3) as n:
        assert n == workers.n_workers() == 3
        with workers.using(None) as inner:
            assert inner == default and workers.n_workers() == default
        assert workers.n_workers() == 3
        workers.run_all([lambda: 1, lambda: 2])
        mine = workers._active
        assert mine._pool is not None
    assert workers.n_workers() == default and mine._pool is None
    with pytest.raises(ValueError):
        with workers.using(2):
            raise ValueError("the block failed")
    assert workers.n_workers() == default
    for bad in (0, -1, 1.5, "two", True):
        with pytest.raises(UserError, match="perception.workers must be a whole number >= 1"):
            workers.using(bad).__enter__()
    assert workers.n_workers() == default


def test_run_all_keeps_order_and_does_not_nest():
    with workers.using(2):
        assert workers.run_all([lambda i=i: i * i for i in range(5)]) == [0, 1, 4, 9, 16]
        inner = workers.run_all([lambda: workers.run_all([workers.in_worker, workers.in_worker]),
                                 lambda: workers.run_all([workers.in_worker, workers.in_worker])])
    assert inner[0] == [False, True]        # the caller's share splits again (here and in the pool) ...
    assert inner[1] == [True, True]         # ... a pool thread's share runs its calls itself (no
                                            # pool thread waits on the pool: no deadlock)
    assert workers.split(10, 3) == [(0, 3), (3, 6), (6, 10)] and workers.split(2, 4) == [(0, 1), (1, 2)]


def test_exception_in_a_share_reaches_the_caller():
    def boom():
        raise ValueError("share failed")
    with workers.using(2), pytest.raises(ValueError, match="share failed"):
        workers.run_all([lambda: 1, boom])


def test_embedded_backbone_grid_size_matches_its_output():
    rgb = scene(0)[0]
    bb = EmbeddedBackbone()
    assert tuple(bb(bb.prepare(rgb)).grid.shape[-2:]) == (bb.grid_size, bb.grid_size) == (56, 56)
    # on a flat grey image every colour, contrast and gradient channel is 0; the last channel is
    # each cell row's image height in [-1, 1], (r + 0.5) / 56 * 2 - 1
    names = EmbeddedBackbone._channel_names()
    g = bb(np.full((240, 424, 3), 128, np.uint8)).grid.numpy()
    for name in ("c1_0", "c2_0", "lc_0", "c1_s0", "gxx_f", "gyy_f", "cgrad", "dog1"):
        assert np.abs(g[names.index(name)]).max() < 1e-5, name
    rows = (np.arange(56) + 0.5) / 56 * 2 - 1
    assert np.allclose(g[-1], rows[:, None]) and names[-1] == "row"
