"""Dual-graph geometry of a triangle mesh: the quantities every stage shares.

The dual graph has one node per face and one edge per pair of faces sharing a
mesh edge. Everything here is a pure function of a :class:`trimesh.Trimesh`
and returns plain arrays, so stages, metrics and refinement use one definition.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.sparse as sp
import trimesh
from scipy.sparse import csgraph

#: A shared edge is convex when the far vertex of the second face lies less than this
#: above the first face's plane: trimesh's ``face_adjacency_convex`` test (``tol.merge``).
CONVEX_TOLERANCE = trimesh.tol.merge


def angular_distance(cos_angle: np.ndarray, convex: np.ndarray, eta: float) -> np.ndarray:
    """Katz & Tal's angular distance of dual edges: the one definition, shape (m,).

    ``eta * (1 - cos a)`` on convex edges and ``1 - cos a`` on concave ones, so a
    small ``eta`` makes concave creases count for more (defaults:
    :mod:`meshseg.algorithms.katz_tal`).

    Parameters
    ----------
    cos_angle : (m,) float
        Cosine of the angle between the two face normals.
    convex : (m,) bool
        Convexity of each edge (:func:`edge_convexity`).
    eta : float
    """
    base = np.clip(1.0 - cos_angle, 0.0, 2.0)
    return np.where(convex, eta * base, base)


def edge_convexity(
    vertices: np.ndarray,
    normals: np.ndarray,
    first: np.ndarray,
    edge_start: np.ndarray,
    far_vertex: np.ndarray,
) -> np.ndarray:
    """Whether each shared edge is convex (or flat), as trimesh's ``face_adjacency_convex``.

    The far vertex of the second face (off the shared edge) lies below the first
    face's plane, up to :data:`CONVEX_TOLERANCE`.

    Parameters
    ----------
    vertices : (v, 3) float64
    normals : (n, 3) float64
        Unit face normals.
    first : (m,) int
        First face of each pair.
    edge_start : (m,) int
        A vertex of the shared edge.
    far_vertex : (m,) int
        The second face's vertex off the shared edge.

    Returns
    -------
    (m,) bool
    """
    projection = np.dot(
        (vertices[far_vertex] - vertices[edge_start]) * normals[first], [1.0, 1.0, 1.0]
    )
    return projection < CONVEX_TOLERANCE


def index_dtype(largest: int) -> type[np.signedinteger]:
    """``np.int32`` when indices up to ``largest`` fit in it, else ``np.int64``.

    A mesh below 2**31 faces and dual-graph entries keeps its by-face layout
    in 32 bits, half the memory; every index read from it is the same.
    """
    return np.int32 if largest < np.iinfo(np.int32).max else np.int64


#: entries per chunk of the by-face layout's gather of neighbours
_GATHER_CHUNK = 1 << 22


def _by_face_from_slots(
    n: int, pairs: np.ndarray, slots: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:attr:`DualGraph.indptr`, ``neighbour`` and ``edge_id`` without a sort.

    Each pair end goes into its face's cell ``slots``; a cell holds ``e`` for
    the pair's first face and ``m + e`` for its second. Sorting each row of
    three then gives the stable sort's order by face (first faces by edge,
    then second faces by edge), in a few passes over the faces. The arrays
    are 32-bit when the entries allow (:func:`index_dtype`).
    """
    m = len(pairs)
    width = index_dtype(max(6 * m + 3, n))  # the sum of a row's three cells fits too
    empty = 2 * m  # above every key
    table = np.full(3 * n, empty, dtype=width)
    ids = np.arange(m, dtype=width)
    table[3 * pairs[:, 0] + slots[:, 0]] = ids
    ids += m
    table[3 * pairs[:, 1] + slots[:, 1]] = ids
    del ids
    a, b, c = table[0::3], table[1::3], table[2::3]
    rows = np.empty((n, 3), dtype=width)
    low, mid, high = rows[:, 0], rows[:, 1], rows[:, 2]
    np.minimum(a, b, out=low)
    np.minimum(low, c, out=low)
    np.maximum(a, b, out=high)
    np.maximum(high, c, out=high)
    np.add(a, b, out=mid)
    mid += c
    mid -= low
    mid -= high
    keys = rows.reshape(-1)
    indptr = np.zeros(n + 1, dtype=width)
    full = n > 0 and bool((high < empty).all())
    if full:  # every face has three neighbours: the usual closed mesh
        np.cumsum(np.full(n, 3, dtype=width), out=indptr[1:])
    else:
        np.cumsum((a < empty).astype(width) + (b < empty) + (c < empty), out=indptr[1:])
        keys = keys[keys < empty]
    del table, a, b, c, low, mid, high, rows
    # the edge ids are written over the keys, the neighbours' positions computed in one
    # buffer: on a large mesh each of these (2 m,) arrays is a copy of the pairs
    second = keys >= m
    edge_id = keys
    np.subtract(edge_id, m, out=edge_id, where=second)
    # the other face: pairs[e, 1] for a first face, pairs[e, 0] for a second
    where = edge_id * 2
    where += 1
    where -= second
    del second
    # gathered over the positions, a chunk at a time: no 64-bit copy of the layout
    neighbour = where
    flat = pairs.reshape(-1)
    for start in range(0, len(where), _GATHER_CHUNK):
        chunk = where[start : start + _GATHER_CHUNK]
        chunk[:] = flat[chunk]
    return indptr, neighbour, edge_id


