"""Run a checked pipeline on a mesh: timing, per-component splitting, reports.

The runner is small on purpose. Timing and progress hang on hooks
(:class:`RunHooks`), and the only structural work it does is to split the
working mesh into connected components around each run of per-component
stages, as the paper segments every component separately.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
import trimesh

from meshseg import parallel
from meshseg.algorithms.medoid import medoid, rand_disagreement
from meshseg.algorithms.parts import MergeTree
from meshseg.algorithms.segment_count import exact_count
from meshseg.errors import (
    ConfigError,
    InternalError,
    MeshsegError,
    StageBugError,
    StageError,
)
from meshseg.io.stl import READ_REPAIRS_KEY
from meshseg.labels import renumber
from meshseg.mesh.check import CheckedMesh, check_mesh, restore_labels
from meshseg.mesh.geometry import face_components
from meshseg.mesh.polygons import file_face_labels, file_faces, polygon_unifier
from meshseg.pipeline.config import (
    PipelineSpec,
    StageSpec,
    check_stage_flow,
    config_from_data,
    origin_text,
    whose_bug,
)
from meshseg.pipeline.ensemble import EnsembleSpec
from meshseg.pipeline.memo import BACKGROUND_FULL_FACES, FullMeshMemo
from meshseg.pipeline.overrides import Overrides
from meshseg.pipeline.registry import Registry, default_registry
from meshseg.pipeline.stage import COMPONENT_SCOPE, Stage
from meshseg.pipeline.state import (
    MESH_FORMATS,
    OUTPUT_NAME,
    ComponentInfo,
    LabelledMesh,
    OutputFile,
    Outputs,
    State,
)
from meshseg.resources import check_memory
from meshseg.runtime import blas_thread_counts

log = logging.getLogger("meshseg")

#: Inputs of at least this many faces run the ensemble's first two members side by side when
#: the machine has a CPU to spare (``ensemble.jobs: auto``): a fork and the member's state sent
#: back cost about 10 ms, and at 1282 faces side by side already took 0.093 s against 0.109 s.
SIDE_BY_SIDE_MIN_FACES = 1000


def _target(cls: type) -> str:
    return f"{cls.__module__}:{cls.__qualname__}"


def _entry_of(index: int, stage: Stage) -> StageSpec:
    """The entry of a stage given as an object (its package when the registry knows it)."""
    target = _target(type(stage))
    origin = default_registry.source_of(stage.name)
    package = origin.package if origin.target == target else ""
    return StageSpec(
        stage.name, type(stage), stage.values, f"stages[{index}]", package=package, target=target
    )


def _described(entry: StageSpec) -> str:
    """``stage 'x' (package P, module:Class)``, as much as is known."""
    target = entry.target or _target(entry.cls)
    return f"stage {entry.name!r} ({origin_text(entry.name, entry.package, target)})"


def _exception_text(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _with_context(exc: MeshsegError, where: str) -> MeshsegError:
    """``exc`` with the stage's location (``file:line: stages[i] (name)``) in front, once.

    Stages and the pure functions under them raise plain messages; this is the
    one place a stage's location is added. An error from a nested pipeline
    (``recurse``) already names the inner stage, so it reads outer stage, then
    inner stage, each once. A ConfigError, which names its own file and line,
    is returned unchanged. The class is kept when it takes a single message.
    """
    if isinstance(exc, ConfigError):
        return exc
    try:
        return type(exc)(f"{where}: {exc}")
    except Exception:
        return StageError(f"{where}: {exc}")


def _output_problem(before: dict[str, OutputFile], state: State) -> str | None:
    """What is wrong with the outputs a stage added to ``state.outputs``, or None."""
    if not isinstance(state.outputs, Outputs):
        return f"replaced state.outputs with a {type(state.outputs).__name__}"
    added = [name for name, out in state.outputs.items() if before.get(name) is not out]
    if added and state.component is not None:
        return (
            f"added output {added[0]!r} in a per-component run; only whole-mesh stages "
            "(scope 'mesh') may add outputs"
        )
    n_faces = len(state.full_mesh.faces)
    for name in added:
        output = state.outputs[name]
        if not isinstance(name, str) or not OUTPUT_NAME.fullmatch(name):
            return (
                f"added an output named {name!r}; use letters, digits, '_', '-' and inner "
                "dots (e.g. 'level1', 'notes.txt')"
            )
        if not isinstance(output, OutputFile):
            return f"added output {name!r} as a {type(output).__name__}, not an OutputFile"
        if output.kind == "mesh" and not callable(output.data):
            return (
                f"added mesh output {name!r} as a {type(output.data).__name__}; give a function "
                "make(mesh, labels) -> LabelledMesh (state.outputs.mesh)"
            )
        if output.per_face:
            data = np.asarray(output.data)
            if data.ndim != 1 or len(data) != n_faces or not np.issubdtype(data.dtype, np.integer):
                return (
                    f"added per-face output {name!r} of shape {data.shape} ({data.dtype}); it "
                    f"needs one integer per face of the full mesh ({n_faces}), so add it after "
                    "'project'"
                )
    return None


def stage_rng(seed: int, key: Sequence[int]) -> np.random.Generator:
    """The random generator of one stage run, from the run's seed and a key.

    ``key`` holds the stage index, the component index and, inside a
    recursion, the node path, so a generator never depends on the order in
    which other stages or segments ran.
    """
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=tuple(key)))


class RunHooks:
    """Callbacks around stage runs; override what you need (all do nothing here)."""

    def before_stage(self, index: int, stage: Stage, faces: int) -> None:
        """Called before stage ``index`` runs on a mesh of ``faces`` faces."""

    def after_stage(self, index: int, stage: Stage, faces: int, seconds: float) -> None:
        """Called after stage ``index`` finished (summed over components)."""

    def on_component(self, done: int, total: int) -> None:
        """Called after each connected component of a per-component group."""

    def on_member(self, text: str) -> None:
        """Called as an ensemble starts a member run and when it has kept one (one line)."""


class LoggingHooks(RunHooks):
    """Logs one line per stage: stage, faces in, seconds; and the ensemble's lines."""

    def after_stage(self, index: int, stage: Stage, faces: int, seconds: float) -> None:
        log.info("stage %-10s %9d faces in %8.3f s", stage.name, faces, seconds)

    def on_member(self, text: str) -> None:
        log.info("%s", text)


