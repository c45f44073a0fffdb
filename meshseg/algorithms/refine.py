"""Boundary refinement on the full mesh by minimum cut, and island merging.

A large mesh is segmented on a simplified copy and the labels are carried to
the full mesh face by face; the boundaries then zig-zag and sit off the true
creases. :func:`refine_boundaries` re-draws every boundary between two
segments ``a`` and ``b`` as a minimum cut through a band of faces around it
(Katz & Tal 2003, "Hierarchical mesh decomposition using fuzzy clustering and
cuts"): the band faces are free, the faces of ``a`` and ``b`` just outside the
band are tied to the source and the sink, and a dual edge costs

    ``1 / (1 + ang(i, j) / mean(ang))  *  length(i, j) / mean(length)``
    ``  *  (1 + (d / (prior_scale * radius))**2)``

so the cut runs along concave creases and otherwise stays short (the length
factor makes the cost a length, independent of the triangulation). The last
factor, with ``d`` the edge's distance from the current boundary, is not in
Katz & Tal: without it a wide band lets the cut jump to any cheaper crease
in reach (a neck boundary to the chin line), which on the Princeton meshes
made boundaries worse than the projected ones. :func:`merge_islands` then
makes every segment one connected piece.

Boundaries on no crease
-----------------------
Where a boundary crosses a featureless region (a limb that blends into the
body, the flank of a scan), no crease holds it and the prior pins it to the
projected boundary, whose teeth follow the working mesh's triangles. So
after the pinned cut, the cut's mean cost per length is compared with the
median cost of the band's edges: a cut on a crease is far cheaper than its
surroundings, a cut on no crease is not. When it is above ``crease_ratio``
times that median, the boundary is *free*: it is cut again without the prior,
in a band ``free_band`` times as wide, up to ``free_passes`` times (each pass
centred on the last cut), so it slides to the shortest loop nearby, the
minima rule's place for a part boundary where the surface gives no other.
Chosen by 2-fold cross-validation on the Princeton meshes (docs/quality.md):
a band twice as wide, three passes, ratio 0.1; wider bands (6 and 8) reach
unrelated creases and score worse.

Band width
----------
The band is metric, not a number of hops: a face is in the band of the
``a``-``b`` boundary when its shortest dual-graph path (centroid to centroid)
to a face on that boundary is at most ``band_width * sqrt(mesh.area)``. A
band in hops would have to grow with the resolution (a face of a working mesh
100 times coarser spans about 10 full-mesh hops); a length does not. The
right radius follows the error of the labels, about one working-mesh edge:
with working meshes of 2000-4000 faces (mean edge 0.04-0.028 sqrt(area))
radii of 0.02-0.03 sqrt(area) worked best. Callers that know the working
mesh can give ``band_radius`` directly (about 0.8 working-mesh edges).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import trimesh
from scipy.sparse import csgraph

from meshseg.algorithms.katz_tal import ETA
from meshseg.errors import MeshsegError
from meshseg.labels import as_labels, distinct
from meshseg.mesh.geometry import (
    DualGraph,
    angular_distance,
    distances_between,
    dual_graph,
    face_adjacency,
    index_dtype,
)
from meshseg.parallel import available_cpus, in_thread

logger = logging.getLogger(__name__)

# Largest capacity of one dual edge after scaling to integers.
_EDGE_CAP = 1_000_000
# Bound on the total flow, so int32 arithmetic in the max-flow solver cannot overflow.
_FLOW_CAP = 1_000_000_000
# At most this many edges are used to estimate the mean angular distance.
_MEAN_SAMPLE = 200_000
#: meshes of this many faces and more prepare in two threads (:func:`prepare_refinement`)
THREADED_PREPARE_FACES = 200_000


def _edge_data(mesh: trimesh.Trimesh, graph: DualGraph | None = None) -> DualGraph:
    """The dual graph of ``mesh``: ``graph`` when given (checked), else a new lazy one."""
    n = len(mesh.faces)
    if graph is None:
        return dual_graph(mesh)
    if graph.n_faces != n:
        raise MeshsegError(
            f"the dual graph has {graph.n_faces} faces but the mesh has {n}; "
            "pass the dual graph of this mesh"
        )
    return graph


def min_cut_source_side(capacity: sp.csr_matrix, source: int, sink: int) -> tuple[np.ndarray, int]:
    """Minimum s-t cut of a directed graph with integer capacities.

    Parameters
    ----------
    capacity : (p, p) sparse, integer
        ``capacity[u, v]`` is the capacity of the arc u -> v (an undirected
        edge is two arcs). Values must fit in int32.
    source, sink : int
        Terminal nodes.

    Returns
    -------
    side : (p,) bool
        True for nodes on the source side of a minimum cut (those reachable
        from the source in the residual graph of a maximum flow).
    value : int
        The maximum flow, equal to the capacity of the cut.
    """
    cap = sp.csr_matrix(capacity, dtype=np.int32)
    cap.sum_duplicates()
    cap.eliminate_zeros()
    try:
        import maxflow
    except ImportError:  # PyMaxflow is a dependency; scipy gives the same cut, ~7x slower
        return _min_cut_scipy(cap, source, sink)
    p = cap.shape[0]
    coo = cap.tocoo()
    u, v, c = coo.row.astype(np.int64), coo.col.astype(np.int64), coo.data.astype(np.int64)
    if source == sink:
        raise MeshsegError("the source and the sink must be different nodes")
    # Boykov-Kolmogorov on the reversed graph (source and sink swapped, every arc turned
    # around): at the end its sink tree is exactly the nodes that reach its sink, the
    # original source, in the residual graph, i.e. the nodes reachable from the source
    # in the original one: the same (unique, smallest) source side scipy's BFS gives.
    graph = maxflow.GraphInt(p, len(c))
    graph.add_nodes(p)
    direct = int(c[(u == source) & (v == sink)].sum())
    inner = (u != source) & (u != sink) & (v != source) & (v != sink)
    if inner.any():
        graph.add_edges(v[inner], u[inner], c[inner], np.zeros(int(inner.sum()), dtype=np.int64))
    out_s = (u == source) & (v != sink) & (v != source)
    into_t = (v == sink) & (u != source) & (u != sink)
    # arcs source -> x become x -> (new sink); arcs x -> sink become (new source) -> x
    if into_t.any():
        graph.add_grid_tedges(u[into_t], c[into_t], np.zeros(int(into_t.sum()), dtype=np.int64))
    if out_s.any():
        graph.add_grid_tedges(v[out_s], np.zeros(int(out_s.sum()), dtype=np.int64), c[out_s])
    value = int(graph.maxflow()) + direct
    side = graph.get_grid_segments(np.arange(p)).astype(bool)
    side[source], side[sink] = True, False
    return side, value


def _min_cut_scipy(cap: sp.csr_matrix, source: int, sink: int) -> tuple[np.ndarray, int]:
    """:func:`min_cut_source_side` by scipy's Dinic and a BFS of the residual graph."""
    result = csgraph.maximum_flow(cap, source, sink, method="dinic")
    # residual capacity cap - flow on every arc, both directions
    flow = result.flow.tocsr().astype(np.int64)
    residual = (cap.astype(np.int64) - flow).tocsr()
    residual.data[residual.data < 0] = 0
    residual.eliminate_zeros()
    reached = csgraph.breadth_first_order(
        residual, source, directed=True, return_predecessors=False
    )
    side = np.zeros(cap.shape[0], dtype=bool)
    side[reached] = True
    return side, int(result.flow_value)


