"""Headless pictures of a mesh colored by segment: a software z-buffer rasterizer.

No display, OpenGL or VTK: triangles are rasterized in numpy, scanline style
but vectorized. Every row of a triangle's screen bounding box gets the exact
span of pixel centers inside the triangle (from its three edge functions);
the spans are expanded into pixels in batches, to bound memory; and the
nearest triangle per pixel wins through ``np.maximum.at`` on a packed
``depth << 32 | face`` key. Depth order is exact per pixel, unlike a painter's
algorithm; only exact depth ties depend on the face order (the higher index wins).

Shading is flat Lambert with a headlight (a light that moves with the camera,
slightly above and left of the view direction) plus ambient, lit from both
sides so open meshes read too. Thin dark lines mark segment boundaries and the
silhouette.

Projection is orthographic with the file's +Y up; the "front" view looks down
-Z. ``up`` names another axis of the file, or ``"auto"`` turns the mesh into its
principal axes first (the browser viewer's start frame). Each view fits the
mesh's projection into the square image with a margin.

Colors are :mod:`meshseg.render.colors`, views :mod:`meshseg.render.views`, and
contact sheets and PNG files :mod:`meshseg.render.sheet`.
"""

from __future__ import annotations

import itertools
import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import trimesh

from meshseg.errors import MeshsegError
from meshseg.labels import as_labels
from meshseg.render.colors import segment_colors
from meshseg.render.views import DEFAULT_VIEWS, resolve_views, up_rotation, view_rotation
from meshseg.resources import check_memory

logger = logging.getLogger(__name__)

_AMBIENT = 0.28
_LIGHT = np.array([-0.25, 0.35, 1.0]) / np.linalg.norm([-0.25, 0.35, 1.0])
_LINE_FACTOR = 0.45
_INSIDE_EPS = 1e-7
_DEPTH_LEVELS = 2**31 - 1
_DEFAULT_CHUNK = 1 << 21

# --------------------------------------------------------------------------- validation


@dataclass(frozen=True)
class _Mesh:
    """A validated mesh laid out for rasterizing: one contiguous array per coordinate.

    ``xyz`` (3, n) holds only vertices used by faces; ``corners`` (3, m) indexes it;
    ``normal`` (3, m) holds unit face normals (zero for degenerate faces).
    """

    xyz: np.ndarray
    corners: np.ndarray
    normal: np.ndarray

    @property
    def n_faces(self) -> int:
        return self.corners.shape[1]


