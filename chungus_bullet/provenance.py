"""What a result was made on: CPU and library versions.

Episodes are deterministic on one machine and install (one seed, explicit generators), not across
them: float rounding in the renderer (Mesa's llvmpipe JIT) and in the CPU kernels of torch,
numpy and OpenCV depends on the CPU and on the library versions, and a marginal episode can
flip. The same commit gave dark lot* seed 3 a success in 1601 ticks on one machine and
"stuck on water" after 1242 ticks on another. So every result records this line, and tables are
compared only where it matches.
"""
from __future__ import annotations

import os
import platform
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
