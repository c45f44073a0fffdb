"""Named views and up axes: the rotations the renderer (and the viewer's start frame) use.

Projection is orthographic with the file's +Y up; the "front" view looks down
-Z. ``up`` names another axis of the file, or ``"auto"`` turns the mesh into its
principal axes first (the browser viewer's start frame).
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence

import numpy as np

from meshseg.errors import MeshsegError
from meshseg.mesh.frame import principal_frame

#: Named views as (azimuth, elevation) in degrees. Azimuth turns the camera about +Y
#: from +Z (front) towards +X; elevation raises it towards +Y.
VIEWS: dict[str, tuple[float, float]] = {
    "front": (0.0, 0.0),
    "back": (180.0, 0.0),
    "left": (-90.0, 0.0),
    "right": (90.0, 0.0),
    "top": (0.0, 90.0),
    "bottom": (0.0, -90.0),
    "iso": (45.0, 30.0),
}

#: Rotations taking each supported "up" axis of a mesh to +Y (rows: new x, y, z).
UP_AXES: dict[str, np.ndarray] = {
    "+y": np.eye(3),
    "-y": np.diag([-1.0, -1.0, 1.0]),
    "+z": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]),
    "-z": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),
    "+x": np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
    "-x": np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
}

#: Views used when none are given: front, a 3/4 view, and the back.
DEFAULT_VIEWS: tuple[str, ...] = ("front", "iso", "back")


def resolve_views(views: str | Sequence[str | tuple[float, float]] | None = None) -> list:
    """Normalise a view choice into a list of views.

    Parameters
    ----------
    views : str, sequence or None
        ``None`` or ``"default"``: :data:`DEFAULT_VIEWS`; ``"all"``: every named
        view; a name or comma-separated names (``"front,iso"``); one
        ``(azimuth, elevation)`` pair in degrees; or a sequence of names and pairs.

    Returns
    -------
    views : list of str or (float, float)
        Validated views, in order.
    """
    if views is None or (isinstance(views, str) and views.strip() == "default"):
        return list(DEFAULT_VIEWS)
    if isinstance(views, str):
        if views.strip() == "all":
            return list(VIEWS)
        items: list = [v.strip() for v in views.split(",") if v.strip()]
    elif len(views) == 2 and all(isinstance(x, numbers.Real) for x in views):
        items = [tuple(views)]  # one (azimuth, elevation) pair
    else:
        items = list(views)
    if not items:
        raise MeshsegError(f"no views given; choose from {', '.join(VIEWS)}")
    for item in items:
        view_rotation(item)
    return items


def up_rotation(up: str, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """The turn applied to a mesh before its views: ``up`` as a rotation matrix.

    Parameters
    ----------
    up : str
        ``"auto"``: the mesh's principal axes (:func:`meshseg.mesh.frame.principal_frame`,
        the frame of the browser viewer: thinnest axis towards the viewer, legs or base
        down); else one of :data:`UP_AXES`, the axis of the file that points up.
    vertices : (n, 3) float
    faces : (m, 3) int

    Returns
    -------
    rotation : (3, 3) float64
    """
    if up == "auto":
        return principal_frame(vertices, faces).rotation
    if up not in UP_AXES:
        raise MeshsegError(f"unknown up axis {up!r}; valid: auto, {', '.join(UP_AXES)}")
    return UP_AXES[up]


def view_rotation(view: str | tuple[float, float], up: str | np.ndarray = "+y") -> np.ndarray:
    """World-to-camera rotation of a view.

    Parameters
    ----------
    view : str or (float, float)
        A name in :data:`VIEWS` or ``(azimuth, elevation)`` in degrees.
    up : str or (3, 3) float
        The mesh's up axis, one of :data:`UP_AXES` (``"+y"``, ``"+z"``, ...), or a
        rotation (:func:`up_rotation`); the mesh is turned by it first, so
        ``"front"`` looks along -Z after that turn.

    Returns
    -------
    rotation : (3, 3) float64
        Rows are the camera's right, up and towards-viewer axes in world
        coordinates (camera z points at the viewer).
    """
    if isinstance(view, str):
        if view not in VIEWS:
            raise MeshsegError(f"unknown view {view!r}; valid views: {', '.join(VIEWS)}")
        azimuth, elevation = VIEWS[view]
    else:
        try:
            azimuth, elevation = (float(x) for x in view)
        except (TypeError, ValueError):
            raise MeshsegError(
                f"a view is a name ({', '.join(VIEWS)}) or an (azimuth, elevation) pair "
                f"in degrees, got {view!r}"
            ) from None
        if not (np.isfinite(azimuth) and np.isfinite(elevation)):
            raise MeshsegError(f"view angles must be finite, got {view!r}")
    if isinstance(up, str):
        if up not in UP_AXES:
            raise MeshsegError(f"unknown up axis {up!r}; valid: {', '.join(UP_AXES)}")
        up = UP_AXES[up]
    az, el = np.radians(azimuth), np.radians(elevation)
    toward = np.array([np.sin(az) * np.cos(el), np.sin(el), np.cos(az) * np.cos(el)])
    right = np.array([np.cos(az), 0.0, -np.sin(az)])
    camera_up = np.cross(toward, right)
    return np.stack([right, camera_up, toward]) @ np.asarray(up, dtype=np.float64)
