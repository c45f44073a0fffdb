"""Process tuning: BLAS threads, glibc's malloc, numpy's huge pages, the parent-death signal.

Each switch here changes how this process (and the children it forks) uses
the machine, never what it computes, with one exception that the thread rule
exists for: the BLAS thread count changes the last bits of eigenvectors, and
so, rarely, a few labels. :func:`run_blas_threads` is the rule that
``meshseg.segment()`` and ``meshseg segment`` both follow, so the Python API
and the command line give the same labels on every machine.

* :func:`set_blas_threads`, :func:`blas_thread_counts` and
  :func:`run_blas_threads`: the thread count of every BLAS library loaded
  (OpenBLAS, MKL, BLIS ...), through :mod:`threadpoolctl`;
* :func:`keep_freed_memory`: glibc's ``mallopt``, for one mesh per process;
* :func:`prefer_small_pages`: numpy's transparent huge pages off;
* :func:`set_parent_death_signal`: Linux's ``prctl(PR_SET_PDEATHSIG)``, which
  :func:`meshseg.parallel.worker_setup` arms in every worker;
* :func:`skip_exit_collections`: the garbage collector's passes at the
  interpreter's exit, for the command line's process.

Worker supervision (starting, stopping, signals) is :mod:`meshseg.parallel`.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import functools
import gc
import os
import sys
from collections.abc import Iterator, Mapping
from typing import Any

_PR_SET_PDEATHSIG = 1


@functools.cache
def _libc() -> ctypes.CDLL | None:
    """The C library this process runs on (its own symbols), or None where ctypes has none."""
    try:
        return ctypes.CDLL(None, use_errno=True)
    except (OSError, TypeError):  # Windows takes no None
        return None


def set_parent_death_signal(signum: int) -> bool:
    """Have the kernel send ``signum`` to this process when its parent dies (Linux).

    Returns
    -------
    bool
        Whether it was armed: False off Linux or where ``prctl`` cannot be found.
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        return _libc().prctl(_PR_SET_PDEATHSIG, signum, 0, 0, 0) == 0
    except (OSError, AttributeError):  # AttributeError: no libc, or no prctl in it
        return False


# --------------------------------------------------------------------------- memory pages

#: numpy's switch for transparent huge pages on its large arrays (read at its import).
HUGEPAGE_VARIABLE = "NUMPY_MADVISE_HUGEPAGE"


def prefer_small_pages() -> bool:
    """Stop numpy asking for transparent huge pages, unless the user chose.

    numpy marks each large array ``MADV_HUGEPAGE``. Where the kernel's
    transparent huge pages are in ``madvise`` mode, every fresh array is then
    faulted in 2 MB pages that are zeroed whole. meshseg allocates and frees
    many large temporaries per run, and that zeroing costs system time:
    ``bench/bench_scale.py`` and docs/performance.md give the measurements. The
    command line calls this first. It sets ``NUMPY_MADVISE_HUGEPAGE=0``, so
    spawned workers (Dask's included) inherit it. It also switches the
    numpy already imported in this process.

    Returns
    -------
    bool
        Whether it switched anything. It does nothing when the variable is
        already set (the user's choice) or numpy lacks the switch.
    """
    if HUGEPAGE_VARIABLE in os.environ:
        return False
    os.environ[HUGEPAGE_VARIABLE] = "0"
    import numpy as np

    core = getattr(np, "_core", None) or getattr(np, "core", None)
    switch = getattr(getattr(core, "multiarray", None), "_set_madvise_hugepage", None)
    if switch is None:
        return False
    switch(False)
    return True


#: glibc's ``mallopt`` parameters (``malloc.h``)
_M_TRIM_THRESHOLD, _M_MMAP_MAX = -1, -4
#: variables through which a user tunes glibc's malloc (then left alone)
MALLOC_VARIABLES = (
    "MALLOC_MMAP_MAX_",
    "MALLOC_MMAP_THRESHOLD_",
    "MALLOC_TRIM_THRESHOLD_",
    "GLIBC_TUNABLES",
)


def keep_freed_memory() -> bool:
    """Make glibc keep freed large arrays in this process for the next ones.

    glibc gives every allocation above 32 MB its own ``mmap`` and returns it
    to the system when freed, so each of a run's many large temporaries is
    faulted in afresh, page by page, and every ``munmap`` stalls the other
    threads' page faults. Here allocations come from the heap instead
    (``M_MMAP_MAX`` 0) and freed memory stays in it (``M_TRIM_THRESHOLD``
    2 GB), to be reused. The peak memory grows a little (docs/performance.md);
    the memory is only given back when the process ends, so ``meshseg
    segment`` calls this, not the long-lived workers of ``batch``. Forked
    children inherit it.

    Returns
    -------
    bool
        Whether it switched anything: not where the C library is not glibc,
        nor when one of :data:`MALLOC_VARIABLES` is set (the user's choice).
    """
    if any(name in os.environ for name in MALLOC_VARIABLES):
        return False
    try:
        if not os.confstr("CS_GNU_LIBC_VERSION"):
            return False
        mallopt = _libc().mallopt
    except (AttributeError, OSError, ValueError):  # not glibc, or no confstr name here
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    return mallopt(_M_MMAP_MAX, 0) == 1 and mallopt(_M_TRIM_THRESHOLD, 2**31 - 1) == 1


