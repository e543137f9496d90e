"""Dataset maker and the train / eval commands on a tiny dataset rendered by the simulator."""
import csv
import json

import numpy as np
import pytest

from chungus_bullet.cli import main
from chungus_bullet.errors import UserError
from chungus_bullet.labels import read_csv
from chungus_bullet.perception.dataset import Dataset, DatasetConfig, _drop_near_duplicates, _split_counts


def test_split_counts_and_config():
    assert _split_counts(858) == [215, 215, 214, 214]
    assert _split_counts(4000) == [1000] * 4
    assert DatasetConfig().n_val == 858 and DatasetConfig().images == 4858
    with pytest.raises(UserError):
        DatasetConfig(images=3)


def test_near_duplicate_filter():
    train = [(0.0, 0.0, 0.0), (5.0, 0.0, 0.0)]
    val = [(0.5, 0.0, 0.1), (0.5, 0.0, 3.0), (10.0, 0.0, 0.0)]
    assert _drop_near_duplicates(val, train, 2.0, 0.8) == val[1:]


@pytest.mark.slow
def test_make_train_eval(tmp_path, capsys):
    out = tmp_path / "ds"
    assert main(["dataset", "make", "-o", str(out), "--images", "16", "--seed", "5", "--worlds-per-env", "1"]) == 0
    ds = Dataset.load(out)
    assert len(ds.names("train")) == 12 and len(ds.names("val")) == 4
    assert set(ds.environments) == {"forest", "warehouse", "lot", "dark_lot"}
    meta = json.loads((out / "meta.json").read_text())
    assert meta["counts"]["train"]["images"] == 12
    labels = read_csv(out / "labels_train.csv")
    assert labels and all(l.image_a in ds.by_name and l.image_b in ds.by_name for l in labels)
    assert any(not l.intra for l in labels)
    for l in labels[:20]:            # never on sky / unlabelable pixels, t from the ground truth
        ga, gb = ds.gt(l.image_a)[l.ya, l.xa], ds.gt(l.image_b)[l.yb, l.xb]
        assert np.isfinite(ga) and np.isfinite(gb)
        d = gb - ga
        assert l.t == (0 if abs(d) <= 0.1 + 0.01 else int(np.sign(d))) or abs(abs(d) - 0.1) < 0.01
    # trajectories are wholly in one split, and world seeds are fresh (not the presets' 0)
    with open(out / "frames.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert all(int(r["world_seed"]) >= 1000 for r in rows)
    traj_split = {}
    for r in rows:
        traj_split.setdefault((r["world_seed"], r["trajectory"]), set()).add(r["split"])
    assert all(len(s) == 1 for s in traj_split.values())
    ck = tmp_path / "big.pt"
    assert main(["train", str(out), "-o", str(ck), "--backbone", "embedded", "--steps", "20", "--lr", "0.005"]) == 0
    for bad in (["--steps", "0"], ["--lr", "0"]):
        assert main(["train", str(out), "-o", str(tmp_path / "bad.pt"), "--backbone", "embedded"] + bad) == 2
        assert "error: --" in capsys.readouterr().err and not (tmp_path / "bad.pt").exists()
    assert main(["eval", "hdr", "--dataset", str(out), "--checkpoint", str(ck), "--strips", str(tmp_path / "s")]) == 0
    text = capsys.readouterr().out
    assert (tmp_path / "s" / "strip_dark_lot.png").is_file()
    _check_hdr_text(text, read_csv(out / "labels_val.csv"))
    assert main(["eval", "novelty", "--dataset", str(out), "--backbone", "embedded"]) == 0
    _check_novelty_text(capsys.readouterr().out, set(ds.environments))


def _numbers(line: str) -> list[float]:
    return [float(v) for v in line.split()[1:]]


def _check_hdr_text(text: str, labels) -> None:
    """The pair counts are the validation labels'; each HDR is a rate, and the all-pairs row is
    the pair-weighted mean of the equal and unequal rows (HDR_delta: paper Sec. IV)."""
    import re
    n, n_eq, n_un = map(int, re.search(r"\((\d+) pairs: (\d+) equal, (\d+) unequal\)", text).groups())
    assert (n, n_eq) == (len(labels), sum(l.t == 0 for l in labels)) and n_eq + n_un == n
    lines = text.splitlines()
    head = next(i for i, line in enumerate(lines) if "HDR_0.1" in line)
    assert lines[head].split() == ["HDR_0.1", "HDR_0.25", "HDR_0.5"]
    rows = {line.split()[0]: _numbers(line) for line in lines[head + 1: head + 4]}
    assert list(rows) == ["all", "equal", "unequal"]
    for k in range(3):
        assert all(0.0 <= rows[r][k] <= 1.0 for r in rows)
        assert rows["all"][k] == pytest.approx((rows["equal"][k] * n_eq + rows["unequal"][k] * n_un) / n, abs=1e-3)
    # a wider band predicts "equal" more often: fewer errors on equal pairs, more on unequal ones
    assert rows["equal"][0] >= rows["equal"][1] >= rows["equal"][2]
    assert rows["unequal"][0] <= rows["unequal"][1] <= rows["unequal"][2]


def _check_novelty_text(text: str, envs: set) -> None:
    """Accuracy, F1, ROC-AUC and PR-AUC are rates; the L2 row is the mean of the per-environment rows."""
    lines = text.splitlines()
    head = next(i for i, line in enumerate(lines) if "ROC-AUC" in line)
    assert lines[head].split() == ["Distance", "Accuracy", "F1", "ROC-AUC", "PR-AUC"]
    mean = {line.split()[0]: _numbers(line) for line in lines[head + 1: head + 3]}
    assert list(mean) == ["L2", "Cosine"]
    per = lines[lines.index("per environment (L2):") + 1:]
    per_env = {line.split()[0]: [float(v) for v in line.split()[1:5]] for line in per if "tau=" in line}
    assert set(per_env) == envs
    for vals in [*mean.values(), *per_env.values()]:
        assert len(vals) == 4 and all(0.0 <= v <= 1.0 for v in vals)
    assert np.allclose(mean["L2"], np.mean(list(per_env.values()), axis=0), atol=1.5e-3)


def test_bad_dataset_dir(tmp_path):
    with pytest.raises(UserError):
        Dataset.load(tmp_path)


def test_approach_trajectories_drive_up_to_a_hazard():
    """The dataset's approach trajectories end next to (or, for water and mud, inside) a hazard
    and face it, so the model sees what a robot sees just before it drives into one."""
    import math

    from chungus_bullet.perception.dataset import ScriptedDriver
    from chungus_bullet.sim.generate import generate_world
    from chungus_bullet.sim.planner import plan_grid
    grid = plan_grid(generate_world("lot", 1001))
    driver = ScriptedDriver(grid, np.random.default_rng(0), 1.0)
    hazard = (grid.traversability < 0.5) | grid.solid
    n_ok = 0
    for _ in range(10):
        traj = driver.approach(5)
        assert 1 <= len(traj) <= 5
        x, y, yaw = traj[-1]
        # the hazard lies ahead of the last frame within ~1 m
        ahead = [(x + d * math.cos(yaw), y + d * math.sin(yaw)) for d in np.arange(0.0, 1.6, 0.05)]
        n_ok += any(hazard[tuple(grid.to_cell(np.array(q)))] for q in ahead)
        # frames get closer to the last one, each facing roughly the same way
        d = [math.hypot(p[0] - x, p[1] - y) for p in traj]
        assert d == sorted(d, reverse=True)
    assert n_ok >= 8          # yaw jitter (0.25 rad) can make the ray miss a small footprint
    assert driver.approach(0) == []
