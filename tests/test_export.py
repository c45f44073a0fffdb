"""Exports: the GLB (nodes, materials, extras, geometry, hierarchy), the per-part files, the
``meshseg export`` command, its errors and its atomicity, checked with the programs that read
them (trimesh, pymeshlab and the Khronos glTF-Validator).

The validator is the npm package ``gltf-validator``, run with node by ``tests/gltf_validate.mjs``
from ``.ci/node`` (``.ci/run`` installs it there; ``MESHSEG_GLTF_VALIDATOR`` names another
place). Without it the validator tests skip, unless ``MESHSEG_REQUIRE_GLTF_VALIDATOR=1``.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import signal
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
from test_recurse import config as recurse_config

from meshseg.api import EXAMPLE_MESH
from meshseg.cli import main
from meshseg.errors import MeshsegError
from meshseg.export import ExportSource, export_files, parse_exports
from meshseg.export.glb import srgb_to_linear
from meshseg.export.model import part_saliences
from meshseg.io.atomic import check_output_set, read_manifest
from meshseg.io.meshes import load_mesh
from meshseg.io.segfile import read_seg
from meshseg.mesh.polygons import file_faces
from meshseg.render import segment_colors

from cli_helpers import run_main
from shapes import body_with_limbs, limbs_with_joints

ROOT = Path(__file__).resolve().parents[1]
VALIDATE_SCRIPT = ROOT / "tests" / "gltf_validate.mjs"
VALIDATOR = Path(
    os.environ.get(
        "MESHSEG_GLTF_VALIDATOR", ROOT / ".ci" / "node" / "node_modules" / "gltf-validator"
    )
)
TIMEOUT = 120

#: a fast hierarchical config, that of tests/test_recurse.py: 5 parts, each limb split in two
HIERARCHICAL = recurse_config()

#: A mesh for the tests whose point is the files around a run, not its segments: a body with
#: four limbs in 1,500 faces segments in a quarter of the time of the 5,842-face example.
SMALL_MESH = body_with_limbs(4, 1500)[0]


# --------------------------------------------------------------------------- helpers


def read_glb(data: bytes) -> tuple[dict, bytes]:
    """The JSON and BIN chunks of a GLB, checking the container's structure."""
    magic, version, length = struct.unpack_from("<III", data, 0)
    assert (magic, version, length) == (0x46546C67, 2, len(data))
    json_length, json_type = struct.unpack_from("<II", data, 12)
    assert json_type == 0x4E4F534A and json_length % 4 == 0
    gltf = json.loads(data[20 : 20 + json_length])
    bin_length, bin_type = struct.unpack_from("<II", data, 20 + json_length)
    assert bin_type == 0x004E4942 and bin_length % 4 == 0
    start = 28 + json_length
    assert start + bin_length == len(data)
    return gltf, data[start : start + bin_length]


def accessor(gltf: dict, binary: bytes, index: int) -> np.ndarray:
    acc = gltf["accessors"][index]
    view = gltf["bufferViews"][acc["bufferView"]]
    dtype, width = {5126: ("<f4", 3), 5125: ("<u4", 1)}[acc["componentType"]]
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    values = np.frombuffer(binary, dtype=dtype, count=acc["count"] * width, offset=start)
    return values.reshape(acc["count"], width) if width > 1 else values


def part_triangles(gltf: dict, binary: bytes, node: dict) -> np.ndarray:
    """The corners of a node's triangles, (f, 3, 3) float32."""
    primitive = gltf["meshes"][node["mesh"]]["primitives"][0]
    positions = accessor(gltf, binary, primitive["attributes"]["POSITION"])
    indices = accessor(gltf, binary, primitive["indices"])
    return positions[indices.reshape(-1, 3)]


def run_cli(*argv: str, **kwargs) -> subprocess.CompletedProcess:
    """``meshseg ARGV``: through ``main`` in this process, or a process of its own with ``kwargs``.

    A Python process costs 0.55 s of start-up and imports; only a run that needs one
    (a resource limit set in ``preexec_fn``) gets it.
    """
    if not kwargs:
        return run_main(argv)
    return subprocess.run(
        [sys.executable, "-m", "meshseg.cli", *argv],
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
        **kwargs,
    )


