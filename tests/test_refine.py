"""Boundary refinement by minimum cut, and island merging (meshseg.algorithms.refine)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.sparse as sp
import trimesh
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

from meshseg.algorithms.refine import merge_islands, min_cut_source_side, refine_boundaries
from meshseg.errors import LabelError, MeshsegError
from meshseg.mesh.geometry import dual_graph

from shapes import body_with_limbs, t_shape

# ---------------------------------------------------------------------------
# helpers


def grid_mesh(nx: int, ny: int) -> trimesh.Trimesh:
    """Flat (nx x ny) grid of unit squares, two triangles each, in the z = 0 plane."""
    xs, ys = np.meshgrid(np.arange(nx + 1), np.arange(ny + 1), indexing="ij")
    vertices = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], axis=1).astype(float)
    vid = np.arange(vertices.shape[0]).reshape(nx + 1, ny + 1)
    a, b = vid[:-1, :-1].ravel(), vid[1:, :-1].ravel()
    c, d = vid[1:, 1:].ravel(), vid[:-1, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return trimesh.Trimesh(vertices, faces, process=False)


def cell_labels(mesh: trimesh.Trimesh, fn) -> np.ndarray:
    """Label every face by ``fn(x, y)`` of the unit cell holding its centroid."""
    c = mesh.triangles_center
    return np.array([fn(int(x), int(y)) for x, y in c[:, :2]], dtype=np.int64)


def boundary_midpoints(mesh: trimesh.Trimesh, labels: np.ndarray) -> np.ndarray:
    """(b, 3) midpoints of the mesh edges between faces of different labels."""
    pairs, edges = mesh.face_adjacency, mesh.face_adjacency_edges
    cut = labels[pairs[:, 0]] != labels[pairs[:, 1]]
    return mesh.vertices[edges[cut]].mean(axis=1)


def boundary_error(mesh: trimesh.Trimesh, labels: np.ndarray, truth: np.ndarray) -> float:
    """Mean distance of the boundary edges of ``labels`` to the true boundary."""
    dist, _ = cKDTree(boundary_midpoints(mesh, truth)).query(boundary_midpoints(mesh, labels))
    return float(dist.mean())


def centroid_graph(mesh: trimesh.Trimesh) -> sp.csr_matrix:
    pairs = mesh.face_adjacency
    c = mesh.triangles_center
    w = np.linalg.norm(c[pairs[:, 0]] - c[pairs[:, 1]], axis=1)
    n = len(mesh.faces)
    return sp.coo_matrix(
        (np.r_[w, w], (np.r_[pairs[:, 0], pairs[:, 1]], np.r_[pairs[:, 1], pairs[:, 0]])),
        shape=(n, n),
    ).tocsr()


def distance_to_boundary(mesh: trimesh.Trimesh, labels: np.ndarray, limit: float) -> np.ndarray:
    """Dual-graph distance of every face to the nearest boundary face (inf beyond limit)."""
    pairs = mesh.face_adjacency
    seeds = np.unique(pairs[labels[pairs[:, 0]] != labels[pairs[:, 1]]])
    return csgraph.dijkstra(centroid_graph(mesh), indices=seeds, min_only=True, limit=limit)


def jitter_rings(mesh: trimesh.Trimesh, labels: np.ndarray, rings: int, rng) -> np.ndarray:
    """Move boundary faces to a neighbour's label at random, ``rings`` times."""
    pairs = mesh.face_adjacency
    out = labels.copy()
    for _ in range(rings):
        cut = np.flatnonzero(out[pairs[:, 0]] != out[pairs[:, 1]])
        cut = cut[rng.random(len(cut)) < 0.5]
        flip = rng.random(len(cut)) < 0.5
        src = np.where(flip, pairs[cut, 0], pairs[cut, 1])
        dst = np.where(flip, pairs[cut, 1], pairs[cut, 0])
        out[src] = out[dst]
    return out


def project_nearest(coarse: trimesh.Trimesh, labels: np.ndarray, full: trimesh.Trimesh):
    """Labels of the nearest coarse face centroid, for every full face."""
    _, idx = cKDTree(coarse.triangles_center).query(full.triangles_center)
    return labels[idx]


