"""Damaged and unusual input meshes: each is segmented correctly or refused with one line.

One test per case of what docs/input.md promises,
through the command line as a user runs it where the case is about files,
and through :func:`meshseg.segment` where it is about the mesh itself.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

import meshseg
from meshseg.algorithms.segment_count import exact_count, join_closest, split_largest
from meshseg.cli import main
from meshseg.evaluation.metrics import rand_index_error
from meshseg.io.segfile import read_seg
from meshseg.mesh.check import check_mesh, restore_labels

from shapes import body_with_limbs

FAST = {"simplify": {"target_faces": 1500}}


def fast_config(name: str = "default") -> str:
    return name


@pytest.fixture(scope="module")
def limbs():
    return body_with_limbs(4, 2000)


@pytest.fixture(scope="module")
def clean_labels(limbs):
    mesh, _ = limbs
    return meshseg.segment(mesh, k=5).labels


def run(capsys, *argv: str) -> tuple[int, str]:
    code = main(list(argv))
    return code, capsys.readouterr().err


def one_line_error(err: str) -> str:
    lines = [line for line in err.splitlines() if line.startswith("meshseg: error:")]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def sphere_with(extra_parts: list[trimesh.Trimesh], subdivisions: int = 3) -> trimesh.Trimesh:
    return trimesh.util.concatenate([trimesh.creation.icosphere(subdivisions), *extra_parts])


def fragment(x: float, radius: float = 0.04) -> trimesh.Trimesh:
    piece = trimesh.creation.icosphere(0, radius=radius)
    piece.apply_translation([x, 0.0, 0.0])
    return piece


# ---------------------------------------------------------------- files


@pytest.mark.parametrize(
    ("name", "content", "message"),
    [
        ("noise.ply", b"\x00\x13garbage\xff" * 40, "not a PLY file"),
        ("empty.off", b"", "the file is empty"),
        ("short.off", b"OFF\n8 12 0\n0 0 0\n1 0 0\n", "the file is truncated"),
        ("nothing.obj", b"# no vertices, no faces\n", "no faces"),
        ("points.off", b"OFF\n3 0 0\n0 0 0\n1 0 0\n0 1 0\n", "no faces"),
        ("mesh.xyz", b"0 0 0\n", "unsupported mesh format"),
    ],
)
def test_unreadable_files_get_one_line_naming_the_file(
    capsys, tmp_path: Path, name: str, content: bytes, message: str
) -> None:
    path = tmp_path / name
    path.write_bytes(content)
    code, err = run(capsys, "segment", str(path), "-o", str(tmp_path / "out"), "-q")
    assert code == 2
    line = one_line_error(err)
    assert name in line and message in line
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_a_missing_file_is_named(capsys, tmp_path: Path) -> None:
    code, err = run(capsys, "segment", str(tmp_path / "gone.off"), "-q")
    assert code == 2
    assert "gone.off" in one_line_error(err) and "not found" in err


def test_a_non_finite_vertex_a_face_uses_is_refused_naming_face_and_vertex(
    capsys, tmp_path: Path
) -> None:
    box = trimesh.creation.box()
    vertices = box.vertices.copy()
    vertices[5] = [np.nan, 0.0, 0.0]
    path = tmp_path / "nan.off"
    rows = [" ".join(map(str, v)) for v in vertices] + [f"3 {a} {b} {c}" for a, b, c in box.faces]
    path.write_text(f"OFF\n{len(vertices)} {len(box.faces)} 0\n" + "\n".join(rows) + "\n")
    code, err = run(capsys, "segment", str(path), "-q", "-o", str(tmp_path))
    assert code == 2
    line = one_line_error(err)
    assert "nan.off" in line and "vertex 5" in line and "non-finite" in line
    assert not (tmp_path / "nan.seg").exists()


def test_a_non_finite_vertex_no_face_uses_is_dropped(limbs, clean_labels) -> None:
    mesh, _ = limbs
    vertices = np.vstack([mesh.vertices, [[np.inf, 0.0, 0.0], [np.nan, 1.0, 2.0]]])
    result = meshseg.segment((vertices, mesh.faces), k=5)
    np.testing.assert_array_equal(result.labels, clean_labels)


def test_k_above_the_face_count_is_refused(capsys, tmp_path: Path) -> None:
    path = tmp_path / "box.off"
    path.write_text(trimesh.exchange.off.export_off(trimesh.creation.box()))
    code, err = run(capsys, "segment", str(path), "--k", "13", "-q", "-o", str(tmp_path))
    assert code == 2
    line = one_line_error(err)
    assert "box.off" in line and "13 segments" in line and "12 faces" in line
    assert "--k 12 or fewer" in line


def test_k_equal_to_the_face_count_gives_one_face_per_segment() -> None:
    box = trimesh.creation.box()
    result = meshseg.segment(box, k=12)
    assert sorted(result.labels.tolist()) == list(range(12))


def test_every_face_degenerate_is_refused() -> None:
    vertices = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]], dtype=float)
    faces = np.array([[0, 1, 2], [1, 2, 3], [0, 0, 1]])
    with pytest.raises(meshseg.MeshsegError, match="all 3 faces are degenerate"):
        meshseg.segment((vertices, faces))


# ---------------------------------------------------------------- faces and vertices


def test_degenerate_faces_take_a_neighbours_label_and_no_segment(limbs, clean_labels) -> None:
    mesh, _ = limbs
    a, b, _ = mesh.faces[0]
    # a repeated vertex, and a zero-area face of three distinct collinear vertices
    midpoint = len(mesh.vertices)
    vertices = np.vstack([mesh.vertices, (mesh.vertices[a] + mesh.vertices[b]) / 2])
    faces = np.vstack([mesh.faces, [[a, a, b], [a, midpoint, b]]])
    result = meshseg.segment((vertices, faces), k=5)
    assert result.k == 5
    np.testing.assert_array_equal(result.labels[: len(mesh.faces)], clean_labels)
    assert result.labels[-1] == result.labels[-2] == clean_labels[0]
    assert result.report["input"]["degenerate_faces"] == 2


def test_duplicate_faces_share_the_label_of_their_twin(limbs, clean_labels) -> None:
    mesh, _ = limbs
    twins = np.array([7, 500, 1500])
    faces = np.vstack([mesh.faces, mesh.faces[twins][:, ::-1]])
    result = meshseg.segment((mesh.vertices, faces), k=5)
    np.testing.assert_array_equal(result.labels[: len(mesh.faces)], clean_labels)
    np.testing.assert_array_equal(result.labels[len(mesh.faces) :], clean_labels[twins])
    assert result.report["input"]["duplicate_faces"] == 3


def test_split_duplicate_and_unreferenced_vertices_change_nothing(limbs, clean_labels) -> None:
    mesh, _ = limbs
    # a triangle soup (every face its own three vertices, as at texture seams)
    # plus vertices no face uses
    soup_vertices = mesh.vertices[mesh.faces.reshape(-1)]
    soup_faces = np.arange(len(soup_vertices)).reshape(-1, 3)
    vertices = np.vstack([soup_vertices, [[9.0, 9.0, 9.0], [-9.0, 0.0, 0.0]]])
    result = meshseg.segment((vertices, soup_faces), k=5)
    np.testing.assert_array_equal(result.labels, clean_labels)


def test_seams_in_an_obj_with_texture_coordinates_are_merged(tmp_path: Path) -> None:
    mesh, truth = body_with_limbs(4, 2000)
    lines = []
    for i, face in enumerate(mesh.faces):
        for v in face:
            x, y, z = mesh.vertices[v]
            lines.append(f"v {float(x)!r} {float(y)!r} {float(z)!r}\nvt {i % 7 / 7} {v % 5 / 5}")
    lines += [
        f"f {3 * i + 1}/{3 * i + 1} {3 * i + 2}/{3 * i + 2} {3 * i + 3}/{3 * i + 3}"
        for i in range(len(mesh.faces))
    ]
    path = tmp_path / "seams.obj"
    path.write_text("\n".join(lines) + "\n")
    result = meshseg.segment(path, k=5)
    assert result.k == 5
    assert rand_index_error(result.labels, truth) < 0.05


# ---------------------------------------------------------------- edges and orientation


def test_flipped_faces_are_turned_back_and_reported(limbs, clean_labels) -> None:
    mesh, _ = limbs
    rng = np.random.default_rng(3)
    flipped = rng.random(len(mesh.faces)) < 0.3
    faces = np.where(flipped[:, None], mesh.faces[:, ::-1], mesh.faces)
    result = meshseg.segment((mesh.vertices, faces), k=5)
    assert rand_index_error(result.labels, clean_labels) < 0.01
    assert result.report["input"]["flipped_faces"] == int(flipped.sum())
    assert any("reversed" in r for r in result.report["input"]["repairs"])


def test_an_inside_out_mesh_is_turned_outward(limbs, clean_labels) -> None:
    mesh, _ = limbs
    inverted = trimesh.Trimesh(mesh.vertices, mesh.faces[:, ::-1], process=False)
    assert inverted.volume < 0  # every face consistent with its neighbours, all inward
    checked = check_mesh(inverted)
    # the stages see the faces wound as in the outward mesh, enclosing a positive volume
    assert checked.mesh.volume > 0
    assert np.array_equal(_normals(checked.mesh), _normals(mesh))
    result = meshseg.segment((mesh.vertices, mesh.faces[:, ::-1]), k=5)
    assert rand_index_error(result.labels, clean_labels) < 0.01
    assert result.report["input"]["inverted_components"] == 1
    assert result.report["input"]["flipped_faces"] == len(mesh.faces)


def _wavy_sheet(n: int = 24) -> trimesh.Trimesh:
    """An open height field (a sheet with a boundary): no volume to tell inside from out."""
    x, y = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    z = 0.08 * np.sin(2 * np.pi * x) * np.sin(np.pi * y)
    vertices = np.c_[x.ravel(), y.ravel(), z.ravel()]
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    a = (i * (n + 1) + j).ravel()
    b, c, d = a + 1, a + n + 1, a + n + 2
    faces = np.r_[np.c_[a, b, d], np.c_[a, d, c]]
    return trimesh.Trimesh(vertices, faces, process=False)


@pytest.mark.parametrize("share", [0.3, 0.7])
def test_on_an_open_surface_the_majoritys_winding_wins(share: float) -> None:
    # an open sheet has no inside: the volume test cannot rescue a wrong choice, so the
    # winding most faces already have decides. Face 0 is always reversed, so orienting
    # "like the first face" would keep the minority's winding when share is 0.3.
    sheet = _wavy_sheet()
    rng = np.random.default_rng(1)
    reversed_ = rng.random(len(sheet.faces)) < share
    reversed_[0] = True
    faces = np.where(reversed_[:, None], sheet.faces[:, ::-1], sheet.faces)
    checked = check_mesh(trimesh.Trimesh(sheet.vertices, faces, process=False))
    majority_reversed = reversed_.mean() > 0.5
    expected = sheet.faces[:, ::-1] if majority_reversed else sheet.faces
    minority = reversed_ != majority_reversed
    assert checked.report["inverted_components"] == 0  # no volume test at work
    assert checked.report["flipped_faces"] == int(minority.sum())
    assert np.array_equal(_normals(checked.mesh), _normals(trimesh.Trimesh(sheet.vertices,
                                                                            expected)))  # fmt: skip


def _normals(mesh: trimesh.Trimesh) -> np.ndarray:
    """Unit face normals, rounded (the check may rotate a face's vertex order)."""
    return np.round(mesh.face_normals, 9)


def test_inside_out_concave_creases_are_seen_as_concave_again(limbs) -> None:
    mesh, truth = limbs
    result = meshseg.segment((mesh.vertices, mesh.faces[:, ::-1]))
    assert result.k == 5  # body and four limbs, as on the well-oriented mesh
    assert rand_index_error(result.labels, truth) < 0.05


def test_a_clean_mesh_passes_through_untouched(limbs) -> None:
    mesh, _ = limbs
    checked = check_mesh(mesh)
    assert checked.core is None
    # the stages see the same faces, the vertices scaled by a power of two (exactly)
    assert np.array_equal(checked.mesh.faces, mesh.faces)
    assert np.array_equal(checked.mesh.vertices, np.ldexp(mesh.vertices, checked.shift))
    diagonal = np.linalg.norm(np.ptp(checked.mesh.vertices, axis=0))
    assert 1.0 <= diagonal < 2.0
    # a mesh already of that size is the stages' mesh itself, not a copy
    unit = trimesh.Trimesh(checked.mesh.vertices, mesh.faces, process=False)
    again = check_mesh(unit)
    assert again.mesh is unit and again.shift == 0
    assert checked.report["repairs"] == []
    assert checked.report["boundary_edges"] == 0 and checked.report["non_manifold_edges"] == 0


def test_a_moebius_strip_is_reported_as_not_orientable() -> None:
    n = 24
    angle = np.linspace(0, 2 * np.pi, n, endpoint=False)
    vertices = []
    for t in angle:
        for s in (-0.3, 0.3):
            r = 1 + s * np.cos(t / 2)
            vertices.append([r * np.cos(t), r * np.sin(t), s * np.sin(t / 2)])
    faces = []
    for i in range(n):
        a, b = 2 * i, 2 * i + 1
        c, d = (2 * (i + 1), 2 * (i + 1) + 1) if i < n - 1 else (1, 0)  # the half twist
        faces += [[a, b, d], [a, d, c]]
    checked = check_mesh(trimesh.Trimesh(np.array(vertices), np.array(faces), process=False))
    assert checked.report["non_orientable_components"] == 1
    assert any("cannot be oriented" in r for r in checked.report["repairs"])
    result = meshseg.segment((np.array(vertices), np.array(faces)), k=2)
    assert result.k == 2


def test_open_boundaries_and_a_non_manifold_fin_are_segmented(limbs) -> None:
    mesh, truth = limbs
    keep = np.ones(len(mesh.faces), dtype=bool)
    keep[[10, 11, 12]] = False  # a hole in the body
    a, b, _ = mesh.faces[100]
    apex = len(mesh.vertices)
    vertices = np.vstack([mesh.vertices, mesh.vertices[a] + [0.0, 0.0, 0.02]])
    faces = np.vstack([mesh.faces[keep], [[a, b, apex]]])  # a third face on edge (a, b)
    result = meshseg.segment((vertices, faces), k=5)
    assert result.k == 5 and len(result.labels) == len(faces)
    assert rand_index_error(result.labels[:-1], truth[keep]) < 0.05
    report = result.report["input"]
    assert report["boundary_edges"] > 0 and report["non_manifold_edges"] == 1


# ---------------------------------------------------------------- components and k


def test_dust_never_takes_a_segment_of_its_own() -> None:
    mesh = sphere_with([fragment(1.5 + 0.2 * i) for i in range(5)])
    sphere_faces = len(trimesh.creation.icosphere(3).faces)
    result = meshseg.segment(mesh, k=3)
    assert result.k == 3
    # the sphere itself is split into the three segments; each fragment joins one
    assert len(np.unique(result.labels[:sphere_faces])) == 3
    assert result.report["input"]["dust_components"] == 5


def test_a_stray_degenerate_face_does_not_eat_a_segment() -> None:
    sphere = trimesh.creation.icosphere(3)
    faces = np.vstack([sphere.faces, [[0, 0, 1]]])
    result = meshseg.segment((sphere.vertices, faces), k=3)
    assert len(np.unique(result.labels[:-1])) == 3


@pytest.mark.parametrize("config", ["default", "paper"])
@pytest.mark.parametrize("k", [2, 3, 7])
def test_k_is_exact_on_several_separate_parts(config: str, k: int) -> None:
    spheres = [trimesh.creation.icosphere(2) for _ in range(4)]
    for i, s in enumerate(spheres):
        s.apply_translation([3.0 * i, 0.0, 0.0])
    result = meshseg.segment(trimesh.util.concatenate(spheres), config=config, k=k)
    assert result.k == k
    if k < 4:
        # whole parts share segments: no sphere is cut while others are joined
        per_sphere = result.labels.reshape(4, -1)
        assert all(len(np.unique(row)) == 1 for row in per_sphere)


def test_automatic_k_ignores_dust(limbs) -> None:
    mesh, _ = limbs
    alone = meshseg.segment(mesh).k
    debris = [fragment(3.0 + 0.1 * i, radius=0.02) for i in range(6)]
    dusty = trimesh.util.concatenate([mesh, *debris])
    assert meshseg.segment(dusty).k == alone


def test_join_closest_joins_nearest_segments_first() -> None:
    centroids = np.array([[0.0, 0, 0], [1, 0, 0], [1.1, 0, 0], [5, 0, 0]])
    labels = np.array([0, 1, 2, 3])
    assert join_closest(centroids, labels, 3).tolist() == [0, 1, 1, 2]
    assert join_closest(centroids, labels, 2).tolist() == [0, 0, 0, 1]


def test_split_largest_cuts_a_segment_into_connected_halves() -> None:
    mesh = trimesh.creation.icosphere(2)
    labels = split_largest(mesh, np.zeros(len(mesh.faces), dtype=int), 2)
    assert np.bincount(labels).min() > len(mesh.faces) / 4
    assert exact_count(mesh, labels, 2).tolist() == labels.tolist()


def test_restore_labels_gives_set_aside_faces_their_nearest_label() -> None:
    box = trimesh.creation.box()
    faces = np.vstack([box.faces, box.faces[:1]])
    mesh = trimesh.Trimesh(box.vertices, faces, process=False)
    checked = check_mesh(mesh)
    assert checked.core is not None and len(checked.core) == 12
    labels = restore_labels(mesh, checked, np.arange(12))
    assert labels[12] == labels[0] == 0


# ---------------------------------------------------------------- scenes


def test_a_glb_scene_of_several_meshes_is_segmented_as_one(capsys, tmp_path: Path) -> None:
    scene = trimesh.Scene()
    for i in range(2):
        box = trimesh.creation.box()
        scene.add_geometry(
            box,
            node_name=f"box{i}",
            transform=trimesh.transformations.translation_matrix([3.0 * i, 0, 0]),
        )
    path = tmp_path / "two.glb"
    path.write_bytes(scene.export(file_type="glb"))
    code, _ = run(capsys, "segment", str(path), "--k", "2", "-q", "-o", str(tmp_path))
    assert code == 0
    labels = read_seg(tmp_path / "two.seg", 24)
    assert sorted(np.bincount(labels).tolist()) == [12, 12]


def test_a_multi_object_obj_keeps_the_files_face_order(capsys, tmp_path: Path) -> None:
    # two boxes far apart whose faces alternate in the file, in two objects and materials
    a, b = trimesh.creation.box(), trimesh.creation.box()
    b.apply_translation([5.0, 0.0, 0.0])
    lines = [f"v {x} {y} {z}" for x, y, z in np.vstack([a.vertices, b.vertices])]
    for i in range(12):
        fa = a.faces[i] + 1
        fb = b.faces[i] + 9
        lines += ["o left", "usemtl red", "f {} {} {}".format(*fa)]
        lines += ["o right", "usemtl blue", "f {} {} {}".format(*fb)]
    path = tmp_path / "mixed.obj"
    path.write_text("\n".join(lines) + "\n")
    code, _ = run(capsys, "segment", str(path), "--k", "2", "-q", "-o", str(tmp_path))
    assert code == 0
    labels = read_seg(tmp_path / "mixed.seg", 24)
    assert len(set(labels[0::2].tolist())) == 1 and len(set(labels[1::2].tolist())) == 1
    assert labels[0] != labels[1]


def test_repairs_are_printed_by_the_cli_and_kept_in_the_report(capsys, tmp_path: Path) -> None:
    sphere = trimesh.creation.icosphere(3)
    faces = np.vstack([sphere.faces, sphere.faces[:2]])
    path = tmp_path / "twice.off"
    path.write_text(
        trimesh.exchange.off.export_off(trimesh.Trimesh(sphere.vertices, faces, process=False))
    )
    code, err = run(capsys, "segment", str(path), "--k", "2", "-o", str(tmp_path))
    assert code == 0
    assert "twice.off: 2 duplicate faces set aside" in err
    import json

    report = json.loads((tmp_path / "twice.json").read_text())
    assert report["input"]["duplicate_faces"] == 2


def test_the_check_keeps_the_adjacency_and_components_of_the_mesh_it_returns():
    # dual_graph and face_components reuse them (no second edge sort on a large mesh);
    # they must equal what those compute, also after faces are flipped or set aside
    from meshseg.mesh import geometry
    from meshseg.mesh.check import check_mesh

    rng = np.random.default_rng(0)
    sphere = trimesh.creation.icosphere(2)
    faces = sphere.faces.copy()
    flip = rng.random(len(faces)) < 0.3
    faces[flip] = faces[flip][:, [0, 2, 1]]
    box = trimesh.creation.box().apply_translation([5, 0, 0])
    dust = trimesh.creation.icosphere(0).apply_scale(0.01).apply_translation([-5, 0, 0])
    joined = trimesh.util.concatenate([trimesh.Trimesh(sphere.vertices, faces), box, dust])
    for mesh in (sphere, joined, trimesh.Trimesh(joined.vertices, np.r_[joined.faces, faces[:3]])):
        checked = check_mesh(mesh)
        known = checked.adjacency
        assert known is not None and known.n_faces == len(checked.mesh.faces)
        pairs, edges = geometry.face_adjacency(checked.mesh.faces)
        assert np.array_equal(known.pairs, pairs) and np.array_equal(known.edges, edges)
        components = geometry.pair_components(len(checked.mesh.faces), pairs)
        assert np.array_equal(known.components, components)
        graph = geometry.dual_graph(checked.mesh, known)
        again = geometry.dual_graph(checked.mesh)
        assert np.array_equal(graph.katz_tal_weights(0.8, 0.2), again.katz_tal_weights(0.8, 0.2))


def test_an_adjacency_of_another_mesh_is_refused():
    from meshseg.mesh import geometry
    from meshseg.pipeline.memo import FullMeshMemo

    small, large = trimesh.creation.icosphere(1), trimesh.creation.icosphere(2)
    other = geometry.mesh_adjacency(small)
    for call in (
        lambda: geometry.dual_graph(large, other),
        lambda: geometry.face_components(large, other),
        lambda: FullMeshMemo(large, other),
    ):
        with pytest.raises(ValueError, match=f"{len(small.faces)} faces, not of this mesh's"):
            call()


def test_the_run_hands_the_checks_adjacency_to_the_stages(monkeypatch):
    # the edges of the mesh are sorted once, by the check: every stage that needs the
    # dual graph or the components of the full mesh (here the working mesh too) is
    # handed the check's adjacency through State.adjacency_of
    from meshseg.api import resolve_config
    from meshseg.mesh import check, geometry
    from meshseg.pipeline.runner import Pipeline
    from meshseg.pipeline.state import State

    sorts = []
    for module in (check, geometry):
        real = module.edge_structure
        monkeypatch.setattr(
            module, "edge_structure", lambda f, real=real: sorts.append(1) or real(f)
        )
    seen = []
    real_of = State.adjacency_of

    def spy(self, mesh):
        known = real_of(self, mesh)
        seen.append((mesh is self.full_mesh, known is not None))
        return known

    monkeypatch.setattr(State, "adjacency_of", spy)
    mesh = trimesh.creation.icosphere(3, radius=0.5)  # 1280 faces: the stages see it as it is
    labels = Pipeline.from_spec(resolve_config("default")).run(mesh).labels
    assert len(labels) == len(mesh.faces)
    assert len(sorts) == 1  # the check's, and no stage's
    assert seen and all(known for _, known in seen)  # distance, embed, merge, ... asked
    monkeypatch.setattr(State, "adjacency_of", lambda self, mesh: None)
    sorts.clear()
    assert np.array_equal(Pipeline.from_spec(resolve_config("default")).run(mesh).labels, labels)
    assert len(sorts) > 1  # without it the stages sort the edges again: same labels


def test_a_run_leaves_the_callers_mesh_as_it_was():
    from meshseg.api import resolve_config
    from meshseg.pipeline.runner import Pipeline

    mesh = trimesh.creation.icosphere(2, radius=0.5)  # checked as it is: the stages see it
    before = set(vars(mesh))
    result = Pipeline.from_spec(resolve_config("fixed-k")).run(mesh)
    assert result.state.full_mesh is mesh
    assert set(vars(mesh)) == before  # the check and the stages attach nothing to it


def test_the_edges_sorted_in_a_thread_give_the_check_its_serial_result(monkeypatch) -> None:
    # above THREADED_EDGES_FACES the edges of all faces are sorted beside the face
    # tests and used when no face is set aside; the result must be the serial one
    import threading

    from meshseg.mesh import check

    sphere = trimesh.creation.icosphere(3)
    faces = sphere.faces.copy()
    faces[:40] = faces[:40][:, [0, 2, 1]]  # flipped: a working mesh of its own
    flipped = trimesh.Trimesh(sphere.vertices, faces, process=False)
    with_twins = trimesh.Trimesh(sphere.vertices, np.r_[faces, faces[:5]], process=False)
    threads: list[str] = []
    real = check.edge_structure

    def spy(faces):
        threads.append(threading.current_thread().name)
        return real(faces)

    monkeypatch.setattr(check, "edge_structure", spy)
    monkeypatch.setattr(check, "available_cpus", lambda: 2)
    for mesh in (sphere, flipped, with_twins):
        results = []
        for threshold in (10**12, 1):
            monkeypatch.setattr(check, "THREADED_EDGES_FACES", threshold)
            threads.clear()
            checked = check.check_mesh(mesh)
            known = checked.adjacency
            arrays = (known.pairs, known.edges, known.components, known.slots)
            results.append((checked, [np.asarray(a).copy() for a in arrays], list(threads)))
        (serial, serial_known, serial_threads), (threaded, threaded_known, used) = results
        assert serial.report == threaded.report
        assert np.array_equal(serial.mesh.faces, threaded.mesh.faces)
        assert all(np.array_equal(a, b) for a, b in zip(serial_known, threaded_known, strict=True))
        assert serial_threads == ["MainThread"]
        # the threaded sort runs first, and a second sort only when faces were set aside
        assert used[0] == "meshseg-check-edges"
        assert used[1:] == (["MainThread"] if mesh is with_twins else [])


def test_an_error_in_the_face_tests_is_raised_after_the_edge_thread_ends(monkeypatch) -> None:
    import threading

    from meshseg.mesh import check

    ended = threading.Event()
    real = check.edge_structure

    def slow_and_failing(faces):
        real(faces)
        ended.set()
        raise MemoryError("the thread's own error")

    def face_tests_fail(faces):
        raise ValueError("the face tests' error")

    monkeypatch.setattr(check, "edge_structure", slow_and_failing)
    monkeypatch.setattr(check, "duplicate_faces", face_tests_fail)
    monkeypatch.setattr(check, "available_cpus", lambda: 2)
    monkeypatch.setattr(check, "THREADED_EDGES_FACES", 1)
    with pytest.raises(ValueError, match="face tests"):
        check.check_mesh(trimesh.creation.icosphere(2))
    assert ended.is_set()


def test_edge_structure_equals_trimesh_adjacency_on_large_vertex_ids() -> None:
    """The packed sort and the argsort (ids too large to pack) give trimesh's pairs and edges."""
    from meshseg.mesh import geometry

    mesh = trimesh.creation.icosphere(4)
    faces = np.asarray(mesh.faces)
    for offset in (0, 1 << 30):  # 2**30: keys too large to pack with their index
        shifted = faces + offset
        structure = geometry.edge_structure(shifted)
        assert np.array_equal(structure.pairs, mesh.face_adjacency)
        assert np.array_equal(structure.edges, mesh.face_adjacency_edges + offset)
        assert structure.agree.all() and structure.boundary_edges == 0


def test_sort_order_is_exact() -> None:
    from meshseg.mesh.geometry import sort_order

    rng = np.random.default_rng(0)
    for top in (5, 1 << 40, 1 << 61):
        key = rng.integers(0, top, 5000)
        key[::7] = key[0]
        order, ordered = sort_order(key)
        assert np.array_equal(ordered, np.sort(key))
        assert np.array_equal(key[order], ordered)


def test_sort_order_breaks_ties_by_index_on_both_routes() -> None:
    from meshseg.mesh.geometry import sort_order

    rng = np.random.default_rng(1)
    for top in (50, 1 << 61):  # packed with the index, and argsorted
        key = rng.integers(0, top, 20000)
        key[rng.integers(0, len(key), 5000)] = key[3]  # a long run of ties
        order, _ = sort_order(key)
        assert np.array_equal(order, np.lexsort((np.arange(len(key)), key)))


def test_sort_order_is_the_stable_argsort_on_every_route() -> None:
    from meshseg.mesh import geometry

    rng = np.random.default_rng(2)
    calls = []
    bucket = geometry._bucket_sort_order

    def counted(*args):
        calls.append(len(args[0]))
        return bucket(*args)

    # packed with the index; bucketed by the top bits (a few and many buckets); argsorted
    cases = ((30000, 1 << 40), (30000, 1 << 50), (30000, 1 << 61), (70000, 1 << 62))
    routes = []
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(geometry, "_bucket_sort_order", counted)
        for n, top in cases:
            key = rng.integers(0, top, n)
            key[rng.integers(0, n, n // 4)] = key[5]  # a long run of ties
            key[rng.integers(0, n, n // 10)] = top - 1  # ties in the last bucket
            before = len(calls)
            order, ordered = geometry.sort_order(key)
            routes.append(len(calls) > before)
            expected = np.argsort(key, kind="stable")
            assert np.array_equal(order, expected)
            assert np.array_equal(ordered, key[expected])
    assert routes == [False, True, True, False]


def test_each_face_lists_its_neighbours_in_pair_order() -> None:
    from meshseg.mesh.geometry import dual_graph

    mesh = trimesh.creation.icosphere(subdivisions=3)
    graph = dual_graph(mesh)
    for face in (0, 17, len(mesh.faces) - 1):
        row = slice(graph.indptr[face], graph.indptr[face + 1])
        edges = graph.edge_id[row]
        assert np.all(np.diff(edges) > 0)
        assert set(graph.neighbour[row]) == set(graph.pairs[edges].ravel()) - {face}


def test_group_rows_numbers_groups_by_first_appearance() -> None:
    from meshseg.mesh.geometry import group_rows

    rows = np.array([[3, 1, 2], [0, 0, 1], [3, 1, 2], [5, 5, 5], [0, 0, 1]])
    first, group = group_rows(rows)
    assert first.tolist() == [0, 1, 3] and group.tolist() == [0, 1, 0, 2, 1]
    first, group = group_rows(rows[[0, 1, 3]])  # all distinct: the fast path
    assert first.tolist() == [0, 1, 2] and group.tolist() == [0, 1, 2]


def test_the_dual_graphs_geometry_equals_trimeshs_bit_for_bit() -> None:
    from meshseg.algorithms.refine import _centroid_distance
    from meshseg.mesh.check import _cross
    from meshseg.mesh.geometry import dual_graph, face_centroids

    rng = np.random.default_rng(3)
    mesh = trimesh.creation.icosphere(subdivisions=3)
    mesh.vertices = mesh.vertices + rng.normal(0, 0.01, mesh.vertices.shape)
    graph = dual_graph(mesh)
    assert np.array_equal(face_centroids(mesh.vertices, mesh.faces), mesh.triangles_center)
    ends = mesh.vertices[graph.edges]
    assert np.array_equal(graph.edge_length, np.linalg.norm(ends[:, 0] - ends[:, 1], axis=1))
    centres = mesh.triangles_center[graph.pairs]
    expected = np.linalg.norm(centres[:, 0] - centres[:, 1], axis=1)
    assert np.array_equal(_centroid_distance(graph, mesh.triangles_center), expected)
    corner, cross = _cross(mesh.vertices, mesh.faces)
    assert np.array_equal(corner, mesh.triangles[:, 0])
    assert np.array_equal(
        cross, np.cross(*(mesh.triangles[:, 1:] - corner[:, None]).swapaxes(0, 1))
    )


@pytest.mark.parametrize("degenerate", [False, True])
def test_face_normals_and_area_equal_trimeshs_bit_for_bit(degenerate: bool) -> None:
    from meshseg.mesh.geometry import face_normals_and_area, surface_area

    rng = np.random.default_rng(5)
    mesh = trimesh.creation.icosphere(subdivisions=3)
    vertices = mesh.vertices * rng.uniform(0.5, 2.0, 3) + rng.normal(0, 0.01, mesh.vertices.shape)
    faces = mesh.faces.copy()
    if degenerate:  # zero-area faces have zero normals, as trimesh gives them
        faces[[3, 40]] = faces[[3, 40]][:, [0, 0, 1]]
    reference = trimesh.Trimesh(vertices, faces, process=False)
    normals, area = face_normals_and_area(vertices, faces)
    assert np.array_equal(normals, reference.face_normals)
    assert area == reference.area and surface_area(vertices, faces) == reference.area
    assert not np.any(normals[[3, 40]]) if degenerate else np.all(np.any(normals, axis=1))


@pytest.mark.parametrize("degenerate", [False, True])
def test_face_geometry_equals_the_separate_functions_bit_for_bit(degenerate: bool) -> None:
    from meshseg.mesh.geometry import (
        dual_graph,
        face_centroids,
        face_geometry,
        face_normals_and_area,
    )

    rng = np.random.default_rng(6)
    mesh = trimesh.creation.icosphere(subdivisions=3)
    vertices = mesh.vertices * rng.uniform(0.5, 2.0, 3) + rng.normal(0, 0.01, mesh.vertices.shape)
    faces = mesh.faces.copy()
    if degenerate:
        faces[[3, 40]] = faces[[3, 40]][:, [0, 0, 1]]
    normals, area, centroids = face_geometry(vertices, faces)
    want_normals, want_area = face_normals_and_area(vertices, faces)
    reference = trimesh.Trimesh(vertices, faces, process=False)
    assert np.array_equal(normals, want_normals) and area == want_area
    assert np.array_equal(centroids, face_centroids(vertices, faces))
    assert np.array_equal(centroids, reference.triangles_center)
    graph = dual_graph(reference)  # the dual graph's cached geometry is the same
    assert np.array_equal(graph.centroids, centroids) and np.array_equal(graph.normals, normals)


def test_the_by_face_layout_from_slots_equals_the_sorted_one() -> None:
    from meshseg.mesh.geometry import DualGraph, dual_graph

    sphere = trimesh.creation.icosphere(3)
    faces = sphere.faces.copy()
    faces[::7] = faces[::7][:, [0, 2, 1]]  # some reversed
    fin = [[faces[0, 0], faces[0, 1], len(sphere.vertices)]]  # a third face on an edge
    open_part = faces[10:]  # a hole: boundary edges
    twins = faces[:4]  # duplicates: pairs of twin faces
    degenerate = [[faces[5, 0], faces[5, 0], faces[5, 1]]]  # an edge used twice by one face
    vertices = np.vstack([sphere.vertices, [[0.0, 0.0, 2.0]]])
    for extra in (
        faces,
        np.r_[faces, fin],
        open_part,
        np.r_[faces, twins],
        np.r_[faces, degenerate],
    ):
        mesh = trimesh.Trimesh(vertices, extra, process=False)
        graph = dual_graph(mesh)
        assert graph.slots is not None
        sorted_graph = DualGraph(
            graph.n_faces, graph.pairs, graph.edges, graph.vertices, graph.faces
        )
        for name in ("indptr", "neighbour", "edge_id"):
            assert np.array_equal(getattr(graph, name), getattr(sorted_graph, name)), name
    # the check's remembered adjacency carries slots to the stages' dual graph
    checked = check_mesh(trimesh.Trimesh(sphere.vertices, faces, process=False))
    graph = dual_graph(checked.mesh)
    assert graph.slots is not None
    resorted = DualGraph(graph.n_faces, graph.pairs, graph.edges, graph.vertices, graph.faces)
    assert np.array_equal(graph.neighbour, resorted.neighbour)
    assert np.array_equal(graph.edge_id, resorted.edge_id)


def test_the_by_face_layout_is_32_bit_and_equals_the_64_bit_one(monkeypatch) -> None:
    import meshseg.mesh.geometry as geometry

    mesh = trimesh.creation.annulus(0.5, 1.0, 0.3, sections=40)  # open: faces of 2 neighbours
    mesh.merge_vertices()
    small = geometry.dual_graph(mesh)
    assert small.slots is not None
    layout = [small.indptr, small.neighbour, small.edge_id]
    assert [a.dtype for a in layout] == [np.dtype(np.int32)] * 3
    assert geometry.index_dtype(2**31 - 2) is np.int32 and geometry.index_dtype(2**31) is np.int64
    # a layout too large for 32 bits: the same entries, in 64 bits, by both routes
    monkeypatch.setattr(geometry, "index_dtype", lambda largest: np.int64)
    monkeypatch.setattr(geometry, "_GATHER_CHUNK", 7)  # the gather in many chunks
    for graph in (
        geometry.dual_graph(mesh),
        geometry.DualGraph(small.n_faces, small.pairs, small.edges, small.vertices, small.faces),
    ):
        wide = [graph.indptr, graph.neighbour, graph.edge_id]
        assert [a.dtype for a in wide] == [np.dtype(np.int64)] * 3
        for a, b in zip(layout, wide, strict=True):
            assert np.array_equal(a, b)


def test_the_edge_structure_is_32_bit_and_equals_the_64_bit_one(monkeypatch) -> None:
    import meshseg.mesh.geometry as geometry

    mesh = trimesh.creation.icosphere(3)
    faces = np.r_[mesh.faces, mesh.faces[:5]]  # twins: non-manifold edges too
    small = geometry.edge_structure(faces)
    assert small.pairs.dtype == np.int32 and small.edges.dtype == np.int32
    assert np.array_equal(geometry.edge_structure(mesh.faces).pairs, mesh.face_adjacency)
    flipped = faces.copy()
    flipped[::9] = flipped[::9, ::-1]  # the check turns these round: its adjacency stays 32-bit
    checked = check_mesh(trimesh.Trimesh(mesh.vertices, flipped, process=False))
    assert checked.adjacency.edges.dtype == np.int32
    monkeypatch.setattr(geometry, "index_dtype", lambda largest: np.int64)
    wide = geometry.edge_structure(faces)
    assert wide.pairs.dtype == np.int64 and wide.edges.dtype == np.int64
    for name in ("pairs", "edges", "agree", "slots", "boundary_edges", "non_manifold_edges"):
        assert np.array_equal(getattr(small, name), getattr(wide, name)), name


def test_row_norms_equal_numpys_norm_bit_for_bit() -> None:
    from meshseg.mesh.geometry import row_norms

    rng = np.random.default_rng(11)
    rows = rng.normal(size=(20_000, 3)) * rng.uniform(1e-8, 1e8, (20_000, 1))
    rows[:3] = [[0.0, 0.0, 0.0], [np.inf, 1.0, 0.0], [3.0, 4.0, 12.0]]
    assert np.array_equal(row_norms(rows), np.linalg.norm(rows, axis=1))
    assert row_norms(rows)[2] == 13.0
    flat = rng.normal(size=(5, 2))  # other shapes go to numpy itself
    assert np.array_equal(row_norms(flat), np.linalg.norm(flat, axis=-1))
