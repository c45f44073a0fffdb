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

Parameters become attributes of the instance. They are checked once, at the
boundary they come in by: a config checks them when it loads (and builds its
stages with :meth:`Stage.from_checked`, which does not check again), and
``Stage(**values)`` from Python checks them itself.
"""

from __future__ import annotations

import contextvars
import keyword
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

from meshseg.errors import ConfigError, ConfigProblem
from meshseg.pipeline.memo import WorkingCompute
from meshseg.pipeline.params import Param, check_params
from meshseg.pipeline.state import STATE_FIELDS, State

#: Where a stage's work sits relative to the mesh's connected components.
MESH_SCOPE = "mesh"
COMPONENT_SCOPE = "component"


@dataclass(frozen=True)
class StageCost:
    """What one run of a stage costs: its face count out and its peak memory.

    Returned by :meth:`Stage.cost`. ``meshseg batch`` and ``meshseg benchmark``
    add up the stages' costs to plan how many meshes run at once, and the
    runner checks ``peak_bytes`` against the memory available before the
    stage runs, so work that cannot fit is refused with ``what`` and
    ``advice`` instead of failing inside an allocation.

    Attributes
    ----------
    faces_out : int
        Faces of the working mesh after the stage (a ``simplify`` stage: its
        target; most stages: the faces they were given).
    peak_bytes : int
        The largest memory the stage holds at once beyond the mesh itself
        (a dense (n, n) matrix: ``n * n`` times its bytes per entry); 0 for
        work that is small beside the mesh.
    what : str
        What takes that memory, for the refusal message (``"the dense
        face-by-face matrices of 4000 faces"``).
    advice : str
        What the user can do instead (``"add a 'simplify' stage before it"``).
    """

    faces_out: int
    peak_bytes: int = 0
    what: str = ""
    advice: str = ""


#: The stage being built by :meth:`Stage.from_checked`: its values were checked by the config.
_PRECHECKED: contextvars.ContextVar[object] = contextvars.ContextVar("_PRECHECKED", default=None)


def check_param_names(cls: type) -> None:
    """Refuse parameter names a stage instance cannot hold as attributes.

    Parameters become instance attributes, so a parameter named like a
    :class:`Stage` attribute or method (``run``, ``name``, ``params``,
    ``requires``, ``values``...) or like one of the class's own would hide it.

    Raises
    ------
    TypeError
        Naming the class, the parameter and what it collides with.
    """
    for name, param in cls.params.items():
        where = f"{cls.__qualname__}.params[{name!r}]"
        if not isinstance(param, Param):
            raise TypeError(f"{where} must be a Param")
        if not isinstance(name, str) or not name.isidentifier() or keyword.iskeyword(name):
            raise TypeError(
                f"{where}: a parameter name must be a Python identifier (letters, digits and "
                "'_', e.g. 'min_area'), as it becomes an attribute of the stage"
            )
        if name in RESERVED_NAMES or name.startswith("_"):
            raise TypeError(
                f"{where}: the name {name!r} is taken by the Stage interface (reserved: "
                f"{', '.join(sorted(RESERVED_NAMES))}, and names starting with '_'); "
                "rename the parameter"
            )
        own = next((k for k in cls.__mro__ if k is not Stage and name in vars(k)), None)
        if own is not None and own is not object:
            raise TypeError(
                f"{where}: {own.__qualname__} already has an attribute {name!r}, which the "
                "parameter would hide on the instance; rename one of them"
            )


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
        check_param_names(cls)

    def __init__(self, **values: Any) -> None:
        if _PRECHECKED.get() is self:  # built by from_checked: the config checked these
            self._set_values(values)
            return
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
        self._set_values(resolved)

    def _set_values(self, values: Mapping[str, Any]) -> None:
        self.values: dict[str, Any] = dict(values)
        for name, value in self.values.items():
            setattr(self, name, value)

    @classmethod
    def requirements(cls, values: Mapping[str, Any]) -> tuple[str, ...]:
        """State fields needed with these parameter values (default: ``requires``).

        Override when a parameter changes what the stage reads, e.g. an
        embedding method that works from the mesh instead of the affinity.
        """
        return cls.requires

    @classmethod
    def cost(cls, values: Mapping[str, Any], faces: int) -> StageCost:
        """What a run on a working mesh of ``faces`` faces costs, with these parameter values.

        ``meshseg batch`` and ``meshseg benchmark`` ask every stage of the
        config, in order, each with the previous stage's ``faces_out``, to
        plan a mesh's peak memory before it runs (so a plugin's large arrays
        are planned like the shipped stages'); the runner asks each stage
        again just before it runs and refuses it, with the cost's ``what``
        and ``advice``, when ``peak_bytes`` exceeds the memory available
        (:func:`meshseg.resources.check_memory`). It is a classmethod because
        the plan is made from the checked config, before any stage is built;
        ``values`` are the stage's checked parameter values, defaults filled.

        Override it when the stage changes the face count or allocates
        memory that grows faster than the mesh::

            from meshseg import StageCost

            @classmethod
            def cost(cls, values, faces):
                n = min(faces, values["max_faces"])
                return StageCost(
                    faces_out=faces,
                    peak_bytes=8 * n * n,  # one float64 (n, n) matrix
                    what=f"the pair matrix of {n} faces",
                    advice="lower max_faces, or add a 'simplify' stage before it",
                )

        Parameters
        ----------
        values : dict of str to Any
            The stage's parameter values (as in :attr:`values`).
        faces : int
            Faces of the working mesh the stage is given.

        Returns
        -------
        StageCost
            Default: the same faces out and no memory of note
            (``StageCost(faces)``).
        """
        return StageCost(faces)

    def full_mesh_needs(self) -> Mapping[str, Callable[..., Any]]:
        """Full-mesh data this stage will ask for, by name, with the function computing it.

        The stage gets it with ``state.full_mesh_data(name, compute)``
        (:class:`~meshseg.pipeline.memo.FullMeshMemo`): ``compute(full_mesh)``,
        or ``compute(full_mesh, memo)`` to build on what the memo holds (the
        mesh's face adjacency, :attr:`~meshseg.pipeline.memo.FullMeshMemo.adjacency`).
        Declared here, the runner registers it before the first stage runs, so
        an earlier stage that waits (``simplify``, while its decimator runs in another process)
        computes it meanwhile; it is computed once either way. Default: none.
        """
        return {}

    def working_mesh_needs(self) -> Mapping[str, WorkingCompute]:
        """Data of the working and the full mesh this stage will ask for, by name.

        ``compute(working_mesh, memo)`` depends on those two meshes alone
        (``memo.mesh`` is the full mesh; ``memo.peek`` gives full-mesh data
        already computed). The stage gets it with
        ``state.working_mesh_data(name, compute)``. Declared here, on an input
        of :data:`~meshseg.pipeline.memo.BACKGROUND_FULL_FACES` faces or more
        the runner starts it in a thread as soon as a stage has replaced the
        working mesh (``simplify``), so it overlaps the stages in between:
        ``compute`` should spend its time where the GIL is released (numpy,
        scipy's KD-tree) and must not start processes. Stages replace the
        working mesh, never modify it in place. Default: none.
        """
        return {}

    @classmethod
    def check_values(cls, values: Mapping[str, Any]) -> list[tuple[str, str]]:
        """Problems between parameters, as (parameter, message) pairs (default: none)."""
        return []

    @classmethod
    def from_checked(cls, values: Mapping[str, Any]) -> Stage:
        """Build from values already checked (and defaulted) by the config loader.

        The values are not checked again: ``Stage.__init__`` takes them as
        they are. A subclass's own ``__init__`` still runs, with the same
        keyword arguments as ``cls(**values)`` would pass.
        """
        stage = cls.__new__(cls)
        token = _PRECHECKED.set(stage)
        try:
            stage.__init__(**values)
        finally:
            _PRECHECKED.reset(token)
        return stage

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


#: Names a parameter may not have: the attributes and methods of :class:`Stage`.
RESERVED_NAMES = frozenset({name for name in vars(Stage) if not name.startswith("_")} | {"values"})
