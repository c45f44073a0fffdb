"""Line of sight between pieces (meshseg.algorithms.visibility) and its place in the salience."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from meshseg.algorithms.parts import connected_pieces, merge_tree
from meshseg.algorithms.visibility import piece_visibility
from meshseg.errors import StageError
from meshseg.mesh.geometry import dual_graph
from meshseg.pipeline.state import State
from meshseg.stages.merge import MergeStage

from shapes import t_shape


def _l_prism(arm: float = 4.0, subdivisions: int = 4) -> trimesh.Trimesh:
    """A closed L-shaped prism: a bar along x and a bar along y, each 1 wide, 1 tall."""
    outline = np.array([[0, 0], [arm, 0], [arm, 1], [1, 1], [1, arm], [0, arm]], dtype=float)
    bottom = np.column_stack([outline, np.zeros(6)])
    top = np.column_stack([outline, np.ones(6)])
    vertices = np.vstack([bottom, top])
    fan = [(0, i, i + 1) for i in range(1, 5)]  # the L is star-shaped around its corner (0, 0)
    faces = [(a, c, b) for a, b, c in fan] + [(a + 6, b + 6, c + 6) for a, b, c in fan]
    for i in range(6):
        j = (i + 1) % 6
        faces += [(i, j, j + 6), (i, j + 6, i + 6)]
    mesh = trimesh.Trimesh(vertices, np.array(faces), process=True)
    for _ in range(subdivisions):
        mesh = mesh.subdivide()
    assert mesh.is_watertight and mesh.volume > 0
    return mesh


def test_two_halves_of_a_convex_shape_see_each_other_everywhere() -> None:
    sphere = trimesh.creation.icosphere(3)
    halves = (sphere.triangles_center[:, 0] > 0).astype(np.int64)
    vis = piece_visibility(sphere, halves)
    assert vis.shape == (2, 2)
    assert vis[0, 1] == vis[1, 0] == 1.0
    box = trimesh.creation.box((4.0, 1.0, 1.0)).subdivide().subdivide()
    assert piece_visibility(box, (box.triangles_center[:, 0] > 0).astype(np.int64))[0, 1] == 1.0


def test_the_two_arms_of_an_l_hide_from_each_other() -> None:
    mesh = _l_prism()
    c = mesh.triangles_center
    arms = (c[:, 1] > 1.0 + 1e-9).astype(np.int64)  # the bar along y, above the corner
    vis = piece_visibility(mesh, arms, samples=256)
    assert 0.2 < vis[0, 1] < 0.8
    # the bar along x cut in two at x = 2.5, away from the corner: convex together
    bar = np.where(arms == 1, 2, (c[:, 0] > 2.5).astype(np.int64))
    vis = piece_visibility(mesh, bar, samples=256)
    assert vis[0, 1] == 1.0
    assert vis[1, 2] < vis[0, 2] < 1.0  # the far end of the bar sees less of the other arm


def test_visibility_does_not_depend_on_the_normals_orientation() -> None:
    mesh = _l_prism(subdivisions=3)
    arms = (mesh.triangles_center[:, 1] > 1.0 + 1e-9).astype(np.int64)
    flipped = mesh.copy()
    flipped.invert()
    a = piece_visibility(mesh, arms, rng=np.random.default_rng(3))
    b = piece_visibility(flipped, arms, rng=np.random.default_rng(3))
    assert np.array_equal(a, b)
    assert a[0, 1] < 0.8


def test_visibility_is_reproducible_from_its_generator() -> None:
    mesh, truth = t_shape(1200)
    a = piece_visibility(mesh, truth, rng=np.random.default_rng(5))
    b = piece_visibility(mesh, truth, rng=np.random.default_rng(5))
    c = piece_visibility(mesh, truth, rng=np.random.default_rng(6))
    assert np.array_equal(a, b)
    assert np.allclose(a, a.T) and np.all(np.diag(a) == 1.0)
    assert not np.array_equal(a, c)  # the draws do matter
    # the two arms are in line, and see each other through the hub; the stem hangs at a
    # right angle to them and hides from both
    assert a[1, 2] > 0.9
    assert a[1, 3] < 0.2 and a[2, 3] < 0.2


def test_visibility_checks_its_inputs() -> None:
    mesh, truth = t_shape(600)
    with pytest.raises(StageError, match="samples"):
        piece_visibility(mesh, truth, samples=0)
    with pytest.raises(StageError, match="faces"):
        piece_visibility(mesh, truth[:-1])
    with pytest.raises(StageError, match="at least one face"):
        piece_visibility(mesh, np.where(truth == 1, 5, truth))


def _chain_of_three(mesh: trimesh.Trimesh) -> np.ndarray:
    x = mesh.triangles_center[:, 0]
    return np.searchsorted(np.quantile(x, [1 / 3, 2 / 3]), x)


def test_the_visibility_term_decides_which_boundary_goes_first() -> None:
    box = trimesh.creation.box((3.0, 1.0, 1.0)).subdivide().subdivide().subdivide()
    graph = dual_graph(box)
    labels = _chain_of_three(box)
    pieces = connected_pieces(graph.pairs, labels)
    assert pieces.max() == 2

    def first_merge(vis: np.ndarray) -> set[int]:
        tree = merge_tree(
            graph, box.area_faces, labels, min_area=0.0, visibility=vis, visibility_weight=4.0
        )
        kept, gone = tree.merges[0]
        return {int(kept), int(gone)}

    left = pieces[np.argmin(box.triangles_center[:, 0])]
    right = pieces[np.argmax(box.triangles_center[:, 0])]
    middle = 3 - left - right
    vis = np.ones((3, 3))
    vis[middle, right] = vis[right, middle] = 0.2  # the right piece hides from the middle
    assert first_merge(vis) == {int(left), int(middle)}
    vis = np.ones((3, 3))
    vis[middle, left] = vis[left, middle] = 0.2
    assert first_merge(vis) == {int(right), int(middle)}
    with pytest.raises(StageError, match="connected pieces"):
        merge_tree(graph, box.area_faces, labels, visibility=np.ones((2, 2)), visibility_weight=1.0)
    with pytest.raises(StageError, match="needs the pieces' visibility"):
        merge_tree(graph, box.area_faces, labels, visibility_weight=1.0)


def test_the_term_asks_no_more_convexity_than_the_less_convex_piece_has() -> None:
    # the middle of three slabs hides from itself as much as from its neighbours (a slab of a
    # bending tentacle): merging it costs nothing, whatever the convex neighbours see
    box = trimesh.creation.box((3.0, 1.0, 1.0)).subdivide().subdivide().subdivide()
    graph = dual_graph(box)
    labels = _chain_of_three(box)
    pieces = connected_pieces(graph.pairs, labels)
    middle = pieces[np.argmin(np.abs(box.triangles_center[:, 0]))]
    vis = np.ones((3, 3))
    vis[middle, :] = vis[:, middle] = 0.3
    tree = merge_tree(
        graph, box.area_faces, labels, min_area=0.0, visibility=vis, visibility_weight=4.0
    )
    assert tree.scores[0] == pytest.approx(0.0, abs=1e-12)  # flat sides: no other term either
    vis[middle, middle] = 0.9  # now the middle is convex on its own and hides from both
    tree = merge_tree(
        graph, box.area_faces, labels, min_area=0.0, visibility=vis, visibility_weight=4.0
    )
    assert tree.scores[0] == pytest.approx(4.0 * (0.9 - 0.3))


def test_merged_pieces_combine_their_visibility_by_area() -> None:
    # four slabs of a box; the last merge's salience is the visibility term of the two
    # halves, the area-weighted mean of the slabs' visibilities across the middle
    box = trimesh.creation.box((4.0, 1.0, 1.0)).subdivide().subdivide().subdivide()
    graph = dual_graph(box)
    x = box.triangles_center[:, 0]
    labels = np.searchsorted([-1.0, 0.0, 1.0], x)
    pieces = connected_pieces(graph.pairs, labels)
    slab = np.array([labels[pieces == p][0] for p in range(4)])  # slab of each piece
    vis = np.ones((4, 4))
    across = [(a, b) for a in range(4) for b in range(4) if slab[a] < 2 <= slab[b]]
    for k, (a, b) in enumerate(across):
        vis[a, b] = vis[b, a] = 0.5 + 0.1 * k
    vis[(slab == 0).nonzero()[0][0], (slab == 1).nonzero()[0][0]] = 1.0
    area = np.bincount(pieces, box.area_faces, 4)
    weight = 10.0
    tree = merge_tree(
        graph, box.area_faces, labels, min_area=0.0, visibility=vis, visibility_weight=weight
    )
    expected = sum(area[a] * area[b] * vis[a, b] for a, b in across)
    expected /= area[slab < 2].sum() * area[slab >= 2].sum()
    # a flat box side has no concave crease; the cut term is off: the salience is the term alone
    assert tree.scores[-1] == pytest.approx(weight * (1.0 - expected), rel=1e-9)


def test_the_merge_stage_adds_the_term_it_is_given() -> None:
    mesh, truth = t_shape(1500)
    x = mesh.triangles_center[:, 0]
    over = truth * 3 + np.searchsorted(np.quantile(x, [1 / 3, 2 / 3]), x)  # slabs of the parts
    params = {"k": 4, "thickness": 0.0, "visibility_samples": 16}

    def run(weight: float) -> State:
        state = State(mesh=mesh, full_mesh=mesh, labels=over.copy(), rng=np.random.default_rng(0))
        return MergeStage(**params, visibility=weight).run(state)

    graph = dual_graph(mesh)
    pieces = connected_pieces(graph.pairs, over)
    vis = piece_visibility(mesh, pieces, 16, rng=np.random.default_rng(0))
    stage = MergeStage(**params, visibility=5.0)
    expected = merge_tree(
        graph,
        mesh.area_faces,
        over,
        min_area=stage.min_area,
        size_area=stage.size_area,
        size_power=stage.size_power,
        cut_weight=stage.cut,
        size_count=stage.size_count,
        size_count_after=stage.threshold,
        visibility=vis,
        visibility_weight=5.0,
    )
    with_term, without = run(5.0), run(0.0)
    assert np.array_equal(with_term.tree.scores, expected.scores)
    assert np.array_equal(with_term.tree.merges, expected.merges)
    assert not np.allclose(with_term.tree.scores, without.tree.scores)
    assert MergeStage().visibility == MergeStage.params["visibility"].default


def test_a_thin_curved_wall_hides_from_itself_about_as_much_as_from_its_neighbours() -> None:
    # a tube with a wall 5 % of its radius, cut into quarters: a chord between two points of a
    # quarter leaves the wall as readily as a chord to the next quarter, so the merge term
    # (the less convex piece's own - between) is well below what 1 - between would charge
    tube = trimesh.creation.annulus(r_min=0.95, r_max=1.0, height=1.0, sections=64)
    tube = tube.subdivide().subdivide()
    c = tube.triangles_center
    quarters = ((np.arctan2(c[:, 1], c[:, 0]) + np.pi) // (np.pi / 2)).astype(np.int64) % 4
    vis = piece_visibility(tube, quarters, samples=256)
    own = np.diag(vis)
    assert np.all(own < 0.6)
    for a in range(4):
        b = (a + 1) % 4
        between = vis[a, b]
        assert min(own[a], own[b]) - between < 0.6 * (1.0 - between)


def test_tracing_in_batches_gives_the_same_shares() -> None:
    mesh, truth = t_shape(1200)
    whole = piece_visibility(mesh, truth, samples=32, rng=np.random.default_rng(2))
    for chunk in (1, 32, 70):  # a pair per batch (at least one), two pairs, pairs split unevenly
        batched = piece_visibility(
            mesh, truth, samples=32, rng=np.random.default_rng(2), chunk=chunk
        )
        assert np.array_equal(batched, whole)
