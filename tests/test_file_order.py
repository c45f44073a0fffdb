"""Line i of the ``.seg`` is face i of the file, for every format and at every scale.

Each reader test builds a file whose face i sits at x = i (a row of small,
separate polygons), so the position of every triangle tells which file face
it came from; the run tests segment a shape with parts written in the ways
that used to reorder faces (relative OBJ indices, PLY mixing triangles and
quads, a GLB of several nodes) and compare the ``.seg`` with the labels of
the same faces read from a plain triangle file.
"""

from __future__ import annotations

import base64
import json
import struct
from pathlib import Path

import numpy as np
import pytest
import trimesh

import meshseg
from meshseg.cli import main
from meshseg.io.meshes import load_mesh
from meshseg.io.segfile import read_seg
from meshseg.labels import renumber
from meshseg.mesh.polygons import file_faces, unify_polygons

from mesh_files import write_glb_nodes, write_obj_relative, write_off, write_ply
from shapes import body_with_limbs

# ------------------------------------------------------- files whose faces tell their index

#: Corners of each face of the row: triangles, quads and a pentagon, mixed.
SIZES = [3, 4, 3, 5, 4, 4, 3, 3, 4, 6, 3, 4]


def polygon_row(sizes: list[int] = SIZES) -> tuple[np.ndarray, list[list[int]]]:
    """Vertices and polygons: polygon i is a convex m-gon centred at x = i."""
    vertices, polygons = [], []
    for i, m in enumerate(sizes):
        angle = np.linspace(0, 2 * np.pi, m, endpoint=False)
        start = len(vertices)
        vertices.extend([i + 0.3 * np.cos(a), 0.3 * np.sin(a), 0.0] for a in angle)
        polygons.append(list(range(start, start + m)))
    return np.asarray(vertices), polygons


def face_index_of_triangles(mesh: trimesh.Trimesh) -> np.ndarray:
    """The file face each triangle sits in, read off its position (x = index)."""
    return np.rint(mesh.triangles_center[:, 0]).astype(np.int64)


@pytest.mark.parametrize(
    "kind", ["off", "obj-relative", "ply-ascii", "ply-binary"], ids=lambda k: k
)
def test_each_reader_keeps_the_files_faces_in_order(tmp_path: Path, kind: str) -> None:
    vertices, polygons = polygon_row()
    path = tmp_path / f"row.{kind.split('-')[0]}"
    if kind == "off":
        write_off(path, vertices, polygons)
    elif kind == "obj-relative":
        write_obj_relative(path, vertices, polygons)
    else:
        write_ply(path, vertices, polygons, binary=kind == "ply-binary")
    mesh = load_mesh(path)
    expected = np.repeat(np.arange(len(SIZES)), np.asarray(SIZES) - 2)
    assert np.array_equal(face_index_of_triangles(mesh), expected)
    assert np.array_equal(file_faces(mesh), expected)
    # a fan from the first corner: every triangle of polygon i uses its first vertex
    assert np.allclose(mesh.area, sum(0.5 * m * 0.09 * np.sin(2 * np.pi / m) for m in SIZES))


def test_a_glb_of_several_nodes_is_read_in_the_order_of_its_nodes_array(tmp_path: Path) -> None:
    pieces = [trimesh.creation.icosphere(0, radius=0.2) for _ in range(5)]
    path = tmp_path / "nodes.glb"
    write_glb_nodes(path, pieces, scene_order=[3, 0, 4, 1, 2])
    mesh = load_mesh(path)
    per = len(pieces[0].faces)
    assert len(mesh.faces) == 5 * per
    # node i was placed at x = i by its transform; faces come node 0 first
    assert np.array_equal(face_index_of_triangles(mesh), np.repeat(np.arange(5), per))
    assert file_faces(mesh) is None  # all triangles: no map needed


def test_a_mirroring_node_keeps_its_faces_outward(tmp_path: Path) -> None:
    path = tmp_path / "mirror.glb"
    write_glb_nodes(path, [trimesh.creation.icosphere(1)], scene_order=[0])
    doc_mesh = load_mesh(path)
    # rewrite the node's transform as a mirror in x
    data = bytearray(path.read_bytes())
    length = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(bytes(data[20 : 20 + length]))
    doc["nodes"][0] = {"mesh": 0, "scale": [-1.0, 1.0, 1.0]}
    text = json.dumps(doc).encode()
    text += b" " * (length - len(text))
    data[20 : 20 + length] = text[:length]
    path.write_bytes(bytes(data))
    mirrored = load_mesh(path)
    assert mirrored.volume > 0 and doc_mesh.volume > 0


# ---------------------------------------------------------------- whole runs, file to .seg


@pytest.fixture(scope="module")
def limbs_mesh() -> trimesh.Trimesh:
    mesh, _ = body_with_limbs(4, target_faces=1200)
    return mesh


@pytest.fixture(scope="module")
def limbs_labels(limbs_mesh: trimesh.Trimesh) -> np.ndarray:
    """``meshseg.segment(limbs_mesh).labels``, once for the module (the run is deterministic)."""
    labels = meshseg.segment(limbs_mesh).labels
    labels.flags.writeable = False  # shared: no test may change it
    return labels


