"""The labelling app driven by real key sequences (prompt_toolkit pipe input, dummy output)."""
import cv2
import numpy as np
import pytest
from prompt_toolkit.input import create_pipe_input
from prompt_toolkit.output import DummyOutput

from chungus_bullet.errors import UserError
from chungus_bullet.hil.annotators import PairRequest
from chungus_bullet.hil.labelui import HELP
from chungus_bullet.hil.selection import valid_mask
from chungus_bullet.hil.session import SessionStore
from chungus_bullet.hil.tui import build_label_app, check_terminal

from .conftest import H, W, scene

LEFT, RIGHT, UP, DOWN, TAB, ENTER, CTRL_C = "\x1b[D", "\x1b[C", "\x1b[A", "\x1b[B", "\t", "\r", "\x03"


def _requests(strategy="smart", predicted=(0, 1)):
    rgb, gt, sky, _ = scene(0)
    rgb2, _, sky2, _ = scene(1)
    pred = np.tile(np.linspace(0, 1, W, dtype=np.float32), (H, 1))
    v1, v2 = valid_mask((H, W), sky, 8), valid_mask((H, W), sky2, 8)
    return [PairRequest("000001", rgb, 60, 150, "000001", rgb, 300, 200, predicted[0], 0, 2, strategy,
                        pred_a=pred, pred_b=pred, valid_a=v1, valid_b=v1, frame_id="000001"),
            PairRequest("000001", rgb, 200, 120, "000000", rgb2, 100, 210, predicted[1], 1, 2, strategy,
                        pred_a=pred, pred_b=pred, valid_a=v1, valid_b=v2, frame_id="000001")]


def _run(keys, requests=None, store=None, **kw):
    requests = requests or _requests()
    confirmed, undone = [], []

    def on_confirm(req, label, seconds):
        confirmed.append(label)
        if store is not None:
            store.append_label(req.frame_id, req.frame_id, req.index, label, req.strategy, seconds)

    def on_undo(req, label):
        undone.append(label)
        if store is not None:
            store.undo_last(req.frame_id)

    with create_pipe_input() as inp:
        inp.send_text(keys + "q")      # a trailing q: a test that expected an exit fails instead of hanging
        app = build_label_app(requests, on_confirm=on_confirm, on_undo=on_undo, input=inp, output=DummyOutput(),
                              refresh_interval=None, **kw)
        result = app.run()
    return result, confirmed, undone, app.label_ui


def test_enter_confirms_the_predicted_label_first():
    result, confirmed, _, _ = _run(ENTER + ENTER)
    assert [l.t for l in result] == [0, 1]          # the network's predictions
    assert confirmed == result


@pytest.mark.parametrize("keys,t", [("1", -1), ("2", 1), ("=", 0), ("e", 0), (RIGHT, 1), (LEFT, -1), (" ", 1),
                                    (RIGHT + RIGHT, -1), (LEFT + LEFT, 1), ("21", -1)])
def test_label_keys_do_what_the_help_says(keys, t):
    result, _, _, _ = _run(keys + ENTER + ENTER)
    assert result[0].t == t
    assert result[1].t == 1


def test_confirmed_labels_land_in_the_store_with_the_right_t(tmp_path):
    with SessionStore.create(tmp_path / "s") as store:
        _run("2" + ENTER + "1" + ENTER, store=store)
    with SessionStore.open(tmp_path / "s") as again:
        recs = again.state.labels
    assert [(r.pair, r.label.t) for r in recs] == [(0, 1), (1, -1)]
    assert recs[0].label.intra and not recs[1].label.intra
    assert (recs[0].label.xa, recs[0].label.ya, recs[0].label.xb, recs[0].label.yb) == (60, 150, 300, 200)


def test_undo_reopens_the_last_confirmed_pair(tmp_path):
    with SessionStore.create(tmp_path / "s") as store:
        result, confirmed, undone, _ = _run("2" + ENTER + "u" + "1" + ENTER + "=" + ENTER, store=store)
    assert [l.t for l in confirmed] == [1, -1, 0]
    assert [l.t for l in undone] == [1]
    assert [l.t for l in result] == [-1, 0]
    with SessionStore.open(tmp_path / "s") as again:
        assert [(r.pair, r.label.t) for r in again.state.labels] == [(0, -1), (1, 0)]


def test_undo_with_nothing_confirmed_says_so():
    _, _, undone, ui = _run("u" + "q")
    assert undone == [] and "nothing to undo" in ui.message


def test_q_and_ctrl_c_quit_and_keep_what_was_confirmed(tmp_path):
    for key in ("q", CTRL_C):
        d = tmp_path / f"s{ord(key)}"
        with SessionStore.create(d) as store:
            result, confirmed, _, _ = _run("2" + ENTER + key, store=store)
        assert result is None and [l.t for l in confirmed] == [1]
        with SessionStore.open(d) as again:
            assert [r.label.t for r in again.state.labels] == [1]


def test_p_toggles_the_prediction_overlay():
    _, _, _, ui = _run("p" + "q")
    assert ui.overlay
    with_overlay = ui.image_lines(120, 30)
    ui.toggle_overlay()
    without = ui.image_lines(120, 30)
    assert with_overlay != without
    _, _, _, ui = _run("pp" + "q")
    assert not ui.overlay


def test_manual_mode_moves_the_active_crosshair_and_tab_switches():
    reqs = _requests("manual")
    keys = "lll" + RIGHT + DOWN + TAB + "kk" + LEFT + "L" + "2" + ENTER + ENTER
    result, _, _, _ = _run(keys, requests=reqs)
    a = result[0]
    assert (a.xa, a.ya) == (60 + 4 * 4, 150 + 4)                    # 4 steps right, one down
    assert (a.xb, a.yb) == (300 - 4 + 16, 200 - 8)                 # second crosshair after Tab
    assert a.t == 1
    assert (result[1].xa, result[1].ya) == (200, 120)              # untouched pair keeps its pixels