def shifted_boundaries(mesh, truth, amplitude: float, rng) -> np.ndarray:
    """Ground truth with each boundary pushed up to ``amplitude`` to and fro, jagged.

    Near every boundary the label of the other side grows into a face when the
    face is closer to the boundary than a wavy, noisy offset; the direction of
    the push alternates around the boundary.
    """
    pairs = mesh.face_adjacency
    seeds_mask = truth[pairs[:, 0]] != truth[pairs[:, 1]]
    graph = centroid_graph(mesh)
    seeds = np.unique(pairs[seeds_mask])
    dist, _, source = csgraph.dijkstra(
        graph, indices=seeds, min_only=True, limit=amplitude, return_predecessors=True
    )
    other = np.full(len(truth), -1)
    i, j = pairs[seeds_mask, 0], pairs[seeds_mask, 1]
    other[np.r_[i, j]] = truth[np.r_[j, i]]
    near = np.flatnonzero(np.isfinite(dist))
    c = mesh.triangles_center[near]
    wave = np.sin(5.0 * c[:, 0] + 3.0 * c[:, 1] + 4.0 * c[:, 2])
    offset = amplitude * (0.7 * wave + 0.3 * rng.uniform(-1, 1, len(near)))
    theirs = other[source[near]]
    mine = truth[near]
    grow = (dist[near] < np.abs(offset)) & np.where(offset > 0, theirs < mine, theirs > mine)
    out = truth.copy()
    out[near[grow]] = theirs[grow]
    return out


def pieces_per_label(mesh: trimesh.Trimesh, labels: np.ndarray) -> dict[int, int]:
    pairs = mesh.face_adjacency
    same = labels[pairs[:, 0]] == labels[pairs[:, 1]]
    n = len(labels)
    graph = sp.coo_matrix((np.ones(same.sum()), (pairs[same, 0], pairs[same, 1])), shape=(n, n))
    _, comp = csgraph.connected_components(graph, directed=False)
    return {int(lab): len(np.unique(comp[labels == lab])) for lab in np.unique(labels)}


@pytest.fixture(scope="module")
def limbs_case():
    """Full body-with-limbs mesh (~150k faces), labels projected from a 2000-face copy."""
    full, truth = body_with_limbs(4, 150_000)
    coarse, coarse_truth = body_with_limbs(4, 2000)
    rng = np.random.default_rng(7)
    labels = project_nearest(coarse, jitter_rings(coarse, coarse_truth, 1, rng), full)
    return full, truth, labels


# ---------------------------------------------------------------------------
# min cut


def _cut_capacity(cap: np.ndarray, side: np.ndarray) -> int:
    return int(cap[np.ix_(side, ~side)].sum())


def test_min_cut_on_a_path_cuts_the_cheapest_edge():
    # s - 1 - 2 - t, undirected, the middle edge is cheap
    cap = np.zeros((4, 4), dtype=np.int64)
    for u, v, c in [(0, 1, 5), (1, 2, 1), (2, 3, 5)]:
        cap[u, v] = cap[v, u] = c
    side, value = min_cut_source_side(sp.csr_matrix(cap), 0, 3)
    assert value == 1
    assert side.tolist() == [True, True, False, False]


def test_min_cut_matches_brute_force_on_random_graphs():
    rng = np.random.default_rng(3)
    for _ in range(5):
        p = 8
        cap = rng.integers(1, 20, (p, p)) * (rng.random((p, p)) < 0.45)
        np.fill_diagonal(cap, 0)
        s, t = 0, p - 1
        best = min(
            _cut_capacity(cap, np.array([True, *bits, False]))
            for bits in itertools.product([False, True], repeat=p - 2)
        )
        side, value = min_cut_source_side(sp.csr_matrix(cap), s, t)
        assert value == best
        assert side[s] and not side[t]
        assert _cut_capacity(cap, side) == best


def test_min_cut_source_side_is_scipys_smallest_source_side():
    # Boykov-Kolmogorov (PyMaxflow) gives the same side as scipy's Dinic and a BFS of the
    # residual graph, node for node: the smallest source side, whatever the flow found
    from meshseg.algorithms.refine import _min_cut_scipy

    rng = np.random.default_rng(1)
    for _ in range(200):
        p = int(rng.integers(3, 40))
        m = int(rng.integers(1, 5 * p))
        u, v, c = rng.integers(0, p, m), rng.integers(0, p, m), rng.integers(0, 5, m)
        cap = sp.csr_matrix((c, (u, v)), shape=(p, p))
        cap.setdiag(0)
        cap.eliminate_zeros()
        side, value = min_cut_source_side(cap, 0, p - 1)
        expected, expected_value = _min_cut_scipy(sp.csr_matrix(cap, dtype=np.int32), 0, p - 1)
        assert value == expected_value
        assert side.tolist() == expected.tolist()