@dataclass
class Result:
    """What a run returns.

    Attributes
    ----------
    labels : (n_faces,) int64
        Segment of every triangle of the input mesh, numbered 0..k-1 in order
        of each segment's first face. The triangles of a polygon of the file
        share one label; :attr:`file_labels` gives one per face of the file.
    report : dict
        Seed, per-stage seconds, faces and notes (chosen k, affinity curve...).
    mesh : trimesh.Trimesh
        The input mesh.
    state : State
        The final pipeline state (embedding etc. of the last component run).
    outputs : dict of str to OutputFile
        The files stages added to the run's output set (``state.outputs``),
        per-face data already mapped to the input mesh's faces;
        :func:`meshseg.outputs.write_outputs` writes them with the labels.
    """

    labels: np.ndarray
    report: dict[str, Any]
    mesh: trimesh.Trimesh
    state: State = field(repr=False)
    outputs: dict[str, OutputFile] = field(default_factory=dict, repr=False)
    tree: MergeTree | None = field(default=None, repr=False)

    def at(self, count: int, *, quiet: bool = False) -> np.ndarray:
        """The segmentation with ``count`` parts, cut from the run's merge tree at once.

        The tree (:attr:`tree`) holds the merge order of the ``merge`` stage,
        from its over-segmentation down to one part per connected component;
        no stage runs again. Above the run's own count every cut is made of
        its whole (refined) parts; below it, parts split along their pieces.

        Parameters
        ----------
        count : int
            Number of parts. Beyond what the tree holds the nearest cut it has
            is given (its finest or coarsest), and a warning says so (unless
            ``quiet``).

        Returns
        -------
        (n_faces,) int64
            One label per triangle of :attr:`mesh`, numbered 0..count-1 in
            order of each part's first face (:attr:`file_labels` style per file
            face: :func:`meshseg.mesh.polygons.file_face_labels`).

        Raises
        ------
        StageError
            When the run has no merge tree (its pipeline has no ``merge``
            stage, or no stage carried the tree to the full mesh).
        """
        if self.tree is None:
            raise StageError(
                "this run has no merge tree to cut: its pipeline has no 'merge' stage (or a "
                "stage after it did not carry the tree to the full mesh); run a config with "
                "'merge', such as the default, or give the count with --k"
            )
        count = int(count)
        near, which = self.tree.nearest_cut(count)
        if which is not None:
            (log.debug if quiet else log.warning)(
                "the tree holds %d to %d parts; %d asked for, giving its %s cut (%d parts)",
                self.tree.min_count,
                self.tree.n_pieces,
                count,
                which,
                near,
            )
        return renumber(self.tree.labels(near))

    @property
    def k(self) -> int:
        """Number of segments."""
        return int(self.labels.max()) + 1 if len(self.labels) else 0

    @property
    def file_labels(self) -> np.ndarray:
        """One label per face of the file, shape (n_file_faces,) int64: the ``.seg``'s lines.

        Equal to :attr:`labels` unless the file has polygons, whose triangles
        share a label (:mod:`meshseg.mesh.polygons`).
        """
        return file_face_labels(self.mesh, self.labels)