def test_manual_label_follows_the_prediction_until_set():
    reqs = _requests("manual", predicted=(1, 1))
    # prediction rises left -> right: moving crosshair 1 right of crosshair 2 flips the label to -1
    keys = "L" * 20 + ENTER + ENTER
    result, _, _, _ = _run(keys, requests=reqs)
    assert result[0].xa == 60 + 20 * 16 and result[0].t == -1
    keys = "L" * 20 + "2" + "h" + ENTER + ENTER           # a label set by key stays
    result, _, _, _ = _run(keys, requests=reqs)
    assert result[0].t == 1


def test_manual_mode_refuses_a_crosshair_on_the_sky():
    reqs = _requests("manual")
    keys = "K" * 10 + ENTER + "q"          # 160 px up: into the sky band
    result, confirmed, _, ui = _run(keys, requests=reqs)
    assert result is None and confirmed == []
    assert "sky" in ui.message


def test_status_line_shows_pair_strategy_time_and_help():
    _, _, _, ui = _run("q")
    s = ui.status_text(200)
    assert "pair 1/2" in s and "smart" in s and " s " in s and HELP in s
    assert len(ui.status_text(80)) <= 80 and "Enter" in ui.status_text(80)


def test_cross_pair_draws_both_images_with_one_crosshair_each():
    _, _, _, ui = _run(ENTER + "q")
    assert ui.i == 1
    lines = ui.image_lines(200, 58)
    text = ["".join(t for _, t in line) for line in lines]
    assert sum(l.count("1") for l in text) == 1 and sum(l.count("2") for l in text) == 1
    styles = " ".join(s for line in lines for s, _ in line)
    assert "#28dc28" in styles and "#eb2828" in styles      # label +1 on the cross pair: 1 red, 2 green


def test_ascii_mode_draws_crosshairs_with_role_characters():
    _, _, _, ui = _run("1q", mode="ascii")
    text = "\n".join("".join(t for _, t in line) for line in ui.image_lines(100, 30))
    assert "+" in text and "x" in text and "1" in text and "2" in text
    assert all(s in ("", "class:warning") for line in ui.image_lines(100, 30) for s, _ in line)


def test_small_terminal_shows_a_message_instead_of_the_image():
    _, _, _, ui = _run("q")
    text = "".join(t for line in ui.image_lines(30, 8) for _, t in line)
    assert "too small" in text


def test_saved_image_mode_writes_png_with_crosshairs(tmp_path):
    png = tmp_path / "view.png"
    _run("2" + ENTER + "q", show_image=png)
    img = cv2.imread(str(png))
    assert img is not None and img.shape[1] == 2 * W + 4 and img.shape[0] > H   # cross pair: side by side + legend
    rgb = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    assert (np.abs(rgb.astype(int) - (40, 220, 40)).sum(-1) < 10).any()          # a green crosshair


def test_not_a_terminal_names_saved_image_mode_and_scripted_annotators(tmp_path):
    with open(tmp_path / "f", "w") as f, pytest.raises(UserError) as e:
        check_terminal(f, f)
    msg = str(e.value)
    assert "--show-image" in msg and "oracle" in msg and "replay" in msg and "\n" not in msg


def test_status_line_says_why_the_robot_asks_in_plain_words():
    import dataclasses
    reqs = _requests()
    reqs[0] = dataclasses.replace(reqs[0], reason="reroute")
    _, _, _, ui = _run("q", requests=reqs)
    assert "re-routed: is this really an obstacle?" in ui.status_text(200)
    reqs[0] = dataclasses.replace(reqs[0], reason="unfamiliar")
    _, _, _, ui = _run("q", requests=reqs)
    assert "unfamiliar: what is this?" in ui.status_text(200)
    _, _, _, ui = _run("q")                                           # a novel image: no words needed
    assert "re-routed" not in ui.status_text(200) and "unfamiliar" not in ui.status_text(200)



def test_the_keys_say_what_they_do_skip_and_help(tmp_path):
    """1 / 2: that crosshair is more traversable, = equal; the answer is shown in words and as the
    network's guess until a key changes it; s skips a pair (no label saved); ? shows the keys; 3
    (the old "second more traversable") changes nothing and says why."""
    from chungus_bullet.hil.annotators import SKIP
    _, _, _, ui = _run("q")
    legend = "".join(t for _, t in ui.legend_fragments(200))
    assert "answer:" in legend and "(network's guess)" in legend
    _, _, _, ui = _run("2" + "q")
    legend = "".join(t for _, t in ui.legend_fragments(200))
    assert "answer: 2 is more traversable" in legend and "guess" not in legend
    _, _, _, ui = _run("3" + "q")
    assert "3 is not a key" in ui.message and not ui.touched[0]
    _, _, _, ui = _run("?" + "q")
    assert ui.help and any("crosshair 2 is more traversable" in t for row in ui.image_lines(120, 30) for _, t in row)
    with SessionStore.create(tmp_path / "s") as store:
        result, confirmed, _, _ = _run("s" + "1" + ENTER, store=store)
    assert result[0] is SKIP and result[1].t == -1 and [l.t for l in confirmed] == [-1]
    with SessionStore.open(tmp_path / "s") as again:
        assert [(r.pair, r.label.t) for r in again.state.labels] == [(1, -1)]
    assert "? help" in ui.status_text(200)
