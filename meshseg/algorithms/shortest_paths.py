"""All-pairs shortest paths over a weighted graph; Katz & Tal face distances of a mesh.

Liu & Zhang measure the distance between two faces as the shortest path over
the dual graph, each dual edge weighted by Katz & Tal's mix of geodesic and
angular distance (:meth:`meshseg.mesh.geometry.DualGraph.katz_tal_weights`). The
result is a dense ``(n, n)`` float32 matrix, symmetric with a zero diagonal.

Running Dijkstra from every face costs about ``n`` times a full graph search.
Above a few hundred faces this module instead
cuts the graph into patches and computes the same distances exactly:

1. *Partition.* Faces are grouped into compact cells (multi-source BFS from
   seeds ``PATCH_RADIUS`` hops apart). One end of every dual edge between two
   cells goes into the separator ``S``; the connected pieces of the other faces
   are the patches ``R``, so every neighbour of a patch, ``B(R)``, is in ``S``.
   With the default radius, ``S`` is ~15% of the faces and ``|B(R)|`` ~18.
2. *Local distances.* Dijkstra from each boundary face over ``G[R + B(R)]``
   gives ``d_loc[b, .]``.
3. *Separator distances.* Exact distances between separator faces come from
   Dijkstra over a small graph on ``S`` alone: the dual edges inside ``S``
   plus, per patch, an edge between two boundary faces weighted by their local
   distance (left out where a third boundary face is on the way). A shortest
   path splits at its separator faces into pieces that are either one dual
   edge or run through one patch, so nothing is lost.
4. *Separator to patch.* A path from ``s`` in ``S`` to ``t`` in ``R`` enters
   ``R`` for the last time through some ``b`` in ``B(R)``, so
   ``D[s, t] = min_b D[s, b] + d_loc[b, t]``: a min-plus product in numpy.
5. *Patch to patch.* Likewise ``D[t, u] = min_b d_loc[t, b] + D[b, u]`` for
   ``t`` in ``R``; when ``u`` is in ``R`` too, Dijkstra inside ``G[R]`` adds the
   paths that never leave the patch. Only the upper triangle (in patch order)
   is computed; the lower one is its mirror.

Steps 4 and 5 are exact (a minimum over walks that includes a shortest path);
the answer differs from plain Dijkstra only by float32 rounding (~1e-7
relative). Work is done in a permuted order (separator first, then patch after
patch) so every block is a contiguous slice, and rows and columns are put back
in face order at the end.

With ``n_jobs > 1`` the steps after the partition are split over forked worker
processes that write into one shared buffer (scipy's Dijkstra holds the GIL,
so threads do not help). Small graphs, processes that are themselves
multiprocessing workers, and platforms without ``fork`` run in-process
(:func:`meshseg.parallel.run_phases` forks the workers and keeps them in lock step).
"""

from __future__ import annotations

import logging
import mmap
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import trimesh
from scipy.sparse import csgraph

from meshseg import parallel
from meshseg.algorithms.katz_tal import DELTA, ETA
from meshseg.algorithms.thickness import shape_diameter, smoothed_log_thickness
from meshseg.errors import InternalError, StageError
from meshseg.mesh.geometry import MeshAdjacency, dual_graph

logger = logging.getLogger(__name__)

#: Below this many faces the graph is not partitioned: plain Dijkstra from every face.
SEPARATOR_MIN_FACES = 300
#: Below this many faces one process does all the work (fork and sync cost more than they save).
PARALLEL_MIN_FACES = 1500
#: By default workers are forked only while this process holds at most this many
#: times the distance matrix (4 n^2 bytes): 512 MB at 4000 faces. A 4000-face input
#: stays below it and forks; the working mesh of a 3.2M-face input does not (see
#: :func:`meshseg.parallel.default_n_jobs`; the measurements are in docs/performance.md).
FORK_RESIDENT_FACTOR = 8
#: Hop radius that keeps partition seeds apart: patches of about r^2 / 2 faces (tuned at 4000-8000).
PATCH_RADIUS = 10
#: Columns per block in the min-plus kernels (keeps the working set in L2 cache).
_COLUMN_BLOCK = 2048
#: Sources per scipy Dijkstra call: bounds the float64 temporary to _SOURCE_BLOCK * n.
_SOURCE_BLOCK = 128
#: Elements per temporary when pruning a patch's boundary clique (b x b x chunk).
_SHORTCUT_BLOCK = 1 << 21
#: Tile edge for mirroring the upper triangle into the lower one.
_TILE = 256
#: Stand-in for zero edge weights: scipy's csgraph drops explicit zeros in several code
#: paths (dense input, sparse arithmetic, older releases). It vanishes when cast to float32.
_ZERO_WEIGHT = float(np.finfo(np.float64).tiny)