# ---------------------------------------------------------------------------
# merge_islands


def test_merge_islands_gives_strays_to_the_label_with_most_shared_boundary():
    mesh = grid_mesh(12, 6)

    def fn(x, y):
        if x < 4:
            return 0
        if x < 8:
            return 1
        return 2

    labels = cell_labels(mesh, fn)
    # a stray piece of label 2 inside label 0 and one of label 0 on the 1|2 border
    c = mesh.triangles_center
    labels[(c[:, 0] > 1) & (c[:, 0] < 2) & (c[:, 1] > 2) & (c[:, 1] < 3)] = 2
    border = (c[:, 0] > 7) & (c[:, 0] < 8) & (c[:, 1] > 1) & (c[:, 1] < 3)
    labels[border] = 0  # touches label 1 on three sides and label 2 on one
    merged = merge_islands(mesh, labels)
    assert merged[(c[:, 0] > 1) & (c[:, 0] < 2) & (c[:, 1] > 2) & (c[:, 1] < 3)].tolist() == [0] * 2
    assert set(merged[border].tolist()) == {1}
    assert pieces_per_label(mesh, merged) == {0: 1, 1: 1, 2: 1}
    # everything else untouched
    keep = ~border & ~((c[:, 0] > 1) & (c[:, 0] < 2) & (c[:, 1] > 2) & (c[:, 1] < 3))
    assert np.array_equal(merged[keep], labels[keep])


def test_merge_islands_accepts_dual_graph_and_sparse_adjacency():
    mesh = grid_mesh(10, 10)
    rng = np.random.default_rng(0)
    labels = cell_labels(mesh, lambda x, y: int(x >= 5) + 2 * int(y >= 5))
    noisy = labels.copy()
    flip = rng.random(len(labels)) < 0.05
    noisy[flip] = rng.integers(0, 4, flip.sum())
    from_mesh = merge_islands(mesh, noisy)
    graph = dual_graph(mesh)
    from_graph = merge_islands(graph, noisy)
    adjacency = graph.adjacency(graph.edge_length)
    from_sparse = merge_islands(adjacency, noisy)
    assert np.array_equal(from_mesh, from_graph)
    assert np.array_equal(from_mesh, from_sparse)
    assert all(count == 1 for count in pieces_per_label(mesh, from_mesh).values())
    assert from_mesh.dtype == np.int64


def test_merge_islands_adjacent_strays_do_not_swap_forever():
    # two small adjacent stray pieces of labels 1 and 2 inside label 0: a simultaneous
    # merge would swap them each round; the result must be settled and connected
    mesh = grid_mesh(12, 4)
    labels = cell_labels(mesh, lambda x, y: 0 if x < 6 else (1 if x < 9 else 2))
    c = mesh.triangles_center
    labels[(c[:, 0] > 2) & (c[:, 0] < 3) & (c[:, 1] > 1) & (c[:, 1] < 3)] = 1
    labels[(c[:, 0] > 3) & (c[:, 0] < 4) & (c[:, 1] > 1) & (c[:, 1] < 3)] = 2
    merged = merge_islands(mesh, labels)
    assert pieces_per_label(mesh, merged) == {0: 1, 1: 1, 2: 1}
    assert np.all(merged[c[:, 0] < 6] == 0)


def test_merge_islands_keeps_a_separate_mesh_component():
    a = grid_mesh(4, 4)
    b = grid_mesh(4, 4)
    b.apply_translation([10.0, 0.0, 0.0])
    mesh = trimesh.util.concatenate([a, b])
    labels = np.zeros(len(mesh.faces), dtype=np.int64)
    labels[len(a.faces) :] = 1
    labels[:4] = 1  # a stray piece of label 1 on the first component
    merged = merge_islands(mesh, labels)
    assert np.all(merged[: len(a.faces)] == 0)
    assert np.all(merged[len(a.faces) :] == 1)
    # a label split over two components keeps both pieces (nothing to merge into)
    split = np.zeros(len(mesh.faces), dtype=np.int64)
    assert np.array_equal(merge_islands(mesh, split), split)


def test_merge_islands_rejects_bad_input():
    mesh = grid_mesh(3, 3)
    with pytest.raises(MeshsegError, match="labels"):
        merge_islands(mesh, np.zeros(5, dtype=np.int64))
    with pytest.raises(MeshsegError, match="Trimesh"):
        merge_islands("mesh.off", np.zeros(18, dtype=np.int64))


# ---------------------------------------------------------------------------
# refine_boundaries


