"""Repairs of a decimated mesh: merged vertices, removed fins and duplicates, debris.

Decimation can leave small defects that break the dual graph into pieces:
fast-simplification in particular leaves "fins", two opposite copies of one
triangle hanging off an edge, each fin its own dual-graph component.
:func:`clean_faces` merges near-coincident vertices, removes repeated-vertex
faces, cancels opposite duplicate faces and drops unreferenced vertices;
:func:`drop_debris` drops loose pieces far smaller than their component;
:func:`component_problems` compares a result's components with the input's.
:mod:`meshseg.algorithms.decimation` runs them on every result.
"""

from __future__ import annotations

import logging

import numpy as np
import scipy.sparse as sp
import trimesh
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

from meshseg.mesh.geometry import face_adjacency, face_components, pair_components

logger = logging.getLogger(__name__)

#: loose debris of a decimation (:func:`drop_debris`)
DEBRIS_SHARE = 0.01
#: an input component may vanish only if its share of the face budget is below this
TINY_COMPONENT_BUDGET = 10.0


def merge_close_vertices(
    vertices: np.ndarray, faces: np.ndarray, tolerance: float
) -> tuple[np.ndarray, np.ndarray]:
    """Merge vertices closer than ``tolerance`` (transitively) into their first member.

    Parameters
    ----------
    vertices : (v, 3) float
    faces : (f, 3) int
    tolerance : float
        Distance below which two vertices are one; 0 merges identical positions only.

    Returns
    -------
    vertices : (v', 3) float64
        Unused merged-away vertices are still present; :func:`clean_faces` drops them.
    faces : (f, 3) int64
        Faces with merged indices (some may now repeat a vertex).
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if tolerance > 0:
        pairs = cKDTree(vertices).query_pairs(tolerance, output_type="ndarray")
    else:
        _, inverse = np.unique(vertices, axis=0, return_inverse=True)
        order = np.argsort(inverse.reshape(-1), kind="stable")
        grouped = inverse.reshape(-1)[order]
        same = grouped[1:] == grouped[:-1]
        pairs = np.column_stack([order[:-1][same], order[1:][same]])
    if len(pairs) == 0:
        return vertices, faces
    n = len(vertices)
    graph = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, group = csgraph.connected_components(graph, directed=False)
    # representative of each group: its smallest vertex index
    first = np.full(group.max() + 1, n, dtype=np.int64)
    np.minimum.at(first, group, np.arange(n))
    return vertices, first[group][faces]


def clean_faces(
    vertices: np.ndarray,
    faces: np.ndarray,
    merge_tolerance: float | None = None,
    return_index: bool = False,
) -> tuple[np.ndarray, np.ndarray] | tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Remove the defects decimation leaves behind.

    In order: vertices closer than ``merge_tolerance`` are merged (this turns
    the micro-triangles decimators sometimes leave, edges ~1e-7 of the mean,
    into repeated-vertex faces); faces with a repeated vertex are dropped;
    duplicate faces (same vertex set) are resolved by orientation, an
    opposite pair cancelling (a zero-volume fin) and same-orientation copies
    kept once; unreferenced vertices are dropped. Faces of zero area with
    three distinct vertices (collinear "caps") are counted and logged but
    kept, since removing them would open a crack in the surface.

    Parameters
    ----------
    vertices : (v, 3) float
    faces : (f, 3) int
    merge_tolerance : float, optional
        Default ``1e-4`` times the mean edge length.
    return_index : bool
        Also return which input vertex each output vertex is.

    Returns
    -------
    vertices : (v', 3) float64
    faces : (f', 3) int64
        Faces keep their input order (minus the removed ones).
    index : (v',) int64
        Only with ``return_index``: input vertex of each output vertex.
    """
    vertices = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if len(faces) == 0:
        empty = (vertices[:0], faces)
        return (*empty, np.zeros(0, dtype=np.int64)) if return_index else empty
    if merge_tolerance is None:
        corners = vertices[faces]
        edge = np.linalg.norm(corners - corners[:, [1, 2, 0]], axis=2)
        merge_tolerance = 1e-4 * float(edge.mean())
    vertices, faces = merge_close_vertices(vertices, faces, merge_tolerance)
    repeated = (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2])
    repeated |= faces[:, 0] == faces[:, 2]
    faces = faces[~repeated]
    faces = faces[_resolve_duplicates(faces)]
    corners = vertices[faces]
    doubled_area = np.linalg.norm(
        np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1
    )
    caps = int((doubled_area <= 1e-12 * float(doubled_area.mean() if len(faces) else 0)).sum())
    if caps:
        logger.warning("clean_faces: %d zero-area faces with distinct vertices kept", caps)
    used = np.zeros(len(vertices), dtype=bool)
    used[faces.reshape(-1)] = True
    remap = np.cumsum(used) - 1
    if repeated.any():
        logger.debug("clean_faces: dropped %d repeated-vertex faces", int(repeated.sum()))
    if return_index:
        return vertices[used], remap[faces], np.nonzero(used)[0]
    return vertices[used], remap[faces]


