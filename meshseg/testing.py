"""Helpers for unit tests of stages, meant for plugin authors.

:func:`run_stage` runs one stage on a mesh and returns the state it left::

    from meshseg.testing import run_stage
    from my_package.stages import SmoothLabels

    def test_smoothing_keeps_one_label_per_face(mesh):
        state = run_stage(SmoothLabels, mesh, rounds=3)
        assert len(state.labels) == len(mesh.faces)

The state fields the stage requires and the test does not give are filled by
running the stages of the default pipeline that come before, in order, on the
same mesh (``labels``, for example, by ``distance``, ``affinity``, ``embed``,
``seed`` and ``kmeans``). Nothing is simplified: the stages see the mesh as
given, without the input check of a full run.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np
import trimesh

from meshseg.api import config_path
from meshseg.errors import StageBugError
from meshseg.mesh.geometry import face_components
from meshseg.pipeline.config import PipelineSpec, StageSpec, load_config
from meshseg.pipeline.params import suggest
from meshseg.pipeline.registry import Registry, default_registry
from meshseg.pipeline.runner import stage_rng
from meshseg.pipeline.stage import COMPONENT_SCOPE, Stage
from meshseg.pipeline.state import ComponentInfo, State

__all__ = ["run_stage"]


def run_stage(
    stage: Stage | type[Stage] | str,
    mesh: trimesh.Trimesh,
    fields: Mapping[str, Any] | None = None,
    *,
    seed: int = 0,
    fill: bool = True,
    params: Mapping[str, Any] | None = None,
    registry: Registry | None = None,
    **more_params: Any,
) -> State:
    """Run one stage on ``mesh`` and return the state it returned.

    Parameters
    ----------
    stage : Stage, Stage subclass or str
        A stage object; a stage class, built with the parameters (checked as
        ``Stage(**params)`` checks them); or a registered stage name.
    mesh : trimesh.Trimesh
        The mesh, used as given (``state.mesh`` and ``state.full_mesh``).
    fields : mapping, optional
        State fields to start from, e.g. ``{"labels": labels}`` or
        ``{"extras": {"myplugin": {...}}}``.
    seed : int
        Seed of the run; stage ``i`` of the run (the filled-in stages first)
        gets ``state.rng`` from it as in a real run.
    fill : bool
        Fill the required fields that ``fields`` does not give from the
        default pipeline's earlier stages. With False a missing field is an
        error.
    params : mapping, optional
        Stage parameters, for names that clash with this function's own
        (``seed``, ``fill``...); otherwise pass them as keyword arguments.
    registry : Registry, optional
        Where a stage name is looked up (default: the global registry).
    **more_params
        Stage parameters.

    Returns
    -------
    State
        The state the stage returned; ``state.notes`` holds its notes.

    Raises
    ------
    ConfigError
        A parameter value the stage does not accept.
    ValueError
        A required field that is not given and cannot be filled (the message
        names it and says how to give it), an unknown field name, or a
        per-component stage on a mesh of several connected components.
    StageBugError
        The stage returned something that is not a State, or left a field it
        declares in ``provides`` empty.

    Errors the stage raises (a :class:`~meshseg.StageError` for bad input,
    say) pass through unchanged, without the location a pipeline run adds.
    """
    values = {**(params or {}), **more_params}
    built = _build(stage, values, registry or default_registry)
    state = State(mesh=mesh, full_mesh=mesh, rng=stage_rng(seed, (0,)))
    for name, value in (fields or {}).items():
        _give(state, name, value)
    needed = [name for name in type(built).requirements(built.values) if not state.filled(name)]
    steps: list[Stage] = []
    if needed:
        steps = _fillers(needed, type(built), fill, state)
    for index, step in enumerate([*steps, built]):
        state = _run(step, state, seed, index)
    return state


def _build(stage: Stage | type[Stage] | str, values: dict[str, Any], registry: Registry) -> Stage:
    if isinstance(stage, Stage):
        if values:
            raise TypeError(
                f"run_stage got a {type(stage).__name__} object and parameters "
                f"({', '.join(values)}); pass the class to build it with them"
            )
        return stage
    if isinstance(stage, str):
        stage = registry.get(stage)
    if not (isinstance(stage, type) and issubclass(stage, Stage)):
        raise TypeError(f"run_stage needs a Stage, a Stage subclass or a stage name; got {stage!r}")
    return stage(**values)


def _give(state: State, name: str, value: Any) -> None:
    known = [f.name for f in dataclasses.fields(State)]
    if name not in known:
        raise ValueError(f"State has no field {name!r}{suggest(name, known)}")
    if name == "extras":
        state.extras.update(value)
    else:
        setattr(state, name, value)


def _default_spec() -> PipelineSpec:
    return load_config(config_path("default"))


def _fillers(needed: list[str], cls: type[Stage], fill: bool, given: State) -> list[Stage]:
    """The default pipeline's stages that provide ``needed`` (and what they need), built."""
    # simplify and project swap the working mesh: the helper keeps the mesh as given
    entries = [
        e for e in _default_spec().stages if not (e.cls.replaces_mesh or e.cls.restores_mesh)
    ]
    first = {}
    for index, entry in enumerate(entries):
        for name in entry.cls.provides:
            first.setdefault(name, index)
    if not fill:
        raise ValueError(_missing_text(cls, needed, entries, "fill=False"))
    orphans = [name for name in needed if name not in first]
    if orphans:
        raise ValueError(_missing_text(cls, orphans, entries, "no default stage provides it"))
    chosen: set[int] = set()
    todo = list(needed)
    while todo:
        index = first[todo.pop()]
        if index in chosen:
            continue
        chosen.add(index)
        entry = entries[index]
        for name in entry.cls.requirements(entry.values):
            if given.filled(name) or name in entry.cls.provides:
                continue
            if first.get(name, index) >= index:
                raise ValueError(_missing_text(entry.cls, [name], entries, "while filling"))
            todo.append(name)
    return [entries[i].build() for i in sorted(chosen)]