def one_line_error(done: subprocess.CompletedProcess) -> str:
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1 and done.stderr.startswith("meshseg: error: "), done.stderr
    return done.stderr


def validate(paths: list[Path]) -> list[dict]:
    """Run the Khronos glTF-Validator on every file; assert 0 errors and 0 warnings."""
    node = shutil.which("node")
    if node is None or not (VALIDATOR / "package.json").is_file():
        why = f"the glTF-Validator is not installed ({VALIDATOR}; node: {node})"
        if os.environ.get("MESHSEG_REQUIRE_GLTF_VALIDATOR") == "1":
            pytest.fail(why + " and MESHSEG_REQUIRE_GLTF_VALIDATOR=1")
        pytest.skip(why)
    done = subprocess.run(
        [node, str(VALIDATE_SCRIPT), *map(str, paths)],
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
        env={**os.environ, "MESHSEG_GLTF_VALIDATOR": str(VALIDATOR)},
    )
    assert done.returncode == 0, done.stderr
    reports = [json.loads(line) for line in done.stdout.splitlines()]
    assert [r["file"] for r in reports] == [str(p) for p in paths]
    for report in reports:
        assert report["errors"] == 0 and report["warnings"] == 0, json.dumps(report, indent=1)
    return reports


def seg_labels(folder: Path, name: str) -> np.ndarray:
    return read_seg(folder / name)


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def flat(tmp_path_factory) -> Path:
    """The shipped example, default config, exported as GLB and parts at segment time."""
    out = tmp_path_factory.mktemp("flat")
    assert main(["segment", "--example", "-o", str(out), "--export", "glb,parts", "-q"]) == 0
    return out


@pytest.fixture(scope="module")
def hierarchical(tmp_path_factory) -> tuple[Path, trimesh.Trimesh]:
    """A body with jointed limbs, segmented hierarchically (2 levels) and exported."""
    work = tmp_path_factory.mktemp("hier")
    mesh, _, _ = limbs_with_joints(4, 3000)
    path = work / "jointed.ply"
    path.write_bytes(mesh.export(file_type="ply"))
    config = work / "h.yaml"
    config.write_text(json.dumps(HIERARCHICAL))
    out = work / "out"
    argv = ["segment", str(path), "-c", str(config), "-o", str(out), "--export", "glb", "-q"]
    assert main(argv) == 0
    return out, load_mesh(path)


@pytest.fixture(scope="module")
def example_mesh() -> trimesh.Trimesh:
    return load_mesh(EXAMPLE_MESH)


# --------------------------------------------------------------------------- the GLB


def test_the_glb_has_a_node_mesh_and_material_per_part(flat: Path, example_mesh) -> None:
    labels = seg_labels(flat, "example.seg")
    k = int(labels.max()) + 1
    gltf, binary = read_glb((flat / "example.glb").read_bytes())
    assert gltf["asset"]["version"] == "2.0"
    root = gltf["nodes"][gltf["scenes"][gltf["scene"]]["nodes"][0]]
    assert root["name"] == "example" and "mesh" not in root
    assert root["extras"] == {"parts": k, "faces": len(example_mesh.faces)}
    parts = [gltf["nodes"][i] for i in root["children"]]
    assert [p["name"] for p in parts] == [f"part {i}" for i in range(k)]
    assert [m["name"] for m in gltf["materials"]] == [f"part {i}" for i in range(k)]
    assert len(gltf["meshes"]) == k
    report = json.loads((flat / "example.json").read_text())
    salience = report["part_salience"]
    assert salience["labels"] == "example.seg" and len(salience["values"]) == k
    area = example_mesh.area_faces
    for i, node in enumerate(parts):
        extras = node["extras"]
        assert extras["part"] == i
        assert extras["faces"] == int((labels == i).sum())
        assert extras["area_share"] == pytest.approx(area[labels == i].sum() / area.sum(), abs=1e-6)
        assert extras["salience"] == salience["values"][i]
        material = gltf["materials"][gltf["meshes"][node["mesh"]]["primitives"][0]["material"]]
        color = material["pbrMetallicRoughness"]["baseColorFactor"]
        expected = srgb_to_linear(segment_colors([i])[0])
        np.testing.assert_allclose(color[:3], expected, atol=1e-6)
        # the node's triangles are the .seg's faces of its part, in the file's order
        corners = example_mesh.vertices[example_mesh.faces[labels == i]].astype(np.float32)
        np.testing.assert_array_equal(part_triangles(gltf, binary, node), corners)
    assert sum(p["extras"]["faces"] for p in parts) == len(example_mesh.faces)
    assert sum(p["extras"]["area_share"] for p in parts) == pytest.approx(1.0, abs=1e-5)
    # the merge stage ran: every part but the last of the mesh has a salience above 0
    assert sum(v is not None and v > 0 for v in salience["values"]) >= k - 1