def _centroid_distance(data: DualGraph, centroids: np.ndarray) -> np.ndarray:
    """Centroid-to-centroid distance of every dual edge, (m,), never exactly zero."""
    dist = distances_between(centroids, data.pairs[:, 0], data.pairs[:, 1])
    # a zero weight would drop the edge from the sparse graph
    return np.maximum(dist, 1e-12 * max(float(dist.max(initial=0.0)), 1e-300))


@dataclass(frozen=True)
class PreparedMesh:
    """What :func:`refine_boundaries` needs of a mesh whatever its labels.

    Build it with :func:`prepare_refinement`, possibly ahead of time (the
    pipeline does so while the decimator runs); pass it to
    :func:`refine_boundaries` with the same mesh.

    Attributes
    ----------
    mesh : trimesh.Trimesh
        The mesh it was built from.
    area : float
        Surface area.
    data : DualGraph
        Dual edges with their by-face layout, normals and the mesh arrays.
    distance_graph : (n, n) sparse
        The dual graph with :attr:`weight` on its edges, for band distances;
        its index arrays are ``data``'s by-face layout itself.
    sample_cos, sample_convex : (s,) float64, (s,) bool
        Dihedral cosine and convexity of the regular edge sample the mean
        angular distance is taken over.
    mean_edge_length : float
        Mean length of the shared mesh edges (1 when there are none);
        ``data.edge_length`` is computed with it.
    """

    mesh: trimesh.Trimesh
    area: float
    data: DualGraph
    distance_graph: sp.csr_matrix
    sample_cos: np.ndarray
    sample_convex: np.ndarray
    mean_edge_length: float

    @property
    def centroids(self) -> np.ndarray:
        """Face centroids, (n, 3) float64 (``data``'s; see :meth:`release_centroids`)."""
        return self.data.centroids

    def release_centroids(self) -> None:
        """Forget the centroids, which refinement does not read (computed again if asked)."""
        self.data.release_centroids()

    @property
    def weight(self) -> np.ndarray:
        """Centroid-to-centroid length of each dual edge, (m,) float64.

        Read back from :attr:`distance_graph`, which holds each edge twice
        (once from each face), so no third copy is kept.
        """
        weight = np.empty(len(self.data.pairs))
        weight[self.data.edge_id] = self.distance_graph.data
        return weight

    def mean_angular(self, eta: float) -> float:
        """Mean angular distance over the mesh (over a regular subsample on large meshes)."""
        ang = angular_distance(self.sample_cos, self.sample_convex, eta)
        mean = float(ang.mean()) if len(ang) else 0.0
        return mean if mean > 0 else 1.0


