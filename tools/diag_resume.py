#!/usr/bin/env python
"""How far a killed-and-resumed `run` drifts from the uninterrupted one (docs/ARCHITECTURE.md, "Resume").

    .venv/bin/python tools/diag_resume.py [--world corridor|lot|PATH] [--kill-after 1,4,9,15] [--repeat 2]
                                          [--timeout-s S]

Runs the episode once uninterrupted (`run --annotator oracle`), then for each moment starts the same
command, SIGKILLs it once its session holds that many labels, resumes it with `run --resume`
(repeated `--repeat` times from copies of the killed folder: a resume is deterministic) and compares
result.json: the outcome, the labels, and the trajectory's largest difference in position (m),
heading (rad) and time (s) from the uninterrupted run's, tick by tick. A row whose run ended before
its moment says so (nothing to resume). Prints a markdown table.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def _labels(out: Path) -> int:
    try:
        return (out / "session" / "labels.jsonl").read_text().count('"op": "label"')
    except OSError:
        return 0


def _cmd(world: str, out: Path, extra: list[str]) -> list[str]:
    return [sys.executable, "-m", "chungus_bullet.cli", "run", "--world", world, "--annotator", "oracle",
            "--set", "output.status=false", *extra, "-o", str(out)]


def _drift(a: list, b: list) -> tuple[float, float, float, bool]:
    """(max position, heading, time difference, same length) of two trajectories, tick by tick."""
    x, y = np.array(a, float), np.array(b, float)
    n = min(len(x), len(y))
    if n == 0:
        return float("nan"), float("nan"), float("nan"), len(x) == len(y)
    d = x[:n] - y[:n]
    pos = float(np.hypot(d[:, 1], d[:, 2]).max())
    yaw = float(np.abs((d[:, 3] + np.pi) % (2 * np.pi) - np.pi).max())
    return pos, yaw, float(np.abs(d[:, 0]).max()), len(x) == len(y)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", default="corridor", help="corridor (the tests' world), a preset or a world .json")
    ap.add_argument("--kill-after", default="1,4,9,15", help="label counts to SIGKILL the run at")
    ap.add_argument("--repeat", type=int, default=2, help="resumes of each killed folder (from copies)")
    ap.add_argument("--timeout-s", type=float, default=None, help="limits.timeout_s of the episode")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="diag_resume-"))
    world = args.world
    if world == "corridor":
        from tests.nav.worlds import corridor_world

        world = str(tmp / "corridor.json")
        Path(world).write_text(json.dumps(corridor_world()))
    extra = ["--set", f"limits.timeout_s={args.timeout_s}"] if args.timeout_s else []
    env = dict(os.environ, PYTHONPATH=str(REPO))
    t0 = time.monotonic()
    subprocess.run(_cmd(world, tmp / "full", extra), env=env, capture_output=True, text=True)
    want = json.loads((tmp / "full" / "result.json").read_text())
    print(f"uninterrupted: {want['outcome']}, {want['labels']} labels on {want['images_annotated']} images, "
          f"{len(want['trajectory'])} trajectory rows, {time.monotonic() - t0:.0f} s\n")
    print("| killed after | killed at (labels in journal) | resume | outcome | labels | rows | max drift m | "
          "max yaw rad | max dt s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for k, n in enumerate(int(v) for v in args.kill_after.split(",")):
        out = tmp / f"k{k}"
        proc = subprocess.Popen(_cmd(world, out, extra), env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        killed = False
        while proc.poll() is None:
            if _labels(out) >= n:
                proc.send_signal(signal.SIGKILL)
                proc.wait()
                killed = True
                break
            time.sleep(0.02)
        if not killed:
            print(f"| {n} | (ended first) | - | | | | | | |")
            continue
        at = _labels(out)
        for rep in range(max(1, args.repeat)):
            d = out if rep == 0 else tmp / f"k{k}r{rep}"
            if rep:
                shutil.copytree(tmp / f"k{k}-killed", d)
            else:
                shutil.copytree(out, tmp / f"k{k}-killed")
            p = subprocess.run([sys.executable, "-m", "chungus_bullet.cli", "run", "--resume", str(d),
                                "--set", "output.status=false"], env=env, capture_output=True, text=True)
            if not (d / "result.json").is_file():
                print(f"| {n} | {at} | {rep + 1} | exit {p.returncode}: {p.stderr.strip().splitlines()[-1:]} "
                      f"| | | | | |")
                continue
            got = json.loads((d / "result.json").read_text())
            pos, yaw, dt, same = _drift(got["trajectory"], want["trajectory"])
            rows = f"{len(got['trajectory'])}" + ("" if same else f" (vs {len(want['trajectory'])})")
            print(f"| {n} | {at} | {rep + 1} | {got['outcome']} | {got['labels']} | {rows} | {pos:.3g} | "
                  f"{yaw:.3g} | {dt:.3g} |")
    shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
