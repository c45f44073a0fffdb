"""The oracles of bench/tune_merge.py --ceilings: the order people agree on, and the pieces."""

from __future__ import annotations

import numpy as np
import trimesh

from bench_scripts import load_bench

bench = load_bench("tune_merge")


def _prepared(humans: list) -> tuple[object, np.ndarray]:
    """A 1x1x8 box cut into 8 slabs along x (the over-segmentation), as the script keeps it."""
    box = trimesh.creation.box(extents=(8.0, 1.0, 1.0))
    vertices, faces = trimesh.remesh.subdivide_to_size(box.vertices, box.faces, max_edge=0.2)
    mesh = trimesh.Trimesh(vertices, faces)
    x = mesh.triangles_center[:, 0]
    over = np.clip(np.floor(x + 4.0), 0, 7).astype(np.int64)
    faces = np.arange(len(mesh.faces))
    human = [h(x) for h in humans]
    prepared = bench.Prepared(
        id=1,
        working=mesh,
        face_map=faces,
        humans=human,
        over={30: over},
        thickness=np.ones(len(faces)),
    )
    return prepared, over


def test_the_consensus_order_keeps_what_every_person_keeps_apart() -> None:
    halves = lambda x: (x > 0).astype(np.int64)  # noqa: E731
    thirds = lambda x: np.digitize(x, [-2.0, 2.0]).astype(np.int64)  # noqa: E731
    prepared, over = _prepared([halves, halves, thirds])
    tree = bench.consensus_tree(prepared)
    x = prepared.working.triangles_center[:, 0]
    # 8 slabs down to 1 part: 7 merges; at 2 parts the cut is the halves most people drew
    assert tree.n_pieces == len(np.unique(over)) and len(tree.merges) == tree.n_pieces - 1
    two = tree.labels(2)
    assert len(np.unique(two)) == 2
    assert (two[x < 0] == two[x < 0][0]).all() and (two[x > 0] != two[x < 0][0]).all()
    # every human cut is a union of slabs, so the pieces' oracle is exact for everyone
    _, _, order, pieces = bench.ceiling_scores(prepared)
    assert pieces == 0.0
    # two of three people are matched exactly at their count of 2; the third's thirds at 3
    # cannot be nested in the halves, so the order's figure is above 0
    assert 0.0 < order < 0.2


def test_the_pieces_oracle_counts_a_piece_that_straddles_a_cut() -> None:
    off_grid = lambda x: (x > 0.5).astype(np.int64)  # noqa: E731  # inside the slab 4..5
    prepared, _ = _prepared([off_grid])
    _, _, _, pieces = bench.ceiling_scores(prepared)
    assert pieces > 0.0


def test_the_harness_traces_visibility_when_its_weight_is_set() -> None:
    prepared, over = _prepared([lambda x: (x > 0).astype(np.int64)])
    _, scores_off, sal_off, n, _ = bench.level_scores((prepared, 30, {"min_area": 0.0}))
    params = {"min_area": 0.0, "visibility_weight": 5.0, "visibility_samples": 16}
    _, scores_on, sal_on, n_on, _ = bench.level_scores((prepared, 30, params))
    assert n == n_on == len(np.unique(over))
    # slabs of a straight box see each other as well as themselves: the term adds nothing,
    # so the traced matrix reached merge_tree (a wrong shape would raise) and left it alone
    assert np.allclose(sal_on, sal_off) and np.allclose(scores_on, scores_off, equal_nan=True)
    assert params == {"min_area": 0.0, "visibility_weight": 5.0, "visibility_samples": 16}