def test_vertices_are_repeated_only_on_part_boundaries(flat: Path, example_mesh) -> None:
    labels = seg_labels(flat, "example.seg")
    gltf, _ = read_glb((flat / "example.glb").read_bytes())
    positions = [
        gltf["accessors"][m["primitives"][0]["attributes"]["POSITION"]]["count"]
        for m in gltf["meshes"]
    ]
    pairs = np.unique(example_mesh.faces * (labels.max() + 1) + labels[:, None])
    assert sum(positions) == len(pairs)
    used = len(np.unique(example_mesh.faces))
    assert used < sum(positions) < used * 1.2  # some repeated (boundaries), most not


def test_trimesh_loads_the_glb_as_a_scene_matching_the_seg(flat: Path) -> None:
    labels = seg_labels(flat, "example.seg")
    scene = trimesh.load(flat / "example.glb")
    assert isinstance(scene, trimesh.Scene)
    k = int(labels.max()) + 1
    faces = {}
    for name in scene.graph.nodes_geometry:
        _, geometry = scene.graph[name]
        faces[name] = len(scene.geometry[geometry].faces)
    assert faces == {f"part {i}": int((labels == i).sum()) for i in range(k)}
    assert scene.graph.transforms.parents["part 0"] == "example"


def test_the_glbs_pass_the_khronos_validator(flat: Path, hierarchical, tmp_path: Path) -> None:
    out, _ = hierarchical
    assert main(["export", str(flat / "example.json"), "--export", "parts", "--parts-format",
                 "glb", "-o", str(tmp_path), "-q"]) == 0  # fmt: skip
    per_part = sorted((tmp_path / "example.parts").glob("*.glb"))
    assert len(per_part) == int(seg_labels(flat, "example.seg").max()) + 1
    reports = validate([flat / "example.glb", out / "jointed.glb", *per_part])
    assert all(r["validator"] for r in reports)


def test_the_validator_sees_a_broken_glb(flat: Path, tmp_path: Path) -> None:
    """The validator check can fail: a GLB whose accessor bounds are wrong is refused."""
    gltf, binary = read_glb((flat / "example.glb").read_bytes())
    gltf["accessors"][0]["max"] = [v + 1.0 for v in gltf["accessors"][0]["max"]]
    text = json.dumps(gltf).encode()
    text += b" " * (-len(text) % 4)
    body = struct.pack("<II", len(text), 0x4E4F534A) + text
    body += struct.pack("<II", len(binary), 0x004E4942) + binary
    broken = tmp_path / "broken.glb"
    broken.write_bytes(struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body)
    with pytest.raises(AssertionError, match="ACCESSOR_MAX_MISMATCH"):
        validate([broken])


