"""Princeton Segmentation Benchmark metrics (Chen, Golovinskiy & Funkhouser 2009).

Every metric compares two segmentations of one mesh, ``S1`` (ours, ``a`` or
``pred``) and ``S2`` (the human one, ``b`` or ``gt``), given as one integer
label per face. Labels can be any integers; only which faces share a label
matters. All metrics are errors: 0 means identical, lower is better.

- ``RI``: 1 - Rand index, over faces (not area-weighted).
- ``HD``, ``Rm``, ``Rf``: Hamming distance and its missing / false rates,
  area-weighted. ``Rm = dh12 / A`` with ``dh12 = A - sum_j max_i I_ij``, so a
  one-segment ``S1`` has ``Rm = 0``; ``HD = (Rm + Rf) / 2``.
- ``GCE``, ``LCE``: global / local consistency errors, area-weighted;
  ``GCEf``, ``LCEf``: the same over face counts.
- ``CD``: cut discrepancy, mean edge-path distance from the cut vertices of
  each segmentation to the nearest cut vertex of the other, divided by the
  mesh's average radius. NaN when either segmentation has no cut.

Everything is computed from a contingency table of label pairs, so the cost is
one pass over the faces per pair. :class:`MeshScorer` keeps what depends only
on the mesh (face areas, vertex graph, radius) and what depends only on one
segmentation (its cut and the distance of every vertex to it), so scoring many
pairs on one mesh costs one shortest-path search per segmentation, not per pair.
"""

from __future__ import annotations

import itertools
import logging
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import trimesh
from scipy.sparse import csgraph

from meshseg.errors import LabelError, MeshError, MeshsegError
from meshseg.labels import as_labels, compact

logger = logging.getLogger(__name__)

#: Keys of :func:`score`, in report order.
METRIC_KEYS: tuple[str, ...] = ("RI", "HD", "Rm", "Rf", "GCE", "LCE", "GCEf", "LCEf", "CD")


@dataclass(frozen=True)
class Contingency:
    """Sparse contingency table of two labelings: weight shared by each label pair.

    Only label pairs that occur on at least one face are stored.

    Attributes
    ----------
    rows : (nnz,) int64
        Index of the label of the first labeling (0..ka-1, in sorted label order).
    cols : (nnz,) int64
        Index of the label of the second labeling (0..kb-1).
    values : (nnz,) float64
        Total weight (face count or area) of the faces with that label pair.
    row_sums : (ka,) float64
        Weight of each segment of the first labeling.
    col_sums : (kb,) float64
        Weight of each segment of the second labeling.
    """

    rows: np.ndarray
    cols: np.ndarray
    values: np.ndarray
    row_sums: np.ndarray
    col_sums: np.ndarray

    @property
    def total(self) -> float:
        """Total weight of all faces."""
        return float(self.row_sums.sum())

    def transpose(self) -> Contingency:
        """The table with the two labelings swapped."""
        return Contingency(self.cols, self.rows, self.values, self.col_sums, self.row_sums)


def _table(
    ia: np.ndarray, ka: int, ib: np.ndarray, kb: int, weight_sets: Sequence[np.ndarray | None]
) -> list[Contingency]:
    """Contingency tables of compact labelings for each weight array (None = counts)."""
    key = ia * kb + ib
    size = ka * kb
    if size <= max(4 * len(key), 1 << 16):
        counts = np.bincount(key, minlength=size)
        present = np.flatnonzero(counts)
        inverse = None
    else:
        present, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    rows, cols = present // kb, present % kb
    tables = []
    for weights in weight_sets:
        if weights is None:
            values = counts[present] if inverse is None else counts
            values = values.astype(np.float64)
        elif inverse is None:
            values = np.bincount(key, weights=weights, minlength=size)[present]
        else:
            values = np.bincount(inverse, weights=weights, minlength=len(present))
        row_sums = np.bincount(rows, weights=values, minlength=ka)
        col_sums = np.bincount(cols, weights=values, minlength=kb)
        tables.append(Contingency(rows, cols, values, row_sums, col_sums))
    return tables


def _prepare_pair(
    a: np.ndarray, b: np.ndarray, weights: np.ndarray | None
) -> tuple[np.ndarray, int, np.ndarray, int, np.ndarray | None]:
    """Check two labelings (and optional weights) of the same faces; compact them."""
    a = as_labels(a, "first labeling")
    b = as_labels(b, "second labeling", len(a), "the first labeling has {n}")
    if weights is not None:
        weights = np.asarray(weights, dtype=np.float64)
        if weights.shape != a.shape:
            raise MeshsegError(
                f"weights have shape {weights.shape} but there are {len(a)} labels; "
                "give one weight per face"
            )
    ia, ka = compact(a)
    ib, kb = compact(b)
    return ia, ka, ib, kb, weights


