"""Reading mesh files.

Meshes are read with trimesh (OFF, OBJ, PLY, STL, GLB/GLTF) without
reordering faces, so labels line up with the file's faces, then checked and
their duplicate vertices merged so the dual graph sees every shared edge.
Polygon OFF files and multi-object OBJ files, which trimesh reads out of
order or not at all, have readers of their own here.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from meshseg.errors import MeshError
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
    merge_vertices(mesh)
    return mesh


def merge_vertices(mesh: trimesh.Trimesh) -> None:
    """Merge vertices at the same position, in place, exactly as trimesh does.

    Equivalent to ``mesh.merge_vertices(merge_tex=True, merge_norm=True)``:
    positions are compared after rounding to ``trimesh.tol.merge``;
    unreferenced vertices are dropped and the survivors keep the order of
    their first appearance. Faster on large meshes (a hash sort instead of a
    sort of structured rows), and a mesh with nothing to merge is left as it is.
    """
    vertices = np.asarray(mesh.vertices)
    faces = np.asarray(mesh.faces)
    if len(vertices) == 0:
        return
    digits = trimesh.util.decimal_to_digits(trimesh.tol.merge)
    referenced = np.zeros(len(vertices), dtype=bool)
    referenced[faces] = True
    rows = (vertices[referenced] * 10**digits).round().astype(np.int64)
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
    """Read a triangle mesh file, keeping the file's face order.

    Raises
    ------
    MeshError
        Missing or unreadable file, unsupported format, or a bad mesh.
    """
    path = Path(path)
    if not path.is_file():
        raise MeshError(f"mesh file {str(path)!r} not found")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise MeshError(
            f"{path}: unsupported mesh format {path.suffix!r}; "
            f"meshseg reads {', '.join(MESH_SUFFIXES)}"
        )
    try:
        mesh = _read_mesh(path)
    except Exception as exc:  # any reader failure means a bad file
        mesh = _read_off_polygons(path) if path.suffix.lower() == ".off" else None
        if mesh is None:
            raise MeshError(f"cannot read {path} as a mesh: {type(exc).__name__}: {exc}") from None
    if not isinstance(mesh, trimesh.Trimesh):
        raise MeshError(f"{path}: the file holds no triangle mesh")
    return validate_mesh(mesh, str(path))


def _read_off_polygons(path: Path) -> trimesh.Trimesh | None:
    """Read an OFF file whose faces may be polygons, fan-triangulating each, or None.

    trimesh's OFF reader fails on faces of mixed sizes; here a face of ``m``
    vertices becomes ``m - 2`` triangles ``(v0, v_i, v_i+1)`` in file order,
    so the labels refer to those triangles. Returns None when the file is not
    plain ASCII OFF as described, so the caller reports the first error.
    """
    try:
        lines = [
            line.split("#", 1)[0].split()
            for line in path.read_text(encoding="ascii", errors="strict").splitlines()
        ]
    except (OSError, UnicodeDecodeError):
        return None
    rows = [row for row in lines if row]
    if not rows or rows[0][0] != "OFF":
        return None
    head = rows[0][1:] or (rows[1] if len(rows) > 1 else [])
    body = rows[1:] if rows[0][1:] else rows[2:]
    try:
        n_vertices, n_faces = int(head[0]), int(head[1])
        vertices = np.array([[float(x) for x in row[:3]] for row in body[:n_vertices]])
        triangles = []
        for row in body[n_vertices : n_vertices + n_faces]:
            size = int(row[0])
            ids = [int(x) for x in row[1 : 1 + size]]
            if size < 3 or len(ids) != size:
                return None
            triangles.extend((ids[0], ids[i], ids[i + 1]) for i in range(1, size - 1))
    except (ValueError, IndexError):
        return None
    if len(vertices) != n_vertices or not triangles:
        return None
    if min(min(t) for t in triangles) < 0 or max(max(t) for t in triangles) >= n_vertices:
        return None
    return trimesh.Trimesh(vertices, np.asarray(triangles, dtype=np.int64), process=False)


def _read_obj_in_order(path: Path) -> trimesh.Trimesh | None:
    """The vertices and faces of an OBJ file in file order, or None if it is not plain OBJ.

    Every ``f`` line is one face (a polygon is fan-triangulated into
    ``m - 2`` triangles); objects, groups and materials are ignored, so the
    faces, and the labels, keep the order of the file's ``f`` lines.
    Negative (relative) indices and ``v/vt/vn`` corners are understood.
    """
    vertices: list[list[float]] = []
    triangles: list[tuple[int, int, int]] = []
    try:
        with open(path, encoding="utf-8", errors="replace") as handle:
            for line in handle:
                if line.startswith("v "):
                    vertices.append([float(x) for x in line.split()[1:4]])
                elif line.startswith("f "):
                    ids = []
                    for token in line.split()[1:]:
                        index = int(token.split("/", 1)[0])
                        ids.append(index - 1 if index > 0 else len(vertices) + index)
                    triangles.extend((ids[0], ids[i], ids[i + 1]) for i in range(1, len(ids) - 1))
    except (OSError, ValueError, IndexError):
        return None
    if not triangles or any(len(v) != 3 for v in vertices):
        return None
    if min(min(t) for t in triangles) < 0 or max(max(t) for t in triangles) >= len(vertices):
        return None
    return trimesh.Trimesh(
        np.asarray(vertices), np.asarray(triangles, dtype=np.int64), process=False
    )


def _read_mesh(path: Path) -> trimesh.Geometry:
    """``trimesh.load(path, force="mesh", process=False)`` without its copies.

    A file holding one mesh placed with the identity transform gives that
    mesh directly; anything else is concatenated by trimesh as before
    (``Scene.to_mesh`` copies the arrays twice, a second on 0.8 M faces).
    """
    scene = trimesh.load_scene(path, process=False)
    if len(scene.geometry) > 1 and path.suffix.lower() == ".obj":
        # trimesh groups an OBJ's faces by object and material, out of file order
        mesh = _read_obj_in_order(path)
        if mesh is not None:
            return mesh
    if len(scene.geometry) == 1 and len(scene.graph.nodes_geometry) == 1:
        transform, name = scene.graph[scene.graph.nodes_geometry[0]]
        geometry = scene.geometry[name]
        if isinstance(geometry, trimesh.Trimesh) and np.array_equal(transform, np.eye(4)):
            return geometry
    return scene.to_mesh()