@dataclass(frozen=True, eq=False)
class DualGraph:
    """Adjacent face pairs of a mesh, with the geometry Katz & Tal's distance needs, lazily.

    Only the pairs and their shared edges are computed when the graph is built
    (:func:`dual_graph`); every geometric array is computed on first use and
    kept, so a caller that needs a few edges (boundary refinement on a large
    mesh: :meth:`cos_convex` on a band) or none (merging by adjacency) does not
    pay for all of them.

    Attributes
    ----------
    n_faces : int
        Number of faces (dual-graph nodes).
    pairs : (m, 2) int32 or int64
        Indices of the two faces on each interior edge, ``pairs[:, 0] < pairs[:, 1]``
        (32-bit below about 700 million faces, :func:`edge_structure`).
    edges : (m, 2) int32 or int64
        The two vertex indices of the shared mesh edge.
    vertices : (v, 3) float64
    faces : (n, 3) int64
        The mesh's arrays, read once (trimesh re-hashes its arrays on every
        cached-property access).
    geodesic : (m,) float64
        Length of the shortest path between the two face centroids across
        the shared edge (the two faces unfolded into one plane).
    cos_angle : (m,) float64
        Cosine of the angle between the two face normals.
    convex : (m,) bool
        True where the shared edge is convex (or flat), False where concave.
    edge_length : (m,) float64
        Length of the shared edge.
    normals : (n, 3) float64
        Unit face normals (zero for a degenerate face); ``area`` the total area.
    centroids : (n, 3) float64
        Face centroids, computed with the normals from the same corners.
    indptr, neighbour, edge_id
        The dual edges by face, CSR layout: the edges of face ``f`` are
        ``edge_id[indptr[f]:indptr[f + 1]]``, leading to faces ``neighbour[...]``;
        those where ``f`` is ``pairs[e, 0]`` come first, each group by edge.
        int32 below 2**31 entries (:func:`index_dtype`), else int64.
    slots : (m, 2) int8, optional
        A cell 0-2 for each pair at each of its faces, distinct among a
        face's pairs (:attr:`EdgeStructure.slots`). With it the by-face
        layout is filled in a table of three cells per face instead of
        sorted; the layout is the same.
    """

    n_faces: int
    pairs: np.ndarray
    edges: np.ndarray
    vertices: np.ndarray = field(repr=False)
    faces: np.ndarray = field(repr=False)
    slots: np.ndarray | None = field(default=None, repr=False)

    @cached_property
    def _geometry(self) -> tuple[np.ndarray, float, np.ndarray]:
        return face_geometry(self.vertices, self.faces)

    @property
    def normals(self) -> np.ndarray:
        """Unit face normals, (n, 3) float64."""
        return self._geometry[0]

    @property
    def area(self) -> float:
        """Total area of the faces."""
        return self._geometry[1]

    @property
    def centroids(self) -> np.ndarray:
        """Face centroids, (n, 3) float64 (:func:`face_centroids`; found with the normals).

        After :meth:`release_centroids`, computed again on the next ask (the
        same values).
        """
        normals, area, centroids = self._geometry
        if centroids is None:
            centroids = face_centroids(self.vertices, self.faces)
            self.__dict__["_geometry"] = (normals, area, centroids)
        return centroids

    def release_centroids(self) -> None:
        """Forget the centroids (n, 3), keeping the normals: memory for later work."""
        if "_geometry" in self.__dict__:
            normals, area, _ = self._geometry
            self.__dict__["_geometry"] = (normals, area, None)

    @cached_property
    def cos_angle(self) -> np.ndarray:
        return self._cos(slice(None))

    @cached_property
    def convex(self) -> np.ndarray:
        return self._convex(slice(None))

    @cached_property
    def geodesic(self) -> np.ndarray:
        return unfolded_centroid_distance(
            self.vertices, self.faces, self.pairs, self.edges, centroids=self.centroids
        )

    @cached_property
    def edge_length(self) -> np.ndarray:
        return distances_between(self.vertices, self.edges[:, 0], self.edges[:, 1])

    def _cos(self, idx) -> np.ndarray:
        normals = self.normals
        pairs = self.pairs[idx]
        cos_angle = np.clip(
            np.einsum("ij,ij->i", normals[pairs[:, 0]], normals[pairs[:, 1]]), -1, 1
        )
        # a zero-area face has no normal: let it join its neighbours at no angular cost
        has_normal = self._has_normal
        cos_angle[~(has_normal[pairs[:, 0]] & has_normal[pairs[:, 1]])] = 1.0
        return cos_angle

    @cached_property
    def _has_normal(self) -> np.ndarray:
        """(n,) bool: the face has a unit normal (not degenerate); once, not per :meth:`_cos`."""
        return np.einsum("ij,ij->i", self.normals, self.normals) > 0.25

    def _convex(self, idx) -> np.ndarray:
        # convex as trimesh's face_adjacency_convex: the second face's far vertex
        # lies below the first face's plane (up to tol.merge)
        pairs, edges = self.pairs[idx], self.edges[idx]
        other = _off_edge(self.faces, pairs[:, 1], edges)
        return edge_convexity(self.vertices, self.normals, pairs[:, 0], edges[:, 0], other)

    def cos_convex(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:attr:`cos_angle` and :attr:`convex` of the edges ``idx`` only.

        Taken from the full arrays once they exist; otherwise computed for
        these edges alone (the same arithmetic, edge by edge).
        """
        cached = self.__dict__
        cos = cached["cos_angle"][idx] if "cos_angle" in cached else self._cos(idx)
        convex = cached["convex"][idx] if "convex" in cached else self._convex(idx)
        return cos, convex

    @cached_property
    def _by_face(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self.slots is not None:
            return _by_face_from_slots(self.n_faces, self.pairs, self.slots)
        pairs = self.pairs
        ids = np.arange(len(pairs), dtype=np.int64)
        rows = np.concatenate([pairs[:, 0], pairs[:, 1]])
        # stable: each face's neighbours in pair order, the same on every CPU
        # (the default sort's ties depend on numpy's build); int32 sorts faster
        order = np.argsort(rows.astype(np.int32), kind="stable")
        width = index_dtype(max(2 * len(pairs) + 1, self.n_faces))
        neighbour = np.concatenate([pairs[:, 1], pairs[:, 0]])[order].astype(width)
        edge_id = np.concatenate([ids, ids])[order].astype(width)
        indptr = np.zeros(self.n_faces + 1, dtype=width)
        np.cumsum(np.bincount(rows, minlength=self.n_faces), out=indptr[1:])
        return indptr, neighbour, edge_id

    @property
    def indptr(self) -> np.ndarray:
        return self._by_face[0]

    @property
    def neighbour(self) -> np.ndarray:
        return self._by_face[1]

    @property
    def edge_id(self) -> np.ndarray:
        return self._by_face[2]

    def incident(self, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Edges at ``nodes``: (position in ``nodes``, neighbour face, edge index), each (r,)."""
        indptr, neighbour, edge_id = self._by_face
        start = indptr[nodes]
        count = indptr[nodes + 1] - start
        pos = np.repeat(np.arange(len(nodes)), count)
        offset = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)
        flat = np.repeat(start, count) + offset
        return pos, neighbour[flat], edge_id[flat]

    def angular(self, eta: float, idx: np.ndarray | None = None) -> np.ndarray:
        """Katz & Tal's angular distance per edge (of the edges ``idx``), shape (m,).

        ``eta * (1 - cos a)`` on convex edges and ``1 - cos a`` on concave
        ones (:func:`angular_distance`), so a small ``eta`` makes concave
        creases count for more.
        """
        if idx is None:
            return angular_distance(self.cos_angle, self.convex, eta)
        return angular_distance(*self.cos_convex(idx), eta)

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
    centroids: np.ndarray | None = None,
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
    centroids : (n, 3) float, optional
        :func:`face_centroids` of the faces, if the caller has them.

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
    if centroids is None:
        centroids = face_centroids(vertices, faces)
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