def contingency(a: np.ndarray, b: np.ndarray, weights: np.ndarray | None = None) -> Contingency:
    """Contingency table of two labelings of the same faces.

    Parameters
    ----------
    a, b : (n,) int
        Labels of each face (any integers).
    weights : (n,) float, optional
        Weight of each face (e.g. its area); face counts when omitted.

    Returns
    -------
    Contingency
    """
    ia, ka, ib, kb, weights = _prepare_pair(a, b, weights)
    return _table(ia, ka, ib, kb, [weights])[0]


def _pairs(x: np.ndarray) -> np.ndarray:
    """Number of unordered pairs C(x, 2) for counts x."""
    return x * (x - 1.0) / 2.0


def _rand_from(table: Contingency) -> float:
    """1 - Rand index from a face-count table."""
    total_pairs = _pairs(table.total)
    if total_pairs <= 0:
        return 0.0
    disagree = (
        _pairs(table.row_sums).sum() + _pairs(table.col_sums).sum() - 2 * _pairs(table.values).sum()
    )
    return float(disagree / total_pairs)


def _hamming_from(table: Contingency) -> tuple[float, float, float]:
    """(HD, Rm, Rf) from an area table; Rm = dh12 / A, Rf = dh21 / A."""
    total = table.total
    if total <= 0:
        raise MeshError("the mesh has zero total area; the Hamming distance is undefined")
    col_max = np.zeros(len(table.col_sums))
    np.maximum.at(col_max, table.cols, table.values)
    row_max = np.zeros(len(table.row_sums))
    np.maximum.at(row_max, table.rows, table.values)
    rm = max(total - col_max.sum(), 0.0) / total
    rf = max(total - row_max.sum(), 0.0) / total
    return float((rm + rf) / 2), float(rm), float(rf)


def _consistency_from(sizes: Contingency, counts: Contingency) -> tuple[float, float]:
    """(GCE, LCE) with segment sizes from ``sizes``, averaged over the faces of ``counts``.

    Both tables must come from one :func:`_table` call (same entries). With
    ``sizes`` = ``counts`` this is the face-count variant; with area sizes it is
    the benchmark's area-weighted variant, where each face's error
    ``|R1 \\ R2| / |R1|`` is measured in area but every face counts once in the mean.
    """
    n = counts.total
    if n <= 0:
        return 0.0, 0.0
    v = sizes.values
    row = sizes.row_sums[sizes.rows]
    col = sizes.col_sums[sizes.cols]
    with np.errstate(divide="ignore", invalid="ignore"):
        e12 = np.where(row > 0, 1.0 - v / row, 0.0)
        e21 = np.where(col > 0, 1.0 - v / col, 0.0)
    faces = counts.values
    gce = min(float((faces * e12).sum()), float((faces * e21).sum())) / n
    lce = float((faces * np.minimum(e12, e21)).sum()) / n
    return max(gce, 0.0), max(lce, 0.0)


def rand_index_error(a: np.ndarray, b: np.ndarray) -> float:
    """1 - Rand index of two labelings, over faces (0 = identical).

    ``[sum C(a_i, 2) + sum C(b_j, 2) - 2 sum C(n_ij, 2)] / C(N, 2)``.

    Parameters
    ----------
    a, b : (n,) int

    Returns
    -------
    float
    """
    return _rand_from(contingency(a, b))


def hamming(a: np.ndarray, b: np.ndarray, areas: np.ndarray) -> tuple[float, float, float]:
    """Area-weighted Hamming distance of ``a`` (ours) to ``b`` (reference).

    Parameters
    ----------
    a, b : (n,) int
    areas : (n,) float
        Face areas.

    Returns
    -------
    HD, Rm, Rf : float
        ``Rm = (A - sum_j max_i I_ij) / A``, ``Rf = (A - sum_i max_j I_ij) / A`` and
        ``HD = (Rm + Rf) / 2``; a one-segment ``a`` has ``Rm = 0``.
    """
    return _hamming_from(contingency(a, b, areas))


