"""The labelling screen's words and pictures: live label counts, the key line, the prediction
overlay's colour scale, and the saved PNG at the image's own size."""
import cv2
import numpy as np

from chungus_bullet.hil.annotators import PairRequest
from chungus_bullet.hil.labelui import HELP, HELP_MANUAL, LabelUI


def _req(rgb_a, rgb_b=None, index=0, total=2, labels_before=None, context=""):
    rgb_b = rgb_a if rgb_b is None else rgb_b
    pred = np.tile(np.linspace(0, 1, rgb_a.shape[1], dtype=np.float32), (rgb_a.shape[0], 1))
    r = PairRequest("a.jpg", rgb_a, 5, 5, "a.jpg" if rgb_b is rgb_a else "b.png", rgb_b, 9, 9, 1, index, total,
                    "smart", pred_a=pred, pred_b=np.zeros(rgb_b.shape[:2], np.float32))
    r.context, r.labels_before = context, labels_before
    return r


def test_the_label_count_includes_this_images_confirmed_pairs_singular_and_plural():
    rgb = np.zeros((40, 60, 3), np.uint8)
    ctx = "image 2 (a.jpg) | 0 labels so far | why: novel"
    ui = LabelUI([_req(rgb, index=0, labels_before=0, context=ctx), _req(rgb, index=1, labels_before=0, context=ctx)])
    assert "0 labels so far" in ui.header_text(200)
    ui.confirm()
    assert "| 1 label so far |" in ui.header_text(200)
    ui.undo()
    assert "0 labels so far" in ui.header_text(200)
    ui.skip()                                                 # a skipped pair is no label
    assert "0 labels so far" in ui.header_text(200)
    assert "nothing to undo" not in ui.message
    fresh = LabelUI([_req(rgb, labels_before=3, context="image 1 (a.jpg) | 3 labels so far")])
    fresh.undo()
    assert fresh.message.startswith("nothing to undo on this image yet")


def test_the_key_line_names_p_and_u():
    for line in (HELP, HELP_MANUAL):
        assert "p overlay" in line and "u undo" in line


def test_the_overlay_shows_its_colour_scale_instead_of_the_answer_key(tmp_path):
    rgb = np.full((40, 60, 3), 120, np.uint8)
    ui = LabelUI([_req(rgb)], show_image=tmp_path / "v.png")
    text = "".join(t for _, t in ui.legend_fragments(200))
    assert "\u25a0 more traversable" in text and "predicted" not in text
    plain = cv2.imread(str(tmp_path / "v.png"))
    ui.toggle_overlay()
    frags = ui.legend_fragments(200)
    text = "".join(t for _, t in frags)
    assert "predicted traversability 0" in text and text.count("\u2588") == 8
    assert "\u25a0" not in text and "less traversable" not in text and "answer:" in text    # no colour key
    assert frags[1][0] != frags[8][0]                          # red ... green
    over = cv2.imread(str(tmp_path / "v.png"))
    assert over.shape == plain.shape and not np.array_equal(over[:40], plain[:40])   # the image, coloured
    asc = LabelUI([_req(rgb)], mode="ascii")
    asc.toggle_overlay()
    assert "R Y G" in "".join(t for _, t in asc.legend_fragments(200))


def test_the_saved_png_is_the_image_at_its_own_size(tmp_path):
    big = np.full((1080, 1920, 3), 90, np.uint8)
    LabelUI([_req(big)], show_image=tmp_path / "v.png")
    png = cv2.imread(str(tmp_path / "v.png"))
    assert png.shape[1] == 1920 and png.shape[0] > 1080                       # full size, the legend below
    small = np.full((240, 320, 3), 90, np.uint8)
    LabelUI([_req(big, small)], show_image=tmp_path / "x.png")               # a cross pair: the taller's height
    png = cv2.imread(str(tmp_path / "x.png"))
    assert png.shape[1] == 1920 + 4 + 1440 and png.shape[0] > 1080


def test_n_draws_fresh_points_for_the_pair_from_the_learner(tmp_path):
    from .test_tui import ENTER, _run

    rgb = np.full((60, 80, 3), 100, np.uint8)
    draws = []

    def fresh():
        draws.append(1)
        return PairRequest("a.jpg", rgb, 10 + len(draws), 12, "a.jpg", rgb, 70, 50, -1, 0, 1, "smart",
                           redraw=fresh)

    first = _req(rgb, total=1)
    first.redraw = fresh
    result, confirmed, _, ui = _run("n" + "n" + ENTER, requests=[first])
    assert len(draws) == 2 and ui.message.startswith("saved") is False
    assert [(l.xa, l.ya, l.xb, l.yb, l.t) for l in result] == [(12, 12, 70, 50, -1)]    # the second draw's
    plain = LabelUI([_req(rgb)])
    plain.redraw()
    assert "cannot be drawn again" in plain.message
