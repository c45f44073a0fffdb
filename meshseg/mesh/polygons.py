"""Labels of a polygon file's faces: one per face of the file, covering its triangles.

A reader fan-triangulates every polygon and records the file face of each
triangle (:func:`file_faces`). The stages label
triangles; afterwards each polygon's triangles all take one label, the one
covering most of the polygon's area (:func:`unify_polygons`), and the
``.seg`` has one line per face of the file (:func:`file_face_labels`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import trimesh

from meshseg.mesh.geometry import cross_rows, row_norms

#: ``mesh.metadata`` key of the (n_triangles,) int64 file face of every triangle.
FILE_FACES_KEY = "meshseg_file_faces"


def file_faces(mesh: trimesh.Trimesh) -> np.ndarray | None:
    """The file face of every triangle, shape (n_triangles,) int64, or None.

    None when every face of the file is one triangle, or the mesh was not
    read from a file (:mod:`meshseg.io.readers` records it).
    """
    found = getattr(mesh, "metadata", {}).get(FILE_FACES_KEY)
    if found is None:
        return None
    found = np.asarray(found, dtype=np.int64)
    return found if len(found) == len(mesh.faces) else None


def unify_polygons(labels: np.ndarray, face: np.ndarray, area: np.ndarray) -> np.ndarray:
    """Give every triangle of a polygon the label that covers most of the polygon.

    Parameters
    ----------
    labels : (t,) int
        One label per triangle, non-negative.
    face : (t,) int
        The polygon (file face) of every triangle.
    area : (t,) float
        Area of every triangle.

    Returns
    -------
    (t,) int64
        Equal within each polygon; ties go to the smallest label.
    """
    labels = np.asarray(labels, dtype=np.int64)
    face = np.asarray(face, dtype=np.int64)
    if len(labels) == 0:
        return labels
    span = int(labels.max()) + 1
    pairs, inverse = np.unique(face * span + labels, return_inverse=True)
    covered = np.bincount(inverse.ravel(), weights=np.asarray(area, dtype=np.float64))
    pair_face, pair_label = pairs // span, pairs % span
    order = np.lexsort((pair_label, -covered, pair_face))
    first = np.ones(len(order), dtype=bool)
    first[1:] = pair_face[order][1:] != pair_face[order][:-1]
    winner = np.zeros(int(face.max()) + 1, dtype=np.int64)
    winner[pair_face[order][first]] = pair_label[order][first]
    return winner[face]


def polygon_unifier(mesh: trimesh.Trimesh, shift: int = 0) -> Callable[[np.ndarray], np.ndarray]:
    """:func:`unify_polygons` for a mesh read from a file, its areas computed once.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The mesh as read; without polygons the function returns its labels as they are.
    shift : int
        Scales the mesh by ``2 ** shift`` for the areas
        (:attr:`meshseg.mesh.check.CheckedMesh.shift`), so they neither overflow
        nor vanish at extreme units.

    Returns
    -------
    callable
        ``unify(labels)``: (t,) labels per triangle to (t,) int64, equal within each polygon.
    """
    face = file_faces(mesh)
    if face is None:
        return lambda labels: np.asarray(labels, dtype=np.int64)
    corners = np.ldexp(np.asarray(mesh.vertices, dtype=np.float64), shift)[mesh.faces]
    area = row_norms(cross_rows(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]))
    return lambda labels: unify_polygons(labels, face, area)


def file_face_labels(mesh: trimesh.Trimesh | None, labels: np.ndarray) -> np.ndarray:
    """One label per face of the file: that of its first triangle.

    Parameters
    ----------
    mesh : trimesh.Trimesh or None
        The mesh as read; None or a mesh without polygons returns ``labels``.
    labels : (t,) int
        One label per triangle, equal within each polygon.

    Returns
    -------
    (n_file_faces,) int64
    """
    face = None if mesh is None else file_faces(mesh)
    labels = np.asarray(labels, dtype=np.int64)
    if face is None or len(labels) != len(face):
        return labels
    first = np.ones(len(face), dtype=bool)
    first[1:] = face[1:] != face[:-1]
    return labels[first]
