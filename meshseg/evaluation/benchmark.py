"""Run a config over a Princeton-style data set and score it against the human segmentations.

:func:`run_benchmark` segments every mesh of one or more Princeton-style
folders with one config, scores our labels against each human segmentation of
the mesh (:mod:`meshseg.evaluation.metrics`), and writes ``per_mesh.csv``,
``summary.csv``, ``summary.md``, ``run.json``, ``seg/<id>.seg`` (and with
``render=True`` ``contact_sheet.png``) into the output folder. A mesh's score
is the mean over its human segmentations; a data set's score the plain mean
over its meshes (``CD`` over the meshes where it is defined). Next to ours
every table shows the human baseline (the mean over all pairs of a mesh's
human segmentations) and the one-segment baseline (the whole mesh as one
segment).

This module ties the steps together; each has its own module:

:mod:`meshseg.evaluation.dataset`
    the data folders, their meshes, human segmentations and ``nSeg-ByModel``
    tables; categories and cross-validation folds.
:mod:`meshseg.evaluation.plan`
    which k each mesh runs with (``k_from``: ``"model"``, ``"segmentation"``,
    ``"auto"`` or a number).
:mod:`meshseg.evaluation.row`
    the columns and statuses of a mesh's ``per_mesh.csv`` row.
:mod:`meshseg.evaluation.run`
    the per-mesh work (read, segment, score, render) and the process pool.
:mod:`meshseg.evaluation.score`
    one mesh's scores: ours, the human and the one-segment baselines.
:mod:`meshseg.evaluation.summary`
    per-category, per-fold and overall means.
:mod:`meshseg.evaluation.report`
    the tables, ``summary.md``, the CSVs, ``run.json`` and ``seg/``.
:mod:`meshseg.evaluation.contact_sheet`
    the pictures of ``contact_sheet.png``.
:mod:`meshseg.evaluation.command`
    the ``meshseg benchmark`` command
    (:func:`~meshseg.evaluation.command.add_benchmark_parser`).

k reaches the pipeline as the ``k`` override (:func:`meshseg.api.k_override`): the
k of the stage that decides the number of segments (``embed``, or ``merge``).
The meshes run on the batch engine's executors (:mod:`meshseg.batch.engine`),
as ``meshseg batch`` runs them: one after another in this process, in a local
process pool (``n_jobs > 1``) under the machine's memory budget, or on a Dask
cluster (``executor=``). A mesh's work does not depend on which: its labels
and scores are the same bytes for any job count. A mesh that fails is
reported with its error and the run goes on.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from meshseg.api import k_override, resolve_config
from meshseg.batch.engine import (
    Executor,
    InlineExecutor,
    LocalExecutor,
    estimate_peak,
    shipped_config,
)
from meshseg.batch.inputs import face_count_hint
from meshseg.errors import MeshsegError
from meshseg.evaluation.contact_sheet import sheet_png
from meshseg.evaluation.dataset import scan_dataset
from meshseg.evaluation.plan import describe_k_from, parse_k_from
from meshseg.evaluation.report import (
    per_mesh_csv,
    run_json,
    summary_csv,
    summary_markdown,
    write_seg_files,
)
from meshseg.evaluation.row import OK, PARTIAL
from meshseg.evaluation.run import (
    MeshOutcome,
    MeshTask,
    pool_overrides,
    progress_line,
    run_tasks,
)
from meshseg.evaluation.summary import summarize
from meshseg.io.atomic import check_output_dir, write_files_atomic
from meshseg.outputs import package_versions
from meshseg.pipeline.config import PipelineSpec, config_from_data

__all__ = ["BenchmarkResult", "run_benchmark"]

log = logging.getLogger("meshseg")


@dataclass
class BenchmarkResult:
    """What :func:`run_benchmark` returns.

    Attributes
    ----------
    rows : list of dict
        One row per mesh, by id (keys :data:`meshseg.evaluation.row.ROW_FIELDS`
        and ``stage_seconds``).
    summary : dict
        See :func:`meshseg.evaluation.summary.summarize`.
    outdir : Path
    files : list of Path
        Every file written.
    wall_seconds : float
    info : dict
        What ``run.json`` holds.
    """

    rows: list[dict[str, Any]]
    summary: dict[str, Any]
    outdir: Path
    files: list[Path]
    wall_seconds: float
    info: dict[str, Any]

    @property
    def succeeded(self) -> int:
        """Number of meshes that were scored."""
        return sum(1 for r in self.rows if r["status"] in (OK, PARTIAL))

    @property
    def exit_code(self) -> int:
        """0 when at least one mesh was scored, else 1."""
        return 0 if self.succeeded else 1


def _config_label(config: Any, spec: PipelineSpec) -> str:
    if isinstance(config, str | Path):
        return str(config) if str(config) == spec.source else f"{config} ({spec.source})"
    return spec.source


def run_benchmark(
    data_dir: str | Path,
    config: Any,
    outdir: str | Path,
    k_from: str | int = "model",
    n_jobs: int = 1,
    render: bool = False,
    ids: Iterable[int] | None = None,
    overrides: Sequence[str] = (),
    seed: int | None = None,
    *,
    progress: Callable[[str], None] | None = None,
    command: str | None = None,
    mp_context: str | None = None,
    blas_threads: int | None = 1,
    allow_code: bool = False,
    executor: Executor | None = None,
) -> BenchmarkResult:
    """Segment every mesh of a Princeton-style folder and score it.

    Parameters
    ----------
    data_dir : path-like
        ``off/<id>.off`` and ``seg/Benchmark/<id>/<id>_<j>.seg``.
    config : path, str, dict or PipelineSpec
        As for :func:`meshseg.segment` (a file, a shipped config's name, a dict).
    outdir : path-like
        Output folder (created).
    k_from : {"model", "segmentation", "auto"} or int
        Where each run's number of segments comes from (see the module doc).
    n_jobs : int
        Meshes run at once, in worker processes when > 1 (ignored with ``executor``).
    render : bool
        Also write ``contact_sheet.png``.
    ids : iterable of int, optional
        Only these meshes.
    overrides : sequence of str
        ``stage.param=value`` overrides for every run.
    seed : int, optional
        Overrides the config's seed.
    progress : callable, optional
        Called with one line per finished mesh (default: the log, at INFO).
    command : str, optional
        The command line, for ``run.json``.
    mp_context : {"fork", "spawn", "forkserver"}, optional
        Start method of the worker processes (default: fork where available).
    allow_code : bool
        Let the config name stages as ``module:Class`` (``--allow-code``),
        importing their modules; off by default.
    blas_threads : int or None
        BLAS threads while a mesh runs, in this process (restored afterwards)
        or in each worker; the same for every ``n_jobs`` so the numbers do not
        depend on it (see :func:`meshseg.runtime.set_blas_threads`). None: leave the libraries'
        own setting.
    executor : meshseg.batch.engine.Executor, optional
        Run the meshes there instead, e.g. a
        :class:`~meshseg.batch.dask_executor.DaskExecutor` (then the config
        travels as data, :func:`~meshseg.batch.engine.shipped_config`, and no
        worker reads a config file). Closed when the run ends.

    Returns
    -------
    BenchmarkResult

    Raises
    ------
    MeshsegError
        Bad arguments, a data folder that is not Princeton-style, a config
        that does not check, or an output folder that cannot be written.
        Failures of single meshes are reported in the results instead.
    """
    start = time.perf_counter()
    started = datetime.now(UTC).isoformat(timespec="seconds")
    emit = progress or log.info
    mode = parse_k_from(k_from)
    if isinstance(n_jobs, bool) or not isinstance(n_jobs, int) or n_jobs < 1:
        raise MeshsegError(f"--jobs: {n_jobs!r}; give a number of processes of at least 1")
    dataset = scan_dataset(data_dir, ids)
    outdir = check_output_dir(outdir)

    base = [*overrides, *([] if seed is None else [f"seed={int(seed)}"])]
    spec = resolve_config(config, base, allow_code=allow_code)
    if isinstance(mode, int):
        resolve_config(config, [*base, *k_override(mode)], allow_code=allow_code)
    if executor is None:
        executor = (
            InlineExecutor(blas_threads)
            if n_jobs == 1
            else LocalExecutor(min(n_jobs, len(dataset.meshes)), mp_context, blas_threads)
        )
    remote = executor.remote
    jobs = executor.jobs
    forced = pool_overrides(spec, base) if jobs > 1 or remote else []
    run_overrides = (*base, *forced)
    if forced:
        spec = resolve_config(config, list(run_overrides), allow_code=allow_code)
    task_config, task_overrides = config, tuple(run_overrides)
    if remote:  # the workers get the config as data (overrides applied, sub-pipelines inlined)
        data = json.loads(shipped_config(spec))
        task_config = config_from_data(data, None, spec.source, allow_code=allow_code)
        task_overrides = ()
    budget = executor.memory_budget()

    use_meta = mode == "model" and dataset.model_k is not None
    how = describe_k_from(mode, use_meta)
    total = len(dataset.meshes)
    where = (
        f"{jobs} job{'s' if jobs > 1 else ''}"
        if not remote
        else f"{type(executor).__name__} at {getattr(executor, 'address', '?')}"
    )
    emit(
        f"meshseg benchmark: {total} meshes from {dataset.where}; k from {how}; {where}"
        + (f"; {', '.join(forced)} inside workers" if forced else "")
    )
    tasks = [
        MeshTask(
            entry,
            mode,
            dataset.model_k.get(entry.id) if use_meta else None,
            task_config,
            task_overrides,
            render,
            allow_code=allow_code,
            estimate=estimate_peak(spec, face_count_hint(entry.off)),
        )
        for entry in dataset.meshes
    ]

    outcomes: dict[int, MeshOutcome] = {}
    written: list[Path] = []
    seg_dir = outdir / "seg"

    def finished(outcome: MeshOutcome) -> None:
        outcomes[outcome.row["id"]] = outcome
        written.extend(write_seg_files(seg_dir, outcome, mode))
        outcome.labels, outcome.outputs, outcome.reports = {}, {}, {}  # written; keep the row
        emit(progress_line(len(outcomes), total, outcome))

    run_tasks(tasks, executor, finished, budget)

    rows = [outcomes[e.id].row for e in dataset.meshes]
    summary = summarize(rows)
    wall = time.perf_counter() - start
    info: dict[str, Any] = {
        "command": command or _python_command(data_dir, config, outdir, k_from, n_jobs, render),
        "data_dir": dataset.where,
        "ids": [e.id for e in dataset.meshes],
        "k_from": mode,
        "k_from_text": how,
        "model_k_file": str(dataset.model_k_file) if use_meta else None,
        "jobs": jobs,
        "executor": type(executor).__name__,
        "mp_context": (
            executor.context.get_start_method() if isinstance(executor, LocalExecutor) else None
        ),
        "blas_threads": blas_threads,
        "render": render,
        "overrides": list(base),
        "worker_overrides": forced,
        "config_source": _config_label(config, spec),
        "config": spec.data,
        "seed": spec.seed,
        "k_override": "k=<k> per run" if mode != "auto" else None,
        "versions": package_versions(),
        "started": started,
        "wall_seconds": round(wall, 3),
        "meshes": total,
        "ok": summary["overall"]["ok"],
        "partial": summary["overall"]["partial"],
        "failed": summary["overall"]["failed"],
    }
    files: dict[Path, bytes | str] = {
        outdir / "per_mesh.csv": per_mesh_csv(rows),
        outdir / "summary.csv": summary_csv(summary),
        outdir / "summary.md": summary_markdown(summary, {**info, "rows": rows}),
    }
    if render:
        sheet = sheet_png([outcomes[e.id] for e in dataset.meshes])
        if sheet is not None:
            files[outdir / "contact_sheet.png"] = sheet
    info["summary"] = {"overall": summary["overall"], "categories": summary["categories"]}
    files[outdir / "run.json"] = run_json(info)
    written.extend(write_files_atomic(files))
    return BenchmarkResult(rows, summary, outdir, written, wall, info)


def _python_command(data_dir, config, outdir, k_from, n_jobs, render) -> str:
    cfg = config if isinstance(config, str | Path) else type(config).__name__
    return (
        f"run_benchmark({str(data_dir)!r}, {str(cfg)!r}, {str(outdir)!r}, "
        f"k_from={k_from!r}, n_jobs={n_jobs}, render={render})"
    )
