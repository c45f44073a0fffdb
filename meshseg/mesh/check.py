"""The one check every input mesh passes before a pipeline runs on it.

:func:`check_mesh` decides which faces the stages see and how they are
oriented; :func:`restore_labels` gives the faces it set aside a label
afterwards. Every entry point (CLI, Python API, benchmark, recursion) runs
through :meth:`meshseg.Pipeline.run`, which calls both, so every one accepts,
repairs and refuses the same input.

What is set aside (each takes the label of the nearest face the stages saw):

- **degenerate faces**: a vertex used twice, or no area;
- **duplicate faces**: the same three vertices as an earlier face, in any order;
- **dust**: connected components under :data:`DUST_FRACTION` of the largest
  component's area (scan debris, stray triangles). Dust never takes a
  segment of its own, so ``k`` segments go to the shape itself.

What is repaired: **orientation**. Within every component the faces are made
consistent with each other (the majority's winding wins), and a closed or
nearly closed component that is inside out is turned outward, since flipped
normals would turn concave creases convex. Components that cannot be
oriented (a Möbius strip) are left as they are and reported.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp
import trimesh
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

from meshseg.errors import MeshError
from meshseg.mesh.geometry import (
    EdgeStructure,
    MeshAdjacency,
    cross_rows,
    edge_structure,
    face_centroids,
    group_rows,
    pair_components,
    row_norms,
)
from meshseg.parallel import available_cpus, in_thread

#: Meshes with at least this many faces sort their edges in a thread beside the face tests.
THREADED_EDGES_FACES = 200_000

#: Per-face arithmetic of the check runs on this many faces at a time (bounded temporaries).
CHUNK_FACES = 1 << 20

#: Components with less area than this share of the largest one are dust.
DUST_FRACTION = 0.01

#: Faces with less area than this times the squared bounding-box diagonal are degenerate.
ZERO_AREA = 1e-14

#: A component is turned outward only when its signed volume is at least this
#: share of the volume of a sphere with its area (flat sheets have none).
OUTWARD_VOLUME = 0.01


@dataclass
class CheckedMesh:
    """The mesh the stages see, and what the check found.

    Attributes
    ----------
    mesh : trimesh.Trimesh
        The faces the stages run on, consistently oriented. The input mesh
        itself when nothing was set aside or flipped (and then left as it
        was: the check adds nothing to it).
    core : (m,) int64 or None
        Indices of those faces in the input mesh; None when all are kept.
    shift : int
        The stages' mesh is the input scaled by ``2 ** shift`` (exactly), so
        that its bounding-box diagonal lies in [1, 2): every tolerance is then
        relative to the mesh's size, and the labels do not depend on its unit.
    n_faces : int
        Number of faces of the input mesh.
    report : dict
        Counts of what was found (``degenerate_faces``, ``duplicate_faces``,
        ``dust_components``, ``dust_faces``, ``components``,
        ``flipped_faces``, ``inverted_components``,
        ``non_orientable_components``, ``boundary_edges``,
        ``non_manifold_edges``) and ``repairs``, one sentence per repair.
    adjacency : MeshAdjacency or None
        Face adjacency and components of :attr:`mesh`, found on the way
        (:class:`meshseg.mesh.geometry.MeshAdjacency`); the runner hands them
        to the stages, so that :func:`~meshseg.mesh.geometry.dual_graph` and
        :func:`~meshseg.mesh.geometry.face_components` need not sort its edges
        again.
    """

    mesh: trimesh.Trimesh
    core: np.ndarray | None
    n_faces: int
    report: dict[str, Any] = field(default_factory=dict)
    shift: int = 0
    adjacency: MeshAdjacency | None = None


def unit_shift(vertices: np.ndarray, source: str = "<mesh>") -> int:
    """The power of two that scales a mesh's bounding-box diagonal into [1, 2).

    Parameters
    ----------
    vertices : (v, 3) float
        Finite coordinates.
    source : str
        Name used in error messages.

    Raises
    ------
    MeshError
        When the mesh spans more than float64 can hold, has no extent, or
        sits so far from the origin that its scaled coordinates overflow.
    """
    if len(vertices) == 0:
        return 0
    with np.errstate(over="ignore", invalid="ignore"):
        low, high = vertices.min(axis=0), vertices.max(axis=0)
        extent = high - low
    if not np.isfinite(extent).all():
        raise MeshError(
            f"{source}: the coordinates are out of range (the mesh spans more than float64 "
            "can hold); scale the mesh down in a mesh editor"
        )
    diagonal = math.hypot(*(float(x) for x in extent))
    if diagonal == 0.0:
        return 0
    shift = 1 - math.frexp(diagonal)[1]
    far = float(np.abs(vertices).max())
    if not math.isfinite(math.ldexp(far, shift)) or diagonal < math.ldexp(1.0, -1000):
        raise MeshError(
            f"{source}: the coordinates are out of range (the mesh is {diagonal:.3g} across "
            f"and lies {far:.3g} from the origin); move it to the origin and scale it up in a "
            "mesh editor"
        )
    return shift


def _cross(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First corners (n, 3) and edge cross products (n, 3) of the faces.

    Computed :data:`CHUNK_FACES` faces at a time (row by row, so the values
    do not depend on it): the edge vectors of all faces are never held at once.
    """
    n = len(faces)
    corner = np.empty((n, 3), dtype=np.float64)
    cross = np.empty((n, 3), dtype=np.float64)
    for begin in range(0, n, CHUNK_FACES):
        part = faces[begin : begin + CHUNK_FACES]
        a = corner[begin : begin + CHUNK_FACES]
        # np.take gathers rows about twice as fast as fancy indexing, with the same values
        np.take(vertices, part[:, 0], axis=0, out=a)
        u = np.take(vertices, part[:, 1], axis=0)
        u -= a
        w = np.take(vertices, part[:, 2], axis=0)
        w -= a
        cross[begin : begin + CHUNK_FACES] = cross_rows(u, w)
    return corner, cross


