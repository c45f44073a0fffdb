"""The synthetic shapes are single closed surfaces with the documented parts at concave creases."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import trimesh
from scipy.sparse import csgraph

from meshseg.mesh.geometry import dual_graph, face_components

from shapes import bead_chain, body_with_limbs, dumbbell, limbs_with_joints, t_shape

# (builder, number of parts of its labels)
SHAPES = {
    "body_with_limbs": (lambda: body_with_limbs(), 5),
    "body_with_6_limbs": (lambda: body_with_limbs(6, 1500), 7),
    "t_shape": (lambda: t_shape(), 4),
    "dumbbell": (lambda: dumbbell(), 3),
    "bead_chain": (lambda: bead_chain(), 3),
    "bead_chain_5": (lambda: bead_chain((1.0, 1.0, 1.0, 1.0, 1.0)), 5),
    "joints_coarse": (lambda: limbs_with_joints()[:2], 5),
    "joints_fine": (lambda: limbs_with_joints()[::2], 9),
}


def _label_pieces(mesh: trimesh.Trimesh, labels: np.ndarray) -> int:
    """Number of connected pieces when dual edges across labels are cut."""
    pairs = np.asarray(mesh.face_adjacency)
    same = labels[pairs[:, 0]] == labels[pairs[:, 1]]
    n = len(mesh.faces)
    graph = sp.coo_matrix((np.ones(same.sum()), (pairs[same, 0], pairs[same, 1])), shape=(n, n))
    return csgraph.connected_components(graph, directed=False)[0]


@pytest.mark.parametrize("name", sorted(SHAPES))
def test_shape_is_one_closed_surface(name: str) -> None:
    mesh, _ = SHAPES[name][0]()
    assert face_components(mesh).max() == 0
    assert mesh.is_watertight
    assert mesh.is_winding_consistent
    assert mesh.euler_number == 2
    assert mesh.volume > 0  # normals point outward
    area = mesh.area_faces
    assert area.min() > 0.05 * area.mean()
    assert len(np.unique(np.sort(mesh.faces, axis=1), axis=0)) == len(mesh.faces)
    assert len(np.unique(mesh.vertices, axis=0)) == len(mesh.vertices)


@pytest.mark.parametrize("name", sorted(SHAPES))
def test_shape_labels_are_contiguous_parts(name: str) -> None:
    build, n_parts = SHAPES[name]
    mesh, labels = build()
    assert labels.dtype == np.int64
    assert labels.shape == (len(mesh.faces),)
    assert np.array_equal(np.unique(labels), np.arange(n_parts))
    assert _label_pieces(mesh, labels) == n_parts  # every part is one connected patch


@pytest.mark.parametrize("name", sorted(SHAPES))
def test_parts_meet_at_concave_creases(name: str) -> None:
    mesh, labels = SHAPES[name][0]()
    dg = dual_graph(mesh)
    across = labels[dg.pairs[:, 0]] != labels[dg.pairs[:, 1]]
    assert across.any()
    assert not dg.convex[across].any()
    # the crease is sharper than the typical bend inside a part
    bend_across = 1.0 - dg.cos_angle[across]
    bend_inside = 1.0 - dg.cos_angle[~across]
    assert np.median(bend_across) > 3 * np.median(bend_inside)


def test_joint_crease_is_weaker_than_body_crease() -> None:
    mesh, coarse, fine = limbs_with_joints()
    dg = dual_graph(mesh)
    a, b = dg.pairs[:, 0], dg.pairs[:, 1]
    body_crease = coarse[a] != coarse[b]
    joint_crease = (fine[a] != fine[b]) & ~body_crease
    assert joint_crease.any()
    assert np.median(dg.cos_angle[joint_crease]) > np.median(dg.cos_angle[body_crease])
    # coarse labels are the fine ones merged in pairs
    assert np.array_equal(coarse, (fine + 1) // 2)


@pytest.mark.parametrize("target", [600, 1000, 5000, 50000])
def test_target_faces_is_met(target: int) -> None:
    for build in (body_with_limbs, dumbbell, limbs_with_joints):
        mesh = build(target_faces=target)[0]
        tolerance = 0.1 if target < 1000 else 0.05  # ring sizes are integers
        assert abs(len(mesh.faces) - target) <= tolerance * target, build.__name__


def test_edge_length_controls_resolution() -> None:
    coarse = dumbbell(edge_length=0.2)[0]
    fine = dumbbell(edge_length=0.1)[0]
    ratio = len(fine.faces) / len(coarse.faces)
    assert 3.5 < ratio < 4.5
    assert abs(np.median(coarse.edges_unique_length) - 0.2) < 0.05


def test_shapes_are_deterministic() -> None:
    m1, l1 = body_with_limbs(5, 1200)
    m2, l2 = body_with_limbs(5, 1200)
    assert np.array_equal(m1.vertices, m2.vertices)
    assert np.array_equal(m1.faces, m2.faces)
    assert np.array_equal(l1, l2)


def test_limbs_point_along_directions() -> None:
    dirs = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])
    mesh, labels = body_with_limbs(2, 1000, directions=dirs, limb_length=1.0)
    centroids = mesh.triangles_center
    assert centroids[labels == 1][:, 2].min() > 0.8
    assert centroids[labels == 2][:, 2].max() < -0.8
    assert np.abs(centroids[labels == 0]).max() <= 1.0 + 1e-9


def test_overlapping_limbs_are_rejected() -> None:
    with pytest.raises(ValueError, match="overlap"):
        body_with_limbs(2, 1000, directions=[[0, 0, 1], [0, 0.1, 1]])
