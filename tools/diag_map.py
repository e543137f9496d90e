"""Map-quality diagnostic: how well a head's predictions, fused into the elevation map's
traversability layer along a world's ground-truth route, match the ground truth.

    .venv/bin/python tools/diag_map.py lot --checkpoint assets/big_chungus/big_chungus_embedded.pt
    .venv/bin/python tools/diag_map.py warehouse --session runs/table1/episodes/warehouse-warehouse/chungus-a-1-<key>/seed0/session
    .venv/bin/python tools/diag_map.py forest --gt --ranges 4 6 8        # ground-truth pixels: the mapping's own error

Prints, per map range, the share of free cells (ground truth >= 0.6) fused below 0.45 (phantom
obstacles the planner routes around) and of obstacle cells (<= 0.1) fused at or above 0.45
(missed obstacles), and per class the mean navigation value of the pixels within 6 m.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("world", help="preset name or world .json")
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--checkpoint", help="a head checkpoint (e.g. Big CHUNGUS)")
    src.add_argument("--session", help="a HiL session folder: its labels are retrained from scratch")
    src.add_argument("--gt", action="store_true", help="fuse the ground-truth pixels instead")
    ap.add_argument("--ranges", type=float, nargs="+", default=[6.0, 8.0], help="map traversability ranges [m]")
    from chungus_bullet.nav.elevation import MapConfig

    ap.add_argument("--shadow-px", type=int, nargs="+", default=[MapConfig.shadow_px], metavar="N",
                    help="MapConfig.shadow_px values to compare (pixels beyond an occluding edge not fused; "
                         f"default: {MapConfig.shadow_px}, MapConfig's; 0: off)")
    ap.add_argument("--every", type=int, default=3, help="frames every n drive steps (0.1 s each)")
    ap.add_argument("--frames", type=int, default=None)
    args = ap.parse_args(argv)

    import torch
    from chungus_bullet.errors import UserError
    from chungus_bullet.hil.commands import load_world_arg, world_frames
    from chungus_bullet.nav.elevation import ElevationMap, MapConfig
    from chungus_bullet.run.observers import ground_truth_on
    from chungus_bullet.perception.backbone import get_backbone
    from chungus_bullet.perception.model import TraversabilityModel
    from chungus_bullet.perception.cache import FeatureCache
    from chungus_bullet.sim.classes import CLASSES_BY_ID
    torch.set_num_threads(1)
    try:
        spec = load_world_arg(args.world)
        model = None
        if args.checkpoint:
            model = TraversabilityModel.load(args.checkpoint)
        elif args.session:
            model = TraversabilityModel(get_backbone("auto"), seed=0)
            model.retrain(FeatureCache.load(Path(args.session) / "features.npz"))
        configs = [MapConfig(bounds=tuple(spec.bounds), trav_range=r, shadow_px=sp) for r in args.ranges for sp in args.shadow_px]
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    frames, per_class = [], {}
    for _, fr in world_frames(spec, frame_every=args.every, frames=args.frames):
        nav = fr.traversability if model is None else model.navigation_traversability(model.predict(fr.rgb))
        frames.append((fr.depth.copy(), fr.K.copy(), fr.T_world_cam.copy(), nav.astype(np.float32)))
        near = (~fr.sky) & (fr.depth < 6.0)
        for cid in np.unique(fr.class_ids[near]):
            sel = near & (fr.class_ids == cid)
            acc = per_class.setdefault(int(cid), [0, 0.0, 0.0])
            acc[0] += int(sel.sum()); acc[1] += float(nav[sel].sum()); acc[2] += float(fr.traversability[sel].sum())
    print(f"{len(frames)} frames along the route of {spec.name}")
    print(f"{'range m':>8s} {'shadow px':>10s} {'cells seen':>11s} {'free->obstacle':>15s} {'obstacle->free':>15s}")
    for cfg in configs:
        mp = ElevationMap(cfg)
        for d, K, T, tr in frames:
            mp.update_depth(d, K, T)
            mp.fuse_traversability(tr, d, K, T)
        gt, inside = ground_truth_on(spec, mp.origin, mp.resolution, mp.shape)
        seen = mp.trav_seen & inside
        t = mp.traversability_map()
        free, obst = seen & (gt >= 0.6), seen & (gt <= 0.1)
        print(f"{cfg.trav_range:8.1f} {cfg.shadow_px:10d} {int(seen.sum()):11d} {np.mean(t[free] < 0.45):15.3f} "
              f"{np.mean(t[obst] >= 0.45):15.3f}")
    print(f"\n{'class (< 6 m)':16s} {'pixels':>9s} {'truth':>6s} {'map value':>10s}")
    for cid, (n, s, g) in sorted(per_class.items(), key=lambda kv: -kv[1][0]):
        print(f"{CLASSES_BY_ID[cid].name:16s} {n:9d} {g / n:6.2f} {s / n:10.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
