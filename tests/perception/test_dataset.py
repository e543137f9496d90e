"""Dataset maker and the train / eval commands on a tiny dataset rendered by the simulator."""
import csv
import json

import numpy as np
import pytest

from chungus_bullet.cli import main
from chungus_bullet.errors import UserError
from chungus_bullet.labels import read_csv
from chungus_bullet.perception.dataset import DatasetConfig, Dataset, _drop_near_duplicates, _split_counts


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
    assert "HDR_0.1" in text and (tmp_path / "s" / "strip_dark_lot.png").is_file()
    assert main(["eval", "novelty", "--dataset", str(out), "--backbone", "embedded"]) == 0
    text = capsys.readouterr().out
    assert "L2" in text and "Cosine" in text and "ROC-AUC" in text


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
