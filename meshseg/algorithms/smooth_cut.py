"""Cut the faces a boundary crosses along a smooth curve, not along mesh edges.

A segmentation labels whole faces, so its boundaries run along mesh edges and
zigzag wherever the triangles do not follow them. Liu & Zhang (section 5)
propose boundaries that are "smooth and not tied to mesh edges". Here every
vertex gets a score per label: the share of the area of its faces with that
label. The scores are smoothed over the vertices near the boundaries. Each
vertex then takes its best label, and every edge whose two ends disagree is
cut where their two labels' scores are equal. Each face crossed is split into
triangles along these points, so the new boundary is the smoothed scores'
contour: a polyline through the faces, shared by the faces on both sides.

Only the output geometry changes: the segmentation's labels (one per input
face) are what they were; :class:`SmoothCut` says which input face each new
triangle came from.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from meshseg.errors import MeshsegError
from meshseg.labels import as_labels

#: Cut points stay this far from an edge's ends (a share of its length): no sliver triangles.
END_MARGIN = 0.05


@dataclass(frozen=True)
class SmoothCut:
    """A mesh whose faces are cut along the smoothed boundaries.

    Attributes
    ----------
    vertices : (v', 3) float64
        The input's vertices, then one per cut edge, then one per face where
        three labels meet (its centroid).
    faces : (f', 3) int64
        Triangles, wound like the faces they came from.
    labels : (f',) int64
        Label of every triangle.
    parent : (f',) int64
        The input face each triangle came from.
    """

    vertices: np.ndarray
    faces: np.ndarray
    labels: np.ndarray
    parent: np.ndarray


def vertex_scores(
    faces: np.ndarray, labels: np.ndarray, face_area: np.ndarray, n_vertices: int
) -> sp.csr_matrix:
    """Share of each vertex's face area that each label holds, shape (v, k) sparse.

    A vertex with no face has no score (an empty row).
    """
    k = int(labels.max()) + 1 if len(labels) else 0
    rows = faces.reshape(-1)
    cols = np.repeat(labels, 3)
    weight = np.repeat(np.maximum(face_area, 0.0) + 1e-300, 3)
    scores = sp.csr_matrix((weight, (rows, cols)), shape=(n_vertices, k))
    total = np.asarray(scores.sum(axis=1)).ravel()
    scale = np.divide(1.0, total, out=np.zeros_like(total), where=total > 0)
    return sp.csr_matrix(sp.diags(scale) @ scores)


def smooth_cut(
    vertices: np.ndarray,
    faces: np.ndarray,
    labels: np.ndarray,
    iterations: int = 4,
    step: float = 0.5,
) -> SmoothCut:
    """Split the faces the boundaries cross along the smoothed label scores' contour.

    Parameters
    ----------
    vertices : (v, 3) float
    faces : (f, 3) int
        Triangles.
    labels : (f,) int
        Label of every face, ``0 .. k-1``.
    iterations : int
        Smoothing passes: each moves a vertex's scores ``step`` of the way to
        the mean of its neighbours' (over the edges of the faces). Only
        vertices within ``iterations`` edges of a boundary change. 0 cuts
        along the unsmoothed scores (the boundary then runs through the
        middle of the faces beside it).
    step : float
        In (0, 1].

    Returns
    -------
    SmoothCut
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces)
    if faces.ndim != 2 or faces.shape[1:] != (3,):
        raise MeshsegError(f"faces must be (f, 3) triangles, got shape {faces.shape}")
    faces = faces.astype(np.int64)
    if len(faces) and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise MeshsegError(f"faces index vertices outside 0..{len(vertices) - 1}")
    labels = as_labels(labels, "labels", len(faces), "the mesh has {n} faces")
    if iterations < 0:
        raise MeshsegError(f"iterations must be at least 0, got {iterations}")
    if not 0.0 < step <= 1.0:
        raise MeshsegError(f"step must be in (0, 1], got {step}")
    if len(faces) == 0 or labels.max() == labels.min():
        return SmoothCut(vertices, faces, labels, np.arange(len(faces), dtype=np.int64))
    corners = vertices[faces]
    area = 0.5 * np.linalg.norm(
        np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1
    )
    n = len(vertices)
    scores = vertex_scores(faces, labels, area, n)
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    edges = np.unique(np.sort(edges, axis=1), axis=0)
    band = _band(scores, edges, n, iterations)
    local = _smoothed(scores, edges, band, iterations, step)
    # every vertex's best label (ties: the smaller label); outside the band its only one
    best = np.asarray(scores.argmax(axis=1)).ravel().astype(np.int64)
    best[band] = local.argmax(axis=1)
    return _split(vertices, faces, labels, best, band, local)


def _band(scores: sp.csr_matrix, edges: np.ndarray, n: int, iterations: int) -> np.ndarray:
    """Vertices within ``iterations + 1`` edges of a vertex with more than one label, sorted.

    Smoothing changes the vertices within ``iterations`` edges; the ring
    beyond them keeps its one label, so every edge whose ends come to
    disagree has both ends in the band.
    """
    mixed = np.diff(scores.indptr) > 1
    graph = sp.csr_matrix(
        (np.ones(2 * len(edges), dtype=np.int8), (edges.ravel(), edges[:, ::-1].ravel())),
        shape=(n, n),
    )
    reached = mixed.astype(np.int8)
    for _ in range(iterations + 1):
        reached = np.minimum(reached + graph @ reached, 1).astype(np.int8)
    return np.flatnonzero(reached)


def _smoothed(
    scores: sp.csr_matrix, edges: np.ndarray, band: np.ndarray, iterations: int, step: float
) -> np.ndarray:
    """The band vertices' scores after ``iterations`` smoothing passes, (len(band), k) dense.

    Vertices outside the band keep theirs and are read as fixed neighbours.
    """
    n = scores.shape[0]
    position = np.full(n, -1, dtype=np.int64)
    position[band] = np.arange(len(band))
    # edges with a band end, both ways: the band's rows of the neighbour-mean operator
    a, b = edges[:, 0], edges[:, 1]
    start, end = np.concatenate([a, b]), np.concatenate([b, a])
    keep = position[start] >= 0
    row, col = position[start[keep]], end[keep]
    degree = np.bincount(row, minlength=len(band)).astype(np.float64)
    weight = 1.0 / np.maximum(degree[row], 1.0)
    inside = position[col] >= 0
    shape = (len(band), len(band))
    mean_in = sp.csr_matrix((weight[inside], (row[inside], position[col[inside]])), shape=shape)
    fixed = sp.csr_matrix((weight[~inside], (row[~inside], col[~inside])), shape=(len(band), n))
    fixed = np.asarray((fixed @ scores).todense())  # the outside neighbours' share, constant
    current = scores[band].toarray()
    for _ in range(iterations):
        current = (1.0 - step) * current + step * (mean_in @ current + fixed)
    return current


def _split(
    vertices: np.ndarray,
    faces: np.ndarray,
    labels: np.ndarray,
    best: np.ndarray,
    band: np.ndarray,
    local: np.ndarray,
) -> SmoothCut:
    """Split every face whose corners' best labels differ; see :func:`smooth_cut`."""
    n = len(vertices)
    position = np.full(n, -1, dtype=np.int64)
    position[band] = np.arange(len(band))
    corner = best[faces]  # (f, 3) best label of each corner
    same01 = corner[:, 0] == corner[:, 1]
    same12 = corner[:, 1] == corner[:, 2]
    same20 = corner[:, 2] == corner[:, 0]
    whole = same01 & same12
    three = ~(same01 | same12 | same20)
    two = ~whole & ~three

    # one cut point per edge whose ends disagree, shared by the faces on both sides
    pairs = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    cross = best[pairs[:, 0]] != best[pairs[:, 1]]
    lo = np.minimum(pairs[:, 0], pairs[:, 1])[cross]
    hi = np.maximum(pairs[:, 0], pairs[:, 1])[cross]
    keys, inverse = np.unique(lo * n + hi, return_inverse=True)
    u, w = keys // n, keys % n
    la, lb = best[u], best[w]
    # the contour of score(la) - score(lb) along the edge (both ends lie in the band)
    gu = local[position[u], la] - local[position[u], lb]
    gw = local[position[w], la] - local[position[w], lb]
    denominator = gu - gw
    t = np.divide(gu, denominator, out=np.full(len(gu), 0.5), where=denominator > 0)
    t = np.clip(t, END_MARGIN, 1.0 - END_MARGIN)
    points = (1.0 - t)[:, None] * vertices[u] + t[:, None] * vertices[w]
    point_of = np.full(len(pairs), -1, dtype=np.int64)
    point_of[np.flatnonzero(cross)] = n + inverse.reshape(-1)
    point_of = point_of.reshape(3, -1).T  # (f, 3): the point on edge (0,1), (1,2), (2,0)

    out_faces = [faces[whole]]
    out_labels = [corner[whole, 0]]
    out_parent = [np.flatnonzero(whole)]

    # two labels: rotate so that the odd corner comes first, (o, x, y) in winding order
    idx = np.flatnonzero(two)
    odd = np.where(same12[idx], 0, np.where(same20[idx], 1, 2))
    o = faces[idx, odd]
    x = faces[idx, (odd + 1) % 3]
    y = faces[idx, (odd + 2) % 3]
    p_ox = point_of[idx, odd]  # edge (odd, odd+1)
    p_yo = point_of[idx, (odd + 2) % 3]  # edge (odd+2, odd)
    lab_o = corner[idx, odd]
    lab_x = corner[idx, (odd + 1) % 3]
    out_faces += [
        np.stack([o, p_ox, p_yo], axis=1),
        np.stack([p_ox, x, y], axis=1),
        np.stack([p_ox, y, p_yo], axis=1),
    ]
    out_labels += [lab_o, lab_x, lab_x]
    out_parent += [idx, idx, idx]

    # three labels: each corner keeps the quad (corner, edge point, centroid, edge point)
    idx = np.flatnonzero(three)
    centre = n + len(keys) + np.arange(len(idx))
    v0, v1, v2 = faces[idx, 0], faces[idx, 1], faces[idx, 2]
    p01, p12, p20 = point_of[idx, 0], point_of[idx, 1], point_of[idx, 2]
    for vertex, after, before, label in (
        (v0, p01, p20, corner[idx, 0]),
        (v1, p12, p01, corner[idx, 1]),
        (v2, p20, p12, corner[idx, 2]),
    ):
        out_faces += [
            np.stack([vertex, after, centre], axis=1),
            np.stack([vertex, centre, before], axis=1),
        ]
        out_labels += [label, label]
        out_parent += [idx, idx]
    centroids = vertices[faces[idx]].mean(axis=1)

    all_faces = np.concatenate(out_faces).astype(np.int64)
    order = np.argsort(np.concatenate(out_parent), kind="stable")  # input face order
    return SmoothCut(
        vertices=np.concatenate([vertices, points, centroids]),
        faces=all_faces[order],
        labels=np.concatenate(out_labels).astype(np.int64)[order],
        parent=np.concatenate(out_parent).astype(np.int64)[order],
    )
