"""perception/drift.py on hand-made cells, and `eval features`' argument errors."""
import numpy as np
import pytest

from chungus_bullet.cli import main
from chungus_bullet.perception import drift

ASPHALT, CONCRETE, CAR, SKY = 0, 1, 27, 60


def test_frame_cells_keeps_pure_cells_with_their_median_depth():
    # a 4x4 image on a 2x2 grid: top-left sky, top-right mixed, bottom row pure
    cls = np.array([[SKY, SKY, CAR, ASPHALT],
                    [SKY, SKY, CAR, CAR],
                    [ASPHALT] * 4,
                    [ASPHALT, ASPHALT, CONCRETE, CONCRETE]], np.uint8)
    sky = cls == SKY
    depth = np.array([[50, 50, 3, 3], [50, 50, 3, 3], [1, 2, 7, 8], [3, 4, 9, 10]], np.float32)
    trav = np.where(cls == CAR, 0.0, 1.0).astype(np.float32)
    grid = np.arange(2 * 2 * 2, dtype=np.float32).reshape(2, 2, 2)      # D = 2
    c = drift.frame_cells(grid, cls, depth, trav, sky, frame=7, purity=0.95)
    # the top-right cell is 3/4 car: impure at 0.95; sky dropped; bottom-right is half concrete
    assert c.cls.tolist() == [ASPHALT]
    assert c.dist.tolist() == [3.0]                    # depths 1, 2, 3, 4: the upper middle
    assert c.features.tolist() == [[grid[0, 1, 0], grid[1, 1, 0]]]
    assert c.frame.tolist() == [7]
    c = drift.frame_cells(grid, cls, depth, trav, sky, purity=0.5)
    assert sorted(c.cls.tolist()) == [ASPHALT, ASPHALT, CAR]
    assert c.trav[c.cls == CAR].tolist() == [0.25]    # one asphalt pixel of four


def _cells(far_shift: float, n: int = 400, seed: int = 0) -> drift.Cells:
    """Asphalt and car cells at 0-10 m; asphalt's feature moves by `far_shift` towards the car's
    with distance beyond 3 m."""
    rng = np.random.default_rng(seed)
    dist = rng.uniform(0.5, 9.5, 2 * n)
    cls = np.repeat([ASPHALT, CAR], n)
    centre = np.where(cls[:, None] == ASPHALT, [1.0, 0.0], [0.0, 1.0])
    far = np.clip((dist - 3.0) / 3.0, 0, None)[:, None] * (cls[:, None] == ASPHALT)
    feats = centre + far_shift * far * np.array([-1.0, 1.0]) + 0.05 * rng.standard_normal((2 * n, 2))
    frame = rng.integers(0, 10, 2 * n)
    trav = np.where(cls == ASPHALT, 1.0, 0.0)
    return drift.Cells(feats.astype(np.float32), cls, dist, trav, frame)


def test_probe_and_confusion_see_drift_and_its_absence():
    fit = np.arange(0, 10, 2)
    still = _cells(0.0)
    p = drift.probe(still, fit)
    assert p["probe_ratio_4_6"] == pytest.approx(1.0, abs=0.02)
    assert drift.confusion(still)["share"] == 0.0
    moved = _cells(1.2)       # asphalt at 4-6 m: (0.6..-0.2, 0.4..1.2), car-like beyond 4.25 m
    p = drift.probe(moved, fit)
    assert p["bands"]["0-2"]["accuracy"] > 0.95
    assert p["probe_ratio_4_6"] < 0.8
    assert drift.confusion(moved)["share"] > 0.5
    assert drift.confusion(moved, (6.0, 10.0))["share"] == 1.0


def test_probe_skips_classes_it_barely_saw_near():
    c = _cells(0.0)
    rare = (c.cls == CAR) & (c.dist < 3)
    keep = ~rare | (np.cumsum(rare) <= 3)               # three near car cells: too few to learn
    p = drift.probe(c.where(keep), np.arange(0, 10, 2))
    assert p["bands"]["4-6"]["accuracy"] == 1.0         # only asphalt is scored


def test_head_hdr_carries_near_pairs_to_far_cells_without_drift():
    res = drift.evaluate_cells(_cells(0.0, n=300))
    for band in ("4-6", "6-10"):
        assert res["head"]["bands"][band]["hdr_0.25"] < 0.05
    assert res["cells"]["0-2"] > 0 and res["frames"] == 10


@pytest.mark.parametrize("bad", [["--frames", "2"], ["--world", "forest", "--kind", "lot"], ["--kind", "lot", "--seed", "-1"]])
def test_eval_features_bad_arguments(bad, capsys):
    assert main(["eval", "features", *bad]) == 2
    assert "error:" in capsys.readouterr().err
