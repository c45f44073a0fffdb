"""Synthetic test meshes with known parts, built without any boolean engine.

Every shape is one closed, consistently oriented, genus-0 triangle surface
(one dual-graph component) whose parts meet at concave creases, together with
the ground-truth part of every face. Shapes are assembled from two pieces of
exact geometry:

* surfaces of revolution: a profile ``(z, rho)`` made of straight and circular
  pieces is sampled into rings of vertices (ring sizes follow the radius so
  triangles stay near-equilateral) and neighbouring rings are stitched; a
  crease always falls on a ring, so it is reproduced exactly;
* a sphere body with circular holes: Fibonacci points on the sphere plus the
  exact hole circles, triangulated by their convex hull; the planar facet the
  hull puts over each circle is removed and the limb's first ring *is* that
  circle, so the limb is stitched in without any gap.

Resolution is set by ``target_faces`` (met within ~3 % from a few thousand
faces up, ~10 % at a few hundred) or directly by ``edge_length``. All
functions are deterministic.

Shapes (defaults)
-----------------
``body_with_limbs()``   sphere body + 4 capsule limbs: 5 parts.
``dumbbell()``          ball, neck, ball: 3 parts.
``bead_chain()``        3 overlapping balls in a row: 3 parts.
``t_shape()``           sphere hub + 3 limbs in a T: 4 parts.
``limbs_with_joints()`` body + 4 limbs, each limb pinched at a joint: 5 coarse
                        parts, 9 fine parts.
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import ConvexHull

_ROW = np.sqrt(3.0) / 2.0  # height of an equilateral triangle with unit edge


@dataclass(frozen=True)
class _Piece:
    """One profile piece: ``point(t)`` for t in [0, 1] gives (z, rho), uniform in arc length."""

    point: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
    length: float
    label: int


def _line(z0: float, r0: float, z1: float, r1: float, label: int) -> _Piece:
    def point(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return z0 + (z1 - z0) * t, r0 + (r1 - r0) * t

    return _Piece(point, float(np.hypot(z1 - z0, r1 - r0)), label)


def _arc(cz: float, radius: float, a0: float, a1: float, label: int) -> _Piece:
    """Arc of the circle centred on the axis at ``cz``: (cz + R cos a, R sin a), a0 -> a1."""

    def point(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a = a0 + (a1 - a0) * t
        return cz + radius * np.cos(a), radius * np.sin(a)

    return _Piece(point, float(radius * abs(a1 - a0)), label)


def _frame(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Right-handed orthonormal frame (e1, e2, axis) with e1 x e2 = axis."""
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(axis, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    return e1, e2, axis


def _ring_size(rho: float, edge: float) -> int:
    return max(3, round(2.0 * np.pi * rho / edge))


def _ring_points(
    frame: tuple[np.ndarray, np.ndarray, np.ndarray],
    z: float,
    rho: float,
    size: int,
    offset: float,
) -> tuple[np.ndarray, np.ndarray]:
    """(size, 3) points of one ring and their azimuths in [0, 2 pi), increasing."""
    e1, e2, axis = frame
    az = offset + 2.0 * np.pi * np.arange(size) / size
    pts = z * axis + rho * (np.cos(az)[:, None] * e1 + np.sin(az)[:, None] * e2)
    return pts, az


def _stitch(a_ids: np.ndarray, a_az: np.ndarray, b_ids: np.ndarray, b_az: np.ndarray) -> np.ndarray:
    """Triangles between a lower ring A and the next ring B, oriented outward.

    Both rings run counter-clockwise about the axis with increasing azimuths
    starting in [0, 2 pi); a ring of one id is a pole. Walks both rings in
    azimuth order, emitting one triangle per step: (a_i, a_i+1, b_j) when A
    advances, (a_i, b_j+1, b_j) when B does.
    """
    m, n = len(a_ids), len(b_ids)
    if m == 1 and n == 1:
        raise ValueError("cannot stitch two poles")
    if m == 1:
        j = np.arange(n)
        return np.column_stack([np.full(n, a_ids[0]), b_ids[(j + 1) % n], b_ids[j]])
    if n == 1:
        i = np.arange(m)
        return np.column_stack([a_ids[i], a_ids[(i + 1) % m], np.full(m, b_ids[0])])
    # next azimuth reached by each step of A (1..m, the last wraps) and of B
    a_next = np.concatenate([a_az[1:], [a_az[0] + 2 * np.pi]])
    b_next = np.concatenate([b_az[1:], [b_az[0] + 2 * np.pi]])
    keys = np.concatenate([a_next, b_next])
    is_a = np.concatenate([np.ones(m, bool), np.zeros(n, bool)])
    order = np.argsort(keys, kind="stable")
    step_a = is_a[order]
    # position on each ring before the step
    i = np.cumsum(step_a) - step_a
    j = np.cumsum(~step_a) - (~step_a)
    tri = np.empty((m + n, 3), dtype=np.int64)
    tri[step_a] = np.column_stack(
        [a_ids[i[step_a] % m], a_ids[(i[step_a] + 1) % m], b_ids[j[step_a] % n]]
    )
    sb = ~step_a
    tri[sb] = np.column_stack([a_ids[i[sb] % m], b_ids[(j[sb] + 1) % n], b_ids[j[sb] % n]])
    return tri


def _sample_profile(pieces: Sequence[_Piece], edge: float) -> tuple[np.ndarray, np.ndarray, list]:
    """Ring positions (z, rho) along the profile and the label of each band between rings."""
    zs: list[float] = []
    rs: list[float] = []
    band_labels: list[int] = []
    for k, piece in enumerate(pieces):
        count = max(1, round(piece.length / (edge * _ROW)))
        t = np.linspace(0.0, 1.0, count + 1)
        z, r = piece.point(t)
        start = 0 if k == 0 else 1  # piece endpoints are shared
        zs.extend(z[start:].tolist())
        rs.extend(np.maximum(r[start:], 0.0).tolist())
        band_labels.extend([piece.label] * count)
    return np.array(zs), np.array(rs), band_labels


def _revolve(
    pieces: Sequence[_Piece],
    frame: tuple[np.ndarray, np.ndarray, np.ndarray],
    origin: np.ndarray,
    edge: float,
    first_ring: tuple[np.ndarray, np.ndarray] | None = None,
    vertex_offset: int = 0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Surface of revolution of a profile running away from ``origin`` along the axis.

    A profile end with radius 0 becomes a pole. When ``first_ring`` (global
    vertex ids, azimuths) is given, the first profile ring is not created but
    taken from there: it must have been made by :func:`_ring_points` with the
    same frame, z, rho and ring size.

    Returns
    -------
    vertices : (v, 3) float64
        New vertices only; their global ids start at ``vertex_offset``.
    faces : (f, 3) int64
        Global vertex ids.
    labels : (f,) int64
    """
    zs, rs, band_labels = _sample_profile(pieces, edge)
    pole_eps = 1e-9 * max(1.0, float(np.max(rs)))
    verts: list[np.ndarray] = []
    rings: list[tuple[np.ndarray, np.ndarray]] = []
    next_id = vertex_offset
    for k, (z, r) in enumerate(zip(zs, rs, strict=True)):
        if k == 0 and first_ring is not None:
            rings.append(first_ring)
            continue
        if r <= pole_eps:
            pts = (origin + z * frame[2])[None, :]
            az = np.zeros(1)
        else:
            size = _ring_size(r, edge)
            pts, az = _ring_points(frame, z, r, size, offset=(k % 2) * np.pi / size)
            pts = pts + origin
        ids = np.arange(next_id, next_id + len(pts))
        next_id += len(pts)
        verts.append(pts)
        rings.append((ids, az))
    faces = []
    labels = []
    for k in range(len(rings) - 1):
        tri = _stitch(rings[k][0], rings[k][1], rings[k + 1][0], rings[k + 1][1])
        faces.append(tri)
        labels.append(np.full(len(tri), band_labels[k], dtype=np.int64))
    vertices = np.concatenate(verts) if verts else np.zeros((0, 3))
    return vertices, np.concatenate(faces), np.concatenate(labels)


def _fibonacci_sphere(count: int) -> np.ndarray:
    """(count, 3) nearly uniform unit vectors."""
    i = np.arange(count) + 0.5
    z = 1.0 - 2.0 * i / count
    phi = i * np.pi * (3.0 - np.sqrt(5.0))
    s = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    return np.column_stack([s * np.cos(phi), s * np.sin(phi), z])


def _spread_directions(count: int) -> np.ndarray:
    """Default limb directions: well spread unit vectors (octahedron-like for small counts)."""
    presets = {
        1: [[0, 0, 1]],
        2: [[0, 0, 1], [0, 0, -1]],
        3: [[1, 0, 0], [-0.5, 0.866, 0], [-0.5, -0.866, 0]],
        4: [[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]],
        5: [[0, 0, 1], [1, 0, -0.3], [-1, 0, -0.3], [0, 1, -0.3], [0, -1, -0.3]],
        6: [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]],
    }
    dirs = np.array(presets[count], dtype=float) if count in presets else _fibonacci_sphere(count)
    return dirs / np.linalg.norm(dirs, axis=1, keepdims=True)


def _limb_pieces(
    base_z: float,
    length: float,
    radius: float,
    labels: Sequence[int],
    joint_depth: float,
    joint_width: float,
) -> list[_Piece]:
    """Profile of a capsule limb from the body surface (z = base_z) outward.

    With one label: a straight wall and a hemispherical cap. With two labels:
    the wall is pinched halfway by a V-shaped groove (a concave crease at the
    groove bottom); the part below the groove gets ``labels[0]``, above it
    (including the cap) ``labels[1]``.
    """
    tip_z = base_z + length
    if len(labels) == 1:
        lower = upper = labels[0]
        walls = [_line(base_z, radius, tip_z, radius, lower)]
    else:
        lower, upper = labels
        mid = base_z + 0.5 * length
        half = joint_width * 0.5
        pinch = radius * (1.0 - joint_depth)
        walls = [
            _line(base_z, radius, mid - half, radius, lower),
            _line(mid - half, radius, mid, pinch, lower),
            _line(mid, pinch, mid + half, radius, upper),
            _line(mid + half, radius, tip_z, radius, upper),
        ]
    return [*walls, _arc(tip_z, radius, np.pi / 2, 0.0, upper)]


def _body_with_limbs_at(
    edge: float,
    directions: np.ndarray,
    body_radius: float,
    limb_radius: float | Sequence[float],
    limb_length: float,
    limb_labels: Sequence[Sequence[int]],
    joint_depth: float,
    joint_width: float,
) -> tuple[trimesh.Trimesh, np.ndarray]:
    radii = np.broadcast_to(np.asarray(limb_radius, dtype=np.float64), (len(directions),))
    theta = np.arcsin(radii / body_radius)
    base_z = body_radius * np.cos(theta)
    cos_sep = directions @ directions.T
    np.fill_diagonal(cos_sep, -1.0)
    margin = 1.5 * edge / body_radius
    if np.any(cos_sep > np.cos(theta[:, None] + theta[None, :] + margin)):
        raise ValueError("limbs overlap: use fewer limbs, a thinner limb_radius or a bigger body")
    frames = [_frame(d) for d in directions]
    # hole circles first, so their vertex ids are known
    circles = []
    circle_pts = []
    offset = 0
    for frame, radius, z in zip(frames, radii, base_z, strict=True):
        size = _ring_size(radius, edge)
        pts, az = _ring_points(frame, z, radius, size, offset=0.0)
        circles.append((np.arange(offset, offset + size), az))
        circle_pts.append(pts)
        offset += size
    n_fib = max(32, round(4 * np.pi * body_radius**2 / (edge * edge * _ROW)))
    fib = _fibonacci_sphere(n_fib)
    # keep Fibonacci points clear of every cap and of its rim
    keep = np.all(fib @ directions.T < np.cos(theta + 0.5 * edge / body_radius)[None, :], axis=1)
    sphere_pts = np.concatenate([*circle_pts, body_radius * fib[keep]])
    hull = ConvexHull(sphere_pts)
    tri = np.asarray(hull.simplices, dtype=np.int64)
    # drop the planar facet over each hole: triangles with all corners on one circle
    circle_of = np.full(len(sphere_pts), -1)
    for c, (ids, _) in enumerate(circles):
        circle_of[ids] = c
    owner = circle_of[tri]
    cap = (owner[:, 0] >= 0) & (owner[:, 0] == owner[:, 1]) & (owner[:, 1] == owner[:, 2])
    tri = tri[~cap]
    # orient outward (the body is convex and centred on the origin)
    corners = sphere_pts[tri]
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    flip = np.einsum("ij,ij->i", normal, corners.mean(axis=1)) < 0
    tri[flip] = tri[flip][:, ::-1]
    all_verts = [sphere_pts]
    all_faces = [tri]
    all_labels = [np.zeros(len(tri), dtype=np.int64)]
    next_id = len(sphere_pts)
    for frame, circle, labels, radius, z in zip(
        frames, circles, limb_labels, radii, base_z, strict=True
    ):
        pieces = _limb_pieces(z, limb_length, radius, labels, joint_depth, joint_width)
        v, f, lab = _revolve(
            pieces, frame, np.zeros(3), edge, first_ring=circle, vertex_offset=next_id
        )
        next_id += len(v)
        all_verts.append(v)
        all_faces.append(f)
        all_labels.append(lab)
    mesh = trimesh.Trimesh(np.concatenate(all_verts), np.concatenate(all_faces), process=False)
    return mesh, np.concatenate(all_labels)


def _resolve_edge(
    build: Callable[[float], tuple],
    target_faces: int | None,
    edge_length: float | None,
    scale: float,
) -> tuple:
    """Build at ``edge_length``, or at the edge length that gives about ``target_faces``."""
    if edge_length is not None:
        return build(float(edge_length))
    if target_faces is None or target_faces < 100:
        raise ValueError("give target_faces >= 100 or an edge_length")
    probe = 0.25 * scale
    count = len(build(probe)[0].faces)
    edge = probe * np.sqrt(count / target_faces)
    best, best_err = None, np.inf
    for _ in range(4):  # ring sizes are integers, so refine a few times at small counts
        result = build(edge)
        count = len(result[0].faces)
        err = abs(count - target_faces) / target_faces
        if err < best_err:
            best, best_err = result, err
        if err <= 0.03:
            break
        edge *= np.sqrt(count / target_faces)
    return best


def body_with_limbs(
    n_limbs: int = 4,
    target_faces: int | None = 2000,
    *,
    edge_length: float | None = None,
    directions: np.ndarray | None = None,
    body_radius: float = 1.0,
    limb_radius: float | Sequence[float] = 0.3,
    limb_length: float = 1.2,
) -> tuple[trimesh.Trimesh, np.ndarray]:
    """A sphere body with ``n_limbs`` capsule limbs attached at concave creases.

    Parameters
    ----------
    n_limbs : int
        Number of limbs (1..~10 with the default radii).
    target_faces : int or None
        Approximate face count (within ~3 %, ~10 % below 1000 faces); ignored
        when ``edge_length`` is given. Scales from a few hundred to millions of faces.
    edge_length : float, optional
        Target triangle edge length instead of a face count.
    directions : (n_limbs, 3) float, optional
        Limb axes; default a well-spread set.
    body_radius, limb_radius, limb_length : float
        Limb length is measured from the body surface to the start of the cap;
        ``limb_radius`` may also give one radius per limb.

    Returns
    -------
    mesh : trimesh.Trimesh
    labels : (n,) int64
        0 on the body, ``i`` on limb ``i`` (1..n_limbs).
    """
    dirs = _spread_directions(n_limbs) if directions is None else np.asarray(directions, float)
    dirs = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    labels = [[i + 1] for i in range(len(dirs))]

    def build(edge: float) -> tuple[trimesh.Trimesh, np.ndarray]:
        return _body_with_limbs_at(
            edge, dirs, body_radius, limb_radius, limb_length, labels, 0.0, 0.0
        )

    return _resolve_edge(build, target_faces, edge_length, body_radius)


def t_shape(
    target_faces: int | None = 2000, *, edge_length: float | None = None
) -> tuple[trimesh.Trimesh, np.ndarray]:
    """A T: a sphere hub with two long arms left and right and a stem downward.

    Returns ``(mesh, labels)`` with 4 parts: hub 0, arms 1 and 2, stem 3.
    """
    dirs = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 0, -1.0]])
    return body_with_limbs(
        3,
        target_faces,
        edge_length=edge_length,
        directions=dirs,
        body_radius=0.8,
        limb_radius=0.35,
        limb_length=1.6,
    )


def limbs_with_joints(
    n_limbs: int = 4,
    target_faces: int | None = 3000,
    *,
    edge_length: float | None = None,
    directions: np.ndarray | None = None,
    body_radius: float = 1.0,
    limb_radius: float = 0.3,
    limb_length: float = 2.0,
    joint_depth: float = 0.35,
    joint_width: float = 0.5,
) -> tuple[trimesh.Trimesh, np.ndarray, np.ndarray]:
    """Parts within parts: a sphere body whose limbs are each pinched at a joint.

    The joint is a V-shaped groove halfway along the limb (radius reduced by
    ``joint_depth``), a concave crease inside the limb, weaker than the crease
    where the limb meets the body.

    Returns
    -------
    mesh : trimesh.Trimesh
    coarse_labels : (n,) int64
        Body 0, limb ``i`` (whole) ``i`` for i in 1..n_limbs.
    fine_labels : (n,) int64
        Body 0, limb ``i`` lower segment ``2i - 1``, upper segment ``2i``.
    """
    dirs = _spread_directions(n_limbs) if directions is None else np.asarray(directions, float)
    dirs = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    labels = [[2 * i + 1, 2 * i + 2] for i in range(len(dirs))]

    def build(edge: float) -> tuple[trimesh.Trimesh, np.ndarray]:
        return _body_with_limbs_at(
            edge, dirs, body_radius, limb_radius, limb_length, labels, joint_depth, joint_width
        )

    mesh, fine = _resolve_edge(build, target_faces, edge_length, body_radius)
    coarse = (fine + 1) // 2
    return mesh, coarse, fine


def _revolved_shape(pieces: Sequence[_Piece], edge: float) -> tuple[trimesh.Trimesh, np.ndarray]:
    v, f, lab = _revolve(pieces, _frame(np.array([0.0, 0.0, 1.0])), np.zeros(3), edge)
    return trimesh.Trimesh(v, f, process=False), lab


def dumbbell(
    target_faces: int | None = 2000,
    *,
    edge_length: float | None = None,
    ball_radius: float = 1.0,
    neck_radius: float = 0.3,
    neck_length: float = 1.5,
) -> tuple[trimesh.Trimesh, np.ndarray]:
    """Two balls joined by a thin cylindrical neck, along z.

    Returns ``(mesh, labels)``: ball 0, neck 1, ball 2 (3 parts; merge the
    neck into a ball for a 2-part reading).
    """
    offset = np.sqrt(ball_radius**2 - neck_radius**2)
    half = 0.5 * neck_length
    c0, c1 = -half - offset, half + offset
    a = np.arcsin(neck_radius / ball_radius)
    pieces = [
        _arc(c0, ball_radius, np.pi, a, 0),
        _line(-half, neck_radius, half, neck_radius, 1),
        _arc(c1, ball_radius, np.pi - a, 0.0, 2),
    ]
    return _resolve_edge(
        lambda e: _revolved_shape(pieces, e), target_faces, edge_length, ball_radius
    )


def bead_chain(
    radii: Sequence[float] = (1.0, 0.85, 0.7),
    target_faces: int | None = 2000,
    *,
    edge_length: float | None = None,
    overlap: float = 0.25,
) -> tuple[trimesh.Trimesh, np.ndarray]:
    """Overlapping balls in a row along z (a snowman for the default radii).

    Consecutive balls overlap by ``overlap`` times the smaller radius, so each
    pair meets at a circular concave crease.

    Returns ``(mesh, labels)`` with ball ``i`` labelled ``i`` (``len(radii)`` parts).
    """
    radii = [float(r) for r in radii]
    if len(radii) < 1:
        raise ValueError("need at least one radius")
    centers = [0.0]
    for r0, r1 in itertools.pairwise(radii):
        centers.append(centers[-1] + r0 + r1 - overlap * min(r0, r1))
    # angle (from +z about each centre) where ball i meets ball i + 1
    top = []  # angle on ball i of the crease with ball i+1
    bottom = []  # angle on ball i+1 of the same crease
    for i in range(len(radii) - 1):
        d = centers[i + 1] - centers[i]
        x = (d * d + radii[i] ** 2 - radii[i + 1] ** 2) / (2 * d)  # crease plane from centre i
        top.append(np.arccos(x / radii[i]))
        bottom.append(np.arccos((x - d) / radii[i + 1]))
    pieces = []
    for i, (c, r) in enumerate(zip(centers, radii, strict=True)):
        a0 = np.pi if i == 0 else bottom[i - 1]
        a1 = 0.0 if i == len(radii) - 1 else top[i]
        pieces.append(_arc(c, r, a0, a1, i))
    return _resolve_edge(
        lambda e: _revolved_shape(pieces, e), target_faces, edge_length, max(radii)
    )


def limbs_off_file(folder, n_limbs: int = 4, target_faces: int = 2500):
    """Write :func:`body_with_limbs` as ``folder/limbs.off``; returns ``(path, labels)``."""
    from pathlib import Path

    mesh, labels = body_with_limbs(n_limbs, target_faces)
    path = Path(folder) / "limbs.off"
    path.write_text(trimesh.exchange.off.export_off(mesh))
    return path, labels


def smooth_limb(
    target_faces: int = 20000, noise: float = 0.0, seed: int = 0
) -> tuple[trimesh.Trimesh, float]:
    """A ball (radius 1) whose top flows into a limb with no crease, along z.

    The profile blends the sphere into a limb of radius 0.32 (widening to 0.42
    towards its rounded tip) with smoothsteps, so the surface is smooth
    everywhere and the limb's base has no concave edge to follow. A fine
    surface of revolution is decimated to ``target_faces`` by
    fast-simplification, which leaves an irregular triangulation (no ring of
    edges to cut along). ``noise`` moves every vertex along its normal by a
    normal random amount with that standard deviation (ball radius 1).

    The clean surface is made once per ``target_faces`` (0.5 s: the fine
    surface has 460,000 faces) and each call gets a mesh of its own copy.

    Returns ``(mesh, neck_z)``: the mesh and the height of the thinnest
    circle between ball and limb.
    """
    vertices, faces, neck_z = _smooth_limb_surface(target_faces)
    mesh = trimesh.Trimesh(vertices.copy(), faces.copy(), process=False)
    if noise:
        rng = np.random.default_rng(seed)
        offset = rng.normal(0.0, noise, (len(mesh.vertices), 1))
        mesh = trimesh.Trimesh(mesh.vertices + mesh.vertex_normals * offset, mesh.faces)
    return mesh, neck_z


@functools.cache
def _smooth_limb_surface(target_faces: int) -> tuple[np.ndarray, np.ndarray, float]:
    """The clean surface of :func:`smooth_limb`: vertices (n, 3), faces (m, 3), neck height.

    The arrays are read-only: :func:`smooth_limb` hands out copies.
    """
    import fast_simplification

    def smoothstep(t: np.ndarray) -> np.ndarray:
        t = np.clip(t, 0.0, 1.0)
        return t * t * (3.0 - 2.0 * t)

    z = np.linspace(-1.0, 2.6, 900)
    ball = np.sqrt(np.clip(1.0 - z**2, 0.0, None))
    limb = 0.32 + 0.10 * smoothstep((z - 1.3) / 0.6)
    blend = smoothstep((z - 0.55) / 0.55)
    rho = (1.0 - blend) * ball + blend * limb
    tip = z > 2.18
    rho[tip] = np.sqrt(np.clip(0.42**2 - (z[tip] - 2.18) ** 2, 0.0, None))
    keep = rho > 1e-6
    z, rho = z[keep], rho[keep]
    middle = (z > 0.5) & (z < 1.9)
    neck_z = float(z[middle][np.argmin(rho[middle])])
    profile = np.vstack([[0.0, -1.0], np.column_stack([rho, z]), [0.0, 2.6]])
    fine = trimesh.creation.revolve(profile, sections=256)
    fine.merge_vertices()
    ratio = 1.0 - target_faces / len(fine.faces)
    v, f = fast_simplification.simplify(
        np.asarray(fine.vertices, np.float32), np.asarray(fine.faces, np.int64), ratio
    )
    mesh = trimesh.Trimesh(np.asarray(v, np.float64), f, process=True)
    vertices, faces = np.array(mesh.vertices), np.array(mesh.faces)
    vertices.flags.writeable = faces.flags.writeable = False
    return vertices, faces, neck_z