def _prepare(vertices: np.ndarray, faces: np.ndarray) -> _Mesh:
    """Validate a vertex and face array; MeshsegError on bad input."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3:
        raise MeshsegError(f"vertices must have shape (n, 3), got {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3:
        raise MeshsegError(f"faces must have shape (m, 3) (triangles only), got {f.shape}")
    if f.shape[0] == 0:
        raise MeshsegError("the mesh has no faces; nothing to render")
    if f.dtype.kind not in "iu":
        raise MeshsegError(f"faces must hold integer vertex indices, got dtype {f.dtype}")
    corners = f.T.astype(np.int64)
    lo, hi = int(corners.min()), int(corners.max())
    if lo < 0 or hi >= v.shape[0]:
        raise MeshsegError(
            f"faces reference vertex {lo if lo < 0 else hi} but the mesh has {v.shape[0]} vertices"
        )
    used = np.zeros(len(v), dtype=bool)
    used[corners.ravel()] = True
    xyz = np.ascontiguousarray(v[used].T)
    if not np.all(np.isfinite(xyz)):
        raise MeshsegError("vertices used by faces contain NaN or infinite coordinates")
    corners = (np.cumsum(used) - 1)[corners]
    p0, p1, p2 = xyz[:, corners[0]], xyz[:, corners[1]], xyz[:, corners[2]]
    e1, e2 = p1 - p0, p2 - p0
    normal = np.stack(
        [
            e1[1] * e2[2] - e1[2] * e2[1],
            e1[2] * e2[0] - e1[0] * e2[2],
            e1[0] * e2[1] - e1[1] * e2[0],
        ]
    )
    length = np.sqrt((normal * normal).sum(axis=0))
    normal /= np.where(length > 0, length, 1.0)
    return _Mesh(xyz=xyz, corners=corners, normal=normal)


def _check_labels(labels: np.ndarray | Sequence[int], n_faces: int) -> np.ndarray:
    arr = as_labels(labels)
    if arr.size != n_faces:
        raise MeshsegError(
            f"labels has {arr.size} entries but the mesh has {n_faces} faces; "
            "pass exactly one label per face"
        )
    return arr


def _check_size(size: int) -> int:
    if isinstance(size, bool) or not isinstance(size, int | np.integer) or not 8 <= size <= 8192:
        raise MeshsegError(f"size must be an integer number of pixels in 8..8192, got {size!r}")
    return int(size)


def _check_margin(margin: float) -> float:
    if not 0.0 <= margin < 0.5:
        raise MeshsegError(f"margin must be in [0, 0.5), got {margin!r}")
    return float(margin)


def _check_background(background: Sequence[int]) -> np.ndarray:
    bg = np.asarray(background)
    if bg.shape != (3,) or bg.dtype.kind not in "iu" or bg.min() < 0 or bg.max() > 255:
        raise MeshsegError(f"background must be an (r, g, b) triple of 0..255, got {background!r}")
    return bg.astype(np.uint8)


# --------------------------------------------------------------------------- rasterizer


def face_id_image(
    vertices: np.ndarray,
    faces: np.ndarray,
    view: str | tuple[float, float] = "front",
    size: int = 600,
    up: str = "+y",
    margin: float = 0.05,
    chunk_pixels: int = _DEFAULT_CHUNK,
) -> np.ndarray:
    """Index of the visible face at every pixel (exact per-pixel z-buffer).

    Parameters
    ----------
    vertices : (n, 3) float
        Vertex positions.
    faces : (m, 3) int
        Triangles as vertex indices.
    view : str or (float, float)
        View name (see :data:`VIEWS`) or ``(azimuth, elevation)`` in degrees.
    size : int
        Width and height of the image in pixels.
    up : str
        ``"auto"`` (the mesh's principal axes) or the file's up axis (see
        :func:`up_rotation`).
    margin : float
        Fraction of the image left empty on each side.
    chunk_pixels : int
        Pixels expanded per batch (and half as many bounding-box rows); bounds
        the working memory to roughly 100 bytes times this.

    Returns
    -------
    ids : (size, size) int64
        Face index seen at each pixel (row 0 at the top), -1 for background.
    """
    mesh = _prepare(vertices, faces)
    size = _check_size(size)
    rotation = view_rotation(view, up_rotation(up, vertices, faces))
    ids, _ = _rasterize(mesh, rotation, size, _check_margin(margin), max(1024, int(chunk_pixels)))
    return ids


def _rasterize(
    mesh: _Mesh, rotation: np.ndarray, size: int, margin: float, chunk: int
) -> tuple[np.ndarray, np.ndarray]:
    """Face id per pixel and the flat-shading intensity of every face.

    Scanline rasterization, vectorized: each triangle's bounding-box rows become
    row items, each row item's exact span of covered pixel centers comes from
    the triangle's three edge functions, and the spans are expanded into pixels
    in batches of about ``chunk``. Depth is a plane per triangle, quantised to
    31 bits and packed above the face index so ``np.maximum.at`` keeps the
    nearest face per pixel (ties go to the higher face index).
    """
    x, y, z = mesh.xyz
    cam = [rotation[i, 0] * x + rotation[i, 1] * y + rotation[i, 2] * z for i in range(3)]
    lo = np.array([c.min() for c in cam])
    hi = np.array([c.max() for c in cam])
    extent = float(np.max(hi[:2] - lo[:2]))
    scale = size * (1.0 - 2.0 * margin) / extent if extent > 0 else 1.0
    center = (lo[:2] + hi[:2]) / 2.0
    zscale = _DEPTH_LEVELS / (hi[2] - lo[2]) if hi[2] > lo[2] else 0.0
    # Screen: x right, y down, in pixels; pixel (row r, column c) has its center at (c+.5, r+.5).
    sx = (cam[0] - center[0]) * scale + size / 2.0
    sy = size / 2.0 - (cam[1] - center[1]) * scale
    sz = (cam[2] - lo[2]) * zscale
    i0, i1, i2 = mesh.corners
    ax, bx, cx = sx[i0], sx[i1], sx[i2]
    ay, by, cy = sy[i0], sy[i1], sy[i2]
    za, zb, zc = sz[i0], sz[i1], sz[i2]

    det = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    valid = np.abs(det) > 1e-12
    inv = np.where(valid, 1.0 / np.where(valid, det, 1.0), 0.0)
    # Barycentric weights of b (u) and c (w) as planes over the screen: u = Au x + Bu y + Cu.
    au, bu = (cy - ay) * inv, -(cx - ax) * inv
    aw, bw = -(by - ay) * inv, (bx - ax) * inv
    cu, cw = -(ax * au + ay * bu), -(ax * aw + ay * bw)
    # The three edge functions (weights of b, c, a) as x-slope, y-slope and constant.
    edge_x = (au, aw, -(au + aw))
    edge_y = (bu, bw, -(bu + bw))
    edge_c = (cu + _INSIDE_EPS, cw + _INSIDE_EPS, 1.0 + _INSIDE_EPS - (cu + cw))
    dzb, dzc = zb - za, zc - za
    depth_x = au * dzb + aw * dzc
    depth_y = bu * dzb + bw * dzc
    depth_c = za + cu * dzb + cw * dzc

    xmin = np.ceil(np.minimum(np.minimum(ax, bx), cx) - 0.5).astype(np.int64)
    xmax = np.floor(np.maximum(np.maximum(ax, bx), cx) - 0.5).astype(np.int64)
    ymin = np.ceil(np.minimum(np.minimum(ay, by), cy) - 0.5).astype(np.int64)
    ymax = np.floor(np.maximum(np.maximum(ay, by), cy) - 0.5).astype(np.int64)
    xmin, ymin = np.maximum(xmin, 0), np.maximum(ymin, 0)
    xmax, ymax = np.minimum(xmax, size - 1), np.minimum(ymax, size - 1)
    live = valid & (xmax >= xmin) & (ymax >= ymin)
    face = np.flatnonzero(live)
    rows = ymax[face] - ymin[face] + 1

    zbuf = np.full(size * size, -1, dtype=np.int64)
    cum = np.cumsum(rows)
    total_rows = int(cum[-1]) if cum.size else 0
    row_budget = max(1, chunk // 2)
    cuts = np.searchsorted(cum, np.arange(row_budget, total_rows, row_budget), side="right")
    bounds = np.unique(np.concatenate([[0], cuts, [face.size]]))
    candidates = 0
    for s, e in itertools.pairwise(bounds):
        rf, ry, start, count = _row_spans(
            face[s:e], rows[s:e], ymin, xmin, xmax, edge_x, edge_y, edge_c
        )
        row_depth = depth_y[rf] * (ry + 0.5) + depth_c[rf] + depth_x[rf] * (start + 0.5)
        candidates += _fill_spans(rf, ry * size + start, count, row_depth, depth_x[rf], chunk, zbuf)
    logger.debug("rasterized %d faces: %d rows, %d pixels", mesh.n_faces, total_rows, candidates)

    ids = np.where(zbuf >= 0, zbuf & 0xFFFFFFFF, -1).reshape(size, size)
    # Flat two-sided Lambert shading with a headlight (the light turns with the camera).
    light = rotation.T @ _LIGHT
    nx, ny, nz = mesh.normal
    lambert = np.abs(light[0] * nx + light[1] * ny + light[2] * nz)
    intensity = _AMBIENT + (1.0 - _AMBIENT) * np.minimum(lambert, 1.0)
    return ids, intensity


def _row_spans(
    face: np.ndarray,
    rows: np.ndarray,
    ymin: np.ndarray,
    xmin: np.ndarray,
    xmax: np.ndarray,
    edge_x: tuple[np.ndarray, np.ndarray, np.ndarray],
    edge_y: tuple[np.ndarray, np.ndarray, np.ndarray],
    edge_c: tuple[np.ndarray, np.ndarray, np.ndarray],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Covered pixel span of every bounding-box row of some triangles.

    Returns the face, row, first column and pixel count of each non-empty span.
    """
    rf = np.repeat(face, rows)
    first = np.cumsum(rows) - rows
    ry = np.repeat(ymin[face] - first, rows) + np.arange(rf.size)
    yc = ry + 0.5
    left = np.full(rf.size, -np.inf)
    right = np.full(rf.size, np.inf)
    blocked = np.zeros(rf.size, dtype=bool)
    # Edge i at this row: slope * x + offset >= 0 (offset includes the tolerance).
    for i in range(3):
        slope = edge_x[i][rf]
        offset = edge_y[i][rf] * yc + edge_c[i][rf]
        with np.errstate(divide="ignore", invalid="ignore"):
            cross_at = -offset / slope
        np.maximum(left, cross_at, out=left, where=slope > 0)
        np.minimum(right, cross_at, out=right, where=slope < 0)
        blocked |= (slope == 0) & (offset < 0)
    start = np.maximum(np.ceil(left - 0.5), xmin[rf]).astype(np.int64)
    stop = np.minimum(np.floor(right - 0.5), xmax[rf]).astype(np.int64)
    count = np.where(blocked, 0, stop - start + 1)
    keep = count > 0
    return rf[keep], ry[keep], start[keep], count[keep]


def _fill_spans(
    face: np.ndarray,
    pixel0: np.ndarray,
    count: np.ndarray,
    depth0: np.ndarray,
    depth_step: np.ndarray,
    chunk: int,
    zbuf: np.ndarray,
) -> int:
    """Expand spans into pixels (batches of about ``chunk``) and merge them into ``zbuf``.

    Returns the number of pixels written.
    """
    cum = np.cumsum(count)
    total = int(cum[-1]) if cum.size else 0
    cuts = np.searchsorted(cum, np.arange(chunk, total, chunk), side="right")
    bounds = np.unique(np.concatenate([[0], cuts, [count.size]]))
    for s, e in itertools.pairwise(bounds):
        n = count[s:e]
        first = np.cumsum(n) - n
        step = np.arange(int(n.sum()), dtype=np.int64) - np.repeat(first, n)
        depth = np.repeat(depth0[s:e], n) + np.repeat(depth_step[s:e], n) * step
        key = (np.clip(depth, 0, _DEPTH_LEVELS).astype(np.int64) << 32) | np.repeat(face[s:e], n)
        np.maximum.at(zbuf, np.repeat(pixel0[s:e], n) + step, key)
    return total


def _compose(
    ids: np.ndarray,
    face_rgb: np.ndarray,
    intensity: np.ndarray,
    key: np.ndarray,
    background: np.ndarray,
    lines: bool,
) -> np.ndarray:
    """Shade visible faces, draw boundary and silhouette lines, fill the background."""
    n = len(face_rgb)
    # Color table: row 0 background, rows 1..n lit faces, rows n+1.. the same faces darkened.
    lit = face_rgb.astype(np.float64) * intensity[:, None]
    table = np.empty((2 * n + 1, 3), dtype=np.uint8)
    table[0] = background
    table[1 : n + 1] = np.clip(np.rint(lit), 0, 255)
    table[n + 1 :] = np.clip(np.rint(lit * _LINE_FACTOR), 0, 255)
    index = ids + 1
    if lines:
        fg = ids >= 0
        seg = np.where(fg, key[np.maximum(ids, 0)], -1)
        line = np.zeros_like(fg)
        # One-pixel segment boundaries: mark the pixel whose right/lower neighbour differs.
        line[:, :-1] = (seg[:, :-1] != seg[:, 1:]) & fg[:, 1:]
        line[:-1, :] |= (seg[:-1, :] != seg[1:, :]) & fg[1:, :]
        # Silhouette: foreground pixels touching the background (or the image border).
        pad = np.pad(fg, 1, constant_values=False)
        line |= ~(pad[:-2, 1:-1] & pad[2:, 1:-1] & pad[1:-1, :-2] & pad[1:-1, 2:])
        line &= fg
        index = index + line * n
    return table[index]


# --------------------------------------------------------------------------- public renderers


def render_face_colors(
    vertices: np.ndarray,
    faces: np.ndarray,
    face_colors: np.ndarray,
    view: str | tuple[float, float] = "front",
    size: int = 600,
    background: Sequence[int] = (255, 255, 255),
    lines: bool = True,
    up: str = "+y",
    margin: float = 0.05,
) -> np.ndarray:
    """Render one view of a mesh with a given color per face.

    Parameters
    ----------
    vertices : (n, 3) float
        Vertex positions (+Y up).
    faces : (m, 3) int
        Triangles.
    face_colors : (m, 3) uint8
        Unshaded RGB per face; faces of different colors get a dark line between them.
    view : str or (float, float)
        View name (see :data:`VIEWS`) or ``(azimuth, elevation)`` in degrees.
    size : int
        Image width and height in pixels.
    background : (3,) int
        Background RGB.
    lines : bool
        Darken color boundaries and the silhouette.
    up : str
        ``"auto"`` (the mesh's principal axes) or the file's up axis (see
        :func:`up_rotation`).
    margin : float
        Fraction of the image left empty on each side.

    Returns
    -------
    image : (size, size, 3) uint8
        The picture, row 0 at the top.
    """
    mesh = _prepare(vertices, faces)
    size = _check_size(size)
    bg = _check_background(background)
    colors = np.asarray(face_colors)
    if colors.shape != (mesh.n_faces, 3):
        raise MeshsegError(
            f"face_colors must have shape ({mesh.n_faces}, 3), one RGB per face, got {colors.shape}"
        )
    colors = np.clip(colors, 0, 255).astype(np.uint8)
    key = (
        (colors[:, 0].astype(np.int64) << 16) | (colors[:, 1].astype(np.int64) << 8) | colors[:, 2]
    )
    rotation = view_rotation(view, up_rotation(up, vertices, faces))
    ids, intensity = _rasterize(mesh, rotation, size, _check_margin(margin), _DEFAULT_CHUNK)
    return _compose(ids, colors, intensity, key, bg, lines)


#: Peak bytes per pixel of a render: face ids, depth and intensity buffers and the image.
RENDER_BYTES_PER_PIXEL = 40


def render_labels(
    vertices: np.ndarray,
    faces: np.ndarray,
    labels: np.ndarray | Sequence[int],
    views: str | Sequence[str | tuple[float, float]] | None = DEFAULT_VIEWS,
    size: int = 600,
    background: Sequence[int] = (255, 255, 255),
    lines: bool = True,
    up: str = "+y",
    margin: float = 0.05,
) -> np.ndarray:
    """Render a segmentation: views side by side, each face in its segment's color.

    Parameters
    ----------
    vertices : (n, 3) float
        Vertex positions (+Y up).
    faces : (m, 3) int
        Triangles.
    labels : (m,) int
        Segment id per face; colors come from :func:`segment_colors`.
    views : str, sequence or None
        Views to draw, left to right (see :func:`resolve_views`).
    size : int
        Width and height of each view in pixels.
    background : (3,) int
        Background RGB.
    lines : bool
        Darken segment boundaries and the silhouette.
    up : str
        The file's up axis, e.g. ``"+z"`` for Z-up meshes, or ``"auto"`` for the
        mesh's principal axes as the browser viewer frames it (see :func:`up_rotation`).
    margin : float
        Fraction of each view left empty on each side.

    Returns
    -------
    image : (size, size * len(views), 3) uint8
        The views side by side.
    """
    mesh = _prepare(vertices, faces)
    lab = _check_labels(labels, mesh.n_faces)
    size = _check_size(size)
    bg = _check_background(background)
    margin = _check_margin(margin)
    turn = up_rotation(up, vertices, faces)
    rotations = [view_rotation(view, turn) for view in resolve_views(views)]
    check_memory(
        RENDER_BYTES_PER_PIXEL * size * size * len(rotations),
        f"a render of {len(rotations)} views of {size} x {size} pixels",
        "lower the size (--size)",
    )
    colors = segment_colors(lab)
    images = []
    for rotation in rotations:
        ids, intensity = _rasterize(mesh, rotation, size, margin, _DEFAULT_CHUNK)
        images.append(_compose(ids, colors, intensity, lab, bg, lines))
    return np.concatenate(images, axis=1)


def render_mesh_labels(
    mesh: trimesh.Trimesh,
    labels: np.ndarray | Sequence[int],
    views: str | Sequence[str | tuple[float, float]] | None = DEFAULT_VIEWS,
    size: int = 600,
    **kwargs: object,
) -> np.ndarray:
    """:func:`render_labels` for a :class:`trimesh.Trimesh`.

    Returns
    -------
    image : (size, size * len(views), 3) uint8
    """
    if not isinstance(mesh, trimesh.Trimesh):
        raise MeshsegError(f"expected a trimesh.Trimesh, got {type(mesh).__name__}")
    return render_labels(mesh.vertices, mesh.faces, labels, views=views, size=size, **kwargs)
