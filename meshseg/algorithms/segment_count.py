"""Make a segmentation have exactly the number of segments the user asked for.

A pipeline with a fixed ``k`` (``--k``) promises ``k`` segments, but its
stages cannot always keep that promise on their own. A stage that runs per
connected component gives every component at least one segment, so a mesh
of five separate parts asked for three segments gets five. A stage can also
find fewer segments than asked on a tiny mesh (K-means with an empty
cluster). :func:`exact_count` settles either case after the stages ran:

- **too many**: segments are joined by single linkage on the distance
  between their faces: the two closest segments first, so separate parts
  that nearly touch share a segment before far-apart ones do;
- **too few**: the segment with the most area that has at least two faces is
  cut in two along the dual graph, between its two faces farthest apart.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import trimesh
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

from meshseg.labels import renumber
from meshseg.mesh.geometry import face_adjacency, face_centroids

#: At most this many face centroids per segment are compared when joining.
SAMPLE_PER_SEGMENT = 400


def allocate_segments(k: int, fractions: np.ndarray) -> np.ndarray:
    """Split ``k`` segments among components in proportion to their area.

    Each component gets its share ``k * fraction`` rounded by largest
    remainder, and at least one segment (so the total exceeds ``k`` only
    when there are more components than ``k``).

    Parameters
    ----------
    k : int
    fractions : (c,) float
        Area fraction of each component (summing to 1).

    Returns
    -------
    (c,) int64
    """
    count = len(fractions)
    if k <= count:
        return np.ones(count, dtype=np.int64)
    raw = np.asarray(fractions, dtype=np.float64) * k
    alloc = np.maximum(np.floor(raw).astype(np.int64), 1)
    remainder = raw - np.floor(raw)
    order = np.lexsort((np.arange(count), -remainder))
    i = 0
    while alloc.sum() < k:
        alloc[order[i % count]] += 1
        i += 1
    for j in order[::-1]:
        while alloc.sum() > k and alloc[j] > 1:
            alloc[j] -= 1
    return alloc


def segment_gaps(centroids: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Smallest centroid-to-centroid distance between every two segments, (s, s).

    Parameters
    ----------
    centroids : (n, 3) float
        Face centroids.
    labels : (n,) int
        Segments numbered 0..s-1.

    Returns
    -------
    (s, s) float64
        Zero on the diagonal. Each segment is represented by at most
        :data:`SAMPLE_PER_SEGMENT` evenly spaced faces.
    """
    count = int(labels.max()) + 1
    order = np.argsort(labels, kind="stable")
    starts = np.searchsorted(labels[order], np.arange(count + 1))
    picked = []
    for s in range(count):
        members = order[starts[s] : starts[s + 1]]
        step = max(1, len(members) // SAMPLE_PER_SEGMENT)
        picked.append(members[::step])
    sample = np.concatenate(picked)
    owner = labels[sample]
    gaps = np.zeros((count, count))
    for s in range(count):
        distance, _ = cKDTree(centroids[picked[s]]).query(centroids[sample])
        row = np.full(count, np.inf)
        np.minimum.at(row, owner, distance)
        gaps[s] = row
    gaps = np.minimum(gaps, gaps.T)
    np.fill_diagonal(gaps, 0.0)
    return gaps


def join_closest(centroids: np.ndarray, labels: np.ndarray, k: int) -> np.ndarray:
    """Join segments by single linkage until ``k`` remain, shape (n,) int64.

    Parameters
    ----------
    centroids : (n, 3) float
    labels : (n,) int
    k : int
        At least 1.
    """
    labels = renumber(labels)
    count = int(labels.max()) + 1
    if count <= k:
        return labels
    gaps = segment_gaps(centroids, labels)
    # a minimum spanning tree's shortest edges are single linkage's joins;
    # touching segments (gap 0) are kept as edges by a tiny positive weight
    weights = np.triu(gaps + 1e-300, 1)
    tree = csgraph.minimum_spanning_tree(sp.csr_matrix(weights)).tocoo()
    order = np.lexsort((tree.col, tree.row, tree.data))
    keep = order[: count - k]
    joins = sp.coo_matrix(
        (np.ones(len(keep)), (tree.row[keep], tree.col[keep])), shape=(count, count)
    )
    _, group = csgraph.connected_components(joins, directed=False)
    return renumber(group[labels])


def split_largest(mesh: trimesh.Trimesh, labels: np.ndarray, k: int) -> np.ndarray:
    """Cut segments in two until ``k`` exist (or no segment has two faces), (n,) int64.

    Each cut takes the segment with the most area that has two or more
    faces; a segment in several pieces loses its smallest piece, a connected
    one is divided between the two faces farthest apart in dual-graph hops.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    labels : (n,) int
    k : int
        At most the number of faces.
    """
    labels = renumber(labels).copy()
    pairs, _ = face_adjacency(mesh.faces)
    area = np.asarray(mesh.area_faces)
    while int(labels.max()) + 1 < k:
        count = int(labels.max()) + 1
        sizes = np.bincount(labels, minlength=count)
        seg_area = np.bincount(labels, weights=area, minlength=count)
        seg_area[sizes < 2] = -1.0
        target = int(np.argmax(seg_area))
        if seg_area[target] < 0:
            break
        members = np.flatnonzero(labels == target)
        local = np.full(len(labels), -1, dtype=np.int64)
        local[members] = np.arange(len(members))
        inside = (local[pairs[:, 0]] >= 0) & (local[pairs[:, 1]] >= 0)
        sub = local[pairs[inside]]
        graph = sp.coo_matrix(
            (np.ones(len(sub)), (sub[:, 0], sub[:, 1])), shape=(len(members),) * 2
        )
        pieces, piece = csgraph.connected_components(graph, directed=False)
        if pieces > 1:
            piece_area = np.bincount(piece, weights=area[members], minlength=pieces)
            second = piece == int(np.argmin(piece_area))
        else:
            hops = csgraph.shortest_path(graph, directed=False, unweighted=True, indices=0)
            a = int(np.argmax(hops))
            from_a = csgraph.shortest_path(graph, directed=False, unweighted=True, indices=a)
            b = int(np.argmax(from_a))
            from_b = csgraph.shortest_path(graph, directed=False, unweighted=True, indices=b)
            second = from_b < from_a
        labels[members[second]] = count
    return renumber(labels)


def exact_count(mesh: trimesh.Trimesh, labels: np.ndarray, k: int) -> np.ndarray:
    """``labels`` changed as little as needed to have exactly ``k`` segments, (n,) int64.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    labels : (n,) int
    k : int
        Between 1 and the number of faces.
    """
    labels = renumber(np.asarray(labels))
    count = int(labels.max()) + 1
    if count > k:
        centroids = face_centroids(np.asarray(mesh.vertices), np.asarray(mesh.faces))
        return join_closest(centroids, labels, k)
    if count < k:
        return split_largest(mesh, labels, k)
    return labels
