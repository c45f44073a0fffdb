"""Running a batch's meshes: one mesh in a worker, many on an executor, under a memory budget.

* :func:`run_one` segments one mesh and writes its outputs as one atomic set
  (:func:`meshseg.outputs.write_outputs`); it never raises, a failure comes
  back as a ``failed`` result with a one-line error.
* :func:`estimate_peak` plans a mesh's peak memory from its face count and the
  config; :func:`next_task` starts a mesh only when the running ones' estimates
  and its own fit in the budget (a mesh that alone exceeds it runs alone).
* :class:`Executor` is what the coordinator runs tasks on: ``submit``,
  ``wait_first`` and ``close``, with :meth:`Executor.map_unordered` (the
  scheduling loop) on top. :class:`LocalExecutor` is a process pool on this
  machine; :class:`~meshseg.batch.dask_executor.DaskExecutor` runs them on a
  Dask cluster with the same methods.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import functools
import hashlib
import json
import logging
import os
import resource
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from meshseg.api import resolve_config
from meshseg.errors import MeshsegError
from meshseg.export.command import run_exports
from meshseg.io.atomic import read_manifest
from meshseg.io.meshes import load_mesh
from meshseg.outputs import package_versions, write_outputs
from meshseg.parallel import start_context, terminate_pool, worker_setup
from meshseg.pipeline.config import PipelineSpec, config_from_data
from meshseg.pipeline.runner import Pipeline, RunHooks
from meshseg.resources import available_memory
from meshseg.runtime import set_blas_threads

log = logging.getLogger("meshseg")

#: Resident memory of a worker before it reads a mesh (Python, numpy, scipy, trimesh).
BASE_BYTES = 150 << 20
#: Bytes per face of the input mesh: the mesh, its check and repair, the dual graph on the
#: full mesh, the projection and boundary refinement, the output files.
FULL_MESH_BYTES_PER_FACE = 3000


@dataclass(frozen=True)
class BatchTask:
    """What a worker needs to segment one mesh (picklable: paths and the config as data).

    Attributes
    ----------
    rel : str
        The mesh's key in the results store.
    path : str
        The mesh file.
    outdir : str
        The folder of its outputs.
    config : str
        Config file or shipped config name as given (shown, and resolved in the
        worker with ``overrides`` and ``allow_code`` when ``config_data`` is empty).
    config_data : str
        The resolved config as canonical JSON (:func:`shipped_config`: overrides
        applied, sub-pipeline files inlined). When set, the worker checks this
        data and never reads a config file, so a remote worker needs neither the
        file nor the coordinator's shipped configs.
    config_source, base_dir : str
        The config's source (for the report) and the folder it was read from.
    exports : tuple of str
        What ``--export`` asked for (``glb``, ``parts``), with ``parts_format``.
    estimate : int
        Planned peak bytes (:func:`estimate_peak`).
    """

    rel: str
    path: str
    outdir: str
    config: str
    overrides: tuple[str, ...] = ()
    allow_code: bool = False
    render: bool = False
    estimate: int = 0
    config_data: str = ""
    html: bool = False
    config_source: str = ""
    base_dir: str = ""
    exports: tuple[str, ...] = ()
    parts_format: str = "ply"

    @property
    def stem(self) -> str:
        return Path(self.path).stem

    @property
    def key(self) -> str:
        """The task's name in logs and on a cluster's dashboard."""
        return self.rel


def config_hash(
    spec: PipelineSpec,
    overrides: Sequence[str],
    render: bool = False,
    html: bool = False,
    exports: Sequence[str] = (),
    parts_format: str = "ply",
) -> str:
    """SHA-256 of the config as run: its data (overrides applied), the overrides, the seed.

    Canonical JSON (sorted keys, no spaces), so the same config hashes the same
    whichever file or name it came from; ``render`` and ``html`` are included
    because they change the output set (``html`` only when set, so the hashes
    of earlier batches stay valid; so are the exports, with their parts format).
    """
    material = {
        "config": spec.data,
        "overrides": list(overrides),
        "seed": spec.seed,
        "render": bool(render),
    }
    if html:
        material["html"] = True
    if exports:
        material["export"] = [*exports, parts_format] if "parts" in exports else list(exports)
    text = json.dumps(material, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


# --------------------------------------------------------------------------- memory planning


def estimate_peak(spec: PipelineSpec, faces: int) -> int:
    """Planned peak bytes of one worker running ``spec`` on a mesh of ``faces`` faces.

    A worker's base, a cost per face of the input mesh, and the largest
    working array of any stage. Every stage is asked in turn
    (:meth:`~meshseg.pipeline.stage.Stage.cost`, with the faces the stage
    before it leaves: ``simplify`` lowers them), so a plugin's own arrays
    count like the dense distance path's or a Nyström embedding's.
    Sub-pipelines (``recurse``) count with their largest stage, run on the
    working mesh their stage is given.
    """
    return BASE_BYTES + FULL_MESH_BYTES_PER_FACE * faces + _working_peak(spec, faces)


def _working_peak(spec: PipelineSpec, faces: int) -> int:
    """The largest ``peak_bytes`` of the stages of ``spec`` run on a mesh of ``faces`` faces."""
    working, peak = faces, 0
    for stage in spec.stages:
        for nested in stage.nested.values():
            peak = max(peak, _working_peak(nested, working))
        cost = stage.cls.cost(stage.values, working)
        peak = max(peak, int(cost.peak_bytes))
        working = int(cost.faces_out)
    return peak


def next_task(
    pending: Sequence[Any], running: Sequence[int], budget: int | None, cost: Callable[[Any], int]
) -> int | None:
    """Index of the pending task to start now, or None to wait for a running one.

    The first pending task whose ``cost`` fits beside the running ones' in
    ``budget`` (bytes; None: no limit). With nothing running, the first
    pending task starts whatever its cost: a mesh that alone exceeds the
    budget runs alone.
    """
    if not pending:
        return None
    if budget is None or not running:
        return 0
    room = budget - sum(running)
    for index, task in enumerate(pending):
        if cost(task) <= room:
            return index
    return None


# --------------------------------------------------------------------------- executors


class Executor:
    """Where a batch's tasks run. Subclasses implement :meth:`submit`, :meth:`wait_first`
    and :meth:`close`; :meth:`map_unordered` is the scheduling loop on top of them.

    Attributes
    ----------
    jobs : int
        Tasks that may run at once.
    retries : int
        Times a task whose worker died is run again before its death is its
        outcome (a dead worker can take the tasks beside it down too).
    remote : bool
        Whether tasks run on other machines (a cluster): they then get the
        config as data, and this machine's memory does not limit them.
    """

    jobs: int = 1
    retries: int = 0
    remote: bool = False

    def memory_budget(self) -> int | None:
        """Bytes the running tasks' planned peaks may add up to here (None: no limit).

        This machine's available memory for local workers; none on a cluster,
        whose workers keep to their own memory limits.
        """
        return None if self.remote else available_memory()

    def submit(self, fn: Callable[[Any], Any], task: Any) -> Any:
        """Start ``fn(task)``; returns a future (``.result()`` gives or raises its outcome)."""
        raise NotImplementedError

    def wait_first(self, futures: Iterable[Any]) -> set[Any]:
        """Block until at least one of ``futures`` is finished; return the finished ones."""
        raise NotImplementedError

    def close(self, cancel: bool = False) -> None:
        """Release the workers; ``cancel`` stops running tasks at once."""

    def result(self, future: Any) -> Any:
        """A finished future's outcome (raises the task's exception); taken once per task."""
        return future.result()

    def map_unordered(
        self,
        fn: Callable[[Any], Any],
        tasks: Iterable[Any],
        *,
        budget: int | None = None,
        cost: Callable[[Any], int] = lambda task: 0,
        started: Callable[[Any], None] | None = None,
    ) -> Iterator[tuple[Any, Any]]:
        """Run ``fn`` on every task, at most :attr:`jobs` at once and within ``budget``.

        Yields ``(task, outcome)`` as tasks finish, in any order; ``outcome`` is
        ``fn``'s return value, or the exception that ended the task (a worker
        that died, after :attr:`retries` more tries, each alone on the
        executor so that it dies only of itself). ``started(task)`` is
        called just before a task is submitted. Leaving the loop early (an
        error, Ctrl-C) closes the executor with ``cancel=True``.
        """
        pending = list(tasks)
        running: dict[Any, Any] = {}
        deaths: dict[int, int] = {}  # id(task): times its worker died
        try:
            while pending or running:
                while pending and len(running) < self.jobs:
                    if any(id(t) in deaths for t in running.values()):
                        break  # a task whose worker died runs alone: a second death is its own
                    index = next_task(pending, [cost(t) for t in running.values()], budget, cost)
                    if index is None or (running and id(pending[index]) in deaths):
                        break
                    task = pending.pop(index)
                    if started is not None:
                        started(task)
                    running[self.submit(fn, task)] = task
                for future in self.wait_first(list(running)):
                    task = running.pop(future)
                    try:
                        outcome = self.result(future)
                    except Exception as exc:  # the worker died (killed, out of memory)
                        self.recover()
                        deaths[id(task)] = deaths.get(id(task), 0) + 1
                        if deaths[id(task)] <= self.retries:
                            log.info("a worker died; running %r again", getattr(task, "key", task))
                            pending.insert(0, task)
                            continue
                        outcome = exc
                    yield task, outcome
        except BaseException:
            self.close(cancel=True)
            raise
        self.close()

    def recover(self) -> None:
        """Called after a task's worker died; an executor may replace broken workers."""


