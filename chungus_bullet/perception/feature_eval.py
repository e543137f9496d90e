"""`chungus-bullet eval features`: do a backbone's features mean the same thing near and far?

    chungus-bullet eval features                                   # fresh worlds: every kind, seeds 1001 and 1002
    chungus-bullet eval features --backbone embedded --kind lot --seed 1001 1002 --json lot.json
    chungus-bullet eval features --world worlds/forest.json --frames 60

Renders the camera along each task's route (the ground-truth planner's path through its waypoints,
a frame every metre, facing along the route) in each world, runs the backbone on every frame and
scores its coarse cells by distance band (perception/drift.py: the linear probe, the near-far
confusion, a head trained on near pairs). One table per world kind on stdout; `--json` writes
{"backbone", "signature", "kinds": {KIND: {...}}, "ms_per_prediction", "worlds"}.
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from ..errors import UserError
from . import drift

FRESH_SEEDS = (1001, 1002)     # the fresh evaluation worlds (docs/RESULTS.md: Table I's rows on fresh worlds)
KINDS = ("forest", "warehouse", "lot", "dark_lot")


def add_parser(esub, add_backbone_args) -> None:
    ef = esub.add_parser("features", help="how a backbone's features drift with distance (probe, confusion, head HDR)")
    add_backbone_args(ef)
    ef.add_argument("--world", nargs="+", default=None, metavar="FILE", help="world files or preset names")
    ef.add_argument("--kind", nargs="+", default=None, choices=KINDS, help="fresh worlds of these kinds")
    ef.add_argument("--seed", nargs="+", type=int, default=None, metavar="S",
                    help=f"world seeds for --kind (default {' '.join(map(str, FRESH_SEEDS))})")
    ef.add_argument("--frames", type=int, default=40, help="frames per world, spread along its routes (default 40)")
    ef.add_argument("--json", default=None, metavar="PATH", help="write the figures as JSON here")
    ef.add_argument("--renderer", default="auto", choices=("auto", "egl", "tiny"))
    ef.set_defaults(func=_cmd_eval_features)


def route_poses(spec, n: int) -> list[tuple[float, float, float]]:
    """Up to n poses spread evenly along every task's planned route, each facing the next point."""
    from ..sim.planner import planned_route

    poses = []
    for task in spec.tasks:
        r = planned_route(spec, task.name)
        for i in range(len(r) - 1):
            d = r[i + 1] - r[i]
            poses.append((float(r[i][0]), float(r[i][1]), math.atan2(d[1], d[0])))
    if len(poses) > n:
        poses = [poses[int(i)] for i in np.linspace(0, len(poses) - 1, n).round()]
    return poses


def world_specs(args) -> list:
    from ..sim.generate import generate_world
    from ..sim.presets import resolve_world

    if args.world and args.kind:
        raise UserError("give --world or --kind, not both")
    if args.seed and not args.kind and args.world:
        raise UserError("--seed goes with --kind (a world file has its own seed)")
    if args.world:
        return [resolve_world(w) for w in args.world]
    kinds = args.kind or KINDS
    seeds = args.seed or FRESH_SEEDS
    if any(s < 0 for s in seeds):
        raise UserError("--seed must be non-negative")
    return [generate_world(k, s) for k in kinds for s in seeds]


def collect_cells(spec, backbone, frames: int, renderer: str = "auto", frame0: int = 0):
    """The pure cells of `frames` frames along the world's routes, the last frame's rgb, and the
    backbone's basis (384, d) when its grid is factored (the cells then hold d coefficients)."""
    from ..sim.simulator import SimConfig, Simulator
    from .train import torch_threads

    sim = Simulator(spec, SimConfig(renderer=renderer), seed=spec.seed)
    parts, rgb, basis = [], None, None
    try:
        sim.reset()
        with torch_threads(1):
            for k, pose in enumerate(route_poses(spec, frames)):
                fr = sim.camera_at(pose)
                cf = backbone(backbone.prepare(fr.rgb))
                grid = cf.grid.numpy()                  # factored: d coefficients
                basis = None if cf.basis is None else cf.basis.numpy()
                parts.append(drift.frame_cells(grid, fr.class_ids, fr.depth, fr.traversability, fr.sky, frame0 + k))
                rgb = fr.rgb
    finally:
        sim.close()
    return parts, rgb, basis


