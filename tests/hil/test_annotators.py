"""Annotators of your own: loading "package.module:Class", what an answer may be, and a failing
annotator that ends the session in one line with every confirmed label kept."""
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from chungus_bullet.errors import UserError
from chungus_bullet.hil.annotators import (
    SKIP,
    AnnotatorError,
    PairRequest,
    ScriptedAnnotator,
    as_answer,
    load_annotator,
    make_annotator,
)
from chungus_bullet.labels import PairLabel

REPO = Path(__file__).resolve().parents[2]


def _request(**kw):
    img = np.zeros((8, 8, 3), np.uint8)
    base = dict(image_a="000001", rgb_a=img, xa=1, ya=2, image_b="000001", rgb_b=img, xb=5, yb=6, predicted_t=0,
                index=0, total=1, strategy="smart", gt_a=1.0, gt_b=0.0)
    base.update(kw)
    return PairRequest(**base)


@pytest.fixture()
def user_module(tmp_path, monkeypatch):
    (tmp_path / "my_annotators.py").write_text(textwrap.dedent('''
        from chungus_bullet.hil.annotators import SKIP, ScriptedAnnotator

        class Always(ScriptedAnnotator):
            def __init__(self, seed=0):
                self.seed = seed
            def annotate(self, request):
                return 1

        class Bare:                         # only annotate(): wrapped as a scripted annotator
            def annotate(self, request):
                return SKIP if request.index else 0

        class Broken(ScriptedAnnotator):
            def __init__(self):
                self.n = 0
            def annotate(self, request):
                self.n += 1
                if self.n > 3:
                    raise RuntimeError("my network went down")
                return request.label(0)

        class Liar(ScriptedAnnotator):
            def annotate(self, request):
                return "yes"

        class NeedsArgs:
            def __init__(self, path):
                pass
    '''))
    monkeypatch.syspath_prepend(str(tmp_path))
    return "my_annotators"


def test_answers_are_labels_t_skip_or_quit():
    r = _request()
    assert as_answer(1, r) == r.label(1) and as_answer(np.int64(-1), r).t == -1
    assert as_answer(SKIP, r) is SKIP and as_answer(None, r) is None
    lab = PairLabel("000001", 3, 3, "000001", 4, 4, 0)
    assert as_answer(lab, r) is lab
    for bad in ("yes", 2, True, 0.5, (1, 2)):
        with pytest.raises(AnnotatorError, match="pair 1 of image 000001"):
            as_answer(bad, r)


def test_a_users_class_loads_by_name_and_gets_the_seed(user_module):
    a = load_annotator(f"{user_module}:Always", seed=7)
    assert isinstance(a, ScriptedAnnotator) and a.seed == 7
    assert a.annotate_image([_request()]) == [_request().label(1)]
    b = make_annotator(f"{user_module}:Bare")
    confirmed = []
    out = b.annotate_image([_request(), _request(index=1)], on_confirm=lambda r, lab, s: confirmed.append(s))
    assert out == [_request().label(0), SKIP] and confirmed == [1.5]            # a skip is charged nothing


@pytest.mark.parametrize("spec,message", [
    ("no_such_module_xyz:A", "cannot import no_such_module_xyz"),
    ("{m}:Missing", "has no class Missing"),
    ("{m}:NeedsArgs", "NeedsArgs() failed (TypeError"),
    ("justaname", "unknown annotator"),
])
def test_a_wrong_annotator_is_one_user_error(user_module, spec, message):
    with pytest.raises(UserError) as e:
        make_annotator(spec.format(m=user_module))
    assert message in str(e.value) and "\n" not in str(e.value)


