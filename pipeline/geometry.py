"""Dual-graph geometry of a triangle mesh: the quantities every stage shares.

The dual graph has one node per face and one edge per pair of faces sharing a
mesh edge. Everything here is a pure function of a :class:`trimesh.Trimesh`
and returns plain arrays, so stages, metrics and refinement use one definition.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import trimesh
from scipy.sparse import csgraph


@dataclass(frozen=True)
class DualGraph:
    """Adjacent face pairs of a mesh with the geometry Katz & Tal's distance needs.

    Attributes
    ----------
    n_faces : int
        Number of faces (dual-graph nodes).
    pairs : (m, 2) int64
        Indices of the two faces on each interior edge, ``pairs[:, 0] < pairs[:, 1]``.
    edges : (m, 2) int64
        The two vertex indices of the shared mesh edge.
    geodesic : (m,) float64
        Length of the shortest path between the two face centroids across
        the shared edge (the two faces unfolded into one plane).
    cos_angle : (m,) float64
        Cosine of the angle between the two face normals.
    convex : (m,) bool
        True where the shared edge is convex (or flat), False where concave.
    edge_length : (m,) float64
        Length of the shared edge.
    """

    n_faces: int
    pairs: np.ndarray
    edges: np.ndarray
    geodesic: np.ndarray
    cos_angle: np.ndarray
    convex: np.ndarray
    edge_length: np.ndarray

    def angular(self, eta: float) -> np.ndarray:
        """Katz & Tal's angular distance per edge, shape (m,).

        ``eta * (1 - cos a)`` on convex edges and ``1 - cos a`` on concave
        ones, so a small ``eta`` makes concave creases count for more.
        """
        base = np.clip(1.0 - self.cos_angle, 0.0, 2.0)
        return np.where(self.convex, eta * base, base)

    def katz_tal_weights(self, delta: float, eta: float) -> np.ndarray:
        """Katz & Tal's distance between adjacent faces, shape (m,).

        ``delta * geod / mean(geod) + (1 - delta) * ang / mean(ang)``, with
        ``ang`` from :meth:`angular`. A term whose mean is zero (a flat mesh
        has no angular distance) is left out rather than divided by zero.
        """
        geod = self.geodesic
        ang = self.angular(eta)
        geod_mean = float(geod.mean()) if len(geod) else 0.0
        ang_mean = float(ang.mean()) if len(ang) else 0.0
        weights = np.zeros(len(geod))
        if geod_mean > 0:
            weights += delta * geod / geod_mean
        if ang_mean > 0:
            weights += (1.0 - delta) * ang / ang_mean
        return weights

    def adjacency(self, weights: np.ndarray) -> sp.csr_matrix:
        """Symmetric (n, n) sparse matrix with ``weights`` (m,) on the dual edges."""
        i, j = self.pairs[:, 0], self.pairs[:, 1]
        w = np.asarray(weights, dtype=np.float64)
        mat = sp.coo_matrix(
            (np.concatenate([w, w]), (np.concatenate([i, j]), np.concatenate([j, i]))),
            shape=(self.n_faces, self.n_faces),
        )
        return mat.tocsr()


def unfolded_centroid_distance(
    vertices: np.ndarray,
    faces: np.ndarray,
    pairs: np.ndarray,
    edges: np.ndarray,
) -> np.ndarray:
    """Shortest distance between adjacent face centroids over the two faces.

    The second face is unfolded about the shared edge into the plane of the
    first; the path is the straight segment between the centroids, or, when
    that segment misses the shared edge, the path through the nearest edge
    endpoint.

    Parameters
    ----------
    vertices : (v, 3) float
    faces : (n, 3) int
    pairs : (m, 2) int
        Adjacent face indices.
    edges : (m, 2) int
        Shared edge vertex indices for each pair.

    Returns
    -------
    (m,) float64
    """
    a = vertices[edges[:, 0]]
    b = vertices[edges[:, 1]]
    ab = b - a
    length = np.linalg.norm(ab, axis=1)
    safe = np.where(length > 0, length, 1.0)
    unit = ab / safe[:, None]
    centroids = vertices[faces].mean(axis=1)
    c1 = centroids[pairs[:, 0]] - a
    c2 = centroids[pairs[:, 1]] - a
    x1 = np.einsum("ij,ij->i", c1, unit)
    x2 = np.einsum("ij,ij->i", c2, unit)
    y1 = np.linalg.norm(c1 - x1[:, None] * unit, axis=1)
    y2 = np.linalg.norm(c2 - x2[:, None] * unit, axis=1)
    height = y1 + y2
    t = np.where(height > 0, y1 / np.where(height > 0, height, 1.0), 0.5)
    cross = np.clip(x1 + (x2 - x1) * t, 0.0, length)
    return np.hypot(x1 - cross, y1) + np.hypot(x2 - cross, y2)


def dual_graph(mesh: trimesh.Trimesh) -> DualGraph:
    """Build the dual graph of ``mesh`` with Katz & Tal's per-edge geometry.

    Edges shared by more than two faces (non-manifold) contribute one dual
    edge per adjacent pair, as :attr:`trimesh.Trimesh.face_adjacency` reports.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Triangle mesh with merged vertices.

    Returns
    -------
    DualGraph
    """
    pairs = np.array(mesh.face_adjacency, dtype=np.int64).reshape(-1, 2)
    edges = np.array(mesh.face_adjacency_edges, dtype=np.int64).reshape(-1, 2)
    if len(pairs):
        order = pairs[:, 0] > pairs[:, 1]
        pairs[order] = pairs[order][:, ::-1]
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    normals = np.asarray(mesh.face_normals, dtype=np.float64)
    cos_angle = np.clip(np.einsum("ij,ij->i", normals[pairs[:, 0]], normals[pairs[:, 1]]), -1, 1)
    # a zero-area face has no normal: let it join its neighbours at no angular cost
    has_normal = np.linalg.norm(normals, axis=1) > 0.5
    cos_angle[~(has_normal[pairs[:, 0]] & has_normal[pairs[:, 1]])] = 1.0
    convex = np.asarray(mesh.face_adjacency_convex, dtype=bool).reshape(-1)
    geodesic = unfolded_centroid_distance(vertices, faces, pairs, edges)
    edge_length = np.linalg.norm(vertices[edges[:, 0]] - vertices[edges[:, 1]], axis=1)
    return DualGraph(
        n_faces=len(faces),
        pairs=pairs,
        edges=edges,
        geodesic=geodesic,
        cos_angle=cos_angle,
        convex=convex,
        edge_length=edge_length,
    )


def face_components(mesh: trimesh.Trimesh) -> np.ndarray:
    """Connected component of every face over the dual graph, shape (n,) int64.

    Components are numbered by their smallest face index, so the numbering
    does not depend on anything but the mesh.
    """
    n = len(mesh.faces)
    pairs = np.asarray(mesh.face_adjacency, dtype=np.int64).reshape(-1, 2)
    graph = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, raw = csgraph.connected_components(graph, directed=False)
    # renumber by first appearance so component 0 holds face 0
    _, first = np.unique(raw, return_index=True)
    rank = np.empty(len(first), dtype=np.int64)
    rank[np.argsort(first)] = np.arange(len(first))
    return rank[raw]