def _start_working_data(state: State, replaced: bool) -> None:
    """Start the later stages' working-mesh data once a stage replaced a large input's mesh.

    See :meth:`~meshseg.pipeline.memo.FullMeshMemo.start_with_working`: it
    then runs in threads beside the stages up to the one that asks for it.
    """
    memo = state.full_mesh_memo
    if (
        replaced
        and state.mesh is not state.full_mesh
        and memo is not None
        and memo.mesh is state.full_mesh
        and len(state.full_mesh.faces) >= BACKGROUND_FULL_FACES
    ):
        memo.start_with_working(state.mesh)


def _restore_outputs(
    mesh: trimesh.Trimesh,
    checked: CheckedMesh,
    outputs: Outputs,
    unify: Callable[[np.ndarray], np.ndarray],
    labels: np.ndarray,
) -> dict[str, OutputFile]:
    """The stages' outputs mapped to the input's faces (``unify``: one label per polygon).

    ``mesh`` outputs are made here, from the input mesh and its final ``labels``.
    """
    restored = {}
    for name, output in outputs.items():
        if output.per_face:
            per_face = restore_labels(mesh, checked, np.asarray(output.data))
            output = OutputFile(output.kind, renumber(unify(per_face)))
        elif output.kind == "mesh":
            output = OutputFile("mesh", _made_mesh(name, output.data, mesh, labels))
        restored[name] = output
    return restored


def _made_mesh(name: str, make: Any, mesh: trimesh.Trimesh, labels: np.ndarray) -> LabelledMesh:
    """Call a ``mesh`` output's function and check what it made."""
    made = make(mesh, labels)
    if not isinstance(made, LabelledMesh):
        raise StageError(
            f"mesh output {name!r} made a {type(made).__name__}; its function must return a "
            "meshseg.pipeline.state.LabelledMesh"
        )
    faces, face_labels = np.asarray(made.faces), np.asarray(made.labels)
    n_vertices = len(np.asarray(made.vertices))
    bad = [f for f in made.formats if f not in MESH_FORMATS]
    shaped = faces.ndim == 2 and faces.shape[1:] == (3,) and face_labels.shape == (len(faces),)
    if shaped and len(faces) and (faces.min() < 0 or faces.max() >= n_vertices):
        raise StageError(
            f"mesh output {name!r}: its faces index vertices outside 0..{n_vertices - 1}"
        )
    if not shaped or bad:
        raise StageError(
            f"mesh output {name!r}: needs (f, 3) faces, one label per face and formats of "
            f"{', '.join(MESH_FORMATS)}; got faces {faces.shape}, labels {face_labels.shape}, "
            f"formats {made.formats}"
        )
    return made


def _built(entry: StageSpec) -> Stage:
    """The stage of a checked entry; its constructor's failure named as the entry's."""
    try:
        return entry.build()
    except MeshsegError as exc:
        error = _with_context(exc, entry.location())
        if error is exc:
            raise
        raise error from exc
    except Exception as exc:
        log.debug("building %s failed", entry.location(), exc_info=True)
        raise StageBugError(
            f"{entry.location(name=False)}: {_described(entry)} failed to build: "
            f"{_exception_text(exc)}; {whose_bug(entry.package)}"
        ) from exc


