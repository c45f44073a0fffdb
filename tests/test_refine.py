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
    # negative and huge ids take the sorting path of the renumbering, not the counting one
    for scale, shift in ((1, -100), (1 << 40, 1)):  # order-preserving renamings
        assert np.array_equal(
            refine_boundaries(full, labels * scale + shift), plain * scale + shift
        )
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


# ---------------------------------------------------------------------------
# the banded refinement against a plain one


def _reference_refine(mesh: trimesh.Trimesh, labels: np.ndarray) -> np.ndarray:
    """refine_boundaries' default cut written plainly: the whole dual graph for every pair.

    For every pair of adjacent labels, in sorted order, the band is found by
    Dijkstra over the whole mesh and the boundary edges by a scan of all its edges.
    """
    data = dual_graph(mesh)
    n = data.n_faces
    centroids = mesh.triangles_center
    weight = np.linalg.norm(centroids[data.pairs[:, 0]] - centroids[data.pairs[:, 1]], axis=1)
    graph = data.adjacency(weight)
    radius = 0.025 * np.sqrt(mesh.area)
    ids, labels = np.unique(labels, return_inverse=True)
    labels = labels.astype(np.int64)
    cross = labels[data.pairs[:, 0]] != labels[data.pairs[:, 1]]
    m = len(data.pairs)
    sample = np.arange(0, m, max(1, m // 200_000))
    mean_ang = float(data.angular(0.15, sample).mean())
    mean_len = float(data.edge_length.mean())
    counts = np.bincount(labels)
    pairs_ab = {
        tuple(sorted(p))
        for p in zip(labels[data.pairs[cross, 0]], labels[data.pairs[cross, 1]], strict=True)
    }
    for a, b in sorted(pairs_ab):
        lab = labels.copy()
        la, lb = lab[data.pairs[:, 0]], lab[data.pairs[:, 1]]
        on_ab = ((la == a) & (lb == b)) | ((la == b) & (lb == a))
        d = csgraph.dijkstra(
            graph, indices=np.unique(data.pairs[on_ab]), min_only=True, limit=radius
        )
        band = np.isfinite(d) & ((lab == a) | (lab == b))
        for side in (a, b):
            side_band = band & (lab == side)
            if side_band.sum() == counts[side]:
                band &= ~(side_band & (d >= 0.5 * d[side_band].max()))
        nodes, near = np.flatnonzero(band), d[band]
        p = len(nodes)
        local = np.full(n, -1)
        local[nodes] = np.arange(p)
        u, nbr, edge = data.incident(nodes)
        v = local[nbr]
        inner = v >= 0
        cap = (
            1.0 / (1.0 + data.angular(0.15, edge) / mean_ang) * (data.edge_length[edge] / mean_len)
        )
        mid = np.where(inner, 0.5 * (near[u] + near[np.maximum(v, 0)]), near[u])
        cap = cap * (1.0 + (mid / (0.3 * radius)) ** 2)
        to_src, to_snk = ~inner & (labels[nbr] == a), ~inner & (labels[nbr] == b)
        if cap[to_src].sum() <= 0 or cap[to_snk].sum() <= 0:
            continue
        scale = min(1e6 / cap.max(), 1e9 / min(cap[to_src].sum(), cap[to_snk].sum()))
        icap = np.maximum(1, np.rint(cap * scale)).astype(np.int64)
        arc_u = np.concatenate([u[inner], np.full(to_src.sum(), p), u[to_snk]])
        arc_v = np.concatenate([v[inner], u[to_src], np.full(to_snk.sum(), p + 1)])
        arc_c = np.concatenate([icap[inner], icap[to_src], icap[to_snk]])
        side, _ = min_cut_source_side(
            sp.csr_matrix((arc_c, (arc_u, arc_v)), shape=(p + 2, p + 2)), p, p + 1
        )
        new = np.where(side[:p], a, b)
        counts[a] += int((new == a).sum() - (labels[nodes] == a).sum())
        counts[b] += int((new == b).sum() - (labels[nodes] == b).sum())
        labels[nodes] = new
    return ids[labels]


@pytest.mark.parametrize("rings", [1, 3])
def test_refine_equals_the_plain_whole_mesh_cut(limbs_case, rings):
    """Bands found per pair from the boundary edges alone give the plain cut, face for face."""
    full, _, _ = limbs_case
    coarse, coarse_truth = body_with_limbs(4, 2000)
    rng = np.random.default_rng(rings)
    labels = project_nearest(coarse, jitter_rings(coarse, coarse_truth, rings, rng), full)
    # the body cut in two (5 and 6) along x, and along half the cut a strip of 0 narrower
    # than the band: the cuts 0-5 and 0-6 share out the strip, so 5 and 6 then meet on
    # edges that joined no two labels before
    c = full.triangles_center
    body = labels == 0
    x, z = np.median(c[body, 0]), np.median(c[body, 2])
    off = c[:, 0] - x + 0.2 * np.sqrt(full.area) * 0.025 * np.sin(60 * c[:, 1])
    labels[body] = np.where(off[body] < 0, 5, 6)
    labels[body & (np.abs(off) < 0.1 * 0.025 * np.sqrt(full.area)) & (c[:, 2] > z)] = 0
    expected = _reference_refine(full, labels)
    assert (expected != labels).sum() > 100
    assert np.array_equal(refine_boundaries(full, labels, merge=False), expected)


def _reference_merge_islands(pairs: np.ndarray, weights: np.ndarray, labels: np.ndarray):
    """merge_islands written plainly: every round on the faces themselves."""
    n = len(labels)
    labels = labels.copy()
    i, j = pairs[:, 0], pairs[:, 1]
    while True:
        same = labels[i] == labels[j]
        graph = sp.coo_matrix((np.ones(same.sum()), (i[same], j[same])), shape=(n, n))
        n_comp, comp = csgraph.connected_components(graph, directed=False)
        size = np.bincount(comp, minlength=n_comp)
        comp_label = np.empty(n_comp, dtype=np.int64)
        comp_label[comp] = labels
        first = np.full(n_comp, n)
        np.minimum.at(first, comp, np.arange(n))
        order = np.lexsort((first, -size, comp_label))
        head = np.r_[True, comp_label[order][1:] != comp_label[order][:-1]]
        stray = np.ones(n_comp, dtype=bool)
        stray[order[head]] = False
        ci, cj = comp[i], comp[j]
        cut = ci != cj
        src, dst = np.r_[ci[cut], cj[cut]], np.r_[cj[cut], ci[cut]]
        w = np.r_[weights[cut], weights[cut]]
        pos = np.empty(n_comp, dtype=np.int64)
        pos[np.lexsort((first, size))] = np.arange(n_comp)
        blocked = np.zeros(n_comp, dtype=bool)
        blocked[src[stray[src] & stray[dst] & (pos[dst] < pos[src])]] = True
        sel = (stray & ~blocked)[src]
        if not stray.any() or not sel.any():
            return labels
        uniq, inv = np.unique(
            np.stack([src[sel], comp_label[dst[sel]]], 1), axis=0, return_inverse=True
        )
        total = np.bincount(inv.reshape(-1), weights=w[sel])
        best = np.lexsort((uniq[:, 1], -total, uniq[:, 0]))
        top = np.r_[True, uniq[best[1:], 0] != uniq[best[:-1], 0]]
        target = np.full(n_comp, -1)
        target[uniq[best[top], 0]] = uniq[best[top], 1]
        labels = np.where(target >= 0, target, comp_label)[comp]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_merge_islands_equals_merging_on_the_faces_every_round(seed):
    """Later rounds on the pieces of the round before give the plain result."""
    mesh = grid_mesh(40, 30)
    rng = np.random.default_rng(seed)
    labels = cell_labels(mesh, lambda x, y: (x // 10) + 4 * (y // 10))
    noisy = labels.copy()
    flip = rng.random(len(labels)) < 0.5  # many strays, some touching, several rounds
    noisy[flip] = rng.integers(0, 12, flip.sum())
    data = dual_graph(mesh)
    weights = data.edge_length * rng.choice([1.0, 1.0 + 1e-9, 2.0], len(data.pairs))
    adjacency = sp.coo_matrix(
        (weights, (data.pairs[:, 0], data.pairs[:, 1])), shape=(len(labels),) * 2
    )
    expected = _reference_merge_islands(data.pairs, weights, noisy)
    assert (expected != noisy).sum() > 50
    assert np.array_equal(merge_islands(adjacency, noisy), expected)
    assert np.array_equal(
        merge_islands(data, noisy), _reference_merge_islands(data.pairs, data.edge_length, noisy)
    )


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_merge_islands_on_the_by_face_layout_equals_the_edge_graph(seed, monkeypatch):
    """The first round's pieces from the dual graph's 32-bit layout: the same labels."""
    import meshseg.algorithms.refine as refine_module

    rng = np.random.default_rng(seed)
    parts = [
        trimesh.creation.icosphere(3),
        trimesh.creation.annulus(0.5, 1.0, 0.3, sections=30),  # open: boundary edges
        trimesh.creation.box().subdivide().subdivide(),
    ]
    for k, part in enumerate(parts):
        part.apply_translation([3.0 * k, 0.0, 0.0])
    mesh = trimesh.util.concatenate(parts)  # three components
    mesh.merge_vertices()
    data = dual_graph(mesh)
    assert data.neighbour.dtype == np.int32
    labels = (mesh.triangles_center[:, 1] > 0).astype(np.int64) + 2 * (
        mesh.triangles_center[:, 0] > 1.5
    )
    noisy = labels.copy()
    flip = rng.random(len(labels)) < 0.3
    noisy[flip] = rng.integers(0, 5, flip.sum())
    edges = sp.coo_matrix(
        (data.edge_length, (data.pairs[:, 0], data.pairs[:, 1])), shape=(len(labels),) * 2
    )
    calls = []
    real = refine_module._pieces_by_face

    def spy(indptr, neighbour, labels):
        calls.append(len(labels))
        return real(indptr, neighbour, labels)

    monkeypatch.setattr(refine_module, "_pieces_by_face", spy)
    monkeypatch.setattr(refine_module, "_MERGE_CHUNK", 50)  # the full-mesh passes in chunks
    expected = merge_islands(edges, noisy)
    assert calls == []
    assert (expected != noisy).sum() > 50
    for given in (noisy, noisy.astype(np.int32)):
        assert np.array_equal(merge_islands(data, given), expected)
    assert calls == [len(labels)] * 2  # the first round only, on the faces
    assert np.array_equal(expected, _reference_merge_islands(data.pairs, data.edge_length, noisy))


def test_first_of_groups_equals_the_group_min_of_the_indices():
    from meshseg.algorithms.refine import _first_of_groups, _group_min

    group = np.random.default_rng(3).integers(0, 40, 1000)
    assert np.array_equal(_first_of_groups(group, 41), _group_min(group, np.arange(1000), 41))
    assert _first_of_groups(group, 41)[40] == np.iinfo(np.int64).max  # an empty group


def test_prepared_weights_and_released_centroids_are_the_same_values():
    from meshseg.algorithms.refine import prepare_refinement
    from meshseg.mesh.geometry import distances_between, face_centroids

    mesh = body_with_limbs(4, target_faces=3000)[0]
    prepared = prepare_refinement(mesh)
    data = prepared.data
    centroids = prepared.centroids.copy()
    assert np.array_equal(centroids, face_centroids(data.vertices, data.faces))
    direct = distances_between(centroids, data.pairs[:, 0], data.pairs[:, 1])
    assert np.array_equal(prepared.weight, direct)
    graph = prepared.distance_graph  # its index arrays are the by-face layout's
    assert np.shares_memory(graph.indices, data.neighbour)
    assert np.array_equal(graph.toarray()[data.pairs[:, 0], data.pairs[:, 1]], direct)
    prepared.release_centroids()
    assert data._geometry[2] is None and data._geometry[0] is not None
    assert np.array_equal(prepared.centroids, centroids)  # computed again


def test_preparing_in_two_threads_gives_the_same_arrays(monkeypatch: pytest.MonkeyPatch):
    import meshseg.algorithms.refine as refine_module

    mesh = body_with_limbs(4, target_faces=20000)[0]
    monkeypatch.setattr(refine_module, "available_cpus", lambda: 2)
    threads: list[str] = []
    real = refine_module._by_face_and_lengths

    def spy(data):
        import threading

        threads.append(threading.current_thread().name)
        real(data)

    monkeypatch.setattr(refine_module, "_by_face_and_lengths", spy)
    monkeypatch.setattr(refine_module, "THREADED_PREPARE_FACES", 10**9)
    serial = refine_module.prepare_refinement(mesh)
    assert threads == []
    monkeypatch.setattr(refine_module, "THREADED_PREPARE_FACES", 1000)
    threaded = refine_module.prepare_refinement(mesh)
    assert threads == ["meshseg-prepare"]
    for name in ("centroids", "weight", "sample_cos", "sample_convex"):
        assert np.array_equal(getattr(serial, name), getattr(threaded, name)), name
    assert serial.area == threaded.area and serial.mean_edge_length == threaded.mean_edge_length
    for name in ("indptr", "neighbour", "edge_id", "edge_length", "normals"):
        assert np.array_equal(getattr(serial.data, name), getattr(threaded.data, name)), name
    difference = serial.distance_graph != threaded.distance_graph
    assert difference.nnz == 0


def test_cached_angular_computes_each_edge_once_and_equals_the_direct_value(monkeypatch):
    import meshseg.algorithms.refine as refine_module
    from meshseg.mesh.geometry import DualGraph

    mesh = body_with_limbs(4, target_faces=3000)[0]
    data = dual_graph(mesh)
    rng = np.random.default_rng(0)
    m = len(data.pairs)
    cache = np.full(m, np.nan)
    asked: list[np.ndarray] = []
    real = DualGraph.angular

    def spy(self, eta, idx=None):
        asked.append(np.asarray(idx).copy())
        return real(self, eta, idx)

    monkeypatch.setattr(DualGraph, "angular", spy)
    first = rng.integers(0, m, 500)
    edge = np.concatenate([first, first[::-1], first[:50]])  # each edge two or three times
    values = refine_module._cached_angular(data, 0.1, edge, cache)
    assert np.array_equal(values, real(data, 0.1, edge))
    assert len(asked) == 1 and np.array_equal(np.sort(asked[0]), np.unique(first))
    assert np.array_equal(np.flatnonzero(~np.isnan(cache)), np.unique(first))
    # a second ask reads the cache for known edges and computes only the new ones
    more = np.concatenate([first[:10], [e for e in range(m) if e not in set(first)][:5]])
    again = refine_module._cached_angular(data, 0.1, more, cache)
    assert np.array_equal(again, real(data, 0.1, more))
    assert len(asked) == 2 and len(asked[1]) == 5
