"""Local thickness of a mesh: the shape diameter function (Shapira, Shamir & Cohen-Or 2008).

From the centroid of every face, rays are cast into the body, inside a cone
around the inward normal; the face's shape diameter is the median length of
the rays that hit the surface. A leg is thin and a torso thick, whatever the
creases between them look like, so the thickness of two parts tells them
apart where the dihedral angles cannot (a leg that joins the body smoothly).

Rays are traced by trimesh: with the ``embreex`` package (a meshseg
dependency on the platforms it has wheels for) Intel's Embree does it;
without it trimesh's own ray tracer
is used, which is much slower but gives the same distances.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import trimesh

from meshseg.mesh.geometry import face_adjacency

#: Rays per face and the cone's full opening angle (degrees); Shapira et al. use 30 and 120.
DEFAULT_RAYS = 16
DEFAULT_CONE = 60.0

#: Faces whose rays decide which side of the surface is inside.
PROBE_FACES = 256

#: Rounds of neighbour averaging of the log thickness before it enters face distances.
SMOOTHING_ROUNDS = 3


def _cone_samples(rays: int, cone: float, rng: np.random.Generator) -> np.ndarray:
    """(rays, 3) unit vectors uniform over the cap of full angle ``cone`` around +z."""
    half = np.deg2rad(cone) / 2.0
    cos_t = 1.0 - rng.uniform(0.0, 1.0, rays) * (1.0 - np.cos(half))
    sin_t = np.sqrt(np.maximum(0.0, 1.0 - cos_t**2))
    phi = rng.uniform(0.0, 2.0 * np.pi, rays)
    return np.stack([sin_t * np.cos(phi), sin_t * np.sin(phi), cos_t], axis=1)


def _cone_directions(normals: np.ndarray, local: np.ndarray) -> np.ndarray:
    """(n * rays, 3): the ``local`` (rays, 3) cap turned around each of the (n, 3) axes."""
    w = normals
    helper = np.where(np.abs(w[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    u = np.cross(w, helper)
    u /= np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-300)
    v = np.cross(w, u)
    directions = (
        local[None, :, 0, None] * u[:, None]
        + local[None, :, 1, None] * v[:, None]
        + local[None, :, 2, None] * w[:, None]
    )
    return directions.reshape(-1, 3)


def _cast(
    mesh: trimesh.Trimesh, centroids: np.ndarray, axes: np.ndarray, local: np.ndarray, step: float
) -> np.ndarray:
    """Hit lengths of the cap of rays around each axis, from each centroid, (n, rays)."""
    directions = _cone_directions(axes, local)
    origins = np.repeat(centroids, len(local), axis=0) + directions * step
    return _hit_lengths(mesh, origins, directions).reshape(len(centroids), len(local))


def _hit_lengths(mesh: trimesh.Trimesh, origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """Distance along each ray to the first surface hit, NaN for a miss, shape (r,)."""
    locations, ray_index, _ = mesh.ray.intersects_location(origins, directions, multiple_hits=False)
    lengths = np.full(len(origins), np.nan)
    if len(ray_index):
        lengths[ray_index] = np.linalg.norm(locations - origins[ray_index], axis=1)
    return lengths


def _fill_missing(mesh: trimesh.Trimesh, values: np.ndarray) -> np.ndarray:
    """Give faces without a value the mean of their valued neighbours, spreading outwards."""
    missing = ~np.isfinite(values)
    if not missing.any():
        return values
    if missing.all():
        return np.ones_like(values)
    n = len(values)
    pairs, _ = face_adjacency(np.asarray(mesh.faces, dtype=np.int64))
    adj = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n)).tocsr()
    adj = adj + adj.T
    out = np.where(missing, 0.0, values)
    known = ~missing
    for _ in range(n):
        todo = ~known
        if not todo.any():
            break
        sums = adj @ np.where(known, out, 0.0)
        counts = adj @ known.astype(np.float64)
        reach = todo & (counts > 0)
        if not reach.any():
            break
        out[reach] = sums[reach] / counts[reach]
        known = known | reach
    out[~known] = float(np.median(values[~missing]))
    return out


def inward_sign(
    mesh: trimesh.Trimesh,
    centroids: np.ndarray,
    normals: np.ndarray,
    local: np.ndarray | None = None,
    step: float | None = None,
) -> float:
    """-1 where the inside lies against the face normals (outward-oriented), +1 along them.

    On a closed, outward-oriented mesh every ray cast against the normal hits the
    surface, and rays along it hit only in concave places; so on up to
    :data:`PROBE_FACES` faces the rays of ``local`` are cast both ways, and the side
    where more of them hit is inside (a tie counts as outward-oriented).

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The mesh, (n,) faces.
    centroids, normals : (n, 3) float
        Face centroids and unit normals.
    local : (r, 3) float, optional
        Unit ray directions around +z, turned around each probed normal; one ray
        straight along the normal when not given.
    step : float, optional
        How far from the centroid each ray starts; 1e-4 of the mean face's size when
        not given.

    Returns
    -------
    float
        -1.0 or 1.0.
    """
    n = len(centroids)
    if n == 0:
        return -1.0
    if local is None:
        local = np.array([[0.0, 0.0, 1.0]])
    if step is None:
        step = 1e-4 * float(np.sqrt(max(mesh.area, 1e-300) / n))
    probe = np.unique(np.linspace(0, n - 1, min(n, PROBE_FACES)).astype(np.int64))
    inward = [
        int(np.isfinite(_cast(mesh, centroids[probe], sign * normals[probe], local, step)).sum())
        for sign in (-1.0, 1.0)
    ]
    return -1.0 if inward[0] >= inward[1] else 1.0


def shape_diameter(
    mesh: trimesh.Trimesh,
    rays: int = DEFAULT_RAYS,
    cone: float = DEFAULT_CONE,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """Shape diameter of every face: the median hit length of rays cast inwards.

    The inward side is found per mesh: on up to :data:`PROBE_FACES` faces
    rays are cast both against and along the normals, and the side where more
    of them hit is taken as inside (so a mesh whose normals point inwards
    gets the same thickness). Faces whose rays all
    miss (at holes in an open mesh) take the mean of their neighbours.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Triangle mesh, (n,) faces.
    rays : int
        Rays per face, at least 1.
    cone : float
        Full opening angle of the cone of rays, in degrees, in (0, 180).
    rng : numpy.random.Generator, optional
        Draws the ray directions (the same directions for every face).

    Returns
    -------
    (n,) float64
        Positive lengths in mesh units.
    """
    rng = np.random.default_rng(0) if rng is None else rng
    faces = np.asarray(mesh.faces, dtype=np.int64)
    n = len(faces)
    if n == 0:
        return np.zeros(0)
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    tri = vertices[faces]
    centroids = tri.mean(axis=1)
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
    step = 1e-4 * float(np.sqrt(max(mesh.area, 1e-300) / n))
    local = _cone_samples(rays, cone, rng)
    sign = inward_sign(mesh, centroids, normals, local, step)
    lengths = _cast(mesh, centroids, sign * normals, local, step)
    valid = np.isfinite(lengths)
    med = np.full(n, np.nan)
    rows = valid.any(axis=1)
    if rows.any():
        med[rows] = np.nanmedian(lengths[rows], axis=1)
    med = np.where(med > 0, med, np.nan)
    return _fill_missing(mesh, med)


def smoothed_log_thickness(
    pairs: np.ndarray, thickness: np.ndarray, rounds: int = SMOOTHING_ROUNDS
) -> np.ndarray:
    """Log shape diameter averaged over each face and its neighbours ``rounds`` times, (n,).

    Parameters
    ----------
    pairs : (m, 2) int
        Adjacent face pairs.
    thickness : (n,) float
        Positive shape diameters (:func:`shape_diameter`).
    rounds : int
        Rounds of averaging; each spreads a face's value one ring further.
    """
    values = np.log(np.maximum(np.asarray(thickness, dtype=np.float64), 1e-300))
    n = len(values)
    adj = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n)).tocsr()
    adj = adj + adj.T + sp.identity(n, format="csr")
    degree = np.asarray(adj.sum(axis=1)).ravel()
    for _ in range(rounds):
        values = (adj @ values) / degree
    return values
