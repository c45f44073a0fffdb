"""Merge an over-segmentation into parts along the minima rule.

Spectral clustering cuts a smooth body into slabs as readily as it cuts a leg
off at its joint. People cut along concave creases (the minima rule) and
where the thickness changes. So the pipeline clusters into more segments
than needed and then repeatedly merges the two adjacent pieces whose common
boundary is least *salient*:

``salience(a, b) = [concavity(a, b) / mean concavity + thickness_weight * |T_a - T_b|
+ cut_weight * log(sqrt(A_s) / L_ab) + visibility_weight * max(0, V_own - V_ab)] * size(A_s)``

- ``concavity(a, b)`` is the length-weighted mean concave dihedral angle
  along the boundary of ``a`` and ``b`` (convex edges count as 0), and the
  mean concavity is the same over every edge of the mesh, so the ratio says
  how much sharper than usual for this mesh the crease is (the mean is
  floored at :data:`MIN_MEAN_CONCAVITY`);
- ``T`` is a piece's area-weighted mean log shape diameter
  (:mod:`meshseg.algorithms.thickness`), so ``|T_a - T_b|`` is the log of the two
  pieces' thickness ratio: a leg and a torso differ, two slabs of a torso
  do not;
- ``A_s`` is the smaller piece's area and ``L_ab`` the boundary's length: a
  part that hangs on a short cut (a leg, a finger) protrudes, while a slab
  of a body is cut across its whole width (the paper's section 4 names the
  cut length as what a concavity-only method misses);
- ``V_ab`` is the share of straight segments between a point of ``a`` and
  a point of ``b`` that stay inside the shape, and ``V_own`` the same within
  the less convex of the two pieces (:mod:`meshseg.algorithms.visibility`):
  two slabs of a leg see each other as well as each sees itself, a finger
  and the palm it stands on do not, so pieces that are convex together merge
  first, and the union is never asked to be more convex than its least
  convex piece already is (a bending tentacle's slab hides from itself);
- ``size(A_s) = min(1, A_s / (size_area * total area)) ** size_power`` lowers
  the salience of small pieces, so a part must be large or sharply creased
  to stay apart.

Pieces smaller than ``min_area`` of the surface are merged first, each into
the neighbour it has the least salient boundary with. The merges down to one
piece per connected component form a :class:`MergeTree`; a threshold on the
salience (the parts a person would draw), or a fixed count, picks a level.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from meshseg.errors import StageError
from meshseg.labels import as_labels, compact
from meshseg.mesh.geometry import DualGraph, pair_components

#: Score recorded for the forced merge of a piece under ``min_area``.
FORCED = -np.inf

#: Floor of the mean concavity that creases are measured against (radians, 0.5 degrees):
#: the Princeton meshes' means run from 0.5 to 6.4 degrees; a convex shape (a capsule)
#: has only rounding-noise concavity, which must not count as a crease.
MIN_MEAN_CONCAVITY = np.deg2rad(0.5)


@dataclass(frozen=True)
class MergeTree:
    """The merges of an over-segmentation, in order.

    Attributes
    ----------
    pieces : (n,) int64
        Connected starting piece of every face, ``0 .. m-1``.
    merges : (s, 2) int64
        ``(kept, absorbed)`` piece ids of each merge; the absorbed piece's
        faces join the kept one.
    scores : (s,) float64
        Salience of the boundary each merge removed (:data:`FORCED` for the
        merge of a piece under the area floor).
    """

    pieces: np.ndarray
    merges: np.ndarray
    scores: np.ndarray

    @property
    def n_pieces(self) -> int:
        """Number of starting pieces (a piece a merge names counts, even with no face left)."""
        top = int(self.pieces.max()) if len(self.pieces) else -1
        if len(self.merges):
            top = max(top, int(np.max(self.merges)))
        return top + 1

    @property
    def min_count(self) -> int:
        """Fewest parts reachable (one per group of pieces that touch)."""
        return self.n_pieces - len(self.merges)

    def nearest_cut(self, count: int) -> tuple[int, str | None]:
        """The count of the cut nearest ``count``, and which end of the tree it lies beyond.

        Returns ``(count, None)`` when the tree holds that many parts, else
        ``(n_pieces, "finest")`` or ``(min_count, "coarsest")``.
        """
        if count > self.n_pieces:
            return self.n_pieces, "finest"
        if count < self.min_count:
            return self.min_count, "coarsest"
        return int(count), None

    def labels(self, count: int) -> np.ndarray:
        """Labels ``0 .. count-1`` after merging down to ``count`` parts, shape (n,).

        ``count`` is clipped to ``[min_count, n_pieces]``.
        """
        count = int(np.clip(count, self.min_count, self.n_pieces))
        parent = np.arange(self.n_pieces)
        for kept, absorbed in self.merges[: self.n_pieces - count]:
            parent[absorbed] = kept
        while True:
            nxt = parent[parent]
            if np.array_equal(nxt, parent):
                break
            parent = nxt
        return compact(parent[self.pieces])[0]

    def count_at(self, threshold: float, k_min: int = 1, k_max: int | None = None) -> int:
        """Parts left when merging stops at the first boundary more salient than ``threshold``.

        Forced merges never stop it. The count is then kept within
        ``[k_min, k_max]`` (as far as the tree reaches).
        """
        count = self.n_pieces
        for score in self.scores:
            if score > threshold:
                break
            count -= 1
        if k_max is not None:
            count = min(count, k_max)
        count = max(count, k_min)
        return int(np.clip(count, self.min_count, self.n_pieces))


def automatic_threshold(
    tree: MergeTree, threshold: float, relative: float = 0.0, threshold_max: float = np.inf
) -> float:
    """The salience at which the automatic count stops merging, for one tree.

    ``threshold`` itself, raised to ``relative`` times the tree's most salient
    boundary (forced merges aside) when that is higher, but not above
    ``threshold_max`` (nor below ``threshold``): on a mesh whose parts meet at
    sharp creases (salience 30 and more), a boundary of salience 5 is a soft
    one beside them and is merged, while on a mesh of soft parts the threshold
    stays where it is.

    Parameters
    ----------
    tree : MergeTree
    threshold : float
        The fixed threshold (``merge.threshold``).
    relative : float
        Fraction of the most salient boundary; 0 gives ``threshold``.
    threshold_max : float
        Upper bound of the raised threshold.

    Returns
    -------
    float
    """
    scores = tree.scores[np.isfinite(tree.scores)]
    if relative <= 0 or not len(scores):
        return float(threshold)
    raised = relative * float(scores.max())
    return float(max(threshold, min(raised, threshold_max)))


def connected_pieces(pairs: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Split every label into its connected pieces over the face adjacency.

    Parameters
    ----------
    pairs : (m, 2) int
        Adjacent face pairs.
    labels : (n,) int

    Returns
    -------
    (n,) int64
        Piece of every face, ``0 .. p-1``, numbered by their smallest face.
    """
    same = labels[pairs[:, 0]] == labels[pairs[:, 1]]
    return pair_components(len(labels), pairs[same])


