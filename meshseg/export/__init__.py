"""Export a run's parts where people work with them: a GLB, and one mesh file per part.

``meshseg segment MESH --export glb`` adds ``<stem>.glb`` to the run's output
set, ``--export parts`` the folder ``<stem>.parts/`` with one file per part
(``--parts-format ply|obj|stl|glb``); ``meshseg export RUN.json`` makes the
same files from a finished run (:mod:`meshseg.export.command`).

:func:`export_files` is the one place the files are made: pure, from the
run's labels, levels and part saliences (an :class:`ExportSource`) to bytes
by file name, and the record the run's report keeps of them.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import trimesh

from meshseg.errors import MeshsegError
from meshseg.export.glb import glb_bytes
from meshseg.export.model import (
    part_pieces,
    part_saliences,
    part_tree,
    split_parts,
)
from meshseg.export.parts import PARTS_FORMATS, part_bytes, part_file_name
from meshseg.mesh.polygons import file_faces

#: What ``--export`` takes.
EXPORT_KINDS = ("glb", "parts")

__all__ = [
    "EXPORT_KINDS",
    "PARTS_FORMATS",
    "ExportSource",
    "check_parts_format",
    "export_files",
    "parse_exports",
    "salience_record",
    "source_from_result",
]


def parse_exports(values: Iterable[str] | None) -> tuple[str, ...]:
    """The kinds of ``--export`` options (repeatable, or comma-separated), in a fixed order.

    Raises
    ------
    MeshsegError
        A kind that is not one of :data:`EXPORT_KINDS`.
    """
    asked: set[str] = set()
    for value in values or ():
        for kind in value.split(","):
            kind = kind.strip().lower()
            if kind not in EXPORT_KINDS:
                raise MeshsegError(
                    f"--export {value}: {kind or 'nothing'} is not an export; give glb, parts "
                    "or glb,parts"
                )
            asked.add(kind)
    return tuple(kind for kind in EXPORT_KINDS if kind in asked)


def check_parts_format(fmt: str | None) -> str:
    """``--parts-format``, lower-cased; one of :data:`PARTS_FORMATS` (default ``ply``)."""
    value = (fmt or PARTS_FORMATS[0]).strip().lower().lstrip(".")
    if value not in PARTS_FORMATS:
        raise MeshsegError(
            f"--parts-format {fmt}: not a format of the parts; give one of "
            f"{', '.join(PARTS_FORMATS)}"
        )
    return value


@dataclass(frozen=True)
class ExportSource:
    """A run as the exports need it.

    Attributes
    ----------
    stem : str
        Start of the file names (the input's stem).
    mesh : trimesh.Trimesh
        The input mesh, as :func:`meshseg.io.meshes.load_mesh` reads it.
    labels : (n,) int64
        The run's labels, one per triangle (``<stem>.seg`` expanded to the
        triangles of a polygon file).
    levels : tuple of (n,) int64
        A hierarchical run's levels (``<stem>.level1.seg`` ...), per triangle.
    salience : list of float or None, optional
        The top parts' saliences (:func:`meshseg.export.model.part_saliences`):
        of ``labels``, or of ``levels[0]`` in a hierarchical run.
    """

    stem: str
    mesh: trimesh.Trimesh
    labels: np.ndarray
    levels: tuple[np.ndarray, ...] = ()
    salience: list[float | None] | None = field(default=None)


def source_from_result(stem: str, mesh: trimesh.Trimesh, result: Any) -> ExportSource:
    """The :class:`ExportSource` of a run's :class:`~meshseg.pipeline.runner.Result`."""
    from meshseg.outputs import hierarchy_levels

    levels = tuple(hierarchy_levels(result.outputs))
    top = levels[0] if levels else result.labels
    return ExportSource(
        stem,
        mesh,
        np.asarray(result.labels, dtype=np.int64),
        levels,
        part_saliences(top, getattr(result, "tree", None)),
    )


