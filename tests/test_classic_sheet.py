"""bench/classic_sheet.py: one captioned row per mesh, with the config's parts."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from meshseg.api import segment

from bench_scripts import load_bench

bench = load_bench("classic_sheet")


def test_the_sheet_has_a_row_per_mesh_and_the_config_s_counts(tmp_path: Path) -> None:
    import trimesh

    paths = []
    for name, mesh in (
        ("capsule", trimesh.creation.capsule(height=2.0, radius=0.4, count=[24, 24])),
        ("box", trimesh.creation.box().subdivide().subdivide()),
    ):
        path = tmp_path / f"{name}.ply"
        mesh.export(path)
        paths.append(path)
    image, counts = bench.classic_sheet(paths, "default", size=64)
    assert counts == [segment(p, "default").k for p in paths]
    assert image.dtype == np.uint8 and image.shape[2] == 3
    # two rows of three 64-pixel views, each row under a caption strip
    assert image.shape[0] > 2 * 64 and image.shape[1] >= 3 * 64
    one, _ = bench.classic_sheet(paths[:1], "default", size=64)
    assert one.shape[0] < image.shape[0]


def test_the_command_refuses_missing_shared_meshes(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("MESHSEG_DATA", str(tmp_path))
    try:
        bench.main(["-o", str(tmp_path / "out.png")])
    except SystemExit as stop:
        assert "missing" in str(stop.code) and "cow.obj" in str(stop.code)
    else:
        raise AssertionError("a missing mesh must stop the command")
    assert not (tmp_path / "out.png").exists()


def test_the_cut_faces_sheet_shows_both_boundaries(tmp_path: Path) -> None:
    import trimesh

    from tests.shapes import body_with_limbs

    mesh, _ = body_with_limbs(3, 2000)
    path = tmp_path / "body.ply"
    mesh.export(path)
    plain, _ = bench.classic_sheet([path], "default", size=64)
    both, counts = bench.classic_sheet([path], "default", size=64, cut_faces=True)
    assert counts == [segment(path).k]
    # four views (front and iso, before and after) against the plain row's three
    assert both.shape[1] > plain.shape[1] and both.shape[1] >= 4 * 64
    sphere = trimesh.creation.icosphere(subdivisions=3)
    halves = (sphere.triangles_center[:, 2] > 0).astype(int)
    assert bench.boundary_length(sphere.vertices, sphere.faces, halves) > 2 * np.pi


def test_the_tree_sheet_shows_each_count(tmp_path: Path) -> None:
    from tests.shapes import body_with_limbs

    mesh, _ = body_with_limbs(3, 2000)
    path = tmp_path / "body.ply"
    mesh.export(path)
    plain, _ = bench.classic_sheet([path], "default", size=64)
    cuts, counts = bench.classic_sheet([path], "default", size=64, at=(2, 3, 4))
    assert counts == [segment(path).k]
    # three counts of three views each, against the plain row's three views
    assert cuts.shape[1] >= 9 * 64 > plain.shape[1]