_exit_freeze_registered = False


def skip_exit_collections() -> None:
    """At the interpreter's exit, keep the garbage collector off the objects alive then.

    The interpreter's shutdown runs full garbage collections while it tears
    its modules down; with numpy, scipy and trimesh loaded each pass walks
    every object they made, about 70 ms of a 4000-face ``meshseg segment``
    process (docs/performance.md). Here :func:`gc.freeze` is registered to
    run first among the exit handlers, so those passes skip the objects that
    exist by then. Every other part of the exit is unchanged: the exit
    handlers, thread joins and the freeing of every module and object; only
    objects caught in reference cycles at exit may keep their finalizers
    unrun, which Python does not promise to run at exit anyway. For a
    process that ends after its command (``meshseg.cli.main`` run as the
    program), never for a caller that lives on. Registered once.
    """
    global _exit_freeze_registered
    if not _exit_freeze_registered:
        atexit.register(gc.freeze)
        _exit_freeze_registered = True


# --------------------------------------------------------------------------- BLAS threads

#: BLAS threads of one run of ``meshseg.segment()`` / ``meshseg segment`` and of every
#: benchmark or batch worker (:func:`run_blas_threads`).
RUN_BLAS_THREADS = 1

#: Environment variables that set the BLAS thread count; :func:`run_blas_threads`
#: leaves the libraries alone when one of them is set.
BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS")


def _blas_controllers() -> list[Any]:
    """threadpoolctl's controller of every BLAS library loaded in this process."""
    import scipy.linalg  # noqa: F401  (loads scipy's own BLAS beside numpy's)
    from threadpoolctl import ThreadpoolController

    return list(ThreadpoolController().select(user_api="blas").lib_controllers)


def blas_thread_counts() -> dict[str, int]:
    """The thread count of every BLAS library loaded, by library file."""
    return {lib.filepath: int(lib.num_threads) for lib in _blas_controllers()}


def set_blas_threads(threads: int | Mapping[str, int]) -> dict[str, int]:
    """Set the thread count of every BLAS library loaded in this process.

    numpy and scipy each bundle an OpenBLAS that starts one thread per core;
    benchmark workers sharing the cores then fight each other (two workers on
    2 busy cores ran the 38 PSB meshes 15-45 % faster with one BLAS thread
    each). The thread count also changes the last bits of eigenvectors,
    and so, rarely, a few labels: the benchmark runs every mesh with the same
    count whatever ``jobs`` is. The libraries are found by :mod:`threadpoolctl`
    (OpenBLAS, MKL, BLIS, FlexiBLAS; every platform it supports).

    Parameters
    ----------
    threads : int or dict of str to int
        One count for every library, or counts by library file (as returned).

    Returns
    -------
    dict of str to int
        The previous count of each library whose count was set, by file.
    """
    previous = {}
    for lib in _blas_controllers():
        count = threads.get(lib.filepath) if isinstance(threads, Mapping) else threads
        if count is None:
            continue
        previous[lib.filepath] = int(lib.num_threads)
        lib.set_num_threads(int(count))
    return previous


@contextlib.contextmanager
def run_blas_threads(threads: int = RUN_BLAS_THREADS) -> Iterator[dict[str, int]]:
    """Within the block, BLAS libraries use ``threads`` threads (restored afterwards).

    The rule of one run of ``meshseg.segment()`` and ``meshseg segment``: at
    the default working size (4000 faces) every BLAS call is small or memory
    bound (ARPACK's products with the dense affinity, the K-means distances),
    and OpenBLAS's extra threads spin while they wait for a busy core (the
    "One small mesh, start to finish" in docs/performance.md has the measurements). One is
    also the count the benchmark runs every mesh with, so the API, the
    command and the benchmark give the same labels whatever the number of
    cores. Nothing changes when the user set one of
    :data:`BLAS_THREAD_VARIABLES`.
    """
    if any(os.environ.get(name) for name in BLAS_THREAD_VARIABLES):
        yield {}
        return
    previous = set_blas_threads(threads)
    try:
        yield previous
    finally:
        set_blas_threads(previous)
