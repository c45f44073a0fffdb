"""Seed stage: the min-max rule picks K-means starting points.

Liu & Zhang pick the two embedded points with the smallest association
``Q = V V^T`` (the pair furthest apart on the unit sphere), then repeatedly the
point whose maximum association with those already chosen is smallest.
"""

from __future__ import annotations

from meshseg.algorithms.spectral import minmax_seeds
from meshseg.pipeline.params import Param
from meshseg.pipeline.stage import COMPONENT_SCOPE, Stage
from meshseg.pipeline.state import State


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