def salience_record(source: ExportSource) -> dict[str, Any]:
    """``part_salience`` of the run's report: which labels the values are of, and the values.

    ``{"labels": "<stem>.seg", "values": [...]}`` (``<stem>.level1.seg`` in a
    hierarchical run); ``meshseg export`` reads the values back, so that an
    export from the run equals the one made at segment time.
    """
    name = f"{source.stem}.level1.seg" if source.levels else f"{source.stem}.seg"
    values = source.salience
    if values is None:
        top = source.levels[0] if source.levels else source.labels
        values = [None] * (int(np.max(top)) + 1 if len(top) else 0)
    return {"labels": name, "values": list(values)}


def _generator() -> str:
    from meshseg import __version__

    return f"meshseg {__version__}"


def export_files(
    source: ExportSource, kinds: Iterable[str], parts_format: str = "ply"
) -> tuple[dict[str, bytes], dict[str, Any]]:
    """The files of the exports ``kinds``, by name in the run's folder, and their record.

    Parameters
    ----------
    source : ExportSource
    kinds : iterable of str
        Of :data:`EXPORT_KINDS`.
    parts_format : str
        Of :data:`PARTS_FORMATS`.

    Returns
    -------
    files : dict of str to bytes
        ``<stem>.glb`` and / or ``<stem>.parts/part_N.<format>``.
    record : dict
        What the run's report keeps under ``export``: ``glb`` (its file name)
        and ``parts`` (``folder``, ``format``, and per part its ``file``,
        ``faces``, ``vertices`` and ``pieces``: how many connected pieces,
        over shared edges, the part is in; a part in several stays one file).
    """
    kinds = tuple(kinds)
    mesh = source.mesh
    labels = np.asarray(source.labels, dtype=np.int64)
    if len(labels) != len(mesh.faces):
        raise ValueError(f"{len(labels)} labels for a mesh of {len(mesh.faces)} triangles")
    from meshseg.render import segment_colors

    k = int(labels.max()) + 1
    geometry = dict(enumerate(split_parts(mesh.faces, labels)))
    colors = dict(enumerate(segment_colors(np.arange(k))))
    roots = part_tree(mesh, labels, source.levels, source.salience)
    leaves = {leaf.label: leaf for root in roots for leaf in root.leaves()}
    files: dict[str, bytes] = {}
    record: dict[str, Any] = {}
    if "glb" in kinds:
        name = f"{source.stem}.glb"
        files[name] = glb_bytes(
            mesh.vertices,
            roots,
            geometry,
            colors,
            scene_name=source.stem,
            root_extras=_root_extras(mesh, labels, source.levels),
            generator=_generator(),
        )
        record["glb"] = {"file": name}
    if "parts" in kinds:
        fmt = check_parts_format(parts_format)
        folder = f"{source.stem}.parts"
        pieces = part_pieces(mesh.faces, labels)
        entries = []
        for label in range(k):
            name = f"{folder}/{part_file_name(label, k, fmt)}"
            part = geometry[label]
            files[name] = part_bytes(mesh.vertices, part, leaves[label], colors[label], fmt)
            entries.append(
                {
                    "part": label,
                    "file": name,
                    "faces": len(part.faces),
                    "vertices": len(part.vertices),
                    "pieces": int(pieces[label]),
                }
            )
        record["parts"] = {"folder": folder, "format": fmt, "files": entries}
    return files, record


def _root_extras(
    mesh: trimesh.Trimesh, labels: np.ndarray, levels: tuple[np.ndarray, ...]
) -> dict[str, Any]:
    extras: dict[str, Any] = {"parts": int(labels.max()) + 1, "faces": len(labels)}
    polygon = file_faces(mesh)
    if polygon is not None:
        extras["file_faces"] = int(polygon[-1]) + 1
    if levels:
        extras["levels"] = len(levels)
    return extras


def merge_records(old: Mapping[str, Any] | None, new: Mapping[str, Any]) -> dict[str, Any]:
    """A report's ``export`` record after exporting ``new``'s kinds again (others kept)."""
    return {**(old or {}), **new}
