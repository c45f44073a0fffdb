"""Line of sight between the pieces of a mesh: how convex two pieces are together.

A part of a shape is nearly convex: any two points of a finger see each other
through the inside of the finger, while a point on a finger and one on the palm
often do not (the straight segment between them leaves the body). Kaick et
al. (2014, "Shape segmentation by approximate convexity analysis") and Asafi
et al. (2013, "Weak convex decomposition by lines-of-sight") cut shapes into
parts by this test. Here it weighs how much two adjacent pieces belong
together: the merge stage adds ``weight * max(0, own - visibility)`` to their
boundary's salience (:func:`meshseg.algorithms.parts.merge_tree`), so a piece
that sees its neighbour well (two slabs of a leg) merges early, and a
protrusion that hides from it (a finger on a palm) stays apart, whatever its
crease looks like.

For every pair of pieces ``p, q``, ``samples`` face pairs are drawn (a face of
each, in proportion to its area), and the segment between the two faces,
both moved a little inside the surface, is traced: it counts as visible when
it meets no surface on the way. ``visibility[p, q]`` is the share of visible
segments, and ``visibility[p, p]`` the same within one piece. Merged pieces
combine by area (:func:`meshseg.algorithms.parts.merge_tree` keeps the
area-weighted sums), so nothing is traced again while merging.

What counts is how much less two pieces see each other than the less convex
of them sees itself: the slabs of a thin curved wall (a cup, a vase) hide
from each other across the hollow, but each hides from itself as much, so
the wall is not cut into its slabs; likewise a slab of a thin part that
bends (a tentacle) and the next one. The larger of the two (the more convex
piece) cut more of those (docs/quality.md, "Parts that see each other").
"""

from __future__ import annotations

import numpy as np
import trimesh

from meshseg.algorithms.thickness import inward_sign
from meshseg.errors import StageError

#: Face pairs traced for every pair of pieces.
DEFAULT_SAMPLES = 64
#: How far inside the surface a segment's ends are moved, in units of the mean face's size.
INSET = 0.05
#: Rays per batch: about 100 MB of temporaries (30 pieces and 64 samples are 30,000 rays).
CHUNK_RAYS = 500_000


def piece_visibility(
    mesh: trimesh.Trimesh,
    pieces: np.ndarray,
    samples: int = DEFAULT_SAMPLES,
    rng: np.random.Generator | None = None,
    chunk: int = CHUNK_RAYS,
) -> np.ndarray:
    """Share of face pairs of every two pieces that see each other through the inside.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The mesh, (n,) faces. Its inside is found as in
        :func:`meshseg.algorithms.thickness.shape_diameter`, so inward-facing
        normals give the same result.
    pieces : (n,) int
        Piece of every face, ``0 .. m-1``, every piece non-empty.
    samples : int
        Face pairs traced per pair of pieces, at least 1.
    rng : numpy.random.Generator, optional
        Draws the faces.
    chunk : int
        Rays traced per batch (whole pairs of pieces per batch, at least one): the memory
        stays bounded when there are many pieces, and the result does not depend on it.

    Returns
    -------
    (m, m) float64
        Symmetric, in [0, 1]. The diagonal is each piece's own: the share of its
        face pairs that see each other (1 for a convex piece, low for a curved
        thin wall).
    """
    rng = np.random.default_rng(0) if rng is None else rng
    if samples < 1:
        raise StageError(f"visibility samples must be at least 1, got {samples}")
    faces = np.asarray(mesh.faces, dtype=np.int64)
    pieces = np.asarray(pieces, dtype=np.int64)
    n = len(faces)
    if pieces.shape != (n,):
        raise StageError(f"pieces has shape {pieces.shape}, the mesh has {n} faces")
    m = int(pieces.max()) + 1 if n else 0
    out = np.ones((m, m))
    if m == 0:
        return out
    tri = np.asarray(mesh.vertices, dtype=np.float64)[faces]
    centroids = tri.mean(axis=1)
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = 0.5 * np.linalg.norm(normals, axis=1)
    normals /= np.maximum(2.0 * area[:, None], 1e-300)
    scale = float(np.sqrt(max(area.sum(), 1e-300) / n))
    inset = INSET * scale
    inner = centroids + inward_sign(mesh, centroids, normals) * normals * inset

    order = np.argsort(pieces, kind="stable")
    starts = np.searchsorted(pieces[order], np.arange(m + 1))
    if np.any(np.diff(starts) == 0):
        raise StageError("every piece needs at least one face")
    picks = np.empty((2, m, samples), dtype=np.int64)  # two draws: a piece against itself
    for p in range(m):
        members = order[starts[p] : starts[p + 1]]
        weight = area[members]
        total = weight.sum()
        chance = weight / total if total > 0 else None
        picks[:, p] = rng.choice(members, size=(2, samples), p=chance)

    rows, cols = np.triu_indices(m)
    seen = np.empty(len(rows))
    step = max(1, chunk // samples)  # pairs per batch of rays: bounded memory for many pieces
    for lo in range(0, len(rows), step):
        r, c = rows[lo : lo + step], cols[lo : lo + step]
        seen[lo : lo + step] = _seen_shares(mesh, inner[picks[0, r]], inner[picks[1, c]], inset)
    out[rows, cols] = seen
    out[cols, rows] = seen
    return out


def _seen_shares(
    mesh: trimesh.Trimesh, origins: np.ndarray, targets: np.ndarray, inset: float
) -> np.ndarray:
    """Share of the segments ``origins[k, s] -> targets[k, s]`` that meet no surface, (k,).

    ``origins`` and ``targets`` are (k, samples, 3); a segment is clear when the first hit
    along it lies no nearer than its length less twice ``inset`` (its ends are that far
    inside the surface).
    """
    pairs, samples = origins.shape[:2]
    start = origins.reshape(-1, 3)
    span = targets.reshape(-1, 3) - start
    length = np.linalg.norm(span, axis=1)
    directions = span / np.maximum(length[:, None], 1e-300)
    locations, ray_index, _ = mesh.ray.intersects_location(start, directions, multiple_hits=False)
    hit = np.full(len(start), np.inf)
    if len(ray_index):
        hit[ray_index] = np.linalg.norm(locations - start[ray_index], axis=1)
    return (hit >= length - 2.0 * inset).reshape(pairs, samples).mean(axis=1)