def _worker_init(parent: int, blas_threads: int | None = 1) -> None:
    worker_setup(parent)  # dies with the coordinator, even when that is killed with SIGKILL
    if blas_threads is not None:  # one BLAS thread per worker by default: they share the cores
        set_blas_threads(blas_threads)


class InlineExecutor(Executor):
    """Tasks run one after another in this process, each as it is submitted.

    The executor of ``meshseg benchmark --jobs 1`` (and of tests): no worker
    process, so a debugger and a profiler see the work. ``blas_threads`` is
    set while a task runs and restored afterwards, the count the workers of
    :class:`LocalExecutor` run with, so the labels do not depend on the
    executor. Ctrl-C in a task propagates at once.
    """

    jobs = 1

    def __init__(self, blas_threads: int | None = 1) -> None:
        self.blas_threads = blas_threads

    def submit(self, fn: Callable[[Any], Any], task: Any) -> Any:
        future: concurrent.futures.Future = concurrent.futures.Future()
        previous = {} if self.blas_threads is None else set_blas_threads(self.blas_threads)
        try:
            future.set_result(fn(task))
        except Exception as exc:  # handed back as the task's outcome, as a worker's would be
            future.set_exception(exc)
        finally:
            set_blas_threads(previous)
        return future

    def wait_first(self, futures: Iterable[Any]) -> set[Any]:
        return {future for future in futures if future.done()}


