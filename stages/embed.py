"""Embed stage: leading eigenvectors of ``N = D^-1/2 W D^-1/2``, rows on the unit sphere.

Liu & Zhang, section 3.2, steps 2-4: normalize the affinity, compute its k
largest eigenvectors with ARPACK (never a dense full eigendecomposition: at
4000 faces it is 20 times slower), and normalize each row of the eigenvector
matrix to unit length (not eigenvalue-scaled: the paper found scaling worse).

With ``k: auto`` the number of segments comes from the paper's heuristic: pick
representative faces in min-max order on the affinity matrix and stop where
the next one would sharply raise the maximum affinity to those already
chosen. The number of eigenvectors equals the number of segments.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.sparse.linalg as spla

from meshseg.errors import StageError
from meshseg.params import Param
from meshseg.stage import COMPONENT_SCOPE, Stage
from meshseg.state import State

from .seed import minmax_order

#: Below this many faces a dense eigendecomposition is cheaper than ARPACK.
DENSE_EIGEN_FACES = 300


def normalize_affinity(affinity: np.ndarray) -> np.ndarray:
    """``N = D^-1/2 W D^-1/2`` computed in place on ``affinity``.

    Parameters
    ----------
    affinity : (n, n) float32
        Symmetric affinities ``W``; overwritten with ``N``.

    Returns
    -------
    (n, n) float32
        The same array, now holding ``N``.
    """
    degree = affinity.sum(axis=1, dtype=np.float64)
    scale = np.where(degree > 0, 1.0 / np.sqrt(np.where(degree > 0, degree, 1.0)), 0.0)
    scale = scale.astype(affinity.dtype)
    affinity *= scale[:, None]
    affinity *= scale[None, :]
    return affinity


def deterministic_signs(vectors: np.ndarray) -> np.ndarray:
    """Flip each column so that its entry of largest magnitude is positive."""
    if vectors.size == 0:
        return vectors
    idx = np.argmax(np.abs(vectors), axis=0)
    signs = np.sign(vectors[idx, np.arange(vectors.shape[1])])
    signs[signs == 0] = 1
    return vectors * signs


def leading_eigenvectors(
    matrix: np.ndarray, k: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` largest eigenpairs of a symmetric matrix.

    Parameters
    ----------
    matrix : (n, n) float
        Symmetric matrix (``N``).
    k : int
        Number of eigenpairs, ``1 <= k <= n``.
    rng : numpy.random.Generator
        Draws ARPACK's start vector, so runs repeat exactly.

    Returns
    -------
    values : (k,) float64
        Eigenvalues, descending.
    vectors : (n, k) float64
        Matching unit eigenvectors with deterministic signs.
    """
    n = matrix.shape[0]
    if not 1 <= k <= n:
        raise StageError(f"cannot compute {k} eigenvectors of a {n}-face mesh; lower k")
    if n <= DENSE_EIGEN_FACES or k >= n - 1:
        values, vectors = scipy.linalg.eigh(
            np.asarray(matrix, dtype=np.float64), subset_by_index=[n - k, n - 1]
        )
    else:
        v0 = rng.uniform(-1.0, 1.0, size=n).astype(matrix.dtype)
        values, vectors = spla.eigsh(matrix, k=k, which="LA", v0=v0, tol=1e-6, maxiter=n * 20)
    order = np.argsort(values)[::-1]
    values = np.asarray(values[order], dtype=np.float64)
    vectors = np.asarray(vectors[:, order], dtype=np.float64)
    return values, deterministic_signs(vectors)


def normalize_rows(vectors: np.ndarray) -> np.ndarray:
    """Scale each row to unit length (rows of zeros stay zero), shape kept."""
    norms = np.linalg.norm(vectors, axis=1, keepdims=True)
    return vectors / np.where(norms > 0, norms, 1.0)


