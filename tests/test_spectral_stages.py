"""Affinity, embed, seed and kmeans stages tested alone on small known inputs."""

from __future__ import annotations

import numpy as np
import pytest

from meshseg.algorithms.kernels import affinity_matrix, mean_distance
from meshseg.algorithms.segment_count import allocate_segments
from meshseg.algorithms.spectral import (
    DENSE_EIGEN_FACES,
    choose_k,
    deterministic_signs,
    leading_eigenvectors,
    minmax_order,
    minmax_seeds,
    normalize_affinity,
    normalize_rows,
    symmetric_operator,
)
from meshseg.stages.kmeans import kmeans


def blob_distances(sizes=(30, 40, 50), gap=10.0, seed=0) -> tuple[np.ndarray, np.ndarray]:
    """Distances of points in well separated 1-D blobs, and their blob labels."""
    rng = np.random.default_rng(seed)
    labels = np.repeat(np.arange(len(sizes)), sizes)
    x = labels * gap + rng.uniform(0, 1, len(labels))
    return np.abs(x[:, None] - x[None, :]).astype(np.float32), labels


@pytest.mark.parametrize(
    ("kernel", "formula"),
    [
        ("literal", lambda d, s: np.exp(-d / (2 * s * s))),
        ("gaussian", lambda d, s: np.exp(-(d**2) / (2 * s * s))),
        ("laplace", lambda d, s: np.exp(-d / s)),
    ],
)
def test_affinity_kernels_match_their_formulas(kernel, formula) -> None:
    d, _ = blob_distances()
    expected_sigma = d.astype(np.float64).mean()
    w, sigma = affinity_matrix(d.copy(), kernel)
    assert sigma == pytest.approx(expected_sigma, rel=1e-6)
    np.testing.assert_allclose(w, formula(d.astype(np.float64), sigma), rtol=1e-5, atol=1e-7)
    assert w.dtype == np.float32
    np.testing.assert_array_equal(np.diag(w), 1.0)


def test_affinity_in_place_and_explicit_sigma() -> None:
    d, _ = blob_distances()
    buffer = d.copy()
    w, sigma = affinity_matrix(buffer, "laplace", sigma=2.0, out=buffer)
    assert w is buffer and sigma == 2.0
    np.testing.assert_allclose(w, np.exp(-d / 2.0), rtol=1e-6)
    assert mean_distance(np.zeros((0, 0), np.float32)) == 0.0


def test_literal_kernel_is_nearly_flat_at_mesh_scale() -> None:
    # the warning: distances with a mean of about 29 give W close to 1
    d = np.linspace(0, 87, 400, dtype=np.float32)
    d = np.abs(d[:, None] - d[None, :])
    w, sigma = affinity_matrix(d, "literal")
    assert sigma == pytest.approx(29.0, rel=0.01)
    assert w.min() > 0.94
    g, _ = affinity_matrix(d, "gaussian")
    assert g.min() < 0.2


def test_normalized_affinity_has_top_eigenvalue_one() -> None:
    d, _ = blob_distances()
    w, _ = affinity_matrix(d, "gaussian")
    degree = w.sum(1, dtype=np.float64)
    n = normalize_affinity(w.copy())
    np.testing.assert_allclose(n, w / np.sqrt(np.outer(degree, degree)), rtol=1e-5)
    values, vectors = leading_eigenvectors(n, 3, np.random.default_rng(0))
    assert values[0] == pytest.approx(1.0, abs=1e-5)
    assert np.all(np.diff(values) <= 1e-9)
    top = np.sqrt(degree) / np.linalg.norm(np.sqrt(degree))
    assert abs(vectors[:, 0] @ top) == pytest.approx(1.0, abs=1e-4)


def test_eigenvectors_repeat_exactly_and_signs_are_fixed() -> None:
    rng = np.random.default_rng(1)
    a = rng.normal(size=(400, 400)).astype(np.float32)
    a = (a + a.T) / 2
    v1 = leading_eigenvectors(a, 4, np.random.default_rng(5))[1]
    v2 = leading_eigenvectors(a, 4, np.random.default_rng(5))[1]
    np.testing.assert_array_equal(v1, v2)
    flipped = deterministic_signs(-v1)
    np.testing.assert_allclose(flipped, v1)
    biggest = v1[np.argmax(np.abs(v1), axis=0), np.arange(4)]
    assert np.all(biggest > 0)


def test_rows_are_normalized_to_unit_length() -> None:
    v = np.array([[3.0, 4.0], [0.0, 0.0], [1.0, 0.0]])
    np.testing.assert_allclose(normalize_rows(v), [[0.6, 0.8], [0.0, 0.0], [1.0, 0.0]])


def test_minmax_picks_the_least_associated_pair_first() -> None:
    angles = np.array([0.0, 0.1, np.pi, 0.05, np.pi / 2 + 0.02, np.pi + 0.03])
    v = np.column_stack([np.cos(angles), np.sin(angles)])
    seeds, curve = minmax_seeds(v, 3)
    assert set(seeds[:2].tolist()) in ({0, 2}, {1, 5}, {0, 5}, {1, 2})
    assert curve[1] == pytest.approx(np.min(v @ v.T), abs=1e-12)
    assert seeds[2] == 4  # the point furthest from both ends of the first pair
    assert np.all(np.diff(curve[1:]) >= 0)


