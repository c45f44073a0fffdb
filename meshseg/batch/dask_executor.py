"""A batch on a Dask cluster: ``meshseg batch --scheduler ...`` (``pip install meshseg[dask]``).

The coordinator (the ``meshseg batch`` process) plans the batch, submits one
task per mesh with ``client.submit(run_one, task, pure=False, key=...)`` and
takes the results back as rows as they finish
(``distributed.wait(..., return_when="FIRST_COMPLETED")``); it alone writes the
SQLite store. A task is the mesh's file path, its output folder and the
resolved config *data* (no config file or shipped config name is read on a
worker), so:

* every worker must have meshseg installed (the same version: labels depend on it),
  and the stages the config names (plugins; ``module:Class`` modules with
  ``--allow-code``);
* the input paths and the ``-o`` folder must be the same paths on every worker
  and on the coordinator (a shared file system): the workers write the outputs
  there, renamed into place whole.

A worker that dies is Dask's business: the scheduler reruns its tasks on the
other workers (up to ``distributed.scheduler.allowed-failures`` times, then the
task fails with ``KilledWorker`` and the mesh is recorded failed). The
coordinator sees each submitted future finish once, so a retried mesh is one
row and one attempt.
"""

from __future__ import annotations

import logging
import time
import uuid
from collections.abc import Callable, Iterable
from typing import Any

from meshseg.batch.engine import Executor, run_one
from meshseg.errors import MeshsegError

INSTALL_HINT = "Dask is not installed; install it with: pip install 'meshseg[dask]'"

_BLAS_SET = False


def import_distributed() -> Any:
    """``dask.distributed``, or a one-line user error saying how to install it."""
    try:
        import distributed
    except ImportError:
        raise MeshsegError(INSTALL_HINT) from None
    return distributed


def run_on_worker(task: Any, fn: Callable[[Any], Any] = run_one) -> Any:
    """``fn(task)`` on a Dask worker (default :func:`~meshseg.batch.engine.run_one`),
    with one BLAS thread.

    The BLAS thread count changes the last bits of eigenvectors (and so,
    rarely, labels); one thread per worker, as the local workers run, keeps
    the labels equal to a local run's.
    """
    global _BLAS_SET
    if not _BLAS_SET:
        from meshseg.runtime import set_blas_threads

        set_blas_threads(1)
        _BLAS_SET = True
    return fn(task)


#: Dask config of the workers meshseg starts: no statistical profiler (it samples the
#: task's stack every 10 ms; off, the 38 PSB meshes ran ~10 % faster on 2 workers).
WORKER_CONFIG = {"distributed.worker.profile.enabled": False}

#: Variables Dask's nanny sets in its workers that meshseg's workers leave out:
#: ``MALLOC_TRIM_THRESHOLD_=65536`` hands freed heap back to the system at once, and each
#: mesh's arrays are then faulted in again (measured: 3-5 % more CPU time, all of it system
#: time, on the Princeton meshes).
DROPPED_WORKER_ENVIRON = ("MALLOC_TRIM_THRESHOLD_",)


def worker_config() -> dict[str, Any]:
    """:data:`WORKER_CONFIG` plus the nanny's worker environment without
    :data:`DROPPED_WORKER_ENVIRON`."""
    import dask

    import_distributed()  # registers the distributed.* config defaults
    key = "distributed.nanny.pre-spawn-environ"
    environ = {
        name: value
        for name, value in dict(dask.config.get(key, default={}) or {}).items()
        if name not in DROPPED_WORKER_ENVIRON
    }
    return {**WORKER_CONFIG, key: environ}


def start_local_cluster(workers: int, **kwargs: Any) -> Any:
    """A ``LocalCluster`` of ``workers`` one-thread processes (:func:`worker_config`:
    profiler off, heap kept), no dashboard."""
    import dask

    distributed = import_distributed()
    options = {
        "n_workers": workers,
        "threads_per_worker": 1,
        "processes": True,
        "dashboard_address": None,
        **kwargs,
    }
    with dask.config.set(worker_config()):
        return distributed.LocalCluster(**options)