def test_refine_snaps_projected_boundaries_to_the_creases(limbs_case):
    full, truth, labels = limbs_case
    before = boundary_error(full, labels, truth)
    agree_before = np.mean(labels == truth)
    refined = refine_boundaries(full, labels)
    after = boundary_error(full, refined, truth)
    agree_after = np.mean(refined == truth)
    assert refined.shape == labels.shape and refined.dtype == np.int64
    assert set(np.unique(refined)) == set(np.unique(labels))
    assert after < 0.3 * before
    assert agree_after > agree_before
    assert agree_after > 0.995
    assert all(count == 1 for count in pieces_per_label(full, refined).values())
    # faces farther from every boundary than the band are untouched
    radius = 0.025 * np.sqrt(full.area)
    far = ~np.isfinite(distance_to_boundary(full, labels, 1.01 * radius))
    assert far.sum() > 0.5 * len(labels)
    assert np.array_equal(refined[far], labels[far])


def test_refine_straightens_shifted_jagged_boundaries():
    full, truth = t_shape(100_000)
    rng = np.random.default_rng(11)
    amplitude = 0.015 * np.sqrt(full.area)
    labels = shifted_boundaries(full, truth, amplitude, rng)
    assert np.mean(labels != truth) > 0.005
    before = boundary_error(full, labels, truth)
    for prior_scale in (0.3, None):
        refined = refine_boundaries(full, labels, prior_scale=prior_scale)
        assert boundary_error(full, refined, truth) < 0.3 * before
        assert np.mean(refined == truth) > np.mean(labels == truth)
        assert all(count == 1 for count in pieces_per_label(full, refined).values())


def test_refine_with_dual_graph_and_arbitrary_label_ids_matches(limbs_case):
    full, _, labels = limbs_case
    plain = refine_boundaries(full, labels)
    with_graph = refine_boundaries(full, labels, graph=dual_graph(full))
    assert np.array_equal(plain, with_graph)
    # label ids are only names
    renamed = refine_boundaries(full, labels * 10 + 7)
    assert np.array_equal(renamed, plain * 10 + 7)
    # deterministic
    assert np.array_equal(refine_boundaries(full, labels), plain)


def test_refine_band_radius_in_mesh_units_limits_the_changes(limbs_case):
    full, _, labels = limbs_case
    radius = 0.005 * np.sqrt(full.area)
    refined = refine_boundaries(full, labels, band_radius=radius, merge=False)
    changed = refined != labels
    assert changed.any()
    near = np.isfinite(distance_to_boundary(full, labels, 1.01 * radius))
    assert not np.any(changed & ~near)


def test_refine_keeps_a_segment_that_fits_inside_the_band():
    full, truth = body_with_limbs(4, 30_000)
    c = full.triangles_center
    labels = truth.copy()
    # a small patch on the body, narrower than the band, as its own segment
    body = np.flatnonzero(truth == 0)
    far, _ = cKDTree(c[truth != 0]).query(c[body])
    centre = c[body[np.argmax(far)]]
    patch = (truth == 0) & (np.linalg.norm(c - centre, axis=1) < 0.08)
    assert 20 < patch.sum() < 500
    labels[patch] = 9
    refined = refine_boundaries(full, labels, band_width=0.05)
    assert (refined == 9).sum() > 0
    assert set(np.unique(refined)) == set(np.unique(labels))


def test_refine_leaves_a_single_segment_alone():
    mesh = trimesh.creation.icosphere(3)
    labels = np.full(len(mesh.faces), 4, dtype=np.int64)
    assert np.array_equal(refine_boundaries(mesh, labels), labels)


def test_refine_rejects_bad_parameters():
    mesh = trimesh.creation.icosphere(2)
    labels = np.zeros(len(mesh.faces), dtype=np.int64)
    with pytest.raises(MeshsegError, match="labels"):
        refine_boundaries(mesh, labels[:-1])
    with pytest.raises(LabelError, match="integers"):
        refine_boundaries(mesh, labels + 0.5)
    with pytest.raises(MeshsegError, match="band_width"):
        refine_boundaries(mesh, labels, band_width=0.0)
    with pytest.raises(MeshsegError, match="band_radius"):
        refine_boundaries(mesh, labels, band_radius=-1.0)
    with pytest.raises(MeshsegError, match="prior_scale"):
        refine_boundaries(mesh, labels, prior_scale=0.0)
    with pytest.raises(MeshsegError, match="eta"):
        refine_boundaries(mesh, labels, eta=float("nan"))
