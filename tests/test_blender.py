"""The Blender add-on (meshseg.blender): its zip, its worker, and the add-on in Blender itself.

The Blender tests run in Blender's own Python module (``bpy``, the ``blender``
extra), in a process of their own (tests/blender_driver.py): the add-on's zip
is installed and enabled as an extension, the operator runs from a script on
meshes imported with Blender's importers, and what it made is compared with
``meshseg segment`` on the same files. They skip when bpy is missing, unless
``MESHSEG_REQUIRE_BLENDER=1`` (which ``.ci/run`` sets), and then fail; they are
marked slow (one Blender process for all, about 20 s), so a local run skips them
unless asked (``MESHSEG_SLOW=1``), as CI asks. The
module has no event loop: the modal run (progress in the status bar, Esc) is
driven by events the driver makes, calling the operator's own invoke and
modal methods, and its engine, :class:`meshseg.blender.job.Job`, is tested
here directly too (progress, stopping, the outcome).
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

import meshseg
from meshseg.blender import build, job, nesting
from meshseg.cli import main as meshseg_main
from meshseg.io.meshes import load_mesh
from meshseg.io.segfile import read_seg
from meshseg.mesh.polygons import FILE_FACES_KEY

from shapes import body_with_limbs

ROOT = Path(__file__).resolve().parent.parent
DRIVER = Path(__file__).resolve().parent / "blender_driver.py"
EXAMPLE = ROOT / "meshseg" / "data" / "example.ply"


def run_cli(*args: str) -> None:
    assert meshseg_main(["segment", "-q", *args]) == 0


# -- the zip ------------------------------------------------------------------------------


def test_addon_zip_holds_the_extension(tmp_path: Path, capsys) -> None:
    out = tmp_path / "new" / "meshseg_blender.zip"
    assert meshseg_main(["blender-addon", "-o", str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    assert sorted(p.name for p in out.parent.iterdir()) == ["meshseg_blender.zip"]  # no temp
    with zipfile.ZipFile(out) as archive:
        names = archive.namelist()
        manifest = archive.read("blender_manifest.toml").decode()
        init = archive.read("__init__.py").decode()
    assert "build.py" not in names and all("/" not in n for n in names)  # top level, no builder
    assert {"__init__.py", "ops.py", "job.py", "worker.py", "scene.py"} <= set(names)
    import meshseg

    assert build.manifest_version(manifest) == meshseg.__version__
    assert 'id = "meshseg"' in manifest and 'blender_version_min = "4.2.0"' in manifest
    assert "def register" in init and "def unregister" in init
    assert out.read_bytes() == build.addon_zip()  # the same files make the same zip


def test_addon_zip_to_an_unwritable_place_is_one_line(tmp_path: Path, capsys) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert meshseg_main(["blender-addon", "-o", str(blocker / "a.zip")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("meshseg: error: ") and err.count("\n") == 1


# -- the mesh as the worker gets it --------------------------------------------------------


def test_ply_of_polygons_reads_as_the_same_file_faces(tmp_path: Path) -> None:
    vertices = np.array(
        [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0], [2, 1, 0], [3, 0.5, 0]], float
    )
    polygons = [[0, 1, 2, 3], [1, 4, 5, 2], [4, 6, 5], [0, 3, 2]]
    sizes = np.array([len(p) for p in polygons])
    corners = np.concatenate(polygons)
    (tmp_path / "m.ply").write_bytes(job.ply_bytes(vertices, corners, sizes))
    off = ["OFF", f"{len(vertices)} {len(polygons)} 0"]
    off += [" ".join(map(str, v)) for v in vertices]
    off += [" ".join(map(str, [len(p), *p])) for p in polygons]
    (tmp_path / "m.off").write_text("\n".join(off) + "\n")
    ply, reference = load_mesh(tmp_path / "m.ply"), load_mesh(tmp_path / "m.off")
    assert np.array_equal(ply.faces, reference.faces)
    assert np.array_equal(ply.vertices, reference.vertices)
    assert np.array_equal(ply.metadata[FILE_FACES_KEY], [0, 0, 1, 1, 2, 3])
    assert np.array_equal(ply.metadata[FILE_FACES_KEY], reference.metadata[FILE_FACES_KEY])


# -- the tree as nested collections ---------------------------------------------------------


def test_part_tree_nests_the_levels_and_skips_chains() -> None:
    # level 1: {0,1,2} {3} {4,5}; level 2: 0 | 1,2 | 3 | 4 | 5; leaves: 0 1 2 3 4 5
    leaves = np.array([0, 1, 2, 3, 4, 5, 5, 0])
    level1 = np.array([0, 0, 0, 1, 2, 2, 2, 0])
    level2 = np.array([0, 1, 1, 2, 3, 4, 4, 0])
    root = nesting.part_tree(leaves, np.stack([level1, level2, leaves]))
    assert root.leaves == [3]
    assert [(n.level, n.label) for n in root.nodes] == [(1, 0), (1, 2)]
    first, last = root.nodes
    assert first.leaves == [0] and [(n.level, n.label, n.leaves) for n in first.nodes] == [
        (2, 1, [1, 2])
    ]
    assert last.leaves == [4, 5] and last.nodes == []
    assert root.all_leaves() == [0, 1, 2, 3, 4, 5]
    flat = nesting.part_tree(leaves, np.zeros((0, len(leaves))))
    assert flat.leaves == [0, 1, 2, 3, 4, 5] and flat.nodes == []


# -- the worker process (the modal run's engine) --------------------------------------------


def _limbs(tmp_path: Path) -> tuple[Path, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    mesh, _ = body_with_limbs(4, 2000)
    arrays = (
        np.asarray(mesh.vertices, np.float32),
        np.asarray(mesh.faces).ravel(),
        np.full(len(mesh.faces), 3),
    )
    path = tmp_path / "limbs.ply"
    path.write_bytes(job.ply_bytes(*arrays))
    return path, arrays


def test_job_reports_progress_and_gives_the_command_lines_labels(tmp_path: Path) -> None:
    path, arrays = _limbs(tmp_path)
    run = job.Job(*arrays, config="default")
    seen: list[job.Progress] = []
    outcome = run.wait(on_progress=seen.append)
    assert not run.folder.exists()  # the temporary files are gone
    assert seen and seen[-1].done == seen[-1].total > 0 and seen[-1].fraction() == 1
    fractions = [p.fraction() for p in seen]
    assert fractions == sorted(fractions) and fractions[0] < 0.5
    texts = [p.text() for p in seen]
    assert "stage 1/" in texts[0] and "(simplify)" in texts[0] and "Esc to stop" in texts[0]
    assert any("stages 2-6/8 (distance..kmeans)" in t for t in texts)  # per-component stages
    run_cli(str(path), "-o", str(tmp_path / "cli"))
    expected = read_seg(tmp_path / "cli" / "limbs.seg")
    assert np.array_equal(outcome.labels, expected)
    assert outcome.levels.shape == (0, len(expected))
    from meshseg.render import segment_colors

    assert np.array_equal(outcome.colors, segment_colors(np.arange(int(expected.max()) + 1)))
    assert outcome.report["k"] == int(expected.max()) + 1


def test_job_stops_at_once_and_leaves_nothing(tmp_path: Path) -> None:
    _, arrays = _limbs(tmp_path)
    run = job.Job(*arrays, config="default")
    deadline = time.monotonic() + 60
    while run.progress.total == 0 and time.monotonic() < deadline:
        assert not run.poll()  # never blocks, and the run has not ended yet
        time.sleep(0.01)
    assert run.progress.total > 0  # the first stage has started
    start = time.monotonic()
    run.cancel()
    assert time.monotonic() - start < 5
    assert run.process.poll() is not None and not run.folder.exists()


def test_job_errors_are_one_line(tmp_path: Path) -> None:
    _, arrays = _limbs(tmp_path)
    with pytest.raises(job.JobError) as bad:
        job.Job(*arrays, config="nonesuch").wait()
    message = str(bad.value)
    assert "\n" not in message and "Traceback" not in message
    assert "nonesuch" in message and "hierarchical" in message  # names the shipped configs
    with pytest.raises(job.JobError, match=r"does not exist; fix the path in Preferences"):
        job.Job(*arrays, config="default", python=str(tmp_path / "no-python"))
    assert job.find_meshseg().startswith("meshseg ") and "hierarchical" in job.list_configs()


def test_a_python_without_meshseg_is_one_line(tmp_path: Path) -> None:
    """The add-on's Python preference naming a Python without meshseg (the venv's base), alone
    and with a site-packages folder that has it."""
    base = Path(sys.base_prefix) / "bin" / "python3"
    probe = subprocess.run(
        [str(base), "-c", "import meshseg"], capture_output=True, cwd=tmp_path, check=False
    )
    if not base.is_file() or probe.returncode == 0:
        pytest.skip(f"no Python without meshseg at {base}")
    path, arrays = _limbs(tmp_path)
    with pytest.raises(job.JobError) as missing:
        job.Job(*arrays, config="default", python=str(base)).wait()
    message = str(missing.value)
    assert "cannot import meshseg" in message and "preferences" in message and "\n" not in message
    assert job.find_meshseg(str(base)).startswith("meshseg: ")
    # the same Python with this environment's site-packages as the add-on's preference: its
    # .pth files count (meshseg is an editable install here), and it runs meshseg
    import site

    packages = site.getsitepackages()[0]
    assert job.find_meshseg(str(base), packages).startswith("meshseg ")
    outcome = job.Job(*arrays, config="default", python=str(base), site_packages=packages).wait()
    # the job's labels are the command line's (test_job_reports_progress_...), and so the API's
    assert np.array_equal(outcome.labels, meshseg.segment(path, "default").labels)


def test_a_blender_without_its_python_says_to_set_one(monkeypatch) -> None:
    """A Blender linked to a Python it cannot name (sys.executable is Blender itself)."""
    monkeypatch.setattr(job.sys, "executable", "/usr/bin/blender")
    with pytest.raises(job.JobError, match=r"Python interpreter was not found .*Preferences"):
        job.python_command("")
    assert job.python_command(__file__) == [__file__]  # a preference is taken as it is


# -- in Blender -----------------------------------------------------------------------------


def _blender_missing() -> str | None:
    if importlib.util.find_spec("bpy") is None:
        return "bpy (Blender as a Python module) is not installed: pip install -e '.[blender]'"
    return None


def _require_blender() -> None:
    why = _blender_missing()
    if why is not None:
        if os.environ.get("MESHSEG_REQUIRE_BLENDER") == "1":
            pytest.fail(f"MESHSEG_REQUIRE_BLENDER=1 but {why}")
        pytest.skip(why)


def test_blenders_own_validator_accepts_the_zip(tmp_path: Path) -> None:
    """``blender --command extension validate``, run from the bpy package's copy of it."""
    _require_blender()
    spec = importlib.util.find_spec("bpy")
    found = sorted(Path(spec.origin).parent.glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
    assert found, "bpy has no extension validator (bl_pkg/cli/blender_ext.py)"
    out = build.write_addon_zip(tmp_path / "meshseg_blender.zip")
    done = subprocess.run(
        [sys.executable, str(found[-1]), "validate", str(out)], capture_output=True, text=True
    )
    assert done.returncode == 0 and "Success" in done.stdout, done.stdout + done.stderr


@pytest.fixture(scope="module")
def blender(tmp_path_factory) -> dict:
    """Every case below run in one Blender process, with the command line's outputs beside."""
    _require_blender()
    root = tmp_path_factory.mktemp("blender")
    zip_path = root / "meshseg_blender.zip"
    assert meshseg_main(["blender-addon", "-o", str(zip_path)]) == 0
    # the hierarchy on the cow when the shared data is there (its tree has three levels),
    # else on the shipped example (one level); both sides read one float32 PLY
    data = os.environ.get("MESHSEG_DATA")
    cow = Path(data) / "meshes" / "cow.obj" if data else None
    tree_mesh = EXAMPLE
    if cow is not None and cow.is_file():
        mesh = load_mesh(cow)
        tree_mesh = root / "cow.ply"
        tree_mesh.write_bytes(
            job.ply_bytes(mesh.vertices, mesh.faces.ravel(), np.full(len(mesh.faces), 3))
        )
    config_file = root / "mine.yaml"
    config_file.write_text((ROOT / "configs" / "default.yaml").read_text())
    # the hierarchical config with one run at the top: on the cow its tree is three levels deep
    # (a level-2 part splits again), which the ensemble's kept run does not give
    tree_config = root / "tree.yaml"
    tree_config.write_text(
        (ROOT / "configs" / "hierarchical.yaml").read_text().replace("\nensemble:", "\n# ensemble:")
    )
    transform = {"location": [1.0, -2.0, 0.5], "rotation_degrees": [0, 30, 90], "scale": [2, 2, 2]}
    cases = {
        "default": {"mesh": str(EXAMPLE), "props": {}, "undo": True},
        "separate": {
            "mesh": str(EXAMPLE),
            "transform": transform,
            "decorate": True,
            "props": {"separate": True, "explode": 0.5},
        },
        "weights": {"mesh": str(EXAMPLE), "weights": True, "props": {"separate": True}},
        "again": {
            "mesh": str(EXAMPLE),
            "props": {"separate": True},
            "again": {"separate": True, "explode": 1.0},
        },
        "fixed_k": {
            "mesh": str(EXAMPLE),
            "props": {"config": str(config_file), "k": 4, "separate": True},
        },
        "quads": {
            "mesh": str(EXAMPLE),
            "quads": True,
            "export_ply": str(root / "quads.ply"),
            "props": {},
        },
        "hierarchical": {
            "mesh": str(tree_mesh),
            "props": {"config": str(tree_config), "separate": True},
        },
        "modal": {"mesh": str(EXAMPLE), "modal": True, "props": {"separate": True}},
        "modal_escape": {"mesh": str(EXAMPLE), "modal": True, "escape_after": 2, "props": {}},
        "modal_changed": {"mesh": str(EXAMPLE), "modal": True, "move_vertex": True, "props": {}},
        "not_mesh": {"mesh": str(EXAMPLE), "active": "camera", "props": {}},
        "bad_config": {"mesh": str(EXAMPLE), "props": {"config": "nonesuch"}},
        "no_python": {
            "mesh": str(EXAMPLE),
            "prefs_python": str(root / "no-python"),
            "props": {"k": 3},
        },
    }
    # the command line's outputs, and its GLBs for Blender's glTF importer
    run_cli("--example", "-o", str(root / "cli"), "--export", "glb")
    run_cli("--example", "-o", str(root / "cli_k4"), "--k", "4")
    run_cli(str(tree_mesh), "-c", str(tree_config), "-o", str(root / "cli_tree"), "--export", "glb")
    cases["glb"] = {"gltf": str(root / "cli" / "example.glb")}
    cases["glb_tree"] = {"gltf": str(root / "cli_tree" / f"{tree_mesh.stem}.glb")}
    plan = root / "plan.json"
    plan.write_text(json.dumps({"zip": str(zip_path), "cases": cases}))
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(root / "blender-user"))
    start = time.perf_counter()
    done = subprocess.run(
        [sys.executable, str(DRIVER), str(plan)],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
        cwd=root,
    )
    lines = [line for line in done.stdout.splitlines() if line.startswith("RESULT ")]
    assert done.returncode == 0 and lines, done.stdout[-3000:] + done.stderr[-3000:]
    out = json.loads(lines[-1].removeprefix("RESULT "))
    for name, case in out.items():
        assert "driver_error" not in case, f"{name}: {case.get('driver_error')}"
    # the quads' command-line run needs the file Blender wrote
    run_cli(str(root / "quads.ply"), "-o", str(root / "cli_quads"))
    out["_root"] = str(root)
    out["_tree_mesh"] = str(tree_mesh)
    out["_seconds"] = time.perf_counter() - start
    return out


