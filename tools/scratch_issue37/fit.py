import sys, pickle, time
import numpy as np, torch
sys.path.insert(0, "/work/main")
from chungus_bullet.perception import drift
torch.set_num_threads(1)
D = np.load("/tmp/exp/train.npz")
X, a, b, names = D["feats"], D["a"], D["b"], list(D["names"])
dist = D["dist"]
cells = pickle.load(open("/tmp/exp/fresh_cells.pkl", "rb"))

def report(tag, f):
    t0 = time.time()
    row = []
    for k, c in cells.items():
        c2 = drift.Cells(f(c.features).astype(np.float32), c.cls, c.dist, c.trav, c.frame)
        r = drift.evaluate_cells(c2)
        hb = r["head"]["bands"]
        row.append(f"{k[:4]} p{r['probe']['bands']['0-3']['accuracy']:.2f} r{r['probe_ratio_4_6']:.2f} c{r['confusion_4_6']:.2f}/{r['confusion_6_10']:.2f} h{hb['4-6']['hdr_0.25']:.2f}/{hb['6-10']['hdr_0.25']:.2f}")
    print(f"{tag:28s}", " | ".join(row), f"({time.time()-t0:.0f}s)", flush=True)

def sel(keep):
    idx = [names.index(n) for n in keep]
    return lambda F: F[:, idx]

if __name__ == "__main__":
    report("all47", lambda F: F)
    nogeo = [n for n in names if not n.startswith("geo")]
    report("no-hidden", sel(nogeo))
    report("no-hidden-no-row", sel([n for n in nogeo if n != "row"]))
