"""Nyström spectral embedding (meshseg.algorithms.nystrom) against a dense reference."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.cluster.vq import kmeans2
from scipy.linalg import subspace_angles
from scipy.sparse import csgraph

from meshseg.algorithms.nystrom import (
    kernel_function,
    landmark_distances,
    mean_distance_estimate,
    nystrom_embedding,
)
from meshseg.errors import MeshsegError
from meshseg.mesh.geometry import dual_graph

from shapes import body_with_limbs, t_shape

K = 5


def face_graph(mesh) -> sp.csr_matrix:
    graph = dual_graph(mesh)
    return graph.adjacency(graph.katz_tal_weights(0.5, 0.15))


def adjusted_rand(a: np.ndarray, b: np.ndarray) -> float:
    """Adjusted Rand index (Hubert & Arabie) of two labelings."""
    _, ai = np.unique(a, return_inverse=True)
    _, bi = np.unique(b, return_inverse=True)
    table = np.zeros((ai.max() + 1, bi.max() + 1))
    np.add.at(table, (ai, bi), 1)

    def pairs(x: np.ndarray) -> float:
        return float((x * (x - 1) / 2).sum())

    both, rows, cols = pairs(table), pairs(table.sum(1)), pairs(table.sum(0))
    expected = rows * cols / (len(a) * (len(a) - 1) / 2)
    return (both - expected) / (0.5 * (rows + cols) - expected)


def kmeans_labels(points: np.ndarray, k: int) -> np.ndarray:
    """Lowest-inertia labels of five seeded k-means++ runs."""
    best = None
    for seed in range(5):
        centres, labels = kmeans2(points, k, seed=np.random.default_rng(seed), minit="++")
        inertia = float(((points - centres[labels]) ** 2).sum())
        if best is None or inertia < best[0]:
            best = (inertia, labels)
    return best[1]


def dense_reference(graph: sp.csr_matrix, k: int, kernel: str):
    """Eigenvalues (k,), eigenvectors (n, k) of the dense N, and sigma (mean distance)."""
    dist = csgraph.dijkstra(graph)
    sigma = float(dist.mean())
    w = kernel_function(kernel)(dist.astype(np.float32), sigma).astype(np.float64)
    scale = 1.0 / np.sqrt(w.sum(axis=1))
    n_mat = w * scale[:, None] * scale[None, :]
    values, vectors = spla.eigsh(n_mat, k=k, which="LA", v0=np.ones(len(w)))
    order = np.argsort(values)[::-1]
    return values[order], vectors[:, order], sigma


@pytest.fixture(scope="module")
def limbs():
    mesh, truth = body_with_limbs(4, 2000)
    graph = face_graph(mesh)
    return graph, truth, {kernel: dense_reference(graph, K, kernel) for kernel in ("gaussian",)}


@pytest.fixture(scope="module")
def tee():
    mesh, truth = t_shape(2500)
    graph = face_graph(mesh)
    return graph, truth, dense_reference(graph, 4, "laplace")


@pytest.mark.parametrize("sampling", ["farthest", "uniform"])
def test_nystrom_agrees_with_the_dense_embedding(limbs, sampling):
    graph, truth, refs = limbs
    values, vectors, sigma = refs["gaussian"]
    result = nystrom_embedding(
        graph, K, 300, "gaussian", rng=np.random.default_rng(0), sampling=sampling
    )
    n = graph.shape[0]
    assert result.embedding.shape == (n, K) and result.embedding.dtype == np.float64
    assert np.allclose(np.linalg.norm(result.embedding, axis=1), 1.0)
    assert np.allclose(result.vectors.T @ result.vectors, np.eye(K), atol=1e-6)
    # the same subspace, eigenvalues and sigma as the dense path
    assert np.degrees(subspace_angles(vectors, result.vectors)).max() < 5.0
    assert np.allclose(result.eigenvalues, values, atol=0.01)
    assert result.sigma == pytest.approx(sigma, rel=0.02)
    # and the same segmentation
    dense_rows = vectors / np.linalg.norm(vectors, axis=1, keepdims=True)
    dense_labels = kmeans_labels(dense_rows, K)
    nystrom_labels = kmeans_labels(result.embedding, K)
    assert adjusted_rand(dense_labels, nystrom_labels) > 0.95
    assert adjusted_rand(truth, nystrom_labels) > 0.9


def test_nystrom_agrees_on_another_shape_and_kernel(tee):
    graph, truth, (values, vectors, _) = tee
    result = nystrom_embedding(graph, 4, 200, "laplace", rng=np.random.default_rng(1))
    assert np.degrees(subspace_angles(vectors, result.vectors)).max() < 5.0
    dense_labels = kmeans_labels(vectors / np.linalg.norm(vectors, axis=1, keepdims=True), 4)
    nystrom_labels = kmeans_labels(result.embedding, 4)
    assert adjusted_rand(dense_labels, nystrom_labels) > 0.95
    assert adjusted_rand(truth, nystrom_labels) > 0.9
    assert np.allclose(result.eigenvalues, values, atol=0.01)


def test_all_faces_as_landmarks_is_the_dense_embedding():
    mesh, _ = body_with_limbs(3, 400)
    graph = face_graph(mesh)
    n = graph.shape[0]
    values, vectors, sigma = dense_reference(graph, 4, "gaussian")
    result = nystrom_embedding(graph, 4, n, "gaussian", sigma=sigma, rng=np.random.default_rng(0))
    assert np.array_equal(np.sort(result.landmarks), np.arange(n))
    assert np.allclose(result.eigenvalues, values, atol=1e-5)
    assert np.degrees(subspace_angles(vectors, result.vectors)).max() < 0.5


def test_nystrom_is_deterministic_for_a_seed(limbs):
    graph, _, _ = limbs
    a = nystrom_embedding(graph, K, 100, rng=np.random.default_rng(5))
    b = nystrom_embedding(graph, K, 100, rng=np.random.default_rng(5))
    c = nystrom_embedding(graph, K, 100, rng=np.random.default_rng(6))
    assert np.array_equal(a.landmarks, b.landmarks)
    assert np.array_equal(a.embedding, b.embedding)
    assert not np.array_equal(a.landmarks, c.landmarks)
    # signs are fixed: the largest-magnitude entry of each vector is positive
    idx = np.argmax(np.abs(a.vectors), axis=0)
    assert np.all(a.vectors[idx, np.arange(K)] > 0)


def test_kernels_by_name_and_callable(limbs):
    graph, _, _ = limbs
    d = np.array([0.0, 1.0, 2.0], dtype=np.float32)
    assert np.allclose(kernel_function("literal")(d, 2.0), np.exp(-d / 8.0))
    assert np.allclose(kernel_function("gaussian")(d, 2.0), np.exp(-(d**2) / 8.0))
    assert np.allclose(kernel_function("laplace")(d, 2.0), np.exp(-d / 2.0))
    by_name = nystrom_embedding(graph, K, 80, "laplace", sigma=30.0, rng=np.random.default_rng(2))
    by_callable = nystrom_embedding(
        graph, K, 80, lambda x, s: np.exp(-x / s), sigma=30.0, rng=np.random.default_rng(2)
    )
    assert by_name.sigma == by_callable.sigma == 30.0
    assert np.allclose(by_name.embedding, by_callable.embedding, atol=1e-5)


def test_farthest_point_landmarks_spread_out_and_sigma_estimate(limbs):
    graph, _, refs = limbs
    sigma = refs["gaussian"][2]
    far, far_dist = landmark_distances(graph, 40, np.random.default_rng(0), "farthest")
    uni, uni_dist = landmark_distances(graph, 40, np.random.default_rng(0), "uniform")
    assert len(np.unique(far)) == 40 and len(np.unique(uni)) == 40
    assert far_dist.shape == (40, graph.shape[0]) and far_dist.dtype == np.float32
    assert np.allclose(far_dist[:, far], far_dist[:, far].T, rtol=1e-5)

    def coverage(dist: np.ndarray) -> float:
        return float(dist.min(axis=0).max())  # farthest any face is from a landmark

    assert coverage(far_dist) < coverage(uni_dist)
    # the Voronoi-weighted mean estimates the all-pairs mean from either sample
    assert mean_distance_estimate(far_dist) == pytest.approx(sigma, rel=0.02)
    assert mean_distance_estimate(uni_dist) == pytest.approx(sigma, rel=0.02)


def test_memory_grows_with_n_times_m_not_n_squared():
    mesh, _ = body_with_limbs(4, 20_000)
    graph = face_graph(mesh)
    n, m = graph.shape[0], 40
    tracemalloc.start()
    result = nystrom_embedding(graph, K, m, rng=np.random.default_rng(0))
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert result.embedding.shape == (n, K)
    assert peak < 3 * n * m * 8  # a few (n, m) float32 arrays at most
    assert peak < 0.02 * n * n * 4  # far below one n x n float32 matrix


def test_disconnected_graph_is_reported():
    a, _ = body_with_limbs(2, 300)
    graph = face_graph(a)
    both = sp.block_diag([graph, graph]).tocsr()
    for sampling in ("farthest", "uniform"):
        with pytest.raises(MeshsegError, match="not connected"):
            nystrom_embedding(both, 3, 50, rng=np.random.default_rng(0), sampling=sampling)


def test_bad_arguments_are_reported(limbs):
    graph, _, _ = limbs
    rng = np.random.default_rng(0)
    with pytest.raises(MeshsegError, match="rng"):
        nystrom_embedding(graph, K, 50)
    with pytest.raises(MeshsegError, match="k must"):
        nystrom_embedding(graph, 60, 50, rng=rng)
    with pytest.raises(MeshsegError, match="n_landmarks"):
        nystrom_embedding(graph, K, 0, rng=rng)
    with pytest.raises(MeshsegError, match="kernel"):
        nystrom_embedding(graph, K, 50, "cosine", rng=rng)
    with pytest.raises(MeshsegError, match="sampling"):
        nystrom_embedding(graph, K, 50, rng=rng, sampling="random")
    with pytest.raises(MeshsegError, match="sigma"):
        nystrom_embedding(graph, K, 50, sigma=-1.0, rng=rng)
    with pytest.raises(MeshsegError, match="square"):
        nystrom_embedding(graph[:, :-1], K, 50, rng=rng)
