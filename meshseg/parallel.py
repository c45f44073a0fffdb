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
  removed, workers stopped) just like Ctrl-C (:func:`sigterm_raises`). A
  child forked meanwhile has a worker's signal settings from the fork on,
  before it reaches :func:`worker_setup`.

How this process and its workers use the machine (BLAS threads, malloc,
huge pages) is :mod:`meshseg.runtime`.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import multiprocessing.connection
import os
import pickle
import signal
import threading
import traceback
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from meshseg.errors import StageError
from meshseg.runtime import set_parent_death_signal

log = logging.getLogger(__name__)


class Terminated(KeyboardInterrupt):
    """Raised in the main thread when the process gets SIGTERM (see :func:`sigterm_raises`)."""


def _raise_terminated(signum: int, frame: Any) -> None:
    raise Terminated(f"signal {signum}")


def _signals_of_a_worker_in_child() -> None:
    """After a fork inside :func:`sigterm_raises`: the child has a worker's signals at once.

    Every child the command line forks is a worker, and :func:`worker_setup`
    gives it these signal settings (SIGINT ignored, SIGTERM's default
    action); here it has them from the fork on. Otherwise a Ctrl-C at the
    terminal (the whole process group) or the parent's SIGTERM as it stops
    its workers, arriving before ``worker_setup``, would raise inside
    multiprocessing's start-up code, which prints a traceback.
    """
    try:
        if signal.getsignal(signal.SIGTERM) is _raise_terminated:
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
    except ValueError:  # not the main thread: nothing Python-level to undo
        pass


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_signals_of_a_worker_in_child)