def degenerate_faces(faces: np.ndarray, cross: np.ndarray, scale: float) -> np.ndarray:
    """Faces with a repeated vertex or (numerically) no area, shape (n,) bool.

    Parameters
    ----------
    faces : (n, 3) int
    cross : (n, 3) float
        Cross product of each face's edges (twice its area, as a vector).
    scale : float
        Length of the mesh's bounding-box diagonal.
    """
    repeated = (
        (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 0] == faces[:, 2])
    )
    area2 = np.einsum("ij,ij->i", cross, cross)
    return repeated | (area2 <= (2.0 * ZERO_AREA * scale**2) ** 2)


def _sorted_rows(faces: np.ndarray) -> np.ndarray:
    """Each face's vertices in ascending order, (n, 3) int64."""
    # by min/max: np.sort along rows of 3 is far slower
    a, b, c = faces[:, 0], faces[:, 1], faces[:, 2]
    low = np.minimum(np.minimum(a, b), c)
    high = np.maximum(np.maximum(a, b), c)
    return np.stack([low, a + b + c - low - high, high], axis=1)


def _row_hash(rows: np.ndarray) -> np.ndarray:
    """The 64-bit hash (r,) uint64 of rows (r, 3) that ``group_rows`` sorts rows by."""
    mixed = rows.astype(np.uint64)
    key = mixed[:, 0] * np.uint64(0x9E3779B97F4A7C15)
    key ^= mixed[:, 1] * np.uint64(0xC2B2AE3D27D4EB4F)
    key ^= mixed[:, 2]
    return key


def duplicate_faces(faces: np.ndarray) -> np.ndarray:
    """Faces using the same three vertices as an earlier face, shape (n,) bool.

    Parameters
    ----------
    faces : (n, 3) int
    """
    if len(faces) < 2:
        return np.zeros(len(faces), dtype=bool)
    # distinct hashes mean distinct rows: one plain sort settles the usual case
    # (the hashes of group_rows, CHUNK_FACES faces at a time)
    key = np.empty(len(faces), dtype=np.uint64)
    for begin in range(0, len(faces), CHUNK_FACES):
        rows = _sorted_rows(faces[begin : begin + CHUNK_FACES])
        key[begin : begin + CHUNK_FACES] = _row_hash(rows)
    key.sort()
    if not (key[1:] == key[:-1]).any():
        return np.zeros(len(faces), dtype=bool)
    del key
    first, _ = group_rows(_sorted_rows(faces))
    duplicate = np.ones(len(faces), dtype=bool)
    duplicate[first] = False
    return duplicate


