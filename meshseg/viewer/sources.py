"""Pages from what meshseg wrote: a run's JSON report, or a mesh and ``.seg`` files."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import trimesh

from meshseg.errors import MeshsegError
from meshseg.io.atomic import write_text_atomic
from meshseg.io.meshes import MESH_SUFFIXES, load_mesh
from meshseg.io.segfile import read_seg
from meshseg.labels import renumber
from meshseg.viewer.model import FACE_BUDGET, Labelling, PartsTree
from meshseg.viewer.page import Pane, build_page

if TYPE_CHECKING:
    from meshseg.algorithms.parts import MergeTree

#: The smallest face budget ``meshseg view --face-budget`` takes.
MIN_BUDGET = 1000


def _read_json(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise MeshsegError(f"{path} not found") from None
    except (OSError, ValueError) as exc:
        raise MeshsegError(f"{path}: not a JSON report ({exc})") from None
    if not isinstance(data, dict):
        raise MeshsegError(f"{path}: not a meshseg run report")
    return data


def _mesh_of_report(report_path: Path, report: Mapping[str, Any]) -> Path:
    name = report.get("mesh")
    if not isinstance(name, str):
        raise MeshsegError(f"{report_path}: the report names no mesh (no 'mesh' entry)")
    for candidate in (Path(name), report_path.parent / name, report_path.parent / Path(name).name):
        if candidate.is_file():
            return candidate
    raise MeshsegError(f"{report_path}: its mesh {name!r} is not found")


def report_page(
    report_path: str | os.PathLike[str],
    *,
    mesh: trimesh.Trimesh | None = None,
    budget: int = FACE_BUDGET,
    report: Mapping[str, Any] | None = None,
) -> str:
    """The page of a run from its ``<stem>.json``: the labels, the levels and tree if any.

    The files are found beside the report: ``<stem>.seg``, ``<stem>.level<d>.seg``
    and ``<stem>.tree.json`` (with its merge order and ``<stem>.pieces.seg``:
    the parts slider).
    """
    report_path = Path(report_path)
    report = dict(report) if report is not None else _read_json(report_path)
    if "stages" not in report:
        raise MeshsegError(f"{report_path}: not a meshseg run report (no 'stages')")
    stem = report_path.name.removesuffix(".json")
    folder = report_path.parent
    if mesh is None:
        mesh = load_mesh(_mesh_of_report(report_path, report))
    n = len(mesh.faces)
    seg = folder / f"{stem}.seg"
    if not seg.is_file():
        raise MeshsegError(f"{report_path}: its labels {seg.name} are not beside it")
    levels: list[np.ndarray] = []
    while (level := folder / f"{stem}.level{len(levels) + 1}.seg").is_file():
        levels.append(read_seg(level, n))
    tree_path = folder / f"{stem}.tree.json"
    tree_data = _read_json(tree_path) if tree_path.is_file() else {}
    tree = tree_data.get("nodes") if levels else None
    merge_tree, notes = _merge_tree_beside(tree_path, tree_data, n)
    name = Path(str(report.get("mesh", stem))).name
    return run_page(
        mesh,
        read_seg(seg, n),
        levels,
        tree,
        report,
        name=name,
        budget=budget,
        merge_tree=merge_tree,
        notes=notes,
    )


def _merge_tree_beside(
    tree_path: Path, tree_data: Mapping[str, Any], n_faces: int
) -> tuple[MergeTree | None, list[str]]:
    """The merge tree a hierarchical run's ``<stem>.tree.json`` keeps, or None and why not.

    A flat run writes no tree file (its page from ``segment --html`` has the
    tree from the run itself), nor did an older meshseg put the record in one:
    no parts slider then. A record whose pieces file is missing or does not
    fit gives no slider either, and a note on the page saying why.
    """
    from meshseg.outputs import tree_from_record

    record = tree_data.get("merge_tree")
    if not isinstance(record, dict):
        return None, []
    pieces_path = tree_path.parent / str(record.get("pieces", ""))
    try:
        return tree_from_record(record, read_seg(pieces_path, n_faces)), []
    except MeshsegError as exc:
        why = str(exc)
    except (KeyError, TypeError, ValueError) as exc:
        why = f"{type(exc).__name__}: {exc}"
    return None, [f"No parts slider: the merge tree of {tree_path.name} cannot be used ({why})."]


def run_page(
    mesh: trimesh.Trimesh,
    labels: np.ndarray,
    levels: Sequence[np.ndarray],
    tree: Sequence[Mapping[str, Any]] | None,
    report: Mapping[str, Any],
    *,
    name: str,
    budget: int = FACE_BUDGET,
    merge_tree: MergeTree | None = None,
    notes: Sequence[str] = (),
) -> str:
    """The page of one run: its labels, or its levels and tree when hierarchical.

    With the run's ``merge_tree`` (:attr:`meshseg.pipeline.runner.Result.tree`)
    the page has a parts slider, starting at the count of the labels it shows
    first (level 1 of a hierarchical run).
    """
    n = len(mesh.faces)
    labellings = [Labelling("meshseg", np.asarray(labels))]
    labellings += [Labelling(f"level {d}", np.asarray(lv)) for d, lv in enumerate(levels, 1)]
    level_index = list(range(1, len(labellings)))
    k = report.get("k")
    page_notes = [f"{n:,} faces, k={k}" if k is not None else f"{n:,} faces"]
    if tree:
        page_notes.append(f"{len(levels)} levels, {len(tree)} nodes")
    page_notes += notes
    pane = Pane("level 1", 1) if level_index else Pane("meshseg", 0)
    parts = None
    if merge_tree is not None and len(merge_tree.pieces) != n:
        page_notes.append(f"No parts slider: the merge tree has {len(merge_tree.pieces)} faces.")
    elif merge_tree is not None:
        first = np.asarray(labellings[pane.labelling].labels)
        count = int(np.unique(first[first >= 0]).size)
        parts = PartsTree.of(merge_tree, count)
        if parts.start != count or not np.array_equal(parts.labels(count), renumber(first)):
            page_notes.append(
                f"The merge tree's cut at {parts.start} parts is not the run's {count} parts "
                "(a stage after merge changed them): the parts slider shows the tree's cuts."
            )
    return build_page(
        mesh,
        labellings,
        title=f"meshseg: {name}",
        panes=[pane],
        report=report,
        tree=tree if level_index else None,
        levels=level_index or None,
        parts=parts,
        notes=page_notes,
        budget=budget,
    )


def result_files(
    stem: str, mesh: trimesh.Trimesh, result: Any, report: Mapping[str, Any], name: str
) -> dict[str, str]:
    """``<stem>.html`` of a run just made (``meshseg segment --html``), for its output set."""
    from meshseg.outputs import hierarchy_levels

    tree = result.outputs.get("tree")
    nodes = tree.data.get("nodes") if tree is not None and tree.kind == "json" else None
    levels = hierarchy_levels(result.outputs)
    merge_tree = getattr(result, "tree", None)
    page = run_page(mesh, result.labels, levels, nodes, report, name=name, merge_tree=merge_tree)
    return {f"{stem}.html": page}


def seg_page(
    mesh_path: str | os.PathLike[str],
    seg_paths: Sequence[str | os.PathLike[str]],
    *,
    budget: int = FACE_BUDGET,
    names: Sequence[str] | None = None,
    mesh: trimesh.Trimesh | None = None,
    title: str | None = None,
    notes: Sequence[str] = (),
    report: Mapping[str, Any] | None = None,
) -> str:
    """A page of a mesh and one or more ``.seg`` files, side by side with colors matched.

    The first segmentation is the reference: the others are renumbered so the
    segments that overlap it most take its ids (and colors), as on the
    benchmark's contact sheet (:func:`meshseg.render.match_labels`).
    """
    from meshseg.render import match_labels

    if not seg_paths:
        raise MeshsegError("give one or more .seg files with the mesh")
    mesh_path = Path(mesh_path)
    mesh = load_mesh(mesh_path) if mesh is None else mesh
    n = len(mesh.faces)
    names = list(names or [Path(p).stem for p in seg_paths])
    labels = [read_seg(p, n, mesh_name=mesh_path.name) for p in seg_paths]
    matched = [labels[0]] + [match_labels(other, labels[0]) for other in labels[1:]]
    labellings = [
        Labelling(f"{name} (k={np.unique(lab[lab >= 0]).size})", lab)
        for name, lab in zip(names, matched, strict=True)
    ]
    panes = [Pane(item.name, i) for i, item in enumerate(labellings)]
    extra = ["colors matched to the first"] if len(labellings) > 1 else []
    return build_page(
        mesh,
        labellings,
        title=title or f"meshseg: {mesh_path.name}",
        panes=panes,
        notes=[f"{n:,} faces", *extra, *notes],
        budget=budget,
        report=report,
    )


def page_for(inputs: Sequence[str], *, budget: int = FACE_BUDGET) -> str:
    """The page ``meshseg view`` writes: a report, or a mesh and ``.seg`` files."""
    if not inputs:
        raise MeshsegError("give a run's JSON report, or a mesh and one or more .seg files")
    if budget < MIN_BUDGET:
        raise MeshsegError(f"--face-budget {budget}: give {MIN_BUDGET} faces or more")
    first = Path(inputs[0])
    if first.suffix.lower() == ".json":
        if len(inputs) == 1:
            return report_page(first, budget=budget)
        # a run against other segmentations: its labels first, the others matched to them
        report = _read_json(first)
        ours = first.parent / f"{first.name.removesuffix('.json')}.seg"
        names = ["meshseg", *(Path(p).stem for p in inputs[1:])]
        mesh_path = _mesh_of_report(first, report)
        return seg_page(mesh_path, [ours, *inputs[1:]], budget=budget, names=names, report=report)
    if first.suffix.lower() in MESH_SUFFIXES:
        return seg_page(first, inputs[1:], budget=budget)
    raise MeshsegError(
        f"{first}: give a run's <stem>.json, or a mesh ({', '.join(MESH_SUFFIXES)}) and .seg files"
    )


def write_page(path: str | os.PathLike[str], page: str) -> Path:
    """Write a page atomically; returns its path."""
    path = Path(path)
    write_text_atomic(path, page)
    return path
