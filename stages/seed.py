"""Seed stage: the min-max rule picks K-means starting points.

Liu & Zhang pick the two embedded points with the smallest association
``Q = V V^T`` (the pair furthest apart on the unit sphere), then repeatedly the
point whose maximum association with those already chosen is smallest.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from meshseg.errors import StageError
from meshseg.pipeline.params import Param
from meshseg.pipeline.stage import COMPONENT_SCOPE, Stage
from meshseg.pipeline.state import State

_BLOCK = 2048


#: Above this many points the least similar pair is found by alternating
#: search instead of scanning all n^2 pairs.
EXACT_PAIR_POINTS = 8000


def _alternating_pair(
    rows: Callable[[np.ndarray], np.ndarray], n: int, rounds: int = 8
) -> tuple[int, int, float]:
    """Least similar pair by alternating search, O(n) per round.

    Starting from point 0, repeatedly jump to the point least similar to the
    current one until the pair stops changing (the "double sweep" used for
    graph diameters); exact on well separated clusters, and far cheaper than
    the n^2 scan on large meshes.
    """
    current = 0
    partner, value = 0, np.inf
    for _ in range(rounds):
        row = rows(np.array([current]))[0]
        row[current] = np.inf
        nxt = int(np.argmin(row))
        if nxt == partner:
            break
        partner, current, value = current, nxt, float(row[nxt])
    return min(partner, current), max(partner, current), value


def _argmin_pair(rows: Callable[[np.ndarray], np.ndarray], n: int) -> tuple[int, int, float]:
    """Smallest off-diagonal entry of a symmetric matrix given by row blocks."""
    if n > EXACT_PAIR_POINTS:
        return _alternating_pair(rows, n)
    best = (0, min(1, n - 1), np.inf)
    for start in range(0, n, _BLOCK):
        idx = np.arange(start, min(n, start + _BLOCK))
        block = rows(idx)  # a new array: fancy indexing and matmul both copy
        block[np.arange(len(idx)), idx] = np.inf
        flat = int(np.argmin(block))
        r, c = divmod(flat, n)
        if block[r, c] < best[2]:
            best = (int(idx[r]), int(c), float(block[r, c]))
    return best


def minmax_order(
    rows: Callable[[np.ndarray], np.ndarray], n: int, count: int
) -> tuple[np.ndarray, np.ndarray]:
    """Greedy min-max selection over a symmetric similarity matrix.

    Parameters
    ----------
    rows : callable
        ``rows(idx)`` returns a new (len(idx), n) array of the similarities of
        points ``idx`` to every point (it is modified in place).
    n : int
        Number of points.
    count : int
        How many points to pick (at most ``n``).

    Returns
    -------
    picks : (count,) int64
        The first two are the least similar pair; each next one minimizes its
        maximum similarity to those already picked. Ties go to the lowest index.
    curve : (count,) float64
        ``curve[m]`` is the maximum similarity of pick ``m`` to picks ``0..m-1``
        (``curve[0]`` is NaN, ``curve[1]`` the pair's similarity).
    """
    count = min(count, n)
    picks = np.zeros(count, dtype=np.int64)
    curve = np.full(count, np.nan)
    if count <= 1:
        return picks, curve
    r, s, value = _argmin_pair(rows, n)
    picks[0], picks[1] = r, s
    curve[1] = value
    worst = np.maximum(rows(np.array([r]))[0], rows(np.array([s]))[0]).astype(np.float64)
    taken = np.zeros(n, dtype=bool)
    taken[[r, s]] = True
    for m in range(2, count):
        masked = np.where(taken, np.inf, worst)
        nxt = int(np.argmin(masked))
        picks[m] = nxt
        curve[m] = masked[nxt]
        taken[nxt] = True
        np.maximum(worst, rows(np.array([nxt]))[0], out=worst)
    return picks, curve


def minmax_seeds(embedding: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Min-max seeds on the association matrix ``Q = V V^T`` of an embedding.

    Parameters
    ----------
    embedding : (n, d) float
        Row-normalized spectral embedding ``V``.
    k : int
        Number of seeds.

    Returns
    -------
    seeds : (k,) int64
        Row indices of the seeds.
    curve : (k,) float64
        Maximum association of each seed to the earlier ones.
    """
    n = embedding.shape[0]
    if k > n:
        raise StageError(f"cannot pick {k} seeds among {n} faces; lower k")
    if k == 1:
        return np.zeros(1, dtype=np.int64), np.full(1, np.nan)
    # float32 halves the memory traffic of the n x n scan; cosines need no more
    rows32 = np.asarray(embedding, dtype=np.float32)
    return minmax_order(lambda idx: rows32[idx] @ rows32.T, n, k)


class SeedStage(Stage):
    """Min-max seeds for K-means on the association matrix (section 3.2, step 5)."""

    scope = COMPONENT_SCOPE
    requires = ("embedding", "k")
    provides = ("seeds",)
    params: dict[str, Param] = {}

    def run(self, state: State) -> State:
        state.seeds, curve = minmax_seeds(state.embedding, int(state.k))
        state.notes["seed_association"] = [round(float(v), 6) for v in curve[1:]]
        return state