def ms_per_prediction(backbone, rgb: np.ndarray, repeats: int = 7) -> float:
    """Median wall time of TraversabilityModel.predict at the camera's 240x424, as an episode runs it."""
    from .model import TraversabilityModel
    from .train import torch_threads

    model = TraversabilityModel(backbone)
    times = []
    with torch_threads(1):
        for i in range(repeats + 2):
            t0 = time.perf_counter()
            model.predict(rgb)
            if i >= 2:
                times.append((time.perf_counter() - t0) * 1e3)
    return float(np.median(times))


def evaluate(specs, backbone, frames: int = 40, renderer: str = "auto", progress=None) -> dict:
    by_kind: dict[str, list] = {}
    rgb = basis = None
    worlds = []
    for spec in specs:
        parts, last, b = collect_cells(spec, backbone, frames, renderer, frame0=len(by_kind.get(spec.kind, [])))
        by_kind.setdefault(spec.kind, []).extend(parts)
        worlds.append({"name": spec.name, "kind": spec.kind, "seed": spec.seed, "frames": len(parts)})
        rgb = last if last is not None else rgb
        basis = b if b is not None else basis
        if progress is not None:
            progress.update(1, note=spec.name)
    if rgb is None:
        raise UserError("no frames: the worlds have no routes to render")
    kinds = {k: drift.evaluate_cells(drift.Cells.concat(v), basis=basis) for k, v in by_kind.items()}
    return {"backbone": backbone.name, "signature": backbone.signature, "kinds": kinds,
            "ms_per_prediction": ms_per_prediction(backbone, rgb), "worlds": worlds}


def _f(x, digits=3) -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{digits}f}"


def format_table(res: dict) -> str:
    bands = [drift.band_name(b) for b in drift.BANDS]
    head = ["kind", "probe 0-3", *[f"probe {b}" for b in bands], "ratio 4-6", "conf 4-6", "conf 6-10",
            "HDR.25 4-6", "HDR.25 6-10"]
    rows = []
    for kind, r in res["kinds"].items():
        pb = r["probe"].get("bands", {})
        hb = r["head"].get("bands", {})
        rows.append([kind, _f(pb.get("0-3", {}).get("accuracy")), *[_f(pb.get(b, {}).get("accuracy")) for b in bands],
                     _f(r["probe_ratio_4_6"]), _f(r["confusion_4_6"]), _f(r["confusion_6_10"]),
                     _f(hb.get("4-6", {}).get("hdr_0.25")), _f(hb.get("6-10", {}).get("hdr_0.25"))])
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
    line = lambda cells: "| " + " | ".join(c.ljust(w) for c, w in zip(cells, widths)) + " |"  # noqa: E731
    out = [f"backbone {res['backbone']} ({res['signature']}); a prediction at 240x424: {res['ms_per_prediction']:.1f} ms",
           line(head), "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
    out += [line(r) for r in rows]
    return "\n".join(out)


def _cmd_eval_features(args) -> int:
    from ..progress import Progress
    from .backbone import get_backbone

    if args.frames < 4:
        raise UserError("--frames must be at least 4 (every other frame fits the probe)")
    specs = world_specs(args)
    backbone = get_backbone(args.backbone, weights=args.backbone_weights)
    with Progress(len(specs), "worlds", unit="world") as bar:
        res = evaluate(specs, backbone, args.frames, args.renderer, progress=bar)
    print(format_table(res))
    if args.json:
        p = Path(args.json)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(res, indent=1, default=float) + "\n")
        print(f"wrote {p}")
    return 0