class DaskExecutor(Executor):
    """Tasks on a Dask cluster, through a ``distributed.Client``.

    Parameters
    ----------
    scheduler : str, optional
        The scheduler's address (``tcp://host:8786``).
    scheduler_file : str, optional
        A scheduler file (``dask scheduler --scheduler-file FILE``).
    local_cluster : int, optional
        Start a ``LocalCluster`` of that many worker processes (one thread
        each) on this machine instead, closed with the executor.
    jobs : int, optional
        Most tasks submitted at once; default the cluster's worker threads
        (looked up again as workers come and go).
    client : distributed.Client, optional
        Use this client (not closed with the executor).
    """

    #: Seconds between looks at the cluster's thread count.
    REFRESH_SECONDS = 5.0
    remote = True

    def __init__(
        self,
        scheduler: str | None = None,
        *,
        scheduler_file: str | None = None,
        local_cluster: int | None = None,
        jobs: int | None = None,
        client: Any = None,
        timeout: float = 30.0,
    ) -> None:
        distributed = import_distributed()
        self._distributed = distributed
        self._cluster = None
        self._own_client = client is None
        if client is None:
            try:
                if local_cluster:
                    logging.getLogger("distributed").setLevel(logging.WARNING)
                    self._cluster = start_local_cluster(int(local_cluster))
                    client = distributed.Client(self._cluster, timeout=timeout)
                elif scheduler_file:
                    client = distributed.Client(scheduler_file=scheduler_file, timeout=timeout)
                else:
                    client = distributed.Client(scheduler, timeout=timeout)
            except (OSError, TimeoutError, ValueError) as exc:
                where = scheduler or scheduler_file or "a local cluster"
                text = " ".join(str(exc).split())
                raise MeshsegError(f"cannot reach the Dask scheduler {where}: {text}") from None
        self.client = client
        self._max_jobs = jobs
        self._jobs = 1
        self._looked = -1e9
        self._futures: set[Any] = set()

    @property
    def address(self) -> str:
        return str(self.client.scheduler.address)

    @property
    def jobs(self) -> int:  # type: ignore[override]
        now = time.monotonic()
        if now - self._looked >= self.REFRESH_SECONDS:
            self._looked = now
            threads = sum(self.client.nthreads().values())
            self._jobs = max(1, threads)
        return self._jobs if self._max_jobs is None else min(self._jobs, self._max_jobs)

    def wait_for_workers(self, n: int = 1, timeout: float = 60.0) -> None:
        try:
            self.client.wait_for_workers(n, timeout=timeout)
        except TimeoutError:
            raise MeshsegError(
                f"the Dask scheduler {self.address} has no workers after {timeout:.0f} s; "
                "start some with: dask worker " + self.address
            ) from None
        self._looked = -1e9

    def submit(self, fn: Callable[[Any], Any], task: Any) -> Any:
        name = getattr(task, "key", "task")  # BatchTask and MeshTask name themselves
        future = self.client.submit(
            run_on_worker, task, fn, pure=False, key=f"meshseg-{name}-{uuid.uuid4().hex}"
        )
        self._futures.add(future)
        return future

    def wait_first(self, futures: Iterable[Any]) -> set[Any]:
        done, _ = self._distributed.wait(list(futures), return_when="FIRST_COMPLETED")
        self._futures -= set(done)
        return set(done)

    def result(self, future: Any) -> Any:
        """The outcome, then the future released at once.

        A result the client still holds is recomputed when the worker keeping
        it dies; that would run the mesh again and overwrite its outputs
        after the row was recorded. Released, the scheduler forgets the task.
        """
        try:
            return future.result()
        finally:
            self._futures.discard(future)
            future.release()

    def close(self, cancel: bool = False) -> None:
        futures, self._futures = list(self._futures), set()
        if cancel and futures:
            try:
                self.client.cancel(futures, force=True)
            except Exception:  # the scheduler may be gone already
                pass
        if self._own_client:
            self.client.close()
            if self._cluster is not None:
                self._cluster.close()
                self._cluster = None


def connect(
    scheduler: str | None = None,
    scheduler_file: str | None = None,
    local_cluster: int | None = None,
    jobs: int | None = None,
    *,
    wait: bool = True,
) -> DaskExecutor:
    """A :class:`DaskExecutor` on the cluster the command-line options name.

    With ``wait``, it waits (up to a minute) for a first worker, and says how
    to start one when none comes; the executor is closed on any failure.
    """
    executor = DaskExecutor(
        scheduler, scheduler_file=scheduler_file, local_cluster=local_cluster, jobs=jobs
    )
    if wait:
        try:
            executor.wait_for_workers(1)
        except BaseException:
            executor.close(cancel=True)
            raise
    return executor
