"""The ``cut_faces`` stage: boundaries cut through the faces along a smooth curve.

Put it last in a config. The segmentation stays what it was, one label per
input face in the ``.seg``. Once the run's labels are final, the input mesh
is copied with the faces its boundaries cross cut along the smoothed
boundaries (:mod:`meshseg.algorithms.smooth_cut`) and written with the run:

- ``<stem>.cut.ply``: colored like ``<stem>.ply``;
- ``<stem>.cut.glb`` as well, with ``glb: true``: one node per part, like
  ``--export glb``.

This is Liu & Zhang's proposal for future work (section 5): boundaries that
are smooth and not tied to the mesh's edges.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from meshseg.algorithms.smooth_cut import smooth_cut
from meshseg.pipeline.params import Param
from meshseg.pipeline.stage import Stage
from meshseg.pipeline.state import LabelledMesh, State

#: Name of the output: written as ``<stem>.cut.ply`` (and ``<stem>.cut.glb``).
CUT_OUTPUT = "cut"


@dataclass(frozen=True)
class CutMesh:
    """Makes the ``cut`` output from the input mesh and the run's final labels (picklable)."""

    iterations: int
    step: float
    formats: tuple[str, ...]

    def __call__(self, mesh: trimesh.Trimesh, labels: np.ndarray) -> LabelledMesh:
        cut = smooth_cut(mesh.vertices, mesh.faces, labels, self.iterations, self.step)
        return LabelledMesh(cut.vertices, cut.faces, cut.labels, self.formats)


class CutFacesStage(Stage):
    """Write a copy of the input mesh, its faces cut along smooth boundaries, as <stem>.cut.ply."""

    requires = ("labels",)
    provides = ()
    params = {
        "iterations": Param(
            int,
            4,
            "smoothing passes over the vertices near the boundaries: more makes the cut "
            "smoother and lets it stray further from the faces' boundary (0: through the "
            "middle of the faces beside it)",
            low=0,
            high=100,
        ),
        "step": Param(
            float,
            0.5,
            "how far each pass moves a vertex's label scores towards its neighbours' mean",
            low=0.0,
            high=1.0,
            low_open=True,
        ),
        "glb": Param(bool, False, "also write <stem>.cut.glb, the cut parts as glTF nodes"),
    }

    def run(self, state: State) -> State:
        formats = ("ply", "glb") if self.glb else ("ply",)
        state.outputs.mesh(CUT_OUTPUT, CutMesh(self.iterations, self.step, formats))
        return state
