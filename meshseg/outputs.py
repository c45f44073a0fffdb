"""A run's output files: labels as ``.seg`` text, a colored PLY, the JSON report.

Pure functions from arrays to bytes or text, and :func:`write_outputs`, the
one place a run's files are put together: the labels, the report and what
the stages added (:attr:`meshseg.pipeline.runner.Result.outputs`), written
as one set by :func:`meshseg.io.atomic.write_output_set`.
"""

from __future__ import annotations

import importlib.metadata as metadata
import json
import platform
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from meshseg.algorithms.parts import MergeTree
from meshseg.io.atomic import write_output_set
from meshseg.io.segfile import seg_text
from meshseg.mesh.polygons import file_face_labels
from meshseg.pipeline.state import LabelledMesh, OutputFile


def package_versions() -> dict[str, str]:
    """Versions of meshseg and the libraries a run depends on."""
    versions = {"python": platform.python_version()}
    for name in ("meshseg", "numpy", "scipy", "trimesh", "fast-simplification", "pymeshlab"):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def colored_ply(mesh: trimesh.Trimesh, labels: np.ndarray) -> bytes:
    """Binary PLY of ``mesh`` with one distinct color per segment.

    Float32 vertex positions (float64 for coordinates float32 cannot hold)
    and one RGBA color per face, the layout trimesh's PLY exporter writes for
    a mesh with face colors, packed with numpy directly.
    """
    from meshseg.render import segment_colors

    vertices = np.asarray(mesh.vertices)
    faces = np.asarray(mesh.faces)
    rgb = segment_colors(labels)
    # float32 unless that would overflow or flush the coordinates (a mesh in extreme units)
    magnitude = np.abs(vertices[vertices != 0])
    wide = len(magnitude) > 0 and (magnitude.max() > 1e38 or magnitude.min() < 1e-30)
    kind, coordinate = ("double", "<f8") if wide else ("float", "<f4")
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment meshseg segmentation\n"
        f"element vertex {len(vertices)}\n"
        f"property {kind} x\nproperty {kind} y\nproperty {kind} z\n"
        f"element face {len(faces)}\n"
        "property list uchar int vertex_indices\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\nproperty uchar alpha\n"
        "end_header\n"
    )
    packed = np.zeros(
        len(faces), dtype=[("count", "<u1"), ("index", "<i4", (3,)), ("rgba", "<u1", (4,))]
    )
    packed["count"] = 3
    packed["index"] = faces
    packed["rgba"][:, :3] = rgb
    packed["rgba"][:, 3] = 255
    return b"".join(
        [header.encode(), np.asarray(vertices, dtype=coordinate).tobytes(), packed.tobytes()]
    )


def _json_default(value: Any) -> Any:
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"cannot write {type(value).__name__} to JSON")


def json_text(data: Mapping[str, Any]) -> str:
    """Indented JSON with numpy values converted."""
    return json.dumps(data, indent=2, default=_json_default) + "\n"


def hierarchy_levels(outputs: Mapping[str, Any]) -> list[np.ndarray]:
    """The labels of each tree level a hierarchical run output (``level1``, ``level2``...).

    Parameters
    ----------
    outputs : dict of str to OutputFile
        :attr:`meshseg.pipeline.runner.Result.outputs`.

    Returns
    -------
    list of (n,) int64
        Level 1 first; empty for a flat run.
    """
    levels = []
    while (found := outputs.get(f"level{len(levels) + 1}")) is not None and found.per_face:
        levels.append(np.asarray(found.data))
    return levels


#: The output a hierarchical run's tree is written from (``<stem>.tree.json``).
TREE_OUTPUT = "tree"
#: ``<stem>.pieces.seg``: the merge tree's starting piece of every face of the file.
PIECES_SUFFIX = "pieces.seg"


def merge_tree_record(tree: MergeTree, pieces_file: str) -> dict[str, Any]:
    """The merge order as ``<stem>.tree.json`` keeps it, under ``merge_tree``.

    Parameters
    ----------
    tree : MergeTree
        A run's tree (:attr:`meshseg.pipeline.runner.Result.tree`).
    pieces_file : str
        Name of the ``.seg`` file beside it holding every face's starting piece.

    Returns
    -------
    dict
        ``pieces`` (that file's name), ``n_pieces``, ``min_count``, ``merges``
        (``[kept, absorbed]`` piece ids, in order) and ``salience`` (each
        merge's boundary salience; None for the forced merge of a piece under
        the area floor).
    """
    return {
        "pieces": pieces_file,
        "n_pieces": tree.n_pieces,
        "min_count": tree.min_count,
        "merges": np.asarray(tree.merges, dtype=np.int64).tolist(),
        "salience": [None if not np.isfinite(v) else round(float(v), 4) for v in tree.scores],
    }


