#!/usr/bin/env python
"""Mapping benchmark: the elevation map's per-frame stages, medians of several runs, as a table.

    .venv/bin/python benchmarks/bench_mapping.py [--world lot] [--frames 30] [--repeats 5]

Renders `--frames` camera frames along the world's ground-truth route (their ground-truth
traversability images stand in for a prediction: the mapping's cost does not depend on the values)
and times, per frame: the depth update, the occlusion-shadow mask alone (`occlusion_shadow`, 8 px),
the traversability fusion with `shadow_px` 0 and 8, and the footprint erosion of the whole map.
Each row is the median over frames of the per-frame median over `--repeats` runs.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402


def _median_ms(fn, repeats: int) -> float:
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return 1000.0 * statistics.median(ts)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", default="lot", help="preset name or world .json (default: lot)")
    ap.add_argument("--frames", type=int, default=30, help="frames along the route (default: 30)")
    ap.add_argument("--repeats", type=int, default=5, help="runs per frame and stage (default: 5)")
    args = ap.parse_args(argv)

    from chungus_bullet.errors import UserError
    from chungus_bullet.hil.commands import load_world_arg, world_frames
    from chungus_bullet.nav.elevation import ElevationMap, MapConfig, erode_traversability, occlusion_shadow
    from chungus_bullet.provenance import environment

    try:
        if args.frames < 1 or args.repeats < 1:
            raise UserError("--frames and --repeats must be >= 1")
        spec = load_world_arg(args.world)
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    frames = [fr for _, fr in world_frames(spec, frame_every=3, frames=args.frames)]
    maps = {px: ElevationMap(MapConfig(bounds=tuple(spec.bounds), shadow_px=px)) for px in (0, 8)}
    rows = {k: [] for k in ("depth update", "occlusion_shadow (8 px)", "fuse, shadow_px 0",
                            "fuse, shadow_px 8", "erode map (r 0.3 m)")}
    for fr in frames:
        trav = fr.traversability.astype(np.float32)
        m0 = maps[0]
        rows["depth update"].append(_median_ms(lambda: m0.update_depth(fr.depth, fr.K, fr.T_world_cam), args.repeats))
        maps[8].update_depth(fr.depth, fr.K, fr.T_world_cam)
        rows["occlusion_shadow (8 px)"].append(
            _median_ms(lambda: occlusion_shadow(fr.depth, fr.K, fr.T_world_cam, 8), args.repeats))
        for px in (0, 8):
            m = maps[px]
            rows[f"fuse, shadow_px {px}"].append(
                _median_ms(lambda: m.fuse_traversability(trav, fr.depth, fr.K, fr.T_world_cam), args.repeats))
        rows["erode map (r 0.3 m)"].append(
            _median_ms(lambda: erode_traversability(m0.traversability, 0.3, m0.resolution), args.repeats))
    h, w = frames[0].depth.shape
    print(f"{len(frames)} frames ({w}x{h}) along the route of {spec.name}; map {maps[0].shape[1]}x{maps[0].shape[0]} cells")
    print("| stage | median ms per frame | p90 ms |")
    print("|---|---|---|")
    for k, v in rows.items():
        print(f"| {k} | {statistics.median(v):.2f} | {np.percentile(v, 90):.2f} |")
    print(f"\nenvironment: {environment()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