@contextlib.contextmanager
def sigterm_raises() -> Iterator[None]:
    """Within the block, SIGTERM raises :class:`Terminated` in the main thread.

    Outside the main thread (where Python cannot set handlers) or when SIGTERM
    is ignored, nothing changes. The previous handler is restored afterwards,
    unless the block replaced this one (a command that finished ignores
    SIGTERM from then on: :meth:`meshseg.io.atomic.SignalHold.finish`).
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
        if signal.getsignal(signal.SIGTERM) is _raise_terminated:
            signal.signal(signal.SIGTERM, previous)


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
    set_parent_death_signal(signal.SIGKILL)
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


# --------------------------------------------------------------------------- how many workers


def available_cpus() -> int:
    """CPUs this process may run on (its affinity mask where the OS has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


#: CPUs lent to forked children this process is running beside (:func:`cpus_lent`).
_lent = 0


@contextlib.contextmanager
def cpus_lent(count: int = 1) -> Iterator[None]:
    """While active, :func:`default_n_jobs` counts ``count`` CPUs fewer.

    For a process that works while a child it forked (:func:`in_child`) works beside it: the
    work it does meanwhile should not fork workers onto the child's CPU.
    """
    global _lent
    _lent += count
    try:
        yield
    finally:
        _lent -= count


def can_fork() -> bool:
    """Whether the ``fork`` start method exists here (not on Windows; macOS has it)."""
    return "fork" in multiprocessing.get_all_start_methods()


def start_context(name: str | None = None) -> multiprocessing.context.BaseContext:
    """The multiprocessing context ``name``; None: ``fork`` where available, else ``spawn``."""
    if name is None:
        name = "fork" if can_fork() else "spawn"
    return multiprocessing.get_context(name)


def resident_bytes() -> int | None:
    """Resident memory of this process in bytes (``/proc/self/statm``), None where unknown."""
    try:
        with open("/proc/self/statm") as statm:
            return int(statm.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError, AttributeError):
        return None


def default_n_jobs(size: int, min_size: int, max_resident: int | None = None) -> int:
    """Worker processes for a job of ``size`` by default: every CPU, or one.

    One in-process worker when ``size < min_size``, when ``fork`` is not
    available, or when this process is itself a multiprocessing child (a
    benchmark runner with ``--jobs`` already keeps the CPUs busy, and daemonic
    workers may not start processes); otherwise every available CPU but those
    lent to a child working beside this process (:func:`cpus_lent`).

    Also one when this process holds more than ``max_resident`` bytes
    (:func:`resident_bytes`). A fork's cost grows with the parent, not with
    the job: the parent's page tables are copied, and every page the parent
    writes afterwards faults once more (copy-on-write), for the rest of the
    run. A small job forked from a large process (the 4000-face working mesh
    of a 3.2M-face input) loses more that way than its workers save
    (docs/performance.md).
    """
    if size < min_size or not can_fork():
        return 1
    if multiprocessing.parent_process() is not None:
        return 1
    if max_resident is not None:
        resident = resident_bytes()
        if resident is not None and resident > max_resident:
            log.info(
                "%.0f MB resident, above %.0f MB for this job: running in one process",
                resident / 2**20,
                max_resident / 2**20,
            )
            return 1
    return max(1, available_cpus() - _lent)


def resolve_n_jobs(
    n_jobs: int | None, size: int, min_size: int, what: str, max_resident: int | None = None
) -> int:
    """The number of processes to use for a request of ``n_jobs`` on a job of ``size``.

    ``None`` gives :func:`default_n_jobs` (with ``max_resident``), ``-1`` every
    available CPU. A number
    is an upper bound: jobs below ``min_size`` always run in one process
    (starting workers would cost more than it saves), and so does every request
    where workers cannot be started: no ``fork`` start method, or this process
    is a daemonic multiprocessing worker (logged).

    Raises
    ------
    StageError
        If ``n_jobs`` is not None, -1 or a positive integer (``what`` names the caller).
    """
    if n_jobs is None:
        return default_n_jobs(size, min_size, max_resident)
    if isinstance(n_jobs, bool) or not isinstance(n_jobs, int | np.integer):
        raise StageError(f"{what}: n_jobs={n_jobs!r} must be a positive integer, -1 or None")
    jobs = int(n_jobs)
    if jobs == -1:
        jobs = available_cpus()
    if jobs < 1:
        raise StageError(f"{what}: n_jobs={n_jobs!r} must be a positive integer, -1 or None")
    if jobs == 1 or size < min_size:
        return 1
    if not can_fork():
        log.info("%s: no 'fork' start method here; running in one process", what)
        return 1
    if multiprocessing.current_process().daemon:
        log.info("%s: daemonic processes cannot start workers; running in one process", what)
        return 1
    return jobs


# --------------------------------------------------------------------------- forked phases


class WorkersUnavailable(Exception):
    """Worker processes or their shared buffer could not be created."""


class ResultNotSent(RuntimeError):
    """:func:`in_child`'s work finished, but its result could not be pickled back."""


def in_thread(work: Callable[..., Any], *args: Any, name: str = "meshseg") -> Callable[[], Any]:
    """Start ``work(*args)`` in a thread; the function returned waits and gives its result.

    For work on large arrays that numpy runs without the GIL (sorts, gathers,
    arithmetic), so it overlaps the caller's own. The function returned
    raises what ``work`` raised. The thread is a daemon: if the caller never
    waits (it raised first), the work runs to its end unobserved.
    """
    answer: dict[str, Any] = {}

    def body() -> None:
        try:
            answer["value"] = work(*args)
        except BaseException as exc:  # handed to the caller, which raises it
            answer["error"] = exc

    thread = threading.Thread(target=body, name=name, daemon=True)
    thread.start()

    def result() -> Any:
        thread.join()
        if "error" in answer:
            raise answer["error"]
        return answer["value"]

    return result


class Child:
    """A forked child running one piece of work (:func:`in_child`): call it to wait for the
    result, or :meth:`stop` it to leave without one."""

    def __init__(self, proc: Any, receive: Any, name: str) -> None:
        self._proc = proc
        self._receive = receive
        self.name = name

    def __call__(self) -> Any:
        """Wait for the child's result and end it; raise what the work raised."""
        try:
            try:
                kind, value = self._receive.recv()
            except EOFError:
                self._proc.join(timeout=5)
                raise RuntimeError(
                    f"worker {self.name} died before it answered (exit code {self._proc.exitcode})"
                ) from None
            if kind == "error":
                raise value
            return value
        finally:
            self.stop()

    def stop(self) -> None:
        """End the child now (SIGTERM, then SIGKILL), whether or not it has answered."""
        stop_process(self._proc)
        self._receive.close()


def in_child(work: Callable[..., Any], *args: Any, name: str = "meshseg") -> Child:
    """Start ``work(*args)`` in a forked child; calling the :class:`Child` waits for the result.

    For work that holds the GIL (scipy's Dijkstra, the merge loop) and so gains nothing from a
    thread. The child inherits everything in memory; its result comes back pickled, so it
    should be small (an ensemble member's labels and tree, not its distance matrix). Waiting
    raises what ``work`` raised (the same exception when it pickles, else a
    :class:`RuntimeError` with the child's traceback), :class:`ResultNotSent` when the result
    does not pickle, or a :class:`RuntimeError` when the child died. Waiting, or leaving early
    (an error, Ctrl-C), always ends the child; so does :meth:`Child.stop`, for a caller that
    leaves without waiting. A fork the OS refuses raises :class:`WorkersUnavailable` here.
    """
    ctx = multiprocessing.get_context("fork")
    receive, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child_body, args=(work, args, send, os.getpid()), name=name)
    proc.daemon = True
    try:
        proc.start()
    except OSError as exc:  # fork refused (memory, process limit)
        receive.close()
        raise WorkersUnavailable(str(exc)) from exc
    finally:
        send.close()
    return Child(proc, receive, name)