def _seg(blender: dict, folder: str, stem: str = "example", suffix: str = ".seg") -> np.ndarray:
    return read_seg(Path(blender["_root"]) / folder / f"{stem}{suffix}")


@pytest.mark.slow
def test_addon_installs_and_enables_as_an_extension(blender: dict) -> None:
    install = blender["install"]
    assert install["returned"] == ["FINISHED"] and install["enabled"] and install["operator"]
    assert install["menu"]  # Object > Segment Mesh (meshseg)
    assert set(install["bl_options"]) >= {"REGISTER", "UNDO"}
    # the preferences' Check meshseg: finds this meshseg; a wrong Python is one line
    assert install["check"] == ["FINISHED"]
    message = install["check_error"].strip()
    assert "'/nonexistent/python' does not exist" in message and "\n" not in message


@pytest.mark.slow
def test_attribute_equals_the_command_lines_labels(blender: dict) -> None:
    run = blender["default"]
    expected = _seg(blender, "cli")
    assert run["returned"] == ["FINISHED"]
    assert run["faces"] == len(expected) and run["attributes"] == ["meshseg_part"]
    assert np.array_equal(run["labels"], expected)
    assert run["objects"] == {} and not run["source_hidden"]  # nothing separated


@pytest.mark.slow
def test_one_material_per_part_in_meshsegs_palette(blender: dict) -> None:
    from meshseg.render import segment_colors

    run = blender["default"]
    k = int(max(run["labels"])) + 1
    assert [m["name"] for m in run["materials"]] == [f"example.part {j}" for j in range(k)]
    assert [m["part"] for m in run["materials"]] == list(range(k))
    assert run["material_index"] == run["labels"]
    srgb = segment_colors(np.arange(k)) / 255.0
    linear = np.where(srgb <= 0.04045, srgb / 12.92, ((srgb + 0.055) / 1.055) ** 2.4)
    colors = np.array([m["color"] for m in run["materials"]])
    assert np.allclose(colors[:, :3], linear, atol=1e-6) and np.all(colors[:, 3] == 1)


