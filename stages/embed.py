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

from meshseg.algorithms.nystrom import SAMPLINGS, nystrom_embedding
from meshseg.errors import StageError
from meshseg.mesh.geometry import dual_graph
from meshseg.pipeline.params import Param
from meshseg.pipeline.stage import COMPONENT_SCOPE, Stage
from meshseg.pipeline.state import State
from meshseg.resources import check_memory

from .affinity import DISTANCE_POWER, KERNELS
from .distance import undirected_graph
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


#: Peak bytes per (face, landmark) of the Nyström path: landmark distances and
#: affinities in float32, and float64 blocks of them.
NYSTROM_BYTES_PER_ENTRY = 12


def allocate_segments(k: int, fractions: np.ndarray) -> np.ndarray:
    """Split ``k`` segments among components in proportion to their area.

    Each component gets its share ``k * fraction`` rounded by largest
    remainder, and at least one segment (so the total exceeds ``k`` only
    when there are more components than ``k``).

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
    raw = np.asarray(fractions, dtype=np.float64) * k
    alloc = np.maximum(np.floor(raw).astype(np.int64), 1)
    remainder = raw - np.floor(raw)
    order = np.lexsort((np.arange(count), -remainder))
    i = 0
    while alloc.sum() < k:
        alloc[order[i % count]] += 1
        i += 1
    for j in order[::-1]:
        while alloc.sum() > k and alloc[j] > 1:
            alloc[j] -= 1
    return alloc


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
    segment_count_param = "k"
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
            3.0,
            "automatic k with k_min 1: smallest ratio between the distances (from -log of "
            "the max affinity) of consecutive min-max representatives that counts as a part "
            "boundary; below it the mesh is one part",
            low=1.0,
        ),
        "method": Param(
            str,
            "dense",
            "dense: the paper's n x n matrices (after distance and affinity stages); "
            "nystrom: landmark approximation from the mesh alone, memory n x landmarks",
            choices=("dense", "nystrom"),
        ),
        "landmarks": Param(int, 400, "nystrom: number of landmark faces", low=2, high=20000),
        "sampling": Param(str, "farthest", "nystrom: landmark choice", choices=SAMPLINGS),
        "delta": Param(
            float, None, "nystrom only: distance's delta (default 0.03)", low=0.0, high=1.0
        ),
        "eta": Param(
            float,
            None,
            "nystrom only: distance's eta (default 0.15)",
            low=0.0,
            high=1.0,
            low_open=True,
        ),
        "kernel": Param(
            str, None, "nystrom only: affinity kernel (default laplace)", choices=KERNELS
        ),
    }

    @classmethod
    def requirements(cls, values) -> tuple[str, ...]:
        # the automatic k compares rises on the distance scale, so it needs the
        # affinity's kernel shape: the declared field distance_power
        if values.get("method") == "nystrom":
            return ()
        auto = values.get("k", cls.params["k"].default) == "auto"
        return (*cls.requires, "distance_power") if auto else cls.requires


    @classmethod
    def check_values(cls, values) -> list[tuple[str, str]]:
        problems = []
        if values["method"] == "dense":
            for name in ("delta", "eta", "kernel"):
                if values[name] is not None:
                    problems.append(
                        (
                            name,
                            "is only used with method: nystrom; with the dense method set it "
                            f"on the {'affinity' if name == 'kernel' else 'distance'} stage",
                        )
                    )
        if values["k_min"] > values["k_max"]:
            problems.append(("k_min", f"must not exceed k_max ({values['k_max']})"))
        return problems

    def _target_k(self, state: State, n: int) -> int | None:
        """The fixed k for this component, or None for automatic."""
        if self.k == "auto":
            return None
        k = int(self.k)
        if state.component is not None and state.component.count > 1:
            k = int(allocate_segments(k, state.component.area_fractions)[state.component.index])
        return max(1, min(k, n))

    def _auto_k(self, state: State, affinity: np.ndarray, power: float) -> int:
        curve = auto_k_curve(affinity, self.k_max)
        k, ratios = choose_k(curve, self.jump, self.k_min, power)
        state.notes["k_auto"] = k
        state.notes["affinity_curve"] = [round(float(v), 6) for v in curve[1:]]
        state.notes["jump_ratios"] = [round(float(v), 4) for v in ratios]
        return k

    def run(self, state: State) -> State:
        if self.method == "nystrom":
            return self._run_nystrom(state)
        affinity = state.affinity
        if affinity is None:
            raise StageError("no affinity matrix to embed; add an 'affinity' stage first")
        n = affinity.shape[0]
        k = self._target_k(state, n)
        if k is None:
            power = state.distance_power
            if power is None:
                raise StageError(
                    "k: auto needs state.distance_power (how -log W grows with distance); "
                    "the stage that provides the affinity must provide it too"
                )
            k = min(self._auto_k(state, affinity, power), n)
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

    def _run_nystrom(self, state: State) -> State:
        mesh = state.mesh
        n = len(mesh.faces)
        delta = 0.03 if self.delta is None else self.delta
        eta = 0.15 if self.eta is None else self.eta
        kernel = "laplace" if self.kernel is None else self.kernel
        landmarks = min(self.landmarks, n)
        k = self._target_k(state, n)
        if n <= 2 or (k is not None and k == 1):
            state.k = 1
            state.embedding = np.ones((n, 1))
            state.eigenvalues = np.ones(1)
            state.notes["k"] = 1
            return state
        check_memory(
            NYSTROM_BYTES_PER_ENTRY * n * landmarks,
            f"the Nyström embedding of {n} faces with {landmarks} landmarks",
            "lower embed.landmarks, or add a 'simplify' stage before it",
        )
        dual = dual_graph(mesh)
        graph = undirected_graph(dual.adjacency(dual.katz_tal_weights(delta, eta)))
        wanted = min(k if k is not None else self.k_max, landmarks)
        result = nystrom_embedding(
            graph, wanted, landmarks, kernel, rng=state.rng, sampling=self.sampling
        )
        if k is None:
            k = max(
                1,
                min(self._auto_k(state, result.landmark_affinity, DISTANCE_POWER[kernel]), wanted),
            )
        state.k = k
        if k == 1:
            state.embedding = np.ones((n, 1))
            state.eigenvalues = np.ones(1)
        else:
            state.embedding = normalize_rows(result.vectors[:, :k])
            state.eigenvalues = result.eigenvalues[:k]
            state.notes["eigenvalues"] = [round(float(v), 6) for v in result.eigenvalues[:k]]
        state.notes["k"] = k
        state.notes["landmarks"] = len(result.landmarks)
        state.notes["sigma"] = round(result.sigma, 6)
        return state
