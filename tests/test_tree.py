"""The merge tree of a run: the parts at every count, cut at once (``Result.at``).

The ``merge`` stage keeps its whole merge order (``state.tree``); ``project``
carries it to the full mesh with every piece inside its refined part. So a
cut at the run's own count is the run's labels, coarser cuts are unions of
them, and every cut is nested in the next finer one.
"""

from __future__ import annotations

import logging

import numpy as np
import pytest
import trimesh

import meshseg
from meshseg.algorithms.projection import pieces_within_parts
from meshseg.errors import StageError

from shapes import body_with_limbs


def nested(fine: np.ndarray, coarse: np.ndarray) -> bool:
    """Whether every part of ``fine`` lies inside one part of ``coarse``."""
    pairs = np.unique(np.stack([fine, coarse], axis=1), axis=0)
    return len(np.unique(pairs[:, 0])) == len(pairs)


@pytest.fixture(scope="module")
def simplified_run() -> meshseg.Result:
    """The default on a mesh above the 4000-face working size: simplified, projected, refined."""
    mesh, _ = body_with_limbs(6, 9000)
    return meshseg.segment(mesh)


def test_the_cut_at_the_runs_count_is_the_runs_labels(simplified_run) -> None:
    result = simplified_run
    assert result.report["stages"][0]["notes"]["faces_out"] < len(result.mesh.faces)
    assert result.tree is not None and result.tree.n_pieces == 30
    assert np.array_equal(result.at(result.k), result.labels)


def test_every_cut_has_its_count_and_nests_in_the_next_finer_one(simplified_run) -> None:
    tree = simplified_run.tree
    previous = None
    for count in range(tree.min_count, tree.n_pieces + 1):
        labels = simplified_run.at(count)
        assert labels.max() + 1 == count and len(labels) == len(simplified_run.mesh.faces)
        if previous is not None:
            assert nested(labels, previous), count
        previous = labels


def test_coarser_cuts_are_unions_of_the_runs_refined_parts(simplified_run) -> None:
    result = simplified_run
    for count in range(1, result.k):
        assert nested(result.labels, result.at(count)), count


def test_a_count_beyond_the_tree_gives_its_finest_cut_and_says_so(simplified_run, caplog) -> None:
    tree = simplified_run.tree
    with caplog.at_level(logging.WARNING, logger="meshseg"):
        finest = simplified_run.at(tree.n_pieces + 7)
    assert np.array_equal(finest, simplified_run.at(tree.n_pieces))
    assert f"{tree.n_pieces + 7} asked for" in caplog.text and "finest" in caplog.text
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="meshseg"):
        simplified_run.at(tree.n_pieces + 7, quiet=True)
    assert caplog.text == ""


def test_a_fixed_k_run_cuts_the_same_tree(simplified_run) -> None:
    mesh = simplified_run.mesh
    fixed = meshseg.segment(mesh, k=3)
    assert fixed.k == 3
    assert np.array_equal(fixed.at(3), fixed.labels)
    # the same seed gives the same tree: its cut at 3 is the automatic run's
    assert np.array_equal(simplified_run.at(3), fixed.labels)


def test_a_pipeline_without_merge_has_no_tree_and_says_what_to_do() -> None:
    mesh, _ = body_with_limbs(4, 1200)
    result = meshseg.segment(mesh, "paper")
    assert result.tree is None
    with pytest.raises(StageError, match=r"no merge tree.*'merge'"):
        result.at(3)


def test_pieces_within_parts_keeps_every_piece_inside_its_part() -> None:
    working = trimesh.creation.icosphere(2)
    full = trimesh.creation.icosphere(3)
    x = working.triangles_center[:, 0]
    pieces = np.digitize(x, [-0.5, 0.0, 0.5])  # four slabs
    parts = (pieces >= 2).astype(np.int64)  # two halves
    # the full mesh's halves meet at x = 0.1 instead of 0: refinement moved the boundary
    full_parts = (full.triangles_center[:, 0] > 0.1).astype(np.int64)
    carried = pieces_within_parts(working, pieces, parts, full, full_parts)
    assert nested(carried, full_parts)
    # far from every boundary each face keeps the plain nearest piece
    x_full = full.triangles_center[:, 0]
    far = np.all([np.abs(x_full - b) > 0.15 for b in (-0.5, 0.0, 0.1, 0.5)], axis=0)
    expected = np.digitize(x_full, [-0.5, 0.0, 0.5])
    assert np.array_equal(carried[far], expected[far])
    # faces between 0 and 0.1 belong to part 0 now, so they take part 0's piece 1
    moved = (full.triangles_center[:, 0] > 0.02) & (full.triangles_center[:, 0] < 0.08)
    assert moved.any() and (carried[moved] == 1).all()
