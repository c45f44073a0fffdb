"""Spectral clustering's linear algebra: the normalized affinity, its leading
eigenvectors, rows on the unit sphere, and the min-max rule.

Liu & Zhang 2004, section 3.2: ``N = D^-1/2 W D^-1/2`` (:func:`normalize_affinity`),
its ``k`` largest eigenvectors (:func:`leading_eigenvectors`, ARPACK above
``DENSE_EIGEN_FACES``), each row scaled to unit length (:func:`normalize_rows`);
K-means seeds by the min-max rule on the association ``Q = V V^T``
(:func:`minmax_seeds`), and the automatic number of segments from the same
rule on the affinity matrix (:func:`auto_k_curve`, :func:`choose_k`). The
Nyström path (:mod:`meshseg.algorithms.nystrom`) shares the sign and row
conventions.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.linalg
import scipy.linalg.blas
import scipy.sparse.linalg as spla

from meshseg.errors import StageError

#: Below this many faces a dense eigendecomposition is cheaper than ARPACK.
DENSE_EIGEN_FACES = 300

#: ARPACK's default relative tolerance on the eigenpairs (the embed stage's ``tol``).
ARPACK_TOL = 1e-6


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


def symmetric_operator(matrix: np.ndarray) -> spla.LinearOperator | np.ndarray:
    """``matrix @ x`` for a symmetric matrix, reading one triangle of it (BLAS ``symv``).

    A dense product with a matrix of a few thousand rows is bound by memory
    traffic, and ``symv`` reads half of it: on and below the diagonal of a
    C-ordered matrix, on and above it of a Fortran-ordered one. ARPACK's
    products take about 30 % less time than ``matrix @ x`` at 3000 faces; the
    rounding differs, and 151 of the 152 benchmark meshes keep the same labels
    (docs/performance.md). Matrices other than C- or
    Fortran-contiguous float32 / float64 come back as they are.

    Parameters
    ----------
    matrix : (n, n) float32 or float64
        Symmetric; the other triangle is not read.

    Returns
    -------
    scipy.sparse.linalg.LinearOperator or numpy.ndarray
        An operator whose ``matvec`` takes (n,) or (n, 1) vectors, or ``matrix``
        itself.
    """
    if matrix.dtype == np.float32:
        symv = scipy.linalg.blas.ssymv
    elif matrix.dtype == np.float64:
        symv = scipy.linalg.blas.dsymv
    else:
        return matrix
    if matrix.flags.c_contiguous:
        fortran = matrix.T  # the same symmetric matrix, in the order BLAS reads without a copy
    elif matrix.flags.f_contiguous:
        fortran = matrix
    else:
        return matrix

    def product(x: np.ndarray) -> np.ndarray:
        return symv(1.0, fortran, np.ravel(x))

    return spla.LinearOperator(matrix.shape, matvec=product, dtype=matrix.dtype)


def leading_eigenvectors(
    matrix: np.ndarray, k: int, rng: np.random.Generator, tol: float = ARPACK_TOL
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
    tol : float
        ARPACK's relative accuracy of the eigenpairs (0: machine precision).
        Unused below ``DENSE_EIGEN_FACES`` faces, where the decomposition is
        exact.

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
    if not tol >= 0.0:
        raise StageError(f"ARPACK tolerance must be 0 or more, not {tol}; set embed.tol")
    if n <= DENSE_EIGEN_FACES or k >= n - 1:
        values, vectors = scipy.linalg.eigh(
            np.asarray(matrix, dtype=np.float64), subset_by_index=[n - k, n - 1]
        )
    else:
        v0 = rng.uniform(-1.0, 1.0, size=n).astype(matrix.dtype)
        values, vectors = spla.eigsh(
            symmetric_operator(matrix), k=k, which="LA", v0=v0, tol=tol, maxiter=n * 20
        )
    order = np.argsort(values)[::-1]
    values = np.asarray(values[order], dtype=np.float64)
    vectors = np.asarray(vectors[:, order], dtype=np.float64)
    return values, deterministic_signs(vectors)


def normalize_rows(vectors: np.ndarray) -> np.ndarray:
    """Scale each row to unit length (rows of zeros stay zero), shape kept."""
    norms = np.linalg.norm(vectors, axis=1, keepdims=True)
    return vectors / np.where(norms > 0, norms, 1.0)


def choose_k(
    curve: np.ndarray, jump: float, k_min: int = 2, power: float = 1.0
) -> tuple[int, np.ndarray]:
    """The paper's stopping rule on a min-max affinity curve.

    Representatives are added in min-max order; the count stops where the
    next one would sharply raise the maximum affinity to those already
    chosen. The rise is measured as the fall of ``-log W`` (a distance for
    every kernel offered), so it does not depend on the kernel's scale.

    Parameters
    ----------
    curve : (m,) float
        ``curve[j]`` is the maximum affinity of representative ``j`` to the
        ones before it (``curve[0]`` unused, ``curve[1]`` the first pair's).
    jump : float
        Smallest ratio of the distances ``(-log W_j / -log W_{j+1}) ** (1 / power)``
        that counts as a sharp rise. With ``k_min`` 1, a mesh with no rise that
        high is one part; otherwise the sharpest rise decides.
    k_min : int
        Smallest count considered.
    power : float
        ``-log W`` grows as distance to this power (2 for the Gaussian kernel).

    Returns
    -------
    k : int
        Number of representatives before the sharpest rise.
    ratios : (m - 2,) float
        ``ratios[i]`` is the fall ratio going from ``i + 2`` to ``i + 3``
        representatives.
    """
    values = np.clip(np.asarray(curve, dtype=np.float64)[1:], 1e-300, 1.0 - 1e-12)
    dist = (-np.log(values)) ** (1.0 / power)
    if len(dist) < 2:
        return max(1, min(k_min, len(dist) + 1)), np.zeros(0)
    ratios = dist[:-1] / np.maximum(dist[1:], 1e-300)
    first = max(0, k_min - 2)
    considered = ratios[first:]
    if len(considered) == 0:
        return k_min, ratios
    best = int(np.argmax(considered))
    if considered[best] < jump and k_min <= 1:
        return 1, ratios
    return best + first + 2, ratios


def auto_k_curve(affinity: np.ndarray, k_max: int) -> np.ndarray:
    """Min-max representatives on the affinity matrix and their max affinities, (k_max,)."""
    n = affinity.shape[0]
    _, curve = minmax_order(lambda idx: affinity[idx], n, min(k_max + 1, n))
    return curve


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