def consistency_errors(
    a: np.ndarray, b: np.ndarray, weights: np.ndarray | None = None
) -> tuple[float, float]:
    """Global and local consistency errors of two labelings.

    For a face f in segment R1 of ``a`` and R2 of ``b``,
    ``E12(f) = |R1 \\ R2| / |R1|`` and ``E21(f) = |R2 \\ R1| / |R2|``;
    ``GCE = min(sum_f E12, sum_f E21) / N`` and ``LCE = sum_f min(E12, E21) / N``.

    Parameters
    ----------
    a, b : (n,) int
    weights : (n,) float, optional
        Face areas for the area-weighted variant: segment sizes ``|R|`` are then
        areas, while the sums still run over faces (as in the benchmark's
        code). Face counts when omitted.

    Returns
    -------
    GCE, LCE : float
        Both 0 when either labeling has one segment or one segment per face.
    """
    ia, ka, ib, kb, weights = _prepare_pair(a, b, weights)
    counts, sizes = _table(ia, ka, ib, kb, [None, weights])
    return _consistency_from(sizes, counts)


@dataclass
class Segmentation:
    """One labeling prepared for scoring on a :class:`MeshScorer`'s mesh.

    Attributes
    ----------
    labels : (n,) int64
        Compact labels 0..k-1.
    k : int
        Number of segments.
    cut_vertices : (c,) int64
        Vertices on an interior edge whose two faces have different labels.
    """

    labels: np.ndarray
    k: int
    cut_vertices: np.ndarray
    _distance: np.ndarray | None = field(default=None, repr=False)


class MeshScorer:
    """Scores segmentations of one mesh, reusing everything that depends only on the mesh.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The mesh, with faces in the order the labels refer to (load it with
        ``process=False``). Its vertex graph is taken as stored: duplicate
        vertices are not merged.
    """

    def __init__(self, mesh: trimesh.Trimesh) -> None:
        faces = np.asarray(mesh.faces, dtype=np.int64)
        if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
            raise MeshError(f"metrics need a triangle mesh with faces, got faces {faces.shape}")
        vertices = np.asarray(mesh.vertices, dtype=np.float64)
        self.n_faces = len(faces)
        self.areas = np.asarray(mesh.area_faces, dtype=np.float64)
        total = float(self.areas.sum())
        if not total > 0:
            raise MeshError("the mesh has zero total area; the benchmark metrics are undefined")
        self.total_area = total
        adjacency = np.asarray(mesh.face_adjacency, dtype=np.int64).reshape(-1, 2)
        self._pairs = adjacency
        self._pair_edges = np.asarray(mesh.face_adjacency_edges, dtype=np.int64).reshape(-1, 2)
        edges = np.asarray(mesh.edges_unique, dtype=np.int64).reshape(-1, 2)
        lengths = np.linalg.norm(vertices[edges[:, 0]] - vertices[edges[:, 1]], axis=1)
        n_vertices = len(vertices)
        self._graph = sp.coo_matrix(
            (lengths, (edges[:, 0], edges[:, 1])), shape=(n_vertices, n_vertices)
        ).tocsr()
        centroids = vertices[faces].mean(axis=1)
        center = (self.areas[:, None] * centroids).sum(axis=0) / total
        radius = float((self.areas * np.linalg.norm(centroids - center, axis=1)).sum() / total)
        self.radius = radius

    def prepare(self, labels: np.ndarray | Segmentation, name: str = "labels") -> Segmentation:
        """Check ``labels`` (n,) against the mesh and precompute its cut.

        Raises
        ------
        LabelError
            The label count differs from the mesh's face count.
        """
        if isinstance(labels, Segmentation):
            if len(labels.labels) != self.n_faces:
                raise LabelError(
                    f"{name} has {len(labels.labels)} labels but the mesh has "
                    f"{self.n_faces} faces; prepare it on this mesh's scorer"
                )
            return labels
        values = as_labels(labels, name, self.n_faces)
        ids, k = compact(values)
        differ = ids[self._pairs[:, 0]] != ids[self._pairs[:, 1]]
        cut = np.unique(self._pair_edges[differ].reshape(-1))
        return Segmentation(ids, k, cut)

    def _distance_to_cut(self, seg: Segmentation) -> np.ndarray:
        """Edge-path distance of every vertex to the nearest cut vertex of ``seg``."""
        if seg._distance is None:
            seg._distance = csgraph.dijkstra(
                self._graph, directed=False, indices=seg.cut_vertices, min_only=True
            )
        return seg._distance

    def cut_discrepancy(self, a: np.ndarray | Segmentation, b: np.ndarray | Segmentation) -> float:
        """Cut discrepancy of two labelings; NaN when either has no cut.

        The mean, over the cut vertices of both labelings, of the edge-path
        distance to the nearest cut vertex of the other one, divided by the
        area-weighted mean distance of the face centroids from their
        area-weighted centroid. Cut vertices that cannot reach the other cut
        (another connected component) are left out.
        """
        sa = self.prepare(a, "first labeling")
        sb = self.prepare(b, "second labeling")
        if len(sa.cut_vertices) == 0 or len(sb.cut_vertices) == 0:
            return float("nan")
        d_ab = self._distance_to_cut(sb)[sa.cut_vertices]
        d_ba = self._distance_to_cut(sa)[sb.cut_vertices]
        d = np.concatenate([d_ab, d_ba])
        reachable = np.isfinite(d)
        if not reachable.any():
            return float("nan")
        if not reachable.all():
            logger.debug(
                "cut discrepancy: %d cut vertices cannot reach the other cut",
                int((~reachable).sum()),
            )
        return float(d[reachable].mean() / self.radius)

    def score(self, pred: np.ndarray | Segmentation, gt: np.ndarray | Segmentation) -> dict:
        """All benchmark metrics of ``pred`` (ours, S1) against ``gt`` (reference, S2).

        Parameters
        ----------
        pred, gt : (n,) int or Segmentation

        Returns
        -------
        dict
            Keys :data:`METRIC_KEYS`: ``RI`` (1 - Rand index), ``HD``, ``Rm``, ``Rf``,
            ``GCE``, ``LCE`` (area-weighted), ``GCEf``, ``LCEf`` (face counts), ``CD``.
        """
        sp_ = self.prepare(pred, "predicted labels")
        sg = self.prepare(gt, "reference labels")
        counts, areas = _table(sp_.labels, sp_.k, sg.labels, sg.k, [None, self.areas])
        hd, rm, rf = _hamming_from(areas)
        gce, lce = _consistency_from(areas, counts)
        gcef, lcef = _consistency_from(counts, counts)
        return {
            "RI": _rand_from(counts),
            "HD": hd,
            "Rm": rm,
            "Rf": rf,
            "GCE": gce,
            "LCE": lce,
            "GCEf": gcef,
            "LCEf": lcef,
            "CD": self.cut_discrepancy(sp_, sg),
        }

    def score_many(
        self, pred: np.ndarray | Segmentation, gts: Sequence[np.ndarray | Segmentation]
    ) -> dict:
        """Mean of :meth:`score` of ``pred`` against each reference in ``gts``.

        ``CD`` is averaged over the references where it is defined (NaN if none).
        """
        if len(gts) == 0:
            raise MeshsegError("score_many needs at least one reference segmentation")
        pred = self.prepare(pred, "predicted labels")
        scores = [self.score(pred, self.prepare(g, f"reference {i}")) for i, g in enumerate(gts)]
        return mean_scores(scores)

    def human_consistency(self, gts: Sequence[np.ndarray | Segmentation]) -> dict:
        """Mean of :meth:`score` over all pairs ``(gts[i], gts[j])``, ``i < j``.

        ``Rm`` and ``Rf`` take ``gts[i]`` as S1; their mean equals ``HD``.
        """
        if len(gts) < 2:
            raise MeshsegError(
                f"human consistency needs at least two segmentations, got {len(gts)}"
            )
        prepared = [self.prepare(g, f"segmentation {i}") for i, g in enumerate(gts)]
        scores = [self.score(s, t) for s, t in itertools.combinations(prepared, 2)]
        return mean_scores(scores)


