"""One compute thread per process: the environment that keeps JAX/XLA, OpenBLAS and OpenMP single-threaded.

Light on purpose (no numpy, no JAX): it must be read before those are imported, by the study runner's local
workers (``studies.study.runner``), the ``hydroid`` command line (``studies.cli``) and the test suite
(``tests/conftest.py``).

Why: on this 2-core machine the default thread pools oversubscribe the cores: the knee-locked gait-3 optimisation of
``tests/test_gait3.py`` takes 49.5 s (86.6 s of CPU) with the defaults and 28.2 s (37.5 s of CPU) with one thread.
"""

from __future__ import annotations

import os

#: One compute thread per process: the processes (the study's units, the test workers) are the parallelism.
SINGLE_THREAD_ENV = {
    "XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1",
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
}


def use_single_thread_defaults() -> None:
    """Set :data:`SINGLE_THREAD_ENV` in this process where the user has not set a value. Effective only
    before numpy and JAX are imported."""
    for key, value in SINGLE_THREAD_ENV.items():
        os.environ.setdefault(key, value)
