"""Merging an over-segmentation along creases and thickness changes (meshseg.algorithms.parts)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from meshseg.algorithms.parts import FORCED, concavity, connected_pieces, merge_tree
from meshseg.algorithms.thickness import shape_diameter
from meshseg.errors import LabelError, StageError
from meshseg.evaluation.metrics import rand_index_error
from meshseg.mesh.geometry import dual_graph

from shapes import bead_chain, body_with_limbs


def _slabs(mesh: trimesh.Trimesh, truth: np.ndarray, per_part: int) -> np.ndarray:
    """Cut every true part into ``per_part`` slabs by the x coordinate (an over-segmentation)."""
    x = mesh.triangles_center[:, 0]
    labels = np.zeros(len(truth), dtype=np.int64)
    for part in np.unique(truth):
        inside = truth == part
        edges = np.quantile(x[inside], np.linspace(0, 1, per_part + 1)[1:-1])
        labels[inside] = part * per_part + np.searchsorted(edges, x[inside])
    return labels


def test_connected_pieces_split_a_label_in_two_places() -> None:
    mesh, truth = bead_chain(target_faces=900)
    graph = dual_graph(mesh)
    outer = np.where(truth == 1, 0, 1)  # the two end balls share a label but do not touch
    pieces = connected_pieces(graph.pairs, outer)
    assert len(np.unique(pieces)) == 3
    assert rand_index_error(pieces, truth) == 0.0
    assert pieces[0] == 0  # numbered by their smallest face


def test_concavity_is_zero_on_a_convex_shape_and_positive_at_creases() -> None:
    sphere = trimesh.creation.icosphere(subdivisions=3)
    assert concavity(dual_graph(sphere)).max() < 1e-6
    mesh, truth = body_with_limbs(4, 1500)
    graph = dual_graph(mesh)
    kappa = concavity(graph)
    crease = truth[graph.pairs[:, 0]] != truth[graph.pairs[:, 1]]
    assert kappa[crease].mean() > 5 * kappa[~crease].mean()


def test_slabs_of_one_part_merge_before_the_creases() -> None:
    mesh, truth = body_with_limbs(4, 2000)
    graph = dual_graph(mesh)
    over = _slabs(mesh, truth, 3)
    tree = merge_tree(graph, mesh.area_faces, over, min_area=0.0)
    assert tree.n_pieces >= 15
    assert tree.min_count == 1
    five = tree.labels(5)
    assert rand_index_error(five, truth) == 0.0
    # every merge inside a part is less salient than every merge across a crease
    inner = tree.scores[: tree.n_pieces - 5]
    across = tree.scores[tree.n_pieces - 5 :]
    assert inner.max() < across.min()
    assert tree.count_at(0.5 * (inner.max() + across.min())) == 5


def test_thickness_separates_a_limb_that_joins_without_a_crease() -> None:
    mesh, truth = body_with_limbs(2, 2000, limb_radius=0.25)
    graph = dual_graph(mesh)
    over = _slabs(mesh, truth, 2)
    sdf = shape_diameter(mesh)
    plain = merge_tree(graph, mesh.area_faces, over, min_area=0.0)
    thick = merge_tree(graph, mesh.area_faces, over, sdf, thickness_weight=2.0, min_area=0.0)
    # the crease-free slab boundaries inside the thin limbs gain nothing, the
    # boundaries between body and limb gain the log thickness ratio (about 1.4)
    gain = thick.scores[-2:].min() - plain.scores[-2:].min()
    assert gain > 2.0
    assert rand_index_error(thick.labels(3), truth) == 0.0


def test_small_pieces_merge_first_and_are_marked_forced() -> None:
    mesh, truth = body_with_limbs(4, 2000)
    graph = dual_graph(mesh)
    over = truth.copy()
    first = np.flatnonzero(truth == 0)[0]  # a body face and its neighbours as a piece
    touching = graph.pairs[(graph.pairs == first).any(axis=1)].ravel()
    over[touching] = 99
    assert len(np.unique(connected_pieces(graph.pairs, over))) == 6
    tree = merge_tree(graph, mesh.area_faces, over, min_area=0.01)
    assert tree.scores[0] == FORCED
    assert np.all(tree.scores[1:] > FORCED)
    assert rand_index_error(tree.labels(5), truth) == 0.0
    # a forced merge never stops automatic k
    assert tree.count_at(-1.0) == tree.n_pieces - 1


def test_count_at_respects_its_bounds() -> None:
    mesh, truth = body_with_limbs(4, 1500)
    tree = merge_tree(dual_graph(mesh), mesh.area_faces, _slabs(mesh, truth, 2), min_area=0.0)
    assert tree.count_at(np.inf) == 1
    assert tree.count_at(np.inf, k_min=3) == 3
    assert tree.count_at(-np.inf, k_max=7) == 7
    assert tree.labels(10**6).max() + 1 == tree.n_pieces


def test_merge_tree_checks_its_inputs() -> None:
    mesh, truth = body_with_limbs(2, 800)
    graph = dual_graph(mesh)
    with pytest.raises(LabelError, match="labels but the dual graph has"):
        merge_tree(graph, mesh.area_faces, truth[:-1])
    with pytest.raises(StageError, match="thickness"):
        merge_tree(graph, mesh.area_faces, truth, thickness_weight=1.0)


def test_automatic_threshold_rises_with_the_most_salient_boundary_within_its_bounds() -> None:
    from meshseg.algorithms.parts import MergeTree, automatic_threshold

    def tree(scores):
        merges = np.array([[0, i + 1] for i in range(len(scores))])
        return MergeTree(np.arange(len(scores) + 1), merges, np.array(scores, dtype=float))

    sharp = tree([FORCED, 1.0, 5.0, 30.0])  # a mesh whose parts meet at sharp creases
    assert automatic_threshold(sharp, 4.0) == 4.0  # relative 0: the threshold alone
    assert automatic_threshold(sharp, 4.0, 0.25, 8.0) == 7.5  # a quarter of 30
    assert automatic_threshold(sharp, 4.0, 0.5, 8.0) == 8.0  # no higher than threshold_max
    soft = tree([FORCED, 1.0, 5.0, 6.0])
    assert automatic_threshold(soft, 4.0, 0.25, 8.0) == 4.0  # never below the threshold
    assert automatic_threshold(tree([FORCED]), 4.0, 0.25, 8.0) == 4.0  # forced merges only
    # the count follows: on the sharp mesh the boundary of salience 5 is merged too
    assert sharp.count_at(4.0) == 3 and sharp.count_at(7.5) == 2


def test_the_merge_stage_reports_the_threshold_it_used() -> None:
    from meshseg.testing import run_stage

    mesh, _ = body_with_limbs(4, 3000)
    plain = run_stage("merge", mesh)
    raised = run_stage("merge", mesh, relative=1.0, threshold_max=1000.0)
    assert plain.notes["threshold"] == 4.0
    top = max(s for s in plain.notes["salience"] if s is not None)
    assert raised.notes["threshold"] == pytest.approx(top, abs=1e-3)
    assert raised.k == 1 < plain.k  # with the threshold at the top salience no boundary stays