def _missing_text(cls: type[Stage], names: list[str], entries: list[StageSpec], why: str) -> str:
    shown = ", ".join(repr(n) for n in names)
    plain = [f"{n!r}: ..." for n in names if not n.startswith("extras.")]
    spaces = [f"{n.removeprefix('extras.')!r}: {{...}}" for n in names if n.startswith("extras.")]
    example = ", ".join(plain + (["'extras': {" + ", ".join(spaces) + "}"] if spaces else []))
    by = [
        f"{n!r} by {', '.join(e.name for e in entries if n in e.cls.provides)}"
        for n in names
        if any(n in e.cls.provides for e in entries)
    ]
    hint = f" (the default pipeline provides {'; '.join(by)})" if by else ""
    return (
        f"{cls.__name__} requires {shown}, not given ({why}); pass "
        f"run_stage(..., fields={{{example}}}){hint}"
    )


def _run(stage: Stage, state: State, seed: int, index: int) -> State:
    """Run one stage as the runner would, on the whole mesh, holding it to its contract."""
    cls = type(stage)
    state.rng = stage_rng(seed, (index,))
    state.notes = {}
    if cls.scope == COMPONENT_SCOPE:
        comp = face_components(state.mesh)
        count = int(comp.max()) + 1 if len(comp) else 0
        if count > 1:
            raise ValueError(
                f"{cls.__name__} (stage {stage.name!r}) runs per connected component and this "
                f"mesh has {count}; test it on one component (e.g. mesh.split()[0]) or run a "
                "whole pipeline with meshseg.segment"
            )
        n = len(state.mesh.faces)
        state.component = ComponentInfo(0, 1, np.ones(1), np.arange(n))
    else:
        state.component = None
    result = stage.run(state)
    if not isinstance(result, State):
        raise StageBugError(f"{cls.__name__}.run returned {type(result).__name__}, not a State")
    missing = [name for name in cls.provides if not result.filled(name)]
    if missing:
        raise StageBugError(
            f"{cls.__name__} declares that it provides {', '.join(map(repr, missing))} but left "
            f"{'it' if len(missing) == 1 else 'them'} empty"
        )
    return result
