"""Session-wide test settings.

Torch runs single-threaded in the tests: the suite also runs subprocesses, tmux and the EGL
renderer (llvmpipe threads) on CI's 2 cores, and OpenMP's spin-waiting threads on oversubscribed
cores make small tensor ops 10-50x slower. Results do not depend on the thread count.
"""
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import torch  # noqa: E402

torch.set_num_threads(1)