@pytest.mark.slow
def test_polygons_are_the_file_faces(blender: dict) -> None:
    """Quads: one label per polygon, as meshseg segment gives on the file Blender wrote."""
    run = blender["quads"]
    assert 4 in run["polygon_sizes"] and run["faces"] < 5842
    expected = _seg(blender, "cli_quads", "quads")
    assert len(expected) == run["faces"]
    assert np.array_equal(run["labels"], expected)


@pytest.mark.slow
def test_separated_parts_and_the_exploded_view(blender: dict) -> None:
    run = blender["separate"]
    expected = _seg(blender, "cli")
    counts = np.bincount(expected)
    assert np.array_equal(run["labels"], expected) and run["source_hidden"]
    parts = run["objects"]
    assert sorted(parts) == sorted(f"example.part {j}" for j in range(len(counts)))
    source = np.array(run["source_matrix"])
    center = np.array(run["source_center"])
    for j, count in enumerate(counts):
        part = parts[f"example.part {j}"]
        assert part["faces"] == count and part["parts"] == [j]
        assert part["materials"] == [f"example.part {j}"]
        assert part["collections"] == ["example parts"]
        moved = np.array(part["matrix"])
        offset = source[:3, :3] @ ((np.array(part["center"]) - center) * 0.5)
        assert np.allclose(moved[:3, :3], source[:3, :3], atol=1e-6)
        assert np.allclose(moved[:3, 3], source[:3, 3] + offset, atol=1e-5)
    # the scale (2) and the rotation are the object's: an off-center part moved in world space
    far = max(parts.values(), key=lambda p: np.linalg.norm(np.array(p["center"]) - center))
    distance = np.linalg.norm(np.array(far["matrix"])[:3, 3] - source[:3, 3])
    assert math.isclose(
        distance, 2 * 0.5 * np.linalg.norm(np.array(far["center"]) - center), rel_tol=1e-5
    )
    assert run["collections"]["example parts"]["parents"] == ["Scene Collection"]  # the source's