def choose_k(curve: np.ndarray, jump: float, k_min: int = 2) -> int:
    """The paper's stopping rule on a min-max affinity curve.

    Parameters
    ----------
    curve : (m,) float
        ``curve[j]`` is the maximum affinity of representative ``j`` to the
        ones before it (``curve[0]`` unused).
    jump : float
        A rise of the curve, relative to its range ``[curve[1], 1]``, larger
        than this stops the count.
    k_min : int
        Smallest number of segments returned.

    Returns
    -------
    int
        Number of representatives kept: the count just before the first
        jump above ``jump``, or before the largest rise when none is.
    """
    values = np.asarray(curve, dtype=np.float64)[1:]
    if len(values) < 2:
        return max(1, len(values) + 1 if len(values) else 1)
    low = values[0]
    span = max(1.0 - low, 1e-12)
    scaled = (values - low) / span
    rises = np.diff(scaled)  # rises[j]: going from j+2 to j+3 representatives
    first = max(0, k_min - 2)
    candidates = np.flatnonzero(rises[first:] > jump)
    if len(candidates):
        return int(candidates[0] + first + 2)
    return int(np.argmax(rises[first:]) + first + 2)


def allocate_segments(k: int, fractions: np.ndarray) -> np.ndarray:
    """Split ``k`` segments among components in proportion to their area.

    Every component gets at least one; the largest remainders get the rest.

    Parameters
    ----------
    k : int
    fractions : (c,) float
        Area fraction of each component (summing to 1).

    Returns
    -------
    (c,) int64
    """
    count = len(fractions)
    if k <= count:
        return np.ones(count, dtype=np.int64)
    extra = k - count
    raw = np.asarray(fractions, dtype=np.float64) * extra
    alloc = np.floor(raw).astype(np.int64)
    remainder = raw - alloc
    order = np.lexsort((np.arange(count), -remainder))
    alloc[order[: extra - int(alloc.sum())]] += 1
    return alloc + 1


def auto_k_curve(affinity: np.ndarray, k_max: int) -> np.ndarray:
    """Min-max representatives on the affinity matrix and their max affinities, (k_max,)."""
    n = affinity.shape[0]
    _, curve = minmax_order(lambda idx: affinity[idx], n, min(k_max + 1, n))
    return curve


class EmbedStage(Stage):
    """Spectral embedding: k leading eigenvectors of D^-1/2 W D^-1/2, rows normalized."""

    scope = COMPONENT_SCOPE
    requires = ("affinity",)
    provides = ("embedding", "eigenvalues", "k")
    params = {
        "k": Param(
            int,
            "auto",
            "number of segments (= eigenvectors); 'auto' uses the paper's heuristic",
            low=1,
            high=64,
            literals=("auto",),
        ),
        "k_max": Param(int, 10, "largest k the automatic heuristic considers", low=2, high=64),
        "k_min": Param(int, 2, "smallest k the automatic heuristic returns", low=1, high=64),
        "jump": Param(
            float,
            0.15,
            "automatic k: a rise of the min-max affinity curve (relative to its range) above "
            "this stops adding segments",
            low=0.0,
            high=1.0,
            low_open=True,
        ),
    }

    def run(self, state: State) -> State:
        affinity = state.affinity
        if affinity is None:
            raise StageError("no affinity matrix to embed; add an 'affinity' stage first")
        n = affinity.shape[0]
        if self.k == "auto":
            curve = auto_k_curve(affinity, self.k_max)
            k = min(choose_k(curve, self.jump, self.k_min), n)
            state.notes["k_auto"] = k
            state.notes["affinity_curve"] = [round(float(v), 6) for v in curve[1:]]
        else:
            k = int(self.k)
            if state.component is not None and state.component.count > 1:
                k = int(allocate_segments(k, state.component.area_fractions)[state.component.index])
        k = max(1, min(k, n))
        state.k = k
        if k == 1 or n == 1:
            state.embedding = np.ones((n, 1))
            state.eigenvalues = np.ones(1)
        else:
            matrix = normalize_affinity(affinity)
            values, vectors = leading_eigenvectors(matrix, k, state.rng)
            state.embedding = normalize_rows(vectors)
            state.eigenvalues = values
            state.notes["eigenvalues"] = [round(float(v), 6) for v in values]
        state.affinity = None
        state.notes["k"] = k
        return state
