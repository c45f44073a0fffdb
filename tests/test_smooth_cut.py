"""Faces cut along a smooth boundary (meshseg.algorithms.smooth_cut) and the cut_faces stage."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from meshseg.algorithms.refine import merge_islands
from meshseg.algorithms.smooth_cut import smooth_cut
from meshseg.api import resolve_config
from meshseg.errors import MeshsegError, StageError
from meshseg.io.segfile import read_seg
from meshseg.mesh.geometry import boundary_length as edge_boundary_length
from meshseg.mesh.geometry import dual_graph
from meshseg.outputs import write_outputs
from meshseg.pipeline.runner import Pipeline
from meshseg.pipeline.state import LabelledMesh
from tests.shapes import body_with_limbs

SPHERE = trimesh.creation.icosphere(subdivisions=4)
#: The circle where the plane z = 0.1 cuts the unit sphere.
CIRCLE = 2 * np.pi * np.sqrt(1 - 0.1**2)


def boundary_length(vertices: np.ndarray, faces: np.ndarray, labels: np.ndarray) -> float:
    """Total length of the edges between faces of different labels."""
    return edge_boundary_length(dual_graph(trimesh.Trimesh(vertices, faces, process=False)), labels)


def check_cut_mesh(mesh: trimesh.Trimesh, cut) -> None:
    """The cut mesh covers the input exactly: closed, wound alike, each face's area kept."""
    out = trimesh.Trimesh(cut.vertices, cut.faces)  # merges the shared cut points
    assert out.is_watertight and out.is_winding_consistent
    assert np.isclose(out.area, mesh.area, rtol=1e-12)
    parts = trimesh.Trimesh(cut.vertices, cut.faces, process=False)
    kept = np.bincount(cut.parent, weights=parts.area_faces, minlength=len(mesh.faces))
    assert np.allclose(kept, mesh.area_faces, rtol=1e-9, atol=1e-15)
    # same winding: every new face's normal agrees with its input face's
    assert (np.einsum("ij,ij->i", parts.face_normals, mesh.face_normals[cut.parent]) > 0.99).all()


def test_a_plane_cut_runs_along_the_circle_not_the_faces_edges() -> None:
    labels = (SPHERE.triangles_center[:, 2] > 0.1).astype(np.int64)
    along_edges = boundary_length(SPHERE.vertices, SPHERE.faces, labels)
    cut = smooth_cut(SPHERE.vertices, SPHERE.faces, labels)
    check_cut_mesh(SPHERE, cut)
    assert along_edges > 1.4 * CIRCLE  # the faces' boundary zigzags
    assert abs(boundary_length(cut.vertices, cut.faces, cut.labels) / CIRCLE - 1) < 0.01
    # the cut points lie on the plane's circle, up to the faces' size
    points = cut.vertices[len(SPHERE.vertices) :]
    assert len(points) > 0 and np.abs(points[:, 2] - 0.1).max() < 0.05
    assert set(np.unique(cut.labels)) == {0, 1}


def test_smoothing_straightens_a_jagged_boundary() -> None:
    rng = np.random.default_rng(0)
    noise = 0.08 * rng.uniform(-1, 1, len(SPHERE.faces))
    labels = merge_islands(SPHERE, (SPHERE.triangles_center[:, 2] > 0.1 + noise).astype(int))
    lengths = [
        boundary_length(c.vertices, c.faces, c.labels)
        for c in (smooth_cut(SPHERE.vertices, SPHERE.faces, labels, it) for it in (0, 4, 16))
    ]
    assert boundary_length(SPHERE.vertices, SPHERE.faces, labels) > 1.6 * CIRCLE
    assert lengths[0] > lengths[1] > lengths[2]
    assert lengths[1] < 1.03 * CIRCLE and lengths[2] < 1.01 * CIRCLE


def test_faces_where_three_labels_meet_are_cut_through_their_centre() -> None:
    x, y = SPHERE.triangles_center[:, 0], SPHERE.triangles_center[:, 1]
    labels = np.where(y > 0, np.where(x > 0, 0, 1), 2)
    cut = smooth_cut(SPHERE.vertices, SPHERE.faces, labels)
    check_cut_mesh(SPHERE, cut)
    six = np.bincount(cut.parent) == 6
    assert six.any()  # the two poles where the three labels meet
    for face in np.flatnonzero(six):
        assert set(cut.labels[cut.parent == face]) == {0, 1, 2}


def test_labels_keep_their_own_numbers() -> None:
    labels = (SPHERE.triangles_center[:, 2] > 0.1).astype(np.int64)
    cut = smooth_cut(SPHERE.vertices, SPHERE.faces, labels)
    sparse = smooth_cut(SPHERE.vertices, SPHERE.faces, np.where(labels == 1, 10**9, 7))
    assert np.array_equal(np.where(cut.labels == 1, 10**9, 7), sparse.labels)
    assert np.array_equal(cut.faces, sparse.faces)


