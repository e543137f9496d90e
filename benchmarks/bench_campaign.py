#!/usr/bin/env python
"""Campaign throughput: the same episodes through the local pool at 1 and N workers and through Ray,
each in a fresh folder (nothing reused), with wall time, episodes per hour, the speed-up over one
worker, peak memory per worker, and whether every backend gave the same episodes.

    .venv/bin/python benchmarks/bench_campaign.py [--method big-chungus] [--task warehouse] [--episodes 8]
                                             [--workers 2] [--no-ray]

Rows: "1 worker" runs with the whole machine's threads (a lone `run`); "1 worker, 1/N share" runs
with the thread share a worker of an N-worker pool gets (perception split and llvmpipe threads,
campaign/backends.py), which separates the pool's own efficiency from the threads a lone episode
already spreads over the cores (docs/RESULTS.md, "Campaign throughput"). Run it on an idle
machine: Ray starts its workers at niceness 15, so beside any other busy process its episodes get
what is left (a worker's `import torch` took 29 s instead of 3 beside a running campaign).
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _children_peak_rss(stop: threading.Event, out: dict) -> None:
    """Peak resident memory (VmHWM, MB) of every process below this one, sampled each second."""
    me = os.getpid()
    while not stop.wait(1.0):
        for st in Path("/proc").glob("[0-9]*/status"):
            try:
                text = st.read_text()
            except OSError:
                continue
            fields = dict(line.split(":", 1) for line in text.splitlines() if ":" in line)
            if int(fields.get("PPid", "0").strip()) != me or "VmHWM" not in fields:
                continue
            out[st.parent.name] = max(out.get(st.parent.name, 0.0), int(fields["VmHWM"].split()[0]) / 1024)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--method", default="big-chungus", help="a navigation row (campaign/plan.py)")
    ap.add_argument("--task", default="warehouse", help="a preset task")
    ap.add_argument("--episodes", type=int, default=8, help="episodes per backend (seeds 0..N-1)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--no-ray", action="store_true", help="leave out the Ray row")
    args = ap.parse_args(argv)

    from chungus_bullet.campaign import plan as P
    from chungus_bullet.campaign.backends import LocalBackend, RayBackend, with_share, worker_env
    from chungus_bullet.campaign.runner import run_jobs
    from chungus_bullet.run.config import RunConfig
    from chungus_bullet.sim.presets import preset_for_task

    world = preset_for_task(args.task)
    if world is None or args.method not in P.NAVIGATION_ROWS:
        print(f"error: --task {args.task} / --method {args.method}: not a preset task / navigation row", file=sys.stderr)
        return 2
    n = args.workers

    class ShareBackend(LocalBackend):            # one worker with the thread share of an n-worker pool
        def start(self) -> None:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            from chungus_bullet.campaign.backends import _init_worker

            self.pool = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"),
                                            initializer=_init_worker, initargs=(worker_env(n),))

        def submit(self, fn, arg):
            return self.pool.submit(fn, with_share(arg, n))

    setups = [("local", "1 worker", lambda: LocalBackend(1)),
              ("local", f"1 worker, 1/{n} share", lambda: ShareBackend(1)),
              ("local", f"{n} workers", lambda: LocalBackend(n))]
    if not args.no_ray:
        setups.append(("ray", f"{n} CPUs", lambda: RayBackend(n)))
    rows, outcomes = [], {}
    for backend_name, label, make in setups:
        with tempfile.TemporaryDirectory(prefix="bench_campaign_") as tmp:
            jobs = P.plan(P.NAVIGATION_ROWS, [args.method], [(world, args.task)], range(args.episodes), RunConfig(), tmp)
            peak: dict = {}
            stop = threading.Event()
            sampler = threading.Thread(target=_children_peak_rss, args=(stop, peak), daemon=True)
            sampler.start()
            backend = make()
            t_start = time.perf_counter()
            if backend_name == "ray":
                backend.start()                  # Ray's runtime starts once per campaign: timed apart
            startup = time.perf_counter() - t_start
            t0 = time.perf_counter()
            res = run_jobs(jobs, backend, tmp, desc=f"{backend_name} {label}")
            wall = time.perf_counter() - t0
            stop.set()
            sampler.join()
            outcomes[label] = [(res[j.key].get("outcome"), res[j.key].get("ticks")) for j in jobs]
            errors = sum(1 for j in jobs if res[j.key].get("error"))
            rss = max(peak.values(), default=0.0) if backend_name == "local" else 0.0   # Ray's workers: not ours
            rows.append((backend_name, label, wall, startup, 3600 * args.episodes / wall, rss, errors))
    base = rows[0][4]
    print(f"\n{args.episodes} {args.method} episodes on {args.task}, {os.cpu_count()} CPUs\n")
    print("| backend | workers | wall | (runtime start, apart) | episodes per hour | speed-up | peak RSS per worker | errors |")
    print("|---|---|---|---|---|---|---|---|")
    for backend_name, label, wall, startup, eph, rss, errors in rows:
        rss_text = f"{rss:.0f} MB" if rss else "-"
        start_text = f"{startup:.1f} s" if backend_name == "ray" else "-"
        print(f"| {backend_name} | {label} | {wall:.1f} s | {start_text} | {eph:.0f} | {eph / base:.2f} | {rss_text} | "
              f"{errors} |")
    first = next(iter(outcomes.values()))
    same = all(v == first for v in outcomes.values())
    print(f"\nsame outcome and ticks for every episode on every backend: {'yes' if same else 'NO'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