class Pipeline:
    """An ordered, checked list of stages with a seed.

    Parameters
    ----------
    stages : sequence of Stage
        Stage instances in run order.
    seed : int
        Controls every random choice of the run.
    spec : PipelineSpec, optional
        The config the stages were built from (kept for the run report).

    Raises
    ------
    ConfigError
        When a stage requires a field no earlier stage provides.
    """

    def __init__(
        self, stages: Sequence[Stage], seed: int = 0, spec: PipelineSpec | None = None
    ) -> None:
        self.stages = list(stages)
        self.seed = int(seed)
        self.spec = spec
        #: The config's ensemble block (:mod:`meshseg.pipeline.ensemble`), when it has one
        self.ensemble = (
            spec.ensemble if spec is not None and len(spec.stages) == len(self.stages) else None
        )
        self._member_stages: list[list[Stage]] | None = None
        if spec is None or len(spec.stages) != len(self.stages):
            self.entries = [_entry_of(i, s) for i, s in enumerate(self.stages)]
        else:
            self.entries = list(spec.stages)
        if spec is None:
            check_stage_flow(self.entries)

    @classmethod
    def from_spec(cls, spec: PipelineSpec) -> Pipeline:
        """Build the stages of a checked config.

        Raises
        ------
        StageBugError
            When a stage's constructor fails with an exception that is not a
            :class:`~meshseg.MeshsegError` (a bug in that stage).
        """
        pipeline = cls([_built(entry) for entry in spec.stages], seed=spec.seed, spec=spec)
        if pipeline.ensemble is not None and len(pipeline.ensemble.values) > 1:
            pipeline._members()  # every member's stage is built (and fails) now, not mid-run
        return pipeline

    @classmethod
    def from_dict(
        cls,
        data: dict[str, Any],
        overrides: Overrides = (),
        registry: Registry | None = None,
        *,
        allow_code: bool = False,
    ) -> Pipeline:
        """Check and build a config given as a dict.

        See :func:`meshseg.pipeline.config.config_from_data`.

        ``allow_code`` lets ``module:Class`` stage references be imported.
        """
        return cls.from_spec(
            config_from_data(data, None, "<python>", overrides, registry, allow_code=allow_code)
        )

    def run(
        self,
        mesh: trimesh.Trimesh,
        hooks: RunHooks | None = None,
        seed_key: Sequence[int] = (),
        source: str = "<mesh>",
    ) -> Result:
        """Run every stage on ``mesh``.

        The mesh first passes :func:`meshseg.mesh.check.check_mesh`: the
        stages see its proper faces, consistently oriented, and the faces set
        aside take the label of their nearest face. With a fixed number of
        segments (:meth:`segment_count`) the result has exactly that many
        (:func:`meshseg.algorithms.segment_count.exact_count`).

        Parameters
        ----------
        mesh : trimesh.Trimesh
            The full mesh; the returned labels refer to its faces.
        hooks : RunHooks, optional
            Progress and timing callbacks (default: one log line per stage).
        seed_key : sequence of int
            Extra key mixed into every stage's generator (used by recursion).
        source : str
            Name of the mesh in messages (usually its file).
        """
        hooks = hooks or LoggingHooks()
        start = time.perf_counter()
        checked = check_mesh(mesh, source)
        checked.report["seconds"] = round(time.perf_counter() - start, 4)
        read = list(getattr(mesh, "metadata", {}).get(READ_REPAIRS_KEY, []))
        if read:  # what the reader repaired comes first (an STL's missing endsolid, say)
            checked.report["repairs"] = [*read, *checked.report["repairs"]]
        work = checked.mesh
        target = self.segment_count()
        if target is not None and target > len(work.faces):
            usable = len(work.faces)
            aside = (
                "" if usable == len(mesh.faces) else f" ({usable} after the check set some aside)"
            )
            raise StageError(
                f"{source}: {target} segments asked for, but the mesh has {len(mesh.faces)} "
                f"faces{aside}; give --k {usable} or fewer"
            )
        state = State(
            mesh=work,
            full_mesh=work,
            rng=stage_rng(self.seed, (*seed_key, 0)),
            full_mesh_memo=FullMeshMemo(work, checked.adjacency),  # the check's, handed on
        )
        for stage in self.stages:  # full-mesh data an earlier stage may compute while it waits
            for name, compute in stage.full_mesh_needs().items():
                state.full_mesh_memo.want(name, compute)
            for name, compute in stage.working_mesh_needs().items():
                state.full_mesh_memo.want_with_working(name, compute)
        records: list[dict[str, Any]] = []
        ensemble: dict[str, Any] | None = None  # the ensemble's notes, when it ran
        try:
            if self.ensemble is not None and self.ensemble.active(len(work.faces)):
                state, ensemble = self._run_ensemble(state, hooks, records, seed_key)
                state = self._run_stages(
                    state, hooks, records, seed_key, start=self.ensemble.through + 1
                )
            else:
                state = self._run_stages(state, hooks, records, seed_key)
        except InternalError as exc:
            if getattr(exc, "named", False):  # a nested run named its mesh already
                raise
            error = InternalError(
                f"{source}: meshseg failed a check of its own: {exc}; this is a bug in meshseg, "
                "not in the mesh or the config: please report it with this mesh"
            )
            error.named = True
            raise error from exc
        if state.labels is None or len(state.labels) != len(work.faces):
            got = "no labels" if state.labels is None else f"{len(state.labels)} labels"
            raise StageError(
                f"the pipeline finished with {got} for a mesh of {len(work.faces)} faces; "
                "the last stage must provide one label per face of the input mesh"
            )
        labels = state.labels
        if target is not None:
            labels = exact_count(work, labels, target)
        labels = restore_labels(mesh, checked, labels)
        unify = polygon_unifier(mesh, checked.shift)  # one label per polygon of the file
        labels = renumber(unify(labels))
        tree = None
        if state.tree is not None and len(state.tree.pieces) == len(work.faces):
            pieces = restore_labels(mesh, checked, state.tree.pieces)
            pieces = unify(pieces)
            tree = MergeTree(pieces, state.tree.merges, state.tree.scores)
        outputs = _restore_outputs(mesh, checked, state.outputs, unify, labels)
        state.full_mesh_memo.clear()  # the run is over: free the full-mesh data
        report = {
            "seed": self.seed,
            "n_faces": len(mesh.faces),
            **({"file_faces": int(face[-1]) + 1} if (face := file_faces(mesh)) is not None else {}),
            "k": int(labels.max()) + 1 if len(labels) else 0,
            "input": checked.report,
            "stages": records,
            "seconds": round(time.perf_counter() - start, 4),
        }
        if ensemble is not None:
            report["ensemble"] = ensemble
        if self.spec is not None:
            report["config"] = self.spec.data
            report["config_source"] = self.spec.source
        return Result(
            labels=labels, report=report, mesh=mesh, state=state, outputs=outputs, tree=tree
        )

    def _run_stages(
        self,
        state: State,
        hooks: RunHooks,
        records: list[dict[str, Any]],
        seed_key: Sequence[int],
        stages: Sequence[Stage] | None = None,
        start: int = 0,
        stop: int | None = None,
    ) -> State:
        """Stages ``start`` to ``stop``; consecutive per-component stages run per component.

        ``stages`` is :attr:`stages`, or an ensemble member's copy of it.
        """
        stages = self.stages if stages is None else stages
        stop = len(stages) if stop is None else stop
        i = start
        while i < stop:
            if stages[i].scope == COMPONENT_SCOPE:
                j = i
                while j < stop and stages[j].scope == COMPONENT_SCOPE:
                    j += 1
                state = self._run_components(state, i, j, hooks, records, seed_key, stages)
                i = j
            else:
                state = self._run_one(state, i, hooks, records, seed_key, stages)
                i += 1
        return state

    def _members(self) -> list[list[Stage]]:
        """The stages of every ensemble member: :attr:`stages` with the varied stage rebuilt."""
        spec = self.ensemble
        if self._member_stages is None:
            assert spec is not None and self.spec is not None
            entry = self.spec.stages[spec.index]
            members = []
            for value in spec.values:
                stages = list(self.stages)
                stages[spec.index] = _built(
                    dataclasses.replace(entry, values={**entry.values, spec.param: value})
                )
                members.append(stages)
            self._member_stages = members
        return self._member_stages

    def _run_ensemble(
        self,
        state: State,
        hooks: RunHooks,
        records: list[dict[str, Any]],
        seed_key: Sequence[int],
    ) -> tuple[State, dict[str, Any]]:
        """Run every member through ``ensemble.through``; the medoid member's state and the notes.

        A member is the run ``--set vary=value`` gives. Where the varied stage
        replaces the mesh and leaves it as it was (a decimation target above
        the input's faces), the member is the same as an earlier one that did
        too, and is not run again; it still counts in the medoid.
        """
        spec = self.ensemble
        assert spec is not None
        work = state.mesh
        split = (
            self.stages[spec.index].replaces_mesh
            and self.stages[spec.index].scope != COMPONENT_SCOPE
        )
        member_stages = self._members()
        members: list[State] = []
        shown: list[dict[str, Any]] = []
        untouched: int | None = None
        began = time.perf_counter()

        def prepare(m: int) -> _Prepared:
            """Member ``m`` through the varied stage; whether it is an earlier member again."""
            nonlocal untouched
            hooks.on_member(
                f"ensemble: run {m + 1} of {len(spec.values)}, {spec.vary}={spec.values[m]}"
            )
            tick = time.perf_counter()
            member = State(
                mesh=work, full_mesh=work, rng=state.rng, full_mesh_memo=state.full_mesh_memo
            )
            own: list[dict[str, Any]] = []
            same_as = None
            if split:
                member = self._run_stages(
                    member, hooks, own, seed_key, member_stages[m], 0, spec.index + 1
                )
                if member.mesh is work:  # the varied stage left the input as it was
                    if untouched is None:
                        untouched = m
                    else:
                        same_as = untouched
            return _Prepared(member, own, same_as, time.perf_counter() - tick)

        def finish(m: int, member: State, own: list[dict[str, Any]], run_hooks: RunHooks) -> State:
            """The rest of member ``m``'s stages, through ``ensemble.through``."""
            start = spec.index + 1 if split else 0
            return self._run_stages(
                member, run_hooks, own, seed_key, member_stages[m], start, spec.through + 1
            )

        def keep(
            m: int, member: State, own: list[dict[str, Any]], same_as: int | None, seconds: float
        ) -> None:
            if member.labels is None or len(member.labels) != len(work.faces):
                raise StageError(
                    f"{self.entries[spec.through].location()}: the ensemble's members end at "
                    f"this stage (ensemble.through) without one label per face of the input "
                    "mesh; end them at the stage that carries the labels back, such as 'project'"
                )
            for record in own:
                record["member"] = m
            records.extend(own)
            members.append(member)
            parts = int(member.labels.max()) + 1 if len(member.labels) else 0
            shown.append(
                {"value": spec.values[m], "parts": parts, "seconds": round(seconds, 4)}
                | ({"same_as": same_as} if same_as is not None else {})
            )
            log.info(
                "ensemble member %d/%d (%s=%s): %d parts in %.2f s%s",
                m + 1,
                len(spec.values),
                spec.vary,
                spec.values[m],
                parts,
                seconds,
                f" (the same run as member {same_as + 1})" if same_as is not None else "",
            )

        def complete(m: int, ready: _Prepared) -> None:
            """Member ``m`` after :func:`prepare`: its other stages here, or the earlier run."""
            if ready.same_as is not None:
                keep(m, members[ready.same_as], ready.own, ready.same_as, ready.seconds)
            else:
                tick = time.perf_counter()
                member = finish(m, ready.member, ready.own, hooks)
                keep(m, member, ready.own, None, ready.seconds + time.perf_counter() - tick)

        def side_by_side(first: _Prepared, second: _Prepared) -> bool:
            """Members 1 and 2, the second in a forked child; False if it could not start."""
            try:
                wait = parallel.in_child(
                    _member_in_child, finish, second.member, second.own, name="meshseg-member"
                )
            except parallel.WorkersUnavailable as exc:
                log.info("ensemble: member 2 runs after member 1 (%s)", exc)
                return False
            hooks.on_member("ensemble: runs 1 and 2 side by side")
            tick = time.perf_counter()
            try:
                with parallel.cpus_lent(1):  # the child has the other one
                    member = finish(0, first.member, first.own, hooks)
                keep(0, member, first.own, None, first.seconds + time.perf_counter() - tick)
            except BaseException:  # an error or Ctrl-C here: the child is not waited for
                wait.stop()
                raise
            try:
                member, own = _member_from_child(wait(), work, state)
            except parallel.ResultNotSent as exc:  # a stage left something unpicklable
                log.info("ensemble: member 2 runs again here, its state did not pickle: %s", exc)
                complete(1, second)
                return False
            for record in own[len(second.own) :]:  # the child's stages, shown now
                index = record["index"]
                hooks.after_stage(
                    index, member_stages[1][index], record["faces_in"], record["seconds"]
                )
            keep(1, member, own, None, second.seconds + time.perf_counter() - tick)
            return True

        m = 0
        ran_side_by_side = False
        if self._members_side_by_side(spec, work):
            # The first two members always run: the second beside the first, unless it is
            # the first again (a target above the input's faces).
            prepared = [prepare(0), prepare(1)]
            if prepared[1].same_as is None:
                ran_side_by_side = side_by_side(*prepared)
            for j in range(len(members), 2):  # in turn, where they did not run side by side
                complete(j, prepared[j])
            m = 2
        while m < len(spec.values):
            if m == 2 and rand_disagreement(members[0].labels, members[1].labels) <= spec.agree:
                hooks.on_member(
                    f"ensemble: runs 1 and 2 agree within 1-RI {spec.agree}; "
                    f"the other {len(spec.values) - 2} not run"
                )
                break
            complete(m, prepare(m))
            m += 1
        tick = time.perf_counter()
        chosen, table = medoid([member.labels for member in members])  # two: the first
        for m, row in enumerate(shown):
            row["disagreement"] = round(float(table[m].sum() / max(len(members) - 1, 1)), 6)
        value = spec.values[chosen]
        notes = {
            "vary": spec.vary,
            "chosen": chosen,
            "value": value,
            "members": shown,
            # the members' wall time: their stage records overlap when two ran side by side
            "seconds": round(time.perf_counter() - began, 4),
            "side_by_side": ran_side_by_side,
        }
        if len(members) < len(spec.values):
            notes["not_run"] = list(spec.values[len(members) :])
        hooks.on_member(
            f"ensemble: kept run {chosen + 1} ({spec.vary}={value}), mean 1-RI "
            f"{shown[chosen]['disagreement']:.3f} to the others"
        )
        records.append(
            {
                "index": spec.through,
                "stage": "ensemble",
                "faces_in": len(work.faces),
                "seconds": round(time.perf_counter() - tick, 4),
                "notes": notes,
            }
        )
        return members[chosen], notes

    def _members_side_by_side(self, spec: EnsembleSpec, work: trimesh.Trimesh) -> bool:
        """Whether the first two members run at once (``ensemble.jobs``; with ``auto``, see
        :func:`meshseg.parallel.default_n_jobs`: not inside a worker process, nor on one CPU,
        nor for inputs under ``SIDE_BY_SIDE_MIN_FACES`` faces; and only while BLAS runs one
        thread, as :func:`meshseg.runtime.run_blas_threads` has it)."""
        if spec.jobs is None:
            if parallel.default_n_jobs(len(work.faces), SIDE_BY_SIDE_MIN_FACES) < 2:
                return False
            # Only where BLAS runs one thread (meshseg.segment, the command line): two members
            # with a thread per core each would fight for the cores (0.29 s in turn against
            # 0.59 s side by side at 1000 working faces), and another count could change labels.
            return max(blas_thread_counts().values(), default=1) <= 1
        return spec.jobs > 1 and parallel.can_fork()

    def segment_count(self) -> int | None:
        """The fixed number of segments the pipeline promises, or None when chosen automatically.

        That is the value of the last stage that names a ``segment_count_param``
        (``embed.k``, or ``merge.k`` when the pipeline merges), when it is a
        number and no later stage provides ``k`` (a ``recurse`` stage splits
        the segments again).
        """
        target = None
        for stage in self.stages:
            param = getattr(type(stage), "segment_count_param", None)
            if param:
                value = stage.values.get(param)
                target = value if isinstance(value, int) and not isinstance(value, bool) else None
            elif "k" in stage.provides:
                target = None
        return target

    def _call(self, index: int, stage: Stage, state: State) -> State:
        """Run one stage and hold it to its contract.

        A :class:`MeshsegError` gets the stage's position (and config line) in
        front, once (see :func:`_with_context`); any other exception,
        a result that is not a State, or a declared ``provides`` field left
        empty becomes a :class:`StageBugError` naming the stage, its package
        and ``module:Class``, and saying whose bug it is (with ``-v`` the
        traceback is logged).
        """
        entry = self.entries[index]
        where = entry.location()
        here = entry.location(name=False)
        before = dict(state.outputs)
        try:
            cost = type(stage).cost(stage.values, len(state.mesh.faces))
            if cost.peak_bytes:  # refused before it allocates, with the stage's own words
                check_memory(cost.peak_bytes, cost.what or f"{stage.name!r}", cost.advice)
            result = stage.run(state)
        except InternalError as exc:
            raise InternalError(f"{exc} (in {_described(entry)})") from exc
        except MeshsegError as exc:
            error = _with_context(exc, where)
            if error is exc:
                raise
            raise error from exc
        except MemoryError as exc:
            raise StageError(
                f"{where} ran out of memory on {len(state.mesh.faces)} "
                "faces; add or lower a 'simplify' stage before it"
            ) from exc
        except Exception as exc:
            log.debug("%s raised", where, exc_info=True)
            raise StageBugError(
                f"{here}: {_described(entry)} raised {_exception_text(exc)}; "
                f"{whose_bug(entry.package)}"
            ) from exc
        if not isinstance(result, State):
            raise StageBugError(
                f"{here}: {_described(entry)} returned {type(result).__name__} from run(), "
                f"not a State; {whose_bug(entry.package)}"
            )
        missing = [name for name in type(stage).provides if not result.filled(name)]
        if missing:
            raise StageBugError(
                f"{here}: {_described(entry)} declares that it provides "
                f"{', '.join(map(repr, missing))} but left "
                f"{'it' if len(missing) == 1 else 'them'} empty; {whose_bug(entry.package)}"
            )
        problem = _output_problem(before, result)
        if problem:
            raise StageBugError(
                f"{here}: {_described(entry)} {problem}; {whose_bug(entry.package)}"
            )
        return result

    def _run_one(
        self,
        state: State,
        index: int,
        hooks: RunHooks,
        records: list[dict[str, Any]],
        seed_key: Sequence[int],
        stages: Sequence[Stage],
    ) -> State:
        stage = stages[index]
        faces = len(state.mesh.faces)
        state.rng = stage_rng(self.seed, (*seed_key, index))
        state.notes = {}
        hooks.before_stage(index, stage, faces)
        tick = time.perf_counter()
        working = state.mesh
        state = self._call(index, stage, state)
        seconds = time.perf_counter() - tick
        _start_working_data(state, replaced=state.mesh is not working)
        hooks.after_stage(index, stage, faces, seconds)
        records.append(
            {
                "index": index,
                "stage": stage.name,
                "faces_in": faces,
                "seconds": round(seconds, 4),
                "notes": state.notes,
            }
        )
        state.notes = {}
        return state

    def _run_components(
        self,
        state: State,
        first: int,
        stop: int,
        hooks: RunHooks,
        records: list[dict[str, Any]],
        seed_key: Sequence[int],
        stages: Sequence[Stage],
    ) -> State:
        mesh = state.mesh
        comp = face_components(mesh, state.adjacency_of(mesh))
        count = int(comp.max()) + 1 if len(comp) else 0
        areas = np.bincount(comp, weights=mesh.area_faces, minlength=count)
        total_area = areas.sum()
        fractions = areas / total_area if total_area > 0 else np.full(count, 1.0 / max(count, 1))
        seconds = np.zeros(stop - first)
        notes: list[list[dict[str, Any]]] = [[] for _ in range(stop - first)]
        labels = np.zeros(len(mesh.faces), dtype=np.int64)
        offset = 0
        last = state
        faces_total = len(mesh.faces)
        for index in range(first, stop):
            hooks.before_stage(index, stages[index], faces_total)
        for c in range(count):
            faces = np.flatnonzero(comp == c)
            sub_mesh = mesh if count == 1 else mesh.submesh([faces], append=True)
            sub = State(
                mesh=sub_mesh,
                full_mesh=state.full_mesh,
                rng=state.rng,
                component=ComponentInfo(c, count, fractions, faces),
                extras=state.extras,
                full_mesh_memo=state.full_mesh_memo,
            )
            for index in range(first, stop):
                stage = stages[index]
                sub.rng = stage_rng(self.seed, (*seed_key, index, c))
                sub.notes = {}
                tick = time.perf_counter()
                sub = self._call(index, stage, sub)
                seconds[index - first] += time.perf_counter() - tick
                notes[index - first].append(sub.notes)
            if sub.labels is None:
                raise StageError(
                    f"{self.entries[stop - 1].location()}: ended a per-component run without labels"
                )
            labels[faces] = renumber(sub.labels) + offset
            offset += int(sub.labels.max()) + 1 if len(sub.labels) else 0
            last = sub
            hooks.on_component(c + 1, count)
        for index in range(first, stop):
            stage = stages[index]
            hooks.after_stage(index, stage, faces_total, float(seconds[index - first]))
            stage_notes = notes[index - first]
            records.append(
                {
                    "index": index,
                    "stage": stage.name,
                    "faces_in": faces_total,
                    "seconds": round(float(seconds[index - first]), 4),
                    "components": count,
                    "notes": stage_notes[0] if count == 1 else {"components": stage_notes},
                }
            )
        state.labels = labels
        state.k = offset
        state.component = None
        state.embedding = last.embedding if count == 1 else None
        state.eigenvalues = last.eigenvalues if count == 1 else None
        state.seeds = last.seeds if count == 1 else None
        return state


