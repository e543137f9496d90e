"""The config tree: TOML in and out, dotted overrides, and bad input refused before anything runs."""
import dataclasses
import subprocess
import sys
import typing
from pathlib import Path

import pytest

from chungus_bullet.campaign.identity import job_key, mismatch, tag
from chungus_bullet.errors import UserError
from chungus_bullet.run.config import RunConfig, diff, field_docs, load_config, outcome_record, parse_override, to_toml

REPO = Path(__file__).resolve().parents[2]


def test_the_shipped_default_toml_is_the_default_tree():
    assert load_config(REPO / "configs" / "default.toml") == RunConfig()


def test_the_shipped_default_toml_is_what_print_config_writes():
    text = (REPO / "configs" / "default.toml").read_text()
    body = text.split("\n\n", 1)[1]                                    # after its two-line header
    assert body == to_toml(RunConfig())


def _tree_classes(cls=RunConfig, seen=None) -> list[type]:
    """Every dataclass reachable from RunConfig through its fields' types."""
    seen = [] if seen is None else seen
    if cls not in seen:
        seen.append(cls)
        for tp in typing.get_type_hints(cls).values():
            for t in (tp, *typing.get_args(tp)):
                if dataclasses.is_dataclass(t):
                    _tree_classes(t, seen)
    return seen


def test_every_setting_of_the_tree_has_its_doc_in_its_field_metadata():
    """One source for --print-config, help() and editors: each field's metadata doc, shown in the
    class docstring's Attributes section; no doc quotes the tallies of past runs."""
    classes = _tree_classes()
    assert {c.__name__ for c in classes} >= {"RunConfig", "SimSection", "PerceptionSection", "HilConfig", "Triggers",
                                             "MapConfig", "MPPIConfig", "WvnConfig", "LimitsSection", "OutputSection"}
    for cls in classes:
        docs = field_docs(cls)
        assert list(docs) == [f.name for f in dataclasses.fields(cls)]
        for f in dataclasses.fields(cls):
            doc = f.metadata.get("doc", "")
            assert doc.strip() and docs[f.name] == doc, f"{cls.__name__}.{f.name} has no doc"
            assert "->" not in doc and "/15" not in doc and "/50" not in doc, f"{cls.__name__}.{f.name}: a tally"
            assert f"    {f.name}: {' '.join(doc.split()[:3])}" in cls.__doc__, f"{cls.__name__}.{f.name} not in __doc__"
        assert "Attributes:" in cls.__doc__ and not cls.__doc__.startswith(cls.__name__ + "(")
    import pydoc

    shown = pydoc.render_doc(type(RunConfig().hil), renderer=pydoc.plaintext)          # what help() prints
    assert "novelty threshold tau = mu + alpha * sigma" in shown and "(default: 1.0)" in shown


def test_the_paper_config_switches_our_additions_off():
    paper = load_config(REPO / "configs" / "paper.toml")
    assert paper.hil.triggers.unfamiliar == "off" and not paper.hil.triggers.reroute
    assert paper.map.shadow_px == 0 and paper.perception.min_snr == 0.0 and not paper.perception.familiarity_gate
    assert paper.hil.alpha == 1.0 and paper.hil.selection == "smart" and paper.method == "chungus"


def test_toml_round_trips_every_value(tmp_path):
    cfg = RunConfig().updated({"method": "lidar", "task": "dark_lot_star", "hil.alpha": 2, "mppi.noise_std": [0.2, 0.5],
                               "limits.timeout_s": 90, "hil.max_label_depth": "none", "output.dir": "out/x y\"z"})
    text = to_toml(cfg)
    assert "# novelty threshold tau = mu + alpha * sigma" in text        # each key with its documentation
    p = tmp_path / "c.toml"
    p.write_text(text)
    back = load_config(p)
    assert back == cfg and back.hil.max_label_depth is None and back.mppi.noise_std == (0.2, 0.5)
    assert isinstance(back.hil.alpha, float) and back.limits.timeout_s == 90.0


