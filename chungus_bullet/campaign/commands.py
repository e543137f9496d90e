"""`chungus-bullet campaign`: the paper's tables, each by one command, resumable, on a process
pool or a Ray cluster.

    chungus-bullet campaign navigation -o runs/table1                     # Table I: 5 rows x 5 tasks x seeds 0-9
    chungus-bullet campaign ablation --seeds 0-9 --workers 2 -o runs/table3
    chungus-bullet campaign navigation --backend ray --address auto -o /shared/table1
    chungus-bullet campaign navigation --report -o runs/table1            # tables from what is there
    chungus-bullet campaign novelty -o runs/table2 [--images 4858 --dataset-seed 7]
    chungus-bullet campaign compare runs/default runs/paper-config        # paired on the same seeds
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from ..errors import UserError
from . import plan as P

KINDS = ("navigation", "ablation", "novelty", "hdr", "compare")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "campaign", help="the paper's tables (navigation, ablation, novelty, hdr) on a process pool or Ray",
        description="Run a campaign of episodes (or the dataset tables) and write table.md, table.csv, figure.png "
                    "and results.jsonl to -o. Finished episodes are reused; an interrupted campaign continues.")
    p.add_argument("kind", choices=KINDS, help="which table (compare: two campaign folders, paired on their seeds)")
    p.add_argument("folders", nargs="*", metavar="DIR", help="compare: the two campaign folders A B")
    p.add_argument("-o", "--out", default=None, metavar="DIR", help="the campaign folder (results.jsonl, episodes/, tables)")
    p.add_argument("--seeds", nargs="+", default=None, help="episode seeds (default 0-9; e.g. 0-4 7)")
    p.add_argument("--tasks", nargs="+", default=None, metavar="WORLD:TASK",
                   help="tasks (default: navigation every preset task, ablation lot:lot warehouse:warehouse)")
    p.add_argument("--methods", nargs="+", default=None, metavar="ROW",
                   help="table rows: navigation " + " ".join(P.NAVIGATION_ROWS) + "; ablation " + " ".join(P.ABLATION_ROWS))
    p.add_argument("--config", default=None, metavar="FILE", help="a TOML config laid under every row (as for `run`)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="set one config key for every row (repeatable)")
    p.add_argument("--workers", type=int, default=None, help="parallel episodes (default: the CPUs)")
    p.add_argument("--backend", default="local", choices=("local", "ray"), help="process pool or Ray tasks")
    p.add_argument("--address", default=None, help="ray: a running cluster (auto, or HOST:PORT); default: start one here")
    p.add_argument("--report", action="store_true", help="rebuild the outputs from results.jsonl; run nothing "
                   "(rows, tasks, seeds and config as the folder's campaign.json says, unless given)")
    p.add_argument("--rerun", action="store_true", help="run the chosen rows again even where they are finished "
                   "(a job is keyed by its config, not the code: after a change that alters their episodes)")
    p.add_argument("--images", type=int, default=4858, help="novelty / hdr: dataset images (default 4858, the paper's)")
    p.add_argument("--dataset-seed", type=int, default=7, help="novelty / hdr: the dataset's seed (default 7: not "
                   "the seed the shipped heads were trained on)")
    p.add_argument("--backbone", default="auto", help="novelty / hdr: feature backbone (default auto)")
    p.set_defaults(func=cmd_campaign)


def _tasks(args, default):
    if not args.tasks:
        return list(default)
    out = []
    for t in args.tasks:
        world, sep, task = t.partition(":")
        if not sep or not world or not task:
            raise UserError(f"--tasks {t}: expected WORLD:TASK, e.g. dark_lot:dark_lot_star")
        out.append((world, task))
    return out


def _as_recorded(args, root: Path) -> None:
    """--report: what the command line leaves out comes from the campaign.json the last run wrote."""
    path = root / "campaign.json"
    if not path.is_file():
        return
    try:
        saved = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise UserError(f"{path}: unreadable ({e}); give --methods, --tasks and --seeds") from None
    if saved.get("kind") != args.kind:
        raise UserError(f"{root}: holds a {saved.get('kind')} campaign, not {args.kind}")
    if not args.methods:
        args.methods = list(saved.get("rows") or []) or None
    if not args.tasks:
        args.tasks = [f"{w}:{t}" for w, t in saved.get("tasks") or []] or None
    if args.seeds is None:
        args.seeds = [str(s) for s in saved.get("seeds") or []] or None
    if args.config is None and not args.overrides:
        args.config, args.overrides = saved.get("config"), list(saved.get("set") or [])


def _record(root: Path, spec: dict) -> dict:
    """Write campaign.json for a run: what this run asks, added to what the folder already records
    when that is the same kind of campaign under the same config (a run of a few rows or seeds, or a
    --rerun of one row, leaves the rest of the table in the folder's report); returns what it wrote."""
    path = root / "campaign.json"
    try:
        saved = json.loads(path.read_text()) if path.is_file() else {}
    except (OSError, ValueError):
        saved = {}
    if all(saved.get(k) == spec[k] for k in ("kind", "config")) and list(saved.get("set") or []) == spec["set"]:
        def union(a, b):
            return list(a) + [x for x in b if x not in a]

        spec = {**spec, "rows": union(saved.get("rows") or [], spec["rows"]),
                "tasks": union([tuple(t) for t in saved.get("tasks") or []], spec["tasks"]),
                "seeds": sorted(set(saved.get("seeds") or []) | set(spec["seeds"]))}
    path.write_text(json.dumps(spec, indent=1) + "\n")
    return spec


def cmd_campaign(args: argparse.Namespace) -> int:
    if args.kind == "compare":
        return _compare(args)
    if args.out is None:
        raise UserError("campaign: -o DIR is needed (the campaign folder)")
    if args.folders:
        raise UserError(f"campaign {args.kind}: unexpected {' '.join(args.folders)} (folders are for compare)")
    root = Path(args.out).resolve()
    if root.exists() and not root.is_dir():
        raise UserError(f"-o {args.out}: exists and is not a folder")
    root.mkdir(parents=True, exist_ok=True)
    if args.kind in ("novelty", "hdr"):
        return _dataset_table(args, root)
    from ..run.config import load_config
    from ..sim.presets import preset_tasks
    from .runner import ResultsLog, run_jobs

    if args.report:
        if args.rerun:
            raise UserError("campaign: --report runs nothing; --rerun runs again: give one of them")
        _as_recorded(args, root)
    base = load_config(args.config, args.overrides)
    if args.kind == "navigation":
        rows, default, tasks = P.NAVIGATION_ROWS, P.NAVIGATION_DEFAULT, _tasks(args, preset_tasks())
    else:
        rows, default, tasks = P.ABLATION_ROWS, P.ABLATION_DEFAULT, _tasks(args, P.ABLATION_TASKS)
        base = base.updated({"method": "chungus"})
    names = args.methods or list(default)
    bad = [n for n in names if n not in rows]
    if bad:
        raise UserError(f"--methods {' '.join(bad)}: unknown for {args.kind}; choose from {' '.join(rows)}")
    seeds = P.parse_seeds(args.seeds or ["0-9"])
    jobs = P.plan(rows, names, tasks, seeds, base, str(root))
    if args.report:
        results = ResultsLog(root).load()
    else:
        spec = _record(root, {"kind": args.kind, "rows": names, "tasks": [tuple(t) for t in tasks], "seeds": seeds,
                              "config": args.config, "set": list(args.overrides)})
        from .backends import make_backend

        backend = make_backend(args.backend, args.workers, args.address)
        t0 = time.perf_counter()
        print(f"campaign {args.kind}: {len(jobs)} episodes ({len(names)} rows x {len(tasks)} tasks x {len(seeds)} seeds) "
              f"-> {root}", file=sys.stderr)
        try:
            results = run_jobs(jobs, backend, root, rerun=args.rerun)
        except KeyboardInterrupt:
            done = sum(1 for r in ResultsLog(root).load().values() if r.get("error") is None)
            print(f"interrupted: {done} episodes are in {root / 'results.jsonl'}; the same command continues",
                  file=sys.stderr)
            return 130
        print(f"({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
        names, tasks, seeds = spec["rows"], spec["tasks"], spec["seeds"]      # the report: the whole folder
        jobs = P.plan(rows, names, tasks, seeds, base, str(root))
    return _write_report(args, root, rows, names, tasks, seeds, jobs, results)


def _write_report(args, root: Path, rows, names, tasks, seeds, jobs, results) -> int:
    """table.md, table.csv and figure.png of the folder's jobs from the finished episodes."""
    from .report import ablation_table, code_versions, environments, figure, navigation_table, to_csv

    # each job's episode under the job's own row: a finished episode is reused by key from whatever
    # campaign made it (Table III's Smart rows are Table I's CHUNGUS episodes, recorded as "CHUNGUS a=1")
    mine = {f"{j.key}/{j.row}": {**results[j.key], "row": j.row, "world": j.world, "task": j.task}
            for j in jobs if j.key in results}
    labels = [rows[n][0] for n in names]
    table, records = (navigation_table(mine, labels, tasks) if args.kind == "navigation"
                      else ablation_table(mine, labels, tasks))
    errors = sum(1 for r in mine.values() if r.get("error"))
    head = (f"{args.kind} campaign: seeds {seeds[0]}-{seeds[-1]} ({len(seeds)}), {len(mine)} of {len(jobs)} episodes"
            + (f", {errors} errors" if errors else "") + "; success with its 95% Wilson interval; time = driving + "
            "labelling + retraining, median over successes"
            + (" (labelling in parentheses)" if args.kind == "navigation" else ""))
    envs, codes = environments(mine), code_versions(mine)
    text = "\n".join([head, "", table, ""] + [f"environment: {e}" for e in envs]
                     + (["(episodes made on different machines or installs: not comparable one to one)"]
                        if len(envs) > 1 else [])
                     + [f"code: {c} ({n} episodes)" if len(codes) > 1 else f"code: {c}" for c, n in codes.items()]
                     + (["(episodes made by different code: a job is keyed by its config, not the code, so an episode "
                         "finished before a change is reused after it; move the rows a change touches to a new folder)"]
                        if len(codes) > 1 else []))
    (root / "table.md").write_text(text + "\n")
    (root / "table.csv").write_text(to_csv(records))
    fig = figure(records, root / "figure.png", f"{args.kind}: success per task, ours (bars) and the paper's (dots)")
    print(text)
    print(f"wrote {root / 'table.md'}, {root / 'table.csv'}" + (f", {fig}" if fig else ""))
    missing = len(jobs) - len(mine)
    if missing:
        print(f"({missing} episodes of the folder's table not run yet: "
              + ("run without --report)" if args.report else "run the campaign with those rows and seeds)"),
              file=sys.stderr)
    return 0


def _dataset_table(args, root: Path) -> int:
    from . import datasets

    if args.images < 8:
        raise UserError(f"--images must be >= 8, got {args.images}")
    if args.report:
        name = f"{args.kind}.json"
        if not (root / name).is_file():
            raise UserError(f"{root}: no {name} yet; run without --report")
    fn = datasets.novelty if args.kind == "novelty" else datasets.hdr
    table, _ = fn(root, args.images, args.dataset_seed, args.backbone,
                  log=lambda m: print(m, file=sys.stderr))
    (root / f"table_{args.kind}.md").write_text(table + "\n")
    print(table)
    print(f"wrote {root / f'table_{args.kind}.md'}, {root / (args.kind + '.json')}")
    return 0


def _compare(args) -> int:
    from .report import compare
    from .runner import ResultsLog

    if len(args.folders) != 2:
        raise UserError("campaign compare A B: give two campaign folders")
    a, b = (Path(f) for f in args.folders)
    for f in (a, b):
        if not (f / "results.jsonl").is_file():
            raise UserError(f"{f}: not a campaign folder (no results.jsonl)")
    text = compare(ResultsLog(a).load(), ResultsLog(b).load(), str(a), str(b))
    print(text)
    return 0
