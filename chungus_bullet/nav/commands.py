"""`chungus-bullet run`: one navigation episode, the project's main command.

    chungus-bullet run                                  # lot task, CHUNGUS, terminal annotator (oracle when
                                                        # stdin is not a terminal), output in runs/<time>-...
    chungus-bullet run --method lidar --world forest --seed 3 -o out/forest-lidar
    chungus-bullet run --annotator oracle --video
    chungus-bullet run --resume runs/20261212-201500-lot-chungus-s0   # continue a labelling session
"""
from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

from ..errors import UserError
from ..hil.loop import HilConfig
from ..perception.backbone import BACKBONES
from .elevation import MapConfig
from .methods import METHODS

SELECTIONS = ("random", "smart", "smart-both", "manual")
ANNOTATORS = ("terminal", "oracle", "replay")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "run", help="run one navigation episode (default: the lot task with CHUNGUS)",
        description="Drive the Jackal through a world's task with one method and write result.json, "
                    "trajectory.png (and episode.mp4 with --video) to the output folder.")
    p.add_argument("--world", default=None,
                   help="preset (forest | warehouse | lot | dark_lot) or a world .json file (default: lot)")
    p.add_argument("--task", default=None,
                   help="task name in the world (default: its first task); without --world, the preset that has it "
                        "(forest, warehouse, lot, dark_lot, dark_lot_star)")
    p.add_argument("--method", default="chungus", choices=METHODS, help="perception method (default: chungus)")
    p.add_argument("--annotator", default=None, choices=ANNOTATORS,
                   help="who answers label requests (default: terminal when stdin is a terminal, else oracle)")
    p.add_argument("--alpha", type=float, default=1.0, help="novelty threshold mu + alpha*sigma (default: 1)")
    p.add_argument("--selection", default="smart", choices=SELECTIONS, help="pixel selection (default: smart)")
    p.add_argument("--second-gap", type=int, default=HilConfig.second_gap, metavar="K",
                   help="chungus: the second image is asked K frames after the first (0.3 s each; default: "
                        f"{HilConfig.second_gap}; 1: the very next frame)")
    p.add_argument("--max-images", type=int, default=None, metavar="N",
                   help="chungus: ask at most N images; after that the robot drives on what it has learned "
                        "(default: no cap, as the novelty says)")
    p.add_argument("--ask-when-blocked", action="store_true",
                   help="chungus: also ask when every plan runs into the map's obstacles (default: novelty only)")
    p.add_argument("--ask-unfamiliar", action="store_true",
                   help="chungus: also ask when any near blob unlike every labelled pixel is in view, flat ground "
                        "included (overrides --ask-unfamiliar-raised; default: off)")
    p.add_argument("--ask-unfamiliar-raised", action=argparse.BooleanOptionalAction, default=True,
                   help="chungus: also ask when a near blob unlike every labelled pixel stands up from the ground "
                        "(the depth: a rock, a log, a block; not a lit patch of ground; default: on; "
                        "--no-ask-unfamiliar-raised --no-ask-on-reroute: the paper's novelty-only trigger)")
    p.add_argument("--aim-unfamiliar", action="store_true",
                   help="chungus: a novel ask's first pixel goes on the near blob the head was never taught about, "
                        "when there is one (default: a random pixel, the paper's)")
    p.add_argument("--repredict-map", action="store_true",
                   help="chungus: after each retrain every map cell seen so far takes the new head's value of its "
                        "fused features, not only the cells in view (embedded / embedded-geo)")
    p.add_argument("--light-weighting", action="store_true",
                   help="vision methods: a map reading from a dimmer pixel than the cell's best-lit view weighs less "
                        "(night; default: every reading 0.7)")
    p.add_argument("--shadow-px", type=int, default=MapConfig.shadow_px, metavar="N",
                   help="vision methods: do not fuse pixels within N px of a nearer raised surface in the image "
                        f"(the far side of a curb's or a block's edge, where the prediction bleeds; default: "
                        f"{MapConfig.shadow_px}; 0: off, every pixel is fused)")
    p.add_argument("--ask-on-reroute", action=argparse.BooleanOptionalAction, default=True,
                   help="chungus: also ask when a new view made the route much longer, about what closed the way "
                        "(default: on; --no-ask-on-reroute: novelty only, the paper's trigger)")
    p.add_argument("--ask-on-terrain", action="store_true",
                   help="chungus: also ask when the route ahead crosses ground that looks unlike the ground the robot "
                        "drives onto and the head calls it ground (a puddle, mud; not a paper trigger; default: off)")
    p.add_argument("--ask-on-slip", action=argparse.BooleanOptionalAction, default=False,
                   help="chungus: also ask when the wheels slip (under 0.6 of the commanded speed achieved), about "
                        "that ground in an earlier view (mud, a spill; not a paper trigger; default: off)")
    p.add_argument("--ask-on-step", action="store_true",
                   help="chungus: also ask about a step on the route ahead (the depth sees it) that the map "
                        "calls passable, when the head cannot vouch for it (not a paper trigger; default: off)")
    p.add_argument("--seed", type=int, default=0, help="seed of the episode (default: 0)")
    p.add_argument("--backbone", default="auto", choices=("auto",) + BACKBONES,
                   help="chungus / big-chungus feature backbone (auto: DINOv2 if its weights are present, else embedded-geo)")
    p.add_argument("--renderer", default="auto", choices=("auto", "egl", "tiny"), help="camera renderer")
    p.add_argument("--video", action="store_true", help="also write episode.mp4 (camera | prediction | map)")
    p.add_argument("--record-novelty", action="store_true",
                   help="chungus: also write novelty.npz (every frame's d_new, tau and class token; "
                        "tools/diag_novelty.py replays the trigger over it)")
    p.add_argument("--resume", default=None, metavar="DIR",
                   help="continue the labelling session of an earlier run folder (or session folder)")
    p.add_argument("-o", "--out", default=None, metavar="OUT", help="output folder (default: runs/<time>-<world>-<method>-s<seed>)")
    p.add_argument("--checkpoint", default=None, help="big-chungus head checkpoint (default: train or reuse one)")
    p.add_argument("--replay-file", default=None, help="labels for --annotator replay")
    p.add_argument("--label-noise", type=float, default=0.0, help="oracle label noise probability")
    p.add_argument("--timeout", type=float, default=None, help="driving time limit [s] (default: from the route)")
    p.add_argument("--perception-every", type=int, default=3, help="camera/prediction every n control ticks")
    p.add_argument("--quiet", action="store_true", help="no live status line")
    p.set_defaults(func=cmd_run)


