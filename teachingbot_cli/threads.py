"""How many threads the numerical libraries start: one each.

The project's matrices are small (a few hundred a side at most). A second BLAS thread made a
paper session slower on two cores (~42 s instead of ~33 s), and the pool OpenBLAS starts, one
thread per core as NumPy is imported, cost a third of a short command's CPU time. The ``tb``
entry point sets these variables unless the user has set them
(:func:`default_one_thread`); sessions and their worker processes set them regardless
(:func:`one_blas_thread`).
"""

from __future__ import annotations

import os

THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")


def default_one_thread() -> None:
    """One thread for each library whose variable the user has not set (before NumPy is
    imported: the libraries read them as they load)."""
    for name in THREAD_ENV:
        os.environ.setdefault(name, "1")


def one_blas_thread() -> None:
    """One thread for each library, whatever the user set: the variables reach processes
    started from here, and threadpoolctl limits the libraries already loaded (a session and
    its workers)."""
    for name in THREAD_ENV:
        os.environ[name] = "1"
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1)
