"""One thread per worker process: N workers use N cores and no more.

Kept free of imports, so a process can pin its thread pools before numpy, OpenCV or llvmpipe
start them.
"""

from __future__ import annotations

import os

#: Thread pools a unit may start (BLAS, OpenMP, Mesa's llvmpipe).
THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "LP_NUM_THREADS")


def pin_threads() -> None:
    """Set every pool in :data:`THREAD_ENV` to one thread (for what this process loads next)."""
    for name in THREAD_ENV:
        os.environ[name] = "1"
