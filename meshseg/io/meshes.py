"""Reading mesh files.

Meshes are read by readers that keep the file's face order
(:mod:`meshseg.io.readers`, :mod:`meshseg.io.stl`), so labels line up with the
file's faces, then checked and their duplicate vertices merged so the dual
graph sees every shared edge.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from meshseg.errors import MeshError
from meshseg.io import readers
from meshseg.mesh.check import unit_shift
from meshseg.mesh.geometry import group_rows

MESH_SUFFIXES = (".off", ".obj", ".ply", ".stl", ".glb", ".gltf")


def validate_mesh(mesh: trimesh.Trimesh, source: str = "<mesh>") -> trimesh.Trimesh:
    """Check a mesh's arrays and merge duplicate vertices (faces keep their order).

    Parameters
    ----------
    mesh : trimesh.Trimesh
    source : str
        Name used in error messages (usually the file).

    Raises
    ------
    MeshError
        No faces, non-triangular faces, non-finite vertices or face indices
        out of range, naming the first offending face or vertex.
    """
    faces = np.asarray(mesh.faces)
    vertices = np.asarray(mesh.vertices)
    if len(faces) == 0:
        raise MeshError(f"{source}: the mesh has no faces; give a triangle mesh")
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise MeshError(
            f"{source}: vertices must have 3 coordinates each, got an array of shape "
            f"{vertices.shape}; repair the file"
        )
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise MeshError(f"{source}: faces must be triangles, got shape {faces.shape}")
    out_of_range = np.flatnonzero((faces < 0).any(axis=1) | (faces >= len(vertices)).any(axis=1))
    if len(out_of_range):
        f = int(out_of_range[0])
        raise MeshError(
            f"{source}: face {f} refers to vertex {faces[f].tolist()} but the mesh has "
            f"{len(vertices)} vertices ({len(out_of_range)} such faces); repair the mesh"
        )
    bad_vertex = ~np.isfinite(vertices).all(axis=1)
    if bad_vertex.any():
        # a vertex no face uses is dropped by the merge below; one a face uses cannot be placed
        bad_face = np.flatnonzero(bad_vertex[faces].any(axis=1))
        if len(bad_face):
            f = int(bad_face[0])
            v = int(faces[f][bad_vertex[faces[f]]][0])
            raise MeshError(
                f"{source}: face {f} uses vertex {v}, which has a non-finite coordinate "
                f"({vertices[v].tolist()}; {len(bad_face)} such faces); remove or repair "
                "those vertices in a mesh editor"
            )
        mesh.update_vertices(mask=~bad_vertex, inverse=np.cumsum(~bad_vertex) - 1)
    merge_vertices(mesh, source)
    return mesh


def merge_vertices(mesh: trimesh.Trimesh, source: str = "<mesh>") -> None:
    """Merge vertices at the same position, in place, relative to the mesh's size.

    Like ``mesh.merge_vertices(merge_tex=True, merge_norm=True)`` on the mesh
    moved to its bounding box's centre and scaled by a power of two to a
    diagonal in [1, 2) (:func:`meshseg.mesh.check.unit_shift`): positions are
    compared after rounding to ``trimesh.tol.merge`` of that size, so the weld
    does not depend on the mesh's unit. Unreferenced vertices are dropped and
    the survivors keep the order of their first appearance. Faster on large
    meshes (a hash sort instead of a sort of structured rows), and a mesh with
    nothing to merge is left as it is.
    """
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces)
    if len(vertices) == 0:
        return
    digits = trimesh.util.decimal_to_digits(trimesh.tol.merge)
    referenced = np.zeros(len(vertices), dtype=bool)
    referenced[faces] = True
    used = vertices[referenced]
    low, high = used.min(axis=0), used.max(axis=0)
    shift = unit_shift(used, source)
    rows = (np.ldexp(used - (low / 2 + high / 2), shift) * 10**digits).round().astype(np.int64)
    first, group = group_rows(rows)
    if len(first) == len(vertices):
        return  # every vertex used and distinct: merging changes nothing
    inverse = np.zeros(len(vertices), dtype=np.int64)
    inverse[referenced] = group
    mesh.update_vertices(mask=np.flatnonzero(referenced)[first], inverse=inverse)


def as_mesh(mesh_or_path: Any, source: str | None = None) -> trimesh.Trimesh:
    """Accept a path, a :class:`trimesh.Trimesh` or a ``(vertices, faces)`` pair."""
    if isinstance(mesh_or_path, str | os.PathLike):
        return load_mesh(mesh_or_path)
    if isinstance(mesh_or_path, trimesh.Trimesh):
        return validate_mesh(mesh_or_path.copy(), source or "<mesh>")
    if isinstance(mesh_or_path, tuple) and len(mesh_or_path) == 2:
        vertices, faces = mesh_or_path
        mesh = trimesh.Trimesh(np.asarray(vertices), np.asarray(faces), process=False)
        return validate_mesh(mesh, source or "<arrays>")
    raise MeshError(
        f"cannot use {type(mesh_or_path).__name__} as a mesh; give a file path, a "
        "trimesh.Trimesh or a (vertices, faces) pair"
    )


def load_mesh(path: str | os.PathLike[str]) -> trimesh.Trimesh:
    """Read a mesh file, keeping the file's face order.

    Face *i* of the file is face *i* of the mesh; a polygon becomes a fan of
    triangles in its place, and the mesh records which file face each
    triangle came from (:func:`meshseg.io.readers.file_faces`).

    Raises
    ------
    MeshError
        Missing or unreadable file, unsupported format, or a bad mesh.
    """
    path = Path(path)
    if path.is_dir():
        raise MeshError(f"{str(path)!r} is a directory, not a mesh file; give a mesh file in it")
    if not path.exists():
        raise MeshError(f"mesh file {str(path)!r} not found")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise MeshError(
            f"{path}: unsupported mesh format {path.suffix!r}; "
            f"meshseg reads {', '.join(MESH_SUFFIXES)}"
        )
    if path.is_file() and path.stat().st_size == 0:
        raise MeshError(f"{path}: the file is empty; give a mesh file")
    try:
        mesh = _read_mesh(path)
    except MeshError:
        raise
    except Exception as exc:  # any other reader failure means a bad file
        raise MeshError(f"cannot read {path} as a mesh: {type(exc).__name__}: {exc}") from None
    return validate_mesh(mesh, str(path))


#: The reader of each suffix; every one keeps the file's face order.
_READERS = {
    ".off": readers.read_off,
    ".obj": readers.read_obj,
    ".ply": readers.read_ply,
    ".glb": readers.read_gltf,
    ".gltf": readers.read_gltf,
    ".stl": lambda path: _stl().read_stl(path),
}


def _stl():
    from meshseg.io import stl

    return stl


def _read_mesh(path: Path) -> trimesh.Trimesh:
    """The file's mesh by the reader of its suffix."""
    try:
        return _READERS[path.suffix.lower()](path)
    except OSError as exc:
        raise MeshError(f"cannot read {path}: {exc.strerror or exc}") from None