def test_a_hierarchical_run_exports_its_tree_as_nested_nodes(hierarchical) -> None:
    out, mesh = hierarchical
    labels = seg_labels(out, "jointed.seg")
    level1 = seg_labels(out, "jointed.level1.seg")
    gltf, binary = read_glb((out / "jointed.glb").read_bytes())
    nodes = gltf["nodes"]
    root = nodes[gltf["scenes"][0]["nodes"][0]]
    assert root["name"] == "jointed" and root["extras"]["levels"] == 2
    top = [nodes[i] for i in root["children"]]
    assert len(top) == int(level1.max()) + 1 == 5
    inner = [n for n in top if "children" in n]
    assert len(inner) == 4  # each limb split at its joint; the body is a leaf
    leaves_seen = []
    for node in top:
        j = node["extras"].get("level_part", None)
        if "children" not in node:  # a leaf at level 1: a part of the .seg
            assert node["name"] == f"part {node['extras']['part']}" and "mesh" in node
            leaves_seen.append(node["extras"]["part"])
            continue
        assert node["name"] == f"level 1 part {j}" and "mesh" not in node  # geometry in leaves
        assert node["extras"]["faces"] == int((level1 == j).sum())
        children = [nodes[i] for i in node["children"]]
        assert len(children) == 2
        for child in children:
            part = child["extras"]["part"]
            assert child["name"] == f"part {part}" and child["extras"]["level"] == 2
            assert "children" not in child
            assert child["extras"]["salience"] is None  # below level 1: no merge tree
            assert set(level1[labels == part]) == {j}  # nested in its level-1 part
            corners = mesh.vertices[mesh.faces[labels == part]].astype(np.float32)
            np.testing.assert_array_equal(part_triangles(gltf, binary, child), corners)
            leaves_seen.append(part)
        assert sum(nodes[i]["extras"]["faces"] for i in node["children"]) == node["extras"]["faces"]
    assert sorted(leaves_seen) == list(range(int(labels.max()) + 1))
    assert len(gltf["meshes"]) == len(gltf["materials"]) == len(leaves_seen)
    scene = trimesh.load(out / "jointed.glb")
    assert sum(len(g.faces) for g in scene.geometry.values()) == len(mesh.faces)


# --------------------------------------------------------------------------- per-part files


@pytest.mark.parametrize("fmt", ["ply", "obj", "stl", "glb"])
def test_the_parts_folder_in_each_format(flat: Path, tmp_path: Path, fmt: str) -> None:
    labels = seg_labels(flat, "example.seg")
    argv = ["export", str(flat / "example.json"), "--export", "parts", "-o", str(tmp_path)]
    assert main([*argv, "--parts-format", fmt, "-q"]) == 0
    k = int(labels.max()) + 1
    files = sorted((tmp_path / "example.parts").iterdir())
    assert [p.name for p in files] == [f"part_{i}.{fmt}" for i in range(k)]
    record = json.loads((tmp_path / "example.export.json").read_text())
    entries = record["export"]["parts"]["files"]
    assert [e["file"] for e in entries] == [f"example.parts/part_{i}.{fmt}" for i in range(k)]
    assert check_output_set(tmp_path, "example.export.json") == []
    for i, path in enumerate(files):
        loaded = trimesh.load(path, force="mesh", process=False)
        assert len(loaded.faces) == int((labels == i).sum()) == entries[i]["faces"]
        if fmt != "stl":  # STL repeats every corner; the others hold the compacted vertices
            assert len(loaded.vertices) == entries[i]["vertices"]
            assert loaded.faces.max() == len(loaded.vertices) - 1
        assert entries[i]["pieces"] == 1


def test_pymeshlab_reads_the_part_plys_and_the_colored_ply(flat: Path) -> None:
    pymeshlab = pytest.importorskip("pymeshlab")
    labels = seg_labels(flat, "example.seg")
    counts = []
    for path in sorted((flat / "example.parts").glob("*.ply")):
        ms = pymeshlab.MeshSet()
        ms.load_new_mesh(str(path))
        counts.append(ms.current_mesh().face_number())
        colors = ms.current_mesh().face_color_matrix()
        part = int(path.stem.split("_")[1])
        expected = segment_colors([part])[0] / 255.0
        np.testing.assert_allclose(colors[:, :3], np.tile(expected, (len(colors), 1)), atol=1e-6)
    assert counts == [int((labels == i).sum()) for i in range(int(labels.max()) + 1)]
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(flat / "example.ply"))
    assert ms.current_mesh().face_number() == len(labels)


