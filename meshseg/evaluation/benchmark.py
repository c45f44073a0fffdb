"""Run a config over a Princeton-style data set and score it against the human segmentations.

A Princeton-style folder (Chen, Golovinskiy & Funkhouser 2009) holds::

    off/<id>.off                         the meshes
    seg/Benchmark/<id>/<id>_<j>.seg      every human segmentation of mesh <id>
    meta/util__parameters__nSeg-ByModel.txt   (optional) line i = k "from model" of mesh i

:func:`run_benchmark` segments every mesh with one config, scores our labels
against each human segmentation of the mesh (:mod:`meshseg.evaluation.metrics`), and
writes ``per_mesh.csv``, ``summary.csv``, ``summary.md``, ``run.json``,
``seg/<id>.seg`` (and with ``render=True`` ``contact_sheet.png``) into the
output folder. A mesh's score is the mean over its human segmentations; a
data set's score the plain mean over its meshes (``CD`` over the meshes where
it is defined). Next to ours every table shows the human baseline (the mean
over all pairs of a mesh's human segmentations) and the one-segment baseline
(the whole mesh as one segment).

The number of segments comes from ``k_from``:

``"segmentation"``
    one run per distinct human segment count; each human segmentation is
    compared only with the run of its own count.
``"model"``
    the most common count among the mesh's human segmentations (ties: the one
    closest to the median, then the smaller); the data set's
    ``nSeg-ByModel`` table is used instead when the folder has it.
``"auto"``
    no override: the config's own choice.
an integer
    that k for every mesh.

k reaches the pipeline as the ``k`` override (:func:`meshseg.api.k_override`): the
k of the stage that decides the number of segments (``embed``, or ``merge``).
Meshes run one after another or, with ``n_jobs > 1``, in worker processes; a
mesh that fails is reported with its error and the run goes on.
"""

from __future__ import annotations

import collections
import concurrent.futures
import csv
import io
import logging
import math
import multiprocessing
import os
import re
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from meshseg.api import k_override, resolve_config
from meshseg.cli_options import add_override_options
from meshseg.errors import MeshsegError
from meshseg.evaluation.metrics import METRIC_KEYS, MeshScorer, mean_scores
from meshseg.io.atomic import check_output_dir, write_files_atomic
from meshseg.io.meshes import load_mesh
from meshseg.io.segfile import read_seg
from meshseg.outputs import (
    hierarchy_levels,
    json_text,
    package_versions,
    seg_text,
    write_outputs,
)
from meshseg.parallel import set_blas_threads, terminate_pool, worker_setup
from meshseg.pipeline.config import PipelineSpec
from meshseg.pipeline.runner import Pipeline, RunHooks
from meshseg.render import encode_png

log = logging.getLogger("meshseg")

#: Categories of ids 1-400, in blocks of 20 ids each.
CATEGORIES: tuple[str, ...] = (
    "Human",
    "Cup",
    "Glasses",
    "Airplane",
    "Ant",
    "Chair",
    "Octopus",
    "Table",
    "Teddy",
    "Hand",
    "Plier",
    "Fish",
    "Bird",
    "Spring",
    "Armadillo",
    "Bust",
    "Mech",
    "Bearing",
    "Vase",
    "FourLeg",
)
UNKNOWN_CATEGORY = "unknown"

#: The benchmark's table of k "from model", relative to the data folder.
MODEL_K_FILE = "meta/util__parameters__nSeg-ByModel.txt"

#: Metrics shown in the Markdown tables, in order.
TABLE_KEYS: tuple[str, ...] = ("RI", "HD", "GCE", "LCE", "CD")

#: Column titles of metric keys in the tables.
KEY_TITLES: dict[str, str] = {"RI": "1-RI"}

#: The three score sources of a summary, with their row titles.
SOURCES: tuple[tuple[str, str], ...] = (
    ("meshseg", "meshseg"),
    ("human", "human"),
    ("one_segment", "one segment"),
)

K_FROM_MODES = ("segmentation", "model", "auto")

#: Views and pixels per view of the contact sheet.
SHEET_VIEWS: tuple[str, ...] = ("front", "iso")
SHEET_SIZE = 256

#: Stage parameters that size a stage's own process pool; forced to 1 inside workers.
POOL_PARAMS: tuple[str, ...] = ("n_jobs",)

_SEG_NAME = re.compile(r"(\d+)_(\d+)\.seg")

OK, PARTIAL, FAILED = "ok", "partial", "failed"


# --------------------------------------------------------------------------- data set


