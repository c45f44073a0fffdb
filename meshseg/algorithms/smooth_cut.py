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


def mixed_vertices(faces: np.ndarray, labels: np.ndarray, n_vertices: int) -> np.ndarray:
    """Whether each vertex has faces of more than one label, shape (v,) bool."""
    corner = faces.reshape(-1)
    label = np.repeat(labels, 3).astype(np.float64)
    count = np.bincount(corner, minlength=n_vertices).astype(np.float64)
    total = np.bincount(corner, label, n_vertices)
    square = np.bincount(corner, label * label, n_vertices)
    return count * square - total * total != 0  # exact: small integers in float64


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
        Label of every face (any non-negative integers).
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
    ids, labels = np.unique(labels, return_inverse=True)  # 0 .. k-1 within: k columns of scores
    cut = _cut(vertices, faces, labels.reshape(-1), iterations, step)
    return SmoothCut(cut.vertices, cut.faces, ids[cut.labels], cut.parent)


def _cut(
    vertices: np.ndarray, faces: np.ndarray, labels: np.ndarray, iterations: int, step: float
) -> SmoothCut:
    """:func:`smooth_cut` of checked arrays, ``labels`` numbered ``0 .. k-1``."""
    n = len(vertices)
    band, near = _band(faces, mixed_vertices(faces, labels, n), iterations)
    position = np.full(n, -1, dtype=np.int64)  # of every vertex in the band, else -1
    position[band] = np.arange(len(band))
    corners = vertices[faces[near]]  # only the band's faces need their area
    area = 0.5 * np.linalg.norm(
        np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1
    )
    # every vertex's label outside the band is the one label of its faces
    best = np.zeros(n, dtype=np.int64)
    best[faces.reshape(-1)] = np.repeat(labels, 3)
    local = _smoothed(faces[near], labels[near], area, best, position, iterations, step)
    best[band] = local.argmax(axis=1)  # ties: the smaller label
    return _split(vertices, faces, best, position, local)


def _band(faces: np.ndarray, mixed: np.ndarray, iterations: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertices within ``iterations + 1`` rings of a mixed vertex, and the faces touching them.

    Smoothing changes the vertices within ``iterations`` rings; the ring
    beyond keeps its one label, so every edge whose ends come to disagree has
    both ends in the band.

    Returns
    -------
    band : (b,) int64
        The band's vertices, sorted.
    near : (f,) bool
        Faces with a corner in the band.
    """
    reached = mixed.copy()
    for _ in range(iterations + 1):
        reached[faces[reached[faces].any(axis=1)].reshape(-1)] = True
    return np.flatnonzero(reached), reached[faces].any(axis=1)


def _smoothed(
    faces: np.ndarray,
    labels: np.ndarray,
    area: np.ndarray,
    fixed_label: np.ndarray,
    position: np.ndarray,
    iterations: int,
    step: float,
) -> np.ndarray:
    """The band vertices' label scores after ``iterations`` smoothing passes, (b, k) dense.

    ``faces`` are those touching the band (every face of a band vertex), with
    their ``labels`` and ``area``. A vertex's score for a label starts as the
    share of its faces' area with that label; each pass moves it ``step`` of
    the way to the mean over its neighbours along the faces' edges (an edge
    counted once per face). Vertices outside the band (``position`` -1) keep
    their one label (``fixed_label``) and are read as fixed neighbours.
    """
    k = int(labels.max()) + 1
    b = int(position.max()) + 1
    # the starting scores: area shares of the band vertices' faces
    corner = position[faces.reshape(-1)]
    inside = corner >= 0
    weight = np.repeat(np.maximum(area, 0.0) + 1e-300, 3)[inside]
    key = corner[inside] * k + np.repeat(labels, 3)[inside]
    scores = np.bincount(key, weight, b * k).reshape(b, k)
    scores /= scores.sum(axis=1, keepdims=True)
    # neighbours along every face edge, both ways, from band vertices
    start = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1)
    end = faces[:, [1, 0, 2, 1, 0, 2]].reshape(-1)
    row = position[start]
    keep = row >= 0
    row, end = row[keep], end[keep]
    degree = np.bincount(row, minlength=b).astype(np.float64)
    weight = 1.0 / degree[row]
    col = position[end]
    inner = col >= 0
    mean_in = sp.csr_matrix((weight[inner], (row[inner], col[inner])), shape=(b, b))
    outer = ~inner  # fixed neighbours: their one label, constant over the passes
    fixed = np.bincount(row[outer] * k + fixed_label[end[outer]], weight[outer], b * k).reshape(
        b, k
    )
    for _ in range(iterations):
        scores = (1.0 - step) * scores + step * (mean_in @ scores + fixed)
    return scores


def _split(
    vertices: np.ndarray,
    faces: np.ndarray,
    best: np.ndarray,
    position: np.ndarray,
    local: np.ndarray,
) -> SmoothCut:
    """Split every face whose corners' best labels differ; see :func:`smooth_cut`.

    ``position`` gives each band vertex's row of ``local``, its smoothed scores.
    """
    n = len(vertices)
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