def two_boxes_and_a_third() -> tuple[trimesh.Trimesh, np.ndarray]:
    boxes = [trimesh.creation.box(bounds=[[x, 0, 0], [x + 1, 1, 1]]) for x in (0.0, 2.0, 4.0)]
    mesh = trimesh.util.concatenate(boxes)
    labels = np.repeat([0, 1, 0], 12)  # part 0: the first and the third box
    return mesh, labels


def test_a_part_in_several_pieces_stays_one_file_and_says_so() -> None:
    mesh, labels = two_boxes_and_a_third()
    files, record = export_files(ExportSource("boxes", mesh, labels), ["glb", "parts"], "obj")
    assert sorted(files) == ["boxes.glb", "boxes.parts/part_0.obj", "boxes.parts/part_1.obj"]
    entries = record["parts"]["files"]
    assert [(e["faces"], e["vertices"], e["pieces"]) for e in entries] == [(24, 16, 2), (12, 8, 1)]
    gltf, _ = read_glb(files["boxes.glb"])
    assert [n["name"] for n in gltf["nodes"]] == ["boxes", "part 0", "part 1"]
    assert [n["extras"]["salience"] for n in gltf["nodes"][1:]] == [None, None]  # no merge tree


def test_polygon_input_exports_the_triangles_of_its_faces(tmp_path: Path) -> None:
    # a cube of 6 quads, one pentagon-free file: 12 triangles, 6 file faces
    box = trimesh.creation.box()
    corners = box.vertices
    quads = []
    for axis in range(3):
        for side in (-0.5, 0.5):
            ids = [i for i, v in enumerate(corners) if np.isclose(v[axis], side)]
            centre = corners[ids].mean(axis=0)
            others = [a for a in range(3) if a != axis]
            angle = np.arctan2(*(corners[ids][:, others] - centre[others]).T[::-1])
            ring = [ids[i] for i in np.argsort(angle)]
            quads.append(ring if side > 0 else ring[::-1])
    path = tmp_path / "cube.off"
    lines = ["OFF", f"{len(corners)} 6 0", *(" ".join(map(str, v)) for v in corners)]
    path.write_text("\n".join([*lines, *(" ".join(map(str, [4, *q])) for q in quads)]) + "\n")
    mesh = load_mesh(path)
    face = file_faces(mesh)
    assert len(mesh.faces) == 12 and face is not None and face.max() == 5
    labels = (face >= 3).astype(np.int64)  # 3 file faces each
    files, _ = export_files(ExportSource("cube", mesh, labels), ["glb"])
    gltf, _ = read_glb(files["cube.glb"])
    root = gltf["nodes"][0]
    assert root["extras"] == {"parts": 2, "faces": 12, "file_faces": 6}
    assert [(n["extras"]["faces"], n["extras"]["file_faces"]) for n in gltf["nodes"][1:]] == [
        (6, 3),
        (6, 3),
    ]


def test_part_saliences_come_from_the_merge_tree() -> None:
    from meshseg.algorithms.parts import MergeTree

    # pieces 0..3; merges: 3 into 2 (forced), then 1 into 0 (salience 2.5), then 2 into 0 (7.0)
    pieces = np.array([0, 0, 1, 1, 2, 3])
    tree = MergeTree(pieces, np.array([[2, 3], [0, 1], [0, 2]]), np.array([-np.inf, 2.5, 7.0]))
    # the cut at 3 parts: {0}, {1}, {2, 3}; labels numbered like the run's
    assert part_saliences(np.array([0, 0, 1, 1, 2, 2]), tree) == [2.5, 2.5, 7.0]
    # at 2 parts: {0, 1}, {2, 3}, joined by the merge of salience 7
    assert part_saliences(np.array([0, 0, 0, 0, 1, 1]), tree) == [7.0, 7.0]
    assert part_saliences(np.zeros(6, dtype=np.int64), tree) == [None]  # nothing left to merge
    assert part_saliences(np.array([0, 0, 1, 1, 2, 2]), None) == [None, None, None]