def category_of(mesh_id: int) -> str:
    """Category of a Princeton benchmark id (1-400 in blocks of 20), else ``"unknown"``."""
    if 1 <= mesh_id <= 20 * len(CATEGORIES):
        return CATEGORIES[(mesh_id - 1) // 20]
    return UNKNOWN_CATEGORY


@dataclass(frozen=True)
class MeshEntry:
    """One mesh of a data set.

    Attributes
    ----------
    id : int
    off : Path
        ``off/<id>.off``.
    segs : tuple of Path
        Its human segmentations ``seg/Benchmark/<id>/<id>_<j>.seg``, by j.
    """

    id: int
    off: Path
    segs: tuple[Path, ...]

    @property
    def category(self) -> str:
        """Category name (see :func:`category_of`)."""
        return category_of(self.id)


@dataclass(frozen=True)
class Dataset:
    """A scanned Princeton-style folder.

    Attributes
    ----------
    root : Path
    meshes : list of MeshEntry
        Sorted by id.
    model_k : dict of int to int, optional
        k "from model" by id, from :data:`MODEL_K_FILE` when the folder has it.
    model_k_file : Path, optional
        That file.
    roots : list of Path
        Every folder of the data set (``root`` first).
    """

    root: Path
    meshes: list[MeshEntry]
    model_k: dict[int, int] | None = None
    model_k_file: Path | None = None
    roots: list[Path] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not self.roots:
            object.__setattr__(self, "roots", [self.root])

    @property
    def where(self) -> str:
        """The folders, comma separated."""
        return ", ".join(str(r) for r in self.roots)


def _not_princeton(root: Path, missing: str) -> MeshsegError:
    return MeshsegError(
        f"{root} is not a Princeton-style data folder: {missing}; expected off/<id>.off and "
        "seg/Benchmark/<id>/<id>_<j>.seg (as in the Princeton Segmentation Benchmark)"
    )


def read_model_k(path: str | Path) -> dict[int, int]:
    """Read a ``nSeg-ByModel`` table: line i (from 1) is the k of mesh i.

    Lines holding 0 (the benchmark's Spring meshes) or nothing are left out.

    Raises
    ------
    MeshsegError
        A line that is not a non-negative integer.
    """
    path = Path(path)
    out: dict[int, int] = {}
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        token = line.strip()
        if not token:
            continue
        if not token.isdigit():
            raise MeshsegError(
                f"{path}:{number}: {token[:40]!r} is not a segment count; line i of this "
                "file holds the number of segments of mesh i"
            )
        if int(token) > 0:
            out[number] = int(token)
    return out


def scan_dataset(
    data_dir: str | Path | Sequence[str | Path], ids: Iterable[int] | None = None
) -> Dataset:
    """Find the meshes and human segmentations of one or more Princeton-style folders.

    Several folders (``psb`` and ``psb-extra``) make one data set; an id may
    appear in only one of them, and the k "from model" tables of the folders
    that have one are merged.

    Parameters
    ----------
    data_dir : path-like, or a sequence of them
    ids : iterable of int, optional
        Only these meshes (each must have ``off/<id>.off`` in some folder).

    Raises
    ------
    MeshsegError
        A folder, ``off/``, its ``<id>.off`` files or ``seg/Benchmark/`` is
        missing, an id is in two folders, or an id of ``ids`` has no mesh file.
    """
    if isinstance(data_dir, str | Path):
        return _scan_folder(data_dir, ids)
    folders = [Path(d) for d in data_dir]
    if not folders:
        raise MeshsegError("benchmark: give at least one data folder")
    if len(folders) == 1:
        return _scan_folder(folders[0], ids)
    wanted = None if ids is None else set(int(i) for i in ids)
    parts = [_scan_folder(folder, None) for folder in folders]
    owner: dict[int, Path] = {}
    meshes: list[MeshEntry] = []
    model: dict[int, int] = {}
    for part in parts:
        for entry in part.meshes:
            if entry.id in owner:
                raise MeshsegError(
                    f"benchmark: mesh id {entry.id} is in both {owner[entry.id]} and "
                    f"{part.root}; give folders with distinct ids"
                )
            owner[entry.id] = part.root
            if wanted is None or entry.id in wanted:
                meshes.append(entry)
        model.update(part.model_k or {})
    if wanted is not None:
        absent = sorted(wanted - set(owner))
        if absent:
            shown = ", ".join(map(str, absent[:10]))
            raise MeshsegError(
                f"--ids: no mesh file off/<id>.off in {', '.join(map(str, folders))} for "
                f"id(s) {shown}"
            )
    files = [p.model_k_file for p in parts if p.model_k_file is not None]
    return Dataset(
        parts[0].root,
        sorted(meshes, key=lambda e: e.id),
        model or None,
        files[0] if files else None,
        roots=[p.root for p in parts],
    )


def _scan_folder(data_dir: str | Path, ids: Iterable[int] | None = None) -> Dataset:
    """:func:`scan_dataset` of a single folder."""
    root = Path(data_dir)
    if not root.is_dir():
        raise MeshsegError(f"benchmark data folder {str(root)!r} not found; give a folder")
    off_dir = root / "off"
    if not off_dir.is_dir():
        raise _not_princeton(root, f"it has no off/ folder ({off_dir} is missing)")
    bench_dir = root / "seg" / "Benchmark"
    if not bench_dir.is_dir():
        raise _not_princeton(root, f"it has no seg/Benchmark/ folder ({bench_dir} is missing)")
    found = {int(p.stem): p for p in off_dir.glob("*.off") if p.stem.isdigit()}
    if not found:
        raise _not_princeton(root, f"{off_dir} holds no <id>.off files")
    if ids is not None:
        wanted = list(dict.fromkeys(int(i) for i in ids))
        absent = [i for i in wanted if i not in found]
        if absent:
            shown = ", ".join(map(str, absent[:10]))
            raise MeshsegError(
                f"--ids: no mesh file off/<id>.off in {root} for id(s) {shown}; "
                f"the folder has {len(found)} meshes ({_id_ranges(sorted(found))})"
            )
        chosen = sorted(wanted)
    else:
        chosen = sorted(found)
    meshes = [MeshEntry(i, found[i], _human_segs(bench_dir / str(i), i)) for i in chosen]
    model_file = root / MODEL_K_FILE
    if model_file.is_file():
        return Dataset(root, meshes, read_model_k(model_file), model_file)
    return Dataset(root, meshes)


def _human_segs(folder: Path, mesh_id: int) -> tuple[Path, ...]:
    if not folder.is_dir():
        return ()
    segs = []
    for path in folder.glob(f"{mesh_id}_*.seg"):
        match = _SEG_NAME.fullmatch(path.name)
        if match and int(match.group(1)) == mesh_id:
            segs.append((int(match.group(2)), path))
    return tuple(p for _, p in sorted(segs))


def _id_ranges(ids: Sequence[int]) -> str:
    """``1-3, 7, 9-10`` for [1, 2, 3, 7, 9, 10] (at most 8 ranges shown)."""
    ranges: list[str] = []
    start = prev = None
    for i in [*ids, None]:
        if start is not None and (i is None or i != prev + 1):
            ranges.append(str(start) if start == prev else f"{start}-{prev}")
            start = None
        if i is not None and start is None:
            start = i
        prev = i
    return ", ".join(ranges[:8]) + (", ..." if len(ranges) > 8 else "")


def parse_ids(text: str) -> list[int]:
    """Parse ``--ids 1,21,40-42`` into ids.

    Raises
    ------
    MeshsegError
        An item that is not a positive integer or a range ``a-b`` with a <= b.
    """
    ids: list[int] = []
    for item in text.split(","):
        item = item.strip()
        if not item:
            continue
        low, sep, high = item.partition("-")
        if low.isdigit() and (not sep or high.isdigit()):
            a, b = int(low), int(high) if sep else int(low)
            if a <= b:
                ids.extend(range(a, b + 1))
                continue
        raise MeshsegError(f"--ids: {item!r} is not a mesh id; give ids and ranges like 1,21,40-42")
    if not ids:
        raise MeshsegError("--ids: no ids given; give ids and ranges like 1,21,40-42")
    return ids


# --------------------------------------------------------------------------- choosing k


def parse_k_from(value: str | int) -> str | int:
    """Check a ``--k-from`` value: ``segmentation``, ``model``, ``auto`` or a positive int.

    Raises
    ------
    MeshsegError
    """
    if isinstance(value, bool):
        raise MeshsegError(f"--k-from: {value!r} is not a mode or a number of segments")
    if isinstance(value, int | np.integer):
        if value < 1:
            raise MeshsegError(f"--k-from: {value} segments; give a number of at least 1")
        return int(value)
    text = str(value).strip().lower()
    if text in K_FROM_MODES:
        return text
    if text.isdigit() and int(text) >= 1:
        return int(text)
    raise MeshsegError(
        f"--k-from: {value!r} is not one of {', '.join(K_FROM_MODES)} or a number of segments"
    )


def segment_count(labels: np.ndarray) -> int:
    """Number of distinct labels of a segmentation (n,)."""
    return len(np.unique(np.asarray(labels)))


def model_k(counts: Sequence[int]) -> int:
    """The most common segment count; ties: closest to the median count, then the smaller.

    Parameters
    ----------
    counts : sequence of int
        Segment count of each human segmentation of one mesh.

    Raises
    ------
    MeshsegError
        When ``counts`` is empty.
    """
    if len(counts) == 0:
        raise MeshsegError("no human segmentations to take k from")
    tally = collections.Counter(int(c) for c in counts)
    top = max(tally.values())
    modes = [c for c, n in tally.items() if n == top]
    median = float(np.median(np.asarray(counts, dtype=np.float64)))
    return min(modes, key=lambda c: (abs(c - median), c))


def plan_ks(
    counts: Sequence[int], k_from: str | int, meta_k: int | None = None
) -> tuple[list[int | None], str]:
    """The k each human segmentation is compared with, and where it came from.

    Parameters
    ----------
    counts : sequence of int
        Segment count of each human segmentation of the mesh.
    k_from : str or int
        See :func:`parse_k_from`.
    meta_k : int, optional
        The data set's k "from model" for this mesh (used by ``"model"``).

    Returns
    -------
    ks : list of (int or None)
        One per human segmentation: the k of the run it is scored against
        (``None``: the config's own choice). The distinct values are the runs.
    source : str
        ``"segmentation"``, ``"meta"`` (the data set's table), ``"model"``
        (computed from ``counts``), ``"auto"`` or ``"fixed"``.
    """
    n = len(counts)
    if k_from == "segmentation":
        return [int(c) for c in counts], "segmentation"
    if k_from == "model":
        if meta_k is not None:
            return [int(meta_k)] * n, "meta"
        return [model_k(counts)] * n, "model"
    if k_from == "auto":
        return [None] * n, "auto"
    return [int(k_from)] * n, "fixed"


# --------------------------------------------------------------------------- one mesh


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


@dataclass
class MeshOutcome:
    """What benchmarking one mesh produced.

    Attributes
    ----------
    row : dict
        The mesh's ``per_mesh.csv`` row (see :data:`ROW_FIELDS`).
    labels : dict of (int or None) to (n,) int64
        Our labels of each run, by requested k.
    main_k : int or None
        The run written to ``seg/<id>.seg`` and shown on the contact sheet.
    levels : list of (n,) int64
        Labels of each tree level of the first run, for hierarchical configs.
    images : list of (H, W, 3) uint8, optional
        Ours and the matched human segmentation, for the contact sheet.
    caption : str
    """

    row: dict[str, Any]
    labels: dict[int | None, np.ndarray] = field(default_factory=dict)
    main_k: int | None = None
    images: list[np.ndarray] | None = None
    levels: list[np.ndarray] = field(default_factory=list)
    caption: str = ""
    outputs: dict[int | None, dict[str, Any]] = field(default_factory=dict)
    reports: dict[int | None, dict[str, Any]] = field(default_factory=dict)


#: Fixed leading columns of ``per_mesh.csv``; per-stage seconds follow the scores.
ROW_FIELDS: tuple[str, ...] = (
    "id",
    "category",
    "faces",
    "n_human",
    "k",
    "k_source",
    "segments",
    "human_k",
    "status",
    "error",
    *METRIC_KEYS,
    *(f"human_{k}" for k in METRIC_KEYS),
    *(f"one_segment_{k}" for k in METRIC_KEYS),
    "seconds",
    "load_seconds",
    "score_seconds",
)


def _nan_scores() -> dict[str, float]:
    return {k: float("nan") for k in METRIC_KEYS}


def _error_text(exc: BaseException) -> str:
    text = str(exc) if isinstance(exc, MeshsegError) else f"{type(exc).__name__}: {exc}"
    return " ".join(text.split()) or type(exc).__name__


def _ks_text(values: Iterable[int | None]) -> str:
    return ";".join("auto" if v is None else str(v) for v in values)


def empty_row(entry: MeshEntry) -> dict[str, Any]:
    """A ``failed`` row of ``entry`` with every score undefined, to be filled in."""
    nan = float("nan")
    return {
        "id": entry.id,
        "category": entry.category,
        "faces": None,
        "n_human": len(entry.segs),
        "k": "",
        "k_source": "",
        "segments": "",
        "human_k": None,
        "status": FAILED,
        "error": "",
        **_nan_scores(),
        **{f"human_{k}": nan for k in METRIC_KEYS},
        **{f"one_segment_{k}": nan for k in METRIC_KEYS},
        "seconds": nan,
        "load_seconds": nan,
        "score_seconds": nan,
        "stage_seconds": {},
    }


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
        row["error"] = _error_text(exc)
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
    row["k"] = _ks_text(runs)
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
            errors[k] = _error_text(exc)
            continue
        outcome.labels[k] = result.labels
        outcome.outputs[k] = result.outputs  # what the stages added (tree, levels...)
        outcome.reports[k] = {**result.report, "mesh": str(entry.off)}
        if k == runs[0]:
            outcome.levels = hierarchy_levels(result.outputs)
        seconds += float(result.report["seconds"])
        for record in result.report["stages"]:
            name = str(record["stage"])
            stage_seconds[name] = stage_seconds.get(name, 0.0) + float(record["seconds"])
    if not outcome.labels:
        only = next(iter(errors.values()))
        raise MeshsegError(
            only
            if len(errors) == 1
            else "; ".join(f"k={_ks_text([k])}: {msg}" for k, msg in errors.items())
        )
    row["seconds"] = seconds
    row["stage_seconds"] = stage_seconds
    row["segments"] = _ks_text(segment_count(outcome.labels[k]) for k in outcome.labels)

    tick = time.perf_counter()
    scorer = MeshScorer(mesh)
    prepared = [scorer.prepare(g, str(p)) for g, p in zip(gts, entry.segs, strict=True)]
    ours = {k: scorer.prepare(labels, "our labels") for k, labels in outcome.labels.items()}
    pairs = [(ours[k], g) for k, g in zip(ks, prepared, strict=True) if k in ours]
    row.update(mean_scores([scorer.score(a, b) for a, b in pairs]))
    if len(prepared) >= 2:
        human = scorer.human_consistency(prepared)
        row.update({f"human_{k}": v for k, v in human.items()})
    one = scorer.score_many(np.zeros(n, dtype=np.int64), prepared)
    row.update({f"one_segment_{k}": v for k, v in one.items()})
    row["levels"] = [
        {
            "segments": segment_count(level),
            **scorer.score_many(scorer.prepare(level, f"level {depth}"), prepared),
        }
        for depth, level in enumerate(outcome.levels, start=1)
    ]
    row["score_seconds"] = time.perf_counter() - tick

    if errors:
        row["status"] = PARTIAL
        row["error"] = "; ".join(
            f"k={_ks_text([k])} failed ({sum(1 for x in ks if x == k)} human segmentations "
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
            _render_row(task, outcome, mesh, gts, counts)
        except Exception as exc:  # a picture is not worth the scores
            log.warning("mesh %s: rendering failed: %s", entry.id, _error_text(exc))
            outcome.images = None
            note = f"not on the contact sheet: rendering failed: {_error_text(exc)}"
            row["error"] = f"{row['error']}; {note}" if row["error"] else note


def _render_row(task: MeshTask, outcome: MeshOutcome, mesh, gts, counts) -> None:
    from meshseg.render import match_labels, render_mesh_labels

    ours = outcome.labels[outcome.main_k]
    k = segment_count(ours)
    j = next((i for i, c in enumerate(counts) if c == k), 0)
    human = match_labels(gts[j], ours)
    outcome.images = [
        render_mesh_labels(mesh, ours, views=task.views, size=task.size),
        render_mesh_labels(mesh, human, views=task.views, size=task.size),
    ]
    row = outcome.row
    outcome.caption = (
        f"{row['id']} {row['category']}: meshseg k={k}, 1-RI {row['RI']:.3f} "
        f"| human {task.entry.segs[j].stem} ({counts[j]} segments)"
    )


# --------------------------------------------------------------------------- summary


def _nanmean(values: Iterable[float]) -> float:
    arr = np.array([v for v in values if v is not None], dtype=np.float64)
    arr = arr[~np.isnan(arr)]
    return float(arr.mean()) if len(arr) else float("nan")


def _group(name: str, rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    scored = [r for r in rows if r["status"] in (OK, PARTIAL)]
    group: dict[str, Any] = {
        "group": name,
        "meshes": len(rows),
        "ok": sum(1 for r in rows if r["status"] == OK),
        "partial": sum(1 for r in rows if r["status"] == PARTIAL),
        "failed": sum(1 for r in rows if r["status"] == FAILED),
        "scored": len(scored),
        "faces": _nanmean(float(r["faces"]) for r in scored),
        "segments": _nanmean(_first_count(r["segments"]) for r in scored),
        "human_segments": _nanmean(
            float("nan") if r.get("human_k") is None else float(r["human_k"]) for r in scored
        ),
    }
    for source, _ in SOURCES:
        prefix = "" if source == "meshseg" else f"{source}_"
        group[source] = {k: _nanmean(r[f"{prefix}{k}"] for r in scored) for k in METRIC_KEYS}
    depth = max((len(r.get("levels") or []) for r in scored), default=0)
    group["levels"] = [
        {
            key: _nanmean(r["levels"][d][key] for r in scored if len(r.get("levels") or []) > d)
            for key in ("segments", *METRIC_KEYS)
        }
        for d in range(depth)
    ]
    group["seconds_per_mesh"] = _nanmean(r["seconds"] for r in scored)
    group["load_seconds_per_mesh"] = _nanmean(r["load_seconds"] for r in scored)
    group["score_seconds_per_mesh"] = _nanmean(r["score_seconds"] for r in scored)
    group["seconds_total"] = float(sum(r["seconds"] for r in scored))
    stages: dict[str, list[float]] = {}
    for r in scored:
        for stage, sec in r.get("stage_seconds", {}).items():
            stages.setdefault(stage, []).append(sec)
    group["stage_seconds_per_mesh"] = {s: float(np.mean(v)) for s, v in stages.items()}
    return group


def _first_count(text: Any) -> float:
    """Our segment count of a row (its first run), NaN when there is none."""
    head = str(text or "").split(";")[0]
    return float(head) if head.isdigit() else float("nan")


def fold_of(mesh_id: int, ids: Sequence[int]) -> str:
    """``"A"`` for the lower half of ``ids`` (the ids of one category), ``"B"`` for the rest.

    With 8 meshes per category, fold A holds each category's 4 lowest ids: the
    two folds of the cross-validation that chose meshseg's parameters.
    """
    ordered = sorted(ids)
    return "A" if ordered.index(mesh_id) < len(ordered) // 2 else "B"


def summarize(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Per-category and overall means of per-mesh rows.

    Every mean is over the meshes that were scored (status ``ok`` or
    ``partial``): our scores and both baselines over the same meshes. NaN
    values (an undefined ``CD``, a human baseline of a mesh with a single
    human segmentation) are left out of a mean.

    Parameters
    ----------
    rows : sequence of dict
        Rows as in ``per_mesh.csv`` (keys :data:`ROW_FIELDS`, optionally
        ``stage_seconds``: stage name to seconds).

    Returns
    -------
    dict
        ``{"categories": {name: group}, "folds": {"A": group, "B": group},
        "overall": group}``, categories in benchmark order; the folds (see
        :func:`fold_of`) only when every category has two meshes or more. A
        group has ``meshes``, ``ok``, ``partial``, ``segments`` (our mean
        count), ``human_segments`` (mean of the humans' most common count),
        ``failed``, ``scored``, ``faces`` (mean), ``meshseg``, ``human`` and
        ``one_segment`` (metric key to mean), ``seconds_per_mesh``,
        ``seconds_total`` and ``stage_seconds_per_mesh``.
    """
    order = {name: i for i, name in enumerate((*CATEGORIES, UNKNOWN_CATEGORY))}
    by_category: dict[str, list[Mapping[str, Any]]] = {}
    for r in rows:
        by_category.setdefault(r["category"], []).append(r)
    names = sorted(by_category, key=lambda c: (order.get(c, len(order)), c))
    folds: dict[str, list[Mapping[str, Any]]] = {}
    if by_category and all(len(group) >= 2 for group in by_category.values()):
        for group in by_category.values():
            ids = [int(r["id"]) for r in group]
            for r in group:
                folds.setdefault(fold_of(int(r["id"]), ids), []).append(r)
    return {
        "categories": {c: _group(c, by_category[c]) for c in names},
        "folds": {f: _group(f"fold {f}", folds[f]) for f in sorted(folds)},
        "overall": _group("all", rows),
    }


def _fmt(value: float, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    return f"{value:.{digits}f}"


def _md(rows: Sequence[Sequence[str]], align_right_from: int = 1) -> str:
    header, *body = rows
    marks = ["---" if i < align_right_from else "---:" for i in range(len(header))]
    lines = [header, marks, *body]
    return "".join("| " + " | ".join(cells) + " |\n" for cells in lines)


def markdown_table(summary: Mapping[str, Any], keys: Sequence[str] = TABLE_KEYS) -> str:
    """The overall table, ready to paste into a README.

    ``| | 1-RI | HD | GCE | LCE | CD | seconds/mesh |`` with rows ``meshseg``,
    ``human`` and ``one segment``; lower is better for every metric.
    """
    overall = summary["overall"]
    header = ["", *(KEY_TITLES.get(k, k) for k in keys), "seconds/mesh"]
    rows = [header]
    for source, title in SOURCES:
        seconds = _fmt(overall["seconds_per_mesh"], 2) if source == "meshseg" else ""
        rows.append([title, *(_fmt(overall[source][k]) for k in keys), seconds])
    return _md(rows)


def category_table(
    summary: Mapping[str, Any], source: str = "meshseg", keys: Sequence[str] = TABLE_KEYS
) -> str:
    """Per-category Markdown table of one source (``meshseg``, ``human``, ``one_segment``)."""
    mine = source == "meshseg"
    header = ["category", "meshes", *(KEY_TITLES.get(k, k) for k in keys)]
    if mine:
        header += ["segments", "human segments", "seconds/mesh"]
    rows = [header]
    groups = [*summary["categories"].values(), summary["overall"]]
    for g in groups:
        meshes = str(g["scored"]) if g["scored"] == g["meshes"] else f"{g['scored']}/{g['meshes']}"
        cells = [g["group"], meshes, *(_fmt(g[source][k]) for k in keys)]
        if mine:
            cells += [
                _fmt(g.get("segments"), 1),
                _fmt(g.get("human_segments"), 1),
                _fmt(g["seconds_per_mesh"], 2),
            ]
        rows.append(cells)
    return _md(rows, align_right_from=1)


def fold_table(summary: Mapping[str, Any], keys: Sequence[str] = TABLE_KEYS) -> str:
    """Markdown table of the two cross-validation folds and the whole set (ours)."""
    header = ["", "meshes", "segments", "human segments", *(KEY_TITLES.get(k, k) for k in keys)]
    rows = [header]
    for g in [*summary["folds"].values(), summary["overall"]]:
        rows.append(
            [
                g["group"],
                str(g["scored"]),
                _fmt(g["segments"], 1),
                _fmt(g["human_segments"], 1),
                *(_fmt(g["meshseg"][k]) for k in keys),
            ]
        )
    return _md(rows)


def timing_table(summary: Mapping[str, Any]) -> str:
    """Mean seconds per mesh of every stage (overall), as a Markdown table."""
    stages = summary["overall"]["stage_seconds_per_mesh"]
    total = sum(stages.values()) or float("nan")
    rows = [["stage", "seconds/mesh", "share"]]
    for name, sec in stages.items():
        rows.append([name, _fmt(sec, 3), f"{100 * sec / total:.0f} %"])
    return _md(rows)


def levels_table(summary: Mapping[str, Any], keys: Sequence[str] = TABLE_KEYS) -> str:
    """Markdown table of a hierarchical run: each tree level scored like the leaves."""
    header = ["level", "segments", *("1-RI" if k == "RI" else k for k in keys)]
    body = [
        [f"level {d}", _fmt(level["segments"], 1), *(_fmt(level[k]) for k in keys)]
        for d, level in enumerate(summary["overall"]["levels"], start=1)
    ]
    return _md([header, *body])


def summary_markdown(summary: Mapping[str, Any], info: Mapping[str, Any]) -> str:
    """The whole ``summary.md``: overall table, per-category tables, timings, failures."""
    overall = summary["overall"]
    lines = [
        "# meshseg benchmark",
        "",
        f"- data: `{info.get('data_dir', '')}`, {overall['meshes']} meshes "
        f"({overall['ok']} ok, {overall['partial']} partial, {overall['failed']} failed), "
        f"mean {_fmt(overall['faces'], 0)} faces",
        f"- config: `{info.get('config_source', '')}`"
        + (f", overrides `{' '.join(info['overrides'])}`" if info.get("overrides") else ""),
        f"- k from: {info.get('k_from_text', info.get('k_from', ''))}",
        f"- jobs: {info.get('jobs', 1)}; wall time {_fmt(info.get('wall_seconds'), 1)} s",
        "",
        "Errors against the human segmentations, lower is better. A mesh's score is the",
        "mean over its human segmentations, the data set's the plain mean over the meshes",
        "that were scored (CD over the values that are defined). *human*: mean over all",
        "pairs of a mesh's human segmentations; *one segment*: the whole mesh as one segment.",
        "seconds/mesh: segmentation time (all runs of the mesh), without reading and scoring.",
        "",
        "## Overall",
        "",
        markdown_table(summary).rstrip("\n"),
        "",
    ]
    if summary.get("folds"):
        lines += [
            "## Folds",
            "",
            "Fold A holds the lower half of each category's ids, fold B the rest; "
            "*human segments*: the mean of the humans' most common segment count.",
            "",
            fold_table(summary).rstrip("\n"),
            "",
        ]
    if overall.get("levels"):
        lines += ["## Hierarchy levels", "", levels_table(summary).rstrip("\n"), ""]
    for source, title in SOURCES:
        table = category_table(summary, source).rstrip("\n")
        lines += [f"## Per category: {title}", "", table, ""]
    lines += [
        "## Timings",
        "",
        f"- segmentation {_fmt(overall['seconds_per_mesh'], 2)} s/mesh "
        f"({_fmt(overall['seconds_total'], 1)} s in all), reading "
        f"{_fmt(overall['load_seconds_per_mesh'], 2)} s/mesh, scoring "
        f"{_fmt(overall['score_seconds_per_mesh'], 2)} s/mesh",
        f"- wall time {_fmt(info.get('wall_seconds'), 1)} s for {overall['meshes']} meshes "
        f"with {info.get('jobs', 1)} job(s)",
        "",
    ]
    if overall["stage_seconds_per_mesh"]:
        lines += [timing_table(summary).rstrip("\n"), ""]
    rows = info.get("rows", [])
    bad = [r for r in rows if r["status"] != OK]
    if bad:
        lines += ["## Failures", "", "| id | category | status | error |", "|---|---|---|---|"]
        for r in bad:
            error = str(r["error"]).replace("|", "\\|")
            lines.append(f"| {r['id']} | {r['category']} | {r['status']} | {error} |")
        lines.append("")
    return "\n".join(lines)


def _csv_value(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float | np.floating):
        return "" if math.isnan(value) else repr(float(value))
    return str(value)


def _csv_text(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    for row in rows:
        writer.writerow([_csv_value(v) for v in row])
    return buffer.getvalue()


def stage_columns(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """Names of the per-stage seconds columns (``seconds_<stage>``) of ``per_mesh.csv``."""
    names: dict[str, None] = {}
    for r in rows:
        for stage in r.get("stage_seconds", {}):
            names.setdefault(stage)
    return [f"seconds_{s}" for s in names]


def per_mesh_csv(rows: Sequence[Mapping[str, Any]]) -> str:
    """``per_mesh.csv``: :data:`ROW_FIELDS` then one ``seconds_<stage>`` column per stage.

    Undefined values (NaN) are empty cells; floats are written in full precision.
    """
    extra = stage_columns(rows)
    header = [*ROW_FIELDS, *extra]
    body = []
    for r in rows:
        stages = r.get("stage_seconds", {})
        body.append(
            [r[k] for k in ROW_FIELDS]
            + [stages.get(c.removeprefix("seconds_"), float("nan")) for c in extra]
        )
    return _csv_text(header, body)


def summary_csv(summary: Mapping[str, Any]) -> str:
    """``summary.csv``: one line per group (categories, then ``all``) and source."""
    header = ["group", "source", "meshes", "scored", *METRIC_KEYS, "seconds_per_mesh"]
    body = []
    for g in [*summary["categories"].values(), summary["overall"]]:
        for source, _ in SOURCES:
            seconds = g["seconds_per_mesh"] if source == "meshseg" else float("nan")
            body.append(
                [g["group"], source, g["meshes"], g["scored"]]
                + [g[source][k] for k in METRIC_KEYS]
                + [seconds]
            )
    return _csv_text(header, body)


# --------------------------------------------------------------------------- the run


@dataclass
class BenchmarkResult:
    """What :func:`run_benchmark` returns.

    Attributes
    ----------
    rows : list of dict
        One row per mesh, by id (keys :data:`ROW_FIELDS` and ``stage_seconds``).
    summary : dict
        See :func:`summarize`.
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


def _config_label(config: Any, spec: PipelineSpec) -> str:
    if isinstance(config, str | Path):
        return str(config) if str(config) == spec.source else f"{config} ({spec.source})"
    return spec.source


def _progress_line(done: int, total: int, outcome: MeshOutcome) -> str:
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


def _worker_init(threads: int | None, parent: int | None = None) -> None:
    if parent is not None:
        worker_setup(parent)  # dies with the parent; Ctrl-C is the parent's to handle
    if threads is not None:
        changed = set_blas_threads(threads)
        log.debug("benchmark worker: BLAS threads %d in %s", threads, list(changed))


def _context(name: str | None):
    if name is None:
        name = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
    return multiprocessing.get_context(name)


def _run_tasks(
    tasks: Sequence[MeshTask],
    n_jobs: int,
    mp_context: str | None,
    blas_threads: int | None,
    done: Callable[[MeshOutcome], None],
) -> None:
    if n_jobs <= 1 or len(tasks) <= 1:
        previous = {} if blas_threads is None else set_blas_threads(blas_threads)
        try:
            for task in tasks:
                done(run_mesh(task))
        finally:
            set_blas_threads(previous)
        return
    pool = concurrent.futures.ProcessPoolExecutor(
        max_workers=min(n_jobs, len(tasks)),
        mp_context=_context(mp_context),
        initializer=_worker_init,
        initargs=(blas_threads, os.getpid()),
    )
    try:
        futures = {pool.submit(run_mesh, task): task for task in tasks}
        for future in concurrent.futures.as_completed(futures):
            try:
                outcome = future.result()
            except Exception as exc:  # a worker process died (killed, out of memory)
                row = empty_row(futures[future].entry)
                row["error"] = f"worker process failed: {_error_text(exc)}"
                outcome = MeshOutcome(row)
            done(outcome)
    except BaseException:  # interrupted: stop the workers, the meshes still running too
        terminate_pool(pool)
        raise
    pool.shutdown()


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
        Meshes run at once, in worker processes when > 1.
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
        depend on it (see :func:`set_blas_threads`). None: leave the libraries'
        own setting.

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
    forced = pool_overrides(spec, base) if n_jobs > 1 else []
    run_overrides = (*base, *forced)
    if forced:
        spec = resolve_config(config, list(run_overrides), allow_code=allow_code)

    use_meta = mode == "model" and dataset.model_k is not None
    if mode == "model":
        how = (
            f"model: the data set's {MODEL_K_FILE}"
            if use_meta
            else "model: most common human segment count (ties: closest to the median, then "
            "smaller)"
        )
    elif mode == "segmentation":
        how = "segmentation: one run per distinct human segment count"
    elif mode == "auto":
        how = "auto: the config's own choice"
    else:
        how = f"fixed: k = {mode}"
    total = len(dataset.meshes)
    emit(
        f"meshseg benchmark: {total} meshes from {dataset.where}; k from {how}; "
        f"{n_jobs} job{'s' if n_jobs > 1 else ''}"
        + (f"; {', '.join(forced)} inside workers" if forced else "")
    )
    tasks = [
        MeshTask(
            entry,
            mode,
            dataset.model_k.get(entry.id) if use_meta else None,
            config,
            tuple(run_overrides),
            render,
            allow_code=allow_code,
        )
        for entry in dataset.meshes
    ]

    outcomes: dict[int, MeshOutcome] = {}
    written: list[Path] = []
    seg_dir = outdir / "seg"

    def finished(outcome: MeshOutcome) -> None:
        outcomes[outcome.row["id"]] = outcome
        written.extend(_write_seg_files(seg_dir, outcome, mode))
        outcome.labels, outcome.outputs, outcome.reports = {}, {}, {}  # written; keep the row
        emit(_progress_line(len(outcomes), total, outcome))

    _run_tasks(tasks, n_jobs, mp_context, blas_threads, finished)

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
        "jobs": n_jobs,
        "mp_context": _context(mp_context).get_start_method() if n_jobs > 1 else None,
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
        sheet = _contact_sheet([outcomes[e.id] for e in dataset.meshes])
        if sheet is not None:
            files[outdir / "contact_sheet.png"] = encode_png(sheet)
    info["summary"] = {"overall": summary["overall"], "categories": summary["categories"]}
    files[outdir / "run.json"] = json_text(_json_safe(info))
    written.extend(write_files_atomic(files))
    return BenchmarkResult(rows, summary, outdir, written, wall, info)


@dataclass
class _RunFiles:
    """What :func:`meshseg.outputs.write_outputs` reads of a run, sent back by a worker."""

    labels: np.ndarray
    outputs: dict[str, Any]
    report: dict[str, Any]


def _write_seg_files(seg_dir: Path, outcome: MeshOutcome, mode: str | int) -> list[Path]:
    """One mesh's set in ``seg/``: ``<id>.seg`` (the main run), the stages' outputs
    (``<id>.level1.seg``, ``<id>.tree.json``...), ``<id>_k<k>.seg`` per run in
    segmentation mode, and the report ``<id>.json`` naming them all."""
    if not outcome.labels:
        return []
    mesh_id, k = outcome.row["id"], outcome.main_k
    main = _RunFiles(outcome.labels[k], outcome.outputs.get(k, {}), outcome.reports.get(k, {}))
    extra = {}
    if mode == "segmentation":
        extra = {f"{mesh_id}_k{kk}.seg": seg_text(labels) for kk, labels in outcome.labels.items()}
    return write_outputs(seg_dir, str(mesh_id), None, main, ply=False, extra=extra)


def _contact_sheet(outcomes: Sequence[MeshOutcome]) -> np.ndarray | None:
    from meshseg.render import contact_sheet

    shown = [o for o in outcomes if o.images]
    if not shown:
        return None
    return contact_sheet([o.images for o in shown], [o.caption for o in shown])


def _python_command(data_dir, config, outdir, k_from, n_jobs, render) -> str:
    cfg = config if isinstance(config, str | Path) else type(config).__name__
    return (
        f"run_benchmark({str(data_dir)!r}, {str(cfg)!r}, {str(outdir)!r}, "
        f"k_from={k_from!r}, n_jobs={n_jobs}, render={render})"
    )


def _json_safe(value: Any) -> Any:
    """NaN to None (JSON has no NaN), recursively."""
    if isinstance(value, float | np.floating):
        return None if math.isnan(value) else float(value)
    if isinstance(value, Mapping):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    return value


# --------------------------------------------------------------------------- command line


def add_benchmark_parser(sub: Any) -> None:
    """Add the ``benchmark`` subcommand to the ``meshseg`` argument parser's subparsers."""
    parser = sub.add_parser(
        "benchmark",
        help="segment and score a Princeton-style data set",
        description="Segment every mesh of a Princeton-style folder (off/<id>.off, "
        "seg/Benchmark/<id>/<id>_<j>.seg) with a config and score it against the human "
        "segmentations; writes per_mesh.csv, summary.md, summary.csv, run.json and seg/.",
    )
    parser.add_argument(
        "data_dir",
        metavar="DATA_DIR",
        nargs="+",
        help="Princeton-style data folder; several make one data set (e.g. psb psb-extra)",
    )
    parser.add_argument(
        "-c", "--config", default="default", help="YAML config file or shipped config name"
    )
    parser.add_argument("-o", "--outdir", required=True, help="output folder")
    parser.add_argument(
        "--k-from",
        default="model",
        metavar="segmentation|model|auto|N",
        help="number of segments: one run per human segment count (segmentation), the most "
        "common human count (model, default), the config's choice (auto), or N",
    )
    parser.add_argument("--jobs", type=int, default=1, help="meshes segmented at once")
    parser.add_argument(
        "--render", action="store_true", help="also write contact_sheet.png (ours | human)"
    )
    parser.add_argument("--ids", default=None, help="only these mesh ids, e.g. 1,21,40-42")
    add_override_options(parser, " for every run")
    parser.set_defaults(func=cmd_benchmark)


def _command_line(args: Any) -> str:
    import shlex

    parts = ["meshseg", "benchmark", *map(str, args.data_dir), "-c", str(args.config)]
    parts += ["-o", str(args.outdir), "--k-from", str(args.k_from), "--jobs", str(args.jobs)]
    if args.render:
        parts.append("--render")
    if args.ids:
        parts += ["--ids", args.ids]
    for item in args.overrides:
        parts += ["--set", item]
    if args.seed is not None:
        parts += ["--seed", str(args.seed)]
    if getattr(args, "allow_code", False):
        parts.append("--allow-code")
    return shlex.join(parts)


def cmd_benchmark(args: Any) -> int:
    """Run ``meshseg benchmark``; progress on stderr, exit 0 when any mesh was scored."""

    def show(line: str) -> None:
        sys.stderr.write(line + "\n")
        sys.stderr.flush()

    result = run_benchmark(
        args.data_dir[0] if len(args.data_dir) == 1 else args.data_dir,
        args.config,
        args.outdir,
        k_from=args.k_from,
        n_jobs=args.jobs,
        render=args.render,
        ids=parse_ids(args.ids) if args.ids else None,
        overrides=args.overrides,
        seed=args.seed,
        progress=show,
        command=_command_line(args),
        allow_code=args.allow_code,
    )
    overall = result.summary["overall"]
    show(
        f"meshseg benchmark: {result.succeeded}/{len(result.rows)} meshes scored in "
        f"{result.wall_seconds:.1f} s; 1-RI {_fmt(overall['meshseg']['RI'])} "
        f"(human {_fmt(overall['human']['RI'])}, one segment "
        f"{_fmt(overall['one_segment']['RI'])}); wrote {result.outdir}/summary.md"
    )
    if not result.succeeded:
        show("meshseg benchmark: every mesh failed; see per_mesh.csv for the errors")
    return result.exit_code
