"""Tests for the all-pairs shortest paths (meshseg.algorithms.shortest_paths)."""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os

import numpy as np
import pytest
import scipy.sparse as sp
import trimesh
from scipy.sparse import csgraph

from meshseg import parallel
from meshseg.algorithms import shortest_paths
from meshseg.errors import InternalError, StageError
from meshseg.mesh.geometry import dual_graph


def heightfield(nx: int, ny: int, amplitude: float = 0.4) -> trimesh.Trimesh:
    """Open grid mesh z = a sin(x) cos(y): convex and concave creases, 2 nx ny faces."""
    xs, ys = np.meshgrid(np.linspace(0, 6, nx + 1), np.linspace(0, 6, ny + 1), indexing="ij")
    zs = amplitude * np.sin(xs) * np.cos(ys)
    vertices = np.column_stack([xs.ravel(), ys.ravel(), zs.ravel()])
    idx = np.arange((nx + 1) * (ny + 1)).reshape(nx + 1, ny + 1)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    faces = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return trimesh.Trimesh(vertices, faces, process=True)


def reference(graph: sp.spmatrix) -> np.ndarray:
    """Plain scipy Dijkstra from every node, float64."""
    return csgraph.dijkstra(graph, directed=False)


def mesh_graph(mesh: trimesh.Trimesh, delta: float = 0.03, eta: float = 0.15) -> sp.csr_matrix:
    dual = dual_graph(mesh)
    return dual.adjacency(dual.katz_tal_weights(delta, eta))


def random_planar_graph(n: int, rng: np.random.Generator, zero_fraction: float = 0.0):
    """Delaunay graph of random points with random weights (some exactly zero)."""
    from scipy.spatial import Delaunay

    points = rng.random((n, 2))
    tri = Delaunay(points).simplices
    edges = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [0, 2]]])
    edges = np.unique(np.sort(edges, axis=1), axis=0)
    weights = rng.random(len(edges)) + 0.05
    weights[rng.random(len(edges)) < zero_fraction] = 0.0
    return sp.csr_matrix((weights, (edges[:, 0], edges[:, 1])), shape=(n, n))


def test_matches_scipy_on_meshes_both_paths() -> None:
    # icosphere(2) (320 faces) takes the plain path, the others the separator path
    for mesh in [
        trimesh.creation.icosphere(subdivisions=2),
        trimesh.creation.icosphere(subdivisions=3),
        heightfield(24, 20),
    ]:
        graph = mesh_graph(mesh)
        got = shortest_paths.all_pairs_shortest_paths(graph, n_jobs=1)
        want = reference(graph)
        assert got.dtype == np.float32
        assert got.shape == (len(mesh.faces), len(mesh.faces))
        np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-7)


def test_separator_path_exact_on_random_graphs_any_patch_radius(monkeypatch) -> None:
    monkeypatch.setattr(shortest_paths, "SEPARATOR_MIN_FACES", 0)
    rng = np.random.default_rng(7)
    for n, radius in [(60, 1), (200, 2), (300, 3), (500, 5), (40, 20)]:
        graph = random_planar_graph(n, rng)
        monkeypatch.setattr(shortest_paths, "PATCH_RADIUS", radius)
        plan = shortest_paths.plan_separator(shortest_paths.undirected_graph(graph), radius)
        assert plan.n_sep + int(np.diff(plan.patch_start).sum()) == n
        got = shortest_paths.all_pairs_shortest_paths(graph, n_jobs=1)
        np.testing.assert_allclose(got, reference(graph), rtol=1e-6, atol=1e-7)


def test_separator_path_exact_with_hubs(monkeypatch) -> None:
    # not a mesh: hubs joined to many nodes give patches with large boundaries
    monkeypatch.setattr(shortest_paths, "SEPARATOR_MIN_FACES", 0)
    monkeypatch.setattr(shortest_paths, "PATCH_RADIUS", 2)
    rng = np.random.default_rng(11)
    base = random_planar_graph(500, rng).tolil()
    for hub in (0, 1):
        for node in rng.choice(np.arange(2, 500), 120, replace=False):
            base[hub, node] = 3.0 + rng.random()
    graph = base.tocsr()
    got = shortest_paths.all_pairs_shortest_paths(graph, n_jobs=1)
    np.testing.assert_allclose(got, reference(graph), rtol=1e-6, atol=1e-7)


