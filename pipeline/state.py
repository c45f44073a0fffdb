"""The typed state that stages read and return.

Every stage receives a :class:`State`, reads the fields it declared in
``requires`` and fills those it declared in ``provides``. Plugins keep their
own data in :attr:`State.extras` under their own namespace.

Two things pass between stages beside the declared fields, both owned by the
framework: :attr:`State.full_mesh_memo` (:class:`~meshseg.pipeline.memo.FullMeshMemo`),
data computed once from the full mesh and shared by every stage that asks for it, and
:attr:`State.outputs` (:class:`Outputs`), the files stages add to the run's
output set.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
import trimesh

from meshseg.algorithms.parts import MergeTree
from meshseg.mesh.geometry import MeshAdjacency
from meshseg.pipeline.memo import FullCompute, FullMeshMemo, WorkingCompute

#: State fields a stage may name in ``requires`` / ``provides``.
STATE_FIELDS = (
    "mesh",
    "full_mesh",
    "distances",
    "affinity",
    "distance_power",
    "embedding",
    "eigenvalues",
    "k",
    "seeds",
    "labels",
    "tree",
)

#: Fields every state has before the first stage runs.
INITIAL_FIELDS = frozenset({"mesh", "full_mesh"})


@dataclass(frozen=True)
class ComponentInfo:
    """Where a per-component state sits within the working mesh.

    Attributes
    ----------
    index : int
        Component number (components are numbered by their smallest face).
    count : int
        Number of components of the working mesh.
    area_fractions : (count,) float
        Each component's share of the working mesh's surface area.
    faces : (n_c,) int
        Indices of this component's faces in the working mesh.
    """

    index: int
    count: int
    area_fractions: np.ndarray
    faces: np.ndarray


class Extras(dict):
    """Plugin data, one namespace (a dict) per plugin: ``state.extras.ns("myplugin")``."""

    def ns(self, namespace: str) -> dict[str, Any]:
        """The dict kept for ``namespace``, created on first use."""
        return self.setdefault(namespace, {})


#: Output names: letters, digits, ``_``, ``-`` and inner dots (``level1``, ``tree``, ``notes.txt``).
OUTPUT_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]*(\.[A-Za-z0-9_-]+)*")

#: Kinds of stage output and the file name endings each becomes (after ``<stem>.<name>``).
OUTPUT_KINDS = {
    "labels": (".seg", ".ply", ".png"),
    "json": (".json",),
    "text": ("",),
    "bytes": ("",),
    "mesh": (".ply", ".glb"),
}

#: File formats a ``mesh`` output may be written in.
MESH_FORMATS = ("ply", "glb")


@dataclass(frozen=True)
class LabelledMesh:
    """A triangle mesh with a label per face, in the input's coordinates: a ``mesh`` output.

    Attributes
    ----------
    vertices : (v, 3) float
    faces : (f, 3) int
    labels : (f,) int
        Numbered like the run's own labels (the same part, the same color).
    formats : tuple of str
        Of :data:`MESH_FORMATS`: ``<stem>.<name>.ply`` (colored per face)
        and / or ``<stem>.<name>.glb`` (one node per part).
    """

    vertices: np.ndarray
    faces: np.ndarray
    labels: np.ndarray
    formats: tuple[str, ...] = ("ply",)


@dataclass(frozen=True)
class OutputFile:
    """Something a stage adds to the run's output set, written as ``<stem>.<name>...``.

    Attributes
    ----------
    kind : {"labels", "json", "text", "bytes"}
        ``labels``: one integer label per face of :attr:`State.full_mesh`,
        *per-face* data: the runner maps it to the input mesh's faces (faces
        the input check set aside take their nearest face's label) and
        renumbers it 0..k-1; written as ``<stem>.<name>.seg`` and ``.ply``
        (and ``.png`` with ``--render``), like the run's own labels.
        ``json``: a JSON-able value, written as ``<stem>.<name>.json``.
        ``text`` / ``bytes``: written as given to ``<stem>.<name>`` (give the
        name its extension, e.g. ``notes.txt``).
        ``mesh``: a function ``make(mesh, labels) -> LabelledMesh`` that the
        runner calls once the run's labels are final, with the input mesh
        (:attr:`~meshseg.pipeline.runner.Result.mesh`) and its labels, one per
        triangle numbered as in the ``.seg``; written as ``<stem>.<name>.ply``
        and / or ``.glb`` (:class:`LabelledMesh`), e.g. the input with its
        faces cut along smooth boundaries.
    data : Any
        The array, value, text or bytes.
    """

    kind: str
    data: Any

    def __post_init__(self) -> None:
        if self.kind not in OUTPUT_KINDS:
            raise ValueError(f"output kind must be one of {', '.join(OUTPUT_KINDS)}")

    @property
    def per_face(self) -> bool:
        """Whether the data has one value per face (mapped to the input's faces)."""
        return self.kind == "labels"


class Outputs(dict):
    """The files stages add to a run's output set, by name: ``state.outputs.json("tree", ...)``.

    The runner collects them into :attr:`~meshseg.pipeline.runner.Result.outputs`
    and :func:`meshseg.outputs.write_outputs` writes them with the run's own
    files, as one set. A later stage may replace an earlier one's entry.
    Only whole-mesh stages (``scope = "mesh"``) may add outputs.
    """

    def labels(self, name: str, labels: np.ndarray) -> None:
        """Per-face labels of the full mesh: ``<stem>.<name>.seg``, ``.ply`` (``.png``)."""
        self[name] = OutputFile("labels", np.asarray(labels))

    def json(self, name: str, data: Any) -> None:
        """A JSON-able value: ``<stem>.<name>.json``."""
        self[name] = OutputFile("json", data)

    def text(self, name: str, text: str) -> None:
        """Text written as it is to ``<stem>.<name>``."""
        self[name] = OutputFile("text", str(text))

    def bytes(self, name: str, data: bytes) -> None:
        """Bytes written as they are to ``<stem>.<name>``."""
        self[name] = OutputFile("bytes", bytes(data))

    def mesh(self, name: str, make: Any) -> None:
        """A labelled mesh made from the run's final labels: ``<stem>.<name>.ply`` / ``.glb``.

        ``make(mesh, labels) -> LabelledMesh`` is called by the runner once the
        labels are final (see :class:`OutputFile`); give a picklable callable
        (a module-level function, :func:`functools.partial` of one, or an
        instance of a module-level class) so that batch workers can send it.
        """
        if not callable(make):
            raise TypeError(f"a mesh output needs a callable, got {type(make).__name__}")
        self[name] = OutputFile("mesh", make)


@dataclass
class State:
    """Everything passed between stages.

    Attributes
    ----------
    mesh : trimesh.Trimesh
        The working mesh the current stage operates on (simplified, or one
        connected component of it inside per-component stages).
    full_mesh : trimesh.Trimesh
        The mesh as the user gave it; final labels refer to its faces.
    rng : numpy.random.Generator
        This stage's random generator, derived from the run's ``seed``.
    distances : (n, n) float32, optional
        Face-to-face distances on the working mesh.
    affinity : (n, n) float32, optional
        Affinity matrix ``W`` (stages may overwrite it in place to save memory).
    distance_power : float, optional
        ``-log W`` grows as distance to this power (2 for a Gaussian of the
        distance, 1 for the paper's literal kernel and the Laplace kernel);
        the automatic-k rule uses it to compare rises on the distance scale.
        A declared field: the stage that provides ``affinity`` provides it,
        and ``embed`` with ``k: auto`` requires it (the config check refuses
        an affinity stage that does not provide it before such an embed).
    embedding : (n, k) float64, optional
        Spectral embedding, rows of unit length.
    eigenvalues : (k,) float64, optional
        Eigenvalues belonging to the embedding's columns, descending.
    k : int, optional
        Number of segments chosen for this state.
    seeds : (k,) int64, optional
        Working-mesh face indices that seed K-means.
    labels : (n,) int64, optional
        Segment label of every face of :attr:`mesh`.
    tree : MergeTree, optional
        The merge order behind the labels (:class:`meshseg.algorithms.parts.MergeTree`):
        starting pieces of every face of :attr:`mesh` and the merges from them
        down to one part, so a cut at any number of parts is at hand
        (:meth:`meshseg.pipeline.runner.Result.at`). ``merge`` provides it and
        ``project`` carries it to the full mesh.
    component : ComponentInfo, optional
        Set inside per-component stages.
    notes : dict
        What the running stage reports (chosen k, curves, counts); the runner
        moves it into the run report after each stage.
    extras : Extras
        Namespaced plugin data.
    full_mesh_memo : FullMeshMemo
        Data computed once from :attr:`full_mesh` and shared between stages;
        ask with :meth:`full_mesh_data` (and :meth:`working_mesh_data` for
        data of the working and the full mesh together).
    outputs : Outputs
        Files stages add to the run's output set (see :class:`OutputFile`).
    """

    mesh: trimesh.Trimesh
    full_mesh: trimesh.Trimesh
    rng: np.random.Generator
    distances: np.ndarray | None = None
    affinity: np.ndarray | None = None
    distance_power: float | None = None
    embedding: np.ndarray | None = None
    eigenvalues: np.ndarray | None = None
    k: int | None = None
    seeds: np.ndarray | None = None
    labels: np.ndarray | None = None
    tree: MergeTree | None = None
    component: ComponentInfo | None = None
    notes: dict[str, Any] = field(default_factory=dict)
    extras: Extras = field(default_factory=Extras)
    full_mesh_memo: FullMeshMemo | None = field(default=None, repr=False)
    outputs: Outputs = field(default_factory=Outputs)

    def __post_init__(self) -> None:
        if self.full_mesh_memo is None:
            self.full_mesh_memo = FullMeshMemo(self.full_mesh)

    def adjacency_of(self, mesh: trimesh.Trimesh) -> MeshAdjacency | None:
        """The face adjacency of ``mesh`` if the run knows it, else None.

        The run knows it for :attr:`full_mesh` (the input check found it, and
        the runner keeps it in :attr:`full_mesh_memo`), and so for a working
        mesh that is the full mesh (no ``simplify``). Pass it on to
        :func:`~meshseg.mesh.geometry.dual_graph` and
        :func:`~meshseg.mesh.geometry.face_components`: they compute it
        themselves when given None::

            graph = dual_graph(state.mesh, state.adjacency_of(state.mesh))
        """
        if mesh is not self.full_mesh:
            return None
        return self._memo().adjacency

    def full_mesh_data(self, name: str, compute: FullCompute) -> Any:
        """``compute(full_mesh[, memo])``, computed once per full mesh and shared.

        See :class:`FullMeshMemo`.

        A memo made for another mesh object is replaced by a fresh one first.
        """
        return self._memo().get(name, compute)

    def working_mesh_data(self, name: str, compute: WorkingCompute) -> Any:
        """``compute(mesh, memo)`` for this working mesh: started early by the runner, or now.

        See :meth:`FullMeshMemo.get_with_working`; a memo made for another mesh
        object is replaced by a fresh one first.
        """
        return self._memo().get_with_working(name, compute, self.mesh)

    def _memo(self) -> FullMeshMemo:
        """:attr:`full_mesh_memo`, replaced by a fresh one if it was made for another mesh."""
        if self.full_mesh_memo is None or self.full_mesh_memo.mesh is not self.full_mesh:
            self.full_mesh_memo = FullMeshMemo(self.full_mesh)
        return self.full_mesh_memo

    def filled(self, name: str) -> bool:
        """Whether the state holds the declared field ``name`` (``extras.<ns>``: the namespace)."""
        if name.startswith("extras."):
            return name.removeprefix("extras.") in self.extras
        return getattr(self, name, None) is not None

    def present(self) -> frozenset[str]:
        """Names of the state fields that currently hold a value."""
        return frozenset(f.name for f in fields(self) if f.name in STATE_FIELDS) - frozenset(
            name for name in STATE_FIELDS if getattr(self, name) is None
        )