@pytest.mark.slow
def test_parts_carry_the_meshs_data(blender: dict) -> None:
    """UV map, a point color, sharp edges and a face attribute, on each part's own faces."""
    carried = blender["separate"]["carried"]
    assert carried["tag"] and carried["uv"] and carried["col"]  # in the faces' order
    assert carried["sharp"] and carried["sharp_edges"] > 0
    assert carried["uv_active"] == "UVMap"


@pytest.mark.slow
def test_shape_keys_and_weights_are_kept(blender: dict) -> None:
    """A mesh with shape keys and vertex group weights is cut by Blender's own separation."""
    run = blender["weights"]
    counts = np.bincount(_seg(blender, "cli"))
    assert np.array_equal(run["labels"], _seg(blender, "cli"))
    assert sorted(run["weights"]) == sorted(f"example.part {j}" for j in range(len(counts)))
    for j, count in enumerate(counts):
        part = run["objects"][f"example.part {j}"]
        assert part["faces"] == count and part["parts"] == [j]
        assert part["materials"] == [f"example.part {j}"]
        assert run["weights"][f"example.part {j}"] == {"shape_keys": 2, "weighted": True}


@pytest.mark.slow
def test_running_again_replaces_the_parts(blender: dict) -> None:
    run = blender["again"]
    k = int(max(run["labels"])) + 1
    assert len(run["objects"]) == k  # not 2 k: the first run's parts were replaced
    assert list(run["collections"]) == ["example parts"]
    source = np.array(run["source_matrix"])
    center = np.array(run["source_center"])
    for part in run["objects"].values():  # the second run's factor, 1.0
        offset = np.array(part["center"]) - center
        assert np.allclose(np.array(part["matrix"])[:3, 3], source[:3, 3] + offset, atol=1e-5)


