"""Spectral embedding of a large mesh by the Nyström method, without n x n matrices.

Fowlkes, Belongie, Chung & Malik 2004, "Spectral grouping using the Nyström
method": the affinity matrix ``W`` (n x n) is approximated from its ``m``
columns for a set of landmark faces, ``W ~ C A^+ C^T`` with ``C = W[:, L]``
(n x m) and ``A = W[L, L]`` (m x m). Only ``m`` single-source shortest-path
runs over the dual graph are needed, and memory grows as ``n * m``.

The textbook one-shot formulas invert ``A``, which for mesh affinities is
nearly singular; here every inverse is a pseudo-inverse that drops the
eigenvalues below ``rcond`` times the largest:

1. degrees ``d = C A^+ (C^T 1)`` (the row sums of the approximated ``W``);
2. ``C`` normalized on both sides, ``C_hat = D^-1/2 C D_L^-1/2``, so that the
   approximated ``N = D^-1/2 W D^-1/2`` is ``C_hat A_hat^+ C_hat^T``;
3. with ``A_hat = U S U^T``, ``N ~ G G^T`` for ``G = C_hat U S^-1/2`` (n x r);
   the eigenvectors of ``G G^T`` come from the small (r x r) Gram matrix
   ``G^T G = P L P^T`` as ``G P L^-1/2`` (Fowlkes et al.'s orthogonalization);
4. the ``k`` leading vectors get deterministic signs (largest-magnitude entry
   positive) and their rows are scaled to unit length, as the dense path does.

Kernels are those of the dense affinity stage (:mod:`meshseg.algorithms.kernels`):
"literal" ``exp(-d / (2 s^2))`` as printed in Liu & Zhang, "gaussian"
``exp(-d^2 / (2 s^2))`` and "laplace" ``exp(-d / s)``; ``s`` defaults to the
mean distance over all pairs, estimated from the landmark rows.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from meshseg.algorithms.kernels import Kernel, kernel_function
from meshseg.algorithms.spectral import deterministic_signs, normalize_rows
from meshseg.errors import MeshsegError

logger = logging.getLogger(__name__)

SAMPLINGS = ("farthest", "uniform")

# Landmarks per batched Dijkstra call when no farthest-point order is needed.
_BATCH = 32
# Columns per block when accumulating the (m, m) Gram matrix in float64.
_BLOCK = 16384


@dataclass(frozen=True)
class NystromResult:
    """Result of :func:`nystrom_embedding`.

    Attributes
    ----------
    embedding : (n, k) float64
        Leading eigenvectors of the approximated ``N``, rows of unit length.
    eigenvalues : (k,) float64
        Their approximated eigenvalues, descending (the first is about 1).
    vectors : (n, k) float64
        The same eigenvectors before row normalization (orthonormal columns).
    landmarks : (m,) int64
        Landmark faces, in the order they were chosen.
    sigma : float
        Kernel width used.
    rank : int
        Number of eigenvalues of the normalized landmark block kept.
    landmark_affinity : (m, m) float64
        Affinities between the landmarks (the block ``A`` of ``W``), before
        normalization; the automatic-k heuristic runs on it.
    """

    embedding: np.ndarray
    eigenvalues: np.ndarray
    vectors: np.ndarray
    landmarks: np.ndarray
    sigma: float
    rank: int
    landmark_affinity: np.ndarray


def landmark_distances(
    graph: sp.csr_matrix,
    n_landmarks: int,
    rng: np.random.Generator,
    sampling: str = "farthest",
) -> tuple[np.ndarray, np.ndarray]:
    """Choose landmark faces and their shortest-path distances to every face.

    Parameters
    ----------
    graph : (n, n) sparse
        Symmetric dual graph with non-negative edge lengths.
    n_landmarks : int
        Number of landmarks ``m`` (at most ``n``).
    rng : numpy.random.Generator
        Draws the uniform sample, or the first farthest-point landmark.
    sampling : {"farthest", "uniform"}
        "farthest": each landmark is the face farthest (over the graph) from
        those chosen so far, starting from a random face; "uniform": a uniform
        random sample without replacement.

    Returns
    -------
    landmarks : (m,) int64
    distances : (m, n) float32
        ``distances[i, j]`` is the graph distance from landmark ``i`` to face ``j``.
    """
    n = graph.shape[0]
    m = min(int(n_landmarks), n)
    dist = np.empty((m, n), dtype=np.float32)
    if sampling == "uniform":
        landmarks = np.sort(rng.choice(n, size=m, replace=False)).astype(np.int64)
        for start in range(0, m, _BATCH):
            rows = landmarks[start : start + _BATCH]
            dist[start : start + len(rows)] = csgraph.dijkstra(graph, indices=rows)
    elif sampling == "farthest":
        landmarks = np.empty(m, dtype=np.int64)
        nearest = np.full(n, np.inf)
        current = int(rng.integers(n))
        for i in range(m):
            landmarks[i] = current
            row = csgraph.dijkstra(graph, indices=current)
            dist[i] = row
            np.minimum(nearest, row, out=nearest)
            if np.isinf(nearest).any():
                break  # disconnected: reported below
            nearest[landmarks[: i + 1]] = -1.0  # never pick a landmark twice
            current = int(np.argmax(nearest))
    else:
        raise MeshsegError(f"sampling must be one of {', '.join(SAMPLINGS)}; got {sampling!r}")
    if not np.isfinite(dist[0]).all() or (sampling == "uniform" and not np.isfinite(dist).all()):
        raise MeshsegError(
            "the face graph is not connected; embed each connected component "
            "separately (the pipeline's component scope does this)"
        )
    return landmarks, dist


def mean_distance_estimate(distances: np.ndarray) -> float:
    """Estimate the mean over all face pairs from the landmark rows only.

    Each landmark's mean distance is weighted by the share of faces nearest to
    it (its Voronoi cell over the graph), a quadrature over the sources that
    stays unbiased when the landmarks are not a uniform sample. The plain mean
    of farthest-point rows runs 2-10 % high on the test shapes (they favour
    extremities); the weighted one was within 0.4 % of the exact mean.

    Parameters
    ----------
    distances : (m, n) float
        Distances from ``m`` landmarks to all ``n`` faces.
    """
    m, n = distances.shape
    nearest = np.empty(n, dtype=np.int64)
    for start in range(0, n, _BLOCK):
        nearest[start : start + _BLOCK] = np.argmin(distances[:, start : start + _BLOCK], axis=0)
    share = np.bincount(nearest, minlength=m) / n
    return float(share @ distances.mean(axis=1, dtype=np.float64))


def _pinv_factor(block: np.ndarray, rcond: float) -> tuple[np.ndarray, np.ndarray]:
    """Eigenpairs of a symmetric block with eigenvalues above ``rcond`` times the largest."""
    values, vectors = np.linalg.eigh(0.5 * (block + block.T))
    top = values[-1] if len(values) else 0.0
    if not top > 0:
        raise MeshsegError("the landmark affinity block has no positive eigenvalue")
    keep = values > rcond * top
    return values[keep], vectors[:, keep]


def _gram(rows: np.ndarray) -> np.ndarray:
    """``rows @ rows.T`` for a (m, n) float32 array, accumulated in float64 by blocks."""
    m, n = rows.shape
    gram = np.zeros((m, m))
    for start in range(0, n, _BLOCK):
        block = rows[:, start : start + _BLOCK].astype(np.float64)
        gram += block @ block.T
    return gram


def _rows_t_dot(rows: np.ndarray, mat: np.ndarray) -> np.ndarray:
    """``rows.T @ mat`` for (m, n) float32 rows and (m, c) float64, in float64 by blocks.

    ``mat`` may hold large entries of both signs (pseudo-inverse factors), so
    the sums are not left to float32.
    """
    n = rows.shape[1]
    out = np.empty((n, *mat.shape[1:]))
    for start in range(0, n, _BLOCK):
        out[start : start + _BLOCK] = rows[:, start : start + _BLOCK].astype(np.float64).T @ mat
    return out


def nystrom_embedding(
    graph: sp.spmatrix | sp.sparray,
    k: int,
    n_landmarks: int = 400,
    kernel: str | Kernel = "gaussian",
    sigma: float | None = None,
    rng: np.random.Generator | None = None,
    *,
    sampling: str = "farthest",
    rcond: float = 1e-6,
) -> NystromResult:
    """Approximate spectral embedding of the faces from landmark distances only.

    Parameters
    ----------
    graph : (n, n) sparse
        Symmetric, connected dual graph with non-negative edge lengths, e.g.
        ``dual_graph(mesh).adjacency(dual_graph(mesh).katz_tal_weights(delta, eta))``.
    k : int
        Number of eigenvectors, ``1 <= k <= n_landmarks``.
    n_landmarks : int
        Number of landmark faces ``m``; memory is about ``8 n m`` bytes.
    kernel : {"literal", "gaussian", "laplace"} or callable
        Affinity of a distance (see :func:`kernel_function`).
    sigma : float, optional
        Kernel width; default an estimate of the mean distance over all face
        pairs, the dense path's choice (:func:`mean_distance_estimate`).
    rng : numpy.random.Generator
        Chooses the landmarks; a fixed seed gives identical results.
    sampling : {"farthest", "uniform"}
        Landmark choice (see :func:`landmark_distances`).
    rcond : float
        Eigenvalues of the landmark blocks below ``rcond`` times the largest
        are dropped from the pseudo-inverses.

    Returns
    -------
    NystromResult
    """
    if rng is None:
        raise MeshsegError("pass rng=numpy.random.default_rng(seed) to choose landmarks")
    graph = sp.csr_matrix(graph)
    n = graph.shape[0]
    if graph.shape != (n, n) or n == 0:
        raise MeshsegError(f"graph must be a non-empty square matrix, got {graph.shape}")
    if not (isinstance(n_landmarks, int | np.integer) and n_landmarks >= 1):
        raise MeshsegError(f"n_landmarks must be a positive integer, got {n_landmarks!r}")
    m = min(int(n_landmarks), n)
    if not (isinstance(k, int | np.integer) and 1 <= k <= m):
        raise MeshsegError(
            f"k must be an integer from 1 to the number of landmarks ({m}), got {k!r}"
        )
    if sigma is not None and not (np.isfinite(sigma) and sigma > 0):
        raise MeshsegError(f"sigma must be a positive number or None, got {sigma!r}")
    if not 0 < rcond < 1:
        raise MeshsegError(f"rcond must be in (0, 1), got {rcond!r}")
    affinity = kernel_function(kernel)

    landmarks, rows = landmark_distances(graph, m, rng, sampling)
    if sigma is None:
        sigma = mean_distance_estimate(rows)
        if not sigma > 0:
            sigma = 1.0  # every distance is zero
    # rows: (m, n) float32, C^T; converted in place block by block
    for start in range(0, n, _BLOCK):
        rows[:, start : start + _BLOCK] = affinity(rows[:, start : start + _BLOCK], sigma)

    # 1. degrees of the approximated W
    landmark_affinity = rows[:, landmarks].astype(np.float64)  # A, (m, m)
    values, vectors = _pinv_factor(landmark_affinity, rcond)
    row_sums = rows.sum(axis=1, dtype=np.float64)  # C^T 1, (m,)
    coef = vectors @ ((vectors.T @ row_sums) / values)  # A^+ C^T 1
    degree = _rows_t_dot(rows, coef)  # C A^+ C^T 1, (n,)
    floor = 1e-12 * max(float(degree.max()), 1e-300)
    low = degree <= floor
    if low.any():
        logger.warning(
            "nystrom: %d approximate degrees were not positive; raise n_landmarks", int(low.sum())
        )
        degree = np.maximum(degree, floor)
    inv_sqrt = 1.0 / np.sqrt(degree)

    # 2. normalize both sides: C_hat^T = D_L^-1/2 C^T D^-1/2
    for start in range(0, n, _BLOCK):
        rows[:, start : start + _BLOCK] *= inv_sqrt[start : start + _BLOCK].astype(np.float32)
    rows *= inv_sqrt[landmarks].astype(np.float32)[:, None]

    # 3. N ~ G G^T with G = C_hat U S^-1/2; eigenvectors from G^T G = P L P^T
    values, vectors = _pinv_factor(rows[:, landmarks].astype(np.float64), rcond)
    rank = len(values)
    if rank < k:
        raise MeshsegError(
            f"the landmark block has rank {rank} < k = {k}; use more landmarks or a wider kernel"
        )
    half = vectors / np.sqrt(values)  # U S^-1/2, (m, r)
    small = half.T @ _gram(rows) @ half  # G^T G, (r, r)
    lam, p = np.linalg.eigh(0.5 * (small + small.T))
    order = np.argsort(lam)[::-1][:k]
    lam, p = lam[order], p[:, order]
    lam = np.maximum(lam, 1e-300)
    project = half @ (p / np.sqrt(lam))  # (m, k)
    eigvecs = _rows_t_dot(rows, project)  # (n, k)

    # 4. deterministic signs, rows on the unit sphere
    eigvecs = deterministic_signs(eigvecs)
    embedding = normalize_rows(eigvecs)
    logger.debug(
        "nystrom: n=%d, %d landmarks (%s), rank %d, sigma %.4g, eigenvalues %s",
        n,
        m,
        sampling,
        rank,
        sigma,
        np.round(lam, 4),
    )
    return NystromResult(embedding, lam, eigvecs, landmarks, float(sigma), rank, landmark_affinity)
