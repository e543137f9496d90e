import numpy as np
import pytest
import torch

from chungus_bullet.perception.backbone import EmbeddedBackbone
from chungus_bullet.perception.head import HeadConfig, TraversabilityHead, head_loss, rizz_loss
from chungus_bullet.perception.train import _FlatAdam, _params_from_head, _Problem, train_head


def test_rizz_loss_by_hand():
    pa = torch.tensor([0.2, 0.9, 0.5, 0.3])
    pb = torch.tensor([0.6, 0.1, 0.5, 0.4])
    t = torch.tensor([1, 1, -1, 0])
    # d = 0.4, -0.8, 0.0, 0.1
    # unequal: max(0, 0.5 - 1*0.4)^2 = 0.01 ; max(0, 0.5 + 0.8)^2 = 1.69 ; max(0, 0.5 - (-1)*0)^2 = 0.25
    # mean = 1.95 / 3 = 0.65 ; equal: 0.1^2 = 0.01
    assert float(rizz_loss(pa, pb, t)) == pytest.approx(0.65 + 0.01, abs=1e-6)
    # empty terms are 0
    assert float(rizz_loss(pa[:1], pb[:1], t[:1])) == pytest.approx(0.01, abs=1e-7)
    assert float(rizz_loss(pa[3:], pb[3:], t[3:])) == pytest.approx(0.01, abs=1e-7)
    # with the reconstruction term: + 0.1 * (mean mse_a + mean mse_b)
    ma = torch.tensor([1.0, 2.0, 3.0, 4.0])
    mb = torch.tensor([0.0, 0.0, 0.0, 2.0])
    assert float(head_loss(pa, pb, t, ma, mb)) == pytest.approx(0.66 + 0.1 * (2.5 + 0.5), abs=1e-6)


def test_head_architecture():
    h = TraversabilityHead()
    shapes = {k: tuple(v.shape) for k, v in h.state_dict().items()}
    assert shapes == {"fc1.weight": (128, 384, 1, 1), "fc1.bias": (128,), "fc2.weight": (1, 128, 1, 1),
                      "fc2.bias": (1,), "recon.weight": (384, 128, 1, 1), "recon.bias": (384,)}
    x = torch.randn(2, 384, 5, 7)
    with torch.no_grad():
        p, r = h(x)
    assert p.shape == (2, 1, 5, 7) and r.shape == (2, 384, 5, 7)
    assert float(p.min()) >= 0 and float(p.max()) <= 1


def _toy(P=40, L=30, seed=0, in_span=False):
    g = torch.Generator().manual_seed(seed)
    if in_span:
        B = EmbeddedBackbone().basis
        X = torch.randn(P, B.shape[1], generator=g) @ B.T
    else:
        B = None
        X = torch.randn(P, 384, generator=g)
    ia = torch.randint(0, P, (L,), generator=g)
    ib = torch.randint(0, P, (L,), generator=g)
    t = torch.randint(-1, 2, (L,), generator=g).float()
    return X, ia, ib, t, B


@pytest.fixture(params=["numpy-path", "torch-path"])
def step_path(request, monkeypatch):
    """The factored step runs in numpy below SMALL_PROBLEM_PIXELS and in torch above: test both."""
    import chungus_bullet.perception.train as head_mod
    if request.param == "torch-path":
        monkeypatch.setattr(head_mod, "SMALL_PROBLEM_PIXELS", 0)
    return request.param


@pytest.mark.parametrize("factored", [False, True])
def test_gradients_without_loss_are_bit_identical(factored, step_path):
    X, ia, ib, t, B = _toy(in_span=factored)
    cfg = HeadConfig()
    prm = _params_from_head(TraversabilityHead(cfg).init_seeded(torch.Generator().manual_seed(3)))
    prob = _Problem(X.numpy(), ia.numpy(), ib.numpy(), t.numpy(), cfg, B.numpy() if factored else None)
    _, g1 = prob.loss_and_grads(prm)
    loss, g2 = prob.loss_and_grads(prm, need_loss=False)
    assert np.isnan(loss) == factored       # only the factored form skips the loss
    for k in g1:
        assert np.array_equal(np.asarray(g1[k]), np.asarray(g2[k])), k