@dataclass(frozen=True)
class EdgeStructure:
    """How the faces of a mesh meet along its edges.

    Attributes
    ----------
    pairs : (m, 2) int32 or int64
        Faces sharing a manifold edge, ``pairs[:, 0] < pairs[:, 1]``
        (:func:`face_adjacency`); int32 when three times the faces and every
        vertex index fit in it (:func:`index_dtype`), else int64.
    edges : (m, 2) int32 or int64
        The shared edge of each pair, ``edges[:, 0] < edges[:, 1]``.
    agree : (m,) bool
        True where the two faces run along their edge in opposite
        directions, as consistently oriented faces do.
    boundary_edges : int
        Edges of one face.
    non_manifold_edges : int
        Edges of three or more faces.
    slots : (m, 2) int8
        For each pair's two faces, the corner (0-2) their shared edge starts
        from in that face: distinct among the pairs of a face, so a face's
        pairs fit a row of three (:attr:`DualGraph.slots`).
    """

    pairs: np.ndarray
    edges: np.ndarray
    agree: np.ndarray
    boundary_edges: int
    non_manifold_edges: int
    slots: np.ndarray


def edge_structure(faces: np.ndarray) -> EdgeStructure:
    """Adjacent faces, their relative winding and the edge counts, from one sort.

    An edge used by exactly two faces gives one pair; edges of one face or
    of three or more faces (non-manifold) give none, and neither does an
    edge a degenerate face uses twice. Pairs come in the order of their
    shared edge ``(lo, hi)`` sorted by ``(hi, lo)``, as trimesh returns them,
    at a fraction of the cost (no cached-property hashing).

    Parameters
    ----------
    faces : (n, 3) int

    Returns
    -------
    EdgeStructure
    """
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if len(faces) == 0:
        empty = np.zeros((0, 2), dtype=np.int64)
        no_slots = np.zeros((0, 2), dtype=np.int8)
        return EdgeStructure(empty, empty.copy(), np.zeros(0, dtype=bool), 0, 0, no_slots)
    # half-edge 3 f + j runs from corner j to corner j + 1 of face f; its key is
    # hi * base + lo of its vertices (built in one buffer: on a large mesh every
    # (3 n,) array here is a copy of the faces, so the fewer at once the better)
    start = faces.reshape(-1)
    base = int(faces.max()) + 1
    key = np.empty_like(faces)
    key[:, :2], key[:, 2] = faces[:, 1:], faces[:, 0]
    key = key.reshape(-1)
    lo = np.minimum(start, key)
    np.maximum(start, key, out=key)
    key *= base
    key += lo
    del lo  # the two vertices are the key's quotient and remainder by base
    order, ordered = sort_order(key)
    del key
    change = np.empty(len(ordered) + 1, dtype=bool)
    change[0] = change[-1] = True
    np.not_equal(ordered[1:], ordered[:-1], out=change[1:-1])
    bounds = np.flatnonzero(change)
    del change
    first_of_run, run_length = bounds[:-1], np.diff(bounds)
    leading = ordered[first_of_run]
    proper = leading // base != leading % base
    del leading
    twice = first_of_run[run_length == 2]
    first, second = order[twice], order[twice + 1]
    shared = ordered[twice]
    del order, ordered, bounds, first_of_run
    f0, f1 = first // 3, second // 3
    keep = f0 != f1
    first, second, f0, f1, shared = first[keep], second[keep], f0[keep], f1[keep], shared[keep]
    # 32-bit when every face and vertex index fits with room to spare (three
    # corners a face, twice the faces): on a large mesh, half the memory
    width = index_dtype(max(3 * len(faces) + 3, base))
    pairs = np.empty((len(f0), 2), dtype=width)
    np.minimum(f0, f1, out=pairs[:, 0])
    np.maximum(f0, f1, out=pairs[:, 1])
    edges = np.empty((len(first), 2), dtype=width)
    np.floor_divide(shared, base, out=edges[:, 1])
    np.remainder(shared, base, out=edges[:, 0])
    del shared
    # half-edge 3 f + j starts at corner j of face f
    swap = f0 > f1
    slot_first, slot_second = (first - 3 * f0).astype(np.int8), (second - 3 * f1).astype(np.int8)
    slots = np.empty((len(first), 2), dtype=np.int8)
    slots[:, 0] = np.where(swap, slot_second, slot_first)
    slots[:, 1] = np.where(swap, slot_first, slot_second)
    return EdgeStructure(
        pairs,
        edges,
        start[first] != start[second],
        int(((run_length == 1) & proper).sum()),
        int(((run_length > 2) & proper).sum()),
        slots,
    )


