"""Session store: fsynced journal, torn tails, undo, export; kill -9 + resume loses nothing."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from chungus_bullet.errors import UserError
from chungus_bullet.hil.session import SessionStore, read_label_records
from chungus_bullet.labels import PairLabel, read_csv

from .conftest import scene

ROOT = Path(__file__).resolve().parents[2]


def _lab(i, t=1):
    return PairLabel(f"{i:06d}", 10, 20, f"{i:06d}", 100, 200, t)


def test_labels_are_journalled_and_reopened(tmp_path):
    with SessionStore.create(tmp_path / "s", {"seed": 3}) as st:
        st.append_label("000000", "000000", 0, _lab(0, 1))
        st.append_label("000001", "000001", 0, _lab(1, -1))
        st.mark_done("000001", "000001")
    with SessionStore.open(tmp_path / "s") as st:
        assert [l.t for l in st.labels] == [1, -1]
        assert st.done_images() == ["000001"] and st.config == {"seed": 3}


def test_undo_is_journalled(tmp_path):
    with SessionStore.create(tmp_path / "s") as st:
        st.append_label("a", "a", 0, _lab(0, 1))
        st.append_label("a", "a", 1, _lab(0, 0))
        assert st.undo_last("a").pair == 1
        st.append_label("a", "a", 1, _lab(0, -1))
        assert st.undo_last("b") is None
    recs = read_label_records(tmp_path / "s" / "labels.jsonl")
    assert [(r.pair, r.label.t) for r in recs] == [(0, 1), (1, -1)]


def test_torn_last_line_is_ignored_and_cut(tmp_path):
    with SessionStore.create(tmp_path / "s") as st:
        st.append_label("a", "a", 0, _lab(0, 1))
        st.append_label("a", "a", 1, _lab(0, 0))
    j = tmp_path / "s" / "labels.jsonl"
    data = j.read_bytes()
    j.write_bytes(data + data.splitlines(keepends=True)[-1][:25])      # died mid-write
    with SessionStore.open(tmp_path / "s") as st:
        assert [l.t for l in st.labels] == [1, 0]
        st.append_label("a", "a", 2, _lab(0, -1))
    assert j.read_bytes().startswith(data)
    with SessionStore.open(tmp_path / "s") as st:
        assert [l.t for l in st.labels] == [1, 0, -1]


def test_a_corrupt_middle_line_is_a_user_error(tmp_path):
    with SessionStore.create(tmp_path / "s") as st:
        st.append_label("a", "a", 0, _lab(0, 1))
        st.append_label("a", "a", 1, _lab(0, 0))
    j = tmp_path / "s" / "labels.jsonl"
    lines = j.read_bytes().splitlines(keepends=True)
    j.write_bytes(b"garbage\n" + lines[1])
    with pytest.raises(UserError):
        SessionStore.open(tmp_path / "s")


def test_create_refuses_an_existing_session_and_open_a_non_session(tmp_path):
    SessionStore.create(tmp_path / "s").close()
    with pytest.raises(UserError, match="--resume"):
        SessionStore.create(tmp_path / "s")
    with pytest.raises(UserError):
        SessionStore.open(tmp_path / "nothing")


def test_images_roundtrip_losslessly(tmp_path):
    rgb, gt, sky, _ = scene(1)
    with SessionStore.create(tmp_path / "s") as st:
        st.save_image("000001", rgb, sky=sky, gt=gt)
        r2, s2, g2 = st.load_image("000001")
    assert np.array_equal(r2, rgb) and np.array_equal(s2, sky) and np.array_equal(g2, gt)


def test_export_csv_is_the_reference_format(tmp_path):
    with SessionStore.create(tmp_path / "s") as st:
        st.append_label("a", "a", 0, PairLabel("a", 1, 2, "a", 3, 4, 1))
        st.append_label("a", "a", 1, PairLabel("a", 5, 6, "b", 7, 8, -1))
        p = st.export_csv()
    assert read_csv(p) == [PairLabel("a", 1, 2, "a", 3, 4, 1), PairLabel("a", 5, 6, "b", 7, 8, -1)]
    # the reference's five columns, then image B's size (a cross-image row's second image)
    assert p.read_text().splitlines()[0] == "imageA,imageB,width,height,labels,widthB,heightB"


# ----------------------------------------------------------------------------- kill -9 and resume

def _image_folder(root: Path, n: int = 10) -> Path:
    d = root / "frames"
    (d / "gt").mkdir(parents=True)
    (d / "sky").mkdir()
    for i in range(n):
        rgb, gt, sky, _ = scene(i % 5, dark=i >= 6)
        cv2.imwrite(str(d / f"f{i:03d}.png"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        np.save(d / "gt" / f"f{i:03d}.npy", gt)
        cv2.imwrite(str(d / "sky" / f"f{i:03d}.png"), sky.astype(np.uint8) * 255)
    return d


def _label_cmd(*args):
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(ROOT))
    return [sys.executable, "-m", "chungus_bullet.cli", "label", *args], env


def _head(session: Path):
    return torch.load(session / "head.pt", map_location="cpu", weights_only=False)


@pytest.mark.slow
def test_kill_9_then_resume_loses_no_label_and_gives_the_same_head(tmp_path):
    frames = _image_folder(tmp_path)
    common = ["--annotator", "oracle", "--label-noise", "0.2", "--seed", "7"]
    cmd, env = _label_cmd(str(frames), "--session", str(tmp_path / "ref"), *common)
    subprocess.run(cmd, env=env, check=True, capture_output=True, timeout=300)
    ref = _head(tmp_path / "ref")
    ref_labels = read_label_records(tmp_path / "ref" / "labels.jsonl")
    assert len(ref_labels) >= 5

    for kill_after in (1, 4, len(ref_labels) - 1):
        s = tmp_path / f"killed{kill_after}"
        cmd, env = _label_cmd(str(frames), "--session", str(s), *common)
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        j = s / "labels.jsonl"
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline:
            if j.exists() and j.read_bytes().count(b'"op": "label"') >= kill_after:
                break
            time.sleep(0.005)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        before = read_label_records(j)
        assert len(before) >= kill_after                     # nothing confirmed was lost
        cmd, env = _label_cmd("--resume", str(s), "--annotator", "oracle", "--label-noise", "0.2")
        subprocess.run(cmd, env=env, check=True, capture_output=True, timeout=300)
        after = read_label_records(j)
        assert [r.label for r in after[:len(before)]] == [r.label for r in before]
        assert [r.label for r in after] == [r.label for r in ref_labels]
        head = _head(s)
        assert head["digest"] == ref["digest"]
        for k, v in ref["state"]["head"].items():
            assert torch.equal(v, head["state"]["head"][k]), k   # bit for bit
        assert (s / "labels.csv").read_text() == (tmp_path / "ref" / "labels.csv").read_text()
