"""What a result was made on: CPU and library versions.

Episodes are deterministic on one machine and install (one seed, explicit generators), not across
them: float rounding in the renderer (Mesa's llvmpipe JIT) and in the CPU kernels of torch,
numpy and OpenCV depends on the CPU and on the library versions, and a marginal episode can
flip. The same commit gave dark lot* seed 3 a success in 1601 ticks on one machine and
"stuck on water" after 1242 ticks on another. So every result records this line, and tables are
compared only where it matches.

A result also records the code that made it (`code_version`). A campaign job is keyed by its
resolved config alone (campaign/plan.py), so an episode finished before a code change is reused
after it; the report lists the code versions its rows came from, so a table mixing them says so.
"""
from __future__ import annotations

import os
import platform
import subprocess
from functools import lru_cache
from importlib import metadata
from pathlib import Path

PACKAGES = ("pybullet", "torch", "numpy", "opencv-python-headless", "faiss-cpu", "scipy")


@lru_cache(maxsize=1)
def environment() -> str:
    """One line: CPU model x cores, Python, and the versions of the packages that compute."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    vers = []
    for pkg in PACKAGES:
        try:
            vers.append(f"{pkg} {metadata.version(pkg)}")
        except metadata.PackageNotFoundError:
            pass
    return f"{cpu} x{os.cpu_count()}, Python {platform.python_version()}, " + ", ".join(vers)


@lru_cache(maxsize=1)
def code_version() -> str:
    """"chungus-bullet 0.1.0, git 1a2b3c4d5e6f" (", with local changes" when the package's tracked
    files differ from that commit); the version alone where the package is not a git checkout."""
    from . import __version__

    here = Path(__file__).resolve().parent
    text = f"chungus-bullet {__version__}"
    try:
        def git(*cmd: str) -> str:
            return subprocess.run(["git", "-C", str(here), *cmd], capture_output=True, text=True, timeout=10,
                                  check=True).stdout.strip()
        sha = git("rev-parse", "--short=12", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no", "--", ".")
    except (OSError, subprocess.SubprocessError):
        return text
    return f"{text}, git {sha}" + (", with local changes" if dirty else "")
