"""What a viewer page shows, computed in Python: frame, display mesh, segments, tree, charts.

Everything the page reports about segments (face counts, area shares, the
neighbours and the length of the boundary to each) is computed here on the
full mesh. The page only draws: above :data:`FACE_BUDGET` faces it gets a
decimated display copy whose faces take the label of the nearest full-mesh
face, but the numbers it shows stay the full mesh's.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import trimesh

from meshseg.errors import MeshsegError

#: Above this many faces the page draws a decimated copy of the mesh (labels by nearest face).
FACE_BUDGET = 200_000
#: Above this many drawn faces a lighter copy of about this many is drawn while the view turns.
TURNING_FACES = 50_000


@dataclass
class Labelling:
    """One segmentation of the full mesh, as the page shows it.

    Attributes
    ----------
    name : str
        Caption ("meshseg", "level 2", a .seg file's stem...).
    labels : (n,) int64
        One label per face of the full mesh (negative: unlabeled).
    """

    name: str
    labels: np.ndarray


def decimated_copy(
    vertices: np.ndarray, faces: np.ndarray, target: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A copy decimated to about ``target`` faces, and where each of its faces came from.

    Returns
    -------
    vertices : (v, 3) float64
    faces : (f, 3) int64
    source : (f,) int64
        The input face nearest to each new face's centroid.
    """
    import fast_simplification
    from scipy.spatial import cKDTree

    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    reduction = 1.0 - target / len(faces)
    small_v, small_f = fast_simplification.simplify(
        vertices.astype(np.float32), faces.astype(np.int32), target_reduction=reduction
    )
    small_v = np.asarray(small_v, dtype=np.float64)
    small_f = np.asarray(small_f, dtype=np.int64)
    tree = cKDTree(vertices[faces].mean(axis=1))
    _, source = tree.query(small_v[small_f].mean(axis=1), workers=1)
    return small_v, small_f, np.asarray(source, dtype=np.int64)


def display_mesh(
    mesh: trimesh.Trimesh, budget: int = FACE_BUDGET
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The mesh the page draws: the mesh itself, or a decimated copy above ``budget`` faces.

    Returns
    -------
    vertices : (v, 3) float64
    faces : (f, 3) int64
    source : (f,) int64 or None
        Full-mesh face nearest to each display face's centroid (None: not decimated).
    """
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    if len(faces) <= budget:
        return vertices, faces, None
    return decimated_copy(vertices, faces, budget)


def segment_table(mesh: trimesh.Trimesh, labels: np.ndarray) -> list[dict[str, Any]]:
    """Every segment's id, face count, area share and neighbours with boundary lengths.

    Computed on the full mesh. The boundary length between two segments is the
    total length of the mesh edges shared by a face of each.
    """
    labels = np.asarray(labels, dtype=np.int64)
    area = np.asarray(mesh.area_faces, dtype=np.float64)
    total = float(area.sum()) or 1.0
    ids = np.unique(labels[labels >= 0])
    adjacency = np.asarray(mesh.face_adjacency, dtype=np.int64).reshape(-1, 2)
    edges = np.asarray(mesh.face_adjacency_edges, dtype=np.int64).reshape(-1, 2)
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    a, b = labels[adjacency[:, 0]], labels[adjacency[:, 1]]
    cut = (a != b) & (a >= 0) & (b >= 0)
    lengths = np.linalg.norm(vertices[edges[cut, 0]] - vertices[edges[cut, 1]], axis=1)
    lo, hi = np.minimum(a[cut], b[cut]), np.maximum(a[cut], b[cut])
    neighbours: dict[int, dict[int, float]] = {int(i): {} for i in ids}
    if lo.size:
        pairs, inverse = np.unique(np.stack([lo, hi], axis=1), axis=0, return_inverse=True)
        sums = np.bincount(inverse.reshape(-1), weights=lengths, minlength=len(pairs))
        for (p, q), length in zip(pairs.tolist(), sums.tolist(), strict=True):
            neighbours[p][q] = length
            neighbours[q][p] = length
    counts = np.bincount(labels[labels >= 0], minlength=int(ids.max(initial=-1)) + 1)
    areas = np.bincount(
        labels[labels >= 0], weights=area[labels >= 0], minlength=int(ids.max(initial=-1)) + 1
    )
    rows = []
    for i in ids.tolist():
        near = sorted(neighbours[i].items(), key=lambda item: -item[1])
        rows.append(
            {
                "id": int(i),
                "faces": int(counts[i]),
                "area": round(float(areas[i]) / total, 6),
                "neighbours": [[int(j), float(f"{length:.6g}")] for j, length in near],
            }
        )
    return rows


def _shared_edges(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertex pairs (e, 2) of the edges two faces share, and those two faces (e,), (e,)."""
    faces = np.asarray(faces, dtype=np.int64)
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    owner = np.tile(np.arange(len(faces)), 3)
    edges.sort(axis=1)
    key = edges[:, 0] * (int(faces.max(initial=0)) + 1) + edges[:, 1]
    order = np.argsort(key, kind="stable")
    key, owner, edges = key[order], owner[order], edges[order]
    same = np.flatnonzero(key[1:] == key[:-1])  # consecutive equal keys: a shared edge
    return edges[same], owner[same], owner[same + 1]


def boundary_edges(faces: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Vertex pairs (e, 2) of the display-mesh edges between faces of different labels."""
    edges, a, b = _shared_edges(faces)
    return edges[labels[a] != labels[b]]


def piece_boundaries(faces: np.ndarray, pieces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The display-mesh edges between faces of different pieces, and the two pieces of each.

    Every boundary of any cut of a merge tree is among them: a cut shows the
    edges whose two pieces are in different parts.

    Returns
    -------
    edges : (e, 2) int64
        Vertex pairs.
    sides : (e, 2) int64
        The piece on either side.
    """
    pieces = np.asarray(pieces, dtype=np.int64)
    edges, a, b = _shared_edges(faces)
    cut = pieces[a] != pieces[b]
    return edges[cut], np.stack([pieces[a[cut]], pieces[b[cut]]], axis=1).reshape(-1, 2)


@dataclass
class PartsTree:
    """A run's merge tree as the page's parts slider uses it.

    The pieces are renumbered in order of their first face on the full mesh
    (pieces no face is left in come last), and the merges with them, so a cut
    numbers its parts by first face by walking the pieces in order: the
    numbering of :meth:`meshseg.pipeline.runner.Result.at`, whose labels (and
    colors) the run's own match.

    Attributes
    ----------
    pieces : (n,) int64
        Starting piece of every face of the full mesh.
    merges : (s, 2) int64
        ``(kept, absorbed)`` in merge order.
    salience : list of float or None
        Each merge's boundary salience to 4 decimals, as ``<stem>.tree.json``
        keeps it (None: a forced merge, of a piece under the area floor).
    n_pieces, min_count : int
        The slider's ends.
    present : int
        Pieces ``0 .. present-1`` have faces.
    start : int
        The count the slider starts at (the run's own).
    """

    pieces: np.ndarray
    merges: np.ndarray
    salience: list[float | None]
    n_pieces: int
    min_count: int
    present: int
    start: int

    @classmethod
    def of(cls, tree: Any, start: int) -> PartsTree:
        """From a :class:`meshseg.algorithms.parts.MergeTree`, starting at ``start`` parts."""
        from meshseg.labels import renumber

        n_pieces, min_count = int(tree.n_pieces), int(tree.min_count)
        old = np.asarray(tree.pieces, dtype=np.int64)
        new = renumber(old) if len(old) else old
        order = np.full(n_pieces, -1, dtype=np.int64)  # old id -> new id
        order[old] = new
        present = int(new.max()) + 1 if len(new) else 0
        empty = np.flatnonzero(order < 0)
        order[empty] = present + np.arange(len(empty))
        merges = order[np.asarray(tree.merges, dtype=np.int64).reshape(-1, 2)]
        salience = [None if not np.isfinite(v) else round(float(v), 4) for v in tree.scores]
        start = int(np.clip(start, min_count, n_pieces))
        return cls(new, merges, salience, n_pieces, min_count, present, start)

    def labels(self, count: int) -> np.ndarray:
        """Labels with ``count`` parts, as the page computes them (equal to ``Result.at``)."""
        count = int(np.clip(count, self.min_count, self.n_pieces))
        parent = np.arange(self.n_pieces)
        for kept, absorbed in self.merges[: self.n_pieces - count]:
            parent[absorbed] = kept
        label = np.full(self.n_pieces, -1, dtype=np.int64)
        roots: dict[int, int] = {}
        for p in range(self.present):
            r = p
            while parent[r] != r:
                r = parent[r]
            label[p] = roots.setdefault(int(r), len(roots))
        return label[self.pieces]


def tree_levels(nodes: Sequence[Mapping[str, Any]], levels: Sequence[np.ndarray]) -> list[dict]:
    """Each tree node with the label it has at every level it appears in.

    ``levels[d - 1]`` is the ``<stem>.level<d>.seg`` labelling. A node of depth
    ``d`` is one segment of level ``d``; a leaf above the deepest level stays a
    segment of every level below it. The level files are renumbered, so the
    node of each segment is found top-down: the segments of a level inside a
    parent's faces are its children, matched in the order their first faces
    appear (the order the recurse stage numbers them in) when the face counts
    agree, else by face count.

    Returns
    -------
    list of dict
        The nodes (as given) with ``labels``: {level: label} and ``depth``.
    """
    by_id = {int(n["id"]): dict(n) for n in nodes}
    if 0 not in by_id:
        raise MeshsegError("the tree has no root node (id 0)")
    n_faces = len(levels[0]) if levels else 0
    faces_of: dict[int, np.ndarray] = {0: np.arange(n_faces)}
    for node in by_id.values():
        node["labels"] = {}
    queue = [0]
    while queue:
        node_id = queue.pop(0)
        node = by_id[node_id]
        faces = faces_of[node_id]
        depth = int(node["depth"])
        for d in range(max(depth, 1), len(levels) + 1):
            if d == depth or (not node["children"] and d > depth):
                present = np.unique(levels[d - 1][faces]) if faces.size else []
                if len(present) == 1:
                    node["labels"][d] = int(present[0])
        if not node["children"] or depth + 1 > len(levels):
            continue
        level = levels[depth]  # depth + 1 is the children's level
        own = level[faces]
        values, first, counts = np.unique(own, return_index=True, return_counts=True)
        groups = [(int(f), int(v), int(c)) for v, f, c in zip(values, first, counts, strict=True)]
        groups.sort()
        children = sorted(int(c) for c in node["children"])
        if [c for _, _, c in groups] != [int(by_id[c]["faces"]) for c in children]:
            groups.sort(key=lambda g: g[2])
            children.sort(key=lambda c: int(by_id[c]["faces"]))
        for child, (_, value, _) in zip(children, groups, strict=False):
            faces_of[child] = faces[own == value]
            queue.append(child)
    return [by_id[k] for k in sorted(by_id)]


def stage_timings(report: Mapping[str, Any]) -> list[tuple[str, float]]:
    """(stage, seconds) of a report's stages, then reading and writing when recorded."""
    rows = [(str(s.get("stage")), float(s.get("seconds") or 0.0)) for s in report.get("stages", [])]
    for key, name in (("read_seconds", "read"), ("write_seconds", "write")):
        if isinstance(report.get(key), int | float):
            rows.append((name, float(report[key])))
    return rows


def _numbers(value: Any) -> list[float] | None:
    if isinstance(value, list) and value and all(isinstance(v, int | float) for v in value):
        return [float(v) for v in value]
    return None


def k_curves(report: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The automatic-k curves a report recorded, as chart data.

    ``embed`` with ``k: auto`` records the fall ratios of the min-max affinity
    curve (``jump_ratios[i]``: from ``i + 2`` to ``i + 3`` representatives) and
    the k it chose; ``merge`` records the salience of every merge, from
    ``pieces`` parts down, and the k where it stopped.
    """
    charts = []
    for stage in report.get("stages", []):
        notes = stage.get("notes") or {}
        name = stage.get("stage")
        ratios = _numbers(notes.get("jump_ratios"))
        if ratios and isinstance(notes.get("k_auto"), int):
            charts.append(
                {
                    "title": f"{name}: fall ratio of the affinity curve (automatic k)",
                    "x": [i + 2 for i in range(len(ratios))],
                    "y": ratios,
                    "xlabel": "k",
                    "ylabel": "ratio",
                    "mark": notes["k_auto"],
                }
            )
        salience = _numbers(notes.get("salience"))
        if salience and isinstance(notes.get("pieces"), int) and isinstance(notes.get("k"), int):
            pieces = notes["pieces"]
            charts.append(
                {
                    "title": f"{name}: salience of each merge (parts after it)",
                    "x": [pieces - i - 1 for i in range(len(salience))],
                    "y": salience,
                    "xlabel": "parts",
                    "ylabel": "salience",
                    "mark": notes["k"],
                }
            )
    return charts
