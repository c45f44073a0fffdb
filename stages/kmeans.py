"""K-means stage: Lloyd iterations on the embedded rows from the min-max seeds."""

from __future__ import annotations

import numpy as np

from meshseg.errors import StageError
from meshseg.pipeline.params import Param
from meshseg.pipeline.stage import COMPONENT_SCOPE, Stage
from meshseg.pipeline.state import State


def _sq_distances(points: np.ndarray, centers: np.ndarray) -> np.ndarray:
    d = (points * points).sum(1)[:, None] - 2.0 * points @ centers.T + (centers * centers).sum(1)
    return np.maximum(d, 0.0)


def kmeans(
    points: np.ndarray, initial: np.ndarray, max_iter: int = 100, tol: float = 1e-8
) -> tuple[np.ndarray, np.ndarray, int]:
    """Lloyd's K-means from given initial centers.

    Parameters
    ----------
    points : (n, d) float
        Points to cluster (rows of the embedding).
    initial : (k, d) float
        Initial centers.
    max_iter : int
        Iteration cap.
    tol : float
        Stop when no center moves by more than this (squared distance).

    Returns
    -------
    labels : (n,) int64
        Index of each point's nearest final center.
    centers : (k, d) float64
    iterations : int
        Iterations run.

    Notes
    -----
    A cluster that loses all its points is restarted at the point furthest
    from its current center, so exactly ``k`` centers survive when ``n >= k``.
    """
    points = np.asarray(points, dtype=np.float64)
    centers = np.array(initial, dtype=np.float64)
    k = len(centers)
    labels = np.zeros(len(points), dtype=np.int64)
    columns = np.ascontiguousarray(points.T)
    iterations = 0
    for iterations in range(1, max_iter + 1):  # noqa: B007 - reported to the caller
        dist = _sq_distances(points, centers)
        labels = np.argmin(dist, axis=1)
        counts = np.bincount(labels, minlength=k)
        # per-center sums, added in point order as np.add.at would (the same bits), faster
        sums = np.empty_like(centers)
        for j, column in enumerate(columns):
            sums[:, j] = np.bincount(labels, weights=column, minlength=k)
        new = np.where(counts[:, None] > 0, sums / np.maximum(counts, 1)[:, None], centers)
        for empty in np.flatnonzero(counts == 0):
            far = int(np.argmax(dist[np.arange(len(points)), labels]))
            new[empty] = points[far]
            labels[far] = empty
        shift = float(((new - centers) ** 2).sum(1).max()) if k else 0.0
        centers = new
        if shift <= tol:
            break
    labels = np.argmin(_sq_distances(points, centers), axis=1)
    return labels.astype(np.int64), centers, iterations


class KMeansStage(Stage):
    """K-means on the embedded rows, started from the seeds (section 3.2, step 6)."""

    scope = COMPONENT_SCOPE
    requires = ("embedding", "seeds")
    provides = ("labels",)
    params = {
        "max_iter": Param(int, 100, "maximum Lloyd iterations", low=1, high=10000),
        "tol": Param(float, 1e-8, "stop when no center moves by more than this", low=0.0),
    }

    def run(self, state: State) -> State:
        embedding, seeds = state.embedding, state.seeds
        if len(seeds) > len(embedding):
            raise StageError(f"{len(seeds)} seeds for {len(embedding)} faces; lower k")
        labels, _, iterations = kmeans(embedding, embedding[seeds], self.max_iter, self.tol)
        state.labels = labels
        state.notes["iterations"] = iterations
        state.notes["segments"] = len(np.unique(labels))
        return state
