"""The stage interface: declared parameters, required and provided state fields.

A stage is a thin class over a pure function::

    class Smooth(Stage):
        '''Smooth the labels.'''

        params = {"rounds": Param(int, 2, "smoothing rounds", low=1)}
        requires = ("labels",)
        provides = ("labels",)

        def run(self, state):
            state.labels = smooth_labels(state.mesh, state.labels, self.rounds)
            return state

Parameters are checked when the stage is built, whether from a YAML config or
from Python, and become attributes of the instance.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, ClassVar

import trimesh

from meshseg.errors import ConfigError, ConfigProblem
from meshseg.pipeline.params import Param, check_params
from meshseg.pipeline.state import INITIAL_FIELDS, STATE_FIELDS, State

#: Where a stage's work sits relative to the mesh's connected components.
MESH_SCOPE = "mesh"
COMPONENT_SCOPE = "component"


def _check_fields(cls: type, attr: str) -> None:
    for name in getattr(cls, attr):
        if name not in STATE_FIELDS and not name.startswith("extras."):
            raise TypeError(
                f"{cls.__qualname__}.{attr} names unknown state field {name!r}; "
                f"use one of {', '.join(STATE_FIELDS)} or 'extras.<namespace>'"
            )


class Stage:
    """Base class of every pipeline stage.

    Class attributes
    ----------------
    name : str
        Name used in logs and reports (the registry name when loaded from a
        config; defaults to the class name without ``Stage``, lower case).
    params : dict of str to Param
        Declared parameters.
    requires : tuple of str
        State fields that must be filled by an earlier stage (or be initial:
        ``mesh``, ``full_mesh``). ``extras.<ns>`` names plugin data.
    provides : tuple of str
        State fields this stage fills.
    scope : {"mesh", "component"}
        ``"component"`` stages run once per connected component of the working
        mesh (the paper segments each component separately); the runner splits
        the mesh before the first of a run of such stages and joins the labels
        after the last.
    replaces_mesh : bool
        The stage swaps the working mesh for another (``simplify``), so a later
        stage must carry the labels back to the full mesh.
    restores_mesh : bool
        The stage carries labels from the working mesh to the full mesh
        (``project``).
    nested_pipelines : tuple of str
        Parameters holding a sub-pipeline (a list of stages or a config
        file), checked when the config loads and passed to the stage as a
        :class:`~meshseg.pipeline.config.PipelineSpec`.
    nested_initial_fields : frozenset of str
        State fields a sub-pipeline starts with.
    segment_count_param : str or None
        The parameter that sets the number of segments, if this stage decides
        it; ``--k N`` (``--set k=N``) sets it on the last such stage.
    """

    name: ClassVar[str] = ""
    params: ClassVar[dict[str, Param]] = {}
    requires: ClassVar[tuple[str, ...]] = ()
    provides: ClassVar[tuple[str, ...]] = ()
    scope: ClassVar[str] = MESH_SCOPE
    replaces_mesh: ClassVar[bool] = False
    restores_mesh: ClassVar[bool] = False
    nested_pipelines: ClassVar[tuple[str, ...]] = ()
    nested_initial_fields: ClassVar[frozenset[str]] = INITIAL_FIELDS
    segment_count_param: ClassVar[str | None] = None

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if not cls.__dict__.get("name"):
            base = cls.__name__.removesuffix("Stage") or cls.__name__
            cls.name = base.lower()
        _check_fields(cls, "requires")
        _check_fields(cls, "provides")
        if cls.scope not in (MESH_SCOPE, COMPONENT_SCOPE):
            raise TypeError(f"{cls.__qualname__}.scope must be 'mesh' or 'component'")
        for name, param in cls.params.items():
            if not isinstance(param, Param):
                raise TypeError(f"{cls.__qualname__}.params[{name!r}] must be a Param")

    def __init__(self, **values: Any) -> None:
        resolved, problems = check_params(self.params, values)
        if not problems:
            problems = self.check_values(resolved)
        if problems:
            raise ConfigError(
                [
                    ConfigProblem("<python>", None, f"{type(self).__name__}.{name}", message)
                    for name, message in problems
                ]
            )
        self.values: dict[str, Any] = resolved
        for name, value in resolved.items():
            setattr(self, name, value)

    @classmethod
    def requirements(cls, values: Mapping[str, Any]) -> tuple[str, ...]:
        """State fields needed with these parameter values (default: ``requires``).

        Override when a parameter changes what the stage reads, e.g. an
        embedding method that works from the mesh instead of the affinity.
        """
        return cls.requires

    def full_mesh_needs(self) -> Mapping[str, Callable[[trimesh.Trimesh], Any]]:
        """Full-mesh data this stage will ask for, by name, with the function computing it.

        The stage gets it with ``state.full_mesh_data(name, compute)``
        (:class:`~meshseg.pipeline.state.FullMeshMemo`). Declared here, the
        runner registers it before the first stage runs, so an earlier stage
        that waits (``simplify``, while its decimator runs in another process)
        computes it meanwhile; it is computed once either way. Default: none.
        """
        return {}

    @classmethod
    def check_values(cls, values: Mapping[str, Any]) -> list[tuple[str, str]]:
        """Problems between parameters, as (parameter, message) pairs (default: none)."""
        return []

    @classmethod
    def from_checked(cls, values: Mapping[str, Any]) -> Stage:
        """Build from values already checked by the config loader."""
        return cls(**values)

    @classmethod
    def summary(cls) -> str:
        """First line of the class docstring."""
        doc = (cls.__doc__ or "").strip()
        return doc.splitlines()[0] if doc else ""

    def run(self, state: State) -> State:
        """Do the stage's work on ``state`` and return it."""
        raise NotImplementedError(f"{type(self).__name__} does not implement run()")

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.values.items())
        return f"{type(self).__name__}({args})"