class _Prepared(NamedTuple):
    """An ensemble member run through its varied stage (``Pipeline._run_ensemble``)."""

    member: State
    own: list[dict[str, Any]]  # its stage records so far
    same_as: int | None  # the earlier member it is again (the input left as it was)
    seconds: float


def _member_in_child(
    finish: Callable[[int, State, list[dict[str, Any]], RunHooks], State],
    member: State,
    own: list[dict[str, Any]],
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Ensemble member 2's remaining stages, in a forked child; what the parent needs back.

    The child's stages report nothing on the terminal (the parent shows their lines when
    they are back). The full mesh and its memo stay behind: the parent has them.
    """
    member = finish(1, member, own, RunHooks())
    fields = {
        f.name: getattr(member, f.name)
        for f in dataclasses.fields(member)
        if f.name not in ("full_mesh", "full_mesh_memo", "rng", "mesh")
    }
    fields["mesh"] = None if member.mesh is member.full_mesh else member.mesh
    return fields, own


def _member_from_child(
    answer: tuple[dict[str, Any], list[dict[str, Any]]], work: trimesh.Trimesh, state: State
) -> tuple[State, list[dict[str, Any]]]:
    """The member state :func:`_member_in_child` sent, on this process's full mesh."""
    fields, own = answer
    mesh = fields.pop("mesh")
    member = State(
        mesh=work if mesh is None else mesh,
        full_mesh=work,
        rng=state.rng,
        full_mesh_memo=state.full_mesh_memo,
        **fields,
    )
    return member, own
