"""Run a campaign's jobs: reuse what is done, retry what failed once, stream every result.

Each finished job is one line of <campaign>/results.jsonl (written and fsynced as it comes), so a
killed campaign loses at most the episodes that were running; the next call reads the file and
runs only what has no good row. A job whose episode raised, or whose worker process died, is
retried once and then recorded as an error row (never dropped); the next call tries it again.
Ctrl-C stops the workers and leaves the file as it is.
"""
from __future__ import annotations

import json
import os
import shutil
import sys
import time
from collections import deque
from pathlib import Path

from ..progress import Progress
from .backends import WorkerLost

RESULTS = "results.jsonl"


class ResultsLog:
    """<campaign>/results.jsonl: one JSON row per finished job attempt; the last row of a key wins."""

    def __init__(self, root: str | Path):
        self.path = Path(root) / RESULTS

    def load(self) -> dict[str, dict]:
        rows = {}
        if self.path.is_file():
            for line in self.path.read_text().splitlines():
                line = line.strip()
                if not line:
                    continue
                try:
                    row = json.loads(line)
                except ValueError:
                    continue                        # a line cut off by a kill: that job runs again
                if isinstance(row, dict) and "key" in row:
                    rows[row["key"]] = row
        return rows

    def repair(self, warn=None) -> int:
        """Drop a torn last line (a write cut by a crash or a kill), so the next row is never glued
        onto it; the bytes dropped. Its job has no row and runs again (its episode folder's
        result.json, if the episode had finished, is read back, not run again)."""
        if not self.path.is_file():
            return 0
        data = self.path.read_bytes()
        keep = len(data)
        if data and not data.endswith(b"\n"):
            keep = data.rfind(b"\n") + 1             # the unterminated tail
        else:
            last = data.rstrip(b"\n").rsplit(b"\n", 1)[-1]
            try:
                json.loads(last or b"{}")
            except ValueError:                        # a terminated line that is not JSON: torn too
                keep = len(data.rstrip(b"\n")) - len(last)
        if keep == len(data):
            return 0
        with open(self.path, "r+b") as f:
            f.truncate(keep)
            f.flush()
            os.fsync(f.fileno())
        if warn is not None:
            warn(f"warning: {self.path}: dropped a torn last line ({len(data) - keep} bytes, cut off by a "
                 f"crash); its episode is read back or run again")
        return len(data) - keep

    def append(self, row: dict) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path, "a+b") as f:
            f.seek(0, os.SEEK_END)
            lead = b""
            if f.tell():                              # never glued onto an unterminated line
                f.seek(-1, os.SEEK_END)
                lead = b"" if f.read(1) == b"\n" else b"\n"
            f.write(lead + (json.dumps(row, default=str) + "\n").encode())
            f.flush()
            os.fsync(f.fileno())


ROW_FIELDS = ("success", "outcome", "failure_reason", "elapsed_s", "drive_time_s", "labelling_time_s",
              "retrain_time_s", "images_annotated", "labels", "real_time_factor", "wall_time_s", "asks",
              "environment", "code", "backbone", "ticks")


def episode_row(job: dict, result: dict, reused: bool = False) -> dict:
    row = {"key": job["key"], "kind": "episode", "row": job["row"], "world": job["world"], "task": job["task"],
           "seed": job["seed"], "folder": job["folder"], "error": None, "reused": reused}
    row.update({k: result.get(k) for k in ROW_FIELDS})
    row["config"] = result.get("config")
    return row


def execute_episode(job: dict) -> dict:
    """Run one job's episode in this process (a worker); its results row. An episode folder that
    already holds this config's result.json is read, not run again."""
    from ..run.config import from_dict
    from ..run.episode import run_episode
    from .identity import mismatch

    cfg = from_dict(job["config"])
    folder = Path(cfg.output.dir)
    done = folder / "result.json"
    if done.is_file() and not job.get("rerun"):
        try:
            data = json.loads(done.read_text())
            if not mismatch(data.get("config"), cfg):
                return episode_row(job, data, reused=True)
        except ValueError:
            pass
    if (folder / "session").exists():              # an attempt that was killed: start over
        shutil.rmtree(folder / "session")
    from dataclasses import asdict

    result = run_episode(cfg)
    return episode_row(job, asdict(result))


def _other_backbone(jobs, rows: dict[str, dict], here: str) -> set[str]:
    """The keys of finished episodes made with `perception.backbone = "auto"` when it stood for
    another backbone than it does on this machine (DINOv2 weights added or taken away, or our
    default changed): a job's key holds "auto", not what it resolved to (campaign/identity.py);
    `here`: what it stands for now."""
    return {j.key for j in jobs
            if j.key in rows and rows[j.key].get("error") is None
            and (j.config.get("perception") or {}).get("backbone") == "auto"
            and rows[j.key].get("backbone") not in (None, here)}


def run_jobs(jobs, backend, root: str | Path, execute=execute_episode, retries: int = 1,
             desc: str = "episodes", stream=None, rerun: bool = False) -> dict[str, dict]:
    """Run every job that has no good row in <root>/results.jsonl (rerun: every job, its new row
    replacing the old); every row by key."""
    log = ResultsLog(root)
    stream = stream or sys.stderr
    log.repair(warn=lambda msg: print(msg, file=stream, flush=True))
    rows = log.load()
    unique = list({j.key: j for j in jobs}.values())
    from ..perception.backbone import resolve_name

    here = resolve_name("auto")
    stale = _other_backbone(unique, rows, here)
    if stale:
        made = ", ".join(sorted({rows[k]["backbone"] for k in stale}))
        print(f"{len(stale)} finished episodes were made when `auto` was {made}; here it is {here}: "
              "they run again", file=stream, flush=True)
    todo = deque(j for j in unique
                 if rerun or j.key in stale or not (j.key in rows and rows[j.key].get("error") is None))
    bar = Progress(len(unique), desc, initial=len(unique) - len(todo), unit="episode", stream=stream)
    if not todo:
        bar.close()
        return rows
    attempts: dict[str, int] = {}
    inflight: dict = {}
    backend.start()
    ok = False
    try:
        while todo or inflight:
            while todo and len(inflight) < backend.workers:
                job = todo.popleft()
                inflight[backend.submit(execute, {**job.to_dict(), "rerun": rerun or job.key in stale})] = job
            handle, value, exc = backend.next_done(list(inflight))
            job = inflight.pop(handle)
            attempts[job.key] = attempts.get(job.key, 0) + 1
            if exc is None:
                log.append(value)
                rows[job.key] = value
                bar.update(1, f"{job.row} {job.task} s{job.seed}: {value.get('outcome')}")
                continue
            lost = isinstance(exc, WorkerLost)
            if lost:                                 # the pool is gone: every running job goes again
                backend.restart()
                for other in list(inflight.values()):
                    attempts[other.key] = attempts.get(other.key, 0) + 1
                    todo.appendleft(other)
                inflight.clear()
            why = f"{type(exc).__name__}: {exc}"
            if attempts[job.key] <= retries:
                bar.write(f"  retrying {job.row} {job.task} seed {job.seed} ({why})")
                todo.appendleft(job)
            else:
                row = {"key": job.key, "kind": "episode", "row": job.row, "world": job.world, "task": job.task,
                       "seed": job.seed, "folder": job.folder, "error": why, "attempts": attempts[job.key],
                       "time": time.strftime("%Y-%m-%d %H:%M:%S")}
                log.append(row)
                rows[job.key] = row
                bar.update(1, f"{job.row} {job.task} s{job.seed}: error")
        ok = True
    finally:
        bar.close()
        backend.shutdown(cancel=not ok)
    return rows
