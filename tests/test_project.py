"""Labels found on a simplified working mesh carry back to every face of the full mesh."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from meshseg.algorithms.decimation import simplify_mesh
from meshseg.algorithms.projection import nearest_face_labels
from meshseg.errors import StageError

from shapes import body_with_limbs, limbs_with_joints

DIRECTIONS = np.array([[1.0, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]) / np.sqrt(3)
CAP_PLANE = np.sqrt(1.0 - 0.3**2)  # limbs of radius 0.3 leave the unit body beyond this


def _analytic_labels(mesh: trimesh.Trimesh) -> np.ndarray:
    """Part of each face of (an approximation of) the default body_with_limbs."""
    along = mesh.triangles_center @ DIRECTIONS.T
    return np.where(along.max(axis=1) > CAP_PLANE, along.argmax(axis=1) + 1, 0)


Labelled = tuple[trimesh.Trimesh, np.ndarray, trimesh.Trimesh]


@pytest.fixture(scope="module")
def labelled() -> Labelled:
    full, truth = body_with_limbs(4, target_faces=20000, directions=DIRECTIONS)
    working = simplify_mesh(full, 2000)
    return full, truth, working


def _exact_labels(working: trimesh.Trimesh, labels: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Label of the working triangle closest to each point, by brute force."""
    tri = np.asarray(working.triangles)
    rep_points = np.repeat(points, len(tri), axis=0)
    closest = trimesh.triangles.closest_point(np.tile(tri, (len(points), 1, 1)), rep_points)
    dist = np.linalg.norm(closest - rep_points, axis=1).reshape(len(points), len(tri))
    return labels[np.argmin(dist, axis=1)]


def test_analytic_labels_match_the_shape_truth(labelled: Labelled) -> None:
    full, truth, _ = labelled
    assert np.mean(_analytic_labels(full) == truth) > 0.999


@pytest.mark.parametrize("candidates", [1, 4])
def test_projection_recovers_ground_truth(labelled: Labelled, candidates: int) -> None:
    full, truth, working = labelled
    working_labels = _analytic_labels(working)
    projected = nearest_face_labels(working, working_labels, full, candidates=candidates)
    assert projected.dtype == np.int64
    assert projected.shape == (len(full.faces),)
    assert set(np.unique(projected)) == set(range(5))
    assert np.mean(projected == truth) > (0.98 if candidates == 1 else 0.995)


def test_candidates_agree_better_with_exact_closest_triangle(labelled: Labelled) -> None:
    full, _, working = labelled
    working_labels = _analytic_labels(working)
    rng = np.random.default_rng(1)
    # sample faces near part boundaries, where the two methods can differ
    boundary = np.nonzero(np.abs(full.triangles_center @ DIRECTIONS.T - CAP_PLANE).min(1) < 0.1)[0]
    sample = rng.choice(boundary, 300, replace=False)
    exact = _exact_labels(working, working_labels, full.triangles_center[sample])
    plain = nearest_face_labels(working, working_labels, full)[sample]
    refined = nearest_face_labels(working, working_labels, full, candidates=4, chunk=999)[sample]
    assert np.mean(refined == exact) >= np.mean(plain == exact)
    assert np.mean(refined == exact) > 0.99
    assert np.mean(plain == exact) > 0.9


def test_fine_labels_survive_coarse_working_mesh() -> None:
    full, _, fine = limbs_with_joints(target_faces=12000)
    working = simplify_mesh(full, 3000)
    # label the working mesh from the truth, then carry it back
    working_labels = nearest_face_labels(full, fine, working, candidates=4)
    back = nearest_face_labels(working, working_labels, full)
    assert np.mean(back == fine) > 0.97


def test_same_mesh_returns_labels_unchanged(labelled: Labelled) -> None:
    full, truth, _ = labelled
    out = nearest_face_labels(full, truth, full)
    assert np.array_equal(out, truth)
    out[:] = -1  # a new array, not a view of the input
    assert truth.min() == 0
    copy = trimesh.Trimesh(full.vertices.copy(), full.faces.copy(), process=False)
    shuffled = np.random.default_rng(0).permutation(truth)  # not recoverable geometrically
    assert np.array_equal(nearest_face_labels(full, shuffled, copy), shuffled)


def test_float_integer_labels_are_accepted(labelled: Labelled) -> None:
    full, truth, working = labelled
    labels = _analytic_labels(working).astype(np.float64)
    out = nearest_face_labels(working, labels, full)
    assert out.dtype == np.int64
    assert np.mean(out == truth) > 0.97


def test_bad_inputs_are_errors(labelled: Labelled) -> None:
    full, truth, working = labelled
    with pytest.raises(StageError, match="labels"):
        nearest_face_labels(working, truth, full)  # labels of the wrong mesh
    with pytest.raises(StageError, match="integers"):
        nearest_face_labels(working, np.full(len(working.faces), 0.5), full)
    with pytest.raises(StageError, match="candidates"):
        nearest_face_labels(working, _analytic_labels(working), full, candidates=0)
    empty = trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), process=False)
    with pytest.raises(StageError, match="no faces"):
        nearest_face_labels(empty, np.zeros(0, dtype=np.int64), full)
    with pytest.raises(StageError, match="nearest faces"):
        nearest_face_labels(working, _analytic_labels(working), full, nearest=np.zeros(3, int))


def test_the_stage_finds_the_same_labels_with_the_nearest_faces_found_beside(
    labelled: Labelled, monkeypatch
) -> None:
    # on a large input the runner starts the nearest-face query in a thread when
    # simplify has replaced the mesh; here the threshold is lowered to this mesh
    import threading

    import meshseg.pipeline.runner as runner
    import meshseg.stages.project as project
    from meshseg.pipeline.config import config_from_data
    from meshseg.pipeline.runner import Pipeline, RunHooks

    full, _, _ = labelled
    stages = ["simplify", "distance", "affinity", {"embed": {"k": 5}}, "seed", "kmeans", "project"]
    spec = config_from_data({"stages": stages})
    threads: list[str] = []
    query = project.nearest_working_faces

    def recorded(*args, **kwargs):
        threads.append(threading.current_thread().name)
        return query(*args, **kwargs)

    monkeypatch.setattr(project, "nearest_working_faces", recorded)
    plain = Pipeline.from_spec(spec).run(full, hooks=RunHooks())
    monkeypatch.setattr(runner, "BACKGROUND_FULL_FACES", 0)
    beside = Pipeline.from_spec(spec).run(full, hooks=RunHooks())
    assert threads == ["MainThread", "meshseg-nearest-faces"]
    np.testing.assert_array_equal(beside.labels, plain.labels)
    assert len(np.unique(plain.labels)) == 5


def test_the_nearest_faces_found_a_chunk_at_a_time_are_the_ones_found_at_once(
    labelled: Labelled, monkeypatch: pytest.MonkeyPatch
) -> None:
    from scipy.spatial import cKDTree

    import meshseg.algorithms.projection as projection
    from meshseg.mesh.geometry import face_centroids

    full, _, working = labelled
    tree = cKDTree(face_centroids(working.vertices, working.faces))
    _, at_once = tree.query(face_centroids(full.vertices, full.faces))
    monkeypatch.setattr(projection, "QUERY_CHUNK", 777)  # many chunks, the last one short
    found = projection.nearest_working_faces(working, full)
    assert found.dtype == np.int64 and len(found) == len(full.faces)
    assert np.array_equal(found, at_once)