def face_distance_matrix(
    mesh: trimesh.Trimesh,
    delta: float = DELTA,
    eta: float = ETA,
    n_jobs: int | None = None,
    out: np.ndarray | None = None,
    thickness: float = 0.0,
    rng: np.random.Generator | None = None,
    adjacency: MeshAdjacency | None = None,
) -> np.ndarray:
    """Katz & Tal distance between every two faces of a connected mesh.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Triangle mesh whose faces form one connected component over shared edges.
    delta : float
        Weight of the geodesic term, in [0, 1]; ``1 - delta`` weighs the angular term.
    eta : float
        Factor on the angular distance of convex edges, in (0, 1]; small values
        make concave creases count for more.
    n_jobs : int or None
        Worker processes; see :func:`all_pairs_shortest_paths`.
    out : (n, n) float32, optional
        C-contiguous array to write the result into.
    thickness : float
        Weight of the change of thickness between adjacent faces: with
        ``thickness > 0`` every dual edge also costs ``thickness * t / mean(t)``,
        where ``t`` is the difference of the faces' smoothed log shape
        diameters (:mod:`meshseg.algorithms.thickness`), so limbs that join a body
        without a crease still lie far from it.
    rng : numpy.random.Generator, optional
        Draws the thickness rays.
    adjacency : MeshAdjacency, optional
        The mesh's face adjacency, when known (see
        :func:`~meshseg.mesh.geometry.dual_graph`).

    Returns
    -------
    (n, n) float32
        Symmetric, zero diagonal, ``n = len(mesh.faces)``.

    Raises
    ------
    StageError
        If ``delta`` or ``eta`` is out of range or the mesh is disconnected.
    """
    if not 0.0 <= delta <= 1.0:
        raise StageError(f"delta={delta!r} must be between 0 and 1")
    if not 0.0 < eta <= 1.0:
        raise StageError(f"eta={eta!r} must be in (0, 1]")
    if thickness < 0:
        raise StageError(f"thickness={thickness!r} must not be negative")
    dual = dual_graph(mesh, adjacency)
    weights = dual.katz_tal_weights(delta, eta)
    if thickness > 0 and len(dual.pairs):
        log_t = smoothed_log_thickness(dual.pairs, shape_diameter(mesh, rng=rng))
        change = np.abs(log_t[dual.pairs[:, 0]] - log_t[dual.pairs[:, 1]])
        if change.mean() > 0:
            weights = weights + thickness * change / change.mean()
    return all_pairs_shortest_paths(dual.adjacency(weights), n_jobs=n_jobs, out=out)