def _by_face_and_lengths(data: DualGraph) -> None:
    """Compute ``data``'s by-face layout and edge lengths (kept in its cache)."""
    data.edge_id  # noqa: B018 - computes and caches the layout
    data.edge_length  # noqa: B018


def prepare_refinement(mesh: trimesh.Trimesh, graph: DualGraph | None = None) -> PreparedMesh:
    """Compute the label-independent arrays of ``mesh`` that refinement reads.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The full-resolution mesh, (n,) faces.
    graph : DualGraph, optional
        The mesh's dual graph if the caller has it (see :func:`refine_boundaries`).

    Returns
    -------
    PreparedMesh
    """
    data = _edge_data(mesh, graph)
    n = data.n_faces
    by_face = None
    if n >= THREADED_PREPARE_FACES and available_cpus() > 1:
        # the by-face layout and the edge lengths in a thread, beside
        # the normals and centroids here: numpy runs both without the GIL
        by_face = in_thread(_by_face_and_lengths, data, name="meshseg-prepare")
    try:
        area, centroids = data.area, data.centroids
        weight = _centroid_distance(data, centroids)
    finally:
        if by_face is not None:
            by_face()
    # the 32-bit layout serves as the graph's own index arrays (no copy)
    distance_graph = sp.csr_matrix(
        (weight[data.edge_id], data.neighbour, data.indptr), shape=(n, n)
    )
    del weight
    m = len(data.pairs)
    sample_cos, sample_convex = data.cos_convex(np.arange(0, m, max(1, m // _MEAN_SAMPLE)))
    mean_len = float(data.edge_length.mean()) if m else 0.0
    return PreparedMesh(
        mesh,
        float(area),
        data,
        distance_graph,
        sample_cos,
        sample_convex,
        mean_len or 1.0,
    )


def _pair_seeds(pairs: np.ndarray, labels: np.ndarray, boundary: np.ndarray, a: int, b: int):
    """Faces (ascending) on a dual edge of ``boundary`` between labels ``a`` and ``b``."""
    ends = pairs[boundary]
    la, lb = labels[ends[:, 0]], labels[ends[:, 1]]
    on_ab = ((la == a) & (lb == b)) | ((la == b) & (lb == a))
    return np.unique(ends[on_ab])


def _band(
    dist: np.ndarray, labels: np.ndarray, counts: np.ndarray, a: int, b: int
) -> tuple[np.ndarray, np.ndarray]:
    """Band faces (p,) ascending and their distances (p,) from the ``a``-``b`` boundary.

    ``dist`` (n,) is the distance from the boundary, inf beyond the radius.
    The band is the faces of ``a`` or ``b`` in reach, less a core of a side
    the band would swallow whole (its faces at least half the largest
    distance stay fixed).
    """
    reached = np.flatnonzero(np.isfinite(dist))
    lab, near = labels[reached], dist[reached]
    band = (lab == a) | (lab == b)
    for side in (a, b):
        side_band = band & (lab == side)
        if side_band.sum() == counts[side]:
            band &= ~(side_band & (near >= 0.5 * near[side_band].max()))
    return reached[band], near[band]


def _refine_pair(
    labels: np.ndarray,
    counts: np.ndarray,
    a: int,
    b: int,
    graph: sp.csr_matrix,
    boundary: np.ndarray,
    data: DualGraph,
    local: np.ndarray,
    angular: np.ndarray,
    radius: float,
    eta: float,
    mean_ang: float,
    mean_len: float,
    weight_by_length: bool,
    prior_scale: float | None,
) -> tuple[int, np.ndarray]:
    """Re-cut the boundary between segments ``a`` and ``b`` in place.

    ``graph`` (n, n) is the centroid-distance dual graph and ``boundary`` (e,)
    the dual edges that join different labels now. ``counts`` (number of
    faces per label) is updated too. ``local`` (n,)
    int32 or int64 is scratch space holding -1 everywhere, and is left so;
    ``angular`` (m,) the angular distances found so far (NaN: not yet). Returns
    the number of faces changed and the dual edges (r,) at the band faces,
    whose labels may differ now.
    """
    none = np.zeros(0, dtype=np.int64)
    seeds = _pair_seeds(data.pairs, labels, boundary, a, b)
    if len(seeds) == 0:
        return 0, none
    dist = csgraph.dijkstra(graph, indices=seeds, min_only=True, limit=radius)
    nodes, near = _band(dist, labels, counts, a, b)
    p = len(nodes)
    if p == 0:
        return 0, none
    u, nbr, edge = data.incident(nodes)
    cap = 1.0 / (1.0 + _cached_angular(data, eta, edge, angular) / mean_ang)
    if weight_by_length:
        cap = cap * (data.edge_length[edge] / mean_len)
    local[nodes] = np.arange(p)
    v = local[nbr]
    local[nodes] = -1
    inner = v >= 0
    if prior_scale is not None:
        # cutting far from the current boundary costs more: twice at prior_scale * radius
        mid = np.where(inner, 0.5 * (near[u] + near[np.maximum(v, 0)]), near[u])
        cap = cap * (1.0 + (mid / (prior_scale * radius)) ** 2)
    to_src = ~inner & (labels[nbr] == a)
    to_snk = ~inner & (labels[nbr] == b)
    src_total = cap[to_src].sum()
    snk_total = cap[to_snk].sum()
    if src_total <= 0 or snk_total <= 0:
        return 0, none
    scale = min(_EDGE_CAP / max(cap.max(), 1e-300), _FLOW_CAP / min(src_total, snk_total))
    icap = np.maximum(1, np.rint(cap * scale)).astype(np.int64)

    s, t = p, p + 1
    arc_u = np.concatenate([u[inner], np.full(to_src.sum(), s), u[to_snk]])
    arc_v = np.concatenate([v[inner], u[to_src], np.full(to_snk.sum(), t)])
    arc_c = np.concatenate([icap[inner], icap[to_src], icap[to_snk]])
    graph = sp.csr_matrix((arc_c, (arc_u, arc_v)), shape=(p + 2, p + 2))
    side, _ = min_cut_source_side(graph, s, t)
    new = np.where(side[:p], a, b)
    old = labels[nodes]
    changed = int((old != new).sum())
    counts[a] += int((new == a).sum() - (old == a).sum())
    counts[b] += int((new == b).sum() - (old == b).sum())
    labels[nodes] = new
    return changed, edge


def _cut_and_band_costs(
    data: DualGraph,
    labels: np.ndarray,
    boundary: np.ndarray,
    a: int,
    b: int,
    band_edges: np.ndarray,
    eta: float,
    angular: np.ndarray,
    mean_ang: float,
    scratch: np.ndarray,
) -> tuple[float, float]:
    """Cost per length of the ``a``-``b`` cut, and the median cost of the band's edges.

    The cost of an edge is the concavity factor of :func:`_refine_pair`,
    ``1 / (1 + ang / mean_ang)``: 1 on a flat edge, near 0 on a deep
    concave crease. ``boundary`` (e,) holds the dual edges joining different
    labels, ``band_edges`` (r,) the dual edges at the last band's faces
    (repeats allowed). With no ``a``-``b`` edge left the cut counts as on a
    crease (cost 0). ``scratch`` (m,) int32 or int64, any content, is overwritten at
    the band's edges (:func:`_each_once`).
    """
    ends = data.pairs[boundary]
    la, lb = labels[ends[:, 0]], labels[ends[:, 1]]
    on = boundary[((la == a) & (lb == b)) | ((la == b) & (lb == a))]
    if len(on) == 0 or len(band_edges) == 0:
        return 0.0, 1.0
    length = data.edge_length[on]
    cut = 1.0 / (1.0 + _cached_angular(data, eta, on, angular) / mean_ang)
    band = _each_once(band_edges, scratch)
    around = 1.0 / (1.0 + _cached_angular(data, eta, band, angular) / mean_ang)
    return float((cut * length).sum() / max(float(length.sum()), 1e-300)), float(np.median(around))


def _each_once(values: np.ndarray, scratch: np.ndarray) -> np.ndarray:
    """Each of ``values`` (r,) once, in no particular order, without a sort.

    ``scratch`` (m,) int32, int64 or float64 has a cell for every value; its content
    does not matter and is overwritten at ``values``. Each position is written
    at its value and the last write stays: one position per distinct value.
    """
    position = np.arange(len(values), dtype=scratch.dtype)
    scratch[values] = position
    return values[scratch[values] == position]


def _cached_angular(data: DualGraph, eta: float, edge: np.ndarray, cache: np.ndarray) -> np.ndarray:
    """Angular distance (r,) of the dual edges ``edge`` (r,), each computed once.

    ``cache`` (m,) holds those found so far, NaN for the others, and is
    filled in (an edge is in the bands of both its faces and of several
    boundaries).
    """
    values = cache[edge]
    missing = np.isnan(values)
    if missing.any():
        # one copy of each edge, the cache as scratch (overwritten next); the
        # distances are found edge by edge, so their order does not matter
        todo = _each_once(edge[missing], cache)
        cache[todo] = data.angular(eta, todo)
        values = cache[edge]
    return values


def _update_boundary(
    boundary: np.ndarray, data: DualGraph, labels: np.ndarray, touched: np.ndarray
) -> np.ndarray:
    """The boundary edges ``boundary`` (e,), re-read at the edges ``touched`` (r,).

    Labels change only at band faces, so an edge joins different labels now
    only if it did before or touches a band face. Returns the dual edges
    (e',) ascending that join different labels.
    """
    edges = np.concatenate([boundary, touched])
    ends = data.pairs[edges]
    now = labels[ends[:, 0]] != labels[ends[:, 1]]
    return np.unique(edges[now])


def refine_boundaries(
    mesh: trimesh.Trimesh,
    labels: np.ndarray,
    band_width: float = 0.025,
    eta: float = ETA,
    *,
    band_radius: float | None = None,
    prior_scale: float | None = 0.3,
    weight_by_length: bool = True,
    graph: DualGraph | None = None,
    merge: bool = True,
    prepared: PreparedMesh | None = None,
    free_band: float | None = None,
    crease_ratio: float = 0.1,
    free_passes: int = 3,
) -> np.ndarray:
    """Move every segment boundary onto the cheapest cut near it, on the full mesh.

    Each pair of adjacent segments ``(a, b)`` is handled in turn (in sorted
    order, with the labels as updated by the pairs before it): the faces of
    ``a`` or ``b`` within the band radius of their common boundary are
    relabelled by a minimum cut; all other faces keep their labels.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The full-resolution mesh, (n,) faces.
    labels : (n,) int
        Current segment of every face.
    band_width : float
        Band radius as a fraction of ``sqrt(mesh.area)`` (see the module
        docstring); ignored when ``band_radius`` is given.
    eta : float
        Weight of convex angles in the angular distance (Katz & Tal's eta).
    band_radius : float, optional
        Band radius in mesh units (distance from the current boundary).
        When the labels come from a working mesh, about 0.8 times its mean
        edge length measured best.
    prior_scale : float or None
        Keeps the cut near the current boundary: the capacity of an edge at
        distance ``d`` from it is multiplied by ``1 + (d / (prior_scale *
        radius))**2`` (twice the cost at ``prior_scale * radius``), so only a
        clearly cheaper crease pulls the cut far. None gives Katz & Tal's
        plain cut, which in wide bands wanders to unrelated creases.
    weight_by_length : bool
        Multiply each edge capacity by its edge length over the mean edge
        length, so the cut cost measures length (independent of triangulation).
    graph : DualGraph, optional
        The mesh's dual graph if the caller has it; otherwise a new one, whose
        geometry is computed lazily: angles for band edges alone, which on a
        large mesh is far cheaper than all of them.
    merge : bool
        Run :func:`merge_islands` on the result.
    prepared : PreparedMesh, optional
        :func:`prepare_refinement` of this mesh (and ``graph``), if the
        caller built it already; it replaces all label-independent work.
    free_band : float or None
        A boundary on no crease (see the module docstring) is cut again
        without the prior, in a band this many times the radius; None keeps
        every boundary where the first cut put it.
    crease_ratio : float
        A cut whose mean cost per length is at most this fraction of the
        median cost of its band's edges lies on a crease and stays.
    free_passes : int
        Most re-cuts of one free boundary, each centred on the last.

    Returns
    -------
    (n,) int64
        Refined labels.
    """
    n = len(mesh.faces)
    labels = as_labels(labels, "labels", n, "the mesh has {n} faces").copy()
    if not (np.isfinite(eta) and eta >= 0):
        raise MeshsegError(f"eta must be a non-negative number, got {eta!r}")
    if band_radius is None:
        if not (np.isfinite(band_width) and band_width > 0):
            raise MeshsegError(
                f"band_width must be a positive fraction of sqrt(area), got {band_width!r}"
            )
    elif not (np.isfinite(band_radius) and band_radius > 0):
        raise MeshsegError(f"band_radius must be positive, got {band_radius!r}")
    if prior_scale is not None and not (np.isfinite(prior_scale) and prior_scale > 0):
        raise MeshsegError(f"prior_scale must be positive or None, got {prior_scale!r}")
    if free_band is not None and not (np.isfinite(free_band) and free_band > 0):
        raise MeshsegError(f"free_band must be positive or None, got {free_band!r}")
    if not (np.isfinite(crease_ratio) and crease_ratio >= 0):
        raise MeshsegError(f"crease_ratio must be a non-negative number, got {crease_ratio!r}")
    if isinstance(free_passes, bool) or int(free_passes) != free_passes or free_passes < 1:
        raise MeshsegError(f"free_passes must be an integer >= 1, got {free_passes!r}")
    if prepared is None:
        prepared = prepare_refinement(mesh, graph)
    elif prepared.mesh is not mesh or prepared.data.n_faces != n:
        raise MeshsegError("`prepared` was built for another mesh; pass prepare_refinement(mesh)")
    if band_radius is None:
        radius = float(band_width) * float(np.sqrt(prepared.area))
    else:
        radius = float(band_radius)
    data = prepared.data
    if len(data.pairs) == 0:
        return labels
    # work on labels 0..k-1 whatever the caller's ids are
    ids, labels = distinct(labels)
    la, lb = labels[data.pairs[:, 0]], labels[data.pairs[:, 1]]
    cross = la != lb
    boundary_pairs = np.unique(
        np.stack([np.minimum(la[cross], lb[cross]), np.maximum(la[cross], lb[cross])], axis=1),
        axis=0,
    )
    del la, lb  # per dual edge: on a large mesh, no copies of the edges are kept
    if len(boundary_pairs):
        # every band is found from the boundary edges alone, by a Dijkstra that stops
        # at the band radius, so it touches the faces near that boundary only
        boundary = np.flatnonzero(cross)
        del cross
        counts = np.bincount(labels)
        mean_ang = prepared.mean_angular(eta)
        mean_len = prepared.mean_edge_length
        # 32-bit below 2**31 faces and edges: a band's positions and a pass's edges fit
        local = np.full(data.n_faces, -1, dtype=index_dtype(data.n_faces))
        angular = np.full(len(data.pairs), np.nan)
        # cells are written before they are read: never filled, so never touched elsewhere
        scratch = np.empty(len(data.pairs), dtype=index_dtype(len(data.pairs)))
        total = 0

        def cut_pair(a: int, b: int, band_radius: float, prior: float | None):
            # the current boundary: re-read at each call
            return _refine_pair(
                labels,
                counts,
                a,
                b,
                prepared.distance_graph,
                boundary,
                data,
                local,
                angular,
                band_radius,
                eta,
                mean_ang,
                mean_len,
                weight_by_length,
                prior,
            )

        for a, b in boundary_pairs:
            changed, touched = cut_pair(int(a), int(b), radius, prior_scale)
            total += changed
            if changed:
                boundary = _update_boundary(boundary, data, labels, touched)
            passes = 0
            while free_band is not None and passes < free_passes:
                cut, around = _cut_and_band_costs(
                    data, labels, boundary, int(a), int(b), touched, eta, angular, mean_ang, scratch
                )
                if cut <= crease_ratio * around:
                    break  # on a crease: it stays
                passes += 1
                changed, touched = cut_pair(int(a), int(b), radius * float(free_band), None)
                total += changed
                if not changed:
                    break
                boundary = _update_boundary(boundary, data, labels, touched)
        logger.debug(
            "refined %d boundaries: %d label changes, band radius %.4g",
            len(boundary_pairs),
            total,
            radius,
        )
        del local, angular, scratch, boundary  # their memory serves merge_islands
    if merge:
        labels = merge_islands(data, labels)
    return ids[labels].astype(np.int64)


def _adjacency_pairs(
    mesh_or_adjacency: trimesh.Trimesh | DualGraph | sp.spmatrix | sp.sparray,
) -> tuple[int, np.ndarray, np.ndarray]:
    """(n, pairs (m, 2), weights (m,)) from any of the accepted adjacency forms."""
    obj = mesh_or_adjacency
    if isinstance(obj, DualGraph):
        return obj.n_faces, obj.pairs, obj.edge_length
    if isinstance(obj, trimesh.Trimesh):
        vertices = np.asarray(obj.vertices, dtype=np.float64)
        pairs, edges = face_adjacency(obj.faces)
        length = np.linalg.norm(vertices[edges[:, 0]] - vertices[edges[:, 1]], axis=1)
        return len(obj.faces), pairs, length
    if sp.issparse(obj):
        coo = sp.coo_matrix(obj)
        if coo.shape[0] != coo.shape[1]:
            raise MeshsegError(f"adjacency must be square, got shape {coo.shape}")
        keep = coo.row != coo.col
        pairs = np.stack([coo.row[keep], coo.col[keep]], axis=1).astype(np.int64)
        weights = np.abs(np.asarray(coo.data[keep], dtype=np.float64))
        return coo.shape[0], pairs, weights
    raise MeshsegError(
        f"pass a trimesh.Trimesh, a DualGraph or a sparse face adjacency, got {type(obj).__name__}"
    )


def merge_islands(
    mesh_or_adjacency: trimesh.Trimesh | DualGraph | sp.spmatrix | sp.sparray,
    labels: np.ndarray,
) -> np.ndarray:
    """Make every segment one connected piece by merging its stray pieces away.

    Every connected piece of a label other than that label's largest piece
    (by face count; ties: the piece with the smallest face index) is given
    the neighbouring label it shares the most boundary with (edge length, or
    the adjacency weights), repeated until stable. Each round merges only
    pieces that touch no smaller stray piece, so two adjacent stray pieces
    never swap labels. A piece with no neighbours at all (a separate mesh
    component) keeps its label.

    Parameters
    ----------
    mesh_or_adjacency : trimesh.Trimesh, DualGraph or (n, n) sparse
        Face adjacency. A sparse matrix gives the shared boundary weight of
        each adjacent face pair (use ones to count shared edges).
    labels : (n,) int

    Returns
    -------
    (n,) int64
    """
    n, pairs, weights = _adjacency_pairs(mesh_or_adjacency)
    labels = as_labels(labels, "labels", n, "the mesh has {n} faces").copy()
    if n == 0:
        return labels
    # Each round works on the pieces of the round before as nodes, joined by the
    # edges between pieces only (in their input order, so every sum is the same):
    # a piece keeps one label, so the faces' pieces are unions of the last ones.
    # The first round, on the faces themselves, finds its pieces on the dual
    # graph's by-face layout when there is one (no copy of the edges), and
    # its nodes' sizes (one face) and first faces (their own) are implicit.
    by_face = None
    if isinstance(mesh_or_adjacency, DualGraph):
        by_face = (mesh_or_adjacency.indptr, mesh_or_adjacency.neighbour)
    node = None  # piece of every face; None: each face its own
    size = first = None
    i, j, w = pairs[:, 0], pairs[:, 1], np.asarray(weights, dtype=np.float64)
    for _ in range(n):
        piece, count, new, cut = _merge_round(i, j, w, labels, size, first, by_face)
        by_face = None
        if new is None:
            break
        node = piece if node is None else piece[node]
        i, j, w = piece[i[cut]], piece[j[cut]], w[cut]
        size, first = _piece_size_and_first(piece, count, size, first)
        labels = new
    return labels if node is None else labels[node]


def _piece_size_and_first(
    piece: np.ndarray, count: int, size: np.ndarray | None, first: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """Face count and smallest face of each of ``count`` pieces of the nodes, (count,) each.

    ``piece`` (v,) is every node's piece; ``size`` and ``first`` (v,) the
    nodes' own, or None when every node is one face (its index its own).
    """
    if size is None:
        sizes = np.bincount(piece, minlength=count).astype(np.int64)
        return sizes, _first_of_groups(piece, count)
    sizes = np.bincount(piece, weights=size, minlength=count).astype(np.int64)
    return sizes, _group_min(piece, first, count)


def _group_min(group: np.ndarray, values: np.ndarray, count: int) -> np.ndarray:
    """Smallest of ``values`` (r,) in each of ``count`` groups (``group`` (r,)), (count,)."""
    out = np.full(count, np.iinfo(np.int64).max, dtype=np.int64)
    if len(values) and values[0] == 0 and (np.diff(values) == 1).all():
        out[group[::-1]] = values[::-1]  # ascending values: the first of each group wins
    else:
        np.minimum.at(out, group, values)
    return out


def _first_of_groups(group: np.ndarray, count: int) -> np.ndarray:
    """Smallest index ``r`` with ``group[r] == g`` for each of ``count`` groups, (count,) int64.

    :func:`_group_min` of ``np.arange(len(group))``, without that array: the
    last write of each cell stays, so writing in descending order leaves the
    smallest index.
    """
    out = np.full(count, np.iinfo(np.int64).max, dtype=np.int64)
    out[group[::-1]] = np.arange(len(group) - 1, -1, -1, dtype=np.int64)
    return out


#: rows (faces or edges) per chunk of the first island-merging round's full-mesh passes
_MERGE_CHUNK = 1 << 20


def _cross_edges(i: np.ndarray, j: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Edges (c,) ascending whose ends have different labels, a chunk of edges at a time."""
    found = []
    for start in range(0, len(i), _MERGE_CHUNK):
        stop = start + _MERGE_CHUNK
        differ = labels[i[start:stop]] != labels[j[start:stop]]
        found.append(np.flatnonzero(differ) + start)
    return np.concatenate(found) if found else np.zeros(0, dtype=np.int64)


def _pieces_by_face(
    indptr: np.ndarray, neighbour: np.ndarray, labels: np.ndarray
) -> tuple[int, np.ndarray]:
    """Same-label connected pieces of the faces, from a dual graph's by-face layout.

    ``indptr`` (n + 1,) and ``neighbour`` (2 m,) are :attr:`DualGraph.indptr`
    and :attr:`DualGraph.neighbour`, each edge once from each face; the
    entries joining two faces of one label are copied into a CSR graph with
    32-bit indices (64-bit above 2**31 entries) and no stored weights, a
    million faces at a time. That graph is symmetric, so its strongly
    connected components (scipy's, which read no transposed copy) are the
    pieces; their numbering differs from that of an undirected search, and
    nothing that uses them depends on it.

    Returns
    -------
    count : int
        Number of pieces.
    piece : (n,) int
        Piece of every face.
    """
    n = len(labels)
    width = np.int32 if max(n, len(neighbour)) < 2**31 - 1 else np.int64
    indices = np.empty(len(neighbour), dtype=width)
    row_end = np.zeros(n + 1, dtype=width)
    kept = 0
    for start in range(0, n, _MERGE_CHUNK):
        stop = min(n, start + _MERGE_CHUNK)
        lo, hi = int(indptr[start]), int(indptr[stop])
        ends = indptr[start + 1 : stop + 1] - lo
        nbr = neighbour[lo:hi]
        same = labels[nbr] == np.repeat(labels[start:stop], np.diff(indptr[start : stop + 1]))
        kept_here = np.zeros(hi - lo + 1, dtype=np.int64)
        np.cumsum(same, out=kept_here[1:])
        row_end[start + 1 : stop + 1] = kept + kept_here[ends]
        total = int(kept_here[-1])
        indices[kept : kept + total] = nbr[same]
        kept += total
    graph = sp.csr_matrix(
        (np.broadcast_to(np.float64(1.0), (kept,)), indices[:kept], row_end), shape=(n, n)
    )
    count, piece = csgraph.connected_components(graph, directed=True, connection="strong")
    return int(count), piece


def _merge_round(
    i: np.ndarray,
    j: np.ndarray,
    weights: np.ndarray,
    labels: np.ndarray,
    size: np.ndarray | None,
    first: np.ndarray | None,
    by_face: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, int, np.ndarray | None, np.ndarray]:
    """One round of :func:`merge_islands` on a graph of nodes.

    Parameters
    ----------
    i, j : (m,) int
        Edges between nodes; ``weights`` (m,) their shared boundary.
    labels : (v,) int
        Label of every node.
    size, first : (v,) int or None
        Face count and smallest face index of every node; None when every
        node is one face (its count 1, its face its own index).
    by_face : (indptr, neighbour), optional
        The edges ``i``-``j`` by node (:attr:`DualGraph.indptr`,
        :attr:`DualGraph.neighbour`), to find the pieces without a copy
        of the edges (:func:`_pieces_by_face`).

    Returns
    -------
    piece : (v,) int
        The same-label connected piece of every node.
    count : int
        Number of pieces.
    new : (count,) int64 or None
        Label of each piece after the round; None when nothing is merged.
    cut : (c,) int64
        The edges (ascending) between different pieces: those whose ends
        have different labels, as a same-label edge lies in one piece.
    """
    v = len(labels)
    if by_face is not None:
        count, piece = _pieces_by_face(by_face[0], by_face[1], labels)
        cut = _cross_edges(i, j, labels)
    else:
        same = labels[i] == labels[j]
        graph = sp.coo_matrix((np.ones(int(same.sum())), (i[same], j[same])), shape=(v, v))
        cut = np.flatnonzero(~same)
        del same
        count, piece = csgraph.connected_components(graph, directed=False)
        del graph  # a copy of most edges: freed before the per-edge arrays below
    comp_size, comp_first = _piece_size_and_first(piece, count, size, first)
    comp_label = np.empty(count, dtype=np.int64)
    comp_label[piece] = labels
    # the main piece of each label: largest, then smallest first face
    order = np.lexsort((comp_first, -comp_size, comp_label))
    lab_sorted = comp_label[order]
    is_head = np.r_[True, lab_sorted[1:] != lab_sorted[:-1]]
    stray = np.ones(count, dtype=bool)
    stray[order[is_head]] = False
    if not stray.any():
        return piece, count, None, cut
    # boundary between stray pieces and neighbouring labels
    ci, cj = piece[i[cut]], piece[j[cut]]
    src = np.concatenate([ci, cj])
    dst = np.concatenate([cj, ci])
    w = np.concatenate([weights[cut], weights[cut]])
    # stray pieces touching a smaller stray piece wait for a later round
    rank = np.lexsort((comp_first, comp_size))  # rank by (size, first face)
    pos = np.empty(count, dtype=np.int64)
    pos[rank] = np.arange(count)
    blocked = np.zeros(count, dtype=bool)
    touch = stray[src] & stray[dst] & (pos[dst] < pos[src])
    blocked[src[touch]] = True
    active = stray & ~blocked
    sel = active[src]
    if not sel.any():
        return piece, count, None, cut  # only isolated strays remain
    key_c = src[sel]
    key_l = comp_label[dst[sel]]
    # sum shared boundary per (piece, neighbour label)
    uniq, inv = np.unique(np.stack([key_c, key_l], axis=1), axis=0, return_inverse=True)
    total = np.bincount(inv.reshape(-1), weights=w[sel], minlength=len(uniq))
    # per piece: label with the largest total, ties to the smallest label
    best = np.lexsort((uniq[:, 1], -total, uniq[:, 0]))
    head = np.r_[True, uniq[best[1:], 0] != uniq[best[:-1], 0]]
    target = np.full(count, -1, dtype=np.int64)
    target[uniq[best[head], 0]] = uniq[best[head], 1]
    return piece, count, np.where(target >= 0, target, comp_label), cut
