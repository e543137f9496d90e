"""perception/invariant.py: the view-invariant projection of backbone embedded-inv."""
import numpy as np
import pytest

from chungus_bullet.errors import UserError
from chungus_bullet.perception import invariant as inv


def _views(n=4000, seed=0):
    """Cells of two views of n world points: channel 0 is the surface (the same in both views),
    channel 1 changes with the view, channel 2 is the row."""
    rng = np.random.default_rng(seed)
    surface = rng.standard_normal(n)
    row_a, row_b = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    view = lambda row: np.stack([surface + 0.05 * rng.standard_normal(n), 2.0 * rng.standard_normal(n), row], 1)  # noqa: E731
    X = np.concatenate([view(row_a), view(row_b)]).astype(np.float32)
    return X, np.arange(n), np.arange(n) + n


def test_fit_keeps_what_both_views_share():
    X, a, b = _views()
    p = inv.fit_projection(X, a, b, row_index=2, rng=np.random.default_rng(0), max_view_share=0.3)
    # the surface direction changes by 0.05^2 / (1 + 0.05^2) between views: kept, and first
    assert p.view_share[0] == pytest.approx(0.0025, abs=0.002)
    assert np.all(p.view_share <= 0.3)
    y = p.apply(X.T.reshape(3, -1, 1))[:, :, 0].T          # (2n, k)
    assert abs(np.corrcoef(y[:, 0], X[:, 0])[0, 1]) > 0.99
    assert abs(np.corrcoef(y[:, 0], X[:, 1])[0, 1]) < 0.05
    assert np.allclose(y[a], y[b], atol=0.5)                 # every kept direction agrees across views
    # unit variance each, by construction (W^T S_total W = I, up to the ridge)
    assert np.allclose(y.std(0), 1.0, atol=0.05)


def test_apply_is_the_standardised_expansion_times_W(tmp_path):
    X, a, b = _views(500)
    p = inv.fit_projection(X, a, b, row_index=2, rng=np.random.default_rng(1))
    ch = X[:12].T.reshape(3, 3, 4)
    E = inv.expand(X[:12].astype(np.float64), 2)
    assert E.shape == (12, 9) and np.allclose(E[:, 3:6], X[:12] * X[:12, 2:3])
    want = ((E - p.mean) / p.std) @ p.W
    assert np.allclose(p.apply(ch).reshape(p.k, 12).T, want, atol=1e-4)
    p.save(tmp_path / "p.npz")
    q = inv.InvariantProjection.load(tmp_path / "p.npz")
    assert np.array_equal(q.apply(ch), p.apply(ch)) and q.row_index == 2 and q.n_in == 3
    with pytest.raises(UserError, match="takes 3 channels"):
        p.apply(np.zeros((4, 2, 2), np.float32))
    (tmp_path / "bad.npz").write_bytes(b"not a file of ours")
    with pytest.raises(UserError, match="not an invariant projection"):
        inv.InvariantProjection.load(tmp_path / "bad.npz")
    with pytest.raises(UserError, match="missing"):
        inv.InvariantProjection.load(tmp_path / "none.npz")


def test_cells_project_onto_themselves_and_hidden_points_are_not_visible():
    H, W, n = 60, 80, 10
    K = np.array([[50.0, 0, W / 2], [0, 50.0, H / 2], [0, 0, 1]])
    T = np.eye(4)
    depth = np.full((H, W), 4.0, np.float32)
    sky = np.zeros((H, W), bool)
    sky[:6] = True                                           # the top row of cells
    P, ok = inv.cell_points(depth, sky, K, T, n)
    assert ok.reshape(n, n)[0].sum() == 0 and ok.reshape(n, n)[1:].all()
    assert np.allclose(P[ok][:, 2], 4.0)
    cell, vis = inv.project_cells(P, depth, sky, K, T, n)
    assert np.array_equal(cell[ok], np.flatnonzero(ok)) and vis[ok].all()
    # the same points seen from 1 m further back: they land nearer the image centre
    T2 = np.eye(4)
    T2[2, 3] = -1.0
    depth2 = np.full((H, W), 5.0, np.float32)
    cell2, vis2 = inv.project_cells(P, depth2, np.zeros_like(sky), K, T2, n)
    centre = np.flatnonzero(ok)[np.argmin(np.abs(P[ok, 0]) + np.abs(P[ok, 1]))]
    assert vis2[ok].all() and cell2[centre] == centre
    # a wall 2 m in front of the second camera hides them
    cell3, vis3 = inv.project_cells(P, np.full((H, W), 2.0, np.float32), np.zeros_like(sky), K, T2, n)
    assert not vis3.any()


def test_embedded_inv_backbone_is_the_projected_geo_channels():
    from chungus_bullet.perception.backbone import get_backbone

    rng = np.random.default_rng(0)
    img = rng.integers(0, 255, (224, 224, 3), dtype=np.uint8)
    bb, geo = get_backbone("embedded-inv"), get_backbone("embedded-geo")
    f = bb(img)
    assert f.grid.shape == (bb.projection.k, 56, 56) and f.basis.shape == (384, bb.projection.k)
    assert np.allclose(f.grid.numpy(), bb.projection.apply(geo.channels(img)), atol=1e-5)
    assert np.array_equal(f.class_token, geo(img).class_token)      # novelty unchanged
    assert bb.signature.startswith("embedded-inv:") and bb.signature != geo.signature
    assert np.array_equal(bb(img).grid.numpy(), f.grid.numpy())
