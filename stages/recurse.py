"""Recurse stage: hierarchical segmentation by running a sub-pipeline on every segment.

The tree, its stopping rules and its level labels are
:mod:`meshseg.algorithms.hierarchy`; this module holds the stage and the
processes that split one level's segments at once.

The stage holds a sub-pipeline (a list of stages in the YAML, or the path of
another config) that is checked when the config loads. Each segment of the
current labels becomes a mesh of its own (its faces of the full mesh; the
sub-pipeline re-simplifies it when it is large) and is segmented again, down
to ``max_depth`` or until a stopping rule says it is not worth splitting.
Every node gets its own random generator derived from the run's seed and the
node's path in the tree, so the result does not depend on processing order.
"""

from __future__ import annotations

import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict
from typing import Any

import numpy as np
import trimesh

from meshseg.algorithms.hierarchy import StopRules, grow_tree, level_labels
from meshseg.algorithms.katz_tal import ETA
from meshseg.errors import StageError
from meshseg.labels import renumber
from meshseg.parallel import available_cpus, terminate_pool, worker_setup
from meshseg.pipeline.config import PipelineSpec
from meshseg.pipeline.params import Param
from meshseg.pipeline.runner import Pipeline, RunHooks
from meshseg.pipeline.stage import Stage
from meshseg.pipeline.state import State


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
            "segment's average is rejected (meshseg.algorithms.hierarchy.cut_contrast)",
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
        jobs = self._jobs(len(mesh.faces))
        rules = StopRules(self.max_depth, self.min_faces, self.min_area, self.min_contrast,
                          self.eta)  # fmt: skip

        def split(work):
            return _segment_nodes(mesh, self.sub_pipeline, self.sub_spec, base_seed, work, jobs)

        tree = grow_tree(mesh, renumber(state.labels), split, rules, state.adjacency_of(mesh))
        # one labelling per level down to max_depth; below a leaf the leaf itself
        levels = [
            level_labels(tree.leaf_of_face, tree.nodes, d) for d in range(1, self.max_depth + 1)
        ]
        state.labels = renumber(tree.leaf_of_face)
        state.k = int(state.labels.max()) + 1
        nodes = [asdict(n) for n in tree.nodes]
        # the run's outputs: <stem>.tree.json and <stem>.levelN.seg/.ply(/.png); the runner
        # maps the levels to the input's faces and meshseg.outputs writes them with the set
        state.outputs.json("tree", {"nodes": nodes})
        for d, level in enumerate(levels, start=1):
            state.outputs.labels(f"level{d}", level)
        # the stage's own record (faces of state.full_mesh, the checked input)
        store = state.extras.ns("recurse")
        store["tree"] = nodes
        store["base_seed"] = base_seed
        store["leaf_nodes"] = tree.leaf_of_face
        state.notes["depth"] = tree.depth
        state.notes["leaves"] = int(state.labels.max()) + 1
        state.notes["nodes"] = len(tree.nodes)
        # wall seconds spent splitting the segments of each level (index 0: the root)
        state.notes["per_level_seconds"] = tree.level_seconds
        state.notes["n_jobs"] = jobs
        return state

    def _jobs(self, n_faces: int) -> int:
        if self.n_jobs != "auto":
            return int(self.n_jobs)
        return available_cpus() if n_faces >= PARALLEL_MIN_FACES else 1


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
