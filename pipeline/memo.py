"""Data derived once from a run's full mesh (and its working mesh), shared between stages.

:class:`FullMeshMemo` is :attr:`meshseg.pipeline.state.State.full_mesh_memo`:
a stage asks for a value by name (``state.full_mesh_data(name, compute)``,
``state.working_mesh_data(name, compute)``), the first ask computes it, and a
stage that declared it (:meth:`~meshseg.pipeline.stage.Stage.full_mesh_needs`,
:meth:`~meshseg.pipeline.stage.Stage.working_mesh_needs`) may have it computed
early, while other work runs. The first of these values is the full mesh's
face adjacency (:attr:`FullMeshMemo.adjacency`), which the runner takes from
the input check, so that no stage sorts the mesh's edges again.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

import trimesh

from meshseg.mesh.geometry import MeshAdjacency, check_adjacency, mesh_adjacency

#: ``compute(working_mesh, memo)`` of a working-mesh value (:meth:`FullMeshMemo.get_with_working`)
WorkingCompute = Callable[[trimesh.Trimesh, "FullMeshMemo"], Any]
#: ``compute(full_mesh, memo)`` of a full-mesh value (:meth:`FullMeshMemo.get`);
#: ``compute(full_mesh)`` is taken too
FullCompute = Callable[..., Any]

#: Inputs of at least this many faces get their working-mesh values computed in a thread
#: (:meth:`FullMeshMemo.start_with_working`); below it they are small work, computed when asked.
BACKGROUND_FULL_FACES = 200_000


class FullMeshMemo:
    """Data computed once from the full mesh and shared by every stage that asks for it.

    A stage asks with :meth:`get` (``state.full_mesh_data(name, compute)``):
    the first ask computes ``compute(mesh)``, later ones get the same object.
    A stage whose data is worth computing early declares it in
    :meth:`~meshseg.pipeline.stage.Stage.full_mesh_needs`; the runner then
    registers it with :meth:`want` before the first stage runs, and a stage
    that waits on something else (``simplify``, while its decimator runs in
    another process) calls :meth:`prefetch` to compute it meanwhile. Nothing
    is computed twice, and nothing a stage did not declare is computed early.

    Data of the working mesh and the full mesh together (``project``'s
    nearest working face of every full face) is declared in
    :meth:`~meshseg.pipeline.stage.Stage.working_mesh_needs` and registered
    with :meth:`want_with_working`. When a stage has replaced the working
    mesh of a large input, the runner calls :meth:`start_with_working`, which
    computes it in a thread while the stages in between run; the stage gets it
    with :meth:`get_with_working` (``state.working_mesh_data(name, compute)``).

    A value's ``compute`` is called as ``compute(full_mesh, memo)`` when it
    requires two arguments, so it can build on what the memo holds
    (:attr:`adjacency`, for one), else as ``compute(full_mesh)``.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The full mesh every value is computed from.
    adjacency : MeshAdjacency, optional
        Its face adjacency, when known (the input check's); else computed on
        the first ask of :attr:`adjacency`.
    """

    def __init__(self, mesh: trimesh.Trimesh, adjacency: MeshAdjacency | None = None) -> None:
        if adjacency is not None:
            check_adjacency(adjacency, len(mesh.faces))
        self.mesh = mesh
        self._adjacency = adjacency
        self._values: dict[str, Any] = {}
        self._wanted: dict[str, FullCompute] = {}
        self._with_working: dict[str, WorkingCompute] = {}
        self._started: dict[str, tuple[trimesh.Trimesh, Callable[[], Any]]] = {}

    @property
    def adjacency(self) -> MeshAdjacency:
        """Face adjacency and components of :attr:`mesh`: the check's, or computed once now."""
        if self._adjacency is None:
            self._adjacency = mesh_adjacency(self.mesh)
        return self._adjacency

    def get(self, name: str, compute: FullCompute) -> Any:
        """The value ``name``, computed as ``compute(self.mesh, self)`` on the first ask."""
        if name not in self._values:
            self._values[name] = (
                compute(self.mesh, self) if _takes_memo(compute) else compute(self.mesh)
            )
            self._wanted.pop(name, None)
        return self._values[name]

    def peek(self, name: str) -> Any:
        """The value ``name`` if it was computed, else None (computes nothing)."""
        return self._values.get(name)

    def want(self, name: str, compute: FullCompute) -> None:
        """Register ``name`` as needed later, so :meth:`prefetch` may compute it early."""
        if name not in self._values:
            self._wanted.setdefault(name, compute)

    @property
    def wanted(self) -> tuple[str, ...]:
        """Names registered with :meth:`want` and not computed yet."""
        return tuple(self._wanted)

    def prefetch(self) -> None:
        """Compute every wanted value now (call it while waiting on other work)."""
        for name, compute in list(self._wanted.items()):
            self.get(name, compute)

    def want_with_working(self, name: str, compute: WorkingCompute) -> None:
        """Register ``name``, ``compute(working_mesh, memo)``, for :meth:`start_with_working`."""
        self._with_working.setdefault(name, compute)

    def start_with_working(self, working: trimesh.Trimesh) -> None:
        """Start every registered working-mesh value for ``working``, each in a thread.

        ``compute(working, self)`` runs in the thread; it may read values
        already computed here with :meth:`peek`. A value started for an
        earlier working mesh is dropped (its thread ends unobserved).
        """
        from meshseg.parallel import in_thread

        for name, compute in self._with_working.items():
            result = in_thread(compute, working, self, name=f"meshseg-{name}")
            self._started[name] = (working, result)

    def get_with_working(self, name: str, compute: WorkingCompute, working: trimesh.Trimesh) -> Any:
        """The value ``name`` for ``working``: the one started for it, or ``compute`` now.

        A value started for another working mesh object is not used. Once
        given, it is forgotten (each is asked for once); an error in its
        thread is raised here.
        """
        started = self._started.pop(name, None)
        if started is not None and started[0] is working:
            return started[1]()
        return compute(working, self)

    def clear(self) -> None:
        """Forget every value (the runner does so when the run ends, to free memory).

        That includes working-mesh values started and never asked for
        (their threads end unobserved).
        """
        self._values.clear()
        self._adjacency = None
        self._wanted.clear()
        self._with_working.clear()
        self._started.clear()

    def __contains__(self, name: object) -> bool:
        return name in self._values


def _takes_memo(compute: Callable[..., Any]) -> bool:
    """Whether ``compute`` requires a second positional argument (the memo).

    A compute with one required argument and optional ones after it
    (``prepare_refinement(mesh, graph=None)``) gets the mesh alone.
    """
    try:
        parameters = list(inspect.signature(compute).parameters.values())
    except (TypeError, ValueError):  # a builtin without a signature: the one-argument form
        return False
    if any(p.kind is p.VAR_POSITIONAL for p in parameters):
        return True
    positional = (inspect.Parameter.POSITIONAL_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    required = [p for p in parameters if p.kind in positional and p.default is p.empty]
    return len(required) >= 2
