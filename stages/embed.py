"""Embed stage: leading eigenvectors of ``N = D^-1/2 W D^-1/2``, rows on the unit sphere.

Liu & Zhang, section 3.2, steps 2-4: normalize the affinity, compute its k
largest eigenvectors with ARPACK (never a dense full eigendecomposition,
which costs O(n^3)), and normalize each row of the eigenvector
matrix to unit length (not eigenvalue-scaled: the paper found scaling worse).

With ``k: auto`` the number of segments comes from the paper's heuristic: pick
representative faces in min-max order on the affinity matrix and stop where
the next one would sharply raise the maximum affinity to those already
chosen. The number of eigenvectors equals the number of segments.
"""

from __future__ import annotations

import numpy as np

from meshseg.algorithms.katz_tal import DELTA, ETA
from meshseg.algorithms.kernels import DISTANCE_POWER, KERNELS
from meshseg.algorithms.nystrom import SAMPLINGS, nystrom_embedding
from meshseg.algorithms.segment_count import allocate_segments
from meshseg.algorithms.shortest_paths import undirected_graph
from meshseg.algorithms.spectral import (
    ARPACK_TOL,
    auto_k_curve,
    choose_k,
    leading_eigenvectors,
    normalize_affinity,
    normalize_rows,
)
from meshseg.errors import StageError
from meshseg.mesh.geometry import dual_graph
from meshseg.pipeline.params import Param
from meshseg.pipeline.stage import COMPONENT_SCOPE, Stage, StageCost
from meshseg.pipeline.state import State

#: Peak bytes per (face, landmark) of the Nyström path: landmark distances and
#: affinities in float32, and float64 blocks of them.
NYSTROM_BYTES_PER_ENTRY = 12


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
        "tol": Param(
            float,
            ARPACK_TOL,
            "dense: ARPACK's relative tolerance on the eigenpairs (0: machine precision); "
            "looser is faster",
            low=0.0,
            high=0.5,
        ),
        "landmarks": Param(int, 400, "nystrom: number of landmark faces", low=2, high=20000),
        "sampling": Param(str, "farthest", "nystrom: landmark choice", choices=SAMPLINGS),
        "delta": Param(
            float, None, f"nystrom only: distance's delta (default {DELTA})", low=0.0, high=1.0
        ),
        "eta": Param(
            float,
            None,
            f"nystrom only: distance's eta (default {ETA})",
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

    @classmethod
    def cost(cls, values, faces: int) -> StageCost:
        """Nyström's (faces, landmarks) blocks (:data:`NYSTROM_BYTES_PER_ENTRY` per entry).

        The dense method's matrices are the distance stage's cost.
        """
        if values.get("method") != "nystrom":
            return StageCost(faces)
        landmarks = min(int(values["landmarks"]), faces)
        return StageCost(
            faces,
            NYSTROM_BYTES_PER_ENTRY * faces * landmarks,
            f"the Nyström embedding of {faces} faces with {landmarks} landmarks",
            "lower embed.landmarks, or add a 'simplify' stage before it",
        )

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
            values, vectors = leading_eigenvectors(matrix, k, state.rng, self.tol)
            state.embedding = normalize_rows(vectors)
            state.eigenvalues = values
            state.notes["eigenvalues"] = [round(float(v), 6) for v in values]
        state.affinity = None
        state.notes["k"] = k
        return state

    def _run_nystrom(self, state: State) -> State:
        mesh = state.mesh
        n = len(mesh.faces)
        delta = DELTA if self.delta is None else self.delta
        eta = ETA if self.eta is None else self.eta
        kernel = "laplace" if self.kernel is None else self.kernel
        landmarks = min(self.landmarks, n)
        k = self._target_k(state, n)
        if n <= 2 or (k is not None and k == 1):
            state.k = 1
            state.embedding = np.ones((n, 1))
            state.eigenvalues = np.ones(1)
            state.notes["k"] = 1
            return state
        dual = dual_graph(mesh, state.adjacency_of(mesh))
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
