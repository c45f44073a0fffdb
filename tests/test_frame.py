"""The principal-axes frame (meshseg.mesh.frame) and the PNG views that use it."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from meshseg import render
from meshseg.mesh.frame import principal_frame


def legs_mesh() -> tuple[trimesh.Trimesh, np.ndarray]:
    """A box body on four thin legs (long along x, legs down -y), turned arbitrarily.

    Returns the mesh and its labels (0: body, 1: legs).
    """
    parts = [trimesh.creation.box(extents=(4.0, 1.0, 1.5))]
    for x in (-1.6, 1.6):
        for z in (-0.5, 0.5):
            leg = trimesh.creation.box(extents=(0.25, 2.0, 0.25))
            leg.apply_translation((x, -1.5, z))
            parts.append(leg)
    labels = np.repeat([0, 1, 1, 1, 1], [len(p.faces) for p in parts])
    mesh = trimesh.util.concatenate(parts)
    turn = trimesh.transformations.rotation_matrix(2.1, (0.3, 0.8, -0.5))
    mesh.apply_transform(turn)
    mesh.metadata["turn"] = turn[:3, :3]
    return mesh, labels


def test_frame_puts_the_legs_down_and_the_thin_side_to_the_viewer() -> None:
    mesh, _ = legs_mesh()
    frame = principal_frame(mesh.vertices, mesh.faces)
    rot = frame.rotation
    assert np.allclose(rot @ rot.T, np.eye(3), atol=1e-9)
    assert np.linalg.det(rot) == pytest.approx(1.0)
    turn = mesh.metadata["turn"]
    # the body's long axis (x before the turn) is the page's x, its legs point down the page's y
    assert abs(rot[0] @ (turn @ [1.0, 0.0, 0.0])) > 0.99
    assert rot[1] @ (turn @ [0.0, 1.0, 0.0]) > 0.99
    shown = frame.apply(mesh.vertices)
    assert np.ptp(shown[:, 2]) < np.ptp(shown[:, 1]) < np.ptp(shown[:, 0])


def _rows_of(img: np.ndarray, rgb: np.ndarray) -> np.ndarray:
    """Rows of the pixels whose color is closest to ``rgb`` among the palette's first two."""
    palette = render.segment_colors(np.array([0, 1]))
    dist = np.linalg.norm(
        img[..., None, :].astype(float) - palette[None, None].astype(float), axis=-1
    )
    nearest = np.argmin(dist, axis=-1)
    foreground = np.any(img != 255, axis=-1)
    return np.nonzero(foreground & (nearest == int(rgb)))[0]


def test_png_views_in_the_principal_frame_with_up_auto() -> None:
    mesh, labels = legs_mesh()
    auto = render.render_labels(
        mesh.vertices, mesh.faces, labels, views=["front"], size=200, up="auto"
    )
    assert _rows_of(auto, 1).mean() > _rows_of(auto, 0).mean() + 30  # legs well below the body
    # in the file's own (turned) axes, the default, the legs are not below the body
    raw = render.render_labels(mesh.vertices, mesh.faces, labels, views=["front"], size=200)
    assert not _rows_of(raw, 1).mean() > _rows_of(raw, 0).mean() + 30