def test_pruned_boundary_clique_keeps_every_distance(monkeypatch) -> None:
    rng = np.random.default_rng(5)
    for zero_fraction, block in [(0.0, 1 << 21), (0.5, 1 << 21), (0.5, 50)]:
        monkeypatch.setattr(shortest_paths, "_SHORTCUT_BLOCK", block)
        graph = random_planar_graph(60, rng, zero_fraction=zero_fraction)
        table = reference(shortest_paths.undirected_graph(graph))
        keep = shortest_paths._essential_shortcuts(table)
        assert keep.sum() < 60 * 59  # something was pruned
        rows, cols = np.nonzero(keep)
        assert (table[rows, cols] > 0).all()  # zero weights were made tiny, not dropped
        kept = sp.csr_matrix((table[rows, cols], (rows, cols)), shape=table.shape)
        np.testing.assert_allclose(reference(kept), table, rtol=1e-12, atol=1e-12)


def test_plan_is_a_valid_separator() -> None:
    g = shortest_paths.undirected_graph(mesh_graph(heightfield(30, 30)))
    plan = shortest_paths.plan_separator(g)
    n = g.shape[0]
    assert sorted(plan.perm.tolist()) == list(range(n))
    assert plan.n_patches > 1 and 0 < plan.n_sep < n // 2
    group = np.zeros(n, dtype=np.int64)  # 0 = separator, p + 1 = patch p
    for p in range(plan.n_patches):
        group[plan.perm[plan.patch_start[p] : plan.patch_start[p + 1]]] = p + 1
    coo = g.tocoo()
    a, b = group[coo.row], group[coo.col]
    # no dual edge joins two different patches
    assert not np.any((a > 0) & (b > 0) & (a != b))
    for p, border in enumerate(plan.boundary):
        assert np.all(border < plan.n_sep)
        touching = np.unique(coo.col[(a == p + 1) & (b == 0)])
        assert set(plan.perm[border].tolist()) == set(touching.tolist())


def test_symmetric_zero_diagonal_and_out_argument() -> None:
    graph = mesh_graph(heightfield(20, 20))
    n = graph.shape[0]
    out = np.full((n, n), -1.0, dtype=np.float32)
    got = shortest_paths.all_pairs_shortest_paths(graph, n_jobs=1, out=out)
    assert got is out
    assert np.array_equal(got, got.T)
    assert not got.diagonal().any()
    assert np.all(got[~np.eye(n, dtype=bool)] > 0)


def test_directed_input_is_made_undirected_with_smaller_weight() -> None:
    # edges given once, one of them in both directions with different weights
    rows = np.array([0, 1, 2, 1])
    cols = np.array([1, 2, 3, 0])
    weights = np.array([5.0, 1.0, 2.0, 3.0])
    graph = sp.csr_matrix((weights, (rows, cols)), shape=(4, 4))
    got = shortest_paths.all_pairs_shortest_paths(graph)
    assert got[0, 1] == got[1, 0] == 3.0
    assert got[0, 3] == got[3, 0] == 6.0


def test_flat_grid_is_geodesic_term_only() -> None:
    # two unit squares side by side, four triangles: dual path B - A - D - C
    vertices = [(0, 0, 0), (1, 0, 0), (2, 0, 0), (0, 1, 0), (1, 1, 0), (2, 1, 0)]
    faces = [(0, 1, 4), (0, 4, 3), (1, 2, 5), (1, 5, 4)]  # A, B, C, D
    mesh = trimesh.Trimesh(vertices, faces, process=True)
    got = shortest_paths.face_distance_matrix(mesh, delta=0.5, eta=0.15)
    # centroid steps across the shared edges: B-A and D-C sqrt(2)/3, A-D sqrt(5)/3
    steps = np.array([np.sqrt(2), np.sqrt(5), np.sqrt(2)]) / 3
    w = 0.5 * steps / steps.mean()  # flat: the angular term is left out
    a, b, c, d = 0, 1, 2, 3
    assert got[b, a] == pytest.approx(w[0], rel=1e-6)
    assert got[a, d] == pytest.approx(w[1], rel=1e-6)
    assert got[b, d] == pytest.approx(w[0] + w[1], rel=1e-6)
    assert got[b, c] == pytest.approx(1.5, rel=1e-6)  # 0.5 * (sum of steps) / mean = 3 * 0.5