@pytest.mark.slow
def test_a_config_file_and_a_fixed_k(blender: dict) -> None:
    run = blender["fixed_k"]
    expected = _seg(blender, "cli_k4")
    assert int(expected.max()) + 1 == 4
    assert np.array_equal(run["labels"], expected)
    assert [o["faces"] for _, o in sorted(run["objects"].items())] == np.bincount(expected).tolist()


@pytest.mark.slow
def test_a_hierarchical_run_as_nested_collections(blender: dict) -> None:
    run = blender["hierarchical"]
    stem = Path(blender["_tree_mesh"]).stem
    leaves = _seg(blender, "cli_tree", stem)
    assert np.array_equal(run["labels"], leaves)
    depth = len(run["levels"])
    assert depth >= 1
    cli_levels = [_seg(blender, "cli_tree", stem, f".level{d}.seg") for d in range(1, depth + 1)]
    for d, level in enumerate(cli_levels, start=1):
        assert np.array_equal(run["levels"][f"meshseg_level{d}"], level)
    # the collections are the tree of the command line's levels
    tree = nesting.part_tree(leaves, np.stack(cli_levels))
    collections = run["collections"]

    def check(name: str, node: nesting.Node) -> None:
        entry = collections[name]
        assert entry["objects"] == sorted(f"{stem}.part {j}" for j in node.leaves)
        names = [f"{stem}.level{n.level} part {n.label}" for n in node.nodes]
        assert entry["children"] == sorted(names)
        for child, child_name in zip(node.nodes, names, strict=True):
            check(child_name, child)

    check(f"{stem} parts", tree)
    assert len(collections) == 1 + _count_nodes(tree)
    for j, count in enumerate(np.bincount(leaves)):
        assert run["objects"][f"{stem}.part {j}"]["faces"] == count
    if stem == "cow":  # the shared data's cow: a tree three levels deep
        assert depth == 3 and any(node.nodes for node in tree.nodes)


