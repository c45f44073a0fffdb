"""Affinity stage: face-to-face distances to a Gaussian affinity matrix ``W``.

The kernels ("literal" as printed in the paper, and the scale-free "gaussian"
and "laplace") are :mod:`meshseg.algorithms.kernels`.
"""

from __future__ import annotations

from meshseg.algorithms.kernels import DISTANCE_POWER, KERNELS, affinity_matrix
from meshseg.errors import StageError
from meshseg.pipeline.params import Param
from meshseg.pipeline.stage import COMPONENT_SCOPE, Stage
from meshseg.pipeline.state import State


class AffinityStage(Stage):
    """Gaussian affinity W from face distances (Liu & Zhang, section 3.1)."""

    scope = COMPONENT_SCOPE
    requires = ("distances",)
    provides = ("affinity", "distance_power")
    params = {
        "kernel": Param(
            str,
            "laplace",
            "literal: exp(-d/(2s^2)) as printed in the paper; gaussian: exp(-d^2/(2s^2)); "
            "laplace: exp(-d/s)",
            choices=KERNELS,
        ),
        "sigma": Param(
            float,
            "mean",
            "kernel width s; 'mean' = the mean of all pairwise distances (the paper's choice)",
            low=0.0,
            low_open=True,
            literals=("mean",),
        ),
    }

    def run(self, state: State) -> State:
        distances = state.distances
        if distances is None:
            raise StageError("no distances to turn into affinities; add a 'distance' stage first")
        sigma = None if self.sigma == "mean" else float(self.sigma)
        # in place: the distances become the affinity (one n x n matrix, not two)
        state.affinity, used = affinity_matrix(distances, self.kernel, sigma, out=distances)
        state.distance_power = DISTANCE_POWER[self.kernel]
        state.distances = None
        state.notes["sigma"] = round(used, 6)
        return state