class LocalExecutor(Executor):
    """A process pool on this machine (forked workers where available, else spawned).

    Every worker dies with the coordinator (``PR_SET_PDEATHSIG``) and runs
    ``blas_threads`` BLAS threads (default one). A worker that dies (killed,
    out of memory) breaks the pool, and the tasks running in it with
    it: each of them runs once more in a new pool (:attr:`retries`), and a
    task whose worker dies again comes back as its exception.

    Parameters
    ----------
    jobs : int
        Worker processes.
    mp_context : {"fork", "spawn", "forkserver"}, optional
        Start method (:func:`meshseg.parallel.start_context`).
    blas_threads : int or None
        BLAS threads in each worker; None leaves the libraries' own setting.
    """

    def __init__(
        self, jobs: int, mp_context: str | None = None, blas_threads: int | None = 1
    ) -> None:
        self.jobs = max(1, int(jobs))
        self.retries = 1
        self.context = start_context(mp_context)
        self.blas_threads = blas_threads
        self._pool: concurrent.futures.ProcessPoolExecutor | None = None

    def _get_pool(self) -> concurrent.futures.ProcessPoolExecutor:
        if self._pool is None:
            self._pool = concurrent.futures.ProcessPoolExecutor(
                max_workers=self.jobs,
                mp_context=self.context,
                initializer=_worker_init,
                initargs=(os.getpid(), self.blas_threads),
            )
        return self._pool

    def submit(self, fn: Callable[[Any], Any], task: Any) -> Any:
        try:
            return self._get_pool().submit(fn, task)
        except concurrent.futures.BrokenExecutor:
            # a worker died after the last wait: the futures of its pool report it when they
            # are waited on (and their tasks run again); this task starts on a new pool
            self.recover()
            return self._get_pool().submit(fn, task)

    def wait_first(self, futures: Iterable[Any]) -> set[Any]:
        done, _ = concurrent.futures.wait(
            list(futures), return_when=concurrent.futures.FIRST_COMPLETED
        )
        return set(done)

    def recover(self) -> None:
        pool = self._pool
        if pool is not None and getattr(pool, "_broken", False):
            terminate_pool(pool)
            self._pool = None

    def close(self, cancel: bool = False) -> None:
        pool, self._pool = self._pool, None
        if pool is None:
            return
        if cancel:
            terminate_pool(pool)
        else:
            pool.shutdown()


# --------------------------------------------------------------------------- one mesh


def error_line(exc: BaseException) -> str:
    """One line for a failure: a user error's message, else ``Type: message``."""
    text = str(exc) if isinstance(exc, MeshsegError) else f"{type(exc).__name__}: {exc}"
    return " ".join(text.split()) or type(exc).__name__


