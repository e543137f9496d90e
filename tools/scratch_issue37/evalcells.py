import sys, pickle
import numpy as np, torch
sys.path.insert(0, "/work/main")
from chungus_bullet.perception.backbone import get_backbone, Backbone, CoarseFeatures
from chungus_bullet.perception import feature_eval as fe
from chungus_bullet.sim.generate import generate_world

class Raw(Backbone):
    name = "raw"
    def __init__(self):
        self.bb = get_backbone("embedded-geo")
    def __call__(self, rgb):
        ch = self.bb.channels(self.bb.prepare(rgb))
        return CoarseFeatures(torch.from_numpy(ch), np.zeros(384, np.float32), None)

bb = Raw()
by_kind = {}
for k in fe.KINDS:
    for s in fe.FRESH_SEEDS:
        parts, _ = fe.collect_cells(generate_world(k, s), bb, 40, frame0=len(by_kind.get(k, [])))
        by_kind.setdefault(k, []).extend(parts)
        print(k, s, flush=True)
pickle.dump({k: fe.drift.Cells.concat(v) for k, v in by_kind.items()}, open("/tmp/exp/fresh_cells.pkl", "wb"))