def test_a_failing_annotator_ends_the_run_in_one_line_and_keeps_its_labels(user_module, tmp_path):
    """The annotator raises on its 4th pair: `run` says so in one `error:` line (exit 2), the
    session keeps the 3 labels it confirmed, and result.json records the error."""
    world = tmp_path / "corridor.json"
    from ..nav.worlds import corridor_world
    world.write_text(json.dumps(corridor_world()))
    out = tmp_path / "run"
    env = {"PYTHONPATH": f"{tmp_path}:{REPO}", "PATH": "/usr/bin:/bin", "OMP_NUM_THREADS": "1"}
    p = subprocess.run([sys.executable, "-m", "chungus_bullet.cli", "run", "--world", str(world), "--annotator",
                        f"{user_module}:Broken", "-o", str(out), "--set", "output.status=false"],
                       capture_output=True, text=True, cwd=REPO, env=env)
    assert p.returncode == 2, p.stderr
    errors = [line for line in p.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "Broken failed on image" in errors[0] and "my network went down" in errors[0]
    assert "Traceback" not in p.stderr and "continue with: chungus-bullet run --resume" in p.stdout
    labels = [json.loads(x) for x in (out / "session" / "labels.jsonl").read_text().splitlines()]
    assert len([x for x in labels if x["op"] == "label"]) == 3
    res = json.loads((out / "result.json").read_text())
    assert res["outcome"] == "error" and "my network went down" in res["failure_reason"]


def test_a_lying_annotator_is_refused_with_what_it_said(user_module, tmp_path):
    from chungus_bullet.run import RunConfig, run_episode

    from ..nav.worlds import corridor_spec
    r = run_episode(RunConfig(method="chungus").updated({"output.status": False, "output.dir": str(tmp_path)}),
                    corridor_spec(), annotator=load_annotator(f"{user_module}:Liar"))
    assert r.outcome == "error" and "Liar answered 'yes'" in r.failure_reason and r.labels == 0


def test_the_example_annotators_label_what_they_say(tmp_path):
    sys.path.insert(0, str(REPO))
    try:
        unsure = load_annotator("examples.annotators:UnsureIsEqual", seed=1)
        obstacles = load_annotator("examples.annotators:ObstaclesOnly")
    finally:
        sys.path.remove(str(REPO))
    near = _request(gt_a=0.9, gt_b=0.7)
    assert unsure.annotate_image([near]) == [near.label(0)]          # within its 0.3: "equal"
    assert obstacles.annotate_image([near]) == [SKIP]                # no obstacle in the pair
    block = _request(gt_a=1.0, gt_b=0.0)
    assert obstacles.annotate_image([block]) == [block.label(-1)]
    assert unsure.annotate(_request(gt_a=None, gt_b=None)) is SKIP


def test_the_manual_oracle_picks_what_the_head_gets_wrong_and_ground_it_gets_right():
    """selection "manual": pixel 1 on the head's worst error in view, pixel 2 on traversable ground
    it gets right (40 px away in an intra pair); 3.3 s charged per label."""
    from chungus_bullet.hil.annotators import HUMAN_COST_MANUAL_S, OracleAnnotator

    h, w = 120, 200
    gt = np.ones((h, w), np.float32)
    gt[40:60, 150:170] = 0.0                          # an obstacle ...
    pred = np.full((h, w), 0.9, np.float32)           # ... the head calls ground
    pred[:, :50] = 0.3                                # and the left edge: wrong, but less so
    valid = np.ones((h, w), bool)
    req = _request(strategy="manual", pred_a=pred, pred_b=pred, gt_map_a=gt, gt_map_b=gt, valid_a=valid,
                   valid_b=valid, rgb_a=np.zeros((h, w, 3), np.uint8), rgb_b=np.zeros((h, w, 3), np.uint8))
    seen = []
    for seed in range(5):
        lab = OracleAnnotator(seed=seed).annotate(req)
        assert 40 <= lab.ya < 60 and 150 <= lab.xa < 170                 # the worst error: the obstacle
        assert gt[lab.yb, lab.xb] == 1.0 and abs(pred[lab.yb, lab.xb] - 1.0) <= 0.1 + 1e-6
        assert (lab.xb - lab.xa) ** 2 + (lab.yb - lab.ya) ** 2 >= 40 ** 2 and lab.t == 1
        seen.append((lab.xb, lab.yb))
    assert len(set(seen)) > 1                                            # not always the same pixel
    charged = []
    OracleAnnotator().annotate_image([req], on_confirm=lambda r, lab, s: charged.append(s))
    assert charged == [HUMAN_COST_MANUAL_S]


def test_a_folder_of_mixed_size_images_keeps_names_sizes_and_pixels(user_module, tmp_path):
    """`label FOLDER --every-image`: each image at its own size (never stretched), named by its file;
    labels.csv (W-RIZZ) has each image's own width and height and pixels inside it; the count of
    what was read and skipped is said."""
    import csv

    import cv2
    rng = np.random.default_rng(0)
    folder = tmp_path / "imgs"
    folder.mkdir()
    cv2.imwrite(str(folder / "wide_640x480.jpg"), rng.integers(0, 255, (480, 640, 3), dtype=np.uint8))
    cv2.imwrite(str(folder / "cam_424x240.png"), rng.integers(0, 255, (240, 424, 3), dtype=np.uint8))
    cv2.imwrite(str(folder / "tall.png"), rng.integers(0, 255, (300, 200, 3), dtype=np.uint8))
    (folder / "notes.txt").write_text("not an image")
    env = {"PYTHONPATH": f"{tmp_path}:{REPO}", "PATH": "/usr/bin:/bin", "OMP_NUM_THREADS": "1"}   # (user_module's)
    s = tmp_path / "session"
    p = subprocess.run([sys.executable, "-m", "chungus_bullet.cli", "label", str(folder), "--annotator",
                        f"{user_module}:Always", "--every-image", "--session", str(s)],
                       capture_output=True, text=True, cwd=REPO, env=env)
    assert p.returncode == 0, p.stderr
    assert "3 image files; skipped 1 other entries: notes.txt" in p.stderr
    rows = list(csv.DictReader(open(s / "labels.csv")))
    sizes = {"wide_640x480.jpg": (640, 480), "cam_424x240.png": (424, 240), "tall.png": (200, 300)}
    assert {r["imageA"] for r in rows} == set(sizes)                     # every image asked, original names
    for r in rows:
        w, h = sizes[r["imageA"]]
        assert (int(r["width"]), int(r["height"])) == (w, h)
        for cell in r["labels"].split(";"):
            i1, x1, y1, i2, x2, y2, t = (int(v) for v in cell.strip("()").split(","))
            assert 0 <= x1 < w and 0 <= y1 < h and t == 1
