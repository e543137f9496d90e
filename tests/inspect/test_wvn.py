"""inspect/wvn.py: `chungus-bullet inspect wvn WORLD`: WVN after its demonstration, per distance band."""
import io
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from chungus_bullet.cli import main
from chungus_bullet.inspect.wvn import LETHAL, print_tally, tally, wvn_report


class FixedPredictor:
    """WVN's two outputs as given: traversability and confidence images."""

    def __init__(self, trav, conf):
        self.trav, self.conf = trav, conf

    def assess(self, frame, tick):
        return self.trav, None

    def confidence_image(self, shape):
        return self.conf


def test_tally_bands_free_ground_by_depth_and_counts_solid_objects_below_lethal():
    H, W = 4, 5
    depth = np.repeat(np.array([1.0, 2.5, 3.5, 5.0])[:, None], W, axis=1)       # one row per band
    cls = np.zeros((H, W), np.int64)                   # asphalt
    cls[:, 0] = 27                                     # a car in the first column
    truth = np.where(cls == 27, 0.0, 1.0)
    trav = np.full((H, W), 0.9)
    trav[:, 0] = 0.1                                   # the car below lethal
    trav[3, 1] = 0.1                                   # and one far ground pixel
    frame = SimpleNamespace(depth=depth, class_ids=cls, traversability=truth)
    classes, bands, solid = tally(FixedPredictor(trav, np.full((H, W), 0.5)), [frame, frame])
    assert solid == [8, 8]
    assert classes["car"][0] == 8 and classes["asphalt"][0] == 32
    assert bands[(0, 2)] == [8, pytest.approx(7.2), pytest.approx(4.0), 0]
    assert bands[(4, 6)][0] == 8 and bands[(4, 6)][3] == 2
    out = io.StringIO()
    print_tally(classes, bands, solid, out)
    text = out.getvalue()
    assert "4-6 m" in text and "25.0%" in text and "solid objects within 6 m" in text and "100.0%" in text
    assert LETHAL == 0.2


@pytest.mark.parametrize("argv, message", [
    (["nowhere"], "error: unknown world 'nowhere'"),
    (["lot", "--demo-s", "0"], "error: --demo-s must be > 0 seconds, got 0"),
])
def test_bad_input_is_one_line_and_exit_2(capsys, argv, message):
    assert main(["inspect", "wvn", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(message)


@pytest.mark.slow
def test_a_short_demonstration_draws_the_picture_and_the_band_table(tmp_path):
    out = io.StringIO()
    res = wvn_report("lot", 0, 6.0, tmp_path / "wvn.png", out)
    img = cv2.imread(str(tmp_path / "wvn.png"))
    assert img.shape == (3 * 270, 2 * 424, 3)
    text = out.getvalue()
    assert text.startswith("demonstration: ") and "0-2 m" in text and "asphalt" in text
    assert res["bands"][(0, 2)][0] > 0 and res["classes"]["asphalt"][0] > 0