def test_one_label_leaves_the_mesh_as_it_was() -> None:
    cut = smooth_cut(SPHERE.vertices, SPHERE.faces, np.zeros(len(SPHERE.faces), dtype=int))
    assert np.array_equal(cut.faces, SPHERE.faces)
    assert np.array_equal(cut.parent, np.arange(len(SPHERE.faces)))


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"labels": np.zeros(3, dtype=int)}, "the mesh has 1280 faces"),
        ({"iterations": -1}, "iterations must be at least 0"),
        ({"step": 0.0}, "step must be in (0, 1]"),
        ({"faces": np.array([[0, 1, 9999]])}, "outside"),
    ],
)
def test_bad_input_is_named(kwargs: dict, words: str) -> None:
    sphere = trimesh.creation.icosphere(subdivisions=3)
    args = {"vertices": sphere.vertices, "faces": sphere.faces, "labels": np.zeros(1280, int)}
    if "faces" in kwargs:
        args["labels"] = np.zeros(1, dtype=int)
    with pytest.raises(MeshsegError, match=words.replace("(", r"\(").replace("]", r"\]")):
        smooth_cut(**{**args, **kwargs})


def _config(*tail: object) -> dict:
    spec = resolve_config("default")
    return {"seed": 0, "stages": [*spec.data["stages"], *tail]}


def test_the_stage_adds_cut_meshes_and_leaves_the_labels(tmp_path: Path) -> None:
    mesh, _ = body_with_limbs(3, 2500)
    plain = Pipeline.from_dict(_config()).run(mesh)
    result = Pipeline.from_dict(_config({"cut_faces": {"glb": True}})).run(mesh)
    assert np.array_equal(result.labels, plain.labels)
    assert set(result.outputs) == {"cut"}
    write_outputs(tmp_path, "body", mesh, result)
    assert np.array_equal(read_seg(tmp_path / "body.seg"), plain.labels)
    cut = trimesh.load(tmp_path / "body.cut.ply", process=False)
    whole = trimesh.load(tmp_path / "body.ply", process=False)
    assert len(cut.faces) > len(mesh.faces)
    assert np.isclose(cut.area, mesh.area, rtol=1e-5)  # float32 positions
    # the same colors for the same parts as the run's own PLY
    colors = {tuple(c) for c in cut.visual.face_colors[:, :3]}
    assert colors == {tuple(c) for c in whole.visual.face_colors[:, :3]}
    scene = trimesh.load(tmp_path / "body.cut.glb")
    assert len(scene.geometry) == result.k
    assert np.isclose(sum(g.area for g in scene.geometry.values()), mesh.area, rtol=1e-5)
    # in the input's own coordinates, though the stages work on a rescaled copy
    assert np.allclose(cut.bounds, mesh.bounds, atol=1e-6)


def test_the_cut_glb_passes_the_khronos_validator(tmp_path: Path) -> None:
    from tests.test_export import validate

    mesh, _ = body_with_limbs(2, 1500)
    result = Pipeline.from_dict(_config({"cut_faces": {"glb": True}})).run(mesh)
    write_outputs(tmp_path, "body", mesh, result)
    validate([tmp_path / "body.cut.glb"])


def test_a_cut_of_a_simplified_run_is_of_the_input_mesh(tmp_path: Path) -> None:
    mesh, _ = body_with_limbs(2, 6000)  # above 4000 faces: segmented on a simplified copy
    mesh.apply_scale(1000.0)  # and rescaled by the input check
    result = Pipeline.from_dict(_config("cut_faces")).run(mesh)
    write_outputs(tmp_path, "body", mesh, result)
    cut = trimesh.load(tmp_path / "body.cut.ply", process=False)
    assert not (tmp_path / "body.cut.glb").exists()
    assert len(cut.faces) > len(mesh.faces)
    assert np.isclose(cut.area, mesh.area, rtol=1e-5)
    # the limbs' boundaries already follow rings of edges there: the cut stays beside them
    ratio = boundary_length(cut.vertices, cut.faces, _ply_labels(cut)) / boundary_length(
        mesh.vertices, mesh.faces, result.labels
    )
    assert 0.9 < ratio < 1.05


def _ply_labels(mesh: trimesh.Trimesh) -> np.ndarray:
    """One label per distinct face color."""
    return np.unique(mesh.visual.face_colors[:, :3], axis=0, return_inverse=True)[1].ravel()


def test_a_mesh_output_must_make_a_labelled_mesh() -> None:
    from meshseg.pipeline.stage import Stage

    class MakesNothing(Stage):
        requires = ("labels",)
        provides = ()
        params: dict = {}

        def run(self, state):
            state.outputs.mesh("bad", lambda mesh, labels: None)
            return state

    class MakesBadFaces(MakesNothing):
        def run(self, state):
            state.outputs.mesh("bad", _bad_faces)
            return state

    mesh, _ = body_with_limbs(2, 1500)
    stages = Pipeline.from_dict(_config()).stages
    with pytest.raises(StageError, match="mesh output 'bad' made a NoneType"):
        Pipeline([*stages, MakesNothing()]).run(mesh)
    with pytest.raises(StageError, match=r"index vertices outside 0\.\.2"):
        Pipeline([*stages, MakesBadFaces()]).run(mesh)


def _bad_faces(mesh: trimesh.Trimesh, labels: np.ndarray) -> LabelledMesh:
    return LabelledMesh(np.zeros((3, 3)), np.array([[0, 1, 3]]), np.zeros(1, dtype=int))