def segment_file(tmp_path: Path, path: Path) -> np.ndarray:
    out = tmp_path / f"out-{path.name}"
    assert main(["segment", str(path), "-o", str(out), "-q"]) == 0
    return read_seg(out / f"{path.stem}.seg")


def test_an_obj_with_relative_indices_gives_the_labels_of_its_faces(
    tmp_path: Path, limbs_mesh: trimesh.Trimesh, limbs_labels: np.ndarray
) -> None:
    reference = limbs_labels
    path = tmp_path / "relative.obj"
    write_obj_relative(path, limbs_mesh.vertices, limbs_mesh.faces.tolist())
    mesh = load_mesh(path)
    assert np.isclose(mesh.area, limbs_mesh.area)  # the geometry is the file's
    assert np.array_equal(segment_file(tmp_path, path), reference)


def quads_of(mesh: trimesh.Trimesh) -> list[list[int]]:
    """The mesh's faces as polygons: pairs of neighbouring triangles joined into quads.

    A quad (a, b, c, d) made of triangles (a, b, c) and (a, c, d) fans back
    into the same two triangles. Every other face stays a triangle.
    """
    faces = mesh.faces.tolist()
    used = np.zeros(len(faces), dtype=bool)
    polygons = []
    partner = {}
    for f, g in mesh.face_adjacency:
        if f not in partner and g not in partner and (f + g) % 3 == 0:
            partner[f], partner[g] = g, f
    for f, tri in enumerate(faces):
        if used[f]:
            continue
        used[f] = True
        g = partner.get(f)
        if g is None or used[g]:
            polygons.append(tri)
            continue
        used[g] = True
        other = faces[g]
        d = next(v for v in other if v not in tri)
        # rotate tri so that its edge shared with g is (tri[2], tri[0]): quad a b c d
        for r in range(3):
            a, b, c = tri[r:] + tri[:r]
            if {a, c} <= set(other):
                polygons.append([a, b, c, d] if (c, a) in _edges(other) else [c, b, a, d])
                break
    return polygons


def _edges(face: list[int]) -> set[tuple[int, int]]:
    return {(face[i], face[(i + 1) % 3]) for i in range(3)}


def test_a_ply_mixing_triangles_and_quads_gives_one_label_per_file_face(
    tmp_path: Path, limbs_mesh: trimesh.Trimesh
) -> None:
    polygons = quads_of(limbs_mesh)
    assert 100 < sum(len(p) == 4 for p in polygons) < len(polygons) - 100
    path = tmp_path / "mixed.ply"
    write_ply(path, limbs_mesh.vertices, polygons, binary=True)
    # the same triangles, in the reader's order, as a plain triangle file
    mesh = load_mesh(path)
    plain = tmp_path / "plain.off"
    write_off(plain, mesh.vertices, mesh.faces.tolist())
    triangles = segment_file(tmp_path, plain)
    face = file_faces(mesh)
    assert face is not None and len(face) == len(mesh.faces)
    # each polygon takes the label covering most of its area
    expected = unify_polygons(triangles, face, mesh.area_faces)
    first = np.r_[True, face[1:] != face[:-1]]
    labels = segment_file(tmp_path, path)
    assert len(labels) == len(polygons)
    assert np.array_equal(labels, renumber(expected[first]))
    assert len(np.unique(labels)) == len(np.unique(triangles))


def test_unify_polygons_takes_the_label_of_most_area() -> None:
    labels = np.array([0, 1, 1, 2, 0, 2])
    face = np.array([0, 0, 0, 1, 1, 2])
    area = np.array([3.0, 1.0, 1.0, 1.0, 1.0, 1.0])
    # face 0: label 0 covers 3, label 1 covers 2; face 1: a tie goes to label 0
    assert unify_polygons(labels, face, area).tolist() == [0, 0, 0, 0, 0, 2]


def test_a_glb_of_several_nodes_gives_the_labels_in_node_order(
    tmp_path: Path, limbs_mesh: trimesh.Trimesh
) -> None:
    pieces = [limbs_mesh.copy().apply_scale(0.25) for _ in range(3)]
    path = tmp_path / "three.glb"
    write_glb_nodes(path, pieces, scene_order=[2, 0, 1])
    labels = segment_file(tmp_path, path)
    # node order: the first third of the labels are node 0's (at x = 0)
    placed = [p.copy().apply_translation([float(i), 0, 0]) for i, p in enumerate(pieces)]
    reference = meshseg.segment(trimesh.util.concatenate(placed)).labels
    assert np.array_equal(labels, reference)


# ---------------------------------------------------------------- unit-free geometry


