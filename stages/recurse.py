"""Recurse stage: hierarchical segmentation by running a sub-pipeline on every segment.

The stage holds a sub-pipeline (a list of stages in the YAML, or the path of
another config) that is checked when the config loads. Each segment of the
current labels becomes a mesh of its own (its faces of the full mesh; the
sub-pipeline re-simplifies it when it is large) and is segmented again, down
to ``max_depth`` or until a stopping rule says it is not worth splitting.
Every node gets its own random generator derived from the run's seed and the
node's path in the tree, so the result does not depend on processing order.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import trimesh

from meshseg.algorithms.katz_tal import ETA
from meshseg.errors import StageError
from meshseg.mesh.geometry import dual_graph
from meshseg.parallel import available_cpus, terminate_pool, worker_setup
from meshseg.pipeline.config import PipelineSpec
from meshseg.pipeline.params import Param
from meshseg.pipeline.runner import Pipeline, RunHooks, renumber
from meshseg.pipeline.stage import Stage
from meshseg.pipeline.state import State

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


class RecurseStage(Stage):
    """Split every segment again with a sub-pipeline, building a segment tree."""

    requires = ("labels",)
    provides = ("labels", "k")
    nested_pipelines = ("stages",)
    params = {
        "max_depth": Param(int, 2, "deepest level of the tree (1 = no recursion)", low=1, high=10),
        "min_faces": Param(
            int, 200, "segments with fewer faces (of the full mesh) are not split", low=2
        ),
        "min_area": Param(
            float,
            0.01,
            "segments with less than this fraction of the total area are not split",
            low=0.0,
            high=1.0,
        ),
        "min_contrast": Param(
            float,
            1.5,
            "a split whose cut crosses creases less than this many times sharper than the "
            "segment's average is rejected (see cut_contrast)",
            low=0.0,
        ),
        "eta": Param(
            float, ETA, "convex-edge factor used to measure cut contrast", low=0.0, high=1.0
        ),
        "n_jobs": Param(
            int,
            "auto",
            "processes that split the segments of one level at once ('auto': one per CPU "
            "when the mesh has 50k faces or more)",
            low=1,
            high=64,
            literals=("auto",),
        ),
    }

    def __init__(self, stages: PipelineSpec | None = None, **values: Any) -> None:
        super().__init__(**values)
        if stages is None:
            raise StageError("recurse needs a sub-pipeline in its 'stages' parameter")
        self.sub_spec = stages
        self.sub_pipeline = Pipeline.from_spec(stages)

    def run(self, state: State) -> State:
        mesh = state.mesh
        if len(state.labels) != len(mesh.faces):
            raise StageError("recurse needs labels on the full mesh; put it after 'project'")
        base_seed = int(state.rng.integers(2**62))
        total_area = float(mesh.area)
        face_area = mesh.area_faces
        root = Node(0, None, 0, len(mesh.faces), total_area, [])
        nodes = [root]
        leaf_of_face = np.zeros(len(mesh.faces), dtype=np.int64)
        top = renumber(state.labels)
        root.k = int(top.max()) + 1
        graph = dual_graph(mesh)  # once: node contrasts are measured on the full mesh
        pairs, angular = graph.pairs, graph.angular(self.eta)
        cut = top[pairs[:, 0]] != top[pairs[:, 1]]
        root.contrast = round(cut_contrast(angular, cut), 4) if root.k > 1 else None
        frontier = self._add_children(nodes, root, np.arange(len(mesh.faces)), top, face_area)
        for node_id, faces in frontier:
            leaf_of_face[faces] = node_id
        jobs = self._jobs(len(mesh.faces))
        level_seconds = [0.0]
        while frontier:
            tick = time.perf_counter()
            todo = [(i, f) for i, f in frontier if self._may_split(nodes[i], total_area)]
            results = _segment_nodes(
                mesh,
                self.sub_pipeline,
                self.sub_spec,
                base_seed,
                [(nodes[i].path, f) for i, f in todo],
                jobs,
            )
            next_frontier = []
            for (node_id, faces), (labels, k, seconds) in zip(todo, results, strict=True):
                node = nodes[node_id]
                children = self._accept(node, mesh, (pairs, angular), faces, labels, k, seconds)
                if children is None:
                    continue
                for child_id, child_faces in self._add_children(
                    nodes, node, faces, children, face_area
                ):
                    leaf_of_face[child_faces] = child_id
                    next_frontier.append((child_id, child_faces))
            frontier = next_frontier
            level_seconds.append(round(time.perf_counter() - tick, 4))
        depth = max(n.depth for n in nodes)
        # one labelling per level down to max_depth; below a leaf the leaf itself
        levels = [level_labels(leaf_of_face, nodes, d) for d in range(1, self.max_depth + 1)]
        state.labels = renumber(leaf_of_face)
        state.k = int(state.labels.max()) + 1
        tree = [asdict(n) for n in nodes]
        # the run's outputs: <stem>.tree.json and <stem>.levelN.seg/.ply(/.png); the runner
        # maps the levels to the input's faces and meshseg.outputs writes them with the set
        state.outputs.json("tree", {"nodes": tree})
        for d, level in enumerate(levels, start=1):
            state.outputs.labels(f"level{d}", level)
        # the stage's own record (faces of state.full_mesh, the checked input)
        store = state.extras.ns("recurse")
        store["tree"] = tree
        store["base_seed"] = base_seed
        store["leaf_nodes"] = leaf_of_face
        state.notes["depth"] = depth
        state.notes["leaves"] = int(state.labels.max()) + 1
        state.notes["nodes"] = len(nodes)
        # wall seconds spent splitting the segments of each level (index 0: the root)
        state.notes["per_level_seconds"] = level_seconds
        state.notes["n_jobs"] = jobs
        return state

    @staticmethod
    def _add_children(
        nodes: list[Node], parent: Node, faces: np.ndarray, labels: np.ndarray, face_area
    ) -> list[tuple[int, np.ndarray]]:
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

    def _jobs(self, n_faces: int) -> int:
        if self.n_jobs != "auto":
            return int(self.n_jobs)
        return available_cpus() if n_faces >= PARALLEL_MIN_FACES else 1

    def _may_split(self, node: Node, total_area: float) -> bool:
        """Apply the stopping rules that need no computation (sets ``node.stop``)."""
        if node.depth >= self.max_depth:
            node.stop = "max_depth"
        elif node.faces < self.min_faces:
            node.stop = "min_faces"
        elif total_area > 0 and node.area / total_area < self.min_area:
            node.stop = "min_area"
        return node.stop is None

    def _accept(
        self,
        node: Node,
        mesh: trimesh.Trimesh,
        edges: tuple[np.ndarray, np.ndarray],
        faces: np.ndarray,
        labels: np.ndarray,
        k: int,
        seconds: float,
    ) -> np.ndarray | None:
        """The node's split if it passes the rules, else None (and ``node.stop`` set).

        ``edges`` holds the full mesh's dual-edge pairs (m, 2) and angular distances (m,).
        """
        pairs, angular = edges
        node.seconds = round(seconds, 4)
        node.k = k
        if k <= 1:
            node.stop = "one_part"
            return None
        inside = np.full(len(mesh.faces), -1, dtype=np.int64)
        inside[faces] = labels
        a, b = inside[pairs[:, 0]], inside[pairs[:, 1]]
        within = (a >= 0) & (b >= 0)
        node.contrast = round(cut_contrast(angular[within], a[within] != b[within]), 4)
        if not node.contrast >= self.min_contrast:
            node.stop = "low_contrast"
            return None
        log.debug("node %d: %d faces -> %d parts", node.id, node.faces, k)
        return labels


#: Below this many faces the segments of a level are split in this process.
PARALLEL_MIN_FACES = 50_000

# What forked workers read: set just before the pool forks, so nothing big is pickled.
_FORKED: dict[str, Any] = {}


def segment_node(
    mesh: trimesh.Trimesh,
    pipeline: Pipeline,
    spec: PipelineSpec,
    base_seed: int,
    path: list[int],
    faces: np.ndarray,
) -> tuple[np.ndarray, int, float]:
    """Run the sub-pipeline on one segment (its faces of ``mesh``) as a mesh of its own.

    The generator comes from ``base_seed`` and the node's ``path`` only, so the
    result is the same whichever process runs it, and in whatever order.

    Returns
    -------
    labels : (len(faces),) int64
    k : int
    seconds : float
    """
    tick = time.perf_counter()
    sub_mesh = mesh.submesh([faces], append=True)
    run = Pipeline(pipeline.stages, seed=base_seed, spec=spec)
    result = run.run(sub_mesh, hooks=RunHooks(), seed_key=tuple(path))
    return result.labels, result.k, time.perf_counter() - tick


def _forked_segment(path: list[int], faces: np.ndarray) -> tuple[np.ndarray, int, float]:
    f = _FORKED
    return segment_node(f["mesh"], f["pipeline"], f["spec"], f["seed"], path, faces)


def _segment_nodes(mesh, pipeline, spec, base_seed, work, jobs: int):
    """:func:`segment_node` for every (path, faces) in ``work``, in up to ``jobs`` processes."""
    can_fork = "fork" in multiprocessing.get_all_start_methods()
    if jobs <= 1 or len(work) <= 1 or not can_fork or multiprocessing.current_process().daemon:
        return [segment_node(mesh, pipeline, spec, base_seed, p, f) for p, f in work]
    _FORKED.update(mesh=mesh, pipeline=pipeline, spec=spec, seed=base_seed)
    try:
        pool = ProcessPoolExecutor(
            max_workers=min(jobs, len(work)),
            mp_context=multiprocessing.get_context("fork"),
            initializer=worker_setup,  # workers die with this process
            initargs=(os.getpid(),),
        )
        try:
            futures = [pool.submit(_forked_segment, p, f) for p, f in work]
            results = [future.result() for future in futures]
        except BaseException:  # a failure, Ctrl-C, SIGTERM: stop the workers, running ones too
            terminate_pool(pool)
            raise
        pool.shutdown()
        return results
    finally:
        _FORKED.clear()
