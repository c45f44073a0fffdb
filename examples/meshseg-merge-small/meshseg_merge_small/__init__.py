"""Example meshseg plugin: merge segments whose area is below a fraction of the total.

Written only against meshseg's public API (``Stage``, ``Param``, ``State``), as
a plugin author would. Each small segment joins the neighbouring segment it
shares the longest boundary with; the smallest segments go first.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from meshseg import Param, Stage, State


def boundary_lengths(
    pairs: np.ndarray, lengths: np.ndarray, labels: np.ndarray, k: int
) -> sp.csr_matrix:
    """Shared boundary length between every two segments, (k, k) sparse symmetric."""
    a, b = labels[pairs[:, 0]], labels[pairs[:, 1]]
    cut = a != b
    mat = sp.coo_matrix((lengths[cut], (a[cut], b[cut])), shape=(k, k)).tocsr()
    return mat + mat.T


def merge_small_segments(
    face_areas: np.ndarray,
    pairs: np.ndarray,
    lengths: np.ndarray,
    labels: np.ndarray,
    min_fraction: float,
) -> np.ndarray:
    """Merge every segment smaller than ``min_fraction`` of the area into a neighbour.

    Parameters
    ----------
    face_areas : (n,) float
    pairs : (m, 2) int
        Adjacent faces.
    lengths : (m,) float
        Length of the edge each pair shares.
    labels : (n,) int
        Segment per face, 0..k-1.
    min_fraction : float
        Segments with less than this share of the total area are merged.

    Returns
    -------
    (n,) int64
        Labels renumbered 0..k'-1.
    """
    labels = np.asarray(labels, dtype=np.int64).copy()
    total = float(face_areas.sum())
    while True:
        k = int(labels.max()) + 1
        area = np.bincount(labels, weights=face_areas, minlength=k)
        small = [s for s in np.argsort(area, kind="stable") if 0 < area[s] < min_fraction * total]
        shared = boundary_lengths(pairs, lengths, labels, k)
        target = None
        for s in small:
            row = shared.getrow(int(s))
            if row.nnz:
                target = (int(s), int(row.indices[np.argmax(row.data)]))
                break
        if target is None:
            break
        labels[labels == target[0]] = target[1]
    _, labels = np.unique(labels, return_inverse=True)
    return labels.astype(np.int64)


class MergeSmallStage(Stage):
    """Merge segments smaller than a fraction of the surface into their best neighbour."""

    requires = ("labels",)
    provides = ("labels",)
    params = {
        "min_area": Param(
            float,
            0.02,
            "segments with less than this fraction of the total area are merged",
            low=0.0,
            high=1.0,
        ),
    }

    def run(self, state: State) -> State:
        mesh = state.mesh
        pairs = np.asarray(mesh.face_adjacency)
        edges = np.asarray(mesh.face_adjacency_edges)
        lengths = np.linalg.norm(mesh.vertices[edges[:, 0]] - mesh.vertices[edges[:, 1]], axis=1)
        before = int(state.labels.max()) + 1
        state.labels = merge_small_segments(
            mesh.area_faces, pairs, lengths, state.labels, self.min_area
        )
        state.notes["segments_before"] = before
        state.notes["segments_after"] = int(state.labels.max()) + 1
        state.extras.ns("merge_small")["merged"] = before - state.notes["segments_after"]
        return state
