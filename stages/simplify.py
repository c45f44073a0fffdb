"""The ``simplify`` stage: decimate the working mesh to a target face count.

The decimation itself (backends, the two-step path, the component check and
the retries) is :func:`meshseg.algorithms.decimation.simplify_mesh`.
"""

from __future__ import annotations

from meshseg.algorithms.decimation import BACKENDS, simplify_mesh
from meshseg.pipeline.params import Param
from meshseg.pipeline.stage import Stage, StageCost
from meshseg.pipeline.state import State


class SimplifyStage(Stage):
    """Quadric edge-collapse decimation of the working mesh to a target face count."""

    replaces_mesh = True
    params = {
        "target_faces": Param(
            int, 4000, "face count to reach; a mesh already under it passes untouched", low=4
        ),
        "backend": Param(
            str,
            "fast-simplification",
            "decimator: fast-simplification (fast) or pymeshlab (best triangles, far slower)",
            choices=BACKENDS,
        ),
        "agg": Param(
            float,
            5.0,
            "fast-simplification aggressiveness (its default 7 leaves duplicate faces)",
            low=0.0,
            high=10.0,
        ),
        "prestep": Param(
            float,
            None,
            "two-step decimation: an input above prestep_faces faces is first decimated to "
            "prestep x target_faces (halves the time at 800k faces; null: off)",
            low=1.0,
            low_open=True,
        ),
        "prestep_faces": Param(int, 200_000, "inputs above this many faces get the prestep", low=1),
        "prestep_backend": Param(
            str,
            None,
            "decimator of the prestep (null: backend); meshoptimizer is the faster "
            "(docs/performance.md)",
            choices=("fast-simplification", "meshoptimizer"),
        ),
        "prestep_sloppy": Param(
            float,
            None,
            "meshoptimizer prestep: an input above prestep_sloppy x the prestep's faces is "
            "first grid-clustered to that many (null: off)",
            low=1.0,
            low_open=True,
        ),
    }

    @classmethod
    def cost(cls, values, faces: int) -> StageCost:
        """The working mesh shrinks to ``target_faces`` (decimation needs no large array)."""
        return StageCost(min(faces, int(values["target_faces"])))

    def run(self, state: State) -> State:
        faces_in = len(state.mesh.faces)
        beside = None
        memo = state.full_mesh_memo
        if state.mesh is state.full_mesh and memo is not None and memo.mesh is state.full_mesh:
            # full-mesh data later stages declared (project's refinement arrays),
            # computed here while the decimator runs in another process
            beside = memo.prefetch if memo.wanted else None

        prestep = self.prestep if faces_in > self.prestep_faces else None
        state.mesh = simplify_mesh(
            state.mesh,
            self.target_faces,
            self.backend,
            self.agg,
            beside=beside,
            prestep=prestep,
            prestep_backend=self.prestep_backend,
            prestep_sloppy=self.prestep_sloppy,
            adjacency=state.adjacency_of(state.mesh),
        )
        state.notes["prestep"] = prestep
        state.notes["faces_out"] = len(state.mesh.faces)
        state.notes["simplified"] = len(state.mesh.faces) < faces_in
        return state
