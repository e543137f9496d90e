import numpy as np
import torch

from chungus_bullet.perception.upsample import JBU, Bilinear, sample_points


def _edge_case():
    H = W = 224
    img = torch.zeros(3, H, W)
    img[:, :, 102:] = 1.0                     # sharp guidance edge at column 102
    src = torch.zeros(1, 56, 56)
    # coarse feature: a step at the same place, pooled into 4-px cells (cell 25 holds the edge)
    fine = torch.zeros(1, H, W)
    fine[:, :, 102:] = 1.0
    src = torch.nn.functional.avg_pool2d(fine[None], 4)[0]
    return img, src


def _transition_width(row: torch.Tensor) -> int:
    return int(((row > 0.2) & (row < 0.8)).sum())


def test_jbu_keeps_sharp_edge_bilinear_blurs_it():
    img, src = _edge_case()
    jbu = JBU()
    out_j = jbu(img, src)
    out_b = Bilinear()(img, src)
    assert out_j.shape == (1, 224, 224) and out_b.shape == (1, 224, 224)
    row_j, row_b = out_j[0, 112], out_b[0, 112]
    assert _transition_width(row_j) == 0          # one-pixel step
    assert _transition_width(row_b) >= 4          # a ramp over several pixels
    assert float((row_j[1:] - row_j[:-1]).max()) > 0.7
    assert float((row_b[1:] - row_b[:-1]).max()) < 0.2
    # JBU: left of the edge low, right high
    assert float(row_j[:102].max()) < 0.2 and float(row_j[102:].min()) > 0.8


def test_jbu_is_linear_and_weights_sum_to_one():
    g = torch.Generator().manual_seed(0)
    img = torch.rand(3, 224, 224, generator=g)
    jbu = JBU()
    plan = jbu.plan(img, (56, 56))
    for w in plan.stage_weights:
        assert torch.allclose(w.sum(0), torch.ones(w.shape[1:]), atol=1e-5)
    x = torch.randn(6, 56, 56, generator=g)
    Wm = torch.randn(3, 6, generator=g)
    b = torch.randn(3, generator=g)
    lhs = jbu.apply(plan, torch.einsum("oc,chw->ohw", Wm, x) + b[:, None, None])
    rhs = torch.einsum("oc,chw->ohw", Wm, jbu.apply(plan, x)) + b[:, None, None]
    assert torch.allclose(lhs, rhs, atol=1e-4)


def test_dinov2_grid_uses_four_stages():
    img = torch.rand(3, 224, 224, generator=torch.Generator().manual_seed(1))
    plan = JBU().plan(img, (16, 16))
    assert plan.stage_sizes == [(32, 32), (64, 64), (128, 128), (256, 256)]


def test_sample_points_matches_dense_upsampling():
    g = torch.Generator().manual_seed(2)
    img = torch.rand(3, 224, 224, generator=g)
    src = torch.randn(5, 56, 56, generator=g)
    for up in (JBU(), Bilinear()):
        plan = up.plan(img, (56, 56))
        dense = up.apply(plan, src)
        dense = torch.nn.functional.interpolate(dense[None], size=(240, 424), mode="bilinear", align_corners=False)[0]
        xy = np.array([[0, 0], [423, 239], [100, 37], [250, 180]])
        got = sample_points(up, plan, src, xy, (240, 424))
        want = dense[:, xy[:, 1], xy[:, 0]].T
        assert torch.allclose(got, want, atol=1e-4)
