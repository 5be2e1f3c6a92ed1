"""The one threading switch of the package.

Numba kernels that use ``prange`` run on ``FENICS_SPH_NUM_THREADS`` threads (default 1, one
thread per MPI rank, so that ``mpirun -n N`` on N cores does not oversubscribe).
"""

from __future__ import annotations

import os

import numba

__all__ = ["num_threads", "set_num_threads"]


def num_threads() -> int:
    """Number of threads the package's parallel kernels use."""
    return numba.get_num_threads()


def set_num_threads(n: int) -> None:
    """Set the number of Numba threads (1 <= n <= numba.config.NUMBA_NUM_THREADS)."""
    if not 1 <= int(n) <= numba.config.NUMBA_NUM_THREADS:
        raise ValueError(
            f"n={n}: the number of threads must be in [1, {numba.config.NUMBA_NUM_THREADS}]"
        )
    numba.set_num_threads(int(n))


set_num_threads(min(int(os.environ.get("FENICS_SPH_NUM_THREADS", "1")),
                    numba.config.NUMBA_NUM_THREADS))
