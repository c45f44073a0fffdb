"""The shape diameter function against shapes whose thickness is known."""

from __future__ import annotations

import numpy as np
import trimesh

from meshseg.algorithms.thickness import shape_diameter

from shapes import body_with_limbs, dumbbell


def test_a_sphere_is_as_thick_as_its_diameter() -> None:
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=1.5)
    sdf = shape_diameter(sphere)
    assert sdf.shape == (len(sphere.faces),)
    # chords within 30 degrees of the diameter are 2r cos(theta), cos(theta)
    # uniform in [cos 30, 1] for rays uniform over the cap: median 2r (1 + cos 30) / 2
    assert np.all(sdf > 3.0 * np.cos(np.deg2rad(30)) - 0.05)
    assert np.all(sdf <= 3.0 + 1e-6)
    assert abs(np.median(sdf) - 1.5 * (1 + np.cos(np.deg2rad(30)))) < 0.08


def test_a_thin_neck_is_thinner_than_the_balls() -> None:
    mesh, parts = dumbbell(2000, ball_radius=1.0, neck_radius=0.3)
    sdf = shape_diameter(mesh)
    neck = np.median(sdf[parts == 1])
    balls = np.median(sdf[parts != 1])
    assert 0.5 < neck < 0.7
    assert 1.7 < balls < 2.0


def test_inward_normals_give_the_same_thickness() -> None:
    mesh, parts = body_with_limbs(2, 1500)
    flipped = trimesh.Trimesh(mesh.vertices, mesh.faces[:, ::-1], process=False)
    a = shape_diameter(mesh, rng=np.random.default_rng(3))
    b = shape_diameter(flipped, rng=np.random.default_rng(3))
    assert np.median(np.abs(np.log(a / b))) < 0.02
    assert np.median(a[parts > 0]) < 0.5 * np.median(a[parts == 0])


def test_faces_at_a_hole_get_their_neighbours_thickness() -> None:
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    # cut a cap away: rays from faces facing the hole leave through it
    keep = sphere.triangles_center[:, 2] < 0.6
    open_mesh = trimesh.Trimesh(sphere.vertices, sphere.faces[keep], process=False)
    sdf = shape_diameter(open_mesh, rays=8)
    assert np.all(np.isfinite(sdf))
    assert np.all(sdf > 0)


def test_the_seed_fixes_the_rays() -> None:
    mesh, _ = body_with_limbs(3, 800)
    a = shape_diameter(mesh, rng=np.random.default_rng(7))
    b = shape_diameter(mesh, rng=np.random.default_rng(7))
    c = shape_diameter(mesh, rng=np.random.default_rng(8))
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
