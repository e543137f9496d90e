"""A small pool of Python threads that splits one image's prediction across the CPU's cores.

torch releases the GIL inside each operator, so two Python threads that each run a share of the
operators (channel ranges of an upsampling stage, pixel ranges of the head) run on two cores at
once. Every share computes exactly the elements it would compute in the serial code, with the
same operators in the same order, so the result is bit-identical whatever the number of workers
(tests/perception/test_workers.py). torch's own intra-op threads stay at what the caller set
(an episode sets 1): OpenMP worker threads spin-wait and, on a busy 2-core machine, made a frame
10-30x slower; these threads block instead, so a busy machine only loses the split's small
overhead.

    n_workers()            # CHUNGUS_PERCEPTION_WORKERS, else min(2, CPU count)
    run_all([f, g, h])     # call each (in this thread when there is one worker); results in order
    split(n, parts)        # [(start, stop), ...]: `parts` near-equal ranges covering range(n)
"""
from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor

from ..errors import UserError

ENV = "CHUNGUS_PERCEPTION_WORKERS"
MAX_DEFAULT = 2          # the prediction's shares are memory-bound: a third core gains little

_pool: ThreadPoolExecutor | None = None
_pool_size = 0
_lock = threading.Lock()


def n_workers() -> int:
    """Threads one prediction is split across: $CHUNGUS_PERCEPTION_WORKERS (1 = serial), else
    min(2, the CPUs this process may use)."""
    raw = os.environ.get(ENV, "").strip()
    if raw:
        try:
            n = int(raw)
        except ValueError:
            raise UserError(f"{ENV}={raw!r}: expected a whole number of threads (1 = no split)") from None
        if n < 1:
            raise UserError(f"{ENV}={raw!r}: expected at least 1 thread")
        return n
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = os.cpu_count() or 1
    return max(1, min(MAX_DEFAULT, cpus))


def _executor(n: int) -> ThreadPoolExecutor:
    global _pool, _pool_size
    with _lock:
        if _pool is None or _pool_size != n:
            if _pool is not None:
                _pool.shutdown(wait=True)
            # the calling thread takes a share too: n - 1 pool threads
            _pool = ThreadPoolExecutor(max_workers=max(1, n - 1), thread_name_prefix="chungus-perception")
            _pool_size = n
        return _pool


def in_worker() -> bool:
    return threading.current_thread().name.startswith("chungus-perception")


def run_all(calls) -> list:
    """Results of the zero-argument `calls`, in order. With one worker, or when called from one of
    the pool's own threads (no nested splits), they run here one after the other."""
    calls = list(calls)
    n = n_workers()
    if n == 1 or len(calls) < 2 or in_worker():
        return [c() for c in calls]
    import torch

    grad = torch.is_grad_enabled()      # thread-local in torch: the shares run in the caller's mode

    def share(call):
        with torch.set_grad_enabled(grad):
            return call()

    ex = _executor(n)
    futures = [ex.submit(share, c) for c in calls[1:]]
    first = calls[0]()                  # this thread takes a share too
    return [first] + [f.result() for f in futures]


def split(n: int, parts: int) -> list[tuple[int, int]]:
    """`parts` contiguous near-equal ranges covering range(n) (fewer when n < parts)."""
    parts = max(1, min(int(parts), int(n)))
    return [(n * i // parts, n * (i + 1) // parts) for i in range(parts)]