def test_flat_grid_distances_are_scaled_centroid_geodesics() -> None:
    mesh = heightfield(16, 12, amplitude=0.0)
    dual = dual_graph(mesh)
    geodesic_only = reference(dual.adjacency(dual.geodesic))
    for delta in [0.03, 1.0]:
        got = shortest_paths.face_distance_matrix(mesh, delta=delta, eta=0.15)
        want = delta * geodesic_only / dual.geodesic.mean()
        np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-7)


def test_zero_weight_edges_are_kept() -> None:
    # coplanar faces with delta = 0: every weight is zero, the mesh stays connected
    mesh = heightfield(24, 24, amplitude=0.0)
    got = shortest_paths.face_distance_matrix(mesh, delta=0.0)
    assert len(mesh.faces) > shortest_paths.SEPARATOR_MIN_FACES
    assert got.shape == (len(mesh.faces),) * 2
    assert not got.any()
    # an explicit stored zero in a sparse path graph 0 -(0)- 1 -(2)- 2
    graph = sp.csr_matrix((np.array([0.0, 2.0]), (np.array([0, 1]), np.array([1, 2]))), (3, 3))
    assert graph.nnz == 2
    got = shortest_paths.all_pairs_shortest_paths(graph)
    assert got[0, 1] == 0.0 and got[0, 2] == 2.0 and got[1, 2] == 2.0


def test_zero_weight_edges_through_separator_path(monkeypatch) -> None:
    monkeypatch.setattr(shortest_paths, "SEPARATOR_MIN_FACES", 0)
    monkeypatch.setattr(shortest_paths, "PARALLEL_MIN_FACES", 0)
    rng = np.random.default_rng(3)
    graph = random_planar_graph(400, rng, zero_fraction=0.3)
    assert (graph.data == 0).sum() > 50
    # reference: scipy with the zeros replaced by a weight too small to matter
    nonzero = graph.copy()
    nonzero.data[nonzero.data == 0] = 1e-300
    want = reference(nonzero)
    for jobs in [1, 2]:
        got = shortest_paths.all_pairs_shortest_paths(graph, n_jobs=jobs)
        np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-7)
        assert (got[~np.eye(400, dtype=bool)] == 0).any()


def test_disconnected_graph_raises_before_the_expensive_part(monkeypatch) -> None:
    a = trimesh.creation.icosphere(subdivisions=3)
    b = trimesh.creation.icosphere(subdivisions=3)
    b.apply_translation([5, 0, 0])
    mesh = trimesh.util.concatenate([a, b])

    def fail(*args, **kwargs):
        raise AssertionError("partitioned a disconnected graph")

    monkeypatch.setattr(shortest_paths, "plan_separator", fail)
    with pytest.raises(StageError, match="2 components; segment components separately"):
        shortest_paths.face_distance_matrix(mesh)


def test_concave_crease_costs_more_than_convex_one() -> None:
    # W-shaped strip: a ridge (convex) at x = 1 and a valley (concave) at x = 2, both 90 deg
    xs, zs = [0, 1, 2, 3], [0, 1, 0, 1]
    vertices = [(x, y, z) for x, z in zip(xs, zs, strict=True) for y in (0, 1)]
    faces = []
    for i in range(3):
        a, b, c, d = 2 * i, 2 * i + 1, 2 * i + 2, 2 * i + 3
        faces += [(a, c, d), (a, d, b)]
    mesh = trimesh.Trimesh(vertices, faces, process=True)
    dual = dual_graph(mesh)
    crease = dual.cos_angle < 0.5
    (ridge,) = np.flatnonzero(crease & dual.convex)
    (valley,) = np.flatnonzero(crease & ~dual.convex)
    assert dual.geodesic[ridge] == pytest.approx(dual.geodesic[valley])
    got = shortest_paths.face_distance_matrix(mesh, delta=0.03, eta=0.15)
    across_ridge = got[tuple(dual.pairs[ridge])]
    across_valley = got[tuple(dual.pairs[valley])]
    assert across_valley > 2 * across_ridge
    same = shortest_paths.face_distance_matrix(mesh, delta=0.03, eta=1.0)
    assert same[tuple(dual.pairs[ridge])] == pytest.approx(same[tuple(dual.pairs[valley])])


