import sys
sys.path.insert(0, "/tmp/exp")
from fit import *
import scipy.linalg
rng = np.random.default_rng(0)
def lda(cols, ks, sub=600000, weight=False):
    idx = [names.index(n) for n in cols]
    Xc = X[:, idx].astype(np.float64)
    ok = np.isfinite(dist)
    mu = Xc[ok].mean(0); sd = Xc[ok].std(0) + 1e-6
    Z = (Xc - mu) / sd
    St = np.cov(Z[ok][rng.choice(ok.sum(), 300000)].T)
    s = rng.choice(len(a), min(sub, len(a)), replace=False)
    Dd = Z[a[s]] - Z[b[s]]
    Sw = Dd.T @ Dd / len(s) / 2
    lam, V = scipy.linalg.eigh(Sw, St + 1e-3 * np.eye(len(idx)))
    print("lambdas", np.round(lam[:40], 3))
    for k in ks:
        W = V[:, :k] * np.sqrt(np.clip(1 - lam[:k], 0.05, 1))[None] if weight else V[:, :k]
        report(f"lda{'w' if weight else ''} k={k} n={len(idx)}", lambda F, W=W: ((F[:, idx] - mu) / sd) @ W)
nogeo = [n for n in names if not n.startswith("geo")]
mode = sys.argv[1]
if mode == "all":
    lda(names, [8, 16, 24])
elif mode == "nogeo":
    lda(nogeo, [8, 16])
elif mode == "allw":
    lda(names, [16, 32], weight=True)
