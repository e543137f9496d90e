"""WVN's online trainer: it lowers its loss on a synthetic stream, its confidence maps the
reconstruction error as WVN's does, and the step clock runs on simulated time."""
from __future__ import annotations

import numpy as np
import torch

from chungus_bullet.wvn.config import WvnConfig
from chungus_bullet.wvn.graph import MissionNode
from chungus_bullet.wvn.learner import Confidence, OnlineLearner


def synthetic_nodes(n=40, dim=16, seed=0):
    """Two kinds of ground: features near centre A (labelled 0.9 where driven) and near centre B
    (never driven over: unlabelled)."""
    g = torch.Generator().manual_seed(seed)
    a, b = torch.randn(dim, generator=g), torch.randn(dim, generator=g) * 2
    nodes = []
    for i in range(n):
        feats = torch.cat([a + 0.1 * torch.randn(6, dim, generator=g), b + 0.1 * torch.randn(6, dim, generator=g)])
        labels = np.r_[np.full(3, 0.9), np.zeros(9)].astype(np.float32)
        nodes.append(MissionNode(float(i), np.zeros(3), 0.0, np.eye(4), np.eye(3), np.zeros((4, 4), np.int64),
                                 feats, labels=labels))
    return nodes, a, b


def test_the_online_trainer_lowers_its_loss_and_learns_the_driven_ground():
    nodes, a, b = synthetic_nodes()
    lr = OnlineLearner(WvnConfig(), dim=16, seed=3)
    first = [lr.step(nodes)["total"] for _ in range(10)]
    for _ in range(400):
        lr.step(nodes)
    last = [lr.step(nodes)["total"] for _ in range(10)]
    assert np.mean(last) < 0.3 * np.mean(first)
    lr.sync(0.0, force=True)
    dense = torch.stack([a, b], 1)[:, :, None]             # (D, 2, 1): a driven pixel, an undriven one
    trav, conf = lr.predict(dense)
    assert trav[0, 0] > 0.7 and trav[1, 0] < trav[0, 0] - 0.3   # the undriven kind is pushed down
    assert conf[0, 0] > conf[1, 0]


def test_confidence_is_one_below_mu_and_zero_two_sigma_above():
    c = Confidence(1.0)
    c.mu, c.sigma = 0.1, 0.05
    r = torch.tensor([0.0, 0.1, 0.15, 0.2, 0.3])
    assert torch.allclose(c(r), torch.tensor([1.0, 1.0, 0.5, 0.0, 0.0]))


def test_training_runs_ten_steps_per_simulated_second_from_the_sixth_node():
    nodes, *_ = synthetic_nodes(8)
    lr = OnlineLearner(WvnConfig(), dim=16, seed=0)
    assert lr.train_until(1.0, nodes[:5]) == 0             # 5 labelled nodes: not yet
    assert lr.train_until(2.0, nodes[:6]) == 1             # the first step at once
    assert lr.train_until(3.0, nodes) == 10                # then 10 per simulated second
    assert lr.steps == 11


def test_the_same_seed_trains_the_same_head():
    nodes, *_ = synthetic_nodes()
    heads = []
    for _ in range(2):
        lr = OnlineLearner(WvnConfig(), dim=16, seed=5)
        for _ in range(20):
            lr.step(nodes)
        heads.append(torch.cat([p.flatten() for p in lr.head.parameters()]))
    assert torch.equal(*heads)
