"""What an export holds: every part's faces, its place in the tree and its numbers.

Pure functions from a run's labels (one per triangle of the input), its tree
levels and its merge tree to :class:`PartNode` trees and per-part geometry,
which :mod:`meshseg.export.glb` and :mod:`meshseg.export.parts` turn into
bytes.

- A flat run's tree is its parts, ``part 0 .. part k-1`` (the ``.seg``'s labels).
- A hierarchical run's tree nests them: the level-1 parts (``<stem>.level1.seg``)
  hold their level-2 parts, and so on; a part that was not split further is a
  leaf, named ``part N`` after its label in ``<stem>.seg``, wherever it stands.
  Inner nodes are named ``level D part J`` after their label ``J`` in
  ``<stem>.levelD.seg``, and hold no geometry.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import trimesh

from meshseg.algorithms.parts import MergeTree
from meshseg.mesh.polygons import file_faces

#: Decimals of the area shares in the node extras and the export record.
AREA_DECIMALS = 6
#: Decimals of the saliences (those of the run's report and ``<stem>.tree.json``).
SALIENCE_DECIMALS = 4


@dataclass(frozen=True)
class PartGeometry:
    """One part's faces as a mesh of its own.

    Attributes
    ----------
    faces : (f,) int64
        The part's triangles of the input mesh, ascending (the ``.seg``'s order).
    vertices : (v,) int64
        The input vertices its triangles use, ascending: the part's vertex ``i``
        is input vertex ``vertices[i]``.
    triangles : (f, 3) int64
        The triangles in the part's own vertex numbers (``0 .. v-1``).
    """

    faces: np.ndarray
    vertices: np.ndarray
    triangles: np.ndarray


def split_parts(faces: np.ndarray, labels: np.ndarray) -> list[PartGeometry]:
    """Every label's triangles with their vertices compacted and renumbered.

    A vertex on a boundary between parts appears once in each part it
    touches, and nowhere else twice: the parts' vertex counts sum to the
    number of distinct (vertex, part) pairs.

    Parameters
    ----------
    faces : (n, 3) int
        The input mesh's triangles.
    labels : (n,) int
        Labels ``0 .. k-1``, every one used.

    Returns
    -------
    list of PartGeometry
        Part ``i`` at index ``i``.
    """
    faces = np.asarray(faces, dtype=np.int64)
    labels = np.asarray(labels, dtype=np.int64)
    k = int(labels.max()) + 1 if len(labels) else 0
    order = np.argsort(labels, kind="stable")  # each part's faces, ascending
    bounds = np.searchsorted(labels[order], np.arange(k + 1))
    parts = []
    for part in range(k):
        idx = order[bounds[part] : bounds[part + 1]]
        used, local = np.unique(faces[idx], return_inverse=True)
        parts.append(PartGeometry(idx, used, local.reshape(-1, 3).astype(np.int64)))
    return parts


def part_saliences(labels: np.ndarray, tree: MergeTree | None) -> list[float | None]:
    """The salience of each part's boundary, from the run's merge tree.

    A part's salience is that of the merge that would first join it to a
    neighbour if merging went on below the run's count: the number the merge
    stage compares with its ``threshold`` (higher: a sharper, more
    part-like boundary). None where the tree has no such merge: the part is a
    connected component of its own (or the last part of one), that merge is
    a forced one (a piece under the area floor), or the run has no merge
    tree (no ``merge`` stage). Rounded to :data:`SALIENCE_DECIMALS`.

    Parameters
    ----------
    labels : (n,) int
        The parts the merge stage cut (a flat run's labels; a hierarchical
        run's level 1), ``0 .. k-1``, one per triangle.
    tree : MergeTree or None
        :attr:`meshseg.pipeline.runner.Result.tree`.

    Returns
    -------
    list of float or None
        One per label.
    """
    labels = np.asarray(labels, dtype=np.int64)
    k = int(labels.max()) + 1 if len(labels) else 0
    out: list[float | None] = [None] * k
    if tree is None or len(tree.pieces) != len(labels) or k == 0:
        return out
    count, _ = tree.nearest_cut(k)
    n = tree.n_pieces
    parent = np.arange(n)
    done = n - count
    for kept, absorbed in tree.merges[:done]:
        parent[absorbed] = kept
    while not np.array_equal(parent[parent], parent):
        parent = parent[parent]
    roots = np.unique(parent[tree.pieces])  # the cut's part j holds the pieces of roots[j]
    cut = np.searchsorted(roots, parent[tree.pieces])
    # each label's cut part: the one holding most of its faces, if no other label takes it
    pairs, covered = np.unique(labels * len(roots) + cut, return_counts=True)
    order = np.lexsort((-covered, pairs // len(roots)))
    best = {}
    for pair in pairs[order].tolist():
        best.setdefault(pair // len(roots), pair % len(roots))
    taken = np.bincount(list(best.values()), minlength=len(roots))
    root_label = {int(roots[j]): label for label, j in best.items() if taken[j] == 1}
    alone = set(root_label)
    group = {int(r): int(r) for r in roots}

    def find(piece: int) -> int:
        while group.setdefault(piece, piece) != piece:
            piece = group[piece]
        return piece

    for (kept, absorbed), score in zip(
        tree.merges[done:].tolist(), tree.scores[done:].tolist(), strict=True
    ):
        a, b = find(int(parent[kept])), find(int(parent[absorbed]))
        for root in (a, b):
            if root in alone:
                alone.discard(root)
                if np.isfinite(score):
                    out[root_label[root]] = round(float(score), SALIENCE_DECIMALS)
        group[b] = a
        if not alone:
            break
    return out


@dataclass(frozen=True)
class PartNode:
    """A node of an export's tree.

    Attributes
    ----------
    name : str
        ``part 3`` (a leaf: label 3 of the ``.seg``) or ``level 1 part 2``.
    extras : dict
        What the GLB node's ``extras`` carry (see :func:`part_tree`).
    label : int or None
        The leaf's label (its geometry is that part's triangles); None for an inner node.
    children : tuple of PartNode
    """

    name: str
    extras: dict[str, Any]
    label: int | None = None
    children: tuple[PartNode, ...] = field(default=())

    def leaves(self) -> list[PartNode]:
        """The leaves under this node (itself if a leaf), depth first."""
        if self.label is not None:
            return [self]
        return [leaf for child in self.children for leaf in child.leaves()]


def part_tree(
    mesh: trimesh.Trimesh,
    labels: np.ndarray,
    levels: Sequence[np.ndarray] = (),
    salience: Sequence[float | None] | None = None,
) -> list[PartNode]:
    """The export's top nodes: the parts, or a hierarchical run's tree below the mesh.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The input mesh (its triangles' areas give the area shares).
    labels : (n,) int
        The run's labels, one per triangle (``<stem>.seg``, expanded to the
        triangles of a polygon file).
    levels : sequence of (n,) int
        A hierarchical run's level labels (``<stem>.level1.seg``, ...), one
        per triangle; empty for a flat run.
    salience : sequence of float or None, optional
        :func:`part_saliences` of the top parts (``labels``, or ``levels[0]``).

    Returns
    -------
    list of PartNode
        Every node's ``extras``: ``faces`` (its triangles), ``area_share``
        (of the mesh's area), ``salience`` (the top parts' from ``salience``,
        None below them) and, for a polygon file, ``file_faces`` (the file's
        faces among them). A leaf has ``part`` (its ``.seg`` label); in a
        hierarchical run every node has ``level`` (its depth, 1 at the top)
        and an inner node ``level_part`` (its label in that level's ``.seg``).
    """
    labels = np.asarray(labels, dtype=np.int64)
    k = int(labels.max()) + 1 if len(labels) else 0
    area = np.asarray(mesh.area_faces, dtype=np.float64)
    total = float(area.sum()) or 1.0
    polygon = file_faces(mesh)

    def numbers(mask_faces: np.ndarray) -> dict[str, Any]:
        extras: dict[str, Any] = {
            "faces": len(mask_faces),
            "area_share": round(float(area[mask_faces].sum()) / total, AREA_DECIMALS),
        }
        if polygon is not None:
            extras["file_faces"] = len(np.unique(polygon[mask_faces]))
        return extras

    order = np.argsort(labels, kind="stable")
    bounds = np.searchsorted(labels[order], np.arange(k + 1))
    faces_of = [order[bounds[i] : bounds[i + 1]] for i in range(k)]
    top = [None] * k if salience is None else list(salience)
    if not levels:
        return [
            PartNode(f"part {i}", {"part": i, **numbers(faces_of[i]), "salience": top[i]}, label=i)
            for i in range(k)
        ]
    levels = [np.asarray(level, dtype=np.int64) for level in levels]
    first = np.array([f[0] for f in faces_of], dtype=np.int64)
    # every leaf's label at each level: that of its first face (the levels nest the leaves)
    ancestry = np.stack([level[first] for level in levels], axis=1)  # (k, depth)

    def build(leaves: np.ndarray, depth: int) -> list[PartNode]:
        if depth > len(levels):  # leaves below the deepest level (never from a recurse stage)
            return [leaf_node(int(leaf), depth) for leaf in leaves]
        nodes = []
        for j in np.unique(ancestry[leaves, depth - 1]).tolist():
            group = leaves[ancestry[leaves, depth - 1] == j]
            if len(group) == 1:
                nodes.append(leaf_node(int(group[0]), depth, j))
                continue
            faces = np.sort(np.concatenate([faces_of[leaf] for leaf in group]))
            extras = {
                "level": depth,
                "level_part": j,
                **numbers(faces),
                "salience": _top_salience(top, depth, j),
            }
            nodes.append(
                PartNode(f"level {depth} part {j}", extras, children=tuple(build(group, depth + 1)))
            )
        return nodes

    def leaf_node(leaf: int, depth: int, level_part: int | None = None) -> PartNode:
        extras = {
            "part": leaf,
            "level": depth,
            **numbers(faces_of[leaf]),
            "salience": _top_salience(top, depth, level_part),
        }
        return PartNode(f"part {leaf}", extras, label=leaf)

    return build(np.arange(k), 1)


def _top_salience(top: list[float | None], depth: int, j: int | None) -> float | None:
    if depth != 1 or j is None or j >= len(top):
        return None
    return top[j]


def part_pieces(faces: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """How many connected pieces (over shared edges) each part is in, shape (k,) int64."""
    from meshseg.algorithms.parts import connected_pieces
    from meshseg.mesh.geometry import face_adjacency

    labels = np.asarray(labels, dtype=np.int64)
    pairs, _ = face_adjacency(np.asarray(faces, dtype=np.int64))
    pieces = connected_pieces(pairs, labels)
    first = np.unique(pieces, return_index=True)[1]
    return np.bincount(labels[first], minlength=int(labels.max()) + 1).astype(np.int64)
