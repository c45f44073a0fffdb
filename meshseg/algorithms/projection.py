"""Label projection: carry per-face labels from the working mesh back to the full mesh.

Segmentation runs on a simplified working mesh; every face of the full mesh
then takes the label of the working face whose centroid is nearest to its own
(a KD-tree query, O(n log n)). It differs from the exact closest-triangle label
(the working face closest to the full face's centroid) only along part
boundaries. ``candidates=4`` takes the exactly closest of the 4
nearest-centroid faces instead: closer to exact, and slower.
"""

from __future__ import annotations

import logging
import time

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from meshseg.errors import StageError
from meshseg.mesh.geometry import face_centroids

logger = logging.getLogger(__name__)


def same_mesh(a: trimesh.Trimesh, b: trimesh.Trimesh) -> bool:
    """True when ``a`` and ``b`` are the same object or have identical faces and vertices."""
    if a is b:
        return True
    return (
        a.faces.shape == b.faces.shape
        and a.vertices.shape == b.vertices.shape
        and np.array_equal(a.faces, b.faces)
        and np.array_equal(a.vertices, b.vertices)
    )


def nearest_face_labels(
    working_mesh: trimesh.Trimesh,
    working_labels: np.ndarray,
    full_mesh: trimesh.Trimesh,
    candidates: int = 1,
    chunk: int = 100_000,
    full_centroids: np.ndarray | None = None,
    nearest: np.ndarray | None = None,
) -> np.ndarray:
    """Label every face of ``full_mesh`` with the label of the nearest working face.

    Nearness is between face centroids (KD-tree, all cores); with
    ``candidates > 1`` the working face chosen is, among that many nearest
    by centroid, the one whose triangle is closest to the full face's centroid
    (:func:`nearest_working_faces`).

    Parameters
    ----------
    working_mesh : trimesh.Trimesh
        The mesh that was segmented, with ``m`` faces.
    working_labels : (m,) int
        Label of each working face.
    full_mesh : trimesh.Trimesh
        The mesh to label, with ``n`` faces; usually the input that
        ``working_mesh`` was simplified from.
    candidates : int
        1 for the plain nearest centroid; more for the exact closest
        triangle among that many nearest centroids.
    chunk : int
        Full faces handled per batch when ``candidates > 1`` (bounds memory).
    full_centroids : (n, 3) float, optional
        The face centroids of ``full_mesh`` if the caller has them.
    nearest : (n,) int, optional
        :func:`nearest_working_faces` of these meshes if the caller has it
        (``candidates``, ``chunk`` and ``full_centroids`` then go unused).

    Returns
    -------
    (n,) int64
        A new array; equal to ``working_labels`` when ``full_mesh`` is the
        working mesh (same object or identical faces and vertices).

    Raises
    ------
    StageError
        When ``working_labels`` does not have one label per working face, or
        the working mesh has no faces while the full mesh has some.
    """
    labels = np.asarray(working_labels)
    n_work = len(working_mesh.faces)
    if labels.ndim != 1 or len(labels) != n_work:
        raise StageError(
            f"got {labels.shape} labels for a working mesh of {n_work} faces; "
            "the labels must come from segmenting that same working mesh"
        )
    if labels.size and not np.issubdtype(labels.dtype, np.integer):
        if not np.all(np.equal(np.mod(labels, 1), 0)):
            raise StageError("working labels must be integers (one part id per face)")
    labels = labels.astype(np.int64)
    if same_mesh(working_mesh, full_mesh):
        return labels.copy()
    if nearest is None:
        nearest = nearest_working_faces(working_mesh, full_mesh, candidates, chunk, full_centroids)
    elif nearest.shape != (len(full_mesh.faces),):
        raise StageError(
            f"got {nearest.shape} nearest faces for a full mesh of {len(full_mesh.faces)} faces"
        )
    return labels[nearest]


#: full faces per KD-tree query of :func:`nearest_working_faces`
QUERY_CHUNK = 1 << 20


