import numpy as np
import pytest
import torch

from chungus_bullet.errors import UserError
from chungus_bullet.perception.backbone import EmbeddedBackbone, EmbeddedGeoBackbone, get_backbone
from chungus_bullet.perception.geometry import (
    N_CHANNELS,
    RAISED_RANGE,
    default_weights_path,
    groundness_target,
    load_geometry,
    neighbourhood,
    raisedness_target,
    train_geometry,
)
from chungus_bullet.perception.model import TraversabilityModel

from .synth import scene


def _points(kind: str, h: int = 40, w: int = 60) -> np.ndarray:
    u, v = np.meshgrid(np.linspace(-1, 1, w), np.linspace(0, 2, h))
    if kind == "floor":          # z = 0, x / y spread over the image
        return np.stack([u * 3, 2 + v * 4, np.zeros_like(u)], -1)
    return np.stack([u * 3, np.full_like(u, 5.0), 2 - v], -1)       # wall: y = 5, z up the image


def test_groundness_is_one_on_a_floor_and_zero_on_a_wall():
    floor = groundness_target(_points("floor"), np.zeros((40, 60), bool))
    wall = groundness_target(_points("wall"), np.zeros((40, 60), bool))
    assert np.nanmin(floor[5:-5, 5:-5]) > 0.99
    assert np.nanmax(wall[5:-5, 5:-5]) < 0.01


def test_groundness_leaves_invalid_pixels_out():
    invalid = np.zeros((40, 60), bool)
    invalid[:10] = True
    g = groundness_target(_points("floor"), invalid)
    assert np.isnan(g[:10]).all() and np.isfinite(g[10:]).all()


def test_raisedness_is_the_height_above_the_ground_clipped():
    floor = raisedness_target(_points("floor"), np.zeros((40, 60), bool))
    assert np.all(floor == 0)
    P = _points("floor")
    P[..., 2] = 0.5 * RAISED_RANGE                       # a curb's top: flat, but half the range up
    invalid = np.zeros((40, 60), bool)
    invalid[:5] = True
    r = raisedness_target(P, invalid)
    assert np.isnan(r[:5]).all() and np.allclose(r[5:], 0.5)
    wall = raisedness_target(_points("wall"), np.zeros((40, 60), bool))      # z from 2 m down to 0
    assert wall.max() == 1.0 and wall.min() == 0.0 and np.all(np.diff(wall[:, 0]) <= 0)


def test_neighbourhood_stacks_the_cell_and_its_eight_neighbours():
    ch = np.arange(2 * 6 * 6, dtype=np.float32).reshape(2, 6, 6)
    nb = neighbourhood(ch, dilation=2)
    assert nb.shape == (18, 6, 6)
    assert np.array_equal(nb[8:10], ch)                 # centre offset (0, 0) is the 5th of 9
    assert nb[0, 3, 3] == ch[0, 1, 1]                   # offset (-2, -2)
    assert nb[0, 0, 0] == ch[0, 0, 0]                   # edge-replicated


def test_training_fits_a_learnable_target_and_is_deterministic():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(6000, 18)).astype(np.float32)
    y = (1 / (1 + np.exp(-2 * X[:, 3]))).astype(np.float32)
    a, st = train_geometry(X, y, steps=400, batch=512, seed=1)
    b, _ = train_geometry(X, y, steps=400, batch=512, seed=1)
    assert st["val_mse"] < 0.1 * st["val_var"]
    for k, v in a.state_dict().items():
        assert torch.equal(v, b.state_dict()[k]), k
    ch = a.channels(rng.normal(size=(2, 8, 8)).astype(np.float32))
    assert a.n_outputs == 1 and ch.shape == (a.n_channels, 8, 8) and np.isfinite(ch).all()


def test_two_targets_with_gaps_train_per_output_and_reload(tmp_path):
    rng = np.random.default_rng(1)
    X = rng.normal(size=(6000, 18)).astype(np.float32)
    y = np.stack([1 / (1 + np.exp(-2 * X[:, 3])), 1 / (1 + np.exp(2 * X[:, 7]))], 1).astype(np.float32)
    y[::3, 1] = np.nan                                   # no target there: left out of that output's loss
    net, st = train_geometry(X, y, steps=400, batch=512, seed=1)
    assert net.n_outputs == 2 and net.n_channels == N_CHANNELS + 1     # the shipped net has one output
    assert len(st["val_mse"]) == 2 and all(m < 0.1 * v for m, v in zip(st["val_mse"], st["val_var"]))
    path = tmp_path / "geo.pt"
    torch.save(net.state_dict(), path)
    again = load_geometry(path, n_in=18)
    ch = rng.normal(size=(2, 8, 8)).astype(np.float32)
    assert np.array_equal(again.channels(ch), net.channels(ch))
    # a one-output file (the shipped groundness-only kind) loads with one channel fewer
    one, _ = train_geometry(X, y[:, 0], steps=50, batch=512, seed=1)
    torch.save(one.state_dict(), path)
    assert load_geometry(path).channels(ch).shape == (N_CHANNELS, 8, 8)


