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
