"""Tests of the headless segment renderer (meshseg.render)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from PIL import Image

from meshseg import render
from meshseg.errors import MeshsegError

WHITE = np.array([255, 255, 255])


def _sphere(subdivisions: int = 3, radius: float = 1.0, center=(0.0, 0.0, 0.0)) -> trimesh.Trimesh:
    mesh = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    mesh.apply_translation(center)
    return mesh


def _box(subdivide: int = 3) -> trimesh.Trimesh:
    mesh = trimesh.creation.box(extents=(2.0, 2.0, 2.0))
    for _ in range(subdivide):
        mesh = mesh.subdivide()
    return mesh


def _foreground(image: np.ndarray) -> np.ndarray:
    return np.any(image != WHITE, axis=-1)


def _nearest_label(image: np.ndarray, labels: list[int]) -> np.ndarray:
    """Per pixel, the label whose color has the nearest chromaticity (-1 on background).

    Shading and boundary lines scale a color, so rgb / sum(rgb) identifies the segment.
    """
    colors = render.segment_colors(labels).astype(np.float64)
    chroma = colors / colors.sum(axis=1, keepdims=True)
    pix = image.reshape(-1, 3).astype(np.float64)
    pix_chroma = pix / np.maximum(pix.sum(axis=1, keepdims=True), 1.0)
    dist = np.linalg.norm(pix_chroma[:, None, :] - chroma[None, :, :], axis=2)
    nearest = np.asarray(labels)[np.argmin(dist, axis=1)]
    return np.where(_foreground(image).ravel(), nearest, -1).reshape(image.shape[:2])


def _fractions(image: np.ndarray, labels: list[int]) -> dict[int, float]:
    near = _nearest_label(image, labels)
    fg = near >= 0
    return {lab: float(np.mean(near[fg] == lab)) for lab in labels}


# --------------------------------------------------------------------------- colors


def test_segment_colors_depend_only_on_label_value():
    a = render.segment_colors(np.array([3, 0, 3, 7]))
    b = render.segment_colors(np.array([7, 3]))
    assert a.dtype == np.uint8 and a.shape == (4, 3)
    np.testing.assert_array_equal(a[0], a[2])
    np.testing.assert_array_equal(a[3], b[0])
    np.testing.assert_array_equal(a[0], b[1])
    np.testing.assert_array_equal(a[1], render.PALETTE[0])


def test_segment_colors_are_distinct_and_separated():
    colors = render.segment_colors(np.arange(200)).astype(np.float64)
    assert len({tuple(c) for c in colors}) == 200
    first = colors[:10]
    gaps = np.linalg.norm(first[:, None] - first[None, :], axis=2)[np.triu_indices(10, 1)]
    assert gaps.min() > 50
    # No palette color is the gray reserved for unlabeled faces.
    gray = np.array(render.UNLABELED_COLOR, dtype=np.float64)
    assert np.linalg.norm(colors - gray, axis=1).min() > 20
    np.testing.assert_array_equal(render.segment_colors([-1])[0], render.UNLABELED_COLOR)


def test_segment_colors_rejects_fractional_labels():
    with pytest.raises(MeshsegError, match="integers"):
        render.segment_colors(np.array([0.0, 1.5]))
    # Integral floats (as read by np.loadtxt) are fine.
    np.testing.assert_array_equal(render.segment_colors(np.array([1.0])), render.PALETTE[[1]])


def test_match_labels_adopts_reference_ids():
    reference = np.array([0, 0, 0, 1, 1, 2, 2, 2])
    ours = np.array([5, 5, 5, 9, 9, 4, 4, 7])
    out = render.match_labels(ours, reference)
    np.testing.assert_array_equal(out[:7], reference[:7])
    assert out[7] not in (0, 1, 2)
    # Same partition as the input.
    _, a = np.unique(ours, return_inverse=True)
    _, b = np.unique(out, return_inverse=True)
    assert len(set(zip(a, b, strict=True))) == len(np.unique(ours))


# --------------------------------------------------------------------------- pictures


def test_render_labels_shape_and_foreground_fraction():
    mesh = _sphere(3)
    labels = np.zeros(len(mesh.faces), dtype=int)
    img = render.render_labels(mesh.vertices, mesh.faces, labels, size=120)
    assert img.shape == (120, 360, 3) and img.dtype == np.uint8
    for k in range(3):
        frac = _foreground(img[:, 120 * k : 120 * (k + 1)]).mean()
        # A disk of diameter 0.9 * size covers pi/4 * 0.81 ~ 0.64 of the view.
        assert 0.55 < frac < 0.70


def test_box_halves_show_both_colors_on_the_right_sides():
    mesh = _box()
    labels = (mesh.triangles_center[:, 0] > 0).astype(int) + 3  # colors 3 (x<0) and 4 (x>0)
    front = render.render_labels(mesh.vertices, mesh.faces, labels, views=["front"], size=160)
    back = render.render_labels(mesh.vertices, mesh.faces, labels, views=["back"], size=160)
    fr = _fractions(front, [3, 4])
    assert 0.4 < fr[3] < 0.6 and 0.4 < fr[4] < 0.6
    # Front view: +X on the right; back view: +X on the left.
    near_front, near_back = _nearest_label(front, [3, 4]), _nearest_label(back, [3, 4])
    assert np.mean(near_front[:, 100:][near_front[:, 100:] >= 0] == 4) > 0.99
    assert np.mean(near_back[:, 100:][near_back[:, 100:] >= 0] == 3) > 0.99


def test_label_only_on_back_shows_in_back_view_only():
    mesh = _sphere(4)
    labels = np.where(mesh.triangles_center[:, 2] < -0.3, 2, 0)
    img = render.render_labels(
        mesh.vertices, mesh.faces, labels, views=("front", "back"), size=150, up="+y"
    )
    front, back = img[:, :150], img[:, 150:]
    assert _fractions(front, [0, 2])[2] == 0.0
    assert _fractions(back, [0, 2])[2] > 0.6


def test_views_follow_y_up_and_up_option():
    mesh = _sphere(3)
    top_label = np.where(mesh.triangles_center[:, 1] > 0.6, 1, 0)
    img = render.render_labels(mesh.vertices, mesh.faces, top_label, views="front,iso", size=100)
    near = _nearest_label(img[:, :100], [0, 1])
    rows = np.nonzero(near == 1)[0]
    assert rows.size > 0 and rows.max() < 40  # top cap drawn in the upper part
    # The same cap on +Z with up="+z" is drawn at the top as well.
    z_label = np.where(mesh.triangles_center[:, 2] > 0.6, 1, 0)
    img = render.render_labels(
        mesh.vertices, mesh.faces, z_label, views=["front"], size=100, up="+z"
    )
    rows = np.nonzero(_nearest_label(img, [0, 1]) == 1)[0]
    assert rows.size > 0 and rows.max() < 40
    # Top view: the camera is above, the +Z (front) side is at the bottom of the image.
    img = render.render_labels(mesh.vertices, mesh.faces, z_label, views=["top"], size=100)
    rows = np.nonzero(_nearest_label(img, [0, 1]) == 1)[0]
    assert rows.size > 0 and rows.min() > 60


def test_shading_darkens_faces_turned_away():
    mesh = _sphere(4)
    labels = np.zeros(len(mesh.faces), dtype=int)
    img = render.render_labels(mesh.vertices, mesh.faces, labels, views=["front"], size=200)
    center = img[95:105, 95:105].astype(float).sum(axis=2).mean()
    # Right rim (the light is a little left of and above the camera): nearly edge-on faces.
    rim = img[100, 185:188].astype(float).sum(axis=1).mean()
    assert center > 2.0 * rim


def test_segment_boundary_lines_are_dark_and_optional():
    mesh = _box()
    labels = (mesh.triangles_center[:, 0] > 0).astype(int)
    with_lines = render.render_labels(mesh.vertices, mesh.faces, labels, views=["front"], size=100)
    without = render.render_labels(
        mesh.vertices, mesh.faces, labels, views=["front"], size=100, lines=False
    )
    column = with_lines[30:70, 49:51].astype(float).sum(axis=2)
    plain = without[30:70, 49:51].astype(float).sum(axis=2)
    assert column.min() < 0.6 * plain.min()
    # Away from boundaries both are identical.
    np.testing.assert_array_equal(with_lines[30:70, 20:40], without[30:70, 20:40])


# --------------------------------------------------------------------------- depth and rasterizer


def test_depth_order_front_sphere_occludes_regardless_of_face_order():
    big, small = _sphere(3, 1.0), _sphere(3, 0.3, center=(0.0, 0.0, 1.5))
    for first, second, small_label in ((small, big, 0), (big, small, 1)):
        mesh = trimesh.util.concatenate([first, second])
        n_first = len(first.faces)
        labels = np.zeros(len(mesh.faces), dtype=int)
        labels[n_first:] = 1
        small_faces = labels == small_label
        img = render.render_labels(
            mesh.vertices,
            mesh.faces,
            np.where(small_faces, 5, 0),
            views=("front", "back"),
            size=120,
            up="+y",
        )
        front, back = img[:, :120], img[:, 120:]
        near = _nearest_label(front, [0, 5])
        assert np.all(near[55:65, 55:65] == 5)  # small sphere in front covers the center
        assert _fractions(back, [0, 5])[5] == 0.0  # and is hidden behind the big one
        ids = render.face_id_image(mesh.vertices, mesh.faces, "front", size=120)
        assert small_faces[ids[60, 60]]


def test_depth_resolved_per_pixel_for_crossing_planes():
    # Two quads crossing along x = 0: quad A is nearer for x > 0, quad B for x < 0.
    # A painter's algorithm draws one of them entirely on top.
    verts = np.array(
        [
            [-1, -1, -1], [1, -1, 1], [1, 1, 1], [-1, 1, -1],  # A: z = x
            [-1, -1, 1], [1, -1, -1], [1, 1, -1], [-1, 1, 1],  # B: z = -x
        ],
        dtype=float,
    )  # fmt: skip
    faces = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    ids = render.face_id_image(verts, faces, "front", size=100, margin=0.0)
    assert np.all(ids[:, 55:] <= 1)  # right half: quad A
    assert np.all(ids[:, :45] >= 2)  # left half: quad B


def test_large_triangles_fill_the_frame_without_holes():
    box = trimesh.creation.box(extents=(2.0, 2.0, 2.0))  # 12 faces
    assert len(box.faces) == 12
    ids = render.face_id_image(box.vertices, box.faces, "front", size=400, margin=0.05)
    fg = ids >= 0
    assert fg[20:380, 20:380].all()
    assert not fg[:19].any() and not fg[381:].any()
    assert abs(fg.mean() - 0.81) < 0.01
    # Forcing tiny batches (many per triangle) gives the same picture.
    small = render.face_id_image(box.vertices, box.faces, "front", size=400, chunk_pixels=1024)
    np.testing.assert_array_equal(ids, small)
    iso = render.face_id_image(box.vertices, box.faces, "iso", size=400, chunk_pixels=1024)
    np.testing.assert_array_equal(iso, render.face_id_image(box.vertices, box.faces, "iso", 400))
    assert len(np.unique(iso[iso >= 0])) == 6  # three sides, two triangles each


def test_no_cracks_between_faces_of_a_fine_mesh():
    mesh = _sphere(5)  # 20k faces, many pixel centers on shared edges
    ids = render.face_id_image(mesh.vertices, mesh.faces, (30.0, 20.0), size=300)
    fg = ids >= 0
    yy, xx = np.mgrid[:300, :300]
    inner = (xx + 0.5 - 150) ** 2 + (yy + 0.5 - 150) ** 2 < (0.9 * 135) ** 2
    assert fg[inner].all()


def test_open_mesh_is_lit_from_both_sides():
    box = trimesh.creation.box(extents=(2.0, 2.0, 2.0))
    faces = box.faces[box.triangles_center[:, 2] > 0.9]  # only the +Z side: an open mesh
    labels = np.zeros(len(faces), dtype=int)
    img = render.render_labels(
        box.vertices, faces, labels, views=("front", "back"), size=80, up="+y"
    )
    front, back = img[:, :80], img[:, 80:]
    assert _foreground(front).mean() > 0.7 and _foreground(back).mean() > 0.7
    np.testing.assert_allclose(front[40, 40], back[40, 40], atol=30)
    assert front[40, 40].astype(int).sum() > 200


def test_render_is_deterministic_and_wrapper_matches():
    mesh = _sphere(3)
    labels = (mesh.triangles_center[:, 0] * 3).astype(int) % 4
    a = render.render_labels(mesh.vertices, mesh.faces, labels, views="all", size=90)
    b = render.render_labels(mesh.vertices, mesh.faces, labels, views="all", size=90)
    np.testing.assert_array_equal(a, b)
    assert a.shape == (90, 90 * len(render.VIEWS), 3)
    c = render.render_mesh_labels(mesh, labels, views="all", size=90)
    np.testing.assert_array_equal(a, c)


def test_render_face_colors_uses_given_colors():
    mesh = _sphere(3)
    colors = np.tile(np.array([[200, 30, 30]], dtype=np.uint8), (len(mesh.faces), 1))
    colors[mesh.triangles_center[:, 0] < 0] = (30, 30, 200)
    img = render.render_face_colors(mesh.vertices, mesh.faces, colors, "front", size=100)
    assert img.shape == (100, 100, 3)
    left, right = img[50, 30].astype(int), img[50, 70].astype(int)
    assert left[2] > 2 * left[0] and right[0] > 2 * right[2]


# --------------------------------------------------------------------------- sheets and files


def test_contact_sheet_layout_and_caption():
    a = np.zeros((50, 60, 3), dtype=np.uint8)
    a[...] = (10, 200, 30)  # a color antialiased black text never has
    b = np.full((40, 30, 3), 200, dtype=np.uint8)
    sheet = render.contact_sheet([[a, b], [b]], ["mesh 1 — ours 1-RI 0.12 | human", "two"], gap=4)
    assert sheet.shape[1] == 60 + 30 + 3 * 4
    assert sheet.shape[0] > 50 + 40
    # The first caption strip (above the first image) holds dark text pixels.
    is_a = np.all(sheet == (10, 200, 30), axis=2)
    first_row = int(np.argmax(is_a.any(axis=1)))
    strip = sheet[:first_row]
    assert first_row > 12 and (strip.sum(axis=2) < 200).any()
    # Images are placed intact.
    assert is_a.sum() == 50 * 60


def test_save_png_round_trip(tmp_path):
    mesh = _sphere(2)
    img = render.render_labels(mesh.vertices, mesh.faces, np.arange(len(mesh.faces)) % 3, size=64)
    path = tmp_path / "seg.png"
    render.save_png(path, img)
    with Image.open(path) as loaded:
        assert loaded.size == (img.shape[1], img.shape[0])
        np.testing.assert_array_equal(np.asarray(loaded.convert("RGB")), img)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["seg.png"]  # no temp files left


def test_bad_inputs_raise_clear_errors(tmp_path):
    mesh = _sphere(1)
    n = len(mesh.faces)
    with pytest.raises(
        MeshsegError, match=rf"labels has {n - 1} entries but the mesh has {n} faces"
    ):
        render.render_labels(mesh.vertices, mesh.faces, np.zeros(n - 1, dtype=int))
    with pytest.raises(MeshsegError, match=r"unknown view 'side'.*front, back, left, right"):
        render.render_labels(mesh.vertices, mesh.faces, np.zeros(n, dtype=int), views=["side"])
    with pytest.raises(MeshsegError, match="up axis"):
        render.render_labels(mesh.vertices, mesh.faces, np.zeros(n, dtype=int), up="z")
    with pytest.raises(MeshsegError, match="vertices"):
        render.face_id_image(mesh.vertices, mesh.faces + len(mesh.vertices))
    with pytest.raises(MeshsegError, match="no faces"):
        render.face_id_image(mesh.vertices, np.zeros((0, 3), dtype=int))
    with pytest.raises(MeshsegError, match="size"):
        render.face_id_image(mesh.vertices, mesh.faces, size=0)
    with pytest.raises(MeshsegError, match="face_colors"):
        render.render_face_colors(mesh.vertices, mesh.faces, np.zeros((3, 3), np.uint8))
    with pytest.raises(MeshsegError, match="2 rows but 1 captions"):
        render.contact_sheet([[np.zeros((4, 4, 3), np.uint8)]] * 2, ["x"])
    with pytest.raises(MeshsegError, match="does not exist"):
        render.save_png(tmp_path / "missing" / "a.png", np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(MeshsegError, match="uint8"):
        render.save_png(tmp_path / "a.png", np.zeros((4, 4, 3), np.float64))


def test_resolve_views():
    assert render.resolve_views(None) == list(render.DEFAULT_VIEWS)
    assert render.resolve_views("front, top") == ["front", "top"]
    assert render.resolve_views("all") == list(render.VIEWS)
    assert render.resolve_views((30, 10)) == [(30, 10)]
    assert render.resolve_views(["iso", (0, 45)]) == ["iso", (0, 45)]
    # Named views equal their angles; rotations are proper.
    for name, angles in render.VIEWS.items():
        rot = render.view_rotation(name)
        np.testing.assert_allclose(rot, render.view_rotation(angles))
        np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)
        assert np.isclose(np.linalg.det(rot), 1.0)
    with pytest.raises(MeshsegError, match="no views"):
        render.resolve_views("")


def test_no_cracks_where_pixel_centers_lie_on_shared_edges():
    # A 10 x 10 grid of squares split along diagonals, fitted to 100 x 100 pixels with no
    # margin: every diagonal passes exactly through pixel centers.
    grid = np.linspace(-1.0, 1.0, 11)
    xx, yy = np.meshgrid(grid, grid)
    verts = np.column_stack([xx.ravel(), yy.ravel(), np.zeros(xx.size)])
    idx = np.arange(121).reshape(11, 11)
    a, b, c, d = (
        idx[:-1, :-1].ravel(),
        idx[:-1, 1:].ravel(),
        idx[1:, 1:].ravel(),
        idx[1:, :-1].ravel(),
    )
    faces = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    ids = render.face_id_image(verts, faces, "front", size=100, margin=0.0)
    assert (ids >= 0).all()
