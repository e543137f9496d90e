import math

import numpy as np
import pytest

from chungus_bullet.errors import UserError
from chungus_bullet.perception.novelty import NoveltyIndex


def _brute_nn(x):
    d = np.sqrt(((x[:, None] - x[None]) ** 2).sum(-1))
    np.fill_diagonal(d, np.inf)
    return d.min(1)


def test_threshold_mu_plus_alpha_sigma_l2():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(50, 384)).astype(np.float32)
    idx = NoveltyIndex("l2")
    idx.add(x[:20])
    idx.add(x[20:])          # extend after a retrain
    nn = _brute_nn(x.astype(np.float64))
    assert np.allclose(idx.nearest_other_distances(), nn, rtol=1e-4)
    for a in (1, 2, 3):
        assert idx.threshold(a) == pytest.approx(nn.mean() + a * nn.std(), rel=1e-4)
    q = rng.normal(size=384).astype(np.float32)
    assert idx.distance(q) == pytest.approx(np.sqrt(((x - q) ** 2).sum(1)).min(), rel=1e-4)
    assert idx.is_novel(q * 10, 2)
    assert not idx.is_novel(x[3] + 1e-3, 2)


def test_fewer_than_two_entries_everything_novel():
    idx = NoveltyIndex()
    z = np.zeros(384, np.float32)
    assert math.isinf(idx.threshold(2)) and idx.is_novel(z, 2)
    idx.add(z[None])
    assert math.isinf(idx.threshold(2)) and idx.is_novel(z, 2)
    idx.add(np.ones((1, 384), np.float32))
    assert not math.isinf(idx.threshold(2))


def test_duplicates_have_zero_nn_distance():
    idx = NoveltyIndex()
    x = np.ones((3, 384), np.float32)
    idx.add(x)
    assert np.allclose(idx.nearest_other_distances(), 0)


def test_cosine_metric(tmp_path):
    rng = np.random.default_rng(1)
    x = rng.normal(size=(30, 384)).astype(np.float32)
    idx = NoveltyIndex("cosine")
    idx.add(x)
    xn = x / np.linalg.norm(x, axis=1, keepdims=True)
    cos = xn @ xn.T
    np.fill_diagonal(cos, -np.inf)
    nn = 1 - cos.max(1)
    assert np.allclose(idx.nearest_other_distances(), nn, atol=1e-5)
    # scale invariance
    assert idx.distance(x[0] * 5) == pytest.approx(0.0, abs=1e-5)
    idx.save(tmp_path / "i.npz")
    back = NoveltyIndex.load(tmp_path / "i.npz")
    assert back.metric == "cosine" and len(back) == 30
    assert back.threshold(2) == pytest.approx(idx.threshold(2))


def test_bad_metric():
    with pytest.raises(UserError):
        NoveltyIndex("manhattan")


def test_a_4000_entry_index_answers_the_brute_force_nearest():
    """The query's time is benchmarks/bench_perception.py's (table 4, "novelty query"); here its value."""
    rng = np.random.default_rng(2)
    x = rng.normal(size=(4000, 384)).astype(np.float32)
    idx = NoveltyIndex()
    idx.add(x)
    q = rng.normal(size=(3, 384)).astype(np.float32)
    q[0] *= 3                                                   # far from every entry
    q[2] = x[1234] + 0.01                                       # next to one entry
    d = np.sqrt(((x[None].astype(np.float64) - q[:, None]) ** 2).sum(-1)).min(1)
    assert np.allclose(idx.distances(q), d, rtol=1e-4)
    assert idx.distance(q[2]) == pytest.approx(0.01 * math.sqrt(384), rel=1e-3)
    assert idx.is_novel(q[0], 2) and not idx.is_novel(q[2], 2)


def test_replay_is_the_index_rule_frame_by_frame():
    from chungus_bullet.perception.novelty import replay

    rng = np.random.default_rng(0)
    tok = np.cumsum(rng.normal(size=(120, 16)), axis=0).astype(np.float32)     # a drifting view
    idx, asked = NoveltyIndex("l2", 16), []
    for i, t in enumerate(tok):
        if idx.is_novel(t, 1.0):
            idx.add(t)
            asked.append(i)
    assert replay(tok, 1.0) == asked and asked[:2] == [0, 1]
    assert len(replay(tok, 2.0)) < len(asked)                  # a higher alpha asks fewer
    # a forced ask joins the index (the next frames are measured against it too)
    forced = replay(tok, 1.0, forced=[5])
    assert 5 in forced and forced != asked
    # frames not looked at are not asked; the second image is then the first frame looked at
    check = np.ones(len(tok), bool)
    check[1:4] = False
    later = replay(tok, 1.0, check=check)
    assert later[:2] == [0, 4] and not set(later) & {1, 2, 3}
    with pytest.raises(ValueError):
        replay(tok[0], 1.0)


def test_reset_and_an_empty_index():
    idx = NoveltyIndex()
    assert idx.vectors().shape == (0, 384) and math.isinf(idx.distance(np.zeros(384, np.float32)))
    idx.add(np.eye(3, 384, dtype=np.float32))
    assert idx.threshold(1.0) == pytest.approx(math.sqrt(2))           # every entry sqrt(2) from the others
    idx.reset()
    assert len(idx) == 0 and idx.nearest_other_distances().size == 0 and idx.vectors().shape == (0, 384)
    assert math.isinf(idx.threshold(1.0)) and idx.is_novel(np.ones(384, np.float32), 1.0)


def test_replay_second_gap_and_default_alpha():
    """With one image in the index, the next second_gap - 1 frames are not looked at (HilConfig.second_gap);
    alpha defaults to 1 (hil.alpha's default)."""
    from chungus_bullet.perception.novelty import replay

    rng = np.random.default_rng(1)
    tok = np.cumsum(rng.normal(size=(40, 8)), axis=0).astype(np.float32)
    assert replay(tok, 1.0, second_gap=3)[:2] == [0, 3]
    assert replay(tok, 1.0)[:2] == [0, 1]
    assert replay(tok) == replay(tok, 1.0) != replay(tok, 3.0)
