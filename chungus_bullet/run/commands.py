"""`chungus-bullet run`: one navigation episode, the project's main command.

    chungus-bullet run                                  # lot task, CHUNGUS, terminal annotator (oracle when
                                                        # stdin is not a terminal), output in runs/<time>-...
    chungus-bullet run --method lidar --world forest --seed 3 -o out/forest-lidar
    chungus-bullet run --config configs/paper.toml --set hil.alpha=2 --set mppi.num_samples=2048
    chungus-bullet run --print-config                   # the resolved config tree as TOML
    chungus-bullet run --resume runs/20261212-201500-lot-chungus-s0   # continue a labelling session

Every setting is in the config tree (run/config.py); the flags below are the everyday ones and
override `--config`; `--set key=value` overrides both.
"""
from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

from ..errors import UserError
from ..hil.selection import STRATEGIES
from ..nav.methods import METHODS, MethodName
from .config import BACKBONE_CHOICES, load_config, to_toml

# everyday flag -> config key
FLAG_KEYS = {"world": "world", "task": "task", "method": "method", "annotator": "hil.annotator",
             "alpha": "hil.alpha", "selection": "hil.selection", "seed": "seed",
             "backbone": "perception.backbone", "video": "output.video", "out": "output.dir",
             "show_image": "output.show_image", "ascii": "output.ascii"}


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "run", help="run one navigation episode (default: the lot task with CHUNGUS)",
        description="Drive the Jackal through a world's task with one method and write result.json and "
                    "trajectory.png (episode.mp4 with --video) to the output folder. Every setting is a key "
                    "of the config tree: see --print-config, set them with --config FILE and --set KEY=VALUE.")
    p.add_argument("--world", default=None,
                   help="preset (forest | warehouse | lot | dark_lot) or a world .json file (default: lot)")
    p.add_argument("--task", default=None,
                   help="task name in the world (default: its first task); without --world, the preset that has it")
    p.add_argument("--method", default=None, choices=METHODS, help="perception method (default: chungus)")
    p.add_argument("--annotator", default=None, metavar="WHO",
                   help="who answers label requests: terminal | oracle | replay | package.module:ClassName (your "
                        "own class); default auto: terminal when stdin is a terminal, else oracle")
    p.add_argument("--alpha", type=float, default=None, help="novelty threshold mu + alpha*sigma (default: 1)")
    p.add_argument("--selection", default=None, choices=STRATEGIES, help="pixel selection (default: smart)")
    p.add_argument("--seed", type=int, default=None, help="seed of the episode (default: 0)")
    p.add_argument("--backbone", default=None, choices=BACKBONE_CHOICES,
                   help="feature backbone (default auto: DINOv2 if its weights are present, else embedded-geo)")
    p.add_argument("--video", action="store_true", default=None, help="also write episode.mp4")
    p.add_argument("--show-image", default=None, metavar="PNG",
                   help="terminal annotator: also write every prompt as a full-size PNG (view it in an image viewer)")
    p.add_argument("--ascii", action="store_true", default=None, help="terminal annotator: plain ASCII drawing")
    p.add_argument("--resume", default=None, metavar="DIR",
                   help="continue the labelling session of an earlier run folder (or session folder)")
    p.add_argument("-o", "--out", default=None, metavar="OUT",
                   help="output folder (default: runs/<time>-<world>-<method>-s<seed>)")
    p.add_argument("--config", default=None, metavar="FILE", help="a TOML config (configs/default.toml, configs/paper.toml)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="set one config key, e.g. --set hil.alpha=2 --set limits.timeout_s=120 (repeatable)")
    p.add_argument("--print-config", action="store_true", help="print the resolved config as TOML and exit")
    p.set_defaults(func=cmd_run)


def _resume_paths(resume: str) -> tuple[Path, Path]:
    """(run folder, session folder) of --resume DIR."""
    d = Path(resume)
    if (d / "session.json").exists():
        return d.parent if d.name == "session" else d, d
    if (d / "session" / "session.json").exists():
        return d, d / "session"
    raise UserError(f"--resume {resume}: not a run folder with a session (no session.json)")


def resolve_args(args: argparse.Namespace):
    """(RunConfig, session folder or None) from the flags, the config file and the overrides; on
    --resume, laid over the config the session's run recorded (so a resume after a kill, with no
    printed command, goes on with the same settings)."""
    flags = [(key, getattr(args, name)) for name, key in FLAG_KEYS.items() if getattr(args, name) is not None]
    if not args.resume:
        cfg = load_config(args.config, [*flags, *args.overrides])
        if args.world is None and cfg.task is not None and cfg.world == "lot":
            from ..sim.presets import preset_for_task

            found = preset_for_task(cfg.task)              # `--task dark_lot_star`: the preset that has it
            if found is not None:
                cfg = cfg.updated({"world": found})
        return cfg, None
    from ..hil.session import session_kind
    from ..sim.presets import PRESETS

    run_dir, session = _resume_paths(args.resume)
    try:
        meta = json.loads((session / "session.json").read_text()).get("config", {})
    except (OSError, ValueError):
        raise UserError(f"--resume {args.resume}: unreadable {session / 'session.json'}") from None
    if session_kind(meta) != "run":              # told apart before anything is written
        raise UserError(f"--resume {args.resume}: a `label` session of {meta.get('source')!r}, not a run's; "
                        f"continue it with `chungus-bullet label --resume {session}`")
    base = meta.get("run_config")
    if isinstance(base, dict):
        base = {k: v for k, v in base.items() if k != "output"} | {
            "output": {k: v for k, v in base.get("output", {}).items() if k != "dir"}}
    cfg = load_config(args.config, [*flags, *args.overrides], base=base if isinstance(base, dict) else None)
    if not MethodName(cfg.method).learns_from_a_person:
        raise UserError("--resume continues a CHUNGUS labelling session; use it with --method chungus")
    for key, val in (("seed", cfg.seed), ("alpha", cfg.hil.alpha), ("selection", cfg.hil.selection)):
        if key in meta and meta[key] != val:
            raise UserError(f"--resume {args.resume}: the session used {key} {meta[key]}, not {val}")
    extra = {"output.dir": args.out or str(run_dir)}
    if args.world is None and args.task is None and meta.get("world") in PRESETS:
        extra["world"] = meta["world"]           # the session's own world and task, unless given
    if args.task is None and meta.get("task"):
        extra["task"] = meta["task"]
    elif args.task is None and (run_dir / "result.json").is_file():
        try:
            extra["task"] = json.loads((run_dir / "result.json").read_text()).get("task")
        except (OSError, ValueError):
            pass
    return cfg.updated(extra), session


def resume_command(args: argparse.Namespace, cfg, out: str) -> list[str]:
    """The `run --resume` command that continues `out`: every option the user gave, as given
    (the annotator, --show-image, --ascii, the config file and overrides, ...), -o aside."""
    from ..sim.presets import PRESETS

    prog = sys.argv[0] if Path(sys.argv[0]).name == "chungus-bullet" else "chungus-bullet"   # as launched
    again = [prog, "run", "--resume", str(out)]
    if args.world is None and cfg.world not in PRESETS:
        again += ["--world", str(cfg.world)]
    for name in FLAG_KEYS:
        val = getattr(args, name, None)
        if name == "out" or val is None or val is False:
            continue
        flag = "--" + name.replace("_", "-")
        if val is True:
            again.append(flag)
        else:
            again += [flag, f"{val:g}" if isinstance(val, float) else str(val)]
    if args.config:
        again += ["--config", args.config]
    for item in args.overrides:
        again += ["--set", item]
    return again


def cmd_run(args: argparse.Namespace) -> int:
    from ..sim.presets import resolve_world
    from .episode import check_output_dir, run_episode
    from .factory import resolve_annotator

    cfg, session = resolve_args(args)
    if args.print_config:
        sys.stdout.write(to_toml(cfg))
        return 0
    if cfg.output.dir is not None and Path(cfg.output.dir).exists() and not Path(cfg.output.dir).is_dir():
        raise UserError(f"-o {cfg.output.dir}: exists and is not a folder")
    spec = resolve_world(cfg.world)
    recorded = (json.loads((session / "session.json").read_text()).get("config", {}).get("world")
                if session is not None else None)
    if recorded not in (None, spec.name):              # (a world file is compared by its name)
        raise UserError(f"--resume {args.resume}: the session was recorded in world {recorded}, not {spec.name}; "
                        f"pass the world it ran in with --world")
    task = spec.task(cfg.task)
    if MethodName(cfg.method).learns_from_a_person and cfg.hil.annotator == "auto":
        who = resolve_annotator("auto")
        if who == "oracle":
            print("stdin is not a terminal: using the scripted oracle annotator "
                  "(--annotator terminal to label by hand)", file=sys.stderr)
        cfg = cfg.updated({"hil.annotator": who})
    out = cfg.output.dir
    if out is None:
        out = str(Path("runs") / f"{time.strftime('%Y%m%d-%H%M%S')}-{spec.name}-{cfg.method}-s{cfg.seed}")
        cfg = cfg.updated({"output.dir": out})
    check_output_dir(out, resume=session is not None)
    from .snapshot import DriveSnapshot

    if session is not None and DriveSnapshot(session).exists():
        print("resuming: the drive goes on from where it stopped (result.json will hold the whole episode)",
              file=sys.stderr)
    elif session is not None and (Path(out) / "result.json").is_file():
        k = 1
        while (Path(out) / f"result.{k}.json").exists():
            k += 1
        (Path(out) / "result.json").rename(Path(out) / f"result.{k}.json")
        print(f"resuming: the episode had ended (or its session has no drive snapshot), so the drive starts "
              f"again at the task's start with every image the session labelled (the earlier result is kept "
              f"as {Path(out) / f'result.{k}.json'})", file=sys.stderr)
    annotator = None
    # a user's class: loaded before anything runs
    if MethodName(cfg.method).learns_from_a_person and ":" in cfg.hil.annotator:
        from ..hil.annotators import load_annotator
        from ..seeding import SeedTree

        annotator = load_annotator(cfg.hil.annotator, SeedTree(cfg.seed).int_seed("annotator"))
    who = (f", annotator {cfg.hil.annotator}, alpha {cfg.hil.alpha:g}, selection {cfg.hil.selection}"
           if MethodName(cfg.method).learns_from_a_person else "")
    print(f"run: world {spec.name}, task {task.name} ({task.length():.0f} m, {len(task.waypoints)} waypoint(s)), "
          f"method {cfg.method}{who}, seed {cfg.seed} -> {out}", file=sys.stderr)
    result = run_episode(cfg, spec, resume=str(session) if session else None, annotator=annotator)
    print(result.summary())
    wrote = [Path(out) / "result.json", Path(out) / "trajectory.png"]
    if cfg.output.video:
        wrote.append(Path(out) / "episode.mp4")
    if cfg.output.record_novelty and MethodName(cfg.method).learns_from_a_person:
        wrote.append(Path(out) / "novelty.npz")
    print("wrote " + ", ".join(str(p) for p in wrote))
    if result.outcome == "quit" and not MethodName(cfg.method).learns_from_a_person:     # Ctrl-C: nothing to resume
        print("interrupted: result.json and trajectory.png hold the drive so far", file=sys.stderr)
        return 130
    if result.outcome in ("quit", "error"):   # quit: the user's choice, not a failure; say how to go on
        again = resume_command(args, cfg, out)
        print(f"every label so far is saved in {Path(out) / 'session'}; continue with: {shlex.join(again)}")
        if result.outcome == "error":
            print(f"error: {result.failure_reason}", file=sys.stderr)
            return 2
        return 0
    return 0 if result.success else 1
