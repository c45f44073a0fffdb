"""The large-mesh path: simplify, project and refine on a 200k-face shape with known parts.

The working labels are the ground truth carried to the simplified mesh, so
what is measured is what simplification, projection and refinement do to a
correct segmentation: the coarse (nearest-centroid) projection zig-zags
around the creases by about one working-mesh edge, and refinement must pull
the boundaries back onto the concave creases where the parts meet.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import trimesh
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

import meshseg.algorithms.decimation as simplify_module
from meshseg.algorithms.decimation import simplify_mesh
from meshseg.algorithms.projection import nearest_face_labels
from meshseg.algorithms.refine import prepare_refinement, refine_boundaries
from meshseg.errors import MeshsegError, StageError
from meshseg.mesh.geometry import face_adjacency, face_centroids, face_components
from meshseg.pipeline.state import State
from meshseg.stages.project import REFINEMENT_DATA, ProjectStage
from meshseg.stages.simplify import SimplifyStage

from shapes import body_with_limbs

N_FACES = 200_000
WORKING_FACES = 4000


class Run:
    """The shape, its truth, and the stage-by-stage results of one run."""

    def __init__(self) -> None:
        self.mesh, self.truth = body_with_limbs(4, N_FACES)
        state = State(mesh=self.mesh, full_mesh=self.mesh, rng=np.random.default_rng(0))
        project = ProjectStage()
        for name, compute in project.full_mesh_needs().items():  # as the runner does
            state.full_mesh_memo.want(name, compute)
        state = SimplifyStage(target_faces=WORKING_FACES).run(state)
        self.working = state.mesh
        self.prepared_ahead = REFINEMENT_DATA in state.full_mesh_memo
        # the truth on the working mesh: label of the nearest full face
        full_tree = cKDTree(face_centroids(self.mesh.vertices, self.mesh.faces))
        nearest = full_tree.query(face_centroids(self.working.vertices, self.working.faces))[1]
        self.working_labels = self.truth[nearest]
        state.labels = self.working_labels
        self.coarse = nearest_face_labels(self.working, self.working_labels, self.mesh)
        self.refined = project.run(state).labels


@pytest.fixture(scope="module")
def run() -> Run:
    return Run()


def _boundary_midpoints(mesh: trimesh.Trimesh, labels: np.ndarray) -> np.ndarray:
    """Midpoints (b, 3) of the mesh edges between faces of different labels."""
    pairs, edges = face_adjacency(mesh.faces)
    cut = labels[pairs[:, 0]] != labels[pairs[:, 1]]
    v = np.asarray(mesh.vertices)
    return 0.5 * (v[edges[cut, 0]] + v[edges[cut, 1]])


def _crease_distance(mesh: trimesh.Trimesh, labels: np.ndarray, truth: np.ndarray) -> float:
    """Mean distance from the boundary edges of ``labels`` to the nearest true boundary edge."""
    true_tree = cKDTree(_boundary_midpoints(mesh, truth))
    return float(true_tree.query(_boundary_midpoints(mesh, labels))[0].mean())


def _pieces_per_label(mesh: trimesh.Trimesh, labels: np.ndarray) -> np.ndarray:
    """Number of connected pieces of every label present, (k,)."""
    pairs, _ = face_adjacency(mesh.faces)
    same = pairs[labels[pairs[:, 0]] == labels[pairs[:, 1]]]
    n = len(labels)
    graph = sp.coo_matrix((np.ones(len(same)), (same[:, 0], same[:, 1])), shape=(n, n))
    _, piece = csgraph.connected_components(graph, directed=False)
    first_label = np.unique(np.stack([labels, piece], axis=1), axis=0)[:, 0]
    return np.bincount(first_label)[np.unique(labels)]


def test_the_shape_is_large_and_the_working_mesh_small(run: Run) -> None:
    assert len(run.mesh.faces) > 0.95 * N_FACES
    assert abs(len(run.working.faces) - WORKING_FACES) <= 0.05 * WORKING_FACES
    assert set(np.unique(run.truth).tolist()) == {0, 1, 2, 3, 4}
    # the working mesh carries every part
    assert set(np.unique(run.working_labels).tolist()) == {0, 1, 2, 3, 4}


def test_refined_labels_are_one_per_face(run: Run) -> None:
    assert run.refined.shape == (len(run.mesh.faces),)
    assert np.issubdtype(run.refined.dtype, np.integer)
    assert set(np.unique(run.refined).tolist()) == {0, 1, 2, 3, 4}


def test_refinement_recovers_the_parts_at_least_as_well_as_projection(run: Run) -> None:
    coarse = np.mean(run.coarse == run.truth)
    refined = np.mean(run.refined == run.truth)
    assert coarse > 0.97  # the coarse result is already close: errors sit on the boundaries
    assert refined >= coarse
    assert refined > 0.998


def test_refinement_moves_boundaries_onto_the_creases(run: Run) -> None:
    before = _crease_distance(run.mesh, run.coarse, run.truth)
    after = _crease_distance(run.mesh, run.refined, run.truth)
    # a working-mesh edge is ~sqrt(area / (0.43 * faces)); the coarse error is a fraction of it
    working_edge = float(np.sqrt(run.working.area / (0.433 * len(run.working.faces))))
    assert before > 0.05 * working_edge
    assert after < 0.5 * before


def test_every_refined_segment_is_connected(run: Run) -> None:
    assert np.all(_pieces_per_label(run.mesh, run.refined) == 1)


def test_refinement_data_was_prepared_while_decimating(run: Run) -> None:
    if not simplify_module._can_fork_worker():
        pytest.skip("no fork here: the decimation cannot run beside other work")
    assert run.prepared_ahead
    # and it changes nothing: the project stage's own refinement (its band width and
    # eta) from scratch, without the prepared data, gives the same labels
    stage = ProjectStage()
    again = refine_boundaries(run.mesh, run.coarse, stage.band_width, stage.eta)
    assert np.array_equal(again, run.refined)


def test_forked_decimation_gives_the_in_process_result(
    run: Run, monkeypatch: pytest.MonkeyPatch
) -> None:
    if not simplify_module._can_fork_worker():
        pytest.skip("no fork here")
    called = []
    forked = simplify_mesh(run.mesh, WORKING_FACES, beside=lambda: called.append(True))
    assert called == [True]
    monkeypatch.setattr(simplify_module, "OVERLAP_MIN_FACES", 10 * N_FACES)
    here = simplify_mesh(run.mesh, WORKING_FACES, beside=lambda: called.append(False))
    assert called == [True]  # beside is skipped when nothing runs beside it
    assert np.array_equal(forked.vertices, here.vertices)
    assert np.array_equal(forked.faces, here.faces)


def test_prepared_data_is_checked_against_the_mesh(run: Run) -> None:
    other = trimesh.Trimesh(run.mesh.vertices.copy(), run.mesh.faces.copy(), process=False)
    prepared = prepare_refinement(other)
    with pytest.raises(MeshsegError, match="another mesh"):
        refine_boundaries(run.mesh, run.coarse, 0.04, 0.15, prepared=prepared)


def test_two_step_decimation_reaches_the_target_and_keeps_the_parts(run: Run) -> None:
    working = simplify_mesh(run.mesh, WORKING_FACES, prestep=5.0)
    assert abs(len(working.faces) - WORKING_FACES) <= 0.05 * WORKING_FACES
    assert working.is_watertight
    assert int(face_components(working).max()) == 0
    # not the direct result, but as good a working mesh: refinement recovers the parts
    assert not np.array_equal(working.vertices, run.working.vertices)
    tree = cKDTree(face_centroids(run.mesh.vertices, run.mesh.faces))
    labels = run.truth[tree.query(face_centroids(working.vertices, working.faces))[1]]
    coarse = nearest_face_labels(working, labels, run.mesh)
    refined = refine_boundaries(run.mesh, coarse, 0.04, 0.15)
    assert np.mean(refined == run.truth) >= np.mean(coarse == run.truth)
    assert np.mean(refined == run.truth) > 0.998


def test_prestep_must_be_a_factor_above_one(run: Run) -> None:
    with pytest.raises(StageError, match="prestep"):
        simplify_mesh(run.mesh, WORKING_FACES, prestep=0.5)
