"""The real `label` command in a real terminal (tmux): draws, redraws on resize, takes keys."""
import shutil
import subprocess
import sys
import time
import uuid
from pathlib import Path

import cv2
import pytest

from chungus_bullet.hil.session import read_label_records
from chungus_bullet.hil.termimage import LABEL_COLOURS

from .conftest import scene
from .screen import count_colour, parse

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.skipif(shutil.which("tmux") is None, reason="tmux not installed")


@pytest.fixture
def folder(tmp_path):
    d = tmp_path / "frames"
    d.mkdir()
    for i in range(3):
        rgb, _, _, _ = scene(i)
        cv2.imwrite(str(d / f"f{i}.png"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    return d


class Tmux:
    def __init__(self, cols, rows, command):
        self.sock = f"hiltest-{uuid.uuid4().hex[:8]}"
        self.t = "lab"
        self._run("new-session", "-d", "-s", self.t, "-x", str(cols), "-y", str(rows), command)
        self._run("set-option", "-t", self.t, "window-size", "manual")

    def _run(self, *args):
        return subprocess.run(["tmux", "-L", self.sock, *args], check=True, capture_output=True, text=True).stdout

    def capture(self, escapes=True):
        return self._run("capture-pane", "-p", *(["-e"] if escapes else []), "-t", self.t)

    def keys(self, *keys):
        self._run("send-keys", "-t", self.t, *keys)

    def resize(self, cols, rows):
        self._run("resize-window", "-t", self.t, "-x", str(cols), "-y", str(rows))

    def wait_for(self, text, timeout=90.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            screen = self.capture(escapes=False)
            if text in screen:
                return screen
            time.sleep(0.1)
        raise AssertionError(f"{text!r} never appeared; screen:\n{self.capture(escapes=False)}")

    def close(self):
        subprocess.run(["tmux", "-L", self.sock, "kill-server"], capture_output=True)


def _command(*args, env=""):
    py = sys.executable
    return (f"cd {ROOT} && env OMP_NUM_THREADS=1 COLORTERM=truecolor {env} {py} -m chungus_bullet.cli label "
            + " ".join(str(a) for a in args) + "; echo EXIT=$?; sleep 60")


def _image_rows(cells):
    return [r for r in cells if sum(ch == "\u2580" for ch, _, _ in r) > 10]


def _check_drawn(screen: str, cols: int, rows: int, ascii=False, cross=False):
    cells = parse(screen)
    assert all(len(r) <= cols for r in cells)
    if ascii:
        text = "\n".join("".join(c for c, _, _ in r) for r in cells)
        assert "+" in text or "x" in text or "=" in text
        assert "o" in text or "O" in text
        return
    img_rows = _image_rows(cells)
    img_cols = (cols - 2) / 2 if cross else cols
    assert len(img_rows) >= min(rows - 4, img_cols * 240 / 424 / 2) - 2     # the image fills the space it has
    crosshair = sum(count_colour(img_rows, c, tol=6) for c in LABEL_COLOURS.values())
    assert crosshair >= 8                                                   # arms of two crosshairs
    text = "".join(c for r in img_rows for c, _, _ in r)
    assert "1" in text and "2" in text
    assert "more" in "".join(c for r in cells for c, _, _ in r)


@pytest.mark.slow
@pytest.mark.parametrize("cols,rows", [(80, 24), (200, 60)])
def test_draws_image_and_crosshairs_and_takes_keys(folder, tmp_path, cols, rows):
    s = tmp_path / "session"
    tm = Tmux(cols, rows, _command(folder, "--session", s))
    try:
        tm.wait_for("1/1 intra")
        screen = tm.capture()
        _check_drawn(screen, cols, rows)
        tm.keys("2")
        tm.wait_for("2 is more traversable")
        tm.keys("Enter")
        tm.wait_for("1/2 intra")                       # next novel image: intra then cross
        recs = read_label_records(s / "labels.jsonl")
        assert [r.label.t for r in recs] == [1]
        tm.keys("1", "Enter")
        tm.wait_for("2/2 cross")
        _check_drawn(tm.capture(), cols, rows, cross=True)   # both images, one crosshair each
        tm.keys("q")
        tm.wait_for("EXIT=0")
        recs = read_label_records(s / "labels.jsonl")
        assert [(r.image, r.pair, r.label.t) for r in recs] == [("f0", 0, 1), ("f1", 0, -1)]   # the files' names
    finally:
        tm.close()


@pytest.mark.slow
def test_resize_redraws(folder, tmp_path):
    tm = Tmux(200, 60, _command(folder, "--session", tmp_path / "s"))
    try:
        tm.wait_for("1/1 intra")
        big = parse(tm.capture())
        tm.resize(80, 24)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            small = parse(tm.capture())
            if len(small) <= 25 and len(_image_rows(small)) >= 18 and max(len(r) for r in _image_rows(small)) <= 80:
                break
            time.sleep(0.1)
        _check_drawn(tm.capture(), 80, 24)
        assert len(_image_rows(big)) > 2 * len(_image_rows(small))
        tm.resize(120, 40)
        tm.wait_for("1/1 intra")
        time.sleep(0.5)
        _check_drawn(tm.capture(), 120, 40)
        tm.resize(30, 8)                                # too small: a message instead of the image
        tm.wait_for("too small")
        tm.keys("q")
        tm.wait_for("EXIT=0")
    finally:
        tm.close()


def test_ascii_mode_has_no_colour(folder, tmp_path):
    tm = Tmux(100, 30, _command(folder, "--session", tmp_path / "s", "--ascii"))
    try:
        tm.wait_for("1/1 intra")
        screen = tm.capture()
        _check_drawn(screen, 100, 30, ascii=True)
        assert "38;2;" not in screen and "48;2;" not in screen
        tm.keys("q")
        tm.wait_for("EXIT=0")
    finally:
        tm.close()


def test_too_small_terminal_exits_2_with_a_clear_message(folder, tmp_path):
    tm = Tmux(36, 10, _command(folder, "--session", tmp_path / "s"))
    try:
        screen = tm.wait_for("EXIT=2", timeout=60)
        flat = screen.replace("\n", "")
        assert "too small" in flat and "--show-image" in flat and "oracle" in flat
    finally:
        tm.close()


def test_not_a_terminal_exits_2_naming_the_alternatives(folder, tmp_path):
    p = subprocess.run([sys.executable, "-m", "chungus_bullet.cli", "label", str(folder), "--session",
                        str(tmp_path / "s")], cwd=ROOT, capture_output=True, text=True, stdin=subprocess.DEVNULL,
                       timeout=120)
    assert p.returncode == 2
    assert p.stderr.count("\n") == 1 and "--show-image" in p.stderr and "oracle" in p.stderr
