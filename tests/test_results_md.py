"""docs/RESULTS.md's generated blocks are the committed campaign results (tools/results_md.py)."""
from __future__ import annotations

import importlib.util
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _tool():
    spec = importlib.util.spec_from_file_location("results_md", REPO / "tools" / "results_md.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_results_md_blocks_match_the_committed_results():
    text = (REPO / "docs" / "RESULTS.md").read_text()
    assert "<!-- include results/table1/table.md -->" in text
    assert _tool().rebuild(text) == text, "run tools/results_md.py after updating results/"


def test_a_block_takes_its_file(tmp_path):
    (tmp_path / "r").mkdir()
    (tmp_path / "r" / "t.md").write_text("| a |\n")
    text = "x\n<!-- include r/t.md -->\nold\n<!-- end include -->\ny\n"
    assert _tool().rebuild(text, tmp_path) == "x\n<!-- include r/t.md -->\n| a |\n<!-- end include -->\ny\n"