def test_multiprocess_identical_to_single_process(monkeypatch) -> None:
    monkeypatch.setattr(shortest_paths, "PARALLEL_MIN_FACES", 0)
    graph = mesh_graph(heightfield(30, 28))
    one = shortest_paths.all_pairs_shortest_paths(graph, n_jobs=1)
    for jobs in [2, 3]:
        many = shortest_paths.all_pairs_shortest_paths(graph, n_jobs=jobs)
        assert np.array_equal(one, many)


def test_rejects_bad_input() -> None:
    good = mesh_graph(trimesh.creation.icosphere(subdivisions=1))
    n = good.shape[0]
    negative = good.copy()
    negative.data[0] = -1.0
    # the weights come from meshseg's geometry: a bad one is meshseg's bug, not the user's
    with pytest.raises(InternalError, match="nonnegative"):
        shortest_paths.all_pairs_shortest_paths(negative)
    not_finite = good.copy()
    not_finite.data[3] = np.nan
    with pytest.raises(InternalError, match="finite"):
        shortest_paths.all_pairs_shortest_paths(not_finite)
    with pytest.raises(StageError, match="square"):
        shortest_paths.all_pairs_shortest_paths(sp.csr_matrix((3, 4)))
    with pytest.raises(StageError, match="out must be"):
        shortest_paths.all_pairs_shortest_paths(good, out=np.zeros((n, n)))
    for bad in [0, -2, 1.5, "2", True]:
        with pytest.raises(StageError, match="n_jobs"):
            shortest_paths.all_pairs_shortest_paths(good, n_jobs=bad)
    mesh = trimesh.creation.icosphere(subdivisions=1)
    with pytest.raises(StageError, match="delta"):
        shortest_paths.face_distance_matrix(mesh, delta=1.5)
    with pytest.raises(StageError, match="eta"):
        shortest_paths.face_distance_matrix(mesh, eta=0.0)


def test_dense_input_and_trivial_graphs() -> None:
    dense = np.array([[0, 1, 0], [1, 0, 4], [0, 4, 0]], dtype=float)  # zeros: no edge
    got = shortest_paths.all_pairs_shortest_paths(dense)
    np.testing.assert_array_equal(got, [[0, 1, 5], [1, 0, 4], [5, 4, 0]])
    assert shortest_paths.all_pairs_shortest_paths(sp.csr_matrix((1, 1))).tolist() == [[0.0]]
    assert shortest_paths.all_pairs_shortest_paths(sp.csr_matrix((0, 0))).shape == (0, 0)


def test_n_jobs_resolution(monkeypatch) -> None:
    cpus = parallel.available_cpus()
    assert cpus >= 1
    monkeypatch.setattr(parallel, "resident_bytes", lambda: 1)  # a small process
    small, large = shortest_paths.PARALLEL_MIN_FACES - 1, shortest_paths.PARALLEL_MIN_FACES
    assert shortest_paths.resolve_n_jobs(None, small) == 1
    assert shortest_paths.resolve_n_jobs(4, small) == 1  # an upper bound, not a demand
    assert shortest_paths.resolve_n_jobs(-1, large) == cpus
    assert shortest_paths.resolve_n_jobs(3, large) == 3
    assert shortest_paths.resolve_n_jobs(1, large) == 1
    assert shortest_paths.default_n_jobs(large) == cpus


def test_default_n_jobs_stays_in_one_process_when_this_one_is_large(monkeypatch) -> None:
    n = 4000
    limit = shortest_paths.FORK_RESIDENT_FACTOR * 4 * n * n  # 512 MB
    cpus = parallel.available_cpus()
    monkeypatch.setattr(parallel, "resident_bytes", lambda: limit)
    assert shortest_paths.default_n_jobs(n) == cpus
    assert shortest_paths.resolve_n_jobs(None, n) == cpus
    monkeypatch.setattr(parallel, "resident_bytes", lambda: limit + 1)
    assert shortest_paths.default_n_jobs(n) == 1
    assert shortest_paths.resolve_n_jobs(None, n) == 1
    assert shortest_paths.resolve_n_jobs(2, n) == 2  # a number asked for is kept
    assert shortest_paths.default_n_jobs(2 * n) == cpus  # four times the matrix: forks again
    monkeypatch.setattr(parallel, "resident_bytes", lambda: None)  # unknown: as before
    assert shortest_paths.default_n_jobs(n) == cpus


