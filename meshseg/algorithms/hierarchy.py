"""Hierarchical segmentation: the segment tree, its stopping rules and its level labels.

A tree starts from a segmentation of the whole mesh: every segment becomes a
node, and each node is split again by a function the caller gives (the
``recurse`` stage runs its sub-pipeline on the node's faces), down to
``max_depth`` or until a stopping rule says the node is not worth splitting
(too few faces, too little area, one part, or a cut that crosses no sharper
creases than the node's average: :func:`cut_contrast`). :func:`grow_tree`
builds it level by level; :func:`level_labels` cuts it at a depth.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import trimesh

from meshseg.labels import renumber
from meshseg.mesh.geometry import MeshAdjacency, dual_graph

log = logging.getLogger("meshseg")

STOP_REASONS = ("max_depth", "min_faces", "min_area", "one_part", "low_contrast")


@dataclass
class Node:
    """One segment in the tree.

    Attributes
    ----------
    id : int
        Node number; 0 is the whole mesh.
    parent : int or None
    depth : int
        0 for the root, 1 for the first segmentation's segments, ...
    faces : int
        Face count (faces of the full mesh).
    area : float
        Surface area.
    path : list of int
        Child indices from the root; the node's random generator comes from it.
    k : int or None
        Number of parts the sub-pipeline found when this node was split.
    contrast : float or None
        Cut contrast of that split (see :func:`cut_contrast`).
    stop : str or None
        Why the node was not split further (None for inner nodes).
    seconds : float
        Time spent splitting this node.
    children : list of int
    """

    id: int
    parent: int | None
    depth: int
    faces: int
    area: float
    path: list[int]
    k: int | None = None
    contrast: float | None = None
    stop: str | None = None
    seconds: float = 0.0
    children: list[int] = field(default_factory=list)


def cut_contrast(angular: np.ndarray, cut: np.ndarray) -> float:
    """How much sharper the creases along a cut are than the creases overall.

    The mean Katz & Tal angular distance over the dual edges the cut crosses,
    divided by the mean over all dual edges of the segment. A cut along deep
    concave creases scores well above 1; a cut through a featureless region
    about 1 or less.

    Parameters
    ----------
    angular : (m,) float
        Angular distance of every dual edge inside the segment.
    cut : (m,) bool
        True for the edges whose two faces the split separates.

    Returns
    -------
    float
        ``inf`` when the segment has no creases at all, ``nan`` when there is no cut.
    """
    if not cut.any():
        return float("nan")
    overall = float(angular.mean())
    if overall <= 0:
        return float("inf")
    return float(angular[cut].mean()) / overall


def level_labels(leaf_of_face: np.ndarray, nodes: list[Node], depth: int) -> np.ndarray:
    """Label of every face at tree level ``depth`` (a leaf above it keeps its own label).

    Parameters
    ----------
    leaf_of_face : (n,) int
        Leaf node id of every face.
    nodes : list of Node
    depth : int

    Returns
    -------
    (n,) int64, renumbered 0..k-1.
    """
    ancestor = np.arange(len(nodes))
    for node in nodes:
        current = node
        while current.depth > depth and current.parent is not None:
            current = nodes[current.parent]
        ancestor[node.id] = current.id
    return renumber(ancestor[leaf_of_face])


@dataclass(frozen=True)
class StopRules:
    """When a node of the tree is not split (:func:`grow_tree`).

    Attributes
    ----------
    max_depth : int
        Deepest level of the tree (1: no recursion).
    min_faces : int
        Nodes with fewer faces are not split.
    min_area : float
        Nodes with less than this fraction of the total area are not split.
    min_contrast : float
        A split whose cut contrast (:func:`cut_contrast`) is below this is rejected.
    eta : float
        Convex-edge factor of the angular distance the contrast is measured with.
    """

    max_depth: int
    min_faces: int
    min_area: float
    min_contrast: float
    eta: float

    def may_split(self, node: Node, total_area: float) -> bool:
        """Apply the rules that need no computation (sets ``node.stop``)."""
        if node.depth >= self.max_depth:
            node.stop = "max_depth"
        elif node.faces < self.min_faces:
            node.stop = "min_faces"
        elif total_area > 0 and node.area / total_area < self.min_area:
            node.stop = "min_area"
        return node.stop is None


#: ``split(work)``: for each (node path, faces of the mesh) of one level, the node's
#: labels (len(faces),) int64, its number of parts and the seconds it took.
SplitLevel = Callable[
    [Sequence[tuple[list[int], np.ndarray]]], Sequence[tuple[np.ndarray, int, float]]
]


@dataclass
class Tree:
    """What :func:`grow_tree` builds.

    Attributes
    ----------
    nodes : list of Node
        Every node, the root (the whole mesh) first.
    leaf_of_face : (n,) int64
        Leaf node id of every face of the mesh.
    level_seconds : list of float
        Wall seconds spent splitting each level (index 0: the root, given).
    """

    nodes: list[Node]
    leaf_of_face: np.ndarray
    level_seconds: list[float]

    @property
    def depth(self) -> int:
        """Depth of the deepest node."""
        return max(n.depth for n in self.nodes)


def grow_tree(
    mesh: trimesh.Trimesh,
    top: np.ndarray,
    split: SplitLevel,
    rules: StopRules,
    adjacency: MeshAdjacency | None = None,
) -> Tree:
    """Build the segment tree of ``mesh`` from its first segmentation ``top``.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The mesh, (n,) faces; contrasts are measured on its dual graph.
    top : (n,) int
        The first segmentation (the root's split), renumbered 0..k-1.
    split : SplitLevel
        Splits the nodes of one level (all of them at once, so the caller may
        run them in parallel); each node's result must depend on its path
        and faces only.
    rules : StopRules
    adjacency : MeshAdjacency, optional
        The mesh's face adjacency, when known (see
        :func:`~meshseg.mesh.geometry.dual_graph`).

    Returns
    -------
    Tree
    """
    total_area = float(mesh.area)
    face_area = mesh.area_faces
    root = Node(0, None, 0, len(mesh.faces), total_area, [])
    nodes = [root]
    leaf_of_face = np.zeros(len(mesh.faces), dtype=np.int64)
    root.k = int(top.max()) + 1
    graph = dual_graph(mesh, adjacency)  # once: node contrasts are measured on the whole mesh
    pairs, angular = graph.pairs, graph.angular(rules.eta)
    cut = top[pairs[:, 0]] != top[pairs[:, 1]]
    root.contrast = round(cut_contrast(angular, cut), 4) if root.k > 1 else None
    frontier = _add_children(nodes, root, np.arange(len(mesh.faces)), top, face_area)
    for node_id, faces in frontier:
        leaf_of_face[faces] = node_id
    level_seconds = [0.0]
    while frontier:
        tick = time.perf_counter()
        todo = [(i, f) for i, f in frontier if rules.may_split(nodes[i], total_area)]
        results = split([(nodes[i].path, f) for i, f in todo])
        next_frontier = []
        for (node_id, faces), (labels, k, seconds) in zip(todo, results, strict=True):
            node = nodes[node_id]
            children = _accept(node, len(mesh.faces), (pairs, angular), faces, labels, k, seconds,
                               rules.min_contrast)  # fmt: skip
            if children is None:
                continue
            for child_id, child_faces in _add_children(nodes, node, faces, children, face_area):
                leaf_of_face[child_faces] = child_id
                next_frontier.append((child_id, child_faces))
        frontier = next_frontier
        level_seconds.append(round(time.perf_counter() - tick, 4))
    return Tree(nodes, leaf_of_face, level_seconds)


def _add_children(
    nodes: list[Node], parent: Node, faces: np.ndarray, labels: np.ndarray, face_area: np.ndarray
) -> list[tuple[int, np.ndarray]]:
    """A child of ``parent`` for every label of ``labels`` (faces: ``faces``); (id, faces) each."""
    made = []
    for part in range(int(labels.max()) + 1):
        child_faces = faces[labels == part]
        if len(child_faces) == 0:
            continue
        child = Node(
            id=len(nodes),
            parent=parent.id,
            depth=parent.depth + 1,
            faces=len(child_faces),
            area=float(face_area[child_faces].sum()),
            path=[*parent.path, len(parent.children)],
        )
        nodes.append(child)
        parent.children.append(child.id)
        made.append((child.id, child_faces))
    return made


def _accept(
    node: Node,
    n_faces: int,
    edges: tuple[np.ndarray, np.ndarray],
    faces: np.ndarray,
    labels: np.ndarray,
    k: int,
    seconds: float,
    min_contrast: float,
) -> np.ndarray | None:
    """The node's split if it passes the rules, else None (and ``node.stop`` set).

    ``edges`` holds the whole mesh's dual-edge pairs (m, 2) and angular
    distances (m,); ``n_faces`` is its face count.
    """
    pairs, angular = edges
    node.seconds = round(seconds, 4)
    node.k = k
    if k <= 1:
        node.stop = "one_part"
        return None
    inside = np.full(n_faces, -1, dtype=np.int64)
    inside[faces] = labels
    a, b = inside[pairs[:, 0]], inside[pairs[:, 1]]
    within = (a >= 0) & (b >= 0)
    node.contrast = round(cut_contrast(angular[within], a[within] != b[within]), 4)
    if not node.contrast >= min_contrast:
        node.stop = "low_contrast"
        return None
    log.debug("node %d: %d faces -> %d parts", node.id, node.faces, k)
    return labels