def _child_body(work: Callable[..., Any], args: tuple, link, parent: int) -> None:
    """Body of :func:`in_child`'s process: run, send ``("ok", value)`` or ``("error", exc)``."""
    worker_setup(parent)  # dies with the parent; Ctrl-C is the parent's to handle
    try:
        answer = ("ok", work(*args))
    except BaseException as exc:
        answer = ("error", exc)
        try:
            pickle.loads(pickle.dumps(exc))
        except Exception:  # an exception that does not survive pickling: its traceback
            answer = ("error", RuntimeError(f"worker failed:\n{traceback.format_exc()}"))
    try:
        link.send(answer)
    except Exception:  # the result does not pickle
        link.send(("error", ResultNotSent(f"{traceback.format_exc()}")))
    finally:
        link.close()


def run_phases(phases: list[Callable[[int], None]], n_jobs: int, name: str = "meshseg") -> None:
    """Run every phase on ``n_jobs`` workers (this process is worker 0), in lock step.

    Workers are forked children that inherit everything in memory; results go
    through shared buffers the phases write to. After each phase every child
    reports and waits for the go-ahead, so phase ``k + 1`` starts only when all
    workers have finished phase ``k``. A child that fails or dies stops the
    others and raises :class:`RuntimeError` here; a fork the OS refuses raises
    :class:`WorkersUnavailable`.
    """
    ctx = multiprocessing.get_context("fork")
    links = []
    procs = []
    try:
        for w in range(1, n_jobs):
            parent_end, child_end = ctx.Pipe()
            proc = ctx.Process(
                target=_phase_worker,
                args=(phases, w, child_end, os.getpid()),
                name=f"{name}-{w}",
            )
            proc.daemon = True
            try:
                proc.start()
            except OSError as exc:  # fork refused (memory, process limit)
                raise WorkersUnavailable(str(exc)) from exc
            finally:
                child_end.close()
            links.append(parent_end)
            procs.append(proc)
        for k, phase in enumerate(phases):
            phase(0)
            _wait_for_phase(links, procs, k)
            if k + 1 < len(phases):
                for link in links:
                    link.send("go")
        for proc in procs:
            proc.join()
    finally:  # on an error or an interrupt the workers are stopped at once
        for proc in procs:
            stop_process(proc)
        for link in links:
            link.close()


def _wait_for_phase(links: list, procs: list, phase: int) -> None:
    """Block until every child reports phase ``phase`` done; raise if one fails or dies."""
    pending = dict(zip(links, procs, strict=True))
    while pending:
        ready = multiprocessing.connection.wait(
            list(pending) + [p.sentinel for p in pending.values()]
        )
        for link in list(pending):
            proc = pending[link]
            if link not in ready and proc.sentinel not in ready:
                continue
            message = None
            if link in ready or link.poll():
                try:
                    message = link.recv()
                except EOFError:
                    pass
            if message == ("done", phase):
                del pending[link]
                continue
            if isinstance(message, tuple) and message[0] == "error":
                raise RuntimeError(f"worker {proc.name} failed:\n{message[1]}")
            proc.join(timeout=5)
            raise RuntimeError(
                f"worker {proc.name} died in phase {phase} (exit code {proc.exitcode})"
            )


def _phase_worker(phases: list[Callable[[int], None]], w: int, link, parent: int) -> None:
    """Body of a forked worker: run each phase, report, wait for the go-ahead."""
    try:
        worker_setup(parent)  # dies with the parent; Ctrl-C is the parent's to handle
        for k, phase in enumerate(phases):
            phase(w)
            link.send(("done", k))
            if k + 1 < len(phases) and link.recv() != "go":
                return
    except EOFError:  # the parent went away
        return
    except BaseException:
        try:
            link.send(("error", traceback.format_exc()))
        finally:
            os._exit(1)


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