@pytest.mark.skipif(not os.path.exists("/proc/self/statm"), reason="Linux /proc only")
def test_resident_bytes_counts_the_pages_this_process_touched() -> None:
    import mmap

    size = 200 * 2**20
    before = parallel.resident_bytes()
    with mmap.mmap(-1, size) as block:  # a fresh mapping: its pages are new to the process
        for offset in range(0, size, mmap.PAGESIZE):
            block[offset] = 1
        after = parallel.resident_bytes()
    assert before is not None and after is not None
    assert after - before > 150 * 2**20


def _in_pool_worker(graph: sp.csr_matrix) -> tuple[int, int, bool, np.ndarray]:
    return (
        shortest_paths.default_n_jobs(10_000),
        shortest_paths.resolve_n_jobs(2, 10_000),
        multiprocessing.current_process().daemon,
        shortest_paths.all_pairs_shortest_paths(graph, n_jobs=2),
    )


def test_runs_inside_daemonic_pool_worker_without_nesting(monkeypatch) -> None:
    monkeypatch.setattr(shortest_paths, "PARALLEL_MIN_FACES", 0)  # inherited by the forked pool
    graph = mesh_graph(heightfield(20, 20))
    want = shortest_paths.all_pairs_shortest_paths(graph, n_jobs=1)
    with multiprocessing.get_context("fork").Pool(1) as pool:
        default, asked_two, daemon, got = pool.apply(_in_pool_worker, (graph,))
    assert daemon
    assert default == 1 and asked_two == 1
    assert np.array_equal(got, want)


def test_nested_workers_inside_process_pool_executor(monkeypatch) -> None:
    # ProcessPoolExecutor workers are not daemonic: an explicit n_jobs=2 forks
    # inside them, the default stays in one process (the pool keeps the CPUs busy)
    monkeypatch.setattr(shortest_paths, "PARALLEL_MIN_FACES", 0)
    graph = mesh_graph(heightfield(20, 20))
    want = shortest_paths.all_pairs_shortest_paths(graph, n_jobs=1)
    context = multiprocessing.get_context("fork")
    with concurrent.futures.ProcessPoolExecutor(2, mp_context=context) as pool:
        futures = [pool.submit(_in_pool_worker, graph) for _ in range(2)]
        results = [f.result(timeout=120) for f in futures]
    for default, asked_two, daemon, got in results:
        assert not daemon
        assert default == 1 and asked_two == 2
        assert np.array_equal(got, want)


def test_failing_or_dying_worker_raises_instead_of_hanging() -> None:
    def boom(w: int) -> None:
        if w == 1:
            raise ValueError("kaboom in worker")

    with pytest.raises(RuntimeError, match="kaboom in worker"):
        parallel.run_phases([lambda w: None, boom, lambda w: None], 2)

    def die(w: int) -> None:
        if w == 1:
            os._exit(3)

    with pytest.raises(RuntimeError, match="exit code 3"):
        parallel.run_phases([die, lambda w: None], 2)
    assert not multiprocessing.active_children()


def test_falls_back_to_one_process_when_fork_fails(monkeypatch, caplog) -> None:
    monkeypatch.setattr(shortest_paths, "PARALLEL_MIN_FACES", 0)
    graph = mesh_graph(heightfield(20, 20))
    want = shortest_paths.all_pairs_shortest_paths(graph, n_jobs=1)

    def refuse(self) -> None:
        raise OSError(12, "Cannot allocate memory")

    monkeypatch.setattr(multiprocessing.context.ForkProcess, "start", refuse)
    with caplog.at_level("WARNING", logger="meshseg.algorithms.shortest_paths"):
        got = shortest_paths.all_pairs_shortest_paths(graph, n_jobs=2)
    assert "cannot run 2 worker processes" in caplog.text
    assert np.array_equal(got, want)