@pytest.mark.parametrize("fused", [False, True])
@pytest.mark.parametrize("weight_decay", [0.0, 1e-3])
def test_flat_adam_matches_torch_adam(weight_decay, fused, monkeypatch):
    from chungus_bullet.perception import train as head_mod
    if fused and not head_mod._fused_adam_available():
        pytest.skip("this torch has no fused CPU Adam")
    monkeypatch.setattr(head_mod, "_FUSED_ADAM", fused)
    rng = np.random.default_rng(0)
    cfg = HeadConfig(lr=1e-2, weight_decay=weight_decay)
    init = {"W": rng.normal(size=(6, 5)).astype(np.float32), "b": rng.normal(size=6).astype(np.float32),
            "s": np.float32(0.3)}
    ref = {k: torch.from_numpy(np.atleast_1d(v).copy()) for k, v in init.items()}
    opt = torch.optim.Adam(list(ref.values()), lr=cfg.lr, weight_decay=weight_decay)
    views, adam = _FlatAdam.from_params(init, cfg)
    assert adam._fused == fused
    for _ in range(60):
        g = {k: (rng.normal(size=np.shape(v)) * 3).astype(np.float32) for k, v in init.items()}
        for k, tp in ref.items():
            tp.grad = torch.from_numpy(np.atleast_1d(g[k]).copy())
        opt.step()
        adam.step(g)
    for k, tp in ref.items():
        np.testing.assert_allclose(np.ravel(views[k]), tp.numpy().ravel(), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("gamma", [0.1, 0.0])
@pytest.mark.parametrize("factored", [False, True])
def test_hand_written_gradients_match_autograd(factored, gamma, step_path):
    X, ia, ib, t, B = _toy(in_span=factored)
    cfg = HeadConfig(gamma=gamma)
    head = TraversabilityHead(cfg).init_seeded(torch.Generator().manual_seed(3))
    prob = _Problem(X.numpy(), ia.numpy(), ib.numpy(), t.numpy(), cfg, B.numpy() if factored else None)
    loss, grads = prob.loss_and_grads(_params_from_head(head))
    names = {"fc1.weight": "W1", "fc1.bias": "b1", "fc2.weight": "w2", "fc2.bias": "b2",
             "recon.weight": "Wr", "recon.bias": "br"}
    # autograd on the plain definition
    head.zero_grad()
    p, r = head.forward_pixels(X)
    mse = ((r - X) ** 2).mean(1)
    ref = head_loss(p[ia], p[ib], t, mse[ia], mse[ib], cfg.margin, cfg.gamma)
    ref.backward()
    assert float(loss) == pytest.approx(float(ref.detach()), rel=1e-4)
    for name, prm in head.named_parameters():
        g = torch.as_tensor(np.asarray(grads[names[name]], dtype=np.float32)).reshape(prm.shape)
        assert torch.allclose(g, prm.grad, rtol=1e-3, atol=1e-5), name


def test_training_is_bit_identical_and_seeded():
    X, ia, ib, t, _ = _toy(P=60, L=50)
    cfg = HeadConfig(steps=50)
    h1, s1 = train_head(X, ia, ib, t, cfg, seed=7)
    h2, s2 = train_head(X, ia, ib, t, cfg, seed=7)
    h3, _ = train_head(X, ia, ib, t, cfg, seed=8)
    for k, v in h1.state_dict().items():
        assert torch.equal(v, h2.state_dict()[k])
    assert not torch.equal(h1.fc1.weight, h3.fc1.weight)
    assert s1.loss_last < s1.loss_first


def test_minibatch_path_deterministic():
    X, ia, ib, t, _ = _toy(P=80, L=200)
    cfg = HeadConfig(steps=20, batch_pairs=64)
    h1, _ = train_head(X, ia, ib, t, cfg, seed=1)
    h2, _ = train_head(X, ia, ib, t, cfg, seed=1)
    assert all(torch.equal(v, h2.state_dict()[k]) for k, v in h1.state_dict().items())


def test_training_learns_an_ordering():
    g = torch.Generator().manual_seed(0)
    X = torch.randn(200, 384, generator=g)
    value = torch.sigmoid(X[:, 0] * 2)
    ia = torch.randint(0, 200, (300,), generator=g)
    ib = torch.randint(0, 200, (300,), generator=g)
    d = value[ib] - value[ia]
    t = torch.where(d.abs() <= 0.1, 0.0, torch.sign(d))
    head, _ = train_head(X, ia, ib, t, HeadConfig(steps=200), seed=0)
    p, _ = head.forward_pixels(X)
    pred = torch.sign(p[ib] - p[ia])
    unequal = t != 0
    assert float((pred[unequal] == t[unequal]).float().mean()) > 0.95


def test_config_bounds_and_the_defaults_loss():
    """steps 0 (no training) and one-pair batches are allowed; the default loss is L_RIZZ with margin
    0.5 plus 0.1 x the mean reconstruction MSE (paper Sec. III-A)."""
    from chungus_bullet.perception.head import evaluate_loss
    assert HeadConfig(steps=0).steps == 0 and HeadConfig(batch_pairs=1).batch_pairs == 1
    for bad in ({"steps": -1}, {"lr": 0.0}, {"batch_pairs": 0}, {"margin": -0.1}, {"gamma": -1.0}, {"hidden": 0}):
        with pytest.raises(ValueError):
            HeadConfig(**bad)
    h = TraversabilityHead().init_seeded(torch.Generator().manual_seed(0))
    X = torch.randn(3, 384, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        p, r = h.forward_pixels(X)
    mse = ((r - X) ** 2).mean(1)
    d = p[1] - p[0]                                     # one pair (0, 1) labelled 1: hinge (0.5 - d)^2
    want = max(0.5 - float(d), 0.0) ** 2 + 0.1 * (float(mse[0]) + float(mse[1]))
    assert evaluate_loss(h, X.numpy(), [0], [1], [1]) == pytest.approx(want, rel=1e-5)


def test_traversability_from_the_hidden_pre_activation_is_the_pixel_forward():
    h = TraversabilityHead().init_seeded(torch.Generator().manual_seed(2))
    X = torch.randn(6, 384, generator=torch.Generator().manual_seed(3))
    with torch.no_grad():
        p, _ = h.forward_pixels(X)
        hpre = (X @ h.W1().T + h.fc1.bias).T.reshape(128, 2, 3)
        q = h.traversability_from_hidden_pre(hpre)
    assert q.shape == (2, 3)
    np.testing.assert_allclose(q.reshape(-1).numpy(), p.numpy(), rtol=1e-5, atol=1e-6)


def test_blas_threads_limits_numpys_openblas_and_restores_it():
    """train_head runs a small problem on one BLAS thread (threadpoolctl) and gives the count back."""
    from threadpoolctl import threadpool_info

    from chungus_bullet.perception.train import _blas_threads

    def counts():
        return [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]

    before = counts()
    with _blas_threads(1):
        assert counts() and all(n == 1 for n in counts())
    assert counts() == before
