"""Navigation table (the paper's Table I): success per method per preset task over seeds.

    .venv/bin/python tools/bench_nav.py                                  # all methods, all 5 tasks, seeds 0-9
    .venv/bin/python tools/bench_nav.py --methods blind lidar --seeds 0 1 2
    .venv/bin/python tools/bench_nav.py --tasks lot:lot forest:forest --methods chungus --seeds 0-4 \
        --config configs/paper.toml --set hil.alpha=2

Every episode's settings come from the config tree (run/config.py): the defaults, `--config FILE`
and `--set key=value`, as for `chungus-bullet run`; the annotator is the scripted oracle. Each
episode writes its folder under --out, <world>-<task>/<method>[,<the config's difference from the
defaults>]/seed<N> (result.json, trajectory.png); the table is printed and saved as
<out>/table.md and <out>/results.json (no trajectories). Episodes already done in --out are reused,
so an interrupted bench continues where it stopped; a reused episode must have run with the config
asked for (result.json records it in full), otherwise the bench stops with a one-line error.
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

STAGES = ("render", "perception", "mapping", "control", "physics")


def parse_seeds(items: list[str]) -> list[int]:
    out = []
    for it in items:
        try:
            if "-" in it:
                a, b = it.split("-", 1)
                out.extend(range(int(a), int(b) + 1))
            else:
                out.append(int(it))
        except ValueError:
            raise SystemExit(f"bench_nav: error: --seeds {it}: expected N or N-M") from None
    return out


def median(xs):
    xs = sorted(xs)
    if not xs:
        return float("nan")
    n = len(xs)
    return xs[n // 2] if n % 2 else 0.5 * (xs[n // 2 - 1] + xs[n // 2])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--methods", nargs="+", default=["blind", "lidar", "chungus", "big-chungus"])
    ap.add_argument("--tasks", nargs="+", default=None, help="world:task (default: every preset task)")
    ap.add_argument("--seeds", nargs="+", default=["0-9"])
    ap.add_argument("--config", default=None, metavar="FILE", help="a TOML config (as for `run`)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="set one config key (repeatable), e.g. --set hil.alpha=2")
    ap.add_argument("--out", default="runs/bench_nav")
    ap.add_argument("--fresh", action="store_true", help="rerun episodes already in --out")
    ap.add_argument("--report", action="store_true",
                    help="only tabulate the episodes already in --out (run nothing; missing ones are left out)")
    args = ap.parse_args()

    from chungus_bullet.errors import UserError
    from chungus_bullet.run import run_episode
    from chungus_bullet.run.config import load_config, mismatch, tag
    from chungus_bullet.sim.presets import preset_tasks, resolve_world

    base = load_config(args.config, args.overrides)
    tasks = [tuple(t.split(":", 1)) for t in args.tasks] if args.tasks else preset_tasks()
    if any(len(t) != 2 for t in tasks):
        raise UserError("--tasks: give world:task pairs, e.g. lot:lot dark_lot:dark_lot_star")
    seeds = parse_seeds(args.seeds)
    out = Path(args.out)
    rows, labels, specs = [], {}, {}
    t_all = time.perf_counter()
    for world, task in tasks:
        specs.setdefault(world, resolve_world(world))
        for method in args.methods:
            cfg0 = base.updated({"world": world, "task": task, "method": method, "hil.annotator": "oracle",
                                 "output.status": False})
            # the folder and the table name what differs from the defaults and applies to the method
            skip = ["world", "task", "method", "seed", "hil.annotator"]
            skip += [] if method == "chungus" else ["hil."]
            skip += ["perception."] if method in ("blind", "lidar") else []
            label = tag(cfg0, skip)
            labels[method] = f"{method} {label}" if label else method
            for seed in seeds:
                d = out / f"{world}-{task}" / (f"{method},{label}" if label else method) / f"seed{seed}"
                cfg = cfg0.updated({"seed": seed, "output.dir": str(d)})
                if (d / "result.json").exists() and not args.fresh:
                    r = json.loads((d / "result.json").read_text())
                    diff = mismatch(r.get("config"), cfg)
                    if diff:
                        raise UserError(f"{d} holds an episode run with another config ({'; '.join(diff)}): "
                                        "pass --fresh to rerun it, or use another --out")
                elif args.report:
                    continue
                else:
                    if (d / "session").exists():
                        shutil.rmtree(d / "session")
                    t0 = time.perf_counter()
                    res = run_episode(cfg, specs[world])
                    print(f"[{time.perf_counter() - t0:6.0f} s] {res.summary()}", flush=True)
                    r = json.loads((d / "result.json").read_text())
                r.pop("trajectory", None)
                rows.append(r)

    lines = ["| task | method | success | median time s (succ.) | median labelling s | median images | "
             "median RTF | failures |", "|---|---|---|---|---|---|---|---|"]
    for world, task in tasks:
        for method in args.methods:
            rs = [r for r in rows if r["world"] == specs[world].name and r["task"] == task and r["method"] == method]
            if not rs:
                continue
            ok = [r for r in rs if r["success"]]
            fails = {}
            for r in rs:
                if not r["success"]:
                    key = r["failure_reason"] or r["outcome"]
                    fails[key] = fails.get(key, 0) + 1
            name = labels[method]
            if method in ("chungus", "big-chungus"):
                name += " (" + ", ".join(sorted({str(r.get("backbone")) for r in rs})) + ")"
            lines.append(
                f"| {task} | {name} | {len(ok)}/{len(rs)} | {median([r['elapsed_s'] for r in ok]):.1f} | "
                + (f"{median([r['labelling_time_s'] for r in ok]):.1f} | {median([r['images_annotated'] for r in rs]):.0f} | "
                   if method == "chungus" else "- | - | ")
                + f"{median([r['real_time_factor'] for r in rs]):.2f} | "
                + ("; ".join(f"{k} x{v}" for k, v in sorted(fails.items(), key=lambda kv: -kv[1])) or "-") + " |")
    lines.append("")
    lines.append("| method | " + " | ".join(f"{s} ms/tick" for s in STAGES) + " | total ms/tick | ticks |")
    lines.append("|---|" + "---|" * (len(STAGES) + 2))
    for method in args.methods:
        rs = [r for r in rows if r["method"] == method]
        if not rs:
            continue
        ticks = sum(r["ticks"] for r in rs)
        per = {s: sum(r["stage_ms_per_tick"][s] * r["ticks"] for r in rs) / max(ticks, 1) for s in STAGES}
        lines.append(f"| {method} | " + " | ".join(f"{per[s]:.1f}" for s in STAGES)
                     + f" | {sum(per.values()):.1f} | {ticks} |")
    envs = sorted({r.get("environment") or "not recorded" for r in rows})
    lines += [""] + [f"environment: {e}" for e in envs]
    if len(envs) > 1:
        lines.append("(episodes made on different machines or installs: not comparable one to one)")
    table = "\n".join(lines)
    print(table)
    out.mkdir(parents=True, exist_ok=True)
    (out / "table.md").write_text(table + "\n")
    (out / "results.json").write_text(json.dumps(rows, indent=1) + "\n")
    print(f"({len(rows)} episodes, {time.perf_counter() - t_all:.0f} s; seeds {seeds})")
    return 0


if __name__ == "__main__":
    from chungus_bullet.errors import UserError as _UserError
    try:
        sys.exit(main())
    except _UserError as e:
        print(f"bench_nav: error: {e}", file=sys.stderr)
        sys.exit(2)
