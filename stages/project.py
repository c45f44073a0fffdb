"""The ``project`` stage: carry the working mesh's labels to every face of the full mesh.

The projection itself is :mod:`meshseg.algorithms.projection` (nearest
working face by centroid), the boundary refinement on the full mesh
:mod:`meshseg.algorithms.refine`. A merge tree (``state.tree``) is carried
too, its pieces nested in the refined parts, so every cut of it is made of
whole parts above the chosen count.
"""

from __future__ import annotations

import time

import numpy as np
import trimesh

from meshseg.algorithms.katz_tal import ETA
from meshseg.algorithms.parts import MergeTree
from meshseg.algorithms.projection import (
    nearest_face_labels,
    nearest_working_faces,
    pieces_within_parts,
    same_mesh,
)
from meshseg.algorithms.refine import PreparedMesh, prepare_refinement, refine_boundaries
from meshseg.mesh.geometry import dual_graph
from meshseg.pipeline.memo import FullCompute, FullMeshMemo, WorkingCompute
from meshseg.pipeline.params import Param
from meshseg.pipeline.stage import Stage
from meshseg.pipeline.state import State

#: Name of :func:`~meshseg.algorithms.refine.prepare_refinement` of the full mesh in
#: the full-mesh memo (:meth:`~meshseg.pipeline.state.State.full_mesh_data`).
REFINEMENT_DATA = "refinement"


def _refinement_of_memo(full: trimesh.Trimesh, memo: FullMeshMemo) -> PreparedMesh:
    """:func:`prepare_refinement` of the full mesh, on the adjacency the memo holds."""
    return prepare_refinement(full, dual_graph(full, memo.adjacency))


#: Name of :func:`nearest_working_faces` in the memo's working-mesh data
#: (:meth:`~meshseg.pipeline.state.State.working_mesh_data`).
NEAREST_DATA = "nearest-faces"


def _nearest_of_memo(working: trimesh.Trimesh, memo: FullMeshMemo) -> np.ndarray:
    """:func:`nearest_working_faces` of ``working`` and ``memo.mesh``, with centroids prepared."""
    prepared = memo.peek(REFINEMENT_DATA)
    centroids = prepared.centroids if prepared is not None else None
    return nearest_working_faces(working, memo.mesh, full_centroids=centroids)


# ---------------------------------------------------------------------------
# Stage


class ProjectStage(Stage):
    """Carry labels from the working mesh to every face of the full mesh."""

    requires = ("labels",)
    provides = ("labels",)
    restores_mesh = True
    params = {
        "refine": Param(
            str,
            "mincut",
            "boundary refinement on the full mesh: mincut (Katz & Tal style cut in a band "
            "around each boundary) or none",
            choices=("none", "mincut"),
        ),
        "band_width": Param(
            float,
            0.025,
            "half-width of the refinement band, as a fraction of sqrt(surface area)",
            low=0.0,
            high=1.0,
            low_open=True,
        ),
        "free_band": Param(
            float,
            2.0,
            "a boundary on no crease is cut again without the pull towards the projected "
            "boundary, in a band this many times as wide, so it slides to the shortest loop "
            "nearby (0: it stays where the first cut put it)",
            low=0.0,
            high=20.0,
        ),
        "crease_ratio": Param(
            float,
            0.1,
            "a cut whose cost per length is at most this fraction of its band's median edge "
            "cost lies on a crease and stays",
            low=0.0,
            high=1.0,
        ),
        "free_passes": Param(
            int, 3, "most re-cuts of one free boundary, each centred on the last", low=1, high=20
        ),
        "eta": Param(
            float,
            ETA,
            "convex-edge factor of the cut costs' angular distance",
            low=0.0,
            high=1.0,
            low_open=True,
        ),
    }

    def full_mesh_needs(self) -> dict[str, FullCompute]:
        # declared, so simplify computes it while its decimator runs
        return {REFINEMENT_DATA: _refinement_of_memo} if self.refine == "mincut" else {}

    def working_mesh_needs(self) -> dict[str, WorkingCompute]:
        # declared, so on a large input it runs beside the stages after simplify
        return {NEAREST_DATA: _nearest_of_memo}

    def run(self, state: State) -> State:
        working, full = state.mesh, state.full_mesh
        simplified = not same_mesh(working, full)
        refine = simplified and self.refine == "mincut"
        if refine:
            prepared = state.full_mesh_data(REFINEMENT_DATA, _refinement_of_memo)
        else:
            memo = state.full_mesh_memo
            prepared = memo.peek(REFINEMENT_DATA) if memo and memo.mesh is full else None
        nearest = None
        if simplified:
            nearest = state.working_mesh_data(NEAREST_DATA, _nearest_of_memo)
        labels = nearest_face_labels(working, state.labels, full, nearest=nearest)
        if refine:
            prepared.release_centroids()  # the nearest faces were their last reader
            tick = time.perf_counter()
            projected = labels
            labels = refine_boundaries(
                full,
                projected,
                self.band_width,
                self.eta,
                prepared=prepared,
                free_band=self.free_band or None,
                crease_ratio=self.crease_ratio,
                free_passes=self.free_passes,
            )
            state.notes["refine_seconds"] = round(time.perf_counter() - tick, 4)
            state.notes["refined_faces_changed"] = int((labels != projected).sum())
        tree = state.tree
        if simplified and tree is not None and len(tree.pieces) == len(working.faces):
            # the merge order, carried so that every piece nests in its refined part
            pieces = pieces_within_parts(
                working, tree.pieces, state.labels, full, labels, nearest=nearest
            )
            state.tree = MergeTree(pieces, tree.merges, tree.scores)
        state.notes["faces_out"] = len(full.faces)
        state.notes["projected"] = simplified
        state.mesh = full
        state.labels = labels
        return state