@pytest.mark.parametrize("power", [*range(-9, 13), -300, 300])
def test_the_labels_do_not_depend_on_the_meshs_unit(
    tmp_path: Path, limbs_mesh: trimesh.Trimesh, limbs_labels: np.ndarray, power: int
) -> None:
    reference = limbs_labels
    scaled = trimesh.Trimesh(limbs_mesh.vertices * 10.0**power, limbs_mesh.faces, process=False)
    path = tmp_path / f"scaled{power}.off"
    write_off(path, scaled.vertices, scaled.faces.tolist())
    with np.errstate(all="raise"):
        labels = segment_file(tmp_path, path)
    assert np.array_equal(labels, reference)
    report = json.loads((tmp_path / f"out-{path.name}" / f"{path.stem}.json").read_text())
    assert report["input"]["repairs"] == []


def test_coordinates_float64_cannot_hold_get_one_line(capsys, tmp_path: Path) -> None:
    path = tmp_path / "huge.off"
    path.write_text("OFF\n3 1 0\n-1.7e308 0 0\n1.7e308 0 0\n0 1e308 0\n3 0 1 2\n")
    with np.errstate(all="raise"):
        code = main(["segment", str(path), "-o", str(tmp_path / "out"), "-q"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "huge.off" in err and "out of range" in err


def test_a_ply_of_extreme_coordinates_keeps_them(tmp_path: Path, limbs_mesh) -> None:
    path = tmp_path / "far.off"
    write_off(path, limbs_mesh.vertices * 1e300, limbs_mesh.faces.tolist())
    out = tmp_path / "out"
    assert main(["segment", str(path), "-o", str(out), "-q"]) == 0
    back = trimesh.load(out / "far.ply", process=False)
    assert np.allclose(back.vertices, limbs_mesh.vertices * 1e300, rtol=1e-12)


# ---------------------------------------------------------------- a bug of ours is named as ours


def test_a_nan_edge_weight_names_the_mesh_and_blames_meshseg(
    capsys, monkeypatch, tmp_path: Path, limbs_mesh: trimesh.Trimesh
) -> None:
    from meshseg.mesh.geometry import DualGraph

    real = DualGraph.katz_tal_weights

    def broken(self, delta: float, eta: float) -> np.ndarray:
        weights = np.array(real(self, delta, eta), dtype=np.float64)
        weights[0] = np.nan
        return weights

    monkeypatch.setattr(DualGraph, "katz_tal_weights", broken)
    path = tmp_path / "limbs.off"
    write_off(path, limbs_mesh.vertices, limbs_mesh.faces.tolist())
    code = main(["segment", str(path), "-o", str(tmp_path / "out"), "-q"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1, err
    assert str(path) in err and "bug in meshseg" in err and "weight nan" in err
    assert "yaml" not in err and "stages[" not in err


@pytest.mark.parametrize("encoding", ["ascii", "binary"])
def test_an_stl_gives_the_labels_of_its_facets_in_order(
    tmp_path: Path, limbs_mesh: trimesh.Trimesh, limbs_labels: np.ndarray, encoding: str
) -> None:
    reference = limbs_labels
    path = tmp_path / f"limbs-{encoding}.stl"
    data = limbs_mesh.export(file_type="stl_ascii" if encoding == "ascii" else "stl")
    path.write_bytes(data.encode() if isinstance(data, str) else data)
    read = load_mesh(path)
    # facet i is face i: same corners, in order
    assert np.allclose(read.triangles, limbs_mesh.triangles, atol=1e-6)
    assert np.array_equal(segment_file(tmp_path, path), reference)


def test_an_stl_without_endsolid_is_read_and_the_report_says_so(
    tmp_path: Path, limbs_mesh: trimesh.Trimesh
) -> None:
    text = limbs_mesh.export(file_type="stl_ascii")
    path = tmp_path / "open.stl"
    path.write_text(text[: text.rindex("endsolid")])
    labels = segment_file(tmp_path, path)
    assert len(labels) == len(limbs_mesh.faces)
    report = json.loads((tmp_path / "out-open.stl" / "open.json").read_text())
    assert report["input"]["repairs"][0].startswith("no endsolid line; read the")


def test_a_gltf_with_its_buffer_in_a_data_uri_reads_like_the_glb(tmp_path: Path) -> None:
    pieces = [trimesh.creation.icosphere(0, radius=0.2) for _ in range(3)]
    glb = tmp_path / "nodes.glb"
    write_glb_nodes(glb, pieces, scene_order=[1, 2, 0])
    data = glb.read_bytes()
    length = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20 : 20 + length])
    blob_length = struct.unpack_from("<I", data, 20 + length)[0]
    blob = data[28 + length : 28 + length + blob_length]
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(
        blob
    ).decode("ascii")
    gltf = tmp_path / "nodes.gltf"
    gltf.write_text(json.dumps(doc))
    a, b = load_mesh(glb), load_mesh(gltf)
    assert np.array_equal(a.faces, b.faces) and np.array_equal(a.vertices, b.vertices)
    assert np.array_equal(face_index_of_triangles(b), np.repeat(np.arange(3), 20))


def test_a_directory_given_as_the_mesh_is_named_as_one(capsys, tmp_path: Path) -> None:
    folder = tmp_path / "meshes.off"
    folder.mkdir()
    assert main(["segment", str(folder), "-o", str(tmp_path / "out"), "-q"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is a directory" in err and "not found" not in err