def test_missing_or_foreign_weights_are_one_line_errors(tmp_path):
    with pytest.raises(UserError, match="geometry weights missing"):
        load_geometry(tmp_path / "none.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a torch file")
    with pytest.raises(UserError, match="not a geometry weights file"):
        load_geometry(bad)
    with pytest.raises(UserError, match="not a geometry weights file"):
        EmbeddedGeoBackbone(weights=str(bad))


def test_shipped_weights_give_the_geo_backbone():
    assert default_weights_path().is_file(), "assets/embedded_geo/geometry.pt (tools/train_geometry.py)"
    bb = get_backbone("embedded-geo")
    assert isinstance(bb, EmbeddedGeoBackbone)
    rgb, _, _ = scene(3)
    a, b = bb(rgb), bb(rgb)
    base = EmbeddedBackbone()(rgb)
    assert a.grid.shape == (base.grid.shape[0] + N_CHANNELS, 56, 56)
    assert torch.equal(a.grid, b.grid)
    assert torch.equal(a.grid[: base.grid.shape[0]], base.grid)          # the filter bank is unchanged
    np.testing.assert_allclose(a.class_token, base.class_token, rtol=1e-5, atol=1e-5)   # novelty unchanged
    assert a.full_grid().shape == (384, 56, 56)
    # the sky of the synthetic scene faces nowhere; its ground (bottom rows) faces up
    g = a.grid[base.grid.shape[0]].numpy() / 4.0
    assert g[-10:].mean() > g[:8].mean()


def test_geo_model_predicts_and_checkpoints(tmp_path):
    m = TraversabilityModel(get_backbone("embedded-geo"), seed=0)
    rgb, _, _ = scene(4)
    p = m.predict(rgb)
    assert p.traversability.shape == rgb.shape[:2]
    assert 0.0 <= p.traversability.min() and p.traversability.max() <= 1.0
    path = m.save(tmp_path / "geo.pt")
    back = TraversabilityModel.load(path)
    assert back.backbone.name == "embedded-geo" and back.backbone.signature == m.backbone.signature
    q = back.predict(rgb)                                # the same head on the same features
    np.testing.assert_allclose(q.traversability, p.traversability, atol=1e-6)
    np.testing.assert_allclose(q.novelty, p.novelty, atol=1e-6)
    np.testing.assert_allclose(q.class_token, p.class_token, atol=1e-6)


def test_a_checkpoint_refuses_other_geometry_weights(tmp_path):
    m = TraversabilityModel(get_backbone("embedded-geo"), seed=0)
    path = m.save(tmp_path / "head.pt")
    rng = np.random.default_rng(2)
    X = rng.normal(size=(2000, 9 * len(EmbeddedBackbone._channel_names()))).astype(np.float32)
    other, _ = train_geometry(X, np.full((2000, 2), 0.5, np.float32), steps=5, batch=256, seed=3)
    torch.save(other.state_dict(), tmp_path / "other.pt")
    with pytest.raises(UserError, match="trained on features"):
        TraversabilityModel.load(path, backbone_weights=str(tmp_path / "other.pt"))
    assert TraversabilityModel.load(path).backbone.signature == m.backbone.signature


def test_feature_caches_are_named_by_the_geometry_weights(tmp_path):
    from chungus_bullet.perception.commands import cache_path

    rng = np.random.default_rng(4)
    X = rng.normal(size=(2000, 9 * len(EmbeddedBackbone._channel_names()))).astype(np.float32)
    other, _ = train_geometry(X, np.full((2000, 2), 0.5, np.float32), steps=5, batch=256, seed=3)
    torch.save(other.state_dict(), tmp_path / "other.pt")
    a, b = get_backbone("embedded-geo"), get_backbone("embedded-geo", weights=str(tmp_path / "other.pt"))
    assert cache_path(tmp_path, "train", a) != cache_path(tmp_path, "train", b)
    assert cache_path(tmp_path, "train", a) == cache_path(tmp_path, "train", get_backbone("embedded-geo"))
    assert cache_path(tmp_path, "val", EmbeddedBackbone()).name == "cache_val_embedded.npz"
