"""Boundaries through featureless regions are short, smooth loops.

A limb that blends into a ball with no crease (``shapes.smooth_limb``) has no
edge for the cut to follow: what decides where the boundary runs is its
length alone. The default pipeline must cut the limb off with one closed
loop, no longer than 1.1 times the shortest loop of mesh edges around the
neck (found by a minimum cut with edge lengths as capacities), on the clean
surface and on noisy versions of it (a scan's bumps).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import trimesh
from scipy.sparse import csgraph

import meshseg
from meshseg.algorithms.refine import min_cut_source_side
from tests.shapes import smooth_limb

#: Longest cut allowed, as a multiple of the shortest loop around the neck.
MAX_RATIO = 1.1


def _edges(mesh: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Face pairs (m, 2), their shared edges (m, 2) and the edges' lengths (m,)."""
    pairs = mesh.face_adjacency
    edges = mesh.face_adjacency_edges
    length = np.linalg.norm(mesh.vertices[edges[:, 0]] - mesh.vertices[edges[:, 1]], axis=1)
    return pairs, edges, length


def shortest_loop(mesh: trimesh.Trimesh, neck_z: float) -> float:
    """Length of the shortest closed path of mesh edges separating the limb from the ball."""
    pairs, _, length = _edges(mesh)
    n = len(mesh.faces)
    height = mesh.triangles_center[:, 2]
    limb, ball = np.flatnonzero(height > neck_z + 0.8), np.flatnonzero(height < neck_z - 0.8)
    capacity = np.rint(length / length.mean() * 1000).astype(np.int64) + 1
    source, sink, tied = n, n + 1, 10**7
    rows = np.concatenate([pairs[:, 0], pairs[:, 1], np.full(len(limb), source), ball])
    cols = np.concatenate([pairs[:, 1], pairs[:, 0], limb, np.full(len(ball), sink)])
    caps = np.concatenate([capacity, capacity, np.full(len(limb), tied), np.full(len(ball), tied)])
    graph = sp.csr_matrix((caps, (rows, cols)), shape=(n + 2, n + 2))
    side, _ = min_cut_source_side(graph, source, sink)
    cut = side[pairs[:, 0]] != side[pairs[:, 1]]
    return float(length[cut].sum())


def limb_boundary(mesh: trimesh.Trimesh, labels: np.ndarray) -> tuple[float, int, bool]:
    """Length, loop count and simplicity of the boundary around the tip's part.

    Returns the total length of the edges between the part holding the limb's
    tip and the rest, the number of connected loops those edges form, and
    whether every vertex on them has exactly two of them (a simple curve,
    no branches or pinches).
    """
    pairs, edges, length = _edges(mesh)
    tip = labels[np.argmax(mesh.triangles_center[:, 2])]
    inside = labels == tip
    cut = inside[pairs[:, 0]] != inside[pairs[:, 1]]
    ends = edges[cut]
    degree = np.bincount(ends.ravel(), minlength=len(mesh.vertices))
    simple = bool(np.all(degree[degree > 0] == 2))
    v = len(mesh.vertices)
    graph = sp.coo_matrix((np.ones(len(ends)), (ends[:, 0], ends[:, 1])), shape=(v, v))
    _, component = csgraph.connected_components(graph, directed=False)
    loops = len(np.unique(component[np.unique(ends)]))
    return float(length[cut].sum()), loops, simple


@pytest.mark.parametrize(
    ("noise", "seed"),
    # the second seed of noise 0.002 runs with the slow tests (CI); the newcomer's run keeps
    # one of each noise level
    [(0.0, 0), pytest.param(0.002, 0, marks=pytest.mark.slow), (0.002, 2), (0.01, 2)],
)
def test_limb_without_crease_is_cut_by_one_short_loop(noise: float, seed: int) -> None:
    mesh, neck_z = smooth_limb(noise=noise, seed=seed)
    result = meshseg.segment(mesh)
    assert len(np.unique(result.labels)) == 2, "the ball and the limb are the two parts"
    length, loops, simple = limb_boundary(mesh, result.labels)
    best = shortest_loop(mesh, neck_z)
    assert loops == 1 and simple, f"the cut is {loops} loop(s), simple: {simple}"
    assert length <= MAX_RATIO * best, (
        f"the cut is {length / best:.3f} times the shortest loop around the neck "
        f"(noise {noise}, seed {seed}); at most {MAX_RATIO}"
    )


def test_without_the_free_band_the_noisy_cut_stays_long() -> None:
    """The case above that the free band fixes: pinned to the projection, the cut is long."""
    mesh, neck_z = smooth_limb(noise=0.002, seed=2)
    # one run: the default's ensemble keeps the shorter cut of its three members, hiding this
    result = meshseg.segment(mesh, overrides={"project.free_band": 0, "ensemble": None})
    length, _, _ = limb_boundary(mesh, result.labels)
    assert length > 1.2 * shortest_loop(mesh, neck_z)


@pytest.mark.parametrize("shape", ["limbs", "beads"])
def test_a_boundary_on_a_crease_stays_on_it(shape: str) -> None:
    """Parts meeting at concave creases: every boundary is exactly the crease."""
    from tests.shapes import bead_chain, body_with_limbs

    mesh, truth = body_with_limbs(4, 9000) if shape == "limbs" else bead_chain(target_faces=9000)
    result = meshseg.segment(mesh)
    assert result.report["stages"][0]["notes"]["faces_out"] < len(mesh.faces)  # refined
    parts = np.unique(result.labels)
    assert len(parts) == len(np.unique(truth))
    for part in parts:
        assert len(np.unique(truth[result.labels == part])) == 1, "a part crosses a crease"


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("free_band", -1.0, "free_band must be positive or None"),
        ("crease_ratio", float("nan"), "crease_ratio must be a non-negative number"),
        ("free_passes", 0, "free_passes must be an integer >= 1"),
    ],
)
def test_refine_names_a_bad_free_band_setting(key: str, value: float, message: str) -> None:
    from meshseg.algorithms.refine import refine_boundaries
    from meshseg.errors import MeshsegError

    mesh = trimesh.creation.icosphere(2)
    labels = (mesh.triangles_center[:, 2] > 0).astype(int)
    with pytest.raises(MeshsegError, match=message):
        refine_boundaries(mesh, labels, **{key: value})
