import subprocess
import sys

from chungus_bullet.cli import main


def test_no_command_prints_help_and_fails(capsys):
    assert main([]) == 2
    assert "usage" in capsys.readouterr().out


def test_console_script_help_runs():
    out = subprocess.run([sys.executable, "-m", "chungus_bullet.cli", "--help"], capture_output=True, text=True)
    assert out.returncode == 0
    assert "chungus-bullet" in out.stdout


def test_bad_worker_count_is_a_one_line_error_before_any_work(monkeypatch, capsys, tmp_path):
    monkeypatch.setenv("CHUNGUS_PERCEPTION_WORKERS", "two")
    assert main(["run", "--annotator", "oracle", "-o", str(tmp_path / "ep")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: CHUNGUS_PERCEPTION_WORKERS='two': expected a whole number of threads (1 = no split)"]
    assert not (tmp_path / "ep").exists()
