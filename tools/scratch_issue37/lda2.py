import sys
sys.path.insert(0, "/tmp/exp")
from fit import *
import scipy.linalg
rng = np.random.default_rng(0)
ri = names.index("row")
def expand(F, deg):
    r = F[:, ri:ri + 1]
    parts = [F] + [F * r ** p for p in range(1, deg + 1)]
    return np.concatenate(parts, 1).astype(np.float64)
def lda(cols, ks, deg, sub=400000, center_out=True):
    idx = [names.index(n) for n in cols]
    f = lambda F: expand(F, deg)[:, :] if False else expand(F, deg)
    ok = np.flatnonzero(np.isfinite(dist))
    tot = f(X[rng.choice(ok, 300000)])
    mu = tot.mean(0); sd = tot.std(0) + 1e-6
    keep = np.array([True] * tot.shape[1])
    # restrict to cols (applied on base and products)
    colmask = np.zeros(len(names), bool); colmask[idx] = True
    keep = np.tile(colmask, deg + 1)
    Z = ((tot - mu) / sd)[:, keep]
    St = np.cov(Z.T)
    s = rng.choice(len(a), sub, replace=False)
    Dd = ((f(X[a[s]]) - f(X[b[s]])) / sd)[:, keep]
    Sw = Dd.T @ Dd / len(s) / 2
    lam, V = scipy.linalg.eigh(Sw, St + 1e-3 * np.eye(keep.sum()))
    print("lambdas", np.round(lam[:32], 3), flush=True)
    for k in ks:
        W = V[:, :k]
        report(f"lda deg{deg} k={k} n={keep.sum()}", lambda F, W=W: (((f(F) - mu) / sd)[:, keep]) @ W)
deg = int(sys.argv[1])
lda(list(names), [8, 12, 16, 24], deg)
