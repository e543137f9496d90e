"""A small pool of Python threads that splits one image's prediction across the CPU's cores.

torch releases the GIL inside each operator, so two Python threads that each run a share of the
operators (channel ranges of an upsampling stage, pixel ranges of the head) run on two cores at
once. Every share computes exactly the elements it would compute in the serial code, with the
same operators in the same order, so the result is bit-identical whatever the number of workers
(tests/perception/test_workers.py). torch's own intra-op threads stay at what the caller set
(an episode sets 1): OpenMP worker threads spin-wait and, on a busy 2-core machine, made a frame
10-30x slower; these threads block instead, so a busy machine only loses the split's small
overhead.

    with using(n):         # n threads in the block (None: the default), the count before after it
        ...
    n_workers()            # the count in force: the innermost `using`, else min(2, CPU count)
    run_all([f, g, h])     # call each (in this thread when there is one worker); results in order
    split(n, parts)        # [(start, stop), ...]: `parts` near-equal ranges covering range(n)

The count is the config key `perception.workers` (run/config.py); an episode applies it for its
duration and a `using` block owns its threads (shut down when it ends). Outside any block (tests,
`eval`, tools) the default count's threads are made on first use and kept.
"""
from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager

from ..errors import UserError

MAX_DEFAULT = 2          # the prediction's shares are memory-bound: a third core gains little
PREFIX = "chungus-perception"


class Workers:
    """A count of threads one prediction is split across, and once a split needs them its pool of
    count - 1 threads (the calling thread takes a share too)."""

    def __init__(self, n: int):
        self.n = n
        self._pool: ThreadPoolExecutor | None = None
        self._lock = threading.Lock()

    def pool(self) -> ThreadPoolExecutor:
        with self._lock:
            if self._pool is None:
                self._pool = ThreadPoolExecutor(max_workers=max(1, self.n - 1), thread_name_prefix=PREFIX)
            return self._pool

    def close(self) -> None:
        with self._lock:
            pool, self._pool = self._pool, None
        if pool is not None:
            pool.shutdown(wait=True)


_active: Workers | None = None       # the innermost `using`
_default: Workers | None = None      # outside any: the default count, made on first use
_lock = threading.Lock()


def default_workers() -> int:
    """min(2, the CPUs this process may use)."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = os.cpu_count() or 1
    return max(1, min(MAX_DEFAULT, cpus))


def _current() -> Workers:
    global _default
    if _active is not None:
        return _active
    with _lock:
        if _default is None:
            _default = Workers(default_workers())
        return _default


def n_workers() -> int:
    """Threads one prediction is split across now (1 = serial)."""
    return _current().n


def use(n: int | None):
    """Split predictions across `n` threads (None: default_workers()) until the returned function
    is called, which restores the count before (and shuts these threads down)."""
    global _active
    if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 1):
        raise UserError(f"perception.workers must be a whole number >= 1 (1 = no split) or none, got {n!r}")
    mine, before = Workers(default_workers() if n is None else n), _active
    _active = mine

    def restore() -> None:
        global _active
        _active = before
        mine.close()
    return restore


@contextmanager
def using(n: int | None):
    """`use(n)` for the block: its count (None: the default) inside, the one before after it."""
    restore = use(n)
    try:
        yield n_workers()
    finally:
        restore()


def in_worker() -> bool:
    return threading.current_thread().name.startswith(PREFIX)


def run_all(calls) -> list:
    """Results of the zero-argument `calls`, in order. With one worker, or when called from one of
    the pool's own threads (no nested splits), they run here one after the other."""
    calls = list(calls)
    workers = _current()
    if workers.n == 1 or len(calls) < 2 or in_worker():
        return [c() for c in calls]
    import torch

    grad = torch.is_grad_enabled()      # thread-local in torch: the shares run in the caller's mode

    def share(call):
        with torch.set_grad_enabled(grad):
            return call()

    ex = workers.pool()
    futures = [ex.submit(share, c) for c in calls[1:]]
    first = calls[0]()                  # this thread takes a share too
    return [first] + [f.result() for f in futures]


def split(n: int, parts: int) -> list[tuple[int, int]]:
    """`parts` contiguous near-equal ranges covering range(n) (fewer when n < parts)."""
    parts = max(1, min(int(parts), int(n)))
    return [(n * i // parts, n * (i + 1) // parts) for i in range(parts)]
