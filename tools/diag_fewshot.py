"""Few-shot head quality: how good is a head trained on what a HiL session would have?

Per environment of a `dataset make` folder, draws `--subsets` random sets of `--images` training
images, keeps `--pairs` of each image's pair labels (a HiL session asks 2 per image), trains a head
from scratch with the HiL head config (or overrides) and scores HDR_0.1 / 0.25 / 0.5 on that
environment's validation pairs - all pairs and the unequal ones (obstacle vs ground: what the
map needs). Prints a table per environment and the mean.

    .venv/bin/python tools/diag_fewshot.py /work/data/ds6 --images 15
    .venv/bin/python tools/diag_fewshot.py /work/data/ds6 --images 15 --head '{"steps": 200}'
    .venv/bin/python tools/diag_fewshot.py /work/data/ds6 --images 15 --backbone embedded-geo
    .venv/bin/python tools/diag_fewshot.py /work/data/ds6 --images 15 --geometry-weights /tmp/geo.pt

With `--geometry-weights` (an embedded-geo weights file from tools/train_geometry.py) the features are
embedded-geo's with that file.

Reads the feature caches `train` writes (cache_train_<backbone signature>.npz) and builds what is
missing once: ~1 min for 858 validation images, ~4 min for 4000 training images here.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

ENVS = ("forest", "warehouse", "lot", "dark_lot")
DELTAS = (0.1, 0.25, 0.5)


def env_of(image_id: str) -> str:
    return "dark_lot" if image_id.startswith("dark_lot") else image_id.split("_")[0]


def load_cache(path: Path):
    z = np.load(path)
    lab = z["labels"]
    return z["features"], z["pairs"], lab[:, 6].astype(np.float32), lab[:, 0], [str(s) for s in z["image_ids"]]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dataset")
    ap.add_argument("--images", type=int, default=15, help="labelled images per subset")
    ap.add_argument("--pairs", type=int, default=2, help="pair labels kept per image")
    ap.add_argument("--subsets", type=int, default=6, help="random subsets per environment")
    ap.add_argument("--head", default="{}", help="HeadConfig overrides as JSON (default: HIL_HEAD_CONFIG)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--backbone", default="embedded", choices=("embedded", "embedded-geo"),
                    help="whose features (`train --backbone B` writes their training cache)")
    ap.add_argument("--geometry-weights", default=None,
                    help="embedded-geo with this geometry weights file (builds its own feature caches)")
    args = ap.parse_args()

    from chungus_bullet.errors import UserError
    from chungus_bullet.perception.backbone import get_backbone
    from chungus_bullet.perception.head import HIL_HEAD_CONFIG
    from chungus_bullet.perception.train import torch_threads, train_head
    from chungus_bullet.perception.metrics import hdr_table

    root = Path(args.dataset)
    if args.geometry_weights is not None:
        args.backbone = "embedded-geo"
    try:
        cfg = dataclasses.replace(HIL_HEAD_CONFIG, **json.loads(args.head))
    except (ValueError, TypeError) as exc:
        print(f"error: --head {args.head!r}: {exc}", file=sys.stderr)
        return 2
    if not root.is_dir():
        print(f"error: {root}: no such dataset folder", file=sys.stderr)
        return 2
    try:
        backbone = get_backbone(args.backbone, weights=args.geometry_weights)
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    from chungus_bullet.perception.commands import build_cache, cache_path
    tr_path, va_path = cache_path(root, "train", backbone), cache_path(root, "val", backbone)
    for split, path in (("val", va_path), ("train", tr_path)):
        if path.is_file():
            continue
        from chungus_bullet.perception.dataset import Dataset
        from chungus_bullet.perception.model import TraversabilityModel
        try:
            ds = Dataset.load(root)
        except UserError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        with torch_threads(1):
            build_cache(ds, split, TraversabilityModel(backbone, seed=0), path)
    basis = backbone.basis
    Xt, Pt, Tt, It, idt = load_cache(tr_path)
    Xv, Pv, Tv, Iv, idv = load_cache(va_path)
    et = np.array([env_of(s) for s in idt])
    ev = np.array([env_of(s) for s in idv])
    rng = np.random.default_rng(args.seed)
    rows = {}
    with torch_threads(1):
        for env in ENVS:
            imgs = np.unique(It[et[It] == env])
            vs = ev[Iv] == env
            if len(imgs) < args.images or not vs.any():
                continue
            res = []
            for s in range(args.subsets):
                lab = []
                for im in rng.choice(imgs, args.images, replace=False):
                    li = np.nonzero(It == im)[0]
                    lab += list(rng.choice(li, min(args.pairs, len(li)), replace=False))
                lab = np.array(lab)
                pix, inv = np.unique(Pt[lab].ravel(), return_inverse=True)
                inv = inv.reshape(-1, 2)
                head, _ = train_head(Xt[pix], inv[:, 0], inv[:, 1], Tt[lab], cfg, seed=s, basis=basis)
                with torch.no_grad():
                    p = head.forward_pixels(torch.from_numpy(Xv))[0].numpy()
                h = hdr_table(p[Pv[vs, 0]], p[Pv[vs, 1]], Tv[vs])
                res.append([h[d]["all"] for d in DELTAS] + [h[d]["unequal"] for d in DELTAS])
            rows[env] = np.mean(res, axis=0)
    print(f"backbone {args.backbone}: {args.images} images x {args.pairs} pairs, {args.subsets} subsets per environment, head {json.dumps(dataclasses.asdict(cfg))}")
    print(f"{'environment':12s} " + " ".join(f"all@{d:<5g}" for d in DELTAS) + " " + " ".join(f"uneq@{d:<5g}" for d in DELTAS))
    for env, r in list(rows.items()) + [("mean", np.mean(list(rows.values()), axis=0))]:
        print(f"{env:12s} " + " ".join(f"{v:9.3f}" for v in r))
    return 0


if __name__ == "__main__":
    sys.exit(main())