def sort_order(key: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The order (r,) int64 that sorts the non-negative int64 ``key`` (r,), and ``key[order]``.

    Ties are by index: the order is numpy's stable argsort's, on every route.
    Each key is packed with its index into one int64 when both fit, and those
    are sorted (several times faster than an argsort). Larger keys (the
    half-edge keys of a mesh above about a million vertices) are bucket
    sorted by :func:`_bucket_sort_order`: by their top bits first, then each
    bucket packed and sorted as above, which keeps the cost linear in the
    number of keys where one argsort of all of them is not.
    """
    key = np.asarray(key, dtype=np.int64)
    shift = max(int(len(key) - 1).bit_length(), 1)
    top = int(key.max()) if len(key) else 0
    if top < 1 << (62 - shift):
        packed = np.sort((key << shift) | np.arange(len(key), dtype=np.int64))
        return packed & ((1 << shift) - 1), packed >> shift
    low_bits = 62 - shift
    if (top >> low_bits) < 1 << 16:
        return _bucket_sort_order(key, low_bits)
    order = np.argsort(key, kind="stable")
    return order, key[order]


def _bucket_sort_order(key: np.ndarray, low_bits: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`sort_order` of ``key`` (r,) whose values shifted right by ``low_bits`` fit 16 bits.

    The keys are first put in buckets by those top bits with numpy's stable
    sort of 16-bit integers (a radix sort: linear, ties by index); within a
    bucket every key's low bits and its position there (in index order)
    fit one int64, so each bucket is one packed sort.
    """
    bucket = (key >> low_bits).astype(np.uint16)
    by_bucket = np.argsort(bucket, kind="stable")
    bounds = np.zeros(1 << 16 | 1, dtype=np.int64)
    np.cumsum(np.bincount(bucket, minlength=1 << 16), out=bounds[1:])
    del bucket
    # the order and the sorted keys are written over the bucket order and the
    # low bits, bucket by bucket: two (r,) arrays besides the keys
    order = by_bucket
    ordered = np.take(key, by_bucket)
    ordered &= (1 << low_bits) - 1
    for b in np.flatnonzero(np.diff(bounds)):
        start, stop = int(bounds[b]), int(bounds[b + 1])
        shift = max(int(stop - start - 1).bit_length(), 1)
        packed = ordered[start:stop] << shift
        packed |= np.arange(stop - start, dtype=np.int64)
        packed.sort()
        order[start:stop] = order[start:stop][packed & ((1 << shift) - 1)]
        packed >>= shift
        packed |= int(b) << low_bits
        ordered[start:stop] = packed
    return order, ordered


def face_adjacency(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pairs of faces sharing an edge, as :attr:`trimesh.Trimesh.face_adjacency` (same order).

    See :func:`edge_structure`, which also gives the faces' relative winding.

    Parameters
    ----------
    faces : (n, 3) int

    Returns
    -------
    pairs : (m, 2) int32 or int64
        Adjacent faces, ``pairs[:, 0] < pairs[:, 1]`` (int32 below about 700
        million faces, :attr:`EdgeStructure.pairs`).
    edges : (m, 2) int32 or int64
        The shared mesh edge of each pair, ``edges[:, 0] < edges[:, 1]``.
    """
    structure = edge_structure(faces)
    return structure.pairs, structure.edges


def row_norms(rows: np.ndarray) -> np.ndarray:
    """Length of each row of ``rows`` (r, 3) float64, equal to ``np.linalg.norm(rows, axis=1)``.

    The same squares summed in the same order, ``(x * x + y * y) + z * z``,
    column by column: numpy's reduction along rows of three is several
    times slower on large arrays.
    """
    rows = np.asarray(rows, dtype=np.float64)
    if rows.ndim != 2 or rows.shape[1] != 3:
        return np.linalg.norm(rows, axis=-1)
    squares = rows * rows
    out = squares[:, 0] + squares[:, 1]
    out += squares[:, 2]
    return np.sqrt(out, out=out)


#: Row-by-row arithmetic over a whole mesh runs on this many rows at a time, so its
#: temporaries stay small (the values do not depend on it).
CHUNK_ROWS = 1 << 20


def distances_between(points: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Distance (r,) float64 from ``points[i]`` to ``points[j]``, ``points`` (p, 3), ``i, j`` (r,).

    :func:`row_norms` of the differences, :data:`CHUNK_ROWS` rows at a time.
    """
    points = np.asarray(points, dtype=np.float64)
    out = np.empty(len(i), dtype=np.float64)
    for begin in range(0, len(i), CHUNK_ROWS):
        stop = begin + CHUNK_ROWS
        step = np.take(points, i[begin:stop], axis=0)
        step -= np.take(points, j[begin:stop], axis=0)
        out[begin:stop] = row_norms(step)
    return out


def _edge_crosses(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``trimesh.triangles.cross`` of the faces' triangles, bit for bit, (n, 3) float64.

    The same products and differences in the same order (``(p1 - p0) x (p2 - p1)``
    as :func:`numpy.cross` computes it), from three row gathers instead of the
    (n, 3, 3) array of triangles.
    """
    return _crosses_and_centroids(vertices, faces, centroids=False)[0]


def _crosses_and_centroids(
    vertices: np.ndarray, faces: np.ndarray, centroids: bool = True
) -> tuple[np.ndarray, np.ndarray | None]:
    """:func:`_edge_crosses` and, from the same three row gathers, :func:`face_centroids`."""
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces)
    n = len(faces)
    crosses = np.empty((n, 3), dtype=np.float64)
    centre = np.empty((n, 3), dtype=np.float64) if centroids else None
    # row by row, CHUNK_ROWS faces at a time: the corners of all faces are never held at once
    for begin in range(0, n, CHUNK_ROWS):
        part = faces[begin : begin + CHUNK_ROWS]
        # np.take gathers rows about twice as fast as fancy indexing, with the same values
        p0 = np.take(vertices, part[:, 0], axis=0)
        u = np.take(vertices, part[:, 1], axis=0)
        w = np.take(vertices, part[:, 2], axis=0)
        if centre is not None:
            _corner_mean(p0, u, w, out=centre[begin : begin + CHUNK_ROWS])
        w -= u  # p2 - p1
        u -= p0  # p1 - p0
        crosses[begin : begin + CHUNK_ROWS] = cross_rows(u, w)
    return crosses, centre


def cross_rows(u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Row-wise cross products of (n, 3) float64 arrays, as :func:`numpy.cross`, bit for bit.

    The same products and differences in the same order, written out per
    column: numpy's own function moves axes and copies its inputs first.
    """
    crosses = np.empty_like(u)
    crosses[:, 0] = u[:, 1] * w[:, 2] - u[:, 2] * w[:, 1]
    crosses[:, 1] = u[:, 2] * w[:, 0] - u[:, 0] * w[:, 2]
    crosses[:, 2] = u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0]
    return crosses


def face_normals_and_area(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, float]:
    """Unit face normals and total area from one cross product per face.

    The normals equal :attr:`trimesh.Trimesh.face_normals` (zero for a
    degenerate face) and the area :attr:`trimesh.Trimesh.area`, bit for bit:
    the same arithmetic as trimesh's functions, without the cached-property
    machinery or the (n, 3, 3) array of triangles.

    Parameters
    ----------
    vertices : (v, 3) float
    faces : (n, 3) int

    Returns
    -------
    normals : (n, 3) float64
    area : float
    """
    return _normals_and_area(_edge_crosses(vertices, faces))


def face_geometry(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
    """:func:`face_normals_and_area` and :func:`face_centroids` from one gather of the corners.

    Parameters
    ----------
    vertices : (v, 3) float
    faces : (n, 3) int

    Returns
    -------
    normals : (n, 3) float64
    area : float
    centroids : (n, 3) float64
        Each equal, bit for bit, to what the two functions return.
    """
    crosses, centroids = _crosses_and_centroids(vertices, faces)
    normals, area = _normals_and_area(crosses)
    return normals, area, centroids


def _normals_and_area(crosses: np.ndarray) -> tuple[np.ndarray, float]:
    """Unit normals (n, 3) and total area from the faces' edge cross products (n, 3).

    ``crosses`` may be overwritten (it becomes the normals).
    """
    area = float(trimesh.triangles.area(crosses=crosses).sum())
    # trimesh.util.unitize's arithmetic; when every face has a normal, without its masks
    norm = np.sqrt(np.dot(crosses * crosses, [1.0, 1.0, 1.0]))
    if (norm > trimesh.util.TOL_ZERO).all():
        np.reciprocal(norm, out=norm)
        crosses *= norm.reshape((-1, 1))
        return crosses, area
    unit, valid = trimesh.triangles.normals(crosses=crosses)
    padded = np.zeros((len(crosses), 3), dtype=np.float64)
    padded[valid] = unit
    return padded, area


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit face normals, (n, 3) float64, as :attr:`trimesh.Trimesh.face_normals`.

    Parameters
    ----------
    vertices : (v, 3) float
    faces : (n, 3) int
    """
    return face_normals_and_area(vertices, faces)[0]


def surface_area(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Total area of the faces, as :attr:`trimesh.Trimesh.area`.

    Parameters
    ----------
    vertices : (v, 3) float
    faces : (n, 3) int
    """
    return float(trimesh.triangles.area(crosses=_edge_crosses(vertices, faces)).sum())


def face_centroids(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Face centroids, (n, 3) float64, equal to :attr:`trimesh.Trimesh.triangles_center`.

    Parameters
    ----------
    vertices : (v, 3) float
    faces : (n, 3) int
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces)
    # without the (n, 3, 3) copy; np.take gathers rows about twice as fast as fancy
    # indexing, with the same values
    first = np.take(vertices, faces[:, 0], axis=0)
    second = np.take(vertices, faces[:, 1], axis=0)
    return _corner_mean(first, second, np.take(vertices, faces[:, 2], axis=0), out=first)


def _corner_mean(
    p0: np.ndarray, p1: np.ndarray, p2: np.ndarray, out: np.ndarray | None = None
) -> np.ndarray:
    """``((p0 + p1) + p2) / 3`` row by row, (n, 3): the additions of ``triangles.mean(axis=1)``.

    Written into ``out`` if given (which may be ``p0``).
    """
    total = np.add(p0, p1, out=out)
    total += p2
    total /= 3.0
    return total


def unshared_vertex(faces: np.ndarray, pairs: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Vertex of each face of a pair off the shared edge, (m, 2) int64, as trimesh.

    -1 where a face does not have exactly one such vertex (degenerate faces),
    as :attr:`trimesh.Trimesh.face_adjacency_unshared`.

    Parameters
    ----------
    faces : (n, 3) int
    pairs : (m, 2) int
        Adjacent faces.
    edges : (m, 2) int
        Their shared edge.
    """
    return np.stack([_off_edge(faces, pairs[:, 0], edges), _off_edge(faces, pairs[:, 1], edges)], 1)


def _off_edge(faces: np.ndarray, which: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Vertex of face ``which[i]`` not on ``edges[i]``, or -1 unless there is exactly one."""
    tri = np.asarray(faces, dtype=np.int64)[which]
    off = (tri != edges[:, :1]) & (tri != edges[:, 1:])
    return np.where(off.sum(axis=1) == 1, (tri * off).sum(axis=1), -1)


def boundary_length(graph: DualGraph, labels: np.ndarray) -> float:
    """Total length of the interior edges between faces of different labels.

    Parameters
    ----------
    graph : DualGraph
        The mesh's dual graph (:func:`dual_graph`).
    labels : (n,) int
        Label of every face.
    """
    labels = np.asarray(labels)
    cut = labels[graph.pairs[:, 0]] != labels[graph.pairs[:, 1]]
    return float(graph.edge_length[cut].sum())


def dual_graph(mesh: trimesh.Trimesh, adjacency: MeshAdjacency | None = None) -> DualGraph:
    """Build the dual graph of ``mesh``; its per-edge geometry is computed on first use.

    Only edges shared by exactly two faces become dual edges (as
    :attr:`trimesh.Trimesh.face_adjacency`, which this reproduces exactly,
    in the same order); an edge of three or more faces (non-manifold)
    separates them.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Triangle mesh with merged vertices.
    adjacency : MeshAdjacency, optional
        The face adjacency of this very mesh, when the caller has it (the
        input check's, :meth:`meshseg.pipeline.state.State.adjacency_of`):
        it spares a sort of all the mesh's edges.

    Returns
    -------
    DualGraph
    """
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    if adjacency is not None:
        check_adjacency(adjacency, len(faces))
        pairs, edges, slots = adjacency.pairs, adjacency.edges, adjacency.slots
    else:
        structure = edge_structure(faces)
        pairs, edges, slots = structure.pairs, structure.edges, structure.slots
    return DualGraph(
        n_faces=len(faces), pairs=pairs, edges=edges, vertices=vertices, faces=faces, slots=slots
    )


@dataclass(frozen=True)
class MeshAdjacency:
    """Face adjacency and components of one mesh, computed once and handed on.

    The input check (:func:`meshseg.mesh.check.check_mesh`) computes them for
    the mesh the stages see (:attr:`~meshseg.mesh.check.CheckedMesh.adjacency`);
    the runner keeps them in the run's full-mesh memo
    (:attr:`meshseg.pipeline.memo.FullMeshMemo.adjacency`), and stages pass
    them to :func:`dual_graph` and :func:`face_components` for that mesh
    (:meth:`meshseg.pipeline.state.State.adjacency_of`) instead of sorting its
    edges again, one of the costliest passes on a large mesh.

    Attributes
    ----------
    pairs : (m, 2) int32 or int64
        Adjacent faces, as :func:`face_adjacency`.
    edges : (m, 2) int32 or int64
        Their shared edge.
    components : (n,) int64
        Connected component of every face, as :func:`pair_components`.
    slots : (m, 2) int64 or None
        Cells distinct among each face's pairs (:attr:`EdgeStructure.slots`).
    """

    pairs: np.ndarray
    edges: np.ndarray
    components: np.ndarray
    slots: np.ndarray | None = None

    @property
    def n_faces(self) -> int:
        """Number of faces of the mesh these belong to."""
        return len(self.components)


def mesh_adjacency(mesh: trimesh.Trimesh) -> MeshAdjacency:
    """The :class:`MeshAdjacency` of ``mesh``, computed from its faces (one edge sort)."""
    structure = edge_structure(np.asarray(mesh.faces, dtype=np.int64))
    components = pair_components(len(mesh.faces), structure.pairs)
    return MeshAdjacency(structure.pairs, structure.edges, components, structure.slots)


def check_adjacency(adjacency: MeshAdjacency, n_faces: int) -> None:
    """Refuse an adjacency computed for a mesh of another face count (a caller's bug)."""
    if adjacency.n_faces != n_faces:
        raise ValueError(
            f"the adjacency given is of a mesh of {adjacency.n_faces} faces, not of this "
            f"mesh's {n_faces}: pass the adjacency of this mesh, or none"
        )


def group_rows(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Identical rows of an (r, 3) int64 array, numbered by first appearance.

    Returns ``first`` (g,), the index of each group's first row (ascending),
    and ``group`` (r,), the group of every row. Rows are sorted by a 64-bit
    hash; equal hashes are checked to hold equal rows, and on a collision
    the rows are sorted exactly instead.
    """
    mixed = rows.astype(np.uint64)
    key = mixed[:, 0] * np.uint64(0x9E3779B97F4A7C15)
    key ^= mixed[:, 1] * np.uint64(0xC2B2AE3D27D4EB4F)
    key ^= mixed[:, 2]
    # distinct hashes mean distinct rows: a plain sort settles the usual case
    plain = np.sort(key)
    if not (plain[1:] == plain[:-1]).any():
        every = np.arange(len(rows), dtype=np.int64)
        return every, every.copy()
    order = np.argsort(key, kind="stable")
    ordered = key[order]
    same = ordered[1:] == ordered[:-1]
    if same.any():
        sorted_rows = rows[order]
        if not (sorted_rows[1:][same] == sorted_rows[:-1][same]).all():  # hash collision
            order = np.lexsort((rows[:, 2], rows[:, 1], rows[:, 0]))
            sorted_rows = rows[order]
            same = (sorted_rows[1:] == sorted_rows[:-1]).all(axis=1)
    # stable sorts keep each group's rows in input order: its first is the first row
    starts = np.flatnonzero(np.r_[True, ~same])
    first = order[starts]
    rank = np.empty(len(first), dtype=np.int64)
    by_first = np.argsort(first)
    rank[by_first] = np.arange(len(first))
    group = np.empty(len(rows), dtype=np.int64)
    group[order] = rank[np.cumsum(np.r_[True, ~same]) - 1]
    return first[by_first], group


def pair_components(n: int, pairs: np.ndarray) -> np.ndarray:
    """Connected component of each of ``n`` faces joined by ``pairs`` (m, 2), shape (n,) int64.

    Components are numbered by their smallest face index, so the numbering
    depends on nothing but the faces and pairs.
    """
    graph = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    count, raw = csgraph.connected_components(graph, directed=False)
    if count == 1:
        return np.zeros(n, dtype=np.int64)
    # renumber by first appearance so component 0 holds face 0
    _, first = np.unique(raw, return_index=True)
    rank = np.empty(len(first), dtype=np.int64)
    rank[np.argsort(first)] = np.arange(len(first))
    return rank[raw]


def face_components(mesh: trimesh.Trimesh, adjacency: MeshAdjacency | None = None) -> np.ndarray:
    """Connected component of every face over the dual graph, shape (n,) int64.

    Components are numbered by their smallest face index, so the numbering
    does not depend on anything but the mesh. ``adjacency``, the mesh's own
    (see :func:`dual_graph`), spares the edge sort.
    """
    if adjacency is not None:
        check_adjacency(adjacency, len(mesh.faces))
        return adjacency.components.copy()
    pairs, _ = face_adjacency(mesh.faces)
    return pair_components(len(mesh.faces), pairs)
