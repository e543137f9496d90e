"""`chungus-bullet worlds generate|preview`: procedural worlds and their previews."""
from __future__ import annotations

import argparse
import time
from pathlib import Path

from ..errors import UserError


def register(subparsers) -> None:
    worlds = subparsers.add_parser("worlds", help="generate world specs and preview them")
    sub = worlds.add_subparsers(dest="worlds_command", metavar="ACTION")
    worlds.set_defaults(func=lambda args: (worlds.print_help(), 2)[1])

    gen = sub.add_parser("generate", help="generate a checked world spec (JSON) from a kind and a seed")
    gen.add_argument("--kind", required=True, help="forest | warehouse | lot | dark_lot")
    gen.add_argument("--seed", type=int, default=0, help="non-negative integer (default 0)")
    gen.add_argument("-o", "--output", required=True, help="output .json path")
    gen.set_defaults(func=cmd_generate)

    prev = sub.add_parser("preview", help="top-down map and task start views of a world")
    prev.add_argument("world", help="world spec .json")
    prev.add_argument("-o", "--output", required=True, help="output folder for the PNGs")
    prev.add_argument("--no-views", action="store_true", help="only the top-down map (no rendering)")
    prev.set_defaults(func=cmd_preview)


def cmd_generate(args: argparse.Namespace) -> int:
    from .generate import GENERATED_KINDS, generate_world
    from .worldspec import save_world

    if args.kind not in GENERATED_KINDS:
        raise UserError(f"unknown world kind {args.kind!r} (known: {', '.join(GENERATED_KINDS)})")
    if args.seed < 0:
        raise UserError(f"--seed must be a non-negative integer, got {args.seed}")
    out = Path(args.output)
    if out.is_dir():
        raise UserError(f"{out} is a folder, expected a .json file path")
    t0 = time.perf_counter()
    spec, checks = generate_world(args.kind, args.seed, return_checks=True)
    try:
        save_world(spec, out)
    except OSError as exc:
        raise UserError(f"cannot write {out}: {exc.strerror or exc}") from None
    dt = time.perf_counter() - t0
    print(f"wrote {out}: {spec.kind}, seed {spec.seed}, {len(spec.objects)} objects, "
          f"{len(spec.meshes)} meshes ({dt:.2f} s)")
    for task, c in zip(spec.tasks, checks):
        print(f"  task {task.name}: {task.length():.1f} m straight, {len(task.waypoints)} waypoint(s), "
              f"route {c.route_length:.1f} m; straight line hits {', '.join(sorted(set(c.straight_hits)))}")
    return 0


def cmd_preview(args: argparse.Namespace) -> int:
    from .preview import write_preview
    from .worldspec import load_world

    spec = load_world(args.world)
    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise UserError(f"{out} exists and is not a folder")
    try:
        files = write_preview(spec, out, views=not args.no_views)
    except OSError as exc:
        raise UserError(f"cannot write to {out}: {exc.strerror or exc}") from None
    for f in files:
        print(f"wrote {f}")
    return 0
