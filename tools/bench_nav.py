"""Navigation table (DESIGN.md section 7): success per method per preset task over seeds.

    .venv/bin/python tools/bench_nav.py                                  # all methods, all 5 tasks, seeds 0-9
    .venv/bin/python tools/bench_nav.py --methods blind lidar --seeds 0 1 2
    .venv/bin/python tools/bench_nav.py --tasks lot:lot forest:forest --methods chungus --seeds 0-4

Each episode writes its folder under --out (result.json, trajectory.png); the table is printed
and saved as <out>/table.md and <out>/results.json (no trajectories). Episodes already done in
--out (result.json present) are reused, so an interrupted bench continues where it stopped. A
reused episode must have run with the config asked for (EpisodeResult.config; an older result
on what it recorded): otherwise the bench stops with a one-line error instead of tabulating it.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

STAGES = ("render", "perception", "mapping", "control", "physics")


def parse_seeds(items: list[str]) -> list[int]:
    out = []
    for it in items:
        if "-" in it:
            a, b = it.split("-", 1)
            out.extend(range(int(a), int(b) + 1))
        else:
            out.append(int(it))
    return out


def median(xs):
    xs = sorted(xs)
    if not xs:
        return float("nan")
    n = len(xs)
    return xs[n // 2] if n % 2 else 0.5 * (xs[n // 2 - 1] + xs[n // 2])


def option_names(args, method: str) -> list[tuple[str, str]]:
    """(folder tag, table label) of each non-default option that applies to `method`, in the
    order the run folders have always been named (alpha and backbone apart: see main)."""
    chungus, vision = method == "chungus", method not in ("blind", "lidar")
    from chungus_bullet.hil.loop import HilConfig

    opts = [
        (args.project_at_mean and vision, "-mean", " at-mean"),
        (args.ask_unfamiliar and chungus, "-unf", " +unfamiliar"),
        (args.ask_unfamiliar_raised and not args.ask_unfamiliar and chungus, "-unfr", " +unfamiliar-raised"),
        (args.aim_unfamiliar and chungus, "-aim", " +aim"),
        (args.light_weighting and vision, "-light", " +light"),
        (args.repredict_map and chungus, "-rp", " +repredict"),
        (args.shadow_px and vision, f"-sh{args.shadow_px}", f" +shadow {args.shadow_px} px"),
        (args.ask_on_reroute and chungus, "-rr", " +reroute"),
        (args.ask_on_step and chungus, "-step", " +step"),
        (args.ask_on_terrain and chungus, "-ter", " +terrain"),
        (args.ask_on_slip and chungus, "-slip", " +slip"),
        (args.use_dark_pixels and vision, "-dark", " +dark pixels"),
        (args.second_gap != HilConfig.second_gap and chungus, f"-gap{args.second_gap}", f" 2nd image at frame {args.second_gap}"),
        (args.selection != "smart" and chungus, f"-sel{args.selection}", f" {args.selection}"),
        (args.perception_every != 3, f"-pe{args.perception_every}", f" perception every {args.perception_every}"),
        (args.max_label_depth != 6.0 and chungus, f"-depth{args.max_label_depth:g}",
         f" labels within {args.max_label_depth:g} m"),
        (args.no_familiarity_gate and vision, "-nofam", " no familiarity gate"),
        (args.ask_when_blocked and chungus, "-blk", " +blocked"),
        (args.max_images is not None and chungus, f"-max{args.max_images}", f" at most {args.max_images} images"),
        (args.robot_radius is not None, f"-r{args.robot_radius or 0:g}", f" radius {args.robot_radius or 0:g} m"),
        (args.no_refresh and vision, "-norefresh", " no refresh"),
        (bool(args.checkpoint) and method == "big-chungus", f"-ckpt-{Path(args.checkpoint or '').stem}",
         f" {args.checkpoint}"),
    ]
    return [(tag, label) for on, tag, label in opts if on]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--methods", nargs="+", default=["blind", "lidar", "chungus", "big-chungus"])
    ap.add_argument("--tasks", nargs="+", default=None, help="world:task (default: every preset task)")
    ap.add_argument("--seeds", nargs="+", default=["0-9"])
    ap.add_argument("--alpha", type=float, default=1.0)
    ap.add_argument("--selection", default="smart")
    from chungus_bullet.hil.loop import HilConfig
    ap.add_argument("--second-gap", type=int, default=HilConfig.second_gap, metavar="K",
                    help=f"chungus: frames looked at from the first image to the second (default {HilConfig.second_gap}, "
                         "HilConfig's; 1: the next)")
    ap.add_argument("--checkpoint", default=None, help="big-chungus checkpoint (default: the cached/trained one)")
    ap.add_argument("--perception-every", type=int, default=3)
    ap.add_argument("--out", default="runs/bench_nav")
    ap.add_argument("--fresh", action="store_true", help="rerun episodes already in --out")
    ap.add_argument("--report", action="store_true",
                    help="only tabulate the episodes already in --out (run nothing; missing ones are left out)")
    ap.add_argument("--max-label-depth", type=float, default=6.0, help="HiL label pixels within this depth [m]; 0: any")
    ap.add_argument("--no-familiarity-gate", action="store_true", help="ablation: fuse calibrated values uncapped")
    ap.add_argument("--max-images", type=int, default=None, metavar="N",
                    help="chungus: ask at most N images, then drive on what it learned (default: no cap)")
    ap.add_argument("--ask-when-blocked", action="store_true",
                    help="chungus also asks when every plan runs into the map's obstacles (default: novelty only, the paper's trigger)")
    ap.add_argument("--robot-radius", type=float, default=None,
                    help="footprint radius for the map's erosion / LiDAR inflation [m] (default: EpisodeConfig's)")
    ap.add_argument("--backbone", default="auto", help="chungus / big-chungus feature backbone (auto | embedded | embedded-geo | dinov2-vits14)")
    ap.add_argument("--ask-unfamiliar", action="store_true",
                    help="chungus also asks when any near blob unlike every labelled pixel is in view, flat ground "
                         "included (not a paper trigger; overrides --ask-unfamiliar-raised)")
    ap.add_argument("--ask-unfamiliar-raised", action=argparse.BooleanOptionalAction, default=True,
                    help="chungus also asks when a near blob unlike every labelled pixel stands up from the ground "
                         "(the depth: a rock, a log, a block; not a paper trigger; default on; "
                         "--no-ask-unfamiliar-raised: without it)")
    ap.add_argument("--aim-unfamiliar", action="store_true",
                    help="chungus: a novel ask's first pixel goes on the near unfamiliar blob when there is one")
    ap.add_argument("--repredict-map", action="store_true",
                    help="chungus: after each retrain every map cell seen so far takes the new head's value")
    ap.add_argument("--light-weighting", action="store_true",
                    help="vision methods: a map reading from a dimmer pixel than the cell's best-lit view weighs less")
    from chungus_bullet.nav.elevation import MapConfig

    ap.add_argument("--shadow-px", type=int, default=MapConfig.shadow_px, metavar="N",
                    help="vision methods: do not fuse pixels within N px of a nearer raised surface "
                         f"(default: {MapConfig.shadow_px}, MapConfig's; 0: off, the map before it)")
    ap.add_argument("--ask-on-reroute", action=argparse.BooleanOptionalAction, default=True,
                    help="chungus also asks when a new view made the route much longer, about what closed "
                         "the way (nav/reroute.py; not a paper trigger; default on; --no-ask-on-reroute: novelty only)")
    ap.add_argument("--ask-on-terrain", action="store_true",
                    help="chungus also asks when the route ahead crosses ground unlike the ground the robot drives "
                         "onto that the head calls ground (hil/terrain.py; not a paper trigger)")
    ap.add_argument("--ask-on-slip", action=argparse.BooleanOptionalAction, default=False,
                    help="chungus also asks when the wheels slip, about that ground in an earlier view "
                         "(nav/slip.py; not a paper trigger; default off)")
    ap.add_argument("--ask-on-step", action="store_true",
                    help="chungus also asks about a step on the route ahead that the map calls passable, when "
                         "the head cannot vouch for it (nav/stepask.py; not a paper trigger)")
    ap.add_argument("--project-at-mean", action="store_true",
                    help="ablation: project map cells into the image at their mean height, not their top")
    ap.add_argument("--use-dark-pixels", action="store_true",
                    help="ablation: fuse and label pixels too dark to show anything (perception/visibility.py)")
    ap.add_argument("--no-refresh", action="store_true",
                    help="ablation: after a retrain, blend new predictions with the old head's map")
    ap.add_argument("--record-novelty", action="store_true",
                    help="chungus: write novelty.npz per episode (every frame's class token, d_new, tau; "
                         "tools/diag_novelty.py replays the trigger over it)")
    args = ap.parse_args()
    if args.shadow_px < 0:
        ap.error(f"--shadow-px must be >= 0, got {args.shadow_px}")
    if args.second_gap < 1:
        ap.error(f"--second-gap must be >= 1, got {args.second_gap}")

    from chungus_bullet.errors import UserError
    from chungus_bullet.nav.episode import EpisodeConfig, config_mismatch, preset_tasks, resolve_world, run_episode

    tasks = [tuple(t.split(":", 1)) for t in args.tasks] if args.tasks else preset_tasks()
    seeds = parse_seeds(args.seeds)
    out = Path(args.out)
    rows = []
    specs = {}
    t_all = time.perf_counter()
    for world, task in tasks:
        specs.setdefault(world, resolve_world(world))
        for method in args.methods:
            tag = ((f"a{args.alpha:g}" if method == "chungus" else "")
                   + ("" if args.backbone == "auto" or method not in ("chungus", "big-chungus") else f"-{args.backbone}")
                   + "".join(t for t, _ in option_names(args, method)))
            for seed in seeds:
                d = out / f"{world}-{task}" / f"{method}{tag}" / f"seed{seed}"
                cfg = EpisodeConfig(method=method, annotator="oracle", alpha=args.alpha, selection=args.selection,
                                    seed=seed, checkpoint=args.checkpoint, status=False,
                                    perception_every=args.perception_every,
                                    max_label_depth=args.max_label_depth or None,
                                    familiarity_gate=not args.no_familiarity_gate,
                                    ask_when_blocked=args.ask_when_blocked, ask_unfamiliar=args.ask_unfamiliar, ask_unfamiliar_raised=args.ask_unfamiliar_raised,
                                    ask_on_reroute=args.ask_on_reroute, aim_unfamiliar=args.aim_unfamiliar,
                                    ask_on_step=args.ask_on_step, ask_on_terrain=args.ask_on_terrain,
                                    ask_on_slip=args.ask_on_slip,
                                    light_weighting=args.light_weighting, shadow_px=args.shadow_px,
                                    repredict_map=args.repredict_map and method == "chungus",
                                    refresh_on_retrain=not args.no_refresh, backbone=args.backbone,
                                    record_novelty=args.record_novelty, second_gap=args.second_gap,
                                    project_at_top=not args.project_at_mean,
                                    max_labels_images=args.max_images if method == "chungus" else None,
                                    **({"min_snr": 0.0} if args.use_dark_pixels else {}),
                                    **({} if args.robot_radius is None else {"robot_radius": args.robot_radius}))
                if (d / "result.json").exists() and not args.fresh:
                    r = json.loads((d / "result.json").read_text())
                    diff = config_mismatch(r, cfg)
                    if diff:
                        raise UserError(f"{d} holds an episode run with another config ({'; '.join(diff)}): "
                                        "pass --fresh to rerun it, or use another --out")
                elif args.report:
                    continue
                else:
                    if (d / "session").exists():
                        import shutil
                        shutil.rmtree(d / "session")
                    t0 = time.perf_counter()
                    res = run_episode(specs[world], cfg, task=task, out=d)
                    print(f"[{time.perf_counter() - t0:6.0f} s] {res.summary()}", flush=True)
                    r = json.loads((d / "result.json").read_text())
                r.pop("trajectory", None)
                rows.append(r)

    lines = ["| task | method | success | median time s (succ.) | median labelling s | median images (of them blocked asks) | "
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
            name = ((f"{method} a={args.alpha:g}" if method == "chungus" else method)
                    + ("" if method not in ("chungus", "big-chungus") else
                       f" {args.backbone}" if args.backbone != "auto" else
                       " (auto: " + ", ".join(sorted({str(r.get("backbone")) for r in rs})) + ")")
                    + "".join(label for _, label in option_names(args, method)))
            lines.append(
                f"| {task} | {name} | {len(ok)}/{len(rs)} | {median([r['elapsed_s'] for r in ok]):.1f} | "
                + (f"{median([r['labelling_time_s'] for r in ok]):.1f} | {median([r['images_annotated'] for r in rs]):.0f}"
                   f" ({median([r.get('blocked_asks', 0) for r in rs]):.0f} blocked) | "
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
