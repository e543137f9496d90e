"""Campaigns: tiny ones of every kind through the local pool, one through a real Ray runtime, a
resumed campaign that reruns nothing, a killed worker whose episode is retried, and the statistics."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from chungus_bullet.campaign import plan as P
from chungus_bullet.campaign.backends import LocalBackend, RayBackend, cpu_share, with_share, worker_env
from chungus_bullet.campaign.identity import job_key
from chungus_bullet.campaign.report import compare
from chungus_bullet.campaign.runner import ResultsLog, run_jobs
from chungus_bullet.run.config import RunConfig, from_dict

from ..nav.worlds import corridor_world

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def corridor(tmp_path_factory):
    p = tmp_path_factory.mktemp("world") / "corridor.json"
    p.write_text(json.dumps(corridor_world()))
    return str(p)


def _cli(*argv, cwd=REPO):
    return subprocess.run([sys.executable, "-m", "chungus_bullet.cli", *argv], capture_output=True, text=True, cwd=cwd)


def test_a_job_is_keyed_by_what_can_change_its_episode(corridor):
    base = RunConfig()
    a = P.plan(P.NAVIGATION_ROWS, ["chungus"], [(corridor, "corridor")], [0, 1], base, "/x")
    b = P.plan(P.NAVIGATION_ROWS, ["chungus"], [(corridor, "corridor")], [0], base.updated({"output.video": True}), "/y")
    c = P.plan(P.NAVIGATION_ROWS, ["chungus"], [(corridor, "corridor")], [0], base.updated({"hil.selection": "random"}), "/x")
    assert a[0].key == b[0].key != a[1].key                   # the output folder and video are not part of it
    assert c[0].key != a[0].key and c[0].folder != a[0].folder
    assert a[0].config["hil"]["annotator"] == "oracle" and a[0].config["output"]["dir"].startswith("/x/episodes/corridor-")
    assert P.parse_seeds(["0-2", "5"]) == [0, 1, 2, 5]


def test_a_worker_splits_predictions_across_its_share_of_the_cores_through_the_jobs_config(corridor):
    """perception.workers travels in the job's config (Mesa's threads in the environment); it is not
    part of the key, and a campaign config that sets it keeps its own."""
    job = P.plan(P.NAVIGATION_ROWS, ["chungus"], [(corridor, "corridor")], [0], RunConfig(), "/x")[0].to_dict()
    share = cpu_share(4)
    assert share == max(1, (os.cpu_count() or 1) // 4) and cpu_share(None) is None
    cfg = from_dict(with_share(job, 4)["config"])
    assert cfg.perception.workers == share and job["config"]["perception"]["workers"] == "none"   # a copy
    assert job_key(cfg) == job["key"] and with_share(job, None) is job
    own = P.plan(P.NAVIGATION_ROWS, ["chungus"], [(corridor, "corridor")], [0],
                 RunConfig().updated({"perception.workers": 1}), "/x")[0].to_dict()
    assert own["key"] == job["key"] and from_dict(with_share(own, 4)["config"]).perception.workers == 1
    assert worker_env(4)["LP_NUM_THREADS"] == str(share) and "CHUNGUS_PERCEPTION_WORKERS" not in worker_env(4)


def test_a_tiny_navigation_campaign_runs_resumes_and_reports(corridor, tmp_path):
    out = tmp_path / "c"
    args = ["campaign", "navigation", "--tasks", f"{corridor}:corridor", "--methods", "blind", "lidar",
            "--seeds", "0-1", "--workers", "2", "-o", str(out)]
    p = _cli(*args)
    assert p.returncode == 0, p.stderr
    assert "| Blind | 0/2 [0-66%] |" in p.stdout and "| LiDAR | 0/2 [0-66%] |" in p.stdout
    lines = (out / "results.jsonl").read_text().splitlines()
    assert len(lines) == 4 and all(json.loads(x)["error"] is None for x in lines)
    for name in ("table.md", "table.csv", "figure.png"):
        assert (out / name).stat().st_size > 100
    again = _cli(*args)                                          # resumed: runs nothing
    assert again.returncode == 0 and (out / "results.jsonl").read_text().splitlines() == lines
    assert "4/4 episodes (100%)" in again.stderr
    report = _cli(*args, "--report")
    assert report.returncode == 0 and "| Blind | 0/2 [0-66%] |" in report.stdout
    recorded = (out / "campaign.json").read_text()
    bare = _cli("campaign", "navigation", "--report", "-o", str(out))     # rows, tasks, seeds from campaign.json
    assert bare.returncode == 0 and bare.stdout == report.stdout and (out / "campaign.json").read_text() == recorded
    wrong = _cli("campaign", "ablation", "--report", "-o", str(out))
    assert wrong.returncode == 2 and "holds a navigation campaign" in wrong.stderr
    bad = _cli("campaign", "navigation", "--methods", "wvm", "-o", str(out))
    assert bad.returncode == 2 and bad.stderr.startswith("error: --methods wvm") and "Traceback" not in bad.stderr
    code = json.loads(lines[0])["code"]
    assert code.startswith("chungus-bullet ") and f"code: {code}\n" in report.stdout
    old = [json.loads(x) for x in lines]                         # one episode made by other code: the report says so
    blind = next(r for r in old if r["row"] == "Blind")
    (out / "results.jsonl").write_text("\n".join(json.dumps({**r, "code": "chungus-bullet 0.0.9"} if r is blind else r)
                                                 for r in old) + "\n")
    mixed = _cli("campaign", "navigation", "--report", "-o", str(out))
    assert mixed.returncode == 0 and "code: chungus-bullet 0.0.9 (1 episodes)" in mixed.stdout
    assert "made by different code" in mixed.stdout
    rerun = _cli(*args[:5], "blind", *args[7:], "--rerun")       # the Blind row again, both seeds
    assert rerun.returncode == 0, rerun.stderr
    assert len((out / "results.jsonl").read_text().splitlines()) == 6
    assert "| LiDAR | 0/2 [0-66%] |" in rerun.stdout                   # the folder's table keeps the other row
    assert json.loads((out / "campaign.json").read_text())["rows"] == ["blind", "lidar"]
    after = _cli(*args, "--report")
    assert "different code" not in after.stdout and after.stdout.count("code: ") == 1


def die_once_then_run(job: dict) -> dict:
    """A job whose first attempt kills its worker process (as the OOM killer would)."""
    marker = Path(job["config"]["output"]["dir"]).parent / "died"
    if not marker.exists():
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.write_text("x")
        os._exit(9)
    return {"key": job["key"], "kind": "episode", "row": job["row"], "world": job["world"], "task": job["task"],
            "seed": job["seed"], "error": None, "success": True, "outcome": "success", "elapsed_s": 1.0,
            "labelling_time_s": 0.0, "images_annotated": 0}


def always_fails(job: dict) -> dict:
    raise RuntimeError("this episode always crashes")


def test_a_killed_worker_is_retried_and_a_crashing_episode_becomes_an_error_row(corridor, tmp_path):
    jobs = P.plan(P.NAVIGATION_ROWS, ["blind"], [(corridor, "corridor")], [0], RunConfig(), str(tmp_path))
    rows = run_jobs(jobs, LocalBackend(1), tmp_path, execute=die_once_then_run)
    assert rows[jobs[0].key]["error"] is None and rows[jobs[0].key]["success"]
    bad = P.plan(P.NAVIGATION_ROWS, ["lidar"], [(corridor, "corridor")], [0], RunConfig(), str(tmp_path))
    rows = run_jobs(bad, LocalBackend(1), tmp_path, execute=always_fails)
    row = rows[bad[0].key]
    assert row["attempts"] == 2 and "always crashes" in row["error"]
    logged = ResultsLog(tmp_path).load()
    assert logged[bad[0].key]["error"] and logged[jobs[0].key]["error"] is None      # nothing dropped


def test_two_episodes_through_a_real_ray_runtime_are_the_episodes_run_gives(corridor, tmp_path):
    """Ray with 2 CPUs runs a LiDAR and a (short) CHUNGUS episode; each is, point for point, the
    episode `run_episode` gives for its config in this process."""
    from chungus_bullet.run import run_episode
    from chungus_bullet.run.config import from_dict

    base = RunConfig().updated({"limits.timeout_s": 6.0})
    jobs = P.plan(P.NAVIGATION_ROWS, ["lidar", "chungus"], [(corridor, "corridor")], [0], base, str(tmp_path))
    rows = run_jobs(jobs, RayBackend(workers=2), tmp_path)
    assert sorted(r["row"] for r in rows.values()) == ["CHUNGUS a=1", "LiDAR"]
    assert all(r["error"] is None for r in rows.values())
    for job in jobs:
        ran = json.loads((tmp_path / job.folder / "result.json").read_text())
        here = run_episode(from_dict(job.config).updated({"output.dir": None}))
        assert ran["trajectory"] == here.trajectory and ran["images_annotated"] == here.images_annotated


def test_an_ablation_campaign_runs_the_manual_annotator(corridor, tmp_path):
    p = _cli("campaign", "ablation", "--tasks", f"{corridor}:corridor", "--methods", "manual-a2", "--seeds", "0",
             "--workers", "1", "--set", "limits.timeout_s=10", "-o", str(tmp_path))
    assert p.returncode == 0, p.stderr
    row = json.loads((tmp_path / "results.jsonl").read_text().splitlines()[0])
    assert row["error"] is None and row["config"]["hil"]["selection"] == "manual" and row["images_annotated"] >= 1
    assert row["labelling_time_s"] == pytest.approx(3.3 * json.loads(
        (tmp_path / row["folder"] / "result.json").read_text())["labels"])       # the paper's 3.3 s per label
    assert "| corridor | Manual a=2 |" in p.stdout


def test_the_novelty_and_hdr_tables_on_a_tiny_dataset(tmp_path):
    for kind in ("novelty", "hdr"):
        p = _cli("campaign", kind, "--images", "24", "-o", str(tmp_path))
        assert p.returncode == 0, p.stderr
        assert (tmp_path / f"{kind}.json").is_file() and "*paper*" in (tmp_path / f"table_{kind}.md").read_text()
    res = json.loads((tmp_path / "novelty.json").read_text())
    assert set(res["l2"]["per_env"]) == {"forest", "warehouse", "lot", "dark_lot"}
    hdr = json.loads((tmp_path / "hdr.json").read_text())
    assert 0.0 <= hdr["all"]["0.1"] <= 1.0
    assert res["code"].startswith("chungus-bullet ") and hdr["environment"] == res["environment"]   # what made them


def test_compare_pairs_two_campaigns_on_their_seeds():
    def rows(successes):
        return {f"k{i}": {"kind": "episode", "row": "CHUNGUS a=1", "world": "lot", "task": "lot", "seed": i,
                          "error": None, "success": s} for i, s in enumerate(successes)}
    text = compare(rows([1, 1, 1, 1, 1, 1, 1, 1, 1, 0]), rows([0, 0, 0, 0, 0, 0, 0, 0, 1, 0]), "A", "B")
    assert "| CHUNGUS a=1 | lot | 10 | 8 | 0 | 2 | 0.008 | A better |" in text
    text = compare(rows([1, 0, 1, 0]), rows([0, 1, 1, 0]), "A", "B")
    assert "within noise" in text


def test_two_worlds_of_one_task_get_their_own_columns(tmp_path):
    from chungus_bullet.campaign.report import figure, navigation_table
    tasks = [("runs/fresh/lot1001.json", "lot"), ("runs/fresh/lot1002.json", "lot"), ("lot", "lot"),
             ("w/corridor.json", "corridor")]
    rows = {f"k{i}": {"kind": "episode", "row": "WVN", "world": w, "task": t, "seed": 0, "error": None,
                      "success": i == 1, "elapsed_s": 60.0, "labelling_time_s": 0.0, "images_annotated": 0}
            for i, (w, t) in enumerate(tasks)}
    text, records = navigation_table(rows, ["WVN"], tasks)
    assert "| method | Lot (lot1001) | Lot (lot1002) | Lot | corridor |" in text      # a world named as its task: once
    assert "| WVN | 0/1 [0-79%] | 1/1 [21-100%], 60.0 s | 0/1 [0-79%] | 0/1 [0-79%] |" in text
    assert [r["successes"] for r in records] == [0, 1, 0, 0]
    assert figure(records, tmp_path / "f.png", "t").is_file()


def test_table_iii_reuses_table_i_episodes_under_its_own_row_names(corridor, tmp_path):
    """Smart a=1 is CHUNGUS a=1: one key, so an ablation campaign seeded with a navigation campaign's
    results reuses the episode, and its table counts it under "Smart a=1"."""
    nav = P.plan(P.NAVIGATION_ROWS, ["chungus"], [(corridor, "corridor")], [0], RunConfig(), str(tmp_path))
    abl = P.plan(P.ABLATION_ROWS, ["smart-a1"], [(corridor, "corridor")], [0], RunConfig().updated({"method": "chungus"}),
                 str(tmp_path))
    assert nav[0].key == abl[0].key and nav[0].row == "CHUNGUS a=1" and abl[0].row == "Smart a=1"
    ResultsLog(tmp_path).append({"key": nav[0].key, "kind": "episode", "row": "CHUNGUS a=1", "world": corridor,
                                 "task": "corridor", "seed": 0, "error": None, "success": True, "outcome": "success",
                                 "elapsed_s": 50.0, "labelling_time_s": 9.0, "images_annotated": 3})
    p = _cli("campaign", "ablation", "--report", "--tasks", f"{corridor}:corridor", "--methods", "smart-a1",
             "--seeds", "0", "-o", str(tmp_path))
    assert p.returncode == 0, p.stderr
    assert "| corridor | Smart a=1 | 1/1 [21-100%] | 3 | 50.0 |" in p.stdout and "1 of 1 episodes" in p.stdout
