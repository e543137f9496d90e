"""From-scratch training of the traversability head (paper Sec. III-A; the head and its loss:
perception/head.py).

Training sees only the features at labelled pixels: `train_head(X, ia, ib, t)` with X (P, 384) the
unique labelled pixels and (ia, ib) each pair's row indices into X. Adam, seeded init and batch
order (torch.Generator), deterministic. When the features lie in a known subspace
(`basis` (384, d), orthogonal columns, as for the embedded backbone), the same loss is evaluated in
factored form - mathematically identical, ~4x fewer FLOPs:
    W1 x = (W1 B) phi,  |Wr h + br - x|^2 = h'Gh + 2h'(Wr'br) - 2h'(Wr'B)phi - 2 br'B phi + |br|^2 + |x|^2.
Small problems (HiL retrains) step in numpy with hand-written gradients, large ones (offline
training) in torch; both are checked against autograd (tests/perception/test_head.py).
"""
from __future__ import annotations

import contextlib
import time

import numpy as np
import torch

from ..seeding import SeedTree
from .head import HeadConfig, TrainStats, TraversabilityHead


def _rizz_grad(pa, pb, t, margin):
    """L_RIZZ and dL/dd (d = p_b - p_a) per pair (numpy)."""
    d = pb - pa
    ineq = t != 0
    n_i = int(ineq.sum())
    n_e = int(t.size) - n_i
    hinge = np.maximum(margin - t * d, 0.0)
    loss = 0.0
    gd = np.zeros_like(d)
    if n_i:
        hi = hinge[ineq]
        loss += float(hi @ hi) / n_i
        gd[ineq] = -2.0 * t[ineq] * hi / n_i
    if n_e:
        eq = ~ineq
        de = d[eq]
        loss += float(de @ de) / n_e
        gd[eq] = 2.0 * de / n_e
    return loss, gd


