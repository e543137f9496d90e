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


def test_bad_worker_count_is_a_one_line_error_before_any_work(capsys, tmp_path):
    """perception.workers (the prediction split's threads) is a config key, checked with the rest."""
    for value, message in (("two", "error: config: perception.workers must be an integer, got 'two'"),
                           ("0", "error: config [perception]: workers must be >= 1 (1 = no split) or none, got 0")):
        assert main(["run", "--annotator", "oracle", "--set", f"perception.workers={value}",
                     "-o", str(tmp_path / "ep")]) == 2
        assert capsys.readouterr().err.strip().splitlines() == [message]
        assert not (tmp_path / "ep").exists()


def test_the_old_worker_variable_is_named_not_silently_ignored(monkeypatch, capsys):
    monkeypatch.setenv("CHUNGUS_PERCEPTION_WORKERS", "2")
    assert main(["run", "--set", "perception.workers=0"]) == 2
    err = capsys.readouterr().err
    assert "CHUNGUS_PERCEPTION_WORKERS is not read any more; use --set perception.workers=N" in err
