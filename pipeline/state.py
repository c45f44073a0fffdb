"""The typed state that stages read and return.

Every stage receives a :class:`State`, reads the fields it declared in
``requires`` and fills those it declared in ``provides``. Plugins keep their
own data in :attr:`State.extras` under their own namespace.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
import trimesh

#: State fields a stage may name in ``requires`` / ``provides``.
STATE_FIELDS = (
    "mesh",
    "full_mesh",
    "distances",
    "affinity",
    "embedding",
    "eigenvalues",
    "k",
    "seeds",
    "labels",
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
    distance_power : float
        ``-log W`` grows as distance to this power (2 for a Gaussian of the
        distance, 1 for the paper's literal kernel and the Laplace kernel);
        the automatic-k rule uses it to compare rises on the distance scale.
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
    component : ComponentInfo, optional
        Set inside per-component stages.
    notes : dict
        What the running stage reports (chosen k, curves, counts); the runner
        moves it into the run report after each stage.
    extras : Extras
        Namespaced plugin data.
    """

    mesh: trimesh.Trimesh
    full_mesh: trimesh.Trimesh
    rng: np.random.Generator
    distances: np.ndarray | None = None
    affinity: np.ndarray | None = None
    distance_power: float = 1.0
    embedding: np.ndarray | None = None
    eigenvalues: np.ndarray | None = None
    k: int | None = None
    seeds: np.ndarray | None = None
    labels: np.ndarray | None = None
    component: ComponentInfo | None = None
    notes: dict[str, Any] = field(default_factory=dict)
    extras: Extras = field(default_factory=Extras)

    def present(self) -> frozenset[str]:
        """Names of the state fields that currently hold a value."""
        return frozenset(f.name for f in fields(self) if f.name in STATE_FIELDS) - frozenset(
            name for name in STATE_FIELDS if getattr(self, name) is None
        )