def shipped_config(spec: PipelineSpec) -> str:
    """``spec``'s data as canonical JSON for the workers, sub-pipeline files inlined.

    The data has the overrides applied already; a sub-pipeline given as a file
    name (``recurse: {stages: parts.yaml}``) is replaced by that file's stage
    list, so the JSON is the whole config and a worker reads no config file.
    """
    return json.dumps(_inline(spec), sort_keys=True, separators=(",", ":"))


def _inline(spec: PipelineSpec) -> dict[str, Any]:
    data = json.loads(json.dumps(spec.data, default=str))
    entries = data.get("stages")
    if not isinstance(entries, list) or len(entries) != len(spec.stages):
        return data
    for entry, stage in zip(entries, spec.stages, strict=True):
        if not stage.nested or not isinstance(entry, dict) or len(entry) != 1:
            continue
        params = next(iter(entry.values()))
        if not isinstance(params, dict):
            continue
        for name, nested in stage.nested.items():
            if isinstance(params.get(name), str):  # a file: its stages, inlined
                params[name] = _inline(nested).get("stages", [])
    return data


@functools.lru_cache(maxsize=8)
def _spec(
    config: str,
    overrides: tuple[str, ...],
    allow_code: bool,
    data: str = "",
    source: str = "",
    base_dir: str = "",
) -> PipelineSpec:
    if not data:
        return resolve_config(config, list(overrides), allow_code=allow_code)
    return config_from_data(
        json.loads(data),
        None,
        source or "<batch>",
        (),
        None,
        Path(base_dir) if base_dir else None,
        allow_code=allow_code,
    )


def _reset_peak() -> bool:
    """Reset this process's peak resident set (Linux ``clear_refs``); False where it cannot."""
    try:
        with open("/proc/self/clear_refs", "w") as handle:
            handle.write("5")
        return True
    except OSError:
        return False


def _peak_rss() -> int:
    """Peak resident bytes of this process (``VmHWM``, else ``ru_maxrss``)."""
    with contextlib.suppress(OSError, ValueError, IndexError):
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def run_one(task: BatchTask) -> dict[str, Any]:
    """Segment one mesh and write its outputs; never raises.

    Returns
    -------
    dict
        ``status`` (``done`` or ``failed``), ``error`` (one line), ``faces``,
        ``k``, ``seconds``, ``stage_seconds``, ``total_seconds``, ``peak_memory``
        (the process's peak resident bytes while it ran this mesh), ``worker``
        (``hostname:pid``) and ``run_id`` (of the output set's manifest).
    """
    start = time.perf_counter()
    _reset_peak()
    out: dict[str, Any] = {"worker": f"{os.uname().nodename}:{os.getpid()}", "status": "failed"}
    try:
        spec = _spec(
            task.config,
            task.overrides,
            task.allow_code,
            task.config_data,
            task.config_source,
            task.base_dir,
        )
        mesh = load_mesh(task.path)
        out["faces"] = len(mesh.faces)
        read_seconds = time.perf_counter() - start
        result = Pipeline.from_spec(spec).run(mesh, hooks=RunHooks(), source=task.path)
        report = dict(result.report)
        report["mesh"] = task.path
        report["read_seconds"] = round(read_seconds, 4)
        report["versions"] = package_versions()
        extra = None
        if task.html:  # <stem>.html, the browser viewer, is one more file of the set
            from meshseg.viewer.sources import result_files

            extra = result_files(task.stem, mesh, result, report, Path(task.path).name)
        extra = run_exports(
            report, task.stem, mesh, task.path, result, task.exports, task.parts_format, extra
        )
        written = write_outputs(
            task.outdir,
            task.stem,
            mesh,
            result,
            render=task.render,
            report=report,
            started=start,
            extra=extra,
        )
        manifest = read_manifest(written[-1]) or {}
        stage_seconds: dict[str, float] = {}
        for record in result.report["stages"]:
            name = str(record["stage"])
            stage_seconds[name] = round(stage_seconds.get(name, 0.0) + record["seconds"], 4)
        out.update(
            status="done",
            k=int(result.k),
            seconds=float(result.report["seconds"]),
            stage_seconds=stage_seconds,
            run_id=manifest.get("run_id"),
        )
    except Exception as exc:  # one failing mesh never stops the batch
        log.debug("%s failed", task.path, exc_info=True)
        out["error"] = error_line(exc)
    out["total_seconds"] = round(time.perf_counter() - start, 4)
    out["peak_memory"] = _peak_rss()
    return out