def _resume_paths(resume: str) -> tuple[Path, Path]:
    """(run folder, session folder) of --resume DIR."""
    d = Path(resume)
    if (d / "session.json").exists():
        return d.parent if d.name == "session" else d, d
    if (d / "session" / "session.json").exists():
        return d, d / "session"
    raise UserError(f"--resume {resume}: not a run folder with a session (no session.json)")


def cmd_run(args: argparse.Namespace) -> int:
    from .episode import EpisodeConfig, resolve_world, run_episode

    annotator = args.annotator
    if annotator is None:
        if sys.stdin.isatty() and sys.stdout.isatty():
            annotator = "terminal"
        else:
            annotator = "oracle"
            if args.method == "chungus":
                print("stdin is not a terminal: using the scripted oracle annotator "
                      "(--annotator terminal to label by hand)", file=sys.stderr)
    if args.seed < 0:
        raise UserError(f"--seed must be >= 0, got {args.seed}")
    session = None
    out = args.out
    if args.resume:
        if args.method != "chungus":
            raise UserError("--resume continues a CHUNGUS labelling session; use it with --method chungus")
        run_dir, session = _resume_paths(args.resume)
        out = out or str(run_dir)
        meta = json.loads((session / "session.json").read_text()).get("config", {})
        for key, val in (("seed", args.seed), ("alpha", args.alpha), ("selection", args.selection)):
            if key in meta and meta[key] != val:
                raise UserError(f"--resume {args.resume}: the session used --{key} {meta[key]}, not {val}")
    from .episode import PRESETS

    world, task_name = args.world, args.task
    if args.resume:                                  # the session's own world and task, unless given
        if world is None and task_name is None and meta.get("world") in PRESETS:
            world = meta["world"]
        if task_name is None and (run_dir / "result.json").is_file():
            try:
                task_name = json.loads((run_dir / "result.json").read_text()).get("task")
            except (OSError, ValueError):
                task_name = None
    if world is None and task_name:                  # `--task dark_lot_star`: the preset that has it
        for name in PRESETS:
            if any(t.name == task_name for t in resolve_world(name).tasks):
                world = name
                break
    spec = resolve_world(world)
    if args.resume and meta.get("world") not in (None, spec.name):
        raise UserError(f"--resume {args.resume}: the session was recorded in world {meta['world']}, "
                        f"not {spec.name}; pass the world it ran in with --world")
    task = spec.task(task_name)
    if out is None:
        out = str(Path("runs") / f"{time.strftime('%Y%m%d-%H%M%S')}-{spec.name}-{args.method}-s{args.seed}")
    elif not args.resume and (Path(out) / "session" / "session.json").exists():
        raise UserError(f"{out}: holds a labelling session already; continue it with --resume {out} "
                        f"or choose another -o")
    if args.second_gap < 1:
        raise UserError(f"--second-gap must be an integer >= 1 (frames), got {args.second_gap}")
    cfg = EpisodeConfig(method=args.method, annotator=annotator, alpha=args.alpha, selection=args.selection,
                        second_gap=args.second_gap, seed=args.seed, renderer=args.renderer, video=args.video, checkpoint=args.checkpoint,
                        replay_file=args.replay_file, label_noise=args.label_noise, timeout_s=args.timeout,
                        perception_every=args.perception_every, status=not args.quiet,
                        ask_when_blocked=args.ask_when_blocked, ask_unfamiliar=args.ask_unfamiliar, ask_unfamiliar_raised=args.ask_unfamiliar_raised,
                        aim_unfamiliar=args.aim_unfamiliar, light_weighting=args.light_weighting,
                        repredict_map=args.repredict_map,
                        shadow_px=args.shadow_px, ask_on_reroute=args.ask_on_reroute, ask_on_step=args.ask_on_step,
                        ask_on_terrain=args.ask_on_terrain, ask_on_slip=args.ask_on_slip, backbone=args.backbone,
                        record_novelty=args.record_novelty, max_labels_images=args.max_images)
    who = f", annotator {annotator}, alpha {args.alpha:g}, selection {args.selection}" if args.method == "chungus" else ""
    print(f"run: world {spec.name}, task {task.name} ({task.length():.0f} m, {len(task.waypoints)} waypoint(s)), "
          f"method {args.method}{who}, seed {args.seed} -> {out}", file=sys.stderr)
    result = run_episode(spec, cfg, task=task.name, out=out, resume=str(session) if session else None)
    print(result.summary())
    print(f"wrote {Path(out) / 'result.json'}, {Path(out) / 'trajectory.png'}"
          + (f", {Path(out) / 'episode.mp4'}" if args.video else "")
          + (f", {Path(out) / 'novelty.npz'}" if args.record_novelty and args.method == "chungus" else ""))
    if result.outcome == "quit":            # the user's choice, not a failure: say how to go on
        again = ["chungus-bullet", "run", "--resume", str(out)]
        if world is not None and world not in PRESETS:
            again += ["--world", str(world)]
        for flag, val, default in (("--seed", args.seed, 0), ("--alpha", args.alpha, 1.0),
                                   ("--selection", args.selection, "smart")):
            if val != default:
                again += [flag, f"{val:g}" if isinstance(val, float) else str(val)]
        print(f"every label so far is saved in {Path(out) / 'session'}; continue with: {shlex.join(again)}")
        return 0
    return 0 if result.success else 1
