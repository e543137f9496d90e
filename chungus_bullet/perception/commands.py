"""CLI: `dataset make`, `train`, `eval hdr`, `eval novelty` (paper Sec. III-A, III-B, IV).

    chungus-bullet dataset make -o data/big [--images 4858] [--seed 0]
    chungus-bullet train data/big -o big_chungus.pt [--backbone auto|embedded|embedded-geo|embedded-inv|dinov2-vits14]
    chungus-bullet train runs/my-labels -o my_head.pt          # a `label` session (or a folder with labels.csv)
    chungus-bullet eval hdr --dataset data/big --checkpoint big_chungus.pt [--strips DIR]
    chungus-bullet eval hdr --dataset runs/other-labels --checkpoint my_head.pt
    chungus-bullet eval novelty --dataset data/big [--alpha 2]

`train` and `eval hdr` take a dataset made by `dataset make` (its train / val splits) or a labelled
folder (`LabelledFolder`: a `label` session, or any folder with a W-RIZZ labels.csv and the images it
names), whose labels are one set: `train` fits on all of them, `eval hdr` scores all of them.

Features of the labelled pixels and the class tokens are cached in the dataset folder per backbone
(cache_train_<backbone signature>.npz, tokens_<token signature>.npz); `--no-cache` recomputes them.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2
import numpy as np

from ..errors import UserError
from .backbone import BACKBONES


def _add_backbone_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--backbone", default="auto", choices=("auto",) + BACKBONES,
                   help="feature backbone (auto: DINOv2 if its weights are present, else embedded-geo)")
    p.add_argument("--backbone-weights", default=None, metavar="PATH",
                   help="dinov2_vits14_pretrain.pth (default: the torch hub cache)")


def register(subparsers) -> None:
    ds = subparsers.add_parser("dataset", help="datasets of frames with sparse pair labels")
    dsub = ds.add_subparsers(dest="dataset_command", metavar="ACTION")
    mk = dsub.add_parser("make", help="drive through the four worlds and save labelled frames (Big CHUNGUS)")
    mk.add_argument("-o", "--output", required=True, metavar="DIR", help="new (empty) output folder")
    mk.add_argument("--images", type=int, default=4858, help="frames in all (default 4858, the paper's)")
    mk.add_argument("--val-images", type=int, default=None, help="validation frames (default: 858 of 4858, scaled)")
    mk.add_argument("--seed", type=int, default=0, help="dataset seed (world seeds are derived from it)")
    mk.add_argument("--worlds-per-env", type=int, default=3, help="fresh worlds per environment (default 3)")
    mk.add_argument("--approach-fraction", type=float, default=0.2,
                    help="share of trajectories that drive up to a hazard (default 0.2)")
    mk.add_argument("--renderer", default="auto", choices=("auto", "egl", "tiny"))
    mk.set_defaults(func=_cmd_dataset_make)
    ds.set_defaults(func=lambda a: (ds.print_help(), 2)[1])

    tr = subparsers.add_parser("train", help="train the traversability head on a dataset or a labelled folder")
    tr.add_argument("dataset", metavar="DATASET",
                    help="folder made by `dataset make`, a `label` session, or a folder with labels.csv and its images")
    tr.add_argument("-o", "--output", required=True, metavar="CKPT", help="checkpoint file to write")
    _add_backbone_args(tr)
    tr.add_argument("--seed", type=int, default=0)
    tr.add_argument("--steps", type=int, default=None, help="Adam steps (default: the head config's, 100)")
    tr.add_argument("--lr", type=float, default=None, help="Adam learning rate (default: the head config's, 0.01)")
    tr.add_argument("--no-cache", action="store_true", help="recompute the pixel features")
    tr.set_defaults(func=_cmd_train)

    ev = subparsers.add_parser("eval", help="evaluate a checkpoint (HDR) or the novelty detector")
    esub = ev.add_subparsers(dest="eval_command", metavar="WHAT")
    eh = esub.add_parser("hdr", help="HDR_0.1 / 0.25 / 0.5 on the validation split")
    eh.add_argument("--dataset", required=True, metavar="DIR",
                    help="folder made by `dataset make`, a `label` session, or a folder with labels.csv and its images")
    eh.add_argument("--checkpoint", required=True, metavar="CKPT")
    eh.add_argument("--backbone-weights", default=None, metavar="PATH")
    eh.add_argument("--split", default=None, choices=("val", "train"),
                    help="a dataset's split (default: val); a labelled folder has one set of labels")
    eh.add_argument("--strips", default=None, metavar="DIR",
                    help="write a PNG strip per environment here (default: DATASET/strips; for a labelled "
                         "folder or session, runs/strips-<its name>, outside it)")
    eh.set_defaults(func=_cmd_eval_hdr)
    en = esub.add_parser("novelty", help="per-environment novelty detection on the validation split")
    en.add_argument("--dataset", required=True, metavar="DIR")
    _add_backbone_args(en)
    en.add_argument("--alpha", type=float, default=2.0)
    en.add_argument("--no-cache", action="store_true", help="recompute the class tokens")
    en.set_defaults(func=_cmd_eval_novelty)
    from .feature_eval import add_parser as _add_features
    _add_features(esub, _add_backbone_args)
    ev.set_defaults(func=lambda a: (ev.print_help(), 2)[1])


# ----------------------------------------------------------------------------- labelled folders

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
LABELS_SPLIT = "labels"      # the one split of a labelled folder


class LabelledFolder:
    """Pair labels and images not made by `dataset make`, read like a Dataset: a `label` session
    (labels.csv, the W-RIZZ export of its journal, and images/<name>.png at the images' own size) or
    any folder with a labels.csv and the images it names (<name>.png / .jpg / .jpeg beside it or in
    images/). Coordinates are the images' own pixels. Its labels are one set, `labels`; no ground truth."""

    def __init__(self, root: Path, labels: list, images: dict[str, Path]):
        self.root = Path(root)
        self.labels = {LABELS_SPLIT: labels}
        self._images = images                 # name -> file
        self.by_name = {n: None for n in images}

    @classmethod
    def load(cls, root) -> LabelledFolder:
        from ..labels import read_csv
        root = Path(root)
        csv_path = root / "labels.csv"
        journal = root / "labels.jsonl"
        if journal.is_file() and csv_path.is_file() and journal.stat().st_mtime_ns > csv_path.stat().st_mtime_ns:
            raise UserError(f"{csv_path} is older than the session's journal {journal.name} (the session did not "
                            f"end cleanly): `chungus-bullet label --resume {root}` and quit with q to write it")
        labels = read_csv(csv_path)
        if not labels:
            raise UserError(f"{csv_path}: no labels yet (label the images first: chungus-bullet label FOLDER)")
        images: dict[str, Path] = {}
        for name in dict.fromkeys(n for l in labels for n in (l.image_a, l.image_b)):
            for d in (root / "images", root):
                hit = next((d / f"{name}{x}" for x in ("", *IMAGE_SUFFIXES)    # (a file name has its own)
                            if (d / f"{name}{x}").is_file() and (x or Path(name).suffix.lower() in IMAGE_SUFFIXES)),
                           None)
                if hit is not None:
                    images[name] = hit
                    break
            else:
                raise UserError(f"{csv_path} labels image {name!r}, but there is no {name}.png/.jpg in {root} "
                                f"or {root / 'images'}")
        return cls(root, labels, images)

    def names(self, split: str | None = None, env: str | None = None) -> list[str]:
        return list(self._images) if split in (None, LABELS_SPLIT) and env in (None, self.root.name) else []

    @property
    def environments(self) -> list[str]:
        return [self.root.name]

    def rgb(self, name: str) -> np.ndarray:
        img = cv2.imread(str(self._images[name]), cv2.IMREAD_COLOR)
        if img is None:
            raise UserError(f"{self._images[name]}: not a readable image")
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)

    def gt(self, name: str):
        return None


