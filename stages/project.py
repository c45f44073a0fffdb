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
from collections.abc import Callable

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from meshseg.algorithms.katz_tal import ETA
from meshseg.algorithms.refine import PreparedMesh, prepare_refinement, refine_boundaries
from meshseg.errors import StageError
from meshseg.mesh.geometry import face_centroids
from meshseg.pipeline.params import Param
from meshseg.pipeline.stage import Stage
from meshseg.pipeline.state import FullMeshMemo, State, WorkingCompute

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
    if k == 1:
        _, nearest = tree.query(points, workers=-1)
    else:
        nearest = np.empty(n_full, dtype=np.int64)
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


#: Name of :func:`~meshseg.algorithms.refine.prepare_refinement` of the full mesh in
#: the full-mesh memo (:meth:`~meshseg.pipeline.state.State.full_mesh_data`).
REFINEMENT_DATA = "refinement"
#: Name of :func:`nearest_working_faces` in the memo's working-mesh data
#: (:meth:`~meshseg.pipeline.state.State.working_mesh_data`).
NEAREST_DATA = "nearest-faces"


def _nearest_of_memo(working: trimesh.Trimesh, memo: FullMeshMemo) -> np.ndarray:
    """:func:`nearest_working_faces` of ``working`` and ``memo.mesh``, with centroids prepared."""
    prepared = memo.peek(REFINEMENT_DATA)
    centroids = prepared.centroids if prepared is not None else None
    return nearest_working_faces(working, memo.mesh, full_centroids=centroids)


# ---------------------------------------------------------------------------
# Stage


class ProjectStage(Stage):
    """Carry labels from the working mesh to every face of the full mesh."""

    requires = ("labels",)
    provides = ("labels",)
    restores_mesh = True
    params = {
        "refine": Param(
            str,
            "mincut",
            "boundary refinement on the full mesh: mincut (Katz & Tal style cut in a band "
            "around each boundary) or none",
            choices=("none", "mincut"),
        ),
        "band_width": Param(
            float,
            0.025,
            "half-width of the refinement band, as a fraction of sqrt(surface area)",
            low=0.0,
            high=1.0,
            low_open=True,
        ),
        "eta": Param(
            float,
            ETA,
            "convex-edge factor of the cut costs' angular distance",
            low=0.0,
            high=1.0,
            low_open=True,
        ),
    }

    def full_mesh_needs(self) -> dict[str, Callable[[trimesh.Trimesh], PreparedMesh]]:
        # declared, so simplify computes it while its decimator runs
        return {REFINEMENT_DATA: prepare_refinement} if self.refine == "mincut" else {}

    def working_mesh_needs(self) -> dict[str, WorkingCompute]:
        # declared, so on a large input it runs beside the stages after simplify
        return {NEAREST_DATA: _nearest_of_memo}

    def run(self, state: State) -> State:
        working, full = state.mesh, state.full_mesh
        simplified = not same_mesh(working, full)
        refine = simplified and self.refine == "mincut"
        if refine:
            prepared = state.full_mesh_data(REFINEMENT_DATA, prepare_refinement)
        else:
            memo = state.full_mesh_memo
            prepared = memo.peek(REFINEMENT_DATA) if memo and memo.mesh is full else None
        nearest = None
        if simplified:
            nearest = state.working_mesh_data(NEAREST_DATA, _nearest_of_memo)
        labels = nearest_face_labels(working, state.labels, full, nearest=nearest)
        if refine:
            tick = time.perf_counter()
            projected = labels
            labels = refine_boundaries(
                full, projected, self.band_width, self.eta, prepared=prepared
            )
            state.notes["refine_seconds"] = round(time.perf_counter() - tick, 4)
            state.notes["refined_faces_changed"] = int((labels != projected).sum())
        state.notes["faces_out"] = len(full.faces)
        state.notes["projected"] = simplified
        state.mesh = full
        state.labels = labels
        return state