def _count_nodes(node: nesting.Node) -> int:
    return sum(1 + _count_nodes(child) for child in node.nodes)


def _one_line_error(run: dict) -> str:
    assert "returned" not in run, "the operator should have failed"
    message = run["error"].strip()
    assert "\n" not in message and "Traceback" not in message
    assert "labels" not in run and run["objects"] == {}  # and changed nothing
    return message


@pytest.mark.slow
def test_the_modal_run_shows_progress_and_finishes(blender: dict) -> None:
    """invoke and modal as Blender calls them from the menu (events made by the driver)."""
    run = blender["modal"]
    assert run["invoked"] == ["RUNNING_MODAL"] and run["returned"] == ["FINISHED"]
    assert run["events"] >= 3  # a mouse move (passed through), then timer events until the end
    calls = run["calls"]
    assert calls[:3] == ["timer_add", "progress_begin", "modal_handler_add"]
    assert calls[-2:] == ["timer_remove", "progress_end"]
    texts = [t for t in run["status"] if t]
    assert texts and all(t.startswith("meshseg: ") and "Esc to stop" in t for t in texts)
    assert any("stage" in t for t in texts) and run["status"][-1] is None  # cleared at the end
    assert run["progress"] == sorted(run["progress"]) and run["progress"][-1] == 100
    assert run["worker_ended"] and not run["temp_left"]
    expected = _seg(blender, "cli")
    assert np.array_equal(run["labels"], expected)
    assert len(run["objects"]) == int(expected.max()) + 1
    assert run["reports"][-1][0] == "INFO" and "parts" in run["reports"][-1][1]