def mean_scores(scores: list[dict]) -> dict:
    """Key-wise mean of score dicts; NaN values (undefined CD) are left out."""
    out = {}
    for key in METRIC_KEYS:
        values = np.array([s[key] for s in scores], dtype=np.float64)
        defined = values[~np.isnan(values)]
        out[key] = float(defined.mean()) if len(defined) else float("nan")
    return out


def cut_discrepancy(mesh: trimesh.Trimesh, a: np.ndarray, b: np.ndarray) -> float:
    """Cut discrepancy of labelings ``a`` and ``b`` (n,) on ``mesh``; NaN if either has no cut.

    See :meth:`MeshScorer.cut_discrepancy`.
    """
    return MeshScorer(mesh).cut_discrepancy(a, b)


def score(mesh: trimesh.Trimesh, pred: np.ndarray, gt: np.ndarray) -> dict:
    """All benchmark metrics of ``pred`` (n,) against ``gt`` (n,); see :meth:`MeshScorer.score`."""
    return MeshScorer(mesh).score(pred, gt)


def score_many(mesh: trimesh.Trimesh, pred: np.ndarray, gts: Sequence[np.ndarray]) -> dict:
    """Mean metrics of ``pred`` against each of ``gts``; see :meth:`MeshScorer.score_many`."""
    return MeshScorer(mesh).score_many(pred, gts)


def human_consistency(mesh: trimesh.Trimesh, gts: Sequence[np.ndarray]) -> dict:
    """Mean metrics over all pairs of ``gts``; see :meth:`MeshScorer.human_consistency`."""
    return MeshScorer(mesh).human_consistency(gts)
