"""Merge stage: over-segment, then merge pieces along concave creases and thickness changes.

Runs after ``kmeans`` on the working mesh. ``embed`` clusters into more
segments than anyone would draw (``embed: {k: 30}``); this stage merges the
adjacent pair with the least salient boundary (:mod:`meshseg.algorithms.parts`) until
``k`` parts remain, or, with ``k: auto``, until the next merge would remove
a boundary more salient than ``threshold``: a real crease, or a change of
thickness. The salience of every merge is reported, so the run shows how
clear-cut each part was, and the whole merge order is kept as ``state.tree``:
the run's result then gives the parts at any count at once
(:meth:`meshseg.pipeline.runner.Result.at`).
"""

from __future__ import annotations

import numpy as np

from meshseg.algorithms.parts import FORCED, automatic_threshold, connected_pieces, merge_tree
from meshseg.algorithms.thickness import DEFAULT_CONE, DEFAULT_RAYS, shape_diameter
from meshseg.algorithms.visibility import DEFAULT_SAMPLES, piece_visibility
from meshseg.mesh.geometry import dual_graph
from meshseg.pipeline.params import Param
from meshseg.pipeline.stage import Stage
from meshseg.pipeline.state import State


class MergeStage(Stage):
    """Merge an over-segmentation into parts, least salient boundary first (minima rule)."""

    requires = ("labels",)
    provides = ("labels", "k", "tree")
    segment_count_param = "k"
    params = {
        "k": Param(
            int,
            "auto",
            "number of parts to merge down to; 'auto': stop at the first boundary more "
            "salient than threshold",
            low=1,
            high=1000,
            literals=("auto",),
        ),
        "threshold": Param(
            float,
            4.0,
            "automatic k: merging stops before removing a boundary this salient (see "
            "meshseg.algorithms.parts: concavity over the mesh's mean, thickness ratio and cut "
            "terms, scaled down for small pieces)",
            low=0.0,
        ),
        "relative": Param(
            float,
            0.0,
            "automatic k: merging also goes on through boundaries less salient than this "
            "fraction of the mesh's most salient one (a mesh of sharp parts keeps only "
            "boundaries that stand out), up to threshold_max; 0 turns it off",
            low=0.0,
            high=1.0,
        ),
        "threshold_max": Param(
            float,
            8.0,
            "automatic k: the most the relative rule raises the threshold to",
            low=0.0,
        ),
        "thickness": Param(
            float,
            6.0,
            "weight of the two pieces' log thickness ratio (shape diameter) in the salience; "
            "0 leaves thickness out (and casts no rays)",
            low=0.0,
        ),
        "cut": Param(
            float,
            3.0,
            "weight of log(sqrt(smaller piece's area) / boundary length): parts that hang on "
            "a short cut (limbs) stay apart, slabs cut across a body merge",
            low=0.0,
        ),
        "visibility": Param(
            float,
            0.0,
            "weight of how much less the two pieces see each other through the inside than "
            "the less convex of them sees itself (shares of straight segments that stay "
            "inside): pieces convex together (two slabs of a leg) merge first, a part that "
            "hides from its neighbour (a finger on a palm) stays apart; 0 leaves it out (and "
            "casts no rays); the default config uses 16, with threshold 7.0",
            low=0.0,
        ),
        "visibility_samples": Param(
            int,
            DEFAULT_SAMPLES,
            "visibility: segments traced between every two pieces, and within each",
            low=1,
            high=4096,
        ),
        "size_area": Param(
            float,
            0.05,
            "salience of a boundary whose smaller piece has less than this fraction of the "
            "area is scaled by (fraction / size_area) ** size_power; 0 turns it off",
            low=0.0,
            high=1.0,
        ),
        "size_power": Param(float, 0.5, "exponent of that scaling", low=0.0),
        "size_count": Param(
            float,
            0.8,
            "once every boundary left is above threshold, with c parts left pieces under "
            "max(size_area, size_count / c) of the area count as small: the tree's coarser cuts "
            "(and --k below that count) keep the parts that are large for their count; the count "
            "at threshold and its labels do not change (where relative raises the automatic stop, "
            "it is taken on this order) (0 turns it off)",
            low=0.0,
        ),
        "min_area": Param(
            float,
            0.005,
            "pieces under this fraction of the surface area are merged first, whatever "
            "their boundary",
            low=0.0,
            high=1.0,
        ),
        "k_min": Param(int, 1, "automatic k: fewest parts", low=1, high=1000),
        "k_max": Param(int, 1000, "automatic k: most parts", low=1, high=1000),
        "rays": Param(int, DEFAULT_RAYS, "thickness: rays cast per face", low=1, high=256),
        "cone": Param(
            float,
            DEFAULT_CONE,
            "thickness: full opening angle of the cone of rays, in degrees",
            low=1.0,
            high=179.0,
        ),
    }

    @classmethod
    def check_values(cls, values) -> list[tuple[str, str]]:
        if values["k_min"] > values["k_max"]:
            return [("k_min", f"must not exceed k_max ({values['k_max']})")]
        return []

    def run(self, state: State) -> State:
        mesh = state.mesh
        graph = dual_graph(mesh, state.adjacency_of(mesh))
        thickness = None
        if self.thickness > 0:
            thickness = shape_diameter(mesh, self.rays, self.cone, rng=state.rng)
        visibility = None
        if self.visibility > 0:
            pieces = connected_pieces(graph.pairs, state.labels)
            visibility = piece_visibility(mesh, pieces, self.visibility_samples, rng=state.rng)
        tree = merge_tree(
            graph,
            np.asarray(mesh.area_faces, dtype=np.float64),
            state.labels,
            thickness,
            thickness_weight=self.thickness,
            min_area=self.min_area,
            size_area=self.size_area,
            size_power=self.size_power,
            cut_weight=self.cut,
            size_count=self.size_count,
            size_count_after=self.threshold,
            visibility=visibility,
            visibility_weight=self.visibility,
        )
        if self.k == "auto":
            threshold = automatic_threshold(tree, self.threshold, self.relative, self.threshold_max)
            state.notes["threshold"] = round(threshold, 4)
            count = tree.count_at(threshold, self.k_min, self.k_max)
        else:
            count = int(self.k)
        state.labels = tree.labels(count)
        state.tree = tree
        state.k = int(state.labels.max()) + 1 if len(state.labels) else 0
        state.notes["pieces"] = tree.n_pieces
        state.notes["k"] = state.k
        state.notes["salience"] = [None if s == FORCED else round(float(s), 4) for s in tree.scores]
        return state