def tree_from_record(record: Mapping[str, Any], pieces: np.ndarray) -> MergeTree:
    """The :class:`MergeTree` of a ``merge_tree`` record and its pieces (one per face).

    Raises
    ------
    ValueError
        When the record and the pieces do not fit each other.
    """
    merges = np.asarray(record["merges"], dtype=np.int64).reshape(-1, 2)
    scores = np.array(
        [-np.inf if v is None else float(v) for v in record["salience"]], dtype=np.float64
    )
    n = int(record["n_pieces"])
    if len(scores) != len(merges):
        raise ValueError(f"{len(merges)} merges but {len(scores)} saliences")
    if len(pieces) and (pieces.min() < 0 or pieces.max() >= n):
        raise ValueError(f"the pieces file has a piece outside 0..{n - 1}")
    if len(merges) and (merges.min() < 0 or merges.max() >= n):
        raise ValueError(f"a merge names a piece outside 0..{n - 1}")
    return MergeTree(np.asarray(pieces, dtype=np.int64), merges, scores)


def format_tree(nodes: list[dict[str, Any]]) -> str:
    """The segment tree as indented text, one node per line.

    Parameters
    ----------
    nodes : list of dict
        Nodes as stored in ``<stem>.tree.json`` (``id``, ``parent``, ``depth``,
        ``faces``, ``area``, ``k``, ``stop``, ``seconds``, ``children``).
    """
    by_id = {n["id"]: n for n in nodes}
    total_area = by_id[0]["area"] if 0 in by_id and by_id[0]["area"] > 0 else 1.0
    lines: list[str] = []

    def visit(node_id: int, indent: int) -> None:
        node = by_id[node_id]
        share = 100.0 * node["area"] / total_area
        name = "mesh" if node["parent"] is None else f"segment {node['id']}"
        parts = [f"{node['faces']} faces", f"{share:.1f}% area"]
        if node["children"]:
            parts.append(f"k={len(node['children'])}")
        if node.get("contrast") is not None:
            parts.append(f"contrast {node['contrast']:.2f}")
        if node.get("stop"):
            parts.append(f"stop: {node['stop']}")
        if node.get("seconds"):
            parts.append(f"{node['seconds']:.2f} s")
        lines.append("  " * indent + f"{name}: " + ", ".join(parts))
        for child in node["children"]:
            visit(child, indent + 1)

    if 0 in by_id:
        visit(0, 0)
    return "\n".join(lines)


def label_files(
    stem: str, mesh: trimesh.Trimesh | None, labels: np.ndarray, *, ply: bool, render: bool
) -> dict[str, bytes | str]:
    """``<stem>.seg``, and ``<stem>.ply`` / ``<stem>.png`` when asked, of one labelling.

    ``labels`` has one label per triangle of ``mesh``; the ``.seg`` has one
    per face of the file (:func:`meshseg.mesh.polygons.file_face_labels`).
    """
    seg = seg_text(file_face_labels(mesh, labels))
    files: dict[str, bytes | str] = {f"{stem}.seg": seg}
    if ply:
        files[f"{stem}.ply"] = colored_ply(mesh, labels)
    if render:
        from meshseg.render import encode_png, render_mesh_labels

        files[f"{stem}.png"] = encode_png(render_mesh_labels(mesh, labels))
    return files


def mesh_files(stem: str, made: LabelledMesh) -> dict[str, bytes]:
    """``<stem>.ply`` (colored per face) and / or ``<stem>.glb`` of a ``mesh`` output."""
    mesh = trimesh.Trimesh(made.vertices, made.faces, process=False)
    labels = np.asarray(made.labels, dtype=np.int64)
    files: dict[str, bytes] = {}
    if "ply" in made.formats:
        files[f"{stem}.ply"] = colored_ply(mesh, labels)
    if "glb" in made.formats:
        from meshseg.export import ExportSource, export_files

        name = Path(stem).name
        made_files, _ = export_files(ExportSource(name, mesh, labels), ["glb"])
        files[f"{stem}.glb"] = made_files[f"{name}.glb"]
    return files