@pytest.mark.slow
def test_esc_stops_the_run_and_leaves_the_mesh(blender: dict) -> None:
    run = blender["modal_escape"]
    assert run["returned"] == ["CANCELLED"]
    assert run["reports"] == [["WARNING", "meshseg: stopped; the mesh is unchanged"]]
    assert run["worker_ended"] and not run["temp_left"]
    assert run["attributes"] == [] and run["objects"] == {} and run["collections"] == {}
    assert run["calls"][-2:] == ["timer_remove", "progress_end"] and run["status"][-1] is None


@pytest.mark.slow
def test_a_mesh_changed_during_the_run_is_left_alone(blender: dict) -> None:
    run = blender["modal_changed"]
    assert run["returned"] == ["CANCELLED"]
    (kind, message), *_ = run["reports"]
    assert kind == "ERROR" and "changed while meshseg ran; nothing was changed" in message
    assert run["attributes"] == [] and run["objects"] == {}


@pytest.mark.slow
def test_errors_are_one_line_reports(blender: dict) -> None:
    assert "'Camera' is a camera, not a mesh; select a mesh object" in _one_line_error(
        blender["not_mesh"]
    )
    message = _one_line_error(blender["bad_config"])
    assert "nonesuch" in message and "shipped: default" in message
    assert "fix the path in Preferences" in _one_line_error(blender["no_python"])


@pytest.mark.slow
def test_undo_restores_the_mesh(blender: dict) -> None:
    after = blender["default"]["after_undo"]
    assert after["attributes"] == [] and "labels" not in after
    assert after["faces"] == len(_seg(blender, "cli"))


@pytest.mark.slow
def test_the_glb_in_blenders_gltf_importer(blender: dict) -> None:
    objects = blender["glb"]["objects"]
    counts = np.bincount(_seg(blender, "cli"))
    parts = {n: o for n, o in objects.items() if o["type"] == "MESH"}
    assert sorted(parts) == sorted(f"part {j}" for j in range(len(counts)))
    for j, count in enumerate(counts):
        assert parts[f"part {j}"]["faces"] == count and parts[f"part {j}"]["parent"] == "example"


@pytest.mark.slow
def test_the_hierarchical_glb_imports_as_the_tree(blender: dict) -> None:
    stem = Path(blender["_tree_mesh"]).stem
    leaves = _seg(blender, "cli_tree", stem)
    objects = blender["glb_tree"]["objects"]
    meshes = {n: o for n, o in objects.items() if o["type"] == "MESH"}
    assert sorted(meshes) == sorted(f"part {j}" for j in range(int(leaves.max()) + 1))
    for j, count in enumerate(np.bincount(leaves)):
        assert meshes[f"part {j}"]["faces"] == count

    def leaves_under(name: str) -> frozenset[int]:
        below = [n for n, o in objects.items() if o["parent"] == name]
        found = {int(name.removeprefix("part ")) for name in [name] if name in meshes}
        return frozenset(found.union(*(leaves_under(b) for b in below)))

    groups = {leaves_under(n) for n, o in objects.items() if o["type"] != "MESH"}
    depth = len(blender["hierarchical"]["levels"])
    levels = np.stack(
        [_seg(blender, "cli_tree", stem, f".level{d}.seg") for d in range(1, 1 + depth)]
    )

    def node_groups(node: nesting.Node) -> set[frozenset[int]]:
        found = {frozenset(node.all_leaves())}
        for child in node.nodes:
            found |= node_groups(child)
        return found

    assert groups == node_groups(nesting.part_tree(leaves, levels))