def orientation_flips(
    faces: np.ndarray,
    corner: np.ndarray,
    cross: np.ndarray,
    edges: EdgeStructure,
    component: np.ndarray,
) -> tuple[np.ndarray, int, int]:
    """Faces to flip so every component is consistently oriented and faces outward.

    Parameters
    ----------
    faces : (n, 3) int
    corner : (n, 3) float
        First vertex of each face, relative to the mesh's centre.
    cross : (n, 3) float
        Cross product of each face's edges.
    edges : EdgeStructure
        Of ``faces`` (:func:`meshseg.mesh.geometry.edge_structure`).
    component : (n,) int
        Connected component of each face, numbered from 0.

    Returns
    -------
    flip : (n,) bool
        Faces whose winding to reverse.
    inverted : int
        Components turned outward as a whole.
    non_orientable : int
        Components left as they are because no consistent orientation exists.
    """
    n = len(faces)
    count = int(component.max()) + 1 if n else 0
    flip = np.zeros(n, dtype=bool)
    non_orientable = 0
    if not edges.agree.all():
        # two copies of every face, as it is (f) and flipped (f + n): a consistent
        # pair joins the copies alike, an inconsistent one crosswise
        a, b, agree = edges.pairs[:, 0], edges.pairs[:, 1], edges.agree
        rows = np.r_[a, a + n]
        cols = np.r_[np.where(agree, b, b + n), np.where(agree, b + n, b)]
        graph = sp.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(2 * n, 2 * n))
        _, cover = csgraph.connected_components(graph, directed=False)
        root = np.zeros(count, dtype=np.int64)
        root[component[::-1]] = np.arange(n)[::-1]  # smallest face of each component
        flip = cover[:n] != cover[root[component]]
        bad = np.unique(component[cover[:n] == cover[n:]])
        non_orientable = len(bad)
        flip[np.isin(component, bad)] = False
        # keep the winding most faces of a component already have
        flipped = np.bincount(component, weights=flip, minlength=count)
        flip ^= (flipped > np.bincount(component, minlength=count) / 2)[component]
    sign = np.where(flip, -1.0, 1.0)
    # signed volume about the component's centre c: sum of s (a - c) . N
    area = np.bincount(component, weights=0.5 * row_norms(cross), minlength=count)
    centre = (
        np.stack(
            [np.bincount(component, weights=corner[:, j], minlength=count) for j in range(3)],
            axis=1,
        )
        / np.bincount(component, minlength=count)[:, None]
    )
    signed = cross * sign[:, None]
    volume = np.bincount(component, weights=np.einsum("ij,ij->i", corner, signed), minlength=count)
    moment = np.stack(
        [np.bincount(component, weights=signed[:, j], minlength=count) for j in range(3)], axis=1
    )
    volume = (volume - np.einsum("ij,ij->i", centre, moment)) / 6.0
    inside_out = volume < -OUTWARD_VOLUME * area**1.5 / (6.0 * np.sqrt(np.pi))
    flip ^= inside_out[component]
    return flip, int(inside_out.sum()), non_orientable