def output_files(
    stem: str,
    mesh: trimesh.Trimesh | None,
    result: Any,
    *,
    render: bool = False,
    ply: bool = True,
) -> dict[str, bytes | str]:
    """Every file of a run but the JSON report, by file name.

    The run's labels (``<stem>.seg``, ``.ply``, ``.png``), then what its
    stages added (:attr:`~meshseg.pipeline.runner.Result.outputs`): per-face
    labels as ``<stem>.<name>.seg`` / ``.ply`` / ``.png`` like the run's own,
    JSON as ``<stem>.<name>.json``, text and bytes as ``<stem>.<name>``.

    Parameters
    ----------
    stem : str
    mesh : trimesh.Trimesh or None
        The input mesh (needed for ``ply`` and ``render`` only).
    result : Result
        A run's result (its ``labels`` and ``outputs``).
    render, ply : bool
        Also write pictures / colored PLYs of every labelling.
    """
    if (ply or render) and mesh is None:
        raise ValueError("output_files needs the mesh for PLY files and pictures")
    files = label_files(stem, mesh, result.labels, ply=ply, render=render)
    tree = getattr(result, "tree", None)
    for name, output in result.outputs.items():
        if not isinstance(output, OutputFile):
            raise TypeError(f"output {name!r} is a {type(output).__name__}, not an OutputFile")
        if output.kind == "labels":
            files.update(label_files(f"{stem}.{name}", mesh, output.data, ply=ply, render=render))
        elif output.kind == "json" and name == TREE_OUTPUT and tree is not None:
            # a hierarchical run's tree file also holds the merge order (meshseg tree --k)
            pieces_name = f"{stem}.{PIECES_SUFFIX}"
            files[pieces_name] = seg_text(file_face_labels(mesh, tree.pieces))
            data = {**output.data, "merge_tree": merge_tree_record(tree, pieces_name)}
            files[f"{stem}.{name}.json"] = json_text(data)
        elif output.kind == "json":
            files[f"{stem}.{name}.json"] = json_text(output.data)
        elif output.kind == "mesh":
            files.update(mesh_files(f"{stem}.{name}", output.data))
        else:
            files[f"{stem}.{name}"] = output.data
    return files


def write_outputs(
    folder: str | Path,
    stem: str,
    mesh: trimesh.Trimesh | None,
    result: Any,
    *,
    render: bool = False,
    ply: bool = True,
    report: Mapping[str, Any] | None = None,
    extra: Mapping[str, bytes | str] | None = None,
    started: float | None = None,
) -> list[Path]:
    """Write a run's files as one set: complete, replacing the previous set, or not at all.

    The files of :func:`output_files`, the ``extra`` ones, and ``<stem>.json``:
    the report (default ``result.report``) with the set's manifest under
    ``"outputs"`` (every file's name, size and SHA-256), renamed into place
    last by :func:`meshseg.io.atomic.write_output_set`. Used by
    ``meshseg segment``, the benchmark (``seg/<id>.*``, without PLYs) and
    ``bench/bench_large.py``.

    Parameters
    ----------
    folder : path-like
    stem : str
        Start of every file name.
    mesh : trimesh.Trimesh or None
        The input mesh (needed for ``ply`` and ``render`` only).
    result : Result
    render, ply : bool
        Pictures (``.png``) and colored meshes (``.ply``) of every labelling.
    report : dict, optional
        What ``<stem>.json`` holds besides the manifest (default ``result.report``).
    extra : dict of str to bytes or str, optional
        More files of the set, by name in ``folder``.
    started : float, optional
        ``time.perf_counter()`` when the run began; with it the report gets
        ``write_seconds`` (building the files) and ``total_seconds``.

    Returns
    -------
    list of Path
        The files written, ``<stem>.json`` last.
    """
    tick = time.perf_counter()
    files = output_files(stem, mesh, result, render=render, ply=ply)
    files.update(extra or {})
    body = dict(result.report if report is None else report)
    if started is not None:
        body["write_seconds"] = round(time.perf_counter() - tick, 4)
        body["total_seconds"] = round(time.perf_counter() - started, 4)
    return write_output_set(
        folder, files, f"{stem}.json", lambda outputs: json_text({**body, "outputs": outputs})
    )