def nearest_working_faces(
    working_mesh: trimesh.Trimesh,
    full_mesh: trimesh.Trimesh,
    candidates: int = 1,
    chunk: int = 100_000,
    full_centroids: np.ndarray | None = None,
) -> np.ndarray:
    """Index of the working face nearest to every face of ``full_mesh``, (n,) int64.

    The working face whose centroid is nearest to the full face's (KD-tree,
    all cores); with ``candidates > 1``, among that many nearest by centroid,
    the one whose triangle is closest to the full face's centroid. Parameters
    as :func:`nearest_face_labels`.

    Raises
    ------
    StageError
        When the working mesh has no faces while the full mesh has some.
    """
    if isinstance(candidates, bool) or int(candidates) != candidates or candidates < 1:
        raise StageError(f"candidates={candidates!r} must be an integer >= 1")
    n_work = len(working_mesh.faces)
    n_full = len(full_mesh.faces)
    if n_full == 0:
        return np.zeros(0, dtype=np.int64)
    if n_work == 0:
        raise StageError(
            f"the working mesh has no faces, so none of the {n_full} faces "
            "of the full mesh can be labelled; check the simplify stage's target"
        )
    start = time.perf_counter()
    tree = cKDTree(face_centroids(working_mesh.vertices, working_mesh.faces))
    if full_centroids is None:
        points = face_centroids(full_mesh.vertices, full_mesh.faces)
    else:
        points = np.asarray(full_centroids, dtype=np.float64)
        if points.shape != (n_full, 3):
            raise StageError(f"got centroids of shape {points.shape} for {n_full} full faces")
    k = min(int(candidates), n_work)
    nearest = np.empty(n_full, dtype=np.int64)
    if k == 1:
        # a chunk of points at a time: their distances are not kept (each point's
        # nearest centroid is found alone, so the chunks give the same answer)
        for lo in range(0, n_full, QUERY_CHUNK):
            _, nearest[lo : lo + QUERY_CHUNK] = tree.query(
                points[lo : lo + QUERY_CHUNK], workers=-1
            )
    else:
        triangles = np.asarray(working_mesh.triangles)
        for lo in range(0, n_full, chunk):
            nearest[lo : lo + chunk] = _closest_candidate(
                tree, triangles, points[lo : lo + chunk], k
            )
    logger.info(
        "project: %d -> %d faces by nearest centroid (%d candidates) in %.2f s",
        n_work,
        n_full,
        k,
        time.perf_counter() - start,
    )
    return np.asarray(nearest, dtype=np.int64)


def _closest_candidate(
    tree: cKDTree, triangles: np.ndarray, points: np.ndarray, k: int
) -> np.ndarray:
    """Index (p,) of the triangle closest to each point among its ``k`` nearest centroids."""
    _, cand = tree.query(points, k=k, workers=-1)
    flat = cand.reshape(-1)
    repeated = np.repeat(points, k, axis=0)
    closest = trimesh.triangles.closest_point(triangles[flat], repeated)
    dist = np.einsum("ij,ij->i", closest - repeated, closest - repeated).reshape(-1, k)
    return cand[np.arange(len(points)), np.argmin(dist, axis=1)]


def pieces_within_parts(
    working_mesh: trimesh.Trimesh,
    working_pieces: np.ndarray,
    working_parts: np.ndarray,
    full_mesh: trimesh.Trimesh,
    full_parts: np.ndarray,
    nearest: np.ndarray | None = None,
) -> np.ndarray:
    """Carry pieces to the full mesh so that every piece stays inside its part.

    Each full face takes the piece of its nearest working face among the
    working faces of its own part, so the full mesh's pieces nest exactly in
    its parts (which boundary refinement may have moved away from the
    working mesh's).

    Parameters
    ----------
    working_mesh : trimesh.Trimesh
        With ``m`` faces.
    working_pieces : (m,) int
        Piece of every working face; each piece lies in one part.
    working_parts : (m,) int
        Part of every working face.
    full_mesh : trimesh.Trimesh
        With ``n`` faces.
    full_parts : (n,) int
        Part of every full face, with the parts' numbers of ``working_parts``.
    nearest : (n,) int, optional
        :func:`nearest_working_faces` of these meshes, if the caller has it.

    Returns
    -------
    (n,) int64
        Piece of every full face.
    """
    working_pieces = np.asarray(working_pieces, dtype=np.int64)
    working_parts = np.asarray(working_parts, dtype=np.int64)
    full_parts = np.asarray(full_parts, dtype=np.int64)
    if nearest is None:
        if same_mesh(working_mesh, full_mesh):
            nearest = np.arange(len(full_mesh.faces))
        else:
            nearest = nearest_working_faces(working_mesh, full_mesh)
    pieces = working_pieces[nearest]
    moved = np.flatnonzero(working_parts[nearest] != full_parts)
    if len(moved) == 0:
        return pieces
    centers = face_centroids(np.asarray(working_mesh.vertices), np.asarray(working_mesh.faces))
    # centroids of the moved faces alone (a thin band along the refined boundaries)
    moved_centers = face_centroids(
        np.asarray(full_mesh.vertices), np.asarray(full_mesh.faces)[moved]
    )
    for part in np.unique(full_parts[moved]):
        inside = np.flatnonzero(working_parts == part)
        asking = full_parts[moved] == part
        if len(inside) == 0:  # a part with no working face: keep the plain nearest piece
            continue
        _, found = cKDTree(centers[inside]).query(moved_centers[asking])
        pieces[moved[asking]] = working_pieces[inside[found]]
    return pieces
