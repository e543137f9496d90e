"""What an episode's head makes of each ground-truth class near the robot, over a time window.

Takes an episode folder (`run` or `campaign` output: result.json and session/), retrains the
session's head from its feature cache (all its labels: the head the robot had at the end),
renders the camera at the robot's poses over `--from`..`--to` (default: the last `--last` s),
and prints, per ground-truth class of the visible pixels within `--near` m, their medians of:
familiarity (1 = like the labelled pixels, 0 = unlike them: model.familiarity), calibrated value
(the head's raw traversability on the labels' scale), map value (what the map fuses: calibrated,
capped at 0.4 where unfamiliar), reconstruction error over the labelled pixels' 95th percentile,
which class the nearest labelled-or-not pixel in feature space belongs to (cosine 1-NN among
`--per-frame` sampled pixels of every frame: do the features tell this class apart?), and what
the labels say about pixels like it: the cosine distance to the nearest labelled pixel and that
pixel's ground-truth traversability (medians; from the session's stored ground truth, so oracle
sessions only: a class whose nearest labelled pixels are good ground cannot be taught apart from
it by labels on the head's features).

    .venv/bin/python tools/diag_classes.py runs/forest14                     # the last 6 s
    .venv/bin/python tools/diag_classes.py runs/dark_lot_star12 --from 0 --every 20

What it found (docs/RESULTS.md): forest rocks and logs are unfamiliar (capped at 0.4, "risky")
but the head calls them ground; night water is told apart by the features from the lawn around it
(90-93 % water 1-NN) and still mapped at 0.70-1.00: its nearest labelled pixels are lit asphalt and
lawn (ground truth 1.0) at a cosine distance of 0.02-0.03, as close as labelled pixels are to
each other.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="episode folder (result.json, session/)")
    ap.add_argument("--world", default=None, help="the world .json the episode ran in (default: the preset "
                                                  "its result.json names)")
    ap.add_argument("--from", dest="t0", type=float, default=None, help="[s] poses from (default: --last)")
    ap.add_argument("--to", dest="t1", type=float, default=None, help="[s] ... to (default: the end)")
    ap.add_argument("--last", type=float, default=6.0, help="[s] without --from: this long before the end")
    ap.add_argument("--every", type=int, default=10, help="every n-th pose of the window (10 = 1 s)")
    ap.add_argument("--near", type=float, default=6.0, help="[m] only pixels this close")
    ap.add_argument("--per-frame", type=int, default=150, help="pixels sampled per frame for the 1-NN column")
    ap.add_argument("--min-pixels", type=int, default=20, help="classes with fewer sampled pixels are left out")
    args = ap.parse_args(argv)

    import torch

    from chungus_bullet.errors import UserError
    from chungus_bullet.perception.checkpoints import episode_head
    from chungus_bullet.perception.visibility import MIN_SNR, frame_visible
    from chungus_bullet.sim.classes import _TABLE
    from chungus_bullet.sim.simulator import Simulator

    names = {c.id: c.name for c in _TABLE}
    torch.set_num_threads(1)
    run = Path(args.run)
    try:
        if args.every < 1 or args.per_frame < 1 or not args.near > 0:
            raise UserError("--every and --per-frame must be >= 1 and --near positive")
        res, spec, model = episode_head(run, args.world)
        if model.familiar_error is None:
            raise UserError(f"{run}: the session has fewer than 2 labelled pixels; no head to read")
        traj = np.asarray(res["trajectory"], float)
        t_end = float(traj[-1, 0])
        t0 = t_end - args.last if args.t0 is None else args.t0
        t1 = t_end if args.t1 is None else args.t1
        sel = traj[(traj[:, 0] >= t0) & (traj[:, 0] <= t1)][::args.every]
        if len(sel) == 0:
            raise UserError(f"no poses between {t0:g} and {t1:g} s (the episode ran {t_end:.1f} s)")
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2

    rng = np.random.default_rng(0)
    acc: dict[int, list[list[np.ndarray]]] = {}
    feats, feat_cls = [], []
    with Simulator(spec, seed=0) as sim:
        for row in sel:
            fr = sim.camera_at((row[1], row[2], row[3]))
            near = frame_visible(fr, MIN_SNR) & (fr.depth < args.near) & ~fr.sky
            if not near.any():
                continue
            f = model.features(fr.rgb)
            pred = model.predict_features(f)
            maps = (model.familiarity(pred.novelty), model.calibrated(pred.traversability),
                    model.navigation_traversability(pred, True), pred.novelty / model.familiar_error)
            for c in np.unique(fr.class_ids[near]):
                m = near & (fr.class_ids == c)
                slot = acc.setdefault(int(c), [[], [], [], []])
                for k, a in enumerate(maps):
                    slot[k].append(a[m])
            ys, xs = np.nonzero(near)
            pick = rng.choice(len(ys), min(args.per_frame, len(ys)), replace=False)
            feats.append(model.features_at(f, np.stack([xs[pick], ys[pick]], 1).astype(float)))
            feat_cls.append(fr.class_ids[ys[pick], xs[pick]].astype(int))
    if not acc:
        print(f"error: no visible pixels within {args.near:g} m at the {len(sel)} poses", file=sys.stderr)
        return 2
    X = np.concatenate(feats)
    C = np.concatenate(feat_cls)
    Xn = X / np.maximum(np.linalg.norm(X, axis=1, keepdims=True), 1e-9)
    Ln, Lgt = labelled_pixels(run)

    print(f"{run}: {res.get('outcome')} ({res.get('failure_reason') or 'no failure'}) after "
          f"{res.get('drive_time_s')} s, {res.get('images_annotated')} images; {len(sel)} poses "
          f"{sel[0, 0]:.1f}-{sel[-1, 0]:.1f} s, pixels within {args.near:g} m")
    print(f"{'class':14s} {'pixels':>8s} {'familiarity':>11s} {'calibrated':>10s} {'map value':>9s} "
          f"{'error/ref':>9s} {'labelled':>8s} {'its gt':>6s}  nearest pixel in feature space is of class "
          f"(1-NN of {len(C)} samples)")
    for c, slot in sorted(acc.items()):
        fam, cal, nav, err = (np.concatenate(v) for v in slot)
        if len(fam) < args.min_pixels:
            continue
        mine = np.nonzero(C == c)[0]
        nn = ""
        if len(mine) >= args.min_pixels:
            S = Xn[mine] @ Xn.T
            S[np.arange(len(mine)), mine] = -2.0                   # not itself
            u, n = np.unique(C[S.argmax(1)], return_counts=True)
            order = np.argsort(-n)[:3]
            nn = ", ".join(f"{names.get(int(u[k]), u[k])} {n[k] / len(mine):.0%}" for k in order)
        lab = f"{'-':>8s} {'-':>6s}"
        if len(mine) and Ln is not None:
            S = Xn[mine] @ Ln.T
            lab = f"{np.median(1.0 - S.max(1)):8.3f} {np.median(Lgt[S.argmax(1)]):6.2f}"
        print(f"{names.get(c, str(c)):14s} {len(fam):8d} {np.median(fam):11.2f} {np.median(cal):10.2f} "
              f"{np.median(nav):9.2f} {np.median(err):9.2f} {lab}  {nn}")
    return 0


def labelled_pixels(run: Path):
    """(L, D) unit features of the session's labelled pixels and (L,) their ground-truth
    traversability (from the stored ground-truth images), or (None, None) when the session has
    no ground truth (a person labelled it)."""
    from chungus_bullet.perception.cache import FeatureCache

    cache = FeatureCache.load(run / "session" / "features.npz")
    rows, gts, maps = [], [], {}
    for lab in cache.labels:
        for im, x, y in ((lab.image_a, lab.xa, lab.ya), (lab.image_b, lab.xb, lab.yb)):
            if im not in maps:
                p = run / "session" / "images" / f"{im}.gt.npy"
                maps[im] = np.load(p) if p.is_file() else None
            if maps[im] is None:
                return None, None
            rows.append(cache._pixel_index[(im, x, y)])
            gts.append(float(maps[im][y, x]))
    if not rows:
        return None, None
    L = np.stack([cache._features[r] for r in rows]).astype(np.float64)
    return L / np.maximum(np.linalg.norm(L, axis=1, keepdims=True), 1e-9), np.asarray(gts)


if __name__ == "__main__":
    sys.exit(main())
