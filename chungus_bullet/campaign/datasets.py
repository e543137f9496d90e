"""The novelty (Table II) and HDR (Table IV, sim -> sim) tables: a dataset from a fresh seed at the
paper's size (4858 images, 4000 train / 858 validation), the per-environment novelty index, and a
Big CHUNGUS head trained on the training split and scored on the validation split.

Every step keeps its output in the campaign folder (dataset-s<seed>-<images>/, its token and
feature caches, hdr-head.pt, novelty.json / hdr.json), so a rerun continues where it stopped.
"""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from ..errors import UserError
from ..provenance import code_version, environment
from . import paper

HDR_STEPS, HDR_LR = 2000, 0.005       # the shipped Big CHUNGUS heads' training (docs/RESULTS.md)


def dataset(root: Path, images: int, seed: int, log=print):
    from ..perception.dataset import Dataset, DatasetConfig, make_dataset

    d = Path(root) / f"dataset-s{seed}-{images}"
    if not (d / "meta.json").is_file():
        if d.exists():
            log(f"{d}: an unfinished dataset (no meta.json); making it again")
            shutil.rmtree(d)
        make_dataset(DatasetConfig(images=images, seed=seed), d)
    return Dataset.load(d)


def novelty(root: Path, images: int, seed: int, backbone: str = "auto", log=print) -> tuple[str, dict]:
    from ..perception.backbone import get_backbone
    from ..perception.commands import class_tokens, evaluate_novelty, token_cache_path

    ds = dataset(root, images, seed, log)
    bb = get_backbone(backbone)
    tokens = class_tokens(ds, bb, token_cache_path(ds.root, bb))
    res = evaluate_novelty(ds, tokens, alpha=2.0)
    res.update(images=len(ds.frames), seed=seed, backbone=bb.name, environment=environment(), code=code_version())
    (Path(root) / "novelty.json").write_text(json.dumps(res, indent=1, default=float) + "\n")
    lines = [f"Novelty detection (Table II): {len(ds.frames)} images, dataset seed {seed}, backbone {bb.name}; "
             "an index per environment from its training images, alpha 2; every validation image scored", "",
             "| distance | environment | accuracy | F1 | ROC-AUC | PR-AUC |", "|---|---|---|---|---|---|"]
    for metric, name in (("l2", "L2"), ("cosine", "Cosine")):
        for env, m in res[metric]["per_env"].items():
            lines.append(f"| {name} | {env} | {m['accuracy']:.3f} | {m['f1']:.3f} | {m['roc_auc']:.3f} | {m['pr_auc']:.3f} |")
        m = res[metric]["mean"]
        lines.append(f"| {name} | **mean** | {m['accuracy']:.3f} | {m['f1']:.3f} | {m['roc_auc']:.3f} | {m['pr_auc']:.3f} |")
        p = paper.NOVELTY[metric]
        lines.append(f"| {name} | *paper* | {p[0]:.3f} | {p[1]:.3f} | {p[2]:.3f} | {p[3]:.3f} |")
    return "\n".join(lines), res


def hdr(root: Path, images: int, seed: int, backbone: str = "auto", log=print) -> tuple[str, dict]:
    from ..perception.backbone import get_backbone
    from ..perception.commands import build_cache, cache_path, pair_predictions
    from ..perception.head import HeadConfig
    from ..perception.metrics import hdr_table
    from ..perception.model import TraversabilityModel

    ds = dataset(root, images, seed, log)
    ckpt = Path(root) / f"hdr-head-s{seed}-{images}.pt"
    if ckpt.is_file():
        model = TraversabilityModel.load(ckpt)
    else:
        model = TraversabilityModel(get_backbone(backbone), HeadConfig(steps=HDR_STEPS, lr=HDR_LR), seed=0)
        model.retrain(build_cache(ds, "train", model, cache_path(ds.root, "train", model.backbone)))
        model.save(ckpt)
    labels = ds.labels["val"]
    if not labels:
        raise UserError(f"{ds.root}: no validation labels")
    pa, pb, t = pair_predictions(ds, model, labels)         # each validation image predicted once
    res = {"all": _hdr(hdr_table(pa, pb, t))}
    env_of = np.array([ds.by_name[l.image_a].env for l in labels])
    for env in ds.environments:                  # per environment: the pairs whose first image is of it
        sel = env_of == env
        if sel.any():
            res[env] = _hdr(hdr_table(pa[sel], pb[sel], t[sel]))
    res.update(images=len(ds.frames), seed=seed, backbone=model.backbone.name, head=str(ckpt.name),
               environment=environment(), code=code_version())
    (Path(root) / "hdr.json").write_text(json.dumps(res, indent=1) + "\n")
    lines = [f"HDR (Table IV, sim -> sim): a head trained on the {len(ds.names('train'))} training images "
             f"({HDR_STEPS} steps, lr {HDR_LR}), scored on the {len(ds.names('val'))} validation images; "
             f"dataset seed {seed}, backbone {model.backbone.name}", "",
             "| pairs | HDR_0.1 | HDR_0.25 | HDR_0.5 | (unequal pairs: HDR_0.1 / 0.25 / 0.5) |", "|---|---|---|---|---|"]
    for key in ["all", *ds.environments]:
        if key in res:
            h = res[key]
            lines.append(f"| {'**all**' if key == 'all' else key} | {h['0.1']:.3f} | {h['0.25']:.3f} | {h['0.5']:.3f} | "
                         f"{h['unequal'][0]:.3f} / {h['unequal'][1]:.3f} / {h['unequal'][2]:.3f} |")
    lines.append(f"| *paper* | {paper.HDR[0]:.3f} | {paper.HDR[1]:.3f} | {paper.HDR[2]:.3f} | |")
    return "\n".join(lines), res


def _hdr(tab: dict) -> dict:
    return {"0.1": tab[0.1]["all"], "0.25": tab[0.25]["all"], "0.5": tab[0.5]["all"],
            "unequal": [tab[d]["unequal"] for d in (0.1, 0.25, 0.5)], "pairs": tab["counts"]["all"]}
