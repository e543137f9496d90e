"""WVN's head, loss, confidence and online trainer (docs/ARCHITECTURE.md, "WVN"; WVN fact sheet
sec. 5-7).

    learner = OnlineLearner(WvnConfig(), dim=384, seed=s)
    learner.train_until(t, graph.valid_nodes())       # 10 steps per simulated second, once > 5 nodes
    learner.sync(t)                                   # inference weights, every sync_s
    trav, conf = learner.predict(dense)               # (D, h, w) -> (h, w), (h, w)

Head: D -> 256 -> ReLU -> 32 -> ReLU -> 1 + D; sigmoid(output 0) is the traversability, outputs
1..D reconstruct the feature. Per segment r = mean squared reconstruction error. Loss =
0.03 L_trav + 0.5 L_reco, L_trav anomaly-balanced: [sum over labelled (t - y)^2 + sum over
unlabelled (1 - c) t^2] / N, L_reco the mean r over labelled segments. Confidence (`latest
measurement`): mu, sigma of r over the batch's labelled segments; c = 1 below mu + (k-1) sigma, 0
above mu + (k+1) sigma, linear between.
"""
from __future__ import annotations

import copy

import numpy as np
import torch
import torch.nn as nn

from .config import WvnConfig


class WvnHead(nn.Module):
    def __init__(self, dim: int, hidden=(256, 32)):
        super().__init__()
        h1, h2 = hidden
        self.net = nn.Sequential(nn.Linear(dim, h1), nn.ReLU(), nn.Linear(h1, h2), nn.ReLU(), nn.Linear(h2, 1 + dim))
        self.dim = dim

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(N, D) -> traversability (N,), reconstruction error (N,)."""
        out = self.net(x)
        return torch.sigmoid(out[:, 0]), ((out[:, 1:] - x) ** 2).mean(1)


class Confidence:
    """WVN's `latest_measurement` confidence: statistics of the last batch's labelled errors."""

    def __init__(self, k: float = 1.0):
        self.k = float(k)
        self.mu, self.sigma = 0.0, 1.0

    def update(self, r_labelled: torch.Tensor) -> None:
        if r_labelled.numel() >= 2:
            self.mu = float(r_labelled.mean())
            self.sigma = float(r_labelled.std())
        elif r_labelled.numel() == 1:
            self.mu = float(r_labelled[0])

    def __call__(self, r: torch.Tensor) -> torch.Tensor:
        lo = max(self.mu + (self.k - 1.0) * self.sigma, 0.0)
        hi = self.mu + (self.k + 1.0) * self.sigma
        if hi <= lo:
            return (r <= lo).float()
        return 1.0 - (r.clamp(lo, hi) - lo) / (hi - lo)


def wvn_loss(trav: torch.Tensor, r: torch.Tensor, y: torch.Tensor, labelled: torch.Tensor, conf: torch.Tensor,
             w_trav: float, w_reco: float) -> tuple[torch.Tensor, dict]:
    n = trav.shape[0]
    lab = labelled
    l_trav = (((trav[lab] - y[lab]) ** 2).sum() + ((1.0 - conf[~lab]) * trav[~lab] ** 2).sum()) / max(n, 1)
    l_reco = r[lab].mean() if lab.any() else r.sum() * 0.0
    loss = w_trav * l_trav + w_reco * l_reco
    return loss, {"trav": float(l_trav.detach()), "reco": float(l_reco.detach()), "total": float(loss.detach())}


class OnlineLearner:
    def __init__(self, config: WvnConfig, dim: int, seed: int):
        self.config = config
        torch_gen = torch.Generator().manual_seed(int(seed))
        self.head = WvnHead(dim, config.hidden)
        with torch.no_grad():                     # seeded init (not torch's global stream)
            for m in self.head.modules():
                if isinstance(m, nn.Linear):
                    bound = 1.0 / m.in_features ** 0.5
                    m.weight.uniform_(-bound, bound, generator=torch_gen)
                    m.bias.uniform_(-bound, bound, generator=torch_gen)
        self.opt = torch.optim.Adam(self.head.parameters(), lr=config.lr)
        self.conf = Confidence(config.confidence_k)
        self.rng = np.random.default_rng(np.random.SeedSequence([int(seed), 17]))
        self.steps = 0
        self.last_loss: dict | None = None
        self._t_steps = None                     # simulated time the step clock counts from
        self._due = 0
        self.infer = copy.deepcopy(self.head).eval()
        self.infer_conf = (self.conf.mu, self.conf.sigma)
        self._synced_at = -1e9

    # ------------------------------------------------------------------ training
    def step(self, nodes) -> dict:
        c = self.config
        pick = self.rng.choice(len(nodes), size=min(c.batch_nodes, len(nodes)), replace=False)
        x = torch.cat([nodes[i].feats for i in pick])
        y = torch.from_numpy(np.concatenate([nodes[i].labels for i in pick]))
        lab = y > 0
        self.head.train()
        trav, r = self.head(x)
        self.conf.update(r[lab].detach())
        conf = self.conf(r.detach())
        loss, parts = wvn_loss(trav, r, y, lab, conf, c.w_trav, c.w_reco)
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()
        self.steps += 1
        self.last_loss = parts
        return parts

    def train_until(self, t: float, nodes) -> int:
        """Gradient steps at train_rate per simulated second up to time t, from the first time
        more than min_nodes nodes have labels. Returns the number of steps taken."""
        if len(nodes) <= self.config.min_nodes:
            self._t_steps = None
            return 0
        if self._t_steps is None:
            self._t_steps, self._due = float(t), 0
        target = int((float(t) - self._t_steps) * self.config.train_rate + 1e-6) + 1
        n = 0
        while self._due < target:
            self.step(nodes)
            self._due += 1
            n += 1
        return n

    def new_clock(self) -> None:
        """The task's clock starts again (after the demonstration)."""
        self._t_steps = None
        self._synced_at = -1e9

    # ------------------------------------------------------------------ inference
    def sync(self, t: float, force: bool = False) -> None:
        """Inference takes the trained weights and confidence every sync_s of simulated time
        (WVN: a checkpoint from the learning process every 1 s)."""
        if force or float(t) - self._synced_at >= self.config.sync_s - 1e-9:
            self.infer.load_state_dict(self.head.state_dict())
            self.infer_conf = (self.conf.mu, self.conf.sigma)
            self._synced_at = float(t)

    @torch.no_grad()
    def predict(self, dense: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
        """Per pixel of a (D, h, w) feature map: traversability and confidence, (h, w) each."""
        D, h, w = dense.shape
        trav, r = self.infer(dense.reshape(D, -1).T)
        conf = Confidence(self.config.confidence_k)
        conf.mu, conf.sigma = self.infer_conf
        return trav.reshape(h, w).numpy(), conf(r).reshape(h, w).numpy()

    # ------------------------------------------------------------------ carry-over
    def state(self) -> dict:
        return {"head": copy.deepcopy(self.head.state_dict()), "opt": copy.deepcopy(self.opt.state_dict()),
                "conf": (self.conf.mu, self.conf.sigma), "steps": self.steps}

    def load_state(self, st: dict) -> None:
        self.head.load_state_dict(st["head"])
        self.opt.load_state_dict(st["opt"])
        self.conf.mu, self.conf.sigma = st["conf"]
        self.steps = int(st["steps"])
        self.sync(0.0, force=True)