def check_mesh(mesh: trimesh.Trimesh, source: str = "<mesh>") -> CheckedMesh:
    """Set aside degenerate, duplicate and dust faces and orient the rest.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        A mesh that passed :func:`meshseg.io.meshes.validate_mesh` (finite
        vertices, faces in range). It is not modified.
    source : str
        Name used in error messages (usually the file).

    Returns
    -------
    CheckedMesh

    Raises
    ------
    MeshError
        When every face is degenerate.
    """
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    shift = unit_shift(vertices, source)
    if shift:  # exact: a power of two changes exponents only
        vertices = np.ldexp(vertices, shift)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    n = len(faces)
    # on a large mesh the edges of all faces are sorted in a thread meanwhile:
    # when no face is set aside (the usual case) that is the structure needed
    all_edges = None
    if n >= THREADED_EDGES_FACES and available_cpus() > 1:
        all_edges = in_thread(edge_structure, faces, name="meshseg-check-edges")
    try:
        low, high = vertices.min(axis=0), vertices.max(axis=0)
        corner, cross = _cross(vertices - (low + high) / 2, faces)
        degenerate = degenerate_faces(faces, cross, float(np.linalg.norm(high - low)))
        duplicate = duplicate_faces(faces) & ~degenerate
        usable = np.flatnonzero(~(degenerate | duplicate))
    except BaseException:
        if all_edges is not None:  # wait for the thread, but raise this error, not its own
            with contextlib.suppress(BaseException):
                all_edges()
        raise
    speculative = all_edges() if all_edges is not None else None
    if len(usable) == 0:
        raise MeshError(
            f"{source}: all {n} faces are degenerate (a repeated vertex or no area); "
            "nothing to segment, give a mesh with at least one proper triangle"
        )
    kept = faces if len(usable) == n else faces[usable]
    if len(usable) < n:
        corner, cross = corner[usable], cross[usable]
    if speculative is not None and len(usable) == n:
        structure = speculative
    else:
        structure = edge_structure(kept)
    component = pair_components(len(kept), structure.pairs)
    count = int(component.max()) + 1
    area = np.bincount(component, weights=row_norms(cross), minlength=count)
    dust = area < DUST_FRACTION * area.max()
    report: dict[str, Any] = {
        "faces": n,
        "degenerate_faces": int(degenerate.sum()),
        "duplicate_faces": int(duplicate.sum()),
        "boundary_edges": structure.boundary_edges,
        "non_manifold_edges": structure.non_manifold_edges,
        "components": count,
        "dust_components": int(dust.sum()),
        "dust_faces": int(dust[component].sum()),
    }
    if dust.any():
        keep = ~dust[component]
        usable, kept, corner, cross = usable[keep], kept[keep], corner[keep], cross[keep]
        structure = edge_structure(kept)
        component = pair_components(len(kept), structure.pairs)
    flip, inverted, non_orientable = orientation_flips(kept, corner, cross, structure, component)
    report["flipped_faces"] = int(flip.sum())
    report["inverted_components"] = inverted
    report["non_orientable_components"] = non_orientable
    report["repairs"] = _repairs(report, n - len(usable))
    report["scale"] = math.ldexp(1.0, shift)
    if len(usable) == n and not flip.any():
        if shift:
            mesh = trimesh.Trimesh(vertices, faces, process=False, validate=False)
        adjacency = MeshAdjacency(structure.pairs, structure.edges, component, structure.slots)
        return CheckedMesh(mesh, None, n, report, shift, adjacency)
    oriented = np.where(flip[:, None], kept[:, [0, 2, 1]], kept)
    used, compact = np.unique(oriented, return_inverse=True)
    working = trimesh.Trimesh(vertices[used], compact.reshape(-1, 3), process=False, validate=False)
    # reversing faces keeps every pair and shared edge, and the renumbering of the
    # vertices keeps their order, so the structure holds for the working mesh too
    # (a reversed face's cells move, but stay distinct: slots remain valid)
    renumber = np.zeros(len(vertices), dtype=np.int64)
    renumber[used] = np.arange(len(used))
    adjacency = MeshAdjacency(
        structure.pairs,
        renumber[structure.edges].astype(structure.edges.dtype),
        component,
        structure.slots,
    )
    core = None if len(usable) == n else usable
    return CheckedMesh(working, core, n, report, shift, adjacency)


def _repairs(report: dict[str, Any], aside: int) -> list[str]:
    """One sentence per repair the check made."""
    repairs = []
    if report["degenerate_faces"]:
        repairs.append(f"{report['degenerate_faces']} degenerate faces (no area) set aside")
    if report["duplicate_faces"]:
        repairs.append(f"{report['duplicate_faces']} duplicate faces set aside")
    if report["dust_components"]:
        repairs.append(
            f"{report['dust_components']} dust components ({report['dust_faces']} faces, each "
            f"under {DUST_FRACTION:.0%} of the largest component's area) set aside"
        )
    if aside:
        repairs[-1] += "; faces set aside take the label of the nearest segmented face"
    if report["flipped_faces"]:
        repairs.append(
            f"{report['flipped_faces']} faces reversed so that every component is consistently "
            "oriented and faces outward"
        )
    if report["non_orientable_components"]:
        repairs.append(
            f"{report['non_orientable_components']} components cannot be oriented "
            "(left as they are)"
        )
    return repairs


def restore_labels(mesh: trimesh.Trimesh, checked: CheckedMesh, labels: np.ndarray) -> np.ndarray:
    """Labels for every face of ``mesh`` from the labels of the checked faces.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The input mesh given to :func:`check_mesh`.
    checked : CheckedMesh
    labels : (m,) int
        One label per face of ``checked.mesh``.

    Returns
    -------
    (n,) int64
        Faces set aside take the label of the face whose centroid is nearest.
    """
    labels = np.asarray(labels, dtype=np.int64)
    if checked.core is None:
        return labels
    vertices = np.ldexp(np.asarray(mesh.vertices, dtype=np.float64), checked.shift)
    faces = np.asarray(mesh.faces)
    out = np.empty(checked.n_faces, dtype=np.int64)
    out[checked.core] = labels
    aside = np.ones(checked.n_faces, dtype=bool)
    aside[checked.core] = False
    centroids = face_centroids(vertices, faces)
    _, nearest = cKDTree(centroids[checked.core]).query(centroids[aside])
    out[aside] = labels[nearest]
    return out
