#!/usr/bin/env python
"""Why L2 novelty is weak where it is: the class token's norm per environment, and Table II's
metrics with the tokens as the backbone gives them beside the same tokens scaled to unit norm
(L2 on unit vectors ranks as cosine does).

    .venv/bin/python tools/diag_novelty_norm.py DATASET [--alpha 2]

DATASET is a `dataset make` folder whose class tokens are cached (`eval novelty` or
`campaign novelty` writes tokens_<token signature>.npz into it); nothing is recomputed.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset")
    ap.add_argument("--alpha", type=float, default=2.0)
    args = ap.parse_args(argv)
    from chungus_bullet.perception.commands import evaluate_novelty
    from chungus_bullet.perception.dataset import Dataset

    root = Path(args.dataset)
    caches = sorted(root.glob("tokens_*.npz"))
    if not caches:
        print(f"error: {root}: no cached class tokens (run `chungus-bullet eval novelty --dataset {root}` first)")
        return 2
    ds = Dataset.load(root)
    with np.load(caches[0], allow_pickle=False) as z:
        raw = dict(zip([str(n) for n in z["names"]], z["tokens"]))
    norm = {k: float(np.linalg.norm(v)) for k, v in raw.items()}
    unit = {k: v / max(norm[k], 1e-12) for k, v in raw.items()}
    print(f"{root.name}: {len(ds.frames)} images, tokens {caches[0].name}, alpha {args.alpha:g}\n")
    print("| environment | token norm p10 | p50 | p90 |")
    print("|---|---|---|---|")
    for env in ds.environments:
        n = np.array([norm[f.name] for f in ds.frames if f.env == env])
        print(f"| {env} | {np.percentile(n, 10):.1f} | {np.percentile(n, 50):.1f} | {np.percentile(n, 90):.1f} |")
    print("\n| tokens | distance | " + " | ".join(ds.environments) + " | mean |")
    print("|---|---|" + "---|" * (len(ds.environments) + 1))
    already_unit = bool(np.allclose(list(norm.values()), 1.0, atol=1e-3))
    variants = (("as given (unit norm)", raw),) if already_unit else (("as given", raw), ("unit norm", unit))
    for name, tok in variants:
        res = evaluate_novelty(ds, tok, args.alpha)
        for metric in ("l2", "cosine"):
            cells = [f"{res[metric]['per_env'][e]['roc_auc']:.3f} / {res[metric]['per_env'][e]['accuracy']:.3f}"
                     if e in res[metric]["per_env"] else "-" for e in ds.environments]
            m = res[metric]["mean"]
            print(f"| {name} | {metric} | " + " | ".join(cells) + f" | {m['roc_auc']:.3f} / {m['accuracy']:.3f} |")
    print("\ncells: ROC-AUC / accuracy" + ("; the tokens are already unit length (the backbone normalises "
                                           "them), so there is one row per distance" if already_unit else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
