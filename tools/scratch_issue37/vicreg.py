import sys
sys.path.insert(0, "/tmp/exp")
from fit import *
from torch import nn
def train(cols, out=32, hidden=128, steps=3000, lam=25.0, mu_=25.0, nu=1.0, seed=0, bs=4096, lr=2e-3):
    idx = [names.index(n) for n in cols]
    Xc = X[:, idx]
    ok = np.isfinite(dist)
    m = Xc[ok].mean(0); s = Xc[ok].std(0) + 1e-6
    Z = torch.from_numpy(((Xc - m) / s).astype(np.float32))
    torch.manual_seed(seed)
    net = nn.Sequential(nn.Linear(len(idx), hidden), nn.GELU(), nn.Linear(hidden, hidden), nn.GELU(), nn.Linear(hidden, out))
    opt = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=1e-4)
    g = np.random.default_rng(seed)
    A_, B_ = torch.from_numpy(a), torch.from_numpy(b)
    for it in range(steps):
        j = torch.from_numpy(g.integers(0, len(a), bs))
        za, zb = net(Z[A_[j]]), net(Z[B_[j]])
        inv = ((za - zb) ** 2).mean()
        def vc(z):
            z = z - z.mean(0)
            std = torch.sqrt(z.var(0) + 1e-4)
            v = torch.relu(1 - std).mean()
            c = (z.T @ z) / (len(z) - 1)
            off = c - torch.diag(torch.diag(c))
            return v, (off ** 2).sum() / z.shape[1]
        va, ca = vc(za); vb, cb = vc(zb)
        loss = lam * inv + mu_ * (va + vb) / 2 + nu * (ca + cb) / 2
        opt.zero_grad(); loss.backward(); opt.step()
        if it % 250 == 0 or it == steps - 1:
            print(it, f"inv {inv.item():.3f} var {va.item():.3f} cov {ca.item():.3f}", flush=True)
    net.eval()
    def f(F):
        with torch.no_grad():
            return net(torch.from_numpy(((F[:, idx] - m) / s).astype(np.float32))).numpy()
    return f
nogeo = [n for n in names if not n.startswith("geo")]
mode = sys.argv[1]
if mode == "base":
    report("all47", lambda F: F)
    report("no-hidden", sel(nogeo))
    report("no-hidden-no-row", sel([n for n in nogeo if n != "row"]))
elif mode == "v47":
    report("vicreg47", train(names))
elif mode == "v31":
    report("vicreg31", train(nogeo))
