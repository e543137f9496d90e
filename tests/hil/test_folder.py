"""A folder of ordinary images, end to end: label FOLDER -> labels.csv / labels.jsonl in the files'
own names and pixels -> train on the session -> eval hdr; and how images of any size are shown."""
import csv
import json

import cv2
import numpy as np
import pytest

from chungus_bullet.cli import main
from chungus_bullet.hil import labelui
from chungus_bullet.hil.annotators import PairRequest, ScriptedAnnotator
from chungus_bullet.hil.commands import run_label
from chungus_bullet.hil.labelui import DISPLAY_MAX, LabelUI
from chungus_bullet.labels import read_csv, relation_from_values
from chungus_bullet.run.config import RunConfig

from .conftest import scene

# (name, width, height, suffix): three sizes and aspects, two formats
IMAGES = (("road_640x480", 160, 120, ".png"), ("yard_wide", 212, 90, ".jpg"), ("zz_tall", 120, 160, ".jpeg"))


@pytest.fixture
def folder(tmp_path):
    """Mixed-size images with ground truth (for the oracle), a .txt and a corrupt image."""
    d = tmp_path / "my_images"
    (d / "gt").mkdir(parents=True)
    for i, (name, w, h, suffix) in enumerate(IMAGES):
        rgb, gt, _, _ = scene(i)
        rgb = cv2.resize(rgb, (w, h), interpolation=cv2.INTER_AREA)
        gt = cv2.resize(gt, (w, h), interpolation=cv2.INTER_NEAREST)
        cv2.imwrite(str(d / f"{name}{suffix}"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        np.save(d / "gt" / f"{name}.npy", gt)
    (d / "notes.txt").write_text("not an image")
    (d / "broken.png").write_bytes(b"\x89PNG\r\n\x1a\n truncated")
    return d


def test_folder_round_trip_label_train_eval(folder, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)                  # (eval's default output folder, runs/, goes here)
    session, ckpt = tmp_path / "session", tmp_path / "head.pt"
    assert main(["label", str(folder), "--annotator", "oracle", "--every-image", "--session", str(session)]) == 0
    out, err = capsys.readouterr()
    assert "label: 3 images (1 unreadable, skipped: broken.png), asked on 3" in out
    assert "skipped 1 other entries: notes.txt" in err and "broken.png: not a readable image; skipped" in err

    # labels.csv: W-RIZZ rows named by the files (with their extensions), each image's own width and
    # height (image B's too), coordinates in its pixels
    sizes = {name + suffix: (w, h) for name, w, h, suffix in IMAGES}
    with open(session / "labels.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert {r["imageA"] for r in rows} == set(sizes)
    assert all((int(r["width"]), int(r["height"])) == sizes[r["imageA"]] for r in rows)
    assert all((int(r["widthB"]), int(r["heightB"])) == sizes[r["imageB"]] for r in rows)
    assert any(r["imageA"] != r["imageB"] for r in rows)
    labels = read_csv(session / "labels.csv")
    journal = [json.loads(line) for line in (session / "labels.jsonl").read_text().splitlines()]
    assert [(l.image_a, l.xa, l.ya, l.image_b, l.xb, l.yb, l.t) for l in labels] == sorted(
        [(r["image_a"], r["xa"], r["ya"], r["image_b"], r["xb"], r["yb"], r["t"]) for r in journal if r["op"] == "label"],
        key=lambda r: [l.image_a for l in labels].index(r[0]))
    assert len(labels) == 5                      # an intra pair each, a cross pair for the 2nd and 3rd
    for l in labels:
        (wa, ha), (wb, hb) = sizes[l.image_a], sizes[l.image_b]
        assert 0 <= l.xa < wa and 0 <= l.ya < ha and 0 <= l.xb < wb and 0 <= l.yb < hb
        gt_a = np.load(folder / "gt" / f"{l.image_a.rsplit('.', 1)[0]}.npy")[l.ya, l.xa]
        gt_b = np.load(folder / "gt" / f"{l.image_b.rsplit('.', 1)[0]}.npy")[l.yb, l.xb]
        assert l.t == relation_from_values(gt_a, gt_b)   # t = 1: pixel 2 is more traversable
    for name, w, h, suffix in IMAGES:             # the session keeps each file as it is (never re-encoded)
        kept = session / "images" / f"{name}{suffix}"
        assert kept.read_bytes() == (folder / f"{name}{suffix}").read_bytes()
        assert cv2.imread(str(kept)).shape[:2] == (h, w)

    # train a head on the labelled session, then score it on those labels
    assert main(["train", str(session), "-o", str(ckpt)]) == 0
    out, _ = capsys.readouterr()
    assert f"features: 5 labels of {session}: 3 images" in out and "trained head on 5 pairs" in out
    assert ckpt.is_file()
    before = sorted(p.relative_to(session) for p in session.rglob("*"))
    assert main(["eval", "hdr", "--dataset", str(session), "--checkpoint", str(ckpt)]) == 0
    out, _ = capsys.readouterr()
    assert f"HDR on the labels of {session} (5 pairs:" in out and "HDR_0.5" in out
    assert (tmp_path / "runs" / "strips-session" / "strip_session.png").is_file()    # outside the session
    assert sorted(p.relative_to(session) for p in session.rglob("*")) == before

    # a folder of W-RIZZ labels beside its images (no session) trains too
    plain = tmp_path / "plain"
    plain.mkdir()
    (plain / "labels.csv").write_bytes((session / "labels.csv").read_bytes())
    for name, _, _, suffix in IMAGES:
        (plain / f"{name}{suffix}").write_bytes((session / "images" / f"{name}{suffix}").read_bytes())
    assert main(["train", str(plain), "-o", str(tmp_path / "plain.pt")]) == 0
    capsys.readouterr()


@pytest.mark.parametrize("make, args, says", [
    (lambda d: d, ["train", "{d}/my_images", "-o", "{d}/x.pt"], "images without labels: label them first"),
    (lambda d: d, ["train", "{d}/nothing", "-o", "{d}/x.pt"], "no such folder"),
    (lambda d: (d / "s").mkdir(), ["train", "{d}/s", "-o", "{d}/x.pt"], "neither a dataset"),
    (lambda d: d, ["train", "{d}/my_images", "-o", "{d}"], "is a folder"),
    (lambda d: ((d / "l").mkdir(), (d / "l" / "labels.csv").write_text(
        'imageA,imageB,width,height,labels\nghost,ghost,9,9,"(0,1,1,0,2,2,1)"\n')),
     ["train", "{d}/l", "-o", "{d}/x.pt"], "labels image 'ghost', but there is no ghost.png"),
    (lambda d: ((d / "l").mkdir(), (d / "l" / "labels.csv").write_text("imageA,imageB,width,height,labels\n")),
     ["train", "{d}/l", "-o", "{d}/x.pt"], "no labels yet"),
    (lambda d: d, ["label", "{d}/my_images/road_640x480.png", "--annotator", "oracle"], "an image; `label` takes the folder"),
])
def test_bad_labelled_folders_are_one_line(folder, tmp_path, capsys, make, args, says):
    make(tmp_path)
    assert main([a.format(d=tmp_path) for a in args]) == 2
    err = capsys.readouterr().err
    assert says in err and len(err.strip().splitlines()) == 1 and err.startswith("error: ")


def test_stale_csv_of_a_killed_session_is_refused(folder, tmp_path, capsys):
    session = tmp_path / "s"
    assert main(["label", str(folder), "--annotator", "oracle", "--every-image", "--session", str(session),
                 "--frames", "2"]) == 0
    with open(session / "labels.jsonl", "a") as f:       # a label journalled after the last export
        f.write("\n")
    capsys.readouterr()
    assert main(["train", str(session), "-o", str(tmp_path / "x.pt")]) == 2
    assert "is older than the session's journal" in capsys.readouterr().err


class Recorder(ScriptedAnnotator):
    """Answers 'equal' and keeps what the prompt would say."""
    def __init__(self):
        self.contexts = []

    def annotate(self, request):
        self.contexts.append(request.context)
        return 0


def test_prompt_says_image_n_of_the_folder(folder, tmp_path):
    ann = Recorder()
    s = run_label(str(folder), RunConfig().updated({"hil.annotator": "oracle"}), annotator_obj=ann, every_image=True,
                  session=str(tmp_path / "s"), log=lambda m: None)
    assert s["unreadable"] == ["broken.png"]
    firsts = [c.split(" | ")[0] for c in ann.contexts]
    assert firsts[0] == "image 1 of 3 (road_640x480.png)" and firsts[-1] == "image 3 of 3 (zz_tall.jpeg)"


def test_label_takes_the_config_tree_and_a_resume_keeps_the_sessions_settings(folder, tmp_path, monkeypatch, capsys):
    """label's flags, --config and --set are keys of the run's tree; the session records what it
    labels with, and --resume goes on with that, whatever the command line says now."""
    from chungus_bullet.hil import loop

    seen = []
    real = loop.HilLearner.__init__

    def spy(self, model, annotator, config, **kw):
        seen.append(config)
        real(self, model, annotator, config, **kw)
    monkeypatch.setattr(loop.HilLearner, "__init__", spy)
    s = tmp_path / "s"
    assert main(["label", str(folder), "--annotator", "oracle", "--alpha", "2", "--set", "hil.second_gap=2",
                 "--frames", "1", "--session", str(s)]) == 0
    meta = json.loads((s / "session.json").read_text())["config"]
    assert (meta["alpha"], meta["second_gap"], meta["annotator"], meta["seed"]) == (2.0, 2, "oracle", 0)
    assert seen[-1].alpha == 2.0 and seen[-1].second_gap == 2 and seen[-1].triggers.reroute is False
    assert seen[-1].triggers.unfamiliar == "off" and seen[-1].min_snr == RunConfig().perception.min_snr
    assert main(["label", "--resume", str(s), "--annotator", "oracle", "--alpha", "3", "--set", "hil.second_gap=5",
                 "--seed", "4"]) == 0
    assert (seen[-1].alpha, seen[-1].second_gap, seen[-1].seed) == (2.0, 2, 0)       # the session's own
    capsys.readouterr()
    assert main(["label", str(folder), "--set", "hil.alpah=2", "--session", str(tmp_path / "never")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: config: unknown key hil.alpah (did you mean hil.alpha?)"] and not (tmp_path / "never").exists()


def _request(rgb_a, rgb_b, xa=5, ya=5, xb=7, yb=7, strategy="smart"):
    same = rgb_b is rgb_a
    return PairRequest("a", rgb_a, xa, ya, "a" if same else "b", rgb_b, xb, yb, 0, 0, 1, strategy)


def test_cross_pair_images_keep_their_own_aspect(monkeypatch):
    """A panorama beside a portrait image: each drawn at its own aspect, never at the other's."""
    drawn = []
    real = labelui.render_cells

    def spy(rgb, cols, rows, mode="truecolor", crosshairs=()):
        drawn.append((rgb.shape[1] / rgb.shape[0], cols / (2 * rows)))
        return real(rgb, cols, rows, mode, crosshairs)

    monkeypatch.setattr(labelui, "render_cells", spy)
    pano, tall = np.zeros((100, 800, 3), np.uint8), np.zeros((400, 300, 3), np.uint8)
    for cols, rows in ((200, 57), (80, 21), (120, 30)):
        drawn.clear()
        LabelUI([_request(pano, tall)]).image_lines(cols, rows)
        assert len(drawn) == 2
        for image_aspect, cell_aspect in drawn:
            assert abs(cell_aspect / image_aspect - 1) < 0.25, (cols, rows, drawn)


def test_a_huge_image_is_drawn_from_a_small_copy_and_labelled_in_its_own_pixels():
    big = np.full((3000, 4000, 3), 90, np.uint8)
    ui = LabelUI([_request(big, big, 3900, 2900, 100, 2000, strategy="manual")])
    small, sc = ui._picture(0)
    assert max(small.shape[:2]) == DISPLAY_MAX and small.shape[1] / small.shape[0] == pytest.approx(4 / 3, rel=0.01)
    assert len(ui.image_lines(200, 57)) == 57
    ui.move(4, 0)                                 # one key press: 4 display pixels = 12.5 original ones
    assert ui.pos[0][0][0] == 3900 + round(4 / sc)
    labels = []
    ui.on_confirm = lambda r, lab, s: labels.append(lab)
    ui.set_label(1)
    assert ui.confirm()
    assert (labels[0].xa, labels[0].ya, labels[0].xb, labels[0].yb, labels[0].t) == (3900 + round(4 / sc), 2900, 100, 2000, 1)


def test_context_line_shortens_to_fit():
    rgb = np.zeros((40, 60, 3), np.uint8)
    req = _request(rgb, rgb)
    req.context = "image 3 of 12 (IMG_2041) | 17 labels so far | sim time 12.3 s | why: novel: unlike every image labelled so far"
    ui = LabelUI([req])
    assert ui.header_text(200) == req.context
    assert ui.header_text(80) == "image 3 of 12 (IMG_2041) | 17 labels so far | sim time 12.3 s | why: novel"
    assert ui.header_text(50) == "image 3 of 12 (IMG_2041) | 17 labels | t 12.3 s | novel"[:50]


def test_a_session_from_before_file_names_resumes_under_its_stems(folder, tmp_path, capsys):
    """A folder session recorded when ids were the names without their suffix goes on as it was:
    its done images are not asked again and new ones get stem ids too (PNG copies)."""
    from chungus_bullet.hil.session import SessionStore
    from chungus_bullet.labels import PairLabel

    s = tmp_path / "old"
    with SessionStore.create(s, {"source": str(folder), "selection": "smart", "alpha": 1.0, "metric": "l2",
                                 "seed": 0, "frame_every": 5, "frames": None, "renderer": "auto",
                                 "annotator": "oracle", "label_noise": 0.0, "every_image": True}) as st:
        rgb = cv2.cvtColor(cv2.imread(str(folder / "road_640x480.png")), cv2.COLOR_BGR2RGB)
        st.save_image("road_640x480", rgb, gt=np.load(folder / "gt" / "road_640x480.npy"))
        st.append_label("road_640x480", "road_640x480", 0, PairLabel("road_640x480", 5, 60, "road_640x480", 100, 100, 0))
        st.mark_done("road_640x480", "road_640x480")
    assert main(["label", "--resume", str(s), "--annotator", "oracle"]) == 0
    capsys.readouterr()
    names = {r["imageA"] for r in csv.DictReader(open(s / "labels.csv"))}
    assert names == {"road_640x480", "yard_wide", "zz_tall"}
    assert sorted(p.name for p in (s / "images").glob("*") if ".gt" not in p.name) == [
        "road_640x480.png", "yard_wide.png", "zz_tall.png"]
    journal = [json.loads(x) for x in (s / "labels.jsonl").read_text().splitlines()]
    assert sum(1 for r in journal if r["op"] == "label" and r["image"] == "road_640x480") == 1   # not asked again