def concavity(graph: DualGraph) -> np.ndarray:
    """Concave dihedral angle of every dual edge in radians, 0 on convex edges, shape (m,)."""
    angle = np.arccos(np.clip(graph.cos_angle, -1.0, 1.0))
    return np.where(graph.convex, 0.0, angle)


def merge_tree(
    graph: DualGraph,
    face_area: np.ndarray,
    labels: np.ndarray,
    thickness: np.ndarray | None = None,
    *,
    thickness_weight: float = 0.0,
    min_area: float = 0.01,
    size_area: float = 0.0,
    size_power: float = 1.0,
    cut_weight: float = 0.0,
    size_count: float = 0.0,
    size_count_after: float | None = None,
    visibility: np.ndarray | None = None,
    visibility_weight: float = 0.0,
) -> MergeTree:
    """Merge the pieces of ``labels`` greedily, least salient boundary first.

    Parameters
    ----------
    graph : DualGraph
        The mesh's dual graph (:func:`meshseg.mesh.geometry.dual_graph`).
    face_area : (n,) float
        Area of every face.
    labels : (n,) int
        The over-segmentation; each label's connected pieces start apart.
    thickness : (n,) float, optional
        Shape diameter of every face (positive); needed when
        ``thickness_weight`` is not 0.
    thickness_weight : float
        Weight of the log thickness ratio in the salience.
    min_area : float
        Pieces under this fraction of the total area are merged first,
        smallest first.
    size_area : float
        With ``size_area > 0``, the salience of a boundary whose smaller
        piece covers less than this fraction of the area is scaled by
        ``(fraction / size_area) ** size_power``: small parts need sharper
        creases to stay apart.
    size_power : float
        Exponent of that scaling.
    cut_weight : float
        Weight of ``log(sqrt(smaller area) / boundary length)``.
    size_count : float
        With ``size_count > 0``, "small" grows as the parts get fewer: with
        ``c`` parts left, the size scaling uses ``max(size_area, size_count / c)``,
        so the last merges keep the parts that are large for that count (a
        person who draws three parts does not draw a tail). The merges down to
        ``size_count / size_area`` parts are unchanged.
    size_count_after : float, optional
        Apply ``size_count`` only once every boundary left is more salient
        than this (the automatic count's threshold): the merges down to the
        automatic count are exactly those without it, and the merges after it
        follow the count-aware order but record each boundary's own salience,
        so :meth:`MergeTree.count_at` at that threshold gives the same count.
    visibility : (m, m) float, optional
        Share of face pairs of every two starting pieces (``m`` connected
        pieces of ``labels``, numbered as :func:`connected_pieces` numbers them)
        that see each other through the inside, each piece's own on the diagonal
        (:func:`meshseg.algorithms.visibility.piece_visibility`); needed when
        ``visibility_weight`` is not 0.
    visibility_weight : float
        Weight of ``max(0, own - between)`` in the salience: ``between`` is the
        area-weighted mean visibility between the two pieces, ``own`` the smaller
        of the two pieces' visibility within themselves (merged pieces combine
        their starting pieces' by area): pieces that are convex together merge
        first.

    Returns
    -------
    MergeTree
    """
    n = graph.n_faces
    labels = as_labels(labels, "labels", n, "the dual graph has {n} faces")
    if thickness_weight and thickness is None:
        raise StageError("a thickness weight needs the faces' thickness")
    pairs = graph.pairs
    pieces = connected_pieces(pairs, labels)
    m = int(pieces.max()) + 1 if n else 0
    area = np.bincount(pieces, np.asarray(face_area, dtype=np.float64), m)
    seen = None  # area-weighted visibility sums between the current pieces
    if visibility_weight:
        if visibility is None:
            raise StageError("a visibility weight needs the pieces' visibility")
        visibility = np.asarray(visibility, dtype=np.float64)
        if visibility.shape != (m, m):
            raise StageError(
                f"visibility has shape {visibility.shape}, the labels have {m} connected pieces"
            )
        seen = visibility * np.outer(area, area)
    total = float(area.sum())
    log_thick = np.zeros(m)
    if thickness_weight:
        t = np.log(np.maximum(np.asarray(thickness, dtype=np.float64), 1e-300))
        log_thick = np.bincount(pieces, face_area * t, m)  # area-weighted sums
    kappa = concavity(graph)
    length = graph.edge_length
    mean_kappa = float((kappa * length).sum() / max(length.sum(), 1e-300))
    mean_kappa = max(mean_kappa, MIN_MEAN_CONCAVITY)

    # boundary length and length-weighted concavity between adjacent pieces
    a, b = pieces[pairs[:, 0]], pieces[pairs[:, 1]]
    cross = a != b
    lo, hi = np.minimum(a, b)[cross], np.maximum(a, b)[cross]
    keys, inverse = np.unique(lo * max(m, 1) + hi, return_inverse=True)
    bound_len = np.bincount(inverse, length[cross], len(keys))
    bound_kappa = np.bincount(inverse, (length * kappa)[cross], len(keys))
    neighbours: list[dict[int, list[float]]] = [{} for _ in range(m)]
    rows = zip(keys.tolist(), bound_len.tolist(), bound_kappa.tolist(), strict=True)
    for key, blen, bkap in rows:
        i, j = divmod(key, max(m, 1))
        entry = [blen, bkap]
        neighbours[i][j] = entry
        neighbours[j][i] = entry

    left = [m]  # parts left, for size_count
    counting = [size_count_after is None]  # whether size_count applies yet

    def salience(i: int, j: int, counted: bool = True) -> float:
        blen, bkap = neighbours[i][j]
        score = (bkap / max(blen, 1e-300)) / mean_kappa
        if thickness_weight:
            score += thickness_weight * abs(log_thick[i] / area[i] - log_thick[j] / area[j])
        if cut_weight:
            small = min(area[i], area[j])
            score += cut_weight * np.log(max(np.sqrt(small), 1e-300) / max(blen, 1e-300))
        if seen is not None:
            between = seen[i, j] / max(area[i] * area[j], 1e-300)
            own_i = seen[i, i] / max(area[i] ** 2, 1e-300)
            own = min(own_i, seen[j, j] / max(area[j] ** 2, 1e-300))
            score += visibility_weight * max(0.0, own - between)
        on = size_count and counting[0] and counted
        small_share = max(size_area, size_count / left[0]) if on else size_area
        if small_share > 0:
            share = min(area[i], area[j]) / total
            if share < small_share:
                score *= (share / small_share) ** size_power
        return score

    alive_set = {i for i in range(m) if neighbours[i]}
    merges: list[tuple[int, int]] = []
    scores: list[float] = []
    floor = min_area * total
    while True:
        small = [i for i in alive_set if area[i] < floor and neighbours[i]]
        if small:
            i = min(small, key=lambda x: (area[x], x))
            j = min(neighbours[i], key=lambda x: (salience(i, x), x))
            score = FORCED
        else:
            best = None
            for i in sorted(alive_set):
                for j in neighbours[i]:
                    if i < j:
                        s = salience(i, j)
                        if best is None or s < best[0]:
                            best = (s, i, j)
            if best is None:
                break
            if not counting[0] and size_count and best[0] > size_count_after:
                counting[0] = True  # past the automatic count: the count-aware order
                best = min(
                    (salience(a, b), a, b)
                    for a in sorted(alive_set)
                    for b in neighbours[a]
                    if a < b
                )
            score, i, j = best
            if size_count_after is not None and counting[0]:
                # the order is count-aware, the recorded salience the boundary's own: every
                # boundary left is above the threshold, so the automatic count stays where it was
                score = salience(i, j, counted=False)
        kept, gone = (i, j) if area[i] >= area[j] else (j, i)
        for x, entry in neighbours[gone].items():
            if x == kept:
                continue
            if x in neighbours[kept]:
                merged = neighbours[kept][x]
                merged[0] += entry[0]
                merged[1] += entry[1]
            else:
                neighbours[kept][x] = entry
                neighbours[x][kept] = entry
            del neighbours[x][gone]
        del neighbours[kept][gone]
        neighbours[gone] = {}
        area[kept] += area[gone]
        log_thick[kept] += log_thick[gone]
        if seen is not None:
            seen[kept] += seen[gone]
            seen[:, kept] += seen[:, gone]
        alive_set.discard(gone)
        if not neighbours[kept]:
            alive_set.discard(kept)
        merges.append((kept, gone))
        scores.append(float(score))
        left[0] -= 1
    return MergeTree(
        pieces=pieces,
        merges=np.asarray(merges, dtype=np.int64).reshape(-1, 2),
        scores=np.asarray(scores, dtype=np.float64),
    )
