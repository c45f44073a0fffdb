"""The principal-axes frame a mesh is shown in: by the browser viewer and the PNG views.

A mesh file's own axes are arbitrary (the Stanford horse stands on its head
in its +Y-up front view); :func:`principal_frame` turns the mesh so that its
thinnest principal axis faces the viewer and its legs or base point down.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Frame:
    """The principal-axes frame the page shows the mesh in.

    ``rotation`` rows are the world axes that become the page's x (right),
    y (up) and z (towards the viewer); ``center`` is the area-weighted centroid.
    """

    center: np.ndarray
    rotation: np.ndarray
    variances: np.ndarray
    up_axis: int
    notes: list[str] = field(default_factory=list)

    def apply(self, vertices: np.ndarray) -> np.ndarray:
        """Vertices in the frame, float32."""
        return ((np.asarray(vertices, dtype=np.float64) - self.center) @ self.rotation.T).astype(
            np.float32
        )


def principal_frame(vertices: np.ndarray, faces: np.ndarray) -> Frame:
    """Frame a mesh by its principal axes: the thinnest axis faces the viewer.

    The PCA is of the face centroids weighted by area. Of the two longer axes
    the one along which the mesh is more lopsided (larger |skewness|) is up: a
    body on legs or a base is lopsided vertically and roughly symmetric along
    its length. When the two skewnesses are within 0.1 of each other, the axis
    closer to the file's +Y is up. Up points away from the long thin tail of
    the distribution (legs go down); when that tail is faint (|skew| < 0.1)
    up keeps the file's +Y side. The viewer looks from the file's +Z side when
    the thin axis is near the file's z axis.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int

    Returns
    -------
    Frame
    """
    corners = np.asarray(vertices, dtype=np.float64)[np.asarray(faces, dtype=np.int64)]
    centers = corners.mean(axis=1)
    weights = 0.5 * np.linalg.norm(
        np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1
    )
    if not np.isfinite(weights).all() or weights.sum() <= 0:
        weights = np.ones(len(centers))
    weights = weights / weights.sum()
    center = weights @ centers
    x = centers - center
    cov = (x * weights[:, None]).T @ x
    values, vectors = np.linalg.eigh(cov)
    order = np.argsort(values)[::-1]
    values, axes = values[order], vectors[:, order].T  # rows: longest first
    proj = x @ axes.T
    spread = np.sqrt(np.maximum(values, 1e-300))
    skew = (weights @ proj**3) / spread**3
    world_y = np.array([0.0, 1.0, 0.0])
    if abs(abs(skew[0]) - abs(skew[1])) < 0.1:
        up = int(np.argmax(np.abs(axes[:2] @ world_y)))
        why = "the principal axis closest to the file's +Y"
    else:
        up = int(np.argmax(np.abs(skew[:2])))
        why = "the more lopsided of the two long principal axes"
    up_vec = axes[up].copy()
    if abs(skew[up]) >= 0.1:
        if skew[up] > 0:  # the long tail (legs, a stalk) points down
            up_vec = -up_vec
    elif up_vec @ world_y < 0:
        up_vec = -up_vec
    right = axes[1 - up].copy()
    if right @ np.array([1.0, 0.0, 0.0]) < 0:
        right = -right
    toward = np.cross(right, up_vec)
    if abs(axes[2] @ [0.0, 0.0, 1.0]) > 0.5 and toward[2] < 0:
        # the thin axis is near the file's z: look from the file's +z side, its usual front
        toward, right = -toward, -right
    rotation = np.stack([right, up_vec, toward])
    return Frame(center, rotation, values, up, [f"up: {why}"])