def load_labelled(root) -> object:
    """A Dataset (`dataset make`) or a LabelledFolder; anything else is one line saying what it takes."""
    p = Path(root)
    if not p.exists():
        raise UserError(f"{p}: no such folder")
    if not p.is_dir():
        raise UserError(f"{p}: not a folder (give a dataset, a `label` session or a folder with labels.csv)")
    if (p / "frames.csv").is_file():
        from .dataset import Dataset
        return Dataset.load(p)
    if (p / "labels.csv").is_file():
        return LabelledFolder.load(p)
    if (p / "session.json").is_file():
        raise UserError(f"{p}: a `label` session without labels.csv yet: `chungus-bullet label --resume {p}` "
                        "and quit with q to write it")
    if any(q.suffix.lower() in IMAGE_SUFFIXES for q in p.iterdir()):
        raise UserError(f"{p}: images without labels: label them first (chungus-bullet label {p} --session S), "
                        "then train on S")
    raise UserError(f"{p}: neither a dataset (frames.csv), a `label` session nor a folder with labels.csv")


def _checkpoint_path(output: str) -> Path:
    """-o of `train`: a file that can be written (its folder is made), checked before any work."""
    import os
    p = Path(output)
    if p.is_dir():
        raise UserError(f"-o {p}: is a folder; give the checkpoint's file name (e.g. {p / 'head.pt'})")
    d = p.parent.resolve()
    while not d.exists():
        d = d.parent
    if not d.is_dir() or not os.access(d, os.W_OK | os.X_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise UserError(f"-o {p}: cannot write there")
    return p


def _split_of(ds, split: str | None) -> str:
    """The split to use: a dataset's (default `default`), a labelled folder's one set."""
    if isinstance(ds, LabelledFolder):
        if split is not None:
            raise UserError(f"{ds.root} is a labelled folder with one set of labels; drop --split")
        return LABELS_SPLIT
    return split or "val"


# ----------------------------------------------------------------------------- helpers

def _backbone(args):
    from .backbone import get_backbone
    return get_backbone(args.backbone, weights=args.backbone_weights)


def _progress(total: int, what: str):
    """A progress bar (tqdm on a terminal, a line every 5% elsewhere): chungus_bullet/progress.py."""
    from ..progress import Progress
    return Progress(total, what, unit="image")


def _one_torch_thread():
    """Per-image feature extraction runs single-threaded: the work per call is small, and with
    two OpenMP threads on two shared cores a busy neighbour made it 13x slower (500 images in
    464 s vs 35 s)."""
    from .train import torch_threads
    return torch_threads(1)


def cache_path(root: Path, split: str, backbone) -> Path:
    """Where a split's feature cache for `backbone` lives: named by its signature, so features made
    with other geometry weights are never read back as these (embedded-geo: cache_train_embedded-geo-<digest>.npz)."""
    return Path(root) / f"cache_{split}_{backbone.signature.replace(':', '-')}.npz"


def build_cache(ds, split: str, model, path: Path | None = None, use_cache: bool = True):
    """FeatureCache of a split's labelled pixels (features via model.features_at)."""
    with _one_torch_thread():
        return _build_cache(ds, split, model, path, use_cache)


def _build_cache(ds, split: str, model, path: Path | None = None, use_cache: bool = True):
    from .cache import FeatureCache
    labels = ds.labels[split]
    if path is not None and use_cache and path.is_file():
        cache = FeatureCache.load(path)
        if len(cache) == len(labels) and list(cache.labels) == list(labels):
            return cache
    if not labels:
        raise UserError(f"{ds.root}: no {split} labels")
    need: dict[str, list[tuple[int, int]]] = {}
    for lab in labels:
        need.setdefault(lab.image_a, []).append((lab.xa, lab.ya))
        need.setdefault(lab.image_b, []).append((lab.xb, lab.yb))
    feats: dict[tuple[str, int, int], np.ndarray] = {}
    tokens: dict[str, np.ndarray] = {}
    with _progress(len(need), f"{split} features") as bar:
        for name, pts in need.items():
            pts = sorted(set(pts))
            rgb = ds.rgb(name)
            _check_pixels(ds, name, rgb, pts)
            f = model.features(rgb)
            vals = model.features_at(f, np.asarray(pts))
            tokens[name] = f.class_token
            for (x, y), v in zip(pts, vals):
                feats[(name, x, y)] = v
            bar.update()
    cache = FeatureCache()
    for name in need:
        cache.add_image(name, tokens[name])
    for lab in labels:
        cache.add_label(lab, feats[(lab.image_a, lab.xa, lab.ya)], feats[(lab.image_b, lab.xb, lab.yb)])
    if path is not None:
        cache.save(path)
    return cache


def _check_pixels(ds, name: str, rgb: np.ndarray, pts) -> None:
    H, W = rgb.shape[:2]
    bad = [(x, y) for x, y in pts if not (0 <= x < W and 0 <= y < H)]
    if bad:
        raise UserError(f"{ds.root}: a label of image {name} is at pixel {bad[0]}, outside its {W}x{H} pixels")


def token_cache_path(root, backbone) -> Path:
    """Where a dataset's class tokens for `backbone` are cached: named by its token signature."""
    return Path(root) / f"tokens_{backbone.token_signature.replace(':', '-')}.npz"


def class_tokens(ds, backbone, path: Path | None = None, use_cache: bool = True) -> dict[str, np.ndarray]:
    names = [f.name for f in ds.frames]
    if path is not None and use_cache and path.is_file():
        with np.load(path, allow_pickle=False) as z:
            cached = dict(zip([str(n) for n in z["names"]], z["tokens"]))
        if all(n in cached for n in names):
            return cached
    out = {}
    with _one_torch_thread(), _progress(len(names), "class tokens") as bar:
        for n in names:
            out[n] = backbone(backbone.prepare(ds.rgb(n))).class_token
            bar.update()
    if path is not None:
        np.savez(path, names=np.array(names, dtype=np.str_), tokens=np.stack([out[n] for n in names]))
    return out


def colorize(values: np.ndarray, invalid=None, vmax: float = 1.0) -> np.ndarray:
    """[0, vmax] -> RGB with a warm = high colour map (TURBO); invalid pixels grey."""
    v = np.nan_to_num(np.clip(values / vmax, 0, 1), nan=0.0)
    rgb = cv2.cvtColor(cv2.applyColorMap((v * 255).astype(np.uint8), cv2.COLORMAP_TURBO), cv2.COLOR_BGR2RGB)
    if invalid is not None:
        rgb[invalid] = (60, 60, 60)
    return rgb


STRIP_WIDTH = 424        # [px] a labelled folder's strip panels


def write_strips(ds, model, out_dir: Path, per_env: int = 3, split: str = "val") -> list[Path]:
    """Per environment one PNG: rows of [image | predicted traversability | ground truth | novelty]
    (no ground-truth panel for a labelled folder)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for env in ds.environments:
        names = ds.names(split, env)
        if not names:
            continue
        pick = [names[int(i)] for i in np.linspace(0, len(names) - 1, min(per_env, len(names)))]
        rows = []
        for n in pick:
            rgb = ds.rgb(n)
            pred = model.predict(rgb)
            gt = ds.gt(n)
            nov = pred.novelty
            vmax = float(np.percentile(nov, 99)) or 1.0
            panels = [rgb, colorize(pred.traversability)] + ([colorize(gt, np.isnan(gt))] if gt is not None else [])
            row = np.concatenate(panels + [colorize(nov, vmax=vmax)], axis=1)
            if isinstance(ds, LabelledFolder):
                # images of any size: each row scaled to one width, its aspect kept
                w = STRIP_WIDTH * len(panels + [nov])
                row = cv2.resize(row, (w, max(1, round(row.shape[0] * w / row.shape[1]))), interpolation=cv2.INTER_AREA)
            rows.append(row)
        img = np.concatenate(rows, axis=0)
        p = out_dir / f"strip_{env}.png"
        cv2.imwrite(str(p), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        paths.append(p)
    return paths


# ----------------------------------------------------------------------------- commands

def _cmd_dataset_make(args) -> int:
    from .dataset import DatasetConfig, make_dataset
    cfg = DatasetConfig(images=args.images, val_images=args.val_images, seed=args.seed,
                        worlds_per_env=args.worlds_per_env, approach_fraction=args.approach_fraction,
                        renderer=args.renderer)
    meta = make_dataset(cfg, args.output)
    c = meta["counts"]
    print(f"wrote {args.output}: {c['train']['images']} train + {c['val']['images']} val images, "
          f"{c['train']['labels']} + {c['val']['labels']} pair labels, {meta['seconds']} s "
          f"({meta['frames'] / max(meta['seconds'], 1e-9):.1f} images/s)")
    return 0


def _cmd_train(args) -> int:
    from dataclasses import replace

    # every input is checked before torch and the backbone load (a second or two)
    if args.steps is not None and args.steps < 1:
        raise UserError(f"--steps must be >= 1, got {args.steps}")
    if args.lr is not None and not args.lr > 0:
        raise UserError(f"--lr must be positive, got {args.lr}")
    out_path = _checkpoint_path(args.output)
    ds = load_labelled(args.dataset)
    split = LABELS_SPLIT if isinstance(ds, LabelledFolder) else "train"
    from .head import HeadConfig
    from .model import TraversabilityModel
    cfg = HeadConfig()
    if args.steps is not None:
        cfg = replace(cfg, steps=args.steps)
    if args.lr is not None:
        cfg = replace(cfg, lr=args.lr)
    model = TraversabilityModel(_backbone(args), cfg, seed=args.seed)
    t0 = time.perf_counter()
    cache = build_cache(ds, split, model, cache_path(ds.root, split, model.backbone), not args.no_cache)
    t_feat = time.perf_counter() - t0
    stats = model.retrain(cache)
    try:
        out = model.save(out_path)
    except (OSError, RuntimeError) as exc:      # torch.save reports an unwritable path as a RuntimeError
        why = getattr(exc, "strerror", None) or type(exc).__name__
        raise UserError(f"-o {out_path}: cannot write the checkpoint ({why})") from None
    what = f"{len(ds.labels[split])} labels of {ds.root}: " if isinstance(ds, LabelledFolder) else ""
    print(f"features: {what}{cache.n_images} images, {len(cache.pixel_features())} pixels ({t_feat:.1f} s)")
    print(f"trained head on {stats.pairs} pairs in {stats.seconds:.2f} s ({stats.steps} steps, "
          f"loss {stats.loss_first:.4f} -> {stats.loss_last:.4f}); backbone {model.backbone.name}")
    print(f"wrote {out}")
    return 0


def evaluate_hdr(ds, model, split: str = "val") -> dict:
    from .metrics import hdr_table
    labels = ds.labels[split]
    if not labels:
        raise UserError(f"{ds.root}: no {split} labels")
    return hdr_table(*pair_predictions(ds, model, labels))


def pair_predictions(ds, model, labels) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The head's traversability at both pixels of every pair, and the pairs' labels: (pa, pb, t).
    Each image is predicted once."""
    need: dict[str, set] = {}
    for lab in labels:
        need.setdefault(lab.image_a, set()).add((lab.xa, lab.ya))
        need.setdefault(lab.image_b, set()).add((lab.xb, lab.yb))
    val: dict[tuple[str, int, int], float] = {}
    with _one_torch_thread(), _progress(len(need), "predictions") as bar:
        for name, pts in need.items():
            rgb = ds.rgb(name)
            _check_pixels(ds, name, rgb, pts)
            trav = model.predict(rgb).traversability
            for x, y in pts:
                val[(name, x, y)] = float(trav[y, x])
            bar.update()
    pa = np.array([val[(l.image_a, l.xa, l.ya)] for l in labels])
    pb = np.array([val[(l.image_b, l.xb, l.yb)] for l in labels])
    return pa, pb, np.array([l.t for l in labels])


def _cmd_eval_hdr(args) -> int:
    from .model import TraversabilityModel
    ds = load_labelled(args.dataset)
    split = _split_of(ds, args.split)
    model = TraversabilityModel.load(args.checkpoint, backbone_weights=args.backbone_weights)
    tab = evaluate_hdr(ds, model, split)
    c = tab["counts"]
    on = f"the labels of {ds.root}" if isinstance(ds, LabelledFolder) else split
    print(f"HDR on {on} ({c['all']} pairs: {c['equal']} equal, {c['unequal']} unequal), "
          f"backbone {model.backbone.name}")
    print(f"{'':10s} {'HDR_0.1':>8s} {'HDR_0.25':>9s} {'HDR_0.5':>8s}")
    for key in ("all", "equal", "unequal"):
        print(f"{key:10s} {tab[0.1][key]:8.3f} {tab[0.25][key]:9.3f} {tab[0.5][key]:8.3f}")
    if args.strips:
        strips = Path(args.strips)
    elif isinstance(ds, LabelledFolder):       # never into the user's photos or their session
        strips = Path("runs") / f"strips-{ds.root.resolve().name}"
    else:
        strips = ds.root / "strips"
    for p in write_strips(ds, model, strips, split=split):
        print(f"wrote {p}")
    return 0


def evaluate_novelty(ds, tokens: dict, alpha: float = 2.0, metrics=("l2", "cosine")) -> dict:
    from .metrics import novelty_metrics
    from .novelty import NoveltyIndex
    val = ds.names("val")
    if not val:
        raise UserError(f"{ds.root}: no validation images")
    res = {}
    for metric in metrics:
        per_env = {}
        for env in ds.environments:
            train = ds.names("train", env)
            if len(train) < 2:
                continue
            idx = NoveltyIndex(metric)
            idx.add(np.stack([tokens[n] for n in train]))
            tau = idx.threshold(alpha)
            scores = idx.distances(np.stack([tokens[n] for n in val]))
            labels = np.array([ds.by_name[n].env != env for n in val])
            per_env[env] = novelty_metrics(scores, labels, tau)
        mean = {k: float(np.mean([m[k] for m in per_env.values()])) for k in ("accuracy", "f1", "roc_auc", "pr_auc")}
        res[metric] = {"mean": mean, "per_env": per_env}
    return res


def _cmd_eval_novelty(args) -> int:
    from .dataset import Dataset
    ds = Dataset.load(args.dataset)
    bb = _backbone(args)
    tokens = class_tokens(ds, bb, token_cache_path(ds.root, bb), not args.no_cache)
    res = evaluate_novelty(ds, tokens, args.alpha)
    print(f"Novelty detection (index per environment from its training images, all {len(ds.names('val'))} "
          f"validation images scored, alpha={args.alpha:g}, backbone {bb.name}; mean over environments)")
    print(f"{'Distance':10s} {'Accuracy':>9s} {'F1':>7s} {'ROC-AUC':>8s} {'PR-AUC':>7s}")
    for metric, name in (("l2", "L2"), ("cosine", "Cosine")):
        m = res[metric]["mean"]
        print(f"{name:10s} {m['accuracy']:9.3f} {m['f1']:7.3f} {m['roc_auc']:8.3f} {m['pr_auc']:7.3f}")
    print("per environment (L2):")
    for env, m in res["l2"]["per_env"].items():
        print(f"  {env:10s} {m['accuracy']:9.3f} {m['f1']:7.3f} {m['roc_auc']:8.3f} {m['pr_auc']:7.3f}  tau={m['threshold']:.3f}")
    return 0
