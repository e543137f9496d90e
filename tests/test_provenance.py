"""What a result records of where it was made: the machine line and the code version."""
import subprocess
from pathlib import Path

from chungus_bullet import __version__
from chungus_bullet.provenance import code_version, environment

PKG = Path(__file__).resolve().parents[1] / "chungus_bullet"


def test_the_machine_line_names_the_cpu_and_the_libraries_that_compute():
    line = environment()
    assert f"x{__import__('os').cpu_count()}," in line and "torch " in line and "pybullet " in line


def test_the_code_version_is_the_package_version_and_its_commit():
    text = code_version()
    assert text.startswith(f"chungus-bullet {__version__}")
    git = subprocess.run(["git", "-C", str(PKG), "rev-parse", "--short=12", "HEAD"], capture_output=True, text=True)
    if git.returncode == 0:                      # a git checkout (CI's clone is one): the commit is named
        assert f", git {git.stdout.strip()}" in text
    else:
        assert text == f"chungus-bullet {__version__}"
