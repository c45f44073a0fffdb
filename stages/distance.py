"""Distance stage: Katz & Tal face-to-face distances, all pairs, as a dense matrix.

The algorithm (separator-based all-pairs shortest paths over the dual graph,
forked over worker processes) is :mod:`meshseg.algorithms.shortest_paths`;
this module holds the stage and the dense path's face budget.
"""

from __future__ import annotations

import numpy as np

from meshseg.algorithms.katz_tal import DELTA, ETA
from meshseg.algorithms.shortest_paths import face_distance_matrix
from meshseg.errors import StageError
from meshseg.pipeline.params import Param
from meshseg.pipeline.stage import COMPONENT_SCOPE, Stage, StageCost
from meshseg.pipeline.state import State

#: Peak bytes per face pair of the dense path: distances, affinity and the
#: normalized matrix in float32, and the eigensolver's float64 copy.
DENSE_BYTES_PER_PAIR = 20


def dense_bytes(n_faces: int, matrices: int = 1) -> int:
    """Bytes of ``matrices`` dense (n, n) float32 matrices."""
    return 4 * n_faces * n_faces * matrices


def check_face_budget(n_faces: int, max_faces: int) -> None:
    """Stop with advice when a dense n x n path would exceed the face budget.

    Raises
    ------
    StageError
        Naming the face count, the budget and what to change.
    """
    if n_faces > max_faces:
        gigabytes = dense_bytes(n_faces) / 1e9
        raise StageError(
            f"the working mesh has {n_faces} faces, above max_faces={max_faces} (each dense "
            f"face-by-face matrix would take {gigabytes:.1f} GB); add a 'simplify' stage "
            "before it or lower its target_faces, use the large-mesh config (-c large), or "
            "raise distance.max_faces if you have the memory"
        )


class DistanceStage(Stage):
    """Katz & Tal face distances: all-pairs shortest paths over the dual graph."""

    scope = COMPONENT_SCOPE
    provides = ("distances",)
    params = {
        "delta": Param(
            float,
            DELTA,
            "weight of geodesic against angular distance (paper: 0.01-0.05)",
            low=0.0,
            high=1.0,
        ),
        "eta": Param(
            float,
            ETA,
            "factor on convex edges' angular distance (paper: 0.1-0.2)",
            low=0.0,
            high=1.0,
            low_open=True,
        ),
        "n_jobs": Param(
            int,
            "auto",
            "worker processes for the shortest paths ('auto': by mesh size, one process when "
            "this one holds over 8x the distance matrix)",
            low=1,
            high=256,
            literals=("auto",),
        ),
        "max_faces": Param(
            int,
            12000,
            "face budget of the dense path (memory grows as faces^2)",
            low=1,
        ),
        "thickness": Param(
            float,
            0.0,
            "weight of the change of thickness (shape diameter) between adjacent faces, "
            "added to their distance; 0 is Katz & Tal's distance",
            low=0.0,
        ),
    }

    @classmethod
    def cost(cls, values, faces: int) -> StageCost:
        """The dense path's matrices (:data:`DENSE_BYTES_PER_PAIR` per face pair).

        Nothing above ``max_faces``: such a mesh is refused at once.
        """
        if faces > int(values["max_faces"]):
            return StageCost(faces)
        return StageCost(
            faces,
            DENSE_BYTES_PER_PAIR * faces * faces,
            f"the dense face-by-face matrices of {faces} faces",
            "add a 'simplify' stage before it or lower its target_faces, or use the "
            "large-mesh config (-c large)",
        )

    def run(self, state: State) -> State:
        n = len(state.mesh.faces)
        check_face_budget(n, self.max_faces)  # the memory: cost(), checked by the runner
        n_jobs = None if self.n_jobs == "auto" else int(self.n_jobs)
        state.distances = face_distance_matrix(
            state.mesh,
            self.delta,
            self.eta,
            n_jobs=n_jobs,
            thickness=self.thickness,
            rng=state.rng,
            adjacency=state.adjacency_of(state.mesh),
        )
        state.notes["mean_distance"] = round(float(state.distances.mean(dtype=np.float64)), 6)
        return state
