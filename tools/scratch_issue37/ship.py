import sys
sys.path.insert(0, "/tmp/exp")
from fit import *
from chungus_bullet.perception.invariant import InvariantProjection, expand
p = InvariantProjection.load("/work/main/assets/embedded_inv/projection.npz")
print(np.round(p.view_share, 3))
def f(F, k):
    E = expand(F.astype(np.float64), p.row_index)
    return ((E - p.mean) / p.std) @ p.W[:, :k]
for k in [int(x) for x in sys.argv[1:]]:
    report(f"ship k={k}", lambda F, k=k: f(F, k))
