"""Campaigns survive a hard kill: no pool worker outlives a `kill -9` of the campaign process, and a
torn last line of results.jsonl is dropped, never glued to the next row (campaign/runner.py)."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from chungus_bullet.campaign import plan as P
from chungus_bullet.campaign.backends import LocalBackend
from chungus_bullet.campaign.runner import ResultsLog, run_jobs
from chungus_bullet.run.config import RunConfig

REPO = Path(__file__).resolve().parents[2]


def quick(job: dict) -> dict:
    return {"key": job["key"], "kind": "episode", "row": job["row"], "world": job["world"], "task": job["task"],
            "seed": job["seed"], "error": None, "success": True, "outcome": "success", "elapsed_s": 1.0,
            "labelling_time_s": 0.0, "images_annotated": 0}


class Said:
    """A stream that keeps what was written to it (`lines`)."""
    def __init__(self):
        self.lines = []

    def write(self, s):
        self.lines.append(s)

    def flush(self):
        pass


def sleeper(job: dict) -> dict:
    """A job that says where it runs, then takes a long time."""
    Path(os.environ["PIDS"], f"{os.getpid()}").write_text(str(job["seed"]))
    time.sleep(120)
    return quick(job)


def _state(pid: int) -> str | None:
    """The process's state letter (Z: a zombie, as good as gone), None when there is none."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return None


def _descendants(pid: int) -> set[int]:
    kids: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            kids.setdefault(ppid, []).append(int(d.name))
    out, todo = set(), [pid]
    while todo:
        for k in kids.get(todo.pop(), []):
            out.add(k)
            todo.append(k)
    return out


def test_a_torn_last_line_is_dropped_and_its_job_runs_again(tmp_path):
    jobs = P.plan(P.NAVIGATION_ROWS, ["blind", "lidar"], [("corridor.json", "corridor")], [0], RunConfig(),
                  str(tmp_path))
    first = quick(jobs[0].to_dict())
    torn = json.dumps(quick(jobs[1].to_dict()))[:40]           # the write a crash cut off
    (tmp_path / "results.jsonl").write_text(json.dumps(first) + "\n" + torn)
    said = Said()
    rows = run_jobs(jobs, LocalBackend(1), tmp_path, execute=quick, stream=said)
    lines = (tmp_path / "results.jsonl").read_text().splitlines()
    assert [json.loads(x)["key"] for x in lines] == [jobs[0].key, jobs[1].key]     # every line whole
    assert set(rows) == {jobs[0].key, jobs[1].key} and all(r["error"] is None for r in rows.values())
    assert any("dropped a torn last line" in s for s in said.lines)
    # a terminated line that is not JSON is torn too; a whole file is left as it is
    path = tmp_path / "results.jsonl"
    path.write_text("\n".join(lines) + "\n" + torn + "\n")
    assert ResultsLog(tmp_path).repair() == len(torn) + 1
    assert path.read_text().splitlines() == lines and ResultsLog(tmp_path).repair() == 0
    # a row appended after an unterminated tail (a writer that skipped the repair) starts its own line
    path.write_text(lines[0] + "\n" + torn)
    ResultsLog(tmp_path).append(json.loads(lines[1]))
    assert set(ResultsLog(tmp_path).load()) == {jobs[0].key, jobs[1].key}


SCRIPT = """
import sys
from chungus_bullet.campaign import plan as P
from chungus_bullet.campaign.backends import LocalBackend
from chungus_bullet.campaign.runner import run_jobs
from chungus_bullet.run.config import RunConfig
from tests.campaign.test_hard_kill import sleeper
jobs = P.plan(P.NAVIGATION_ROWS, ["blind"], [("corridor.json", "corridor")], [0, 1], RunConfig(), sys.argv[1])
run_jobs(jobs, LocalBackend(2), sys.argv[1], execute=sleeper)
"""


def test_no_worker_outlives_a_killed_campaign(tmp_path):
    pids = tmp_path / "pids"
    pids.mkdir()
    env = dict(os.environ, PYTHONPATH=str(REPO), PIDS=str(pids))
    proc = subprocess.Popen([sys.executable, "-c", SCRIPT, str(tmp_path)], env=env, cwd=REPO,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        t0 = time.monotonic()
        while len(list(pids.iterdir())) < 2 and time.monotonic() - t0 < 60 and proc.poll() is None:
            time.sleep(0.1)
        workers = {int(p.name) for p in pids.iterdir()}
        assert len(workers) == 2, "the workers did not start"
        tree = _descendants(proc.pid)
        assert workers <= tree
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        t0 = time.monotonic()
        while time.monotonic() - t0 < 10 and any(_state(p) not in (None, "Z") for p in tree):
            time.sleep(0.1)
        left = {p: _state(p) for p in tree if _state(p) not in (None, "Z")}
        assert not left, f"processes left after the campaign's kill -9: {left}"
    finally:
        for p in pids.iterdir():                   # (only if the test failed: our own workers)
            try:
                if b"multiprocessing" in Path(f"/proc/{p.name}/cmdline").read_bytes():
                    os.kill(int(p.name), signal.SIGKILL)
            except OSError:
                pass
        if proc.poll() is None:
            proc.kill()


def _record_rerun(job: dict) -> dict:
    return {**quick(job), "backbone": "ran", "rerun": job["rerun"]}


def test_an_episode_made_when_auto_meant_another_backbone_runs_again(tmp_path):
    """A job's key holds `perception.backbone = "auto"`; an episode made when auto stood for another
    backbone (DINOv2 weights since added, or our default changed) is not reused as if it were this
    machine's, and its episode folder's result.json is not read back either (rerun)."""
    from chungus_bullet.perception.backbone import resolve_name

    jobs = P.plan(P.NAVIGATION_ROWS, ["chungus", "big-chungus"], [("corridor.json", "corridor")], [0], RunConfig(),
                  str(tmp_path))
    here = resolve_name("auto")
    old = {**quick(jobs[0].to_dict()), "backbone": "embedded-inv" if here != "embedded-inv" else "embedded"}
    same = {**quick(jobs[1].to_dict()), "backbone": here}
    (tmp_path / "results.jsonl").write_text(json.dumps(old) + "\n" + json.dumps(same) + "\n")
    said = Said()
    rows = run_jobs(jobs, LocalBackend(1), tmp_path, execute=_record_rerun, stream=said)
    assert rows[jobs[0].key]["backbone"] == "ran" and rows[jobs[0].key]["rerun"] is True   # run again, folder too
    assert rows[jobs[1].key] == same                                                     # reused
    lines = [json.loads(x) for x in (tmp_path / "results.jsonl").read_text().splitlines()]
    assert [x["key"] for x in lines] == [jobs[0].key, jobs[1].key, jobs[0].key]
    assert any(f"1 finished episodes were made when `auto` was {old['backbone']}" in s for s in said.lines)