def test_overrides_beat_the_file_and_read_values_as_toml(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text('seed = 4\n[hil]\nalpha = 3.0\nselection = "random"\n')
    cfg = load_config(p, ["hil.alpha=2", "world=forest", "mppi.num_samples=2048", "hil.triggers.reroute=false"])
    assert (cfg.seed, cfg.hil.alpha, cfg.hil.selection, cfg.world) == (4, 2.0, "random", "forest")
    assert cfg.mppi.num_samples == 2048 and cfg.hil.triggers.reroute is False
    assert parse_override("output.dir=runs/a=b") == ("output.dir", "runs/a=b")


def test_diff_and_tag_name_what_differs_from_the_defaults():
    cfg = RunConfig().updated({"seed": 3, "hil.alpha": 2, "hil.selection": "smart-both", "output.video": True})
    assert diff(cfg) == {"seed": 3, "hil.alpha": 2.0, "hil.selection": "smart-both", "output.video": True}
    assert tag(cfg) == "hil.alpha=2,hil.selection=smart-both"          # seed and output are not part of it
    assert tag(RunConfig()) == ""


def test_a_stored_config_is_compared_on_what_can_change_an_episode():
    base = RunConfig(method="chungus")
    rec = outcome_record(base.updated({"output.video": True, "perception.torch_threads": 2, "perception.workers": 1}))
    assert mismatch(rec, base) == []
    assert mismatch(rec, base.updated({"hil.selection": "random"})) == ["hil.selection: 'smart', not 'random'"]
    assert mismatch({"method": "chungus", "alpha": 1.0}, base) == ["it was run before configs were recorded in full"]


BAD_OVERRIDES = [
    ("hil.alpha=-1", "config [hil]: alpha must be a finite number >= 0"),
    ("hil.alpah=2", "unknown key hil.alpah (did you mean hil.alpha?)"),
    ("mppi.num_samples=abc", "mppi.num_samples must be an integer"),
    ("mppi.num_samples=1.5", "mppi.num_samples must be an integer"),
    ("hil=2", "hil is a section"),
    ("nope.x=1", "unknown section nope"),
    ("hil.triggers.unfamiliar=all", "unfamiliar must be off or raised"),
    ("map.bounds=[0, 0, 1, 1]", "map.bounds is set from the world's bounds"),
    ("mppi.v_max=2", "mppi.v_max is set from sim.max_speed"),
    ("seed=-3", "seed must be a non-negative integer"),
    ("output.video=yes", "output.video must be true or false"),
    ("limits.timeout_s=0", "timeout_s must be positive or none"),
    ("method=wvm", "method must be one of"),
    ("mppi.noise_std=[1.0]", "mppi.noise_std must be a list of 2 values"),
    ("hil.alpha=nan", "hil.alpha must be a finite number"),
    ("sim.perception_every=0", "perception_every and lidar_every must be >= 1"),
    ("x", "expected key=value"),
]


@pytest.mark.parametrize("item,message", BAD_OVERRIDES)
def test_a_bad_override_is_one_error_naming_the_key(item, message):
    with pytest.raises(UserError, match=None) as e:
        load_config(None, [item])
    assert message in str(e.value)


BAD_FILES = [
    ('[hil]\nalpha = "two"\n', "hil.alpha must be a finite number"),
    ("[hil\nalpha = 2\n", "not valid TOML"),
    ("[hil]\nalpah = 2\n", "unknown key hil.alpah"),
    ("[hil.triggers]\nreroute = 1\n", "hil.triggers.reroute must be true or false"),
    ("[camera]\nfov = 90\n", "unknown key camera"),
    ("hil = 3\n", "hil must be a table"),
    ("[map]\nshadow_px = -1\n", "shadow_px must be >= 0"),
    ("[map]\nbounds = [0, 0, 1, 1]\n", "map.bounds is set from the world's bounds"),
    ("[perception]\nbackbone = \"dinov3\"\n", "backbone must be one of"),
    ("[hil]\nselection = \"clever\"\n", "selection"),
    ("[mppi]\ntemperature = 0\n", "config [mppi]"),
    ("[limits]\nstuck_time = -1\n", "stuck_time and stuck_radius must be positive"),
]


@pytest.mark.parametrize("text,message", BAD_FILES)
def test_a_bad_config_file_is_one_error_naming_the_key(tmp_path, text, message):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(UserError) as e:
        load_config(p)
    assert message in str(e.value)


def test_the_run_command_refuses_bad_config_before_anything_runs(tmp_path):
    out = tmp_path / "never"
    bad = tmp_path / "bad.toml"
    bad.write_text("[hil]\nalpha = -2\n")
    for argv in (["--config", str(bad)], ["--set", "hil.alpah=1"], ["--config", str(tmp_path / "none.toml")]):
        p = subprocess.run([sys.executable, "-m", "chungus_bullet.cli", "run", *argv, "-o", str(out)],
                           capture_output=True, text=True, cwd=REPO)
        assert p.returncode == 2 and p.stderr.startswith("error: ") and "Traceback" not in p.stderr
        assert len(p.stderr.strip().splitlines()) == 1 and not out.exists()


def test_print_config_prints_the_resolved_tree(tmp_path):
    p = subprocess.run([sys.executable, "-m", "chungus_bullet.cli", "run", "--config", "configs/paper.toml",
                        "--alpha", "2", "--set", "mppi.num_samples=2048", "--print-config"],
                       capture_output=True, text=True, cwd=REPO)
    assert p.returncode == 0, p.stderr
    f = tmp_path / "printed.toml"
    f.write_text(p.stdout)
    cfg = load_config(f)
    assert cfg.hil.alpha == 2.0 and cfg.mppi.num_samples == 2048 and cfg.hil.triggers.unfamiliar == "off"


def test_settings_added_later_keep_older_results_matching():
    """A result recorded before the wvn section and the later perception keys existed still
    matches today's config at their defaults (campaign keys too); set away from them, it does not."""
    cfg = RunConfig(method="chungus")
    old = outcome_record(cfg)
    del old["wvn"]
    for k in ("dinov2_precision", "dinov2_input", "last_stage"):
        del old["perception"][k]
    assert mismatch(old, cfg) == []
    assert mismatch(old, cfg.updated({"perception.last_stage": "logit"})) == ["perception.last_stage: not recorded, not 'logit'"]
    assert job_key(cfg) == job_key(cfg.updated({"wvn.segments": 8}))          # CHUNGUS does not read wvn
    wvn = RunConfig(method="wvn")
    assert job_key(wvn) != job_key(wvn.updated({"wvn.segments": 8}))
    assert mismatch(outcome_record(wvn), wvn.updated({"wvn.segments": 8})) == ["wvn.segments: 20, not 8"]
