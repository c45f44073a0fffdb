"""The per-mesh work of the benchmark, and running it on a batch executor.

:func:`run_mesh` reads one mesh and its human segmentations, runs the config
once per planned k (:func:`meshseg.evaluation.plan.plan_ks`, each k reaching
the pipeline as the ``k`` override of :func:`meshseg.api.k_override`), scores
the labels against the human segmentations
(:func:`meshseg.evaluation.score.score_mesh`) and, for the contact sheet,
renders them. It never raises: a failure becomes the row's error, and the run
goes on. :func:`run_tasks` runs the meshes on one of the batch engine's
executors (:mod:`meshseg.batch.engine`: in this process, a local process pool,
or a Dask cluster), under the same memory gate as ``meshseg batch``;
:func:`pool_overrides` keeps the stages' own pools at one process inside
workers.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from meshseg.api import k_override, resolve_config
from meshseg.batch.engine import Executor
from meshseg.errors import MeshsegError
from meshseg.evaluation.contact_sheet import SHEET_SIZE, SHEET_VIEWS, render_pair
from meshseg.evaluation.dataset import MeshEntry
from meshseg.evaluation.plan import model_k, plan_ks, segment_count
from meshseg.evaluation.row import FAILED, OK, PARTIAL, empty_row, error_text, ks_text
from meshseg.evaluation.score import score_mesh
from meshseg.io.meshes import load_mesh
from meshseg.io.segfile import read_seg
from meshseg.outputs import hierarchy_levels
from meshseg.pipeline.config import PipelineSpec
from meshseg.pipeline.runner import Pipeline, RunHooks

log = logging.getLogger("meshseg")

#: Stage parameters that size a stage's own process pool; forced to 1 inside workers.
POOL_PARAMS: tuple[str, ...] = ("n_jobs",)


@dataclass(frozen=True)
class MeshTask:
    """Everything a worker needs to benchmark one mesh (picklable)."""

    entry: MeshEntry
    k_from: str | int
    meta_k: int | None
    config: Any
    overrides: tuple[str, ...]
    render: bool = False
    views: tuple[str, ...] = SHEET_VIEWS
    size: int = SHEET_SIZE
    allow_code: bool = False
    estimate: int = 0

    @property
    def key(self) -> str:
        """The task's name on a cluster's dashboard."""
        return f"psb-{self.entry.id}"


@dataclass
class MeshOutcome:
    """What benchmarking one mesh produced.

    Attributes
    ----------
    row : dict
        The mesh's ``per_mesh.csv`` row (see :data:`meshseg.evaluation.row.ROW_FIELDS`).
    labels : dict of (int or None) to (n,) int64
        Our labels of each run, by requested k.
    main_k : int or None
        The run written to ``seg/<id>.seg`` and shown on the contact sheet.
    levels : list of (n,) int64
        Labels of each tree level of the first run, for hierarchical configs.
    cuts : dict of int to (n,) int64
        The first run's merge tree cut at each human segment count
        (:meth:`meshseg.pipeline.runner.Result.at`); empty without a tree.
    images : list of (H, W, 3) uint8, optional
        Ours and the matched human segmentation, for the contact sheet.
    caption : str
    outputs : dict of (int or None) to dict
        What the stages added to each run's output set (tree, levels...), by requested k.
    reports : dict of (int or None) to dict
        Each run's report, by requested k.
    """

    row: dict[str, Any]
    labels: dict[int | None, np.ndarray] = field(default_factory=dict)
    main_k: int | None = None
    images: list[np.ndarray] | None = None
    levels: list[np.ndarray] = field(default_factory=list)
    cuts: dict[int, np.ndarray] = field(default_factory=dict)
    caption: str = ""
    outputs: dict[int | None, dict[str, Any]] = field(default_factory=dict)
    reports: dict[int | None, dict[str, Any]] = field(default_factory=dict)


def run_mesh(task: MeshTask) -> MeshOutcome:
    """Segment and score one mesh; never raises (a failure becomes the row's error).

    Parameters
    ----------
    task : MeshTask

    Returns
    -------
    MeshOutcome
    """
    entry = task.entry
    row = empty_row(entry)
    outcome = MeshOutcome(row)
    try:
        _benchmark_mesh(task, outcome)
    except Exception as exc:  # any failure is reported in the table, the run goes on
        log.debug("mesh %s failed", entry.id, exc_info=True)
        row["status"] = FAILED
        row["error"] = error_text(exc)
    return outcome


def _benchmark_mesh(task: MeshTask, outcome: MeshOutcome) -> None:
    entry, row = task.entry, outcome.row
    tick = time.perf_counter()
    mesh = load_mesh(entry.off)
    n = len(mesh.faces)
    row["faces"] = n
    if not entry.segs:
        raise MeshsegError(
            f"no human segmentations for mesh {entry.id}: "
            f"seg/Benchmark/{entry.id}/{entry.id}_<j>.seg not found"
        )
    gts = [read_seg(p, n, mesh_name=entry.off.name) for p in entry.segs]
    row["load_seconds"] = time.perf_counter() - tick
    counts = [segment_count(g) for g in gts]
    row["human_k"] = task.meta_k if task.meta_k is not None else model_k(counts)
    ks, source = plan_ks(counts, task.k_from, task.meta_k)
    runs = list(dict.fromkeys(sorted(ks, key=lambda k: -1 if k is None else k)))
    row["k"] = ks_text(runs)
    row["k_source"] = source

    seconds = 0.0
    stage_seconds: dict[str, float] = {}
    errors: dict[int | None, str] = {}
    for k in runs:
        try:
            spec = resolve_config(
                task.config, [*task.overrides, *k_override(k)], allow_code=task.allow_code
            )
            result = Pipeline.from_spec(spec).run(
                mesh.copy(), hooks=RunHooks(), source=str(entry.off)
            )
        except Exception as exc:
            log.debug("mesh %s k=%s failed", entry.id, k, exc_info=True)
            errors[k] = error_text(exc)
            continue
        outcome.labels[k] = result.labels
        outcome.outputs[k] = result.outputs  # what the stages added (tree, levels...)
        outcome.reports[k] = {**result.report, "mesh": str(entry.off)}
        if k == runs[0]:
            outcome.levels = hierarchy_levels(result.outputs)
            if result.tree is not None:  # each person's count, cut from one run's tree
                outcome.cuts = {n: result.at(n, quiet=True) for n in sorted(set(counts))}
        seconds += float(result.report["seconds"])
        for record in result.report["stages"]:
            name = str(record["stage"])
            stage_seconds[name] = stage_seconds.get(name, 0.0) + float(record["seconds"])
    if not outcome.labels:
        only = next(iter(errors.values()))
        raise MeshsegError(
            only
            if len(errors) == 1
            else "; ".join(f"k={ks_text([k])}: {msg}" for k, msg in errors.items())
        )
    row["seconds"] = seconds
    row["stage_seconds"] = stage_seconds
    row["segments"] = ks_text(segment_count(outcome.labels[k]) for k in outcome.labels)

    tick = time.perf_counter()
    row.update(
        score_mesh(
            mesh,
            gts,
            [str(p) for p in entry.segs],
            outcome.labels,
            ks,
            outcome.levels,
            {n: outcome.cuts[n] for n in counts if n in outcome.cuts},
        )
    )
    row["score_seconds"] = time.perf_counter() - tick

    if errors:
        row["status"] = PARTIAL
        row["error"] = "; ".join(
            f"k={ks_text([k])} failed ({sum(1 for x in ks if x == k)} human segmentations "
            f"left out): {msg}"
            for k, msg in errors.items()
        )
    else:
        row["status"] = OK
    main_k = model_k(counts) if task.k_from == "segmentation" else ks[0]
    if main_k not in outcome.labels:
        main_k = next(iter(outcome.labels))
    outcome.main_k = main_k
    if task.render:
        try:
            outcome.images, outcome.caption = render_pair(
                mesh,
                outcome.labels[outcome.main_k],
                gts,
                counts,
                [p.stem for p in entry.segs],
                row,
                task.views,
                task.size,
            )
        except Exception as exc:  # a picture is not worth the scores
            log.warning("mesh %s: rendering failed: %s", entry.id, error_text(exc))
            outcome.images = None
            note = f"not on the contact sheet: rendering failed: {error_text(exc)}"
            row["error"] = f"{row['error']}; {note}" if row["error"] else note


def pool_overrides(spec: PipelineSpec, overrides: Sequence[str]) -> list[str]:
    """``stages[i].n_jobs=1`` for every stage with its own process pool.

    Used inside benchmark workers, where the meshes already keep the cores
    busy. A parameter the user set with an override is left alone.
    """
    given = {o.partition("=")[0].strip() for o in overrides}
    extra = []
    for i, stage in enumerate(spec.stages):
        for param in POOL_PARAMS:
            if param in stage.cls.params and not (
                f"{stage.name}.{param}" in given or f"stages[{i}].{param}" in given
            ):
                extra.append(f"stages[{i}].{param}=1")
    return extra


def progress_line(done: int, total: int, outcome: MeshOutcome) -> str:
    """The progress line of a finished mesh: ``[done/total] id category faces  k  1-RI  s``."""
    row = outcome.row
    width = len(str(total))
    faces = row["faces"]
    shown = "?" if faces is None else (f"{faces / 1000:.1f}k" if faces >= 1000 else str(faces))
    head = f"[{done:>{width}}/{total}] {row['id']} {row['category']} {shown} faces"
    if row["status"] == FAILED:
        return f"{head}  FAILED: {row['error']}"
    segs = row["segments"].replace(";", ",")
    line = f"{head}  k={segs}  1-RI {row['RI']:.3f}  {row['seconds']:.1f} s"
    if row["status"] == PARTIAL:
        line += f"  PARTIAL: {row['error']}"
    return line


def run_tasks(
    tasks: Sequence[MeshTask],
    executor: Executor,
    done: Callable[[MeshOutcome], None],
    budget: int | None = None,
) -> None:
    """Run :func:`run_mesh` on every task, calling ``done`` with each outcome as it finishes.

    Parameters
    ----------
    tasks : sequence of MeshTask
    executor : meshseg.batch.engine.Executor
        Where the meshes run (:class:`~meshseg.batch.engine.InlineExecutor`:
        in this process, in order).
    done : callable
        Called in this process; a worker that dies gives a ``failed`` row.
    budget : int, optional
        Bytes the running meshes' planned peaks (:attr:`MeshTask.estimate`)
        may add up to; None: no limit.
    """
    for task, outcome in executor.map_unordered(
        run_mesh, tasks, budget=budget, cost=lambda t: t.estimate
    ):
        if isinstance(outcome, BaseException):  # the worker died (killed, out of memory)
            row = empty_row(task.entry)
            row["error"] = f"worker process failed: {error_text(outcome)}"
            outcome = MeshOutcome(row)
        done(outcome)
