"""Where campaign jobs run: a local process pool, or Ray tasks on a Ray runtime (one machine or a
cluster). Both give every job a fresh process state: one torch thread, its own pybullet DIRECT
client and EGL context (one per process), so an episode runs as it would alone; the threads of its
prediction split are the worker's share of the cores (`perception.workers` in the job's config).

    backend.start(); h = backend.submit(fn, job); handle, value, exc = backend.next_done([h, ...])
"""
from __future__ import annotations

import os
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

from ..errors import UserError

BLAS_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def cpu_share(workers: int | None) -> int | None:
    """Each worker's share of this machine's cores when `workers` run on it at once (None: not
    shared, e.g. a cluster's nodes)."""
    return max(1, (os.cpu_count() or 1) // max(1, workers)) if workers else None


def worker_env(workers: int | None) -> dict:
    """The environment of a worker when `workers` share this machine's CPUs. Mesa's llvmpipe
    rasteriser threads are kept to the worker's share of the cores (the prediction split is too,
    through the job's config: with_share), so workers do not oversubscribe; both are bit-identical
    for any count. The BLAS and OpenMP thread counts are left as a lone `run` in this shell has
    them: they round differently (OPENBLAS_NUM_THREADS=1 changed a corridor episode at the 1e-8
    level), and an episode of a campaign must be the episode `run` gives. torch runs on one thread
    in every episode."""
    env = {k: os.environ[k] for k in BLAS_ENV if k in os.environ}
    share = cpu_share(workers)
    if share is not None:
        env["LP_NUM_THREADS"] = str(share)
    return env


def with_share(job: dict, workers: int | None) -> dict:
    """`job` with its config's `perception.workers` (the threads one prediction is split across) at
    a worker's share of the cores when `workers` share this machine and the config leaves it unset.
    It cannot change the episode (campaign/identity.py: not in the job's key)."""
    share, config = cpu_share(workers), job.get("config")
    perception = config.get("perception") if isinstance(config, dict) else None
    if share is None or not isinstance(perception, dict) or perception.get("workers", "none") not in (None, "none"):
        return job
    return {**job, "config": {**config, "perception": {**perception, "workers": share}}}


class WorkerLost(Exception):
    """The process that ran a job died (killed, out of memory): the job may be retried."""


PARENT_WATCH_S = 1.0        # [s] how often a worker looks whether its campaign process is still there


def _init_worker(env: dict, parent: int | None = None) -> None:
    """A pool worker's set-up: its environment, and its death with the campaign process. A `kill -9`
    of the campaign leaves no worker behind: on Linux the kernel sends the worker SIGKILL when its
    parent dies (prctl PR_SET_PDEATHSIG); everywhere a daemon thread sees the parent gone (the
    worker re-parented) within PARENT_WATCH_S and ends the process."""
    import signal
    import threading
    import time

    os.environ.update(env)
    if parent is None:
        return
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)           # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        pass                                                   # not Linux: the watch below
    if os.getppid() != parent:                                 # it died before the prctl
        os._exit(1)

    def watch():
        while True:
            time.sleep(PARENT_WATCH_S)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


class LocalBackend:
    name = "local"

    def __init__(self, workers: int | None = None):
        self.workers = int(workers or os.cpu_count() or 1)
        if self.workers < 1:
            raise UserError(f"--workers must be >= 1, got {workers}")
        self.pool = None

    def start(self) -> None:
        import multiprocessing

        self.pool = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"),
                                        initializer=_init_worker, initargs=(worker_env(self.workers), os.getpid()))

    def submit(self, fn, arg):
        return self.pool.submit(fn, with_share(arg, self.workers))

    def next_done(self, handles):
        done, _ = wait(handles, return_when=FIRST_COMPLETED)
        h = next(iter(done))
        try:
            return h, h.result(), None
        except BrokenProcessPool as exc:
            return h, None, WorkerLost(f"a worker process died ({exc})")
        except Exception as exc:  # noqa: BLE001 - the job's own failure, recorded and retried
            return h, None, exc

    def restart(self) -> None:
        """A worker died: the pool is broken; a new one takes the jobs that were running."""
        self.shutdown(cancel=True)
        self.start()

    def shutdown(self, cancel: bool = False) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=not cancel, cancel_futures=cancel)
            self.pool = None


class RayBackend:
    """The same jobs as Ray tasks (num_cpus=1 each). `address`: None starts a local Ray instance
    with `workers` CPUs; "auto" or "HOST:PORT" joins a running cluster (`ray start --head`)."""
    name = "ray"

    def __init__(self, workers: int | None = None, address: str | None = None):
        try:
            import ray  # noqa: F401
        except ImportError:
            raise UserError("--backend ray needs Ray: pip install -e '.[ray]' (ray[default])") from None
        self.workers = workers
        self.address = address
        self._remote = {}
        self.started_here = False

    def start(self) -> None:
        import ray

        if ray.is_initialized():
            return
        n = int(self.workers or os.cpu_count() or 1)
        env = worker_env(None if self.address else n)      # a cluster's nodes: their own cores
        # Ray sets OMP_NUM_THREADS=1 in a task of one CPU; a lone run has OpenMP's default, one per core
        env.setdefault("OMP_NUM_THREADS", str(os.cpu_count() or 1))
        kw = dict(include_dashboard=False, log_to_driver=False, runtime_env={"env_vars": env})
        try:
            if self.address:
                ray.init(address=self.address, **kw)
            else:
                ray.init(num_cpus=n, **kw)
        except ConnectionError as exc:
            raise UserError(f"--backend ray --address {self.address}: cannot reach the Ray cluster ({exc})") from None
        self.started_here = True
        self.workers = int(self.workers or ray.cluster_resources().get("CPU", 1))

    def submit(self, fn, arg):
        import ray

        remote = self._remote.get(fn)
        if remote is None:
            remote = self._remote[fn] = ray.remote(num_cpus=1, max_retries=0)(fn)
        return remote.remote(with_share(arg, None if self.address else self.workers))   # a cluster: its cores

    def next_done(self, handles):
        import ray
        from ray.exceptions import RayTaskError, WorkerCrashedError

        ready, _ = ray.wait(list(handles), num_returns=1)
        h = ready[0]
        try:
            return h, ray.get(h), None
        except WorkerCrashedError as exc:
            return h, None, WorkerLost(f"a Ray worker died ({exc})")
        except RayTaskError as exc:
            return h, None, exc.as_instanceof_cause()
        except Exception as exc:  # noqa: BLE001
            return h, None, exc

    def restart(self) -> None:
        pass                                     # Ray starts new workers by itself

    def shutdown(self, cancel: bool = False) -> None:
        import ray

        if self.started_here and ray.is_initialized():
            ray.shutdown()
        self.started_here = False


def make_backend(name: str, workers: int | None = None, address: str | None = None):
    if name == "local":
        if address:
            raise UserError("--address is for --backend ray")
        return LocalBackend(workers)
    if name == "ray":
        return RayBackend(workers, address)
    raise UserError(f"--backend must be local or ray, got {name!r}")
