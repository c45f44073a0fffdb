"""The tree of a hierarchical run, from its labels per level (no ``bpy`` here).

A hierarchical config (``-c hierarchical``) labels every face at each level of
its tree (``<stem>.level1.seg`` ... and the leaves, ``<stem>.seg``). The
add-on shows the tree as nested collections: a node that splits is a
collection holding its sub-parts, a part that does not split further is its
leaf (one object). A part left whole over several levels is one leaf, not a
chain of collections holding one thing each.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Node:
    """A part that splits: ``level`` and its label at that level; ``leaves`` and ``nodes`` under it.

    The root has level 0 and label 0.
    """

    level: int
    label: int
    leaves: list[int] = field(default_factory=list)
    nodes: list[Node] = field(default_factory=list)

    def all_leaves(self) -> list[int]:
        """Every leaf below this node, in order of their labels."""
        found = list(self.leaves)
        for node in self.nodes:
            found += node.all_leaves()
        return sorted(found)


def part_tree(labels: np.ndarray, levels: np.ndarray) -> Node:
    """The tree of the leaves ``labels`` under the parts of each level.

    Parameters
    ----------
    labels : (f,) int
        The leaf (part) of every face, 0..k-1.
    levels : (d, f) int
        The part of every face at levels 1..d; each level's parts are unions
        of the next level's (a tree), the leaves being the finest.

    Returns
    -------
    Node
        The root; with no levels (a flat run) every part is a leaf of the root.
    """
    labels = np.asarray(labels, dtype=np.int64)
    levels = np.asarray(levels, dtype=np.int64).reshape(-1, len(labels))
    k = int(labels.max()) + 1 if len(labels) else 0
    first = np.full(k, -1, dtype=np.int64)
    first[labels[::-1]] = np.arange(len(labels))[::-1]  # each leaf's first face
    ancestors = levels[:, first] if k else np.zeros((len(levels), 0), dtype=np.int64)
    root = Node(0, 0)
    _split(root, np.arange(k), ancestors, 0)
    return root


def _split(node: Node, leaves: np.ndarray, ancestors: np.ndarray, depth: int) -> None:
    if depth >= len(ancestors):
        node.leaves = sorted(int(leaf) for leaf in leaves)
        return
    groups: dict[int, list[int]] = {}
    for leaf in leaves:
        groups.setdefault(int(ancestors[depth, leaf]), []).append(int(leaf))
    if len(groups) == 1:  # the level does not split this node: look one level further
        _split(node, leaves, ancestors, depth + 1)
        return
    for label, members in sorted(groups.items(), key=lambda item: min(item[1])):
        if len(members) == 1:
            node.leaves.append(members[0])
        else:
            child = Node(depth + 1, label)
            _split(child, np.array(members), ancestors, depth + 1)
            node.nodes.append(child)
    node.leaves.sort()
