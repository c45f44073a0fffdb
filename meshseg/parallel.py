"""Worker processes that never outlive the run, and SIGTERM handled like Ctrl-C.

meshseg forks worker processes in several places (the decimation worker of
``simplify``, the shortest-path workers of ``distance``, the pools of
``recurse`` and ``meshseg benchmark``). Three rules keep them from outliving
the process that started them:

* every worker calls :func:`worker_setup` first: on Linux the kernel then
  kills it (``PR_SET_PDEATHSIG``) when its parent dies, even by ``SIGKILL``;
  it ignores ``SIGINT`` (a Ctrl-C at the terminal reaches the whole process
  group; the parent reacts and stops its workers) and takes the default
  action on ``SIGTERM`` (so ``terminate()`` ends it at once);
* the parent stops its workers whenever it leaves the parallel section
  early (an error, Ctrl-C, SIGTERM): :func:`terminate_pool` for a
  :class:`~concurrent.futures.ProcessPoolExecutor`, ``terminate`` / ``kill``
  for single processes;
* the command line turns SIGTERM into :class:`Terminated`, a
  :class:`KeyboardInterrupt`, so a ``kill`` unwinds the run (temporary files
  removed, workers stopped) just like Ctrl-C (:func:`sigterm_raises`).
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import logging
import os
import signal
import sys
import threading
from collections.abc import Iterator
from typing import Any

log = logging.getLogger(__name__)

_PR_SET_PDEATHSIG = 1


class Terminated(KeyboardInterrupt):
    """Raised in the main thread when the process gets SIGTERM (see :func:`sigterm_raises`)."""


def _raise_terminated(signum: int, frame: Any) -> None:
    raise Terminated(f"signal {signum}")


@contextlib.contextmanager
def sigterm_raises() -> Iterator[None]:
    """Within the block, SIGTERM raises :class:`Terminated` in the main thread.

    Outside the main thread (where Python cannot set handlers) or when SIGTERM
    is ignored, nothing changes. The previous handler is restored afterwards.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.getsignal(signal.SIGTERM)
    if previous is signal.SIG_IGN or previous is None:
        yield
        return
    signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _set_parent_death_signal(signum: int) -> bool:
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, signum, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def worker_setup(parent_pid: int) -> None:
    """First call of every worker process meshseg starts.

    Parameters
    ----------
    parent_pid : int
        ``os.getpid()`` of the parent, taken before the fork. If the parent is
        already gone when the worker gets here, the worker exits at once.

    Notes
    -----
    On Linux the worker is killed (``SIGKILL``) when its parent dies; that
    includes a parent killed by ``SIGKILL``, which cannot clean up. ``SIGINT``
    is ignored and ``SIGTERM`` gets its default action (see the module doc).
    Elsewhere only the signal settings apply.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _set_parent_death_signal(signal.SIGKILL)
    if os.getppid() != parent_pid:  # the parent died before the death signal was armed
        os._exit(1)


def stop_process(proc: Any, timeout: float = 5.0) -> None:
    """Stop one :class:`multiprocessing.Process` now: SIGTERM, then SIGKILL after ``timeout``."""
    if proc.pid is None:  # never started
        return
    if proc.is_alive():
        proc.terminate()
    proc.join(timeout)
    if proc.is_alive():
        proc.kill()
        proc.join()


def terminate_pool(pool: Any, timeout: float = 5.0) -> None:
    """Shut a :class:`~concurrent.futures.ProcessPoolExecutor` down without waiting for its work.

    Queued tasks are cancelled and the worker processes, running ones
    included, are terminated (killed after ``timeout`` seconds).
    """
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in processes:
        with contextlib.suppress(Exception):
            if proc.is_alive():
                proc.terminate()
    for proc in processes:
        with contextlib.suppress(Exception):
            proc.join(timeout)
            if proc.is_alive():
                proc.kill()
                proc.join()


def stop_children(timeout: float = 2.0) -> int:
    """Stop every :mod:`multiprocessing` child of this process still running; return how many.

    A safety net for the command line after an interrupt: the parallel
    sections stop their own workers, so normally there is none.
    """
    import multiprocessing

    children = multiprocessing.active_children()
    for proc in children:
        with contextlib.suppress(Exception):
            stop_process(proc, timeout)
    if children:
        log.debug("stopped %d leftover worker process(es)", len(children))
    return len(children)