def _mm(a: np.ndarray, b: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """a @ b for float32 numpy arrays through torch's GEMM (zero-copy; MKL is 1.2-2x faster
    than numpy's OpenBLAS on the head's skinny single-threaded shapes)."""
    if out is None:
        return torch.mm(torch.from_numpy(a), torch.from_numpy(b)).numpy()
    torch.mm(torch.from_numpy(a), torch.from_numpy(b), out=torch.from_numpy(out))
    return out


class _Problem:
    """Loss and hand-written gradients of the head on a fixed set of pixels and pairs (numpy,
    float32: far less per-call overhead than autograd for the small HiL problems).

    Pixel weights for the reconstruction term are fixed per problem: gamma * (#times the pixel is
    an a-endpoint + #times a b-endpoint) / #pairs, so the loss is
    L_RIZZ(p[ia], p[ib], t) + sum_p c_p MSE_p, exactly head_loss. With a basis the same values are
    computed from the d coefficients (factored form). Parameters: dict of 2-D/1-D arrays
    W1 (H, D), b1 (H,), w2 (H,), b2 (), Wr (D, H), br (D,)."""

    def __init__(self, X, ia, ib, t, config: HeadConfig, basis=None):
        X = np.asarray(X, dtype=np.float32)
        ia = np.asarray(ia, dtype=np.int64)
        ib = np.asarray(ib, dtype=np.int64)
        self.cfg = config
        self.D = X.shape[1]
        n = ia.size
        used, inv = np.unique(np.concatenate([ia, ib]), return_inverse=True)
        self.ia, self.ib = inv[:n], inv[n:]
        self.P = used.size
        self.t = np.asarray(t, dtype=np.float32)
        Xu = X[used]
        self.c = (np.bincount(inv, minlength=self.P) * (config.gamma / n)).astype(np.float32)
        self.fact = basis is not None
        if self.fact:
            B = np.asarray(basis, dtype=np.float32)
            self.B = B
            s2 = float(B[:, 0] @ B[:, 0])
            self.phi = ((Xu @ B) / s2).astype(np.float32)
            self.xx = np.einsum("ij,ij->i", Xu.astype(np.float64), Xu.astype(np.float64))
            H, d = config.hidden, B.shape[1]
            self.c2 = ((2.0 / self.D) * self.c).astype(np.float32)
            self.phic = (self.phi.T @ self.c).astype(np.float32)
            self.csum = float(self.c.sum())
            self.small = self.P < SMALL_PROBLEM_PIXELS
            if self.small:                  # HiL-sized: numpy, one buffer (torch's per-call overhead dominates)
                # one buffer Z = [h | phi | 1 | q] (P, H + d + 2): the per-step products become four
                # GEMMs on views of it (bias, reconstruction and rank-1 terms folded in) instead of
                # ten skinny GEMMs and elementwise passes
                self.Z = np.zeros((self.P, H + d + 2), dtype=np.float32)
                self.Z[:, H:H + d] = self.phi
                self.Z[:, H + d] = 1.0
                self.inv_c2 = np.where(self.c2 > 0, 1.0 / np.maximum(self.c2, 1e-30), 0.0).astype(np.float32)
                self.gh = np.empty((self.P, H), dtype=np.float32)
                self.ch = np.empty((self.P, H), dtype=np.float32)
                self.Wcat = np.empty((self.D, H + d + 1), dtype=np.float32)
                self.Wcat[:, H:H + d] = -B
            else:
                # per-step products as a few torch GEMMs (MKL: fast on these skinny shapes, threaded
                # elementwise ops): Zpb = [phi | 1] carries the bias terms
                self.Zpb = torch.ones((self.P, d + 1), dtype=torch.float32)       # [phi | 1], contiguous
                self.Zpb[:, :d] = torch.from_numpy(self.phi)
                self.tB = torch.from_numpy(B)
                self.tphi = torch.from_numpy(self.phi)
                self.tc = torch.from_numpy(self.c)[:, None]
                self.tc2 = torch.from_numpy(self.c2)[:, None]
                self.tphic = torch.from_numpy(self.phic)
        else:
            self.X = Xu

    def _rizz_and_gz(self, p: np.ndarray):
        """L_RIZZ and its gradient w.r.t. the head's pre-sigmoid output z per pixel (float32)."""
        l_rizz, gd = _rizz_grad(p[self.ia], p[self.ib], self.t, self.cfg.margin)
        gp = np.bincount(self.ib, weights=gd, minlength=self.P) - np.bincount(self.ia, weights=gd, minlength=self.P)
        return l_rizz, (gp * p * (1.0 - p)).astype(np.float32)

    def _factored_rec(self, h, G, M, v, br) -> float:
        """The weighted reconstruction loss in factored form, in float64 (|x|^2 and the cross terms
        nearly cancel): |Wr h + br - B phi|^2 = h'Gh - 2h'M phi + 2h'v - 2br'B phi + |br|^2 + |x|^2."""
        h64, phi64, G64, M64 = (np.asarray(a, dtype=np.float64) for a in (h, self.phi, G, M))
        v64, br64 = np.asarray(v, dtype=np.float64), np.asarray(br, dtype=np.float64)
        sq = (np.einsum("ij,ij->i", h64 @ G64 - 2.0 * (phi64 @ M64.T), h64) + 2.0 * (h64 @ v64)
              - 2.0 * (phi64 @ (self.B.T.astype(np.float64) @ br64)) + float(br64 @ br64) + self.xx)
        return float(self.c @ np.maximum(sq, 0.0)) / self.D

    def loss_and_grads(self, prm: dict, need_loss: bool = True):
        """(loss, grads). need_loss False: the factored form skips the reconstruction loss (loss
        nan; only the first and last step's loss are reported) - the gradients are the same, bit
        for bit (the loss is computed apart from them)."""
        if self.fact:
            return self._factored_np(prm, need_loss) if self.small else self._factored(prm, need_loss)
        D, c = self.D, self.c
        W1, b1, w2, b2, Wr, br = (prm[k] for k in ("W1", "b1", "w2", "b2", "Wr", "br"))
        hpre = self.X @ W1.T
        hpre += b1
        h = np.maximum(hpre, 0.0)
        z = h @ w2 + b2
        with np.errstate(over="ignore"):      # a line search's far trial: exp -> inf, p -> 0 exactly
            p = 1.0 / (1.0 + np.exp(-z))
        l_rizz, gz = self._rizz_and_gz(p)
        e = h @ Wr.T + br - self.X
        rec = float(c @ np.einsum("ij,ij->i", e, e)) / D
        dr = e * ((2.0 / D) * c)[:, None]
        gh = np.outer(gz, w2) + dr @ Wr
        gWr = dr.T @ h
        gbr = dr.sum(0)
        gpre = gh
        np.multiply(gpre, hpre > 0, out=gpre)
        grads = {"W1": gpre.T @ self.X, "b1": gpre.sum(0), "w2": gz @ h, "b2": np.float32(gz.sum()),
                 "Wr": gWr, "br": gbr}
        return l_rizz + rec, grads

    def _factored(self, prm: dict, need_loss: bool):
        """The loss in factored form (x = B phi), with Zpb = [phi | 1], c2 = 2 c / D:
            hpre      = phi (W1 B)' + b1
            dL/dh     = c2 * (h G + Zpb [-(Wr'B)' ; (Wr'br)']) + gz w2'   (G = Wr'Wr; = c2 (hG - hM + v) + gz w2')
            S = h'(c h),  [phi'(c h) ; sum(c h)] = Zpb'(c h)
            gW1, gb1  = (dL/dhpre)' Zpb"""
        D = self.D
        B, phi, Zpb = self.tB, self.tphi, self.Zpb
        d = B.shape[1]
        W1, b1, w2, Wr, br = (torch.from_numpy(np.ascontiguousarray(prm[k])) for k in ("W1", "b1", "w2", "Wr", "br"))
        b2 = float(np.asarray(prm["b2"]).reshape(-1)[0])
        h = torch.addmm(b1, phi, (W1 @ B).T).clamp_min_(0.0)
        z = torch.mv(h, w2).numpy() + b2
        with np.errstate(over="ignore"):      # a line search's far trial: exp -> inf, p -> 0 exactly
            p = 1.0 / (1.0 + np.exp(-z))
        l_rizz, gz = self._rizz_and_gz(p)
        tgz = torch.from_numpy(gz)
        G = Wr.T @ Wr
        M = Wr.T @ B                                                     # (H, d)
        v = Wr.T @ br
        if self.csum > 0:
            K2 = torch.cat([-M.T, v[None]])
            gh = torch.addmm(Zpb @ K2, h, G).mul_(self.tc2).addr_(tgz, w2)
        else:                                                            # gamma = 0: no reconstruction term
            gh = torch.outer(tgz, w2)
        rec = self._factored_rec(h.numpy(), G.numpy(), M.numpy(), v.numpy(), br.numpy()) if need_loss else float("nan")
        ch = h * self.tc
        S = h.T @ ch
        U = Zpb.T @ ch                                                   # [phi'ch ; sc]
        phich, sc = U[:d], U[d]
        gWr = (2.0 / D) * (Wr @ S + torch.outer(br, sc) - B @ phich)
        gbr = (2.0 / D) * (Wr @ sc - B @ self.tphic + br * self.csum)
        gpre = torch.ops.aten.threshold_backward(gh, h, 0.0)             # dL/dhpre: gh where h > 0
        R = gpre.T @ Zpb                                                 # [gpre' phi | gpre' 1]
        grads = {"W1": (R[:, :d] @ B.T).numpy(), "b1": R[:, d].contiguous().numpy(), "w2": torch.mv(h.T, tgz).numpy(),
                 "b2": np.float32(gz.sum()), "Wr": gWr.numpy(), "br": gbr.numpy()}
        return l_rizz + rec, grads

    def _factored_np(self, prm: dict, need_loss: bool):
        """The loss in factored form (x = B phi). With Z = [h | phi | 1 | q], q = gz / c2,
        c2 = 2 c / D:
            hpre      = Z[:, H:H+d+1] @ [(W1 B)' ; b1']
            dL/dh     = c2 * (Z @ [G ; -(Wr'B)' ; (Wr'br)' ; w2'])    (G = Wr'Wr; = c2 (hG - hM + v) + gz w2')
            Z'(c h)   = [S ; phi'(c h) ; sum(c h) ; .]                 (S = h'(c h))
            gW1, gb1  = (dL/dhpre)' @ Z[:, H:H+d+1]"""
        D, H = self.D, self.cfg.hidden
        B, Z = self.B, self.Z
        d = B.shape[1]
        W1, b1, w2, b2, Wr, br = (prm[k] for k in ("W1", "b1", "w2", "b2", "Wr", "br"))
        Zh, Zpb = Z[:, :H], Z[:, H:H + d + 1]
        A = np.empty((d + 1, H), dtype=np.float32)
        _mm(B.T, W1.T, out=A[:d])                                        # (W1 B)
        A[d] = b1
        np.maximum(_mm(Zpb, A), 0.0, out=Zh)                                 # h
        h = Zh
        z = h @ w2 + b2
        with np.errstate(over="ignore"):      # a line search's far trial: exp -> inf, p -> 0 exactly
            p = 1.0 / (1.0 + np.exp(-z))
        l_rizz, gz = self._rizz_and_gz(p)
        Z[:, H + d + 1] = gz * self.inv_c2
        G = _mm(Wr.T, Wr)
        M = _mm(Wr.T, B)                                                   # (H, d)
        v = Wr.T @ br
        K = np.empty((H + d + 2, H), dtype=np.float32)
        K[:H] = G
        K[H:H + d] = -M.T
        K[H + d] = v
        K[H + d + 1] = w2
        gh = self.gh
        if self.csum > 0:
            _mm(Z, K, out=gh)
            gh *= self.c2[:, None]
        else:                                                            # gamma = 0: no reconstruction term
            np.outer(gz, w2, out=gh)
        rec = self._factored_rec(h, G, M, v, br) if need_loss else float("nan")
        ch = self.ch
        np.multiply(h, self.c2[:, None], out=ch)                         # (2/D) c h
        T = _mm(Z[:, :H + d + 1].T, ch)                                   # (2/D) [S ; phi'ch ; sc]
        sc = T[H + d]
        Wcat = self.Wcat                                                  # [Wr | -B | br]
        Wcat[:, :H] = Wr
        Wcat[:, H + d] = br
        gWr = _mm(Wcat, T)                                                # (2/D) (Wr S - B phi'ch + br sc')
        gbr = Wr @ sc + (2.0 / D) * (br * self.csum - B @ self.phic)
        np.multiply(gh, h > 0, out=gh)                                   # dL/dhpre
        R = _mm(gh.T, Zpb)                                                 # [gpre' phi | gpre' 1]
        grads = {"W1": _mm(R[:, :d], B.T), "b1": R[:, d].copy(), "w2": gz @ h, "b2": np.float32(gz.sum()),
                 "Wr": gWr, "br": gbr}
        return l_rizz + rec, grads


def _params_from_head(head: TraversabilityHead) -> dict:
    return {"W1": head.W1().detach().numpy().astype(np.float32).copy(),
            "b1": head.fc1.bias.detach().numpy().astype(np.float32).copy(),
            "w2": head.W2().detach().numpy()[0].astype(np.float32).copy(),
            "b2": np.float32(head.fc2.bias.detach().numpy()[0]),
            "Wr": head.Wr().detach().numpy().astype(np.float32).copy(),
            "br": head.recon.bias.detach().numpy().astype(np.float32).copy()}


def _params_to_head(prm: dict, head: TraversabilityHead) -> None:
    with torch.no_grad():
        head.fc1.weight.copy_(torch.from_numpy(prm["W1"]).view_as(head.fc1.weight))
        head.fc1.bias.copy_(torch.from_numpy(prm["b1"]))
        head.fc2.weight.copy_(torch.from_numpy(prm["w2"]).view_as(head.fc2.weight))
        head.fc2.bias.fill_(float(np.asarray(prm["b2"]).reshape(-1)[0]))
        head.recon.weight.copy_(torch.from_numpy(prm["Wr"]).view_as(head.recon.weight))
        head.recon.bias.copy_(torch.from_numpy(prm["br"]))


_BLAS = None        # threadpoolctl's controller, made at first use (its library scan takes ms; a limit, us)


def _blas_threads(n: int):
    """Temporarily run the BLAS libraries loaded in the process (numpy's bundled OpenBLAS among
    them) on `n` threads (a context manager; no-op where threadpoolctl finds none).

    Small problems (the HiL retrain) run much faster single-threaded, and on an oversubscribed
    machine OpenBLAS worker threads spin-wait: measured 14.6 s vs 0.16 s for the same retrain."""
    global _BLAS
    if _BLAS is None:
        from threadpoolctl import ThreadpoolController

        _BLAS = ThreadpoolController()
    return _BLAS.limit(limits=int(n), user_api="blas")


@contextlib.contextmanager
def torch_threads(n: int):
    """Temporarily run torch's intra-op work on `n` threads (restored afterwards). Small per-call
    work (a HiL retrain, one image's features) is far faster single-threaded on a busy machine:
    OpenMP worker threads spin-wait (10-30x slower measured on 2 shared cores)."""
    before = torch.get_num_threads()
    if n != before:
        torch.set_num_threads(int(n))
    try:
        yield
    finally:
        if torch.get_num_threads() != before:
            torch.set_num_threads(before)


SMALL_PROBLEM_PIXELS = 4096     # below this the head trains with one BLAS thread


def factorable(X: torch.Tensor, basis: torch.Tensor | None, tol: float = 1e-4) -> bool:
    """True when every row of X lies in the span of the basis' orthogonal columns."""
    if basis is None or X.shape[0] == 0:
        return False
    B = basis.float()
    s2 = float((B[:, 0] ** 2).sum())
    res = X - (X @ B) @ B.T / s2
    return float(res.abs().max()) <= tol * max(1.0, float(X.abs().max()))


def train_head(X, ia, ib, t, config: HeadConfig = HeadConfig(), seed: int = 0,
               basis=None) -> tuple[TraversabilityHead, TrainStats]:
    """Train a fresh head from scratch on pixel features X (P, 384) and pairs (ia, ib, t).

    Full-batch Adam on the exact loss (hand-written gradients, checked against autograd in the
    tests); more than `batch_pairs` pairs: seeded mini-batches of pairs. Same inputs + seed ->
    bit-identical weights."""
    t0 = time.perf_counter()
    X = X.detach().numpy() if torch.is_tensor(X) else X
    X = np.asarray(X, dtype=np.float32)
    ia = np.asarray(ia.numpy() if torch.is_tensor(ia) else ia, dtype=np.int64).reshape(-1)
    ib = np.asarray(ib.numpy() if torch.is_tensor(ib) else ib, dtype=np.int64).reshape(-1)
    t = np.asarray(t.numpy() if torch.is_tensor(t) else t, dtype=np.float32).reshape(-1)
    rngs = SeedTree(int(seed))
    head = TraversabilityHead(config).init_seeded(torch.Generator().manual_seed(rngs.int_seed("head/init")))
    for prm in head.parameters():
        prm.requires_grad_(False)
    head.eval()
    n = int(ia.size)
    if n == 0 or config.steps == 0:
        return head, TrainStats(0, n, int(X.shape[0]), float("nan"), float("nan"), time.perf_counter() - t0)
    if basis is not None:
        B = basis.numpy() if torch.is_tensor(basis) else np.asarray(basis)
        basis = B.astype(np.float32) if factorable(torch.from_numpy(X), torch.from_numpy(B.astype(np.float32))) else None
    params, adam = _FlatAdam.from_params(_params_from_head(head), config)
    full = n <= config.batch_pairs
    problem = _Problem(X, ia, ib, t, config, basis) if full else None
    rng = rngs.generator("head/batches")
    threads = 1 if X.shape[0] < SMALL_PROBLEM_PIXELS else max(1, torch.get_num_threads())
    with torch_threads(threads), _blas_threads(threads):
        first, last = _run_steps(problem, full, X, ia, ib, t, config, basis, rng, params, adam)
    _params_to_head(params, head)
    return head, TrainStats(config.steps, n, int(X.shape[0]), float(first), float(last), time.perf_counter() - t0)


class _FlatAdam:
    """Adam (torch.optim.Adam's update, amsgrad off) on one flat float32 buffer that all
    parameters are views of: a handful of vector operations per step instead of per-tensor
    torch calls - the optimizer was half the time of a small HiL retrain."""

    def __init__(self, theta: np.ndarray, views: dict, config: HeadConfig, betas=(0.9, 0.999), eps=1e-8):
        self.theta, self.views = theta, views
        self.lr, self.wd = float(config.lr), float(config.weight_decay)
        self.b1, self.b2, self.eps = betas[0], betas[1], eps
        self.m = np.zeros_like(theta)
        self.v = np.zeros_like(theta)
        self.g = np.zeros_like(theta)
        self.tmp = np.zeros_like(theta)
        self.step_count = 0
        self._fused = _fused_adam_available()
        if self._fused:                 # torch tensors sharing the numpy buffers (zero-copy)
            self._t = [torch.from_numpy(a) for a in (self.theta, self.g, self.m, self.v)]
            self._t_step = torch.zeros((), dtype=torch.float32)
        self.slices = {}
        o = 0
        for k, a in views.items():
            self.slices[k] = slice(o, o + a.size)
            o += a.size

    @classmethod
    def from_params(cls, params: dict, config: HeadConfig):
        n = sum(int(np.asarray(v).size) for v in params.values())
        theta = np.empty(n, dtype=np.float32)
        views, o = {}, 0
        for k, v in params.items():
            v = np.asarray(v, dtype=np.float32)
            view = theta[o:o + v.size].reshape(v.shape)
            view[...] = v
            views[k] = view
            o += v.size
        opt = cls(theta, views, config)
        return views, opt

    def step(self, grads: dict) -> None:
        g = self.g
        for k, sl in self.slices.items():
            g[sl] = np.ravel(grads[k])
        self.step_count += 1
        if self._fused:
            self._fused_step()
            return
        if self.wd:
            g += self.wd * self.theta
        b1, b2 = self.b1, self.b2
        m, v, tmp = self.m, self.v, self.tmp
        np.subtract(g, m, out=tmp)                     # m.lerp_(g, 1 - b1)
        tmp *= (1.0 - b1)
        m += tmp
        v *= b2                                        # v = b2 v + (1 - b2) g^2
        np.multiply(g, g, out=tmp)
        tmp *= (1.0 - b2)
        v += tmp
        bc1 = 1.0 - b1 ** self.step_count
        bc2_sqrt = float(np.sqrt(1.0 - b2 ** self.step_count))
        np.sqrt(v, out=tmp)                            # denom = sqrt(v) / sqrt(bc2) + eps
        tmp *= (1.0 / bc2_sqrt)
        tmp += self.eps
        np.divide(m, tmp, out=tmp)
        tmp *= (-self.lr / bc1)
        self.theta += tmp

    def _fused_step(self) -> None:
        """torch's fused CPU Adam kernel: one pass over the buffers instead of ~10 numpy passes
        (~0.08 vs ~0.3 ms per step on the 99k parameters of a HiL retrain)."""
        p, g, m, v = self._t
        self._t_step.fill_(float(self.step_count))
        torch._fused_adam_([p], [g], [m], [v], [], [self._t_step], lr=self.lr, beta1=self.b1, beta2=self.b2,
                           weight_decay=self.wd, eps=self.eps, amsgrad=False, maximize=False)


_FUSED_ADAM: bool | None = None


def _fused_adam_available() -> bool:
    """torch >= 2.4 has a fused Adam kernel for CPU tensors; older ones (the pin allows 2.2) fall
    back to the numpy update. Checked once, on a tiny problem, against the numpy update."""
    global _FUSED_ADAM
    if _FUSED_ADAM is None:
        ok = hasattr(torch, "_fused_adam_")
        if ok:
            try:
                p, g = torch.ones(4), torch.tensor([1.0, -2.0, 0.5, 0.0])
                m, v, st = torch.zeros(4), torch.zeros(4), torch.ones(())
                torch._fused_adam_([p], [g], [m], [v], [], [st], lr=0.1, beta1=0.9, beta2=0.999,
                                   weight_decay=0.0, eps=1e-8, amsgrad=False, maximize=False)
                ok = bool(torch.allclose(p, torch.tensor([0.9, 1.1, 0.9, 1.0]), atol=1e-5))
            except (RuntimeError, TypeError, NotImplementedError):
                ok = False
        _FUSED_ADAM = ok
    return _FUSED_ADAM


def _run_steps(problem, full, X, ia, ib, t, config, basis, rng, params, adam):
    n = int(ia.size)
    perm, pos = None, 0
    first = last = float("nan")
    for step in range(config.steps):
        if not full:
            if perm is None or pos + config.batch_pairs > n:
                perm, pos = rng.permutation(n), 0
            sel = perm[pos:pos + config.batch_pairs]
            pos += config.batch_pairs
            problem = _Problem(X, ia[sel], ib[sel], t[sel], config, basis)
        loss, grads = problem.loss_and_grads(params, need_loss=step in (0, config.steps - 1))
        adam.step(grads)
        if step == 0:
            first = loss
        last = loss
    return first, last