def all_pairs_shortest_paths(
    graph: sp.spmatrix | sp.sparray | np.ndarray,
    n_jobs: int | None = None,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """Shortest-path distance between every two nodes of a connected weighted graph.

    Parameters
    ----------
    graph : (n, n) sparse or dense, nonnegative finite weights
        Treated as undirected: ``graph[i, j]`` and ``graph[j, i]`` are the same edge
        (the smaller weight wins when both are given). Stored zeros in a sparse
        matrix are zero-weight edges; zeros in a dense array are missing edges.
        The diagonal is ignored.
    n_jobs : int or None
        Most worker processes to use (see :func:`resolve_n_jobs`). ``None`` picks
        :func:`default_n_jobs`; ``-1`` means every available CPU; ``1`` runs in this
        process only. The result does not depend on it, bit for bit.
    out : (n, n) float32, optional
        C-contiguous array to write the result into.

    Returns
    -------
    (n, n) float32
        Exactly symmetric, zero diagonal. Equal to scipy's float64 Dijkstra up to
        float32 rounding.

    Raises
    ------
    StageError
        If the graph is not square, has negative or non-finite weights, or has
        more than one connected component.

    Notes
    -----
    Memory: the result (``4 n^2`` bytes) plus small temporaries in-process; with
    worker processes the work happens in a shared buffer of the same size that is
    released on return, so the peak is ``8 n^2`` bytes.
    """
    g = undirected_graph(graph)
    n = g.shape[0]
    result = _output_array(out, n)
    if n == 0:
        return result
    check_connected(g)
    jobs = resolve_n_jobs(n_jobs, n)
    if n < SEPARATOR_MIN_FACES:
        _dijkstra_all(g, result)
        return result
    plan = plan_separator(g, PATCH_RADIUS)
    if plan.n_sep == 0:  # one cell covers the graph: nothing to cut
        _dijkstra_all(g, result)
        return result
    logger.debug(
        "apsp: n=%d separator=%d patches=%d mean boundary=%.1f jobs=%d",
        n,
        plan.n_sep,
        plan.n_patches,
        plan.mean_boundary,
        jobs,
    )
    if jobs == 1:
        _separator_in_process(plan, result)
    else:
        _separator_parallel(plan, result, jobs)
    return result


def default_n_jobs(n: int) -> int:
    """Worker processes :func:`all_pairs_shortest_paths` uses for ``n`` nodes by default.

    See :func:`meshseg.parallel.default_n_jobs`, with ``PARALLEL_MIN_FACES`` and
    :data:`FORK_RESIDENT_FACTOR`.
    """
    return parallel.default_n_jobs(n, PARALLEL_MIN_FACES, _max_resident(n))


def _max_resident(n: int) -> int:
    """Resident bytes above which the default runs ``n`` nodes in one process."""
    return FORK_RESIDENT_FACTOR * 4 * n * n


def resolve_n_jobs(n_jobs: int | None, n: int) -> int:
    """The number of processes to use for a request of ``n_jobs`` on ``n`` nodes.

    See :func:`meshseg.parallel.resolve_n_jobs`: graphs below
    ``PARALLEL_MIN_FACES`` nodes always run in one process.

    Raises
    ------
    StageError
        If ``n_jobs`` is not None, -1 or a positive integer.
    """
    return parallel.resolve_n_jobs(n_jobs, n, PARALLEL_MIN_FACES, "distance", _max_resident(n))


def undirected_graph(graph: sp.spmatrix | sp.sparray | np.ndarray) -> sp.csr_matrix:
    """Symmetric CSR copy of ``graph``: min weight per node pair, no diagonal.

    Zero weights become a tiny positive stand-in so no sparse operation can drop
    them; it disappears when distances are cast to float32.

    Parameters
    ----------
    graph : (n, n) sparse or dense
        See :func:`all_pairs_shortest_paths`.

    Returns
    -------
    (n, n) csr_matrix of float64
        Sorted indices, each undirected edge stored in both directions.

    Raises
    ------
    StageError
        If the graph is not square.
    InternalError
        If a weight is negative or not finite: the weights come from
        meshseg's own geometry, so that is a bug in meshseg.
    """
    if sp.issparse(graph):
        coo = sp.coo_matrix(graph)
    else:
        dense = np.asarray(graph, dtype=np.float64)
        if dense.ndim != 2:
            raise StageError(f"graph must be a square matrix, got shape {dense.shape}")
        coo = sp.coo_matrix(dense)  # zeros of a dense array are not edges
    if coo.shape[0] != coo.shape[1]:
        raise StageError(f"graph must be a square matrix, got shape {coo.shape}")
    n = coo.shape[0]
    weights = np.asarray(coo.data, dtype=np.float64)
    bad = ~np.isfinite(weights) | (weights < 0)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise InternalError(
            f"the dual graph's edge between faces {int(coo.row[k])} and {int(coo.col[k])} "
            f"has weight {float(weights[k])!r} (edge weights must be finite and nonnegative)"
        )
    rows = np.concatenate([coo.row, coo.col]).astype(np.int64)
    cols = np.concatenate([coo.col, coo.row]).astype(np.int64)
    weights = np.maximum(np.concatenate([weights, weights]), _ZERO_WEIGHT)
    return _min_csr(rows, cols, weights, n)


def check_connected(g: sp.csr_matrix) -> None:
    """Raise :class:`StageError` unless the undirected graph ``g`` is connected."""
    count, _ = csgraph.connected_components(g, directed=False)
    if count > 1:
        raise StageError(
            f"the dual graph has {count} components; segment components separately "
            "(faces in different components have no finite distance)"
        )


@dataclass(frozen=True)
class SeparatorPlan:
    """How :func:`plan_separator` cut a graph, in the permuted node order.

    Permuted position ``a`` is original node ``perm[a]``: separator nodes take
    positions ``0 .. n_sep - 1``, then each patch a contiguous range.

    Attributes
    ----------
    perm : (n,) int64
        Original node index of every permuted position.
    n_sep : int
        Number of separator nodes.
    patch_start : (k + 1,) int64
        Patch ``p`` holds positions ``patch_start[p] .. patch_start[p + 1] - 1``.
    boundary : list of (b_p,) int64
        Permuted positions (all ``< n_sep``) of the separator nodes next to patch ``p``.
    local_nodes : list of (b_p + r_p,) int64
        Original indices of the boundary nodes, then the patch nodes, of patch ``p``.
    from_border : list of (b_p, b_p + r_p) float64
        Shortest paths within ``G[local_nodes[p]]`` from each boundary node.
    graph : (n, n) csr_matrix
        The symmetric input graph, original numbering.
    sep_graph : (n_sep, n_sep) csr_matrix
        Graph on the separator whose shortest paths are the true ones.
    """

    perm: np.ndarray
    n_sep: int
    patch_start: np.ndarray
    boundary: list[np.ndarray]
    local_nodes: list[np.ndarray]
    from_border: list[np.ndarray]
    graph: sp.csr_matrix
    sep_graph: sp.csr_matrix

    @property
    def n(self) -> int:
        """Number of nodes."""
        return len(self.perm)

    @property
    def n_patches(self) -> int:
        """Number of patches."""
        return len(self.boundary)

    @property
    def mean_boundary(self) -> float:
        """Mean boundary size per patch node (the min-plus cost factor)."""
        sizes = np.diff(self.patch_start)
        total = sum(len(b) * int(r) for b, r in zip(self.boundary, sizes, strict=True))
        return total / max(1, int(sizes.sum()))


def plan_separator(g: sp.csr_matrix, radius: int = PATCH_RADIUS) -> SeparatorPlan:
    """Cut a connected graph into a separator and patches, with the local distances.

    Parameters
    ----------
    g : (n, n) csr_matrix
        Symmetric, from :func:`undirected_graph`.
    radius : int
        Partition seeds are more than ``radius`` hops apart.

    Returns
    -------
    SeparatorPlan
    """
    n = g.shape[0]
    in_sep = _separator_mask(g, radius)
    sep = np.flatnonzero(in_sep)
    rest = np.flatnonzero(~in_sep)
    n_patches, label_rest = csgraph.connected_components(_induced(g, rest), directed=False)
    label = np.full(n, -1, dtype=np.int64)
    label[rest] = label_rest
    # boundary of a patch: separator nodes at the far end of its outgoing edges
    coo = g.tocoo()
    leaving = (label[coo.row] >= 0) & in_sep[coo.col]
    pair = np.unique(label[coo.row[leaving]] * n + coo.col[leaving])
    pair_patch, pair_node = pair // n, pair % n
    b_count = np.bincount(pair_patch, minlength=n_patches)
    b_start = np.concatenate([[0], np.cumsum(b_count)])
    # patches with small boundaries first: the patch-to-patch step costs each patch
    # (boundary size) x (columns of the patches from it on)
    order = np.lexsort((np.arange(n_patches), b_count))
    rank = np.empty(n_patches, dtype=np.int64)
    rank[order] = np.arange(n_patches)
    members = rest[np.argsort(rank[label_rest], kind="stable")]
    sizes = np.bincount(label_rest, minlength=n_patches)[order]
    patch_start = len(sep) + np.concatenate([[0], np.cumsum(sizes)])
    perm = np.concatenate([sep, members]).astype(np.int64)
    position = np.empty(n, dtype=np.int64)
    position[perm] = np.arange(n)

    boundary: list[np.ndarray] = []
    local_nodes: list[np.ndarray] = []
    from_border: list[np.ndarray] = []
    h_rows = []
    h_cols = []
    h_weights = []
    for rank_p, p in enumerate(order):
        nodes = perm[patch_start[rank_p] : patch_start[rank_p + 1]]
        border = pair_node[b_start[p] : b_start[p + 1]]
        both = np.concatenate([border, nodes])
        b = len(border)
        dist = csgraph.dijkstra(_induced(g, both), directed=True, indices=np.arange(b))
        boundary.append(position[border])
        local_nodes.append(both)
        from_border.append(dist)
        keep = _essential_shortcuts(dist[:, :b])
        ii, jj = np.nonzero(keep)
        h_rows.append(position[border][ii])
        h_cols.append(position[border][jj])
        h_weights.append(dist[ii, jj])
    inner = _induced(g, sep).tocoo()
    h_rows.append(inner.row.astype(np.int64))
    h_cols.append(inner.col.astype(np.int64))
    h_weights.append(inner.data)
    sep_graph = _min_csr(
        np.concatenate(h_rows),
        np.concatenate(h_cols),
        np.maximum(np.concatenate(h_weights), _ZERO_WEIGHT),
        len(sep),
    )
    return SeparatorPlan(
        perm=perm,
        n_sep=len(sep),
        patch_start=patch_start.astype(np.int64),
        boundary=boundary,
        local_nodes=local_nodes,
        from_border=from_border,
        graph=g,
        sep_graph=sep_graph,
    )


# --------------------------------------------------------------------------- internals


def _output_array(out: np.ndarray | None, n: int) -> np.ndarray:
    if out is None:
        return np.empty((n, n), dtype=np.float32)
    if (
        not isinstance(out, np.ndarray)
        or out.shape != (n, n)
        or out.dtype != np.float32
        or not out.flags.c_contiguous
        or not out.flags.writeable
    ):
        got = f"{out.dtype} {out.shape}" if isinstance(out, np.ndarray) else type(out).__name__
        raise StageError(
            f"out must be a writable C-contiguous float32 array of shape ({n}, {n}), got {got}"
        )
    return out


def _min_csr(rows: np.ndarray, cols: np.ndarray, weights: np.ndarray, n: int) -> sp.csr_matrix:
    """CSR matrix keeping the smallest weight of duplicate entries, diagonal dropped."""
    keep = rows != cols
    rows, cols, weights = rows[keep], cols[keep], weights[keep]
    order = np.lexsort((weights, cols, rows))
    rows, cols, weights = rows[order], cols[order], weights[order]
    first = np.ones(len(rows), dtype=bool)
    first[1:] = (rows[1:] != rows[:-1]) | (cols[1:] != cols[:-1])
    rows, cols, weights = rows[first], cols[first], weights[first]
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
    mat = sp.csr_matrix((weights, cols, indptr), shape=(n, n))
    mat.has_sorted_indices = True
    return mat


def _induced(g: sp.csr_matrix, nodes: np.ndarray) -> sp.csr_matrix:
    """Subgraph of ``g`` on ``nodes`` (k,), numbered in that order: (k, k) csr_matrix."""
    n = g.shape[0]
    local = np.full(n, -1, dtype=np.int64)
    local[nodes] = np.arange(len(nodes))
    starts = g.indptr[nodes].astype(np.int64)
    counts = g.indptr[nodes + 1].astype(np.int64) - starts
    total = int(counts.sum())
    offsets = np.repeat(starts - np.concatenate([[0], np.cumsum(counts)[:-1]]), counts)
    at = offsets + np.arange(total)
    cols = local[g.indices[at]]
    keep = cols >= 0
    rows = np.repeat(np.arange(len(nodes)), counts)[keep]
    indptr = np.zeros(len(nodes) + 1, dtype=np.int64)
    np.cumsum(np.bincount(rows, minlength=len(nodes)), out=indptr[1:])
    return sp.csr_matrix((g.data[at][keep], cols[keep], indptr), shape=(len(nodes), len(nodes)))


def _separator_mask(g: sp.csr_matrix, radius: int) -> np.ndarray:
    """Separator nodes: a vertex cover of the edges between BFS cells.

    Seeds are taken greedily in BFS order, each more than ``radius`` hops from the
    earlier ones; every node joins its nearest seed's cell (in hops). Of the two
    ends of an edge between cells the one with more such edges goes into the
    separator (ties: the higher cell number), which keeps the separator thin.
    """
    n = g.shape[0]
    covered = np.zeros(n, dtype=bool)
    seeds = []
    order = csgraph.breadth_first_order(g, 0, directed=True, return_predecessors=False)
    for node in order:
        if covered[node]:
            continue
        seeds.append(node)
        ball = csgraph.dijkstra(g, directed=True, indices=node, unweighted=True, limit=radius)
        covered |= np.isfinite(ball)
    _, _, cell = csgraph.dijkstra(
        g, directed=True, indices=seeds, unweighted=True, min_only=True, return_predecessors=True
    )
    coo = g.tocoo()
    cut = (cell[coo.row] != cell[coo.col]) & (coo.row < coo.col)
    u, v = coo.row[cut].astype(np.int64), coo.col[cut].astype(np.int64)
    cut_degree = np.bincount(u, minlength=n) + np.bincount(v, minlength=n)
    key = cut_degree * (n + 1) + cell.astype(np.int64)
    mask = np.zeros(n, dtype=bool)
    mask[np.where(key[u] >= key[v], u, v)] = True
    return mask


def _essential_shortcuts(d: np.ndarray) -> np.ndarray:
    """Which entries of a (b, b) distance table the separator graph needs as edges.

    The edge ``x-y`` is left out when some ``z`` gives ``d[x, z] + d[z, y] <= d[x, y]``
    with both parts strictly shorter than ``d[x, y]``: by induction on length, every
    left-out edge is then replaced by a path of kept edges that is no longer (up to
    rounding). The strictness matters with zero-weight edges, where ``x-y`` and
    ``x-z`` could otherwise each be dropped for the other.
    """
    b = len(d)
    redundant = np.zeros((b, b), dtype=bool)
    direct = d[:, None, :]
    step = max(1, _SHORTCUT_BLOCK // max(1, b * b))  # bounds the (b, step, b) temporaries
    for z0 in range(0, b, step):
        to_z = d[:, z0 : z0 + step, None]  # d[x, z]
        from_z = d[None, z0 : z0 + step, :]  # d[z, y]
        found = (to_z + from_z <= direct) & (to_z < direct) & (from_z < direct)
        redundant |= found.any(axis=1)
    keep = ~redundant
    np.fill_diagonal(keep, False)
    return keep


def _dijkstra_rows(g: sp.csr_matrix, sources: np.ndarray, dest: np.ndarray) -> None:
    """Write Dijkstra distances from ``sources`` into the float32 rows ``dest``."""
    for start in range(0, len(sources), _SOURCE_BLOCK):
        chunk = sources[start : start + _SOURCE_BLOCK]
        dest[start : start + len(chunk)] = csgraph.dijkstra(g, directed=True, indices=chunk)


def _dijkstra_all(g: sp.csr_matrix, result: np.ndarray) -> None:
    """Plain all-sources Dijkstra into ``result`` (small graphs)."""
    n = g.shape[0]
    _dijkstra_rows(g, np.arange(n), result)
    _mirror_tiles(result, range(_n_tiles(n)))
    np.fill_diagonal(result, 0.0)


def _n_tiles(n: int) -> int:
    return (n + _TILE - 1) // _TILE


def _mirror_tiles(m: np.ndarray, tile_rows: Sequence[int] | range) -> None:
    """Copy the strict upper triangle into the lower one, for the given tile rows."""
    n = m.shape[0]
    for ti in tile_rows:
        r0, r1 = ti * _TILE, min(n, (ti + 1) * _TILE)
        for tj in range(ti):
            c0, c1 = tj * _TILE, (tj + 1) * _TILE
            m[r0:r1, c0:c1] = m[c0:c1, r0:r1].T
        block = m[r0:r1, r0:r1]
        lower = np.tril_indices(r1 - r0, -1)
        block[lower] = block.T[lower]


def _separator_rows(plan: SeparatorPlan, m: np.ndarray, sources: np.ndarray) -> None:
    """Step 3: separator-to-separator distances for the given separator positions."""
    for start in range(0, len(sources), _SOURCE_BLOCK):
        chunk = sources[start : start + _SOURCE_BLOCK]
        m[chunk, : plan.n_sep] = csgraph.dijkstra(plan.sep_graph, directed=True, indices=chunk)


def _separator_to_patch(plan: SeparatorPlan, m: np.ndarray, p: int) -> None:
    """Step 4: ``m[:n_sep, patch p]`` from the separator block and the local distances."""
    s = plan.n_sep
    lo, hi = plan.patch_start[p], plan.patch_start[p + 1]
    border = plan.boundary[p]
    b = len(border)
    to_border = plan.from_border[p][:, b:].T.astype(np.float32)  # (r, b)
    # computed transposed, (r, n_sep), so the inner loops run along separator rows;
    # m[border[q], :s] is row border[q] of the (symmetric) separator block
    block = np.empty((hi - lo, s), dtype=np.float32)
    tmp = np.empty_like(block)
    np.add(to_border[:, :1], m[border[0], :s][None, :], out=block)
    for q in range(1, b):
        np.add(to_border[:, q : q + 1], m[border[q], :s][None, :], out=tmp)
        np.minimum(block, tmp, out=block)
    m[:s, lo:hi] = block.T


def _patch_rows(plan: SeparatorPlan, m: np.ndarray, p: int) -> None:
    """Step 5: rows of patch ``p`` over the columns of patches ``p, p + 1, ...``."""
    n = plan.n
    lo, hi = plan.patch_start[p], plan.patch_start[p + 1]
    border = plan.boundary[p]
    b = len(border)
    to_border = plan.from_border[p][:, b:].T.astype(np.float32)  # (r, b)
    r = hi - lo
    tmp = np.empty((r, min(_COLUMN_BLOCK, n - lo)), dtype=np.float32)
    for c0 in range(lo, n, _COLUMN_BLOCK):
        c1 = min(n, c0 + _COLUMN_BLOCK)
        block = m[lo:hi, c0:c1]
        t = tmp[:, : c1 - c0]
        np.add(to_border[:, :1], m[border[0], c0:c1][None, :], out=block)
        for q in range(1, b):
            np.add(to_border[:, q : q + 1], m[border[q], c0:c1][None, :], out=t)
            np.minimum(block, t, out=block)
    # paths that never leave the patch (those through its boundary are in already)
    patch = _induced(plan.graph, plan.local_nodes[p][b:])
    for s0 in range(0, r, _SOURCE_BLOCK):
        s1 = min(r, s0 + _SOURCE_BLOCK)
        inside = m[lo + s0 : lo + s1, lo:hi]
        within = csgraph.dijkstra(patch, directed=True, indices=np.arange(s0, s1))
        np.minimum(inside, within, out=inside, casting="same_kind")


def _patch_costs(plan: SeparatorPlan) -> tuple[np.ndarray, np.ndarray]:
    """Relative cost per patch of step 4 and of step 5 (for splitting the work)."""
    sizes = np.diff(plan.patch_start).astype(np.float64)
    b = np.array([len(x) for x in plan.boundary], dtype=np.float64)
    return b * sizes, b * sizes * (plan.n - plan.patch_start[:-1])


def _split_balanced(cost: np.ndarray, parts: int) -> list[np.ndarray]:
    """Indices of ``cost`` in ``parts`` groups of similar total (greedy, deterministic)."""
    groups: list[list[int]] = [[] for _ in range(parts)]
    load = np.zeros(parts)
    for i in np.argsort(-cost, kind="stable"):
        k = int(np.argmin(load))
        groups[k].append(int(i))
        load[k] += cost[i]
    return [np.array(sorted(gr), dtype=np.int64) for gr in groups]


def _permute_columns(m: np.ndarray, rows: range, inverse: np.ndarray) -> None:
    """Put the columns of ``m[rows]`` back in original order: ``row[:] = row[inverse]``."""
    step = 64
    for r0 in range(rows.start, rows.stop, step):
        r1 = min(rows.stop, r0 + step)
        m[r0:r1] = np.take(m[r0:r1], inverse, axis=1)


def _permute_rows_in_place(m: np.ndarray, perm: np.ndarray) -> None:
    """Move row ``a`` of ``m`` to row ``perm[a]``, following cycles with one spare row."""
    done = np.zeros(len(perm), dtype=bool)
    spare = np.empty(m.shape[1], dtype=m.dtype)
    for start in range(len(perm)):
        if done[start] or perm[start] == start:
            continue
        spare[:] = m[start]
        a = start
        while True:  # row a goes to perm[a]; carry the displaced row on
            target = perm[a]
            done[a] = True
            if target == start:
                m[start] = spare
                break
            hold = m[target].copy()
            m[target] = spare
            spare[:] = hold
            a = target


def _phases(
    plan: SeparatorPlan, m: np.ndarray, jobs: int, result: np.ndarray | None = None
) -> tuple[list[Callable[[int], None]], list[range]]:
    """Steps 3-5, mirroring and column order, each split over ``jobs`` workers.

    Phase ``k`` of worker ``w`` may read only what phases ``< k`` wrote. In the
    last phase each worker puts the columns of its share of rows (the returned
    ranges, permuted positions) back in face order, in place; with ``result``
    given, worker 0 (this process) writes its rows straight into their final
    place there instead, and the caller copies the other workers' rows after.
    """
    n = plan.n
    sep_parts = np.array_split(np.arange(plan.n_sep), jobs)
    cost_to_patch, cost_patch = _patch_costs(plan)
    to_patch_parts = _split_balanced(cost_to_patch, jobs)
    patch_parts = _split_balanced(cost_patch, jobs)
    tile_parts = [range(w, _n_tiles(n), jobs) for w in range(jobs)]  # row ti costs ~ti
    row_parts = [
        range(int(c[0]), int(c[-1]) + 1) if len(c) else range(0)
        for c in np.array_split(np.arange(n), jobs)
    ]
    inverse = np.empty(n, dtype=np.int64)
    inverse[plan.perm] = np.arange(n)

    def separator(w: int) -> None:
        _separator_rows(plan, m, sep_parts[w])

    def to_patch(w: int) -> None:
        for p in to_patch_parts[w]:
            _separator_to_patch(plan, m, int(p))

    def patch(w: int) -> None:
        for p in patch_parts[w]:
            _patch_rows(plan, m, int(p))

    def mirror(w: int) -> None:
        _mirror_tiles(m, tile_parts[w])

    def columns(w: int) -> None:
        if w == 0 and result is not None:
            rows = row_parts[0]
            for r0 in range(rows.start, rows.stop, 64):
                r1 = min(rows.stop, r0 + 64)
                result[plan.perm[r0:r1]] = np.take(m[r0:r1], inverse, axis=1)
        else:
            _permute_columns(m, row_parts[w], inverse)

    return [separator, to_patch, patch, mirror, columns], row_parts


def _separator_in_process(plan: SeparatorPlan, result: np.ndarray) -> None:
    phases, _ = _phases(plan, result, 1)
    for phase in phases:
        phase(0)
    _permute_rows_in_place(result, plan.perm)
    np.fill_diagonal(result, 0.0)


def _separator_parallel(plan: SeparatorPlan, result: np.ndarray, jobs: int) -> None:
    n = plan.n
    try:
        # MAP_SHARED | MAP_ANONYMOUS: forked children write into the same pages. The
        # mapping is released with the last reference to ``shared``.
        buffer = mmap.mmap(-1, 4 * n * n)
        shared = np.frombuffer(buffer, dtype=np.float32, count=n * n).reshape(n, n)
        phases, row_parts = _phases(plan, shared, jobs, result)
        parallel.run_phases(phases, jobs, name="meshseg-apsp")
    except (OSError, parallel.WorkersUnavailable) as exc:
        logger.warning("distance: cannot run %d worker processes (%s); using one", jobs, exc)
        _separator_in_process(plan, result)
        return
    for rows in row_parts[1:]:
        result[plan.perm[rows.start : rows.stop]] = shared[rows.start : rows.stop]
    np.fill_diagonal(result, 0.0)
