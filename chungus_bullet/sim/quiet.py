"""pybullet's own C prints kept out of the user's output.

pybullet and its EGL plugin print straight to the process's file descriptors ("pybullet build time
...", "EGL device choice: -1 of 1.", the GL strings, "Destroy EGL OpenGL window."), past
sys.stdout, so `quiet_c_output()` points fds 1 and 2 at /dev/null around the calls that print (the
import, connect, plugin load, the first frames, unload, disconnect) and flushes C's stdio buffer
before pointing them back (into a pipe, C buffers what it prints and would write it later, to the
restored fd). CHUNGUS_DEBUG_PYBULLET=1 shows them.
"""
from __future__ import annotations

import contextlib
import ctypes
import os
import sys

DEBUG_ENV = "CHUNGUS_DEBUG_PYBULLET"

try:
    _libc = ctypes.CDLL(None)
except OSError:                        # no C library to flush (the redirect still holds)
    _libc = None


def _c_flush() -> None:
    if _libc is not None:
        try:
            _libc.fflush(None)
        except (AttributeError, OSError):
            pass


@contextlib.contextmanager
def quiet_c_output():
    """fds 1 and 2 to /dev/null for the duration (Python's own streams flushed before and after)."""
    if os.environ.get(DEBUG_ENV, "") not in ("", "0"):
        yield
        return
    for s in (sys.stdout, sys.stderr):
        try:
            s.flush()
        except (AttributeError, OSError, ValueError):
            pass
    _c_flush()
    try:
        saved = [os.dup(1), os.dup(2)]
    except OSError:                     # no such descriptors (a daemon): nothing to keep clean
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        yield
    finally:
        _c_flush()
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)