# --------------------------------------------------------------------------- meshseg export


def test_export_from_the_run_equals_the_export_at_segment_time(flat, hierarchical, tmp_path):
    again = tmp_path / "again"
    assert main(["export", str(flat / "example.json"), "--export", "glb,parts",
                 "-o", str(again), "-q"]) == 0  # fmt: skip
    made = sorted(p.relative_to(flat) for p in flat.rglob("*") if p.suffix == ".glb")
    made += sorted(p.relative_to(flat) for p in (flat / "example.parts").iterdir())
    assert len(made) > 5
    for name in made:
        assert (again / name).read_bytes() == (flat / name).read_bytes(), name
    out, _ = hierarchical
    assert main(["export", str(out / "jointed.json"), "--export", "glb", "-o",
                 str(tmp_path / "h"), "-q"]) == 0  # fmt: skip
    assert (tmp_path / "h" / "jointed.glb").read_bytes() == (out / "jointed.glb").read_bytes()


def test_export_into_the_run_folder_joins_its_output_set(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert main(["segment", "--example", "-o", str(out), "--export", "parts", "-q"]) == 0
    before = read_manifest(out / "example.json")
    ply_parts = sorted(p.name for p in (out / "example.parts").iterdir())
    argv = ["export", str(out / "example.json"), "--export", "glb", "--export", "parts"]
    assert main([*argv, "--parts-format", "stl", "-q"]) == 0
    after = read_manifest(out / "example.json")
    assert after["run_id"] == before["run_id"]  # the same run, its set now with the exports
    assert check_output_set(out, "example.json") == []
    names = {entry["name"] for entry in after["files"]}
    assert {"example.seg", "example.ply", "example.glb"} <= names
    stl = sorted(p.name for p in (out / "example.parts").iterdir())
    assert stl == [name.replace(".ply", ".stl") for name in ply_parts]  # the PLYs replaced
    report = json.loads((out / "example.json").read_text())
    assert report["export"]["glb"] == {"file": "example.glb"}
    assert report["export"]["parts"]["format"] == "stl"
    assert sorted(p.name for p in out.iterdir()) == [
        "example.glb",
        "example.json",
        "example.parts",
        "example.ply",
        "example.seg",
    ]


def test_export_errors_are_one_line(flat: Path, tmp_path: Path) -> None:
    run = str(flat / "example.json")
    assert "not found" in one_line_error(
        run_cli("export", str(tmp_path / "no.json"), "--export", "glb")
    )
    (tmp_path / "other.json").write_text('{"k": 3}')
    line = one_line_error(run_cli("export", str(tmp_path / "other.json"), "--export", "glb"))
    assert "not a meshseg run" in line
    assert "give what to export" in one_line_error(run_cli("export", run))
    line = one_line_error(run_cli("export", run, "--export", "obj"))
    assert "--export obj: obj is not an export" in line
    line = one_line_error(run_cli("export", run, "--export", "parts", "--parts-format", "fbx"))
    assert "--parts-format fbx" in line and "ply, obj, stl, glb" in line
    line = one_line_error(
        run_cli("segment", "--example", "-o", str(tmp_path / "s"), "--parts-format", "3ds")
    )
    assert "--parts-format 3ds" in line and not (tmp_path / "s").exists()
    with pytest.raises(MeshsegError, match="not an export"):
        parse_exports(["glb,nope"])
    assert parse_exports(["parts", "glb,parts", " GLB "]) == ("glb", "parts")


def test_a_moved_or_changed_mesh_is_named(tmp_path: Path) -> None:
    mesh = tmp_path / "cow.ply"
    mesh.write_bytes(SMALL_MESH.export(file_type="ply"))
    out = tmp_path / "out"
    assert main(["segment", str(mesh), "-o", str(out), "-q"]) == 0
    run = str(out / "cow.json")
    moved = tmp_path / "moved.ply"
    mesh.rename(moved)
    line = one_line_error(run_cli("export", run, "--export", "glb"))
    assert f"its input mesh {mesh} is not there" in line and "--mesh FILE" in line
    assert run_cli("export", run, "--export", "glb", "--mesh", str(moved), "-q").returncode == 0
    assert check_output_set(out, "cow.json") == [] and (out / "cow.glb").is_file()
    moved.write_bytes(moved.read_bytes() + b"\n")  # changed since the run
    line = one_line_error(run_cli("export", run, "--export", "glb", "--mesh", str(moved)))
    assert "is not the file the run segmented" in line
    (out / "cow.seg").write_text("0\n")  # the run's own files changed
    line = one_line_error(run_cli("export", run, "--export", "glb", "--mesh", str(moved)))
    assert "the run's files are not as it wrote them" in line


def _file_size_limit(limit: int):
    def apply() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # writes past the limit fail with EFBIG
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return apply


def snapshot(folder: Path) -> dict[str, bytes]:
    return {
        p.relative_to(folder).as_posix(): p.read_bytes() for p in folder.rglob("*") if p.is_file()
    }


def test_a_failed_export_leaves_no_half_written_file(tmp_path: Path) -> None:
    run_folder = tmp_path / "run"
    assert main(["segment", "--example", "-o", str(run_folder), "-q"]) == 0
    before = snapshot(run_folder)
    limit = 20_000  # the .seg fits; the PLY (re-staged with the set), GLB and part 0 do not
    assert len(before["example.seg"]) < limit < len(before["example.ply"])
    # into the run's folder: the whole set is staged again, with the exports
    done = run_cli(
        "export", str(run_folder / "example.json"), "--export", "glb,parts",
        preexec_fn=_file_size_limit(limit),
    )  # fmt: skip
    assert "cannot write" in one_line_error(done) and "nothing was changed" in done.stderr
    assert snapshot(run_folder) == before  # the same set, no parts folder, no temp file
    assert sorted(p.name for p in run_folder.iterdir()) == sorted(before)
    # into a folder of its own: nothing at all
    other = tmp_path / "other"
    done = run_cli(
        "export", str(run_folder / "example.json"), "--export", "parts", "-o", str(other),
        preexec_fn=_file_size_limit(limit),
    )  # fmt: skip
    assert "example.parts/part_0.ply" in one_line_error(done)
    assert not other.exists() or list(other.rglob("*")) == []
    # the same export without the limit works, and joins the set
    assert run_cli("export", str(run_folder / "example.json"), "--export", "parts").returncode == 0
    assert check_output_set(run_folder, "example.json") == []
    assert (run_folder / "example.parts").is_dir()


def test_batch_exports_every_mesh(tmp_path: Path) -> None:
    inputs = tmp_path / "in"
    inputs.mkdir()
    (inputs / "a.ply").write_bytes(SMALL_MESH.export(file_type="ply"))
    out = tmp_path / "out"
    argv = ["batch", str(inputs), "-o", str(out), "--jobs", "1", "-q"]
    assert main([*argv, "--export", "glb,parts", "--parts-format", "obj"]) == 0
    assert check_output_set(out, "a.json") == []
    names = {entry["name"] for entry in read_manifest(out / "a.json")["files"]}
    assert "a.glb" in names and "a.parts/part_0.obj" in names
    report = json.loads((out / "a.json").read_text())
    assert report["export"]["parts"]["format"] == "obj"
    # the same batch with other exports is another config: the mesh runs again, without them
    assert main(argv) == 0
    assert not (out / "a.glb").exists() and not (out / "a.parts").exists()
    assert check_output_set(out, "a.json") == []
