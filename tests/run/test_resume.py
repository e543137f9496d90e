"""`run --resume` drives on: a `chungus-bullet run` killed with SIGKILL (or quit at a prompt) and
resumed is one episode - one result.json, one trajectory - that matches the uninterrupted run."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ..nav.worlds import corridor_world

REPO = Path(__file__).resolve().parents[2]


def _env():
    env = dict(os.environ, PYTHONPATH=str(REPO), OMP_NUM_THREADS="1")
    return env


def _cmd(world, out, *extra):
    return [sys.executable, "-m", "chungus_bullet.cli", "run", "--world", str(world), "--annotator", "oracle",
            "--set", "output.status=false", "--set", "perception.torch_threads=1", *extra, "-o", str(out)]


def _labels(out) -> int:
    p = Path(out) / "session" / "labels.jsonl"
    try:
        return sum(1 for line in p.read_text().splitlines() if '"op": "label"' in line)
    except OSError:
        return 0


def run_killed(world, out, kill_after_labels: int, *extra, timeout=240):
    """Start `run`, SIGKILL it once the session holds `kill_after_labels` labels; True if it was
    killed (False: it ended first)."""
    proc = subprocess.Popen(_cmd(world, out, *extra), env=_env(), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    t0 = time.monotonic()
    try:
        while proc.poll() is None and time.monotonic() - t0 < timeout:
            if _labels(out) >= kill_after_labels:
                proc.send_signal(signal.SIGKILL)
                proc.wait()
                return True
            time.sleep(0.02)
        return False
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def run_resume(out, *extra):
    return subprocess.run([sys.executable, "-m", "chungus_bullet.cli", "run", "--resume", str(out),
                           "--set", "output.status=false", "--set", "perception.torch_threads=1", *extra],
                          env=_env(), capture_output=True, text=True, timeout=300)


def run_full(world, out, *extra):
    return subprocess.run(_cmd(world, out, *extra), env=_env(), capture_output=True, text=True, timeout=300)


def check_one_episode(out):
    """One result.json whose trajectory runs from t = 0 without a restart, every journal label counted."""
    r = json.loads((Path(out) / "result.json").read_text())
    t = np.array([row[0] for row in r["trajectory"]])
    assert t[0] == 0.0 and np.all(np.diff(t) > 0), "the trajectory restarted"
    assert not list(Path(out).glob("result.*.json"))
    assert r["labels"] == _labels(out)
    assert not (Path(out) / "session" / "drive").exists()       # the finished episode left no snapshot
    return r


def test_a_quit_mid_image_resumes_into_the_uninterrupted_episode(tmp_path):
    """In process and short (the default suite): quit on the 3rd image with one of its pairs
    confirmed, resume: one episode, bit for bit the uninterrupted one, the quit pair used."""
    from chungus_bullet.run.episode import run_episode

    from .test_episode import OracleQuitsMidImage, cfg, corridor_spec

    spec = corridor_spec()
    short = {"limits__timeout_s": 3.0}
    full = run_episode(cfg("chungus", tmp_path / "full", hil__annotator="oracle", **short), spec)
    first = run_episode(cfg("chungus", tmp_path / "q", **short), spec, annotator=OracleQuitsMidImage(2))
    assert first.outcome == "quit" and first.images_annotated == 3 and first.labels == 4   # the quit image's one
    assert (tmp_path / "q" / "session" / "drive" / "state.pkl").is_file()
    again = run_episode(cfg("chungus", tmp_path / "q", hil__annotator="oracle", **short), spec,
                        resume=str(tmp_path / "q" / "session"))
    assert again.outcome == full.outcome and again.labels == full.labels >= 5
    assert again.images_annotated == full.images_annotated and again.labelling_time_s == full.labelling_time_s
    assert again.trajectory == full.trajectory and again.ticks == full.ticks
    assert not (tmp_path / "q" / "session" / "drive").exists()        # the finished episode: no snapshot


@pytest.mark.slow
def test_sigkill_then_resume_drives_on_as_the_uninterrupted_run(tmp_path):
    world = tmp_path / "corridor.json"
    world.write_text(json.dumps(corridor_world()))
    short = ("--set", "limits.timeout_s=3")
    full = run_full(world, tmp_path / "full", *short)
    assert full.returncode == 1, full.stderr                      # the timeout
    want = json.loads((tmp_path / "full" / "result.json").read_text())
    assert want["labels"] >= 4
    out = tmp_path / "killed"
    assert run_killed(world, out, 3, *short)
    assert not (out / "result.json").exists()
    again = run_resume(out)
    assert again.returncode == 1, again.stderr
    assert "the drive goes on" in again.stderr
    got = check_one_episode(out)
    assert got["outcome"] == want["outcome"] and got["labels"] == want["labels"]
    assert got["images_annotated"] == want["images_annotated"]
    assert np.array_equal(np.array(got["trajectory"]), np.array(want["trajectory"]))   # bit for bit


@pytest.mark.slow
def test_sigkill_at_several_moments(tmp_path):
    """Killed after the 1st, 4th, 9th and 15th label (twice at 4: the resumed run is deterministic),
    each resumed to the goal: the same outcome and trajectory as the uninterrupted run."""
    world = tmp_path / "corridor.json"
    world.write_text(json.dumps(corridor_world()))
    assert run_full(world, tmp_path / "full").returncode == 0
    want = json.loads((tmp_path / "full" / "result.json").read_text())
    traj = np.array(want["trajectory"])
    for k, n in enumerate((1, 4, 4, 9, 15)):
        out = tmp_path / f"k{k}"
        killed = run_killed(world, out, n)
        if killed:
            again = run_resume(out)
            assert again.returncode == 0, again.stderr
        got = check_one_episode(out)
        assert got["outcome"] == want["outcome"] == "success" and got["labels"] == want["labels"]
        mine = np.array(got["trajectory"])
        assert mine.shape == traj.shape and np.abs(mine - traj).max() == 0.0, (n, np.abs(mine - traj).max())


def _tree(d: Path) -> dict:
    return {str(p.relative_to(d)): (p.stat().st_size, p.stat().st_mtime_ns) for p in sorted(d.rglob("*"))}


def test_a_session_of_the_wrong_kind_is_refused_before_anything_is_written(tmp_path, capsys):
    """`run --resume` of a `label` session (own photos) and `label --resume` of a run's session: one
    error line, exit 2, the folder as it was."""
    from chungus_bullet.cli import main
    from chungus_bullet.hil.session import SessionStore
    from chungus_bullet.labels import PairLabel

    mine = tmp_path / "mine"
    with SessionStore.create(mine, {"source": str(tmp_path / "photos"), "selection": "smart", "alpha": 1.0,
                                    "seed": 0, "ids": "file"}) as st:
        st.append_label("a.jpg", "a.jpg", 0, PairLabel("a.jpg", 1, 2, "a.jpg", 3, 4, 1))
    run = tmp_path / "run"
    with SessionStore.create(run / "session", {"source": "run", "world": "lot", "seed": 0, "alpha": 1.0,
                                               "selection": "smart"}) as st:
        st.append_label("000001", "000001", 0, PairLabel("000001", 1, 2, "000001", 3, 4, 1))
    for argv, says in ((["run", "--resume", str(mine)], "a `label` session of"),
                       (["label", "--resume", str(run / "session")], "the session of a `chungus-bullet run`")):
        target = mine if argv[0] == "run" else run
        before = _tree(target)
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and says in err and len(err.strip().splitlines()) == 1, err
        assert _tree(target) == before


def test_the_resume_command_repeats_every_option_given(tmp_path):
    from chungus_bullet.cli import build_parser
    from chungus_bullet.run.commands import resolve_args, resume_command

    world = tmp_path / "corridor.json"
    world.write_text(json.dumps(corridor_world()))
    argv = ["run", "--world", str(world), "--annotator", "terminal", "--show-image", "view.png", "--ascii",
            "--alpha", "2", "--seed", "3", "--set", "limits.timeout_s=30", "-o", str(tmp_path / "r")]
    args = build_parser().parse_args(argv)
    cfg, _ = resolve_args(args)
    again = resume_command(args, cfg, str(tmp_path / "r"))
    assert again[1:4] == ["run", "--resume", str(tmp_path / "r")]
    text = " ".join(again)
    for part in (f"--world {world}", "--annotator terminal", "--show-image view.png", "--ascii", "--alpha 2",
                 "--seed 3", "--set limits.timeout_s=30"):
        assert part in text, (part, text)
    assert "-o" not in again