def _resolve_duplicates(faces: np.ndarray) -> np.ndarray:
    """Boolean mask (f,) of faces to keep after resolving copies of one vertex set.

    In a group of faces over the same three vertices, each pair of opposite
    orientation cancels; if faces of one orientation remain, the first of
    them is kept.
    """
    keep = np.ones(len(faces), dtype=bool)
    if len(faces) < 2:
        return keep
    order = np.argsort(faces, axis=1)
    key = np.take_along_axis(faces, order, axis=1)
    _, group, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    group = group.reshape(-1)
    dup = counts[group] > 1
    if not dup.any():
        return keep
    # orientation = parity of the permutation that sorts the face
    perm = order[dup]
    even = (
        ((perm[:, 0] == 0) & (perm[:, 1] == 1))
        | ((perm[:, 0] == 1) & (perm[:, 1] == 2))
        | ((perm[:, 0] == 2) & (perm[:, 1] == 0))
    )
    idx = np.nonzero(dup)[0]
    net = np.zeros(len(counts), dtype=np.int64)
    np.add.at(net, group[idx], np.where(even, 1, -1))
    keep[idx] = False
    # keep the first face of each group whose orientation matches the net sign
    for sign, mask in ((1, even), (-1, ~even)):
        cand = idx[mask]
        cand = cand[net[group[cand]] * sign > 0]
        _, first = np.unique(group[cand], return_index=True)
        keep[cand[first]] = True
    removed = int(dup.sum() - keep[idx].sum())
    logger.debug("clean_faces: removed %d duplicate faces", removed)
    return keep


def drop_debris(
    vertices: np.ndarray, faces: np.ndarray, index: np.ndarray, tags: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Remove the loose bits a decimation broke off a component.

    A piece (faces connected across edges) is debris when another piece
    from the same input component has over ``1 / DEBRIS_SHARE`` times its
    faces: a face left hanging by one vertex after grid clustering, say.
    A component that split into comparable pieces keeps them all, for
    :func:`component_problems` to report.

    Parameters
    ----------
    vertices : (v, 3) float
    faces : (f, 3) int
    index : (v,) int
        Any per-vertex array to keep in step with ``vertices`` (the input
        vertex of each vertex, as :func:`clean_faces` returns it).
    tags : (v,) int
        Input component of each vertex.

    Returns
    -------
    vertices, faces, index
        Without the debris faces and the vertices only they used; the
        arguments themselves when there is none.
    """
    pieces = pair_components(len(faces), face_adjacency(faces)[0])
    n_pieces = int(pieces.max()) + 1 if len(pieces) else 0
    if n_pieces <= 1:
        return vertices, faces, index
    size = np.bincount(pieces, minlength=n_pieces)
    origin = np.empty(n_pieces, dtype=np.int64)
    origin[pieces] = np.asarray(tags)[faces[:, 0]]
    biggest = np.zeros(int(origin.max()) + 1, dtype=np.int64)
    np.maximum.at(biggest, origin, size)
    debris = size * (1.0 / DEBRIS_SHARE) < biggest[origin]
    if not debris.any():
        return vertices, faces, index
    keep = ~debris[pieces]
    logger.info(
        "simplify: dropped %d loose faces in %d pieces",
        int(len(faces) - keep.sum()),
        int(debris.sum()),
    )
    used, inverse = np.unique(faces[keep].reshape(-1), return_inverse=True)
    return vertices[used], inverse.reshape(-1, 3).astype(np.int64), index[used]


def component_problems(
    input_components: np.ndarray,
    result: trimesh.Trimesh,
    origin: np.ndarray,
    target_faces: int,
) -> list[str]:
    """How the components of ``result`` fail to match those of the input mesh.

    Each result component is matched to the input component most of its
    faces came from (``origin`` of their first vertex). An input component
    matched by two or more result components fell apart; one matched by none
    vanished, which is accepted (and logged) when its share of the face
    budget is below :data:`TINY_COMPONENT_BUDGET` faces.

    Parameters
    ----------
    input_components : (n,) int
        ``face_components`` of the input mesh.
    result : trimesh.Trimesh
        The simplified mesh.
    origin : (v,) int
        Input component of each vertex of ``result``.
    target_faces : int
        The face budget the result was made for.

    Returns
    -------
    list of str
        One sentence per problem; empty when the components are intact.
    """
    comp_in = np.asarray(input_components, dtype=np.int64)
    n_in = int(comp_in.max()) + 1 if len(comp_in) else 0
    sizes_in = np.bincount(comp_in, minlength=n_in)
    budget = sizes_in * (target_faces / max(len(comp_in), 1))
    comp_out = face_components(result)
    n_out = int(comp_out.max()) + 1 if len(comp_out) else 0
    sizes_out = np.bincount(comp_out, minlength=n_out)
    face_origin = np.asarray(origin, dtype=np.int64)[np.asarray(result.faces)[:, 0]]
    # majority input component of each result component
    pair, votes = np.unique(comp_out * max(n_in, 1) + face_origin, return_counts=True)
    rows, cols = pair // max(n_in, 1), pair % max(n_in, 1)
    order = np.lexsort((-votes, rows))
    first = np.unique(rows[order], return_index=True)[1]
    matched = np.zeros(n_out, dtype=np.int64)
    matched[rows[order][first]] = cols[order][first]
    hits = np.bincount(matched, minlength=n_in)
    problems = []
    for c in np.nonzero(hits > 1)[0]:
        pieces = sorted(sizes_out[matched == c].tolist(), reverse=True)
        shown = ", ".join(map(str, pieces[:5])) + (", ..." if len(pieces) > 5 else "")
        problems.append(
            f"component {c} ({sizes_in[c]} faces) fell apart into {hits[c]} pieces ({shown} faces)"
        )
    for c in np.nonzero((hits == 0) & (budget >= TINY_COMPONENT_BUDGET))[0]:
        problems.append(f"component {c} ({sizes_in[c]} faces) vanished")
    tiny_gone = int(((hits == 0) & (budget < TINY_COMPONENT_BUDGET)).sum())
    if tiny_gone:
        logger.warning("simplify: %d tiny component(s) vanished in decimation", tiny_gone)
    return problems


def problem_summary(problems: list[str], shown: int = 3) -> str:
    """At most ``shown`` problems, then how many more."""
    text = "; ".join(problems[:shown])
    return text + (f"; and {len(problems) - shown} more" if len(problems) > shown else "")