def test_minmax_order_ties_go_to_the_lowest_index() -> None:
    sim = np.ones((4, 4))
    sim[0, 3] = sim[3, 0] = 0.0
    picks, _ = minmax_order(lambda idx: sim[idx], 4, 3)
    assert picks.tolist() == [0, 3, 1]


def test_kmeans_recovers_separated_clusters_from_minmax_seeds() -> None:
    rng = np.random.default_rng(0)
    centers = np.eye(3)
    truth = rng.integers(0, 3, 300)
    points = normalize_rows(centers[truth] + rng.normal(scale=0.1, size=(300, 3)))
    seeds, _ = minmax_seeds(points, 3)
    labels, _, iterations = kmeans(points, points[seeds])
    assert iterations < 20
    # each found cluster is exactly one true cluster
    table = np.zeros((3, 3), int)
    np.add.at(table, (labels, truth), 1)
    assert sorted(table.max(axis=1).tolist()) == sorted(np.bincount(truth).tolist())


def test_kmeans_restarts_an_empty_cluster() -> None:
    points = np.array([[0.0, 0], [0.1, 0], [5, 5], [5.1, 5]])
    initial = np.array([[0.0, 0], [100.0, 100], [5.0, 5]])
    labels, _, _ = kmeans(points, initial)
    assert len(np.unique(labels)) == 3


def test_choose_k_stops_before_the_sharpest_rise() -> None:
    # two representatives far apart, then three more, then one close to the others
    curve = np.array([np.nan, 0.05, 0.06, 0.06, 0.07, 0.95, 0.96])
    k, ratios = choose_k(curve, jump=3.0)
    assert k == 5
    assert len(ratios) == 5
    flat = np.array([np.nan, 0.5, 0.55, 0.6, 0.62])
    assert choose_k(flat, jump=3.0, k_min=1)[0] == 1
    # with k_min 2 the sharpest rise decides even when it is below the threshold
    assert choose_k(flat, jump=3.0, k_min=2)[0] == 3
    assert choose_k(curve, jump=3.0, k_min=1)[0] == 5


def test_allocate_segments_by_area() -> None:
    assert allocate_segments(6, np.array([0.5, 0.3, 0.2])).tolist() == [3, 2, 1]
    assert allocate_segments(2, np.array([0.5, 0.3, 0.2])).tolist() == [1, 1, 1]
    assert allocate_segments(10, np.array([0.7, 0.3])).tolist() == [7, 3]
    assert allocate_segments(4, np.array([0.97, 0.01, 0.01, 0.01])).tolist() == [1, 1, 1, 1]
    assert allocate_segments(5, np.array([0.97, 0.01, 0.01, 0.01])).tolist() == [2, 1, 1, 1]


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("order", ["C", "F"])
def test_symmetric_operator_multiplies_from_one_triangle(dtype, order) -> None:
    rng = np.random.default_rng(3)
    a = rng.normal(size=(50, 50))
    a = (a + a.T) / 2
    x = rng.normal(size=50).astype(dtype)
    expected = a.astype(dtype) @ x
    # garbage in the triangle the product does not read: a product that read it would differ
    garbage = np.full((50, 50), 1e3)
    if order == "C":  # row-major: read on and below the diagonal
        stored = np.array(np.tril(a) + np.triu(garbage, 1), dtype=dtype, order="C")
    else:  # column-major: read on and above the diagonal
        stored = np.array(np.triu(a) + np.tril(garbage, -1), dtype=dtype, order="F")
    op = symmetric_operator(stored)
    assert not isinstance(op, np.ndarray)
    rtol = 1e-5 if dtype == np.float32 else 1e-12
    np.testing.assert_allclose(op.matvec(x), expected, rtol=rtol, atol=rtol)
    np.testing.assert_allclose(op.matvec(x[:, None]).ravel(), expected, rtol=rtol, atol=rtol)


def test_symmetric_operator_leaves_other_matrices_as_they_are() -> None:
    ints = np.eye(4, dtype=np.int64)
    strided = np.eye(8, dtype=np.float32)[::2, ::2]
    assert symmetric_operator(ints) is ints
    assert symmetric_operator(strided) is strided


def test_arpack_route_matches_the_dense_decomposition() -> None:
    n = DENSE_EIGEN_FACES + 200
    rng = np.random.default_rng(4)
    a = rng.normal(size=(n, n))
    a = ((a + a.T) / 2).astype(np.float32)
    values, vectors = leading_eigenvectors(a, 5, np.random.default_rng(0))
    exact_values, exact_vectors = np.linalg.eigh(a.astype(np.float64))
    np.testing.assert_allclose(values, exact_values[::-1][:5], rtol=1e-4)
    overlap = np.abs(np.sum(vectors * exact_vectors[:, ::-1][:, :5], axis=0))
    np.testing.assert_allclose(overlap, 1.0, atol=1e-3)
