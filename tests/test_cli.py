"""The command line: outputs, exit codes, one-line errors, nothing half-written."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

from meshseg.api import EXAMPLE_MESH
from meshseg.cli import main
from meshseg.evaluation.metrics import score_many
from meshseg.io.meshes import load_mesh
from meshseg.io.segfile import read_seg, write_seg

from shapes import limbs_off_file

FAST = ["--set", "simplify.target_faces=1500"]


@pytest.fixture(scope="module")
def mesh_file(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("mesh")
    path, truth = limbs_off_file(folder, 4, 2500)
    write_seg(folder / "truth.seg", truth)
    return path


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_segment_writes_seg_ply_json(capsys, mesh_file: Path, tmp_path: Path) -> None:
    code, _, err = run(capsys, "segment", str(mesh_file), "-o", str(tmp_path), *FAST)
    assert code == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["limbs.json", "limbs.ply", "limbs.seg"]
    labels = read_seg(tmp_path / "limbs.seg")
    mesh = trimesh.load(mesh_file, process=False)
    assert labels.shape == (len(mesh.faces),)
    colored = trimesh.load(tmp_path / "limbs.ply", process=False)
    assert len(colored.faces) == len(mesh.faces)
    colors = colored.visual.face_colors[:, :3]
    assert len({tuple(c) for c in colors}) == labels.max() + 1
    report = json.loads((tmp_path / "limbs.json").read_text())
    assert report["seed"] == 0 and report["k"] == labels.max() + 1
    assert report["versions"]["numpy"] == np.__version__
    assert {s["stage"] for s in report["stages"]} >= {"simplify", "distance", "kmeans", "project"}
    assert report["config"]["stages"][0]["simplify"]["target_faces"] == 1500
    assert "[1/8] simplify" in err and "faces" in err and " s\n" in err


def test_segment_k_and_render(capsys, mesh_file: Path, tmp_path: Path) -> None:
    code, _, _ = run(
        capsys,
        "segment",
        str(mesh_file),
        "-o",
        str(tmp_path),
        "--k",
        "3",
        "--render",
        "-q",
        *FAST,
    )
    assert code == 0
    assert read_seg(tmp_path / "limbs.seg").max() == 2
    from PIL import Image

    image = np.asarray(Image.open(tmp_path / "limbs.png"))
    assert image.ndim == 3 and (image < 250).any()


def test_example_mesh_segments(capsys, tmp_path: Path) -> None:
    code, _, _ = run(capsys, "segment", "--example", "-o", str(tmp_path), "-q")
    assert code == 0
    report = json.loads((tmp_path / "example.json").read_text())
    # the shipped example is a body with four limbs, each pinched at a joint: 9 parts
    # (the README's picture), each of them a real part and not a speck
    assert report["k"] == 9
    labels = read_seg(tmp_path / "example.seg")
    mesh = load_mesh(EXAMPLE_MESH)
    shares = np.bincount(labels, mesh.area_faces) / mesh.area
    assert shares.min() > 0.03 and shares.max() > 0.2


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["segment", "missing.off"], "meshseg: error: mesh file 'missing.off' not found\n"),
        (["segment"], "meshseg: error: give a MESH file to segment, or --example"),
        (["segment", "--example", "-c", "nonsense"], "nonsense: no such config file"),
        (["segment", "--example", "--set", "embed.k=0"], "stages[3].k: must be an int"),
        (["validate", "nonsense.yaml"], "nonsense.yaml: no such config file"),
    ],
)
def test_user_errors_exit_2_with_a_message(capsys, argv, message) -> None:
    code, _, err = run(capsys, *argv)
    assert code == 2
    assert message in err
    assert "Traceback" not in err


def test_failed_run_leaves_no_file_behind(capsys, mesh_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "limbs.seg").write_text("old\n")
    argv = ["segment", str(mesh_file), "-o", str(out), "--set", "simplify.target_faces=5000"]
    code, _, err = run(capsys, *argv, "--set", "distance.max_faces=100")
    assert code == 2
    assert "above max_faces=100" in err
    assert sorted(p.name for p in out.iterdir()) == ["limbs.seg"]
    assert (out / "limbs.seg").read_text() == "old\n"


def test_bad_mesh_file_is_named(capsys, tmp_path: Path) -> None:
    bad = tmp_path / "broken.off"
    bad.write_text("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n")
    code, _, err = run(capsys, "segment", str(bad), "-o", str(tmp_path))
    assert code == 2
    assert str(bad) in err
    assert list(tmp_path.glob("broken.*")) == [bad]


def test_validate_and_stages(capsys) -> None:
    code, out, _ = run(capsys, "validate", "default")
    assert code == 0 and "ok" in out and "simplify -> distance" in out
    code, out, _ = run(capsys, "stages")
    assert code == 0
    for name in ("simplify", "distance", "affinity", "embed", "seed", "kmeans", "project"):
        assert f"{name}  [meshseg]" in out
    assert "delta = 0.03" in out


def test_eval_json_matches_the_metrics(capsys, mesh_file: Path, tmp_path: Path) -> None:
    run(capsys, "segment", str(mesh_file), "-o", str(tmp_path), "-q", *FAST)
    truth = mesh_file.parent / "truth.seg"
    code, out, _ = run(
        capsys,
        "eval",
        str(tmp_path / "limbs.seg"),
        str(truth),
        str(truth),
        "--mesh",
        str(mesh_file),
        "--json",
    )
    assert code == 0
    scores = json.loads(out)
    assert set(scores) == {"RI", "HD", "Rm", "Rf", "GCE", "LCE", "CD"}
    mesh = trimesh.load(mesh_file, process=False)
    expected = score_many(mesh, read_seg(tmp_path / "limbs.seg"), [read_seg(truth)] * 2)
    assert scores["RI"] == pytest.approx(expected["RI"])
    assert scores["RI"] < 0.05
    code, _, err = run(capsys, "eval", str(truth), str(truth), "--mesh", str(tmp_path / "x.off"))
    assert code == 2 and "not found" in err


def test_render_command(capsys, mesh_file: Path, tmp_path: Path) -> None:
    png = tmp_path / "pic.png"
    truth = mesh_file.parent / "truth.seg"
    code, _, _ = run(capsys, "render", str(mesh_file), str(truth), "-o", str(png), "--view", "iso")
    assert code == 0
    from PIL import Image

    image = np.asarray(Image.open(png).convert("RGB")).astype(int)
    height, width, _ = image.shape
    assert width == height  # one view
    drawn = (image < 250).any(axis=2)
    assert 0.05 < drawn.mean() < 0.95  # the mesh fills the view, with a margin
    # each of the three true parts shows in its own color: the drawn pixels' dominant
    # channels fall into at least three groups
    dominant = np.argmax(image[drawn], axis=1) * 3 + np.argmin(image[drawn], axis=1)
    counts = np.bincount(dominant, minlength=9)
    assert (counts > 0.02 * drawn.sum()).sum() >= 3


def test_outputs_get_normal_permissions(capsys, tmp_path: Path) -> None:
    import os

    mesh, _ = limbs_off_file(tmp_path, 4, 1500)  # the files' modes are the point, not the mesh
    out = tmp_path / "out"
    mask = os.umask(0o022)
    try:
        assert main(["segment", str(mesh), "-o", str(out), "-q"]) == 0
    finally:
        os.umask(mask)
    written = {path.name for path in out.iterdir()}
    assert {"limbs.json", "limbs.ply", "limbs.seg"} <= written, written
    for path in out.iterdir():
        assert path.stat().st_mode & 0o777 == 0o644, path.name
    assert not list(out.glob(".*.tmp"))


def test_an_output_folder_under_a_file_stops_before_any_work(capsys, tmp_path: Path) -> None:
    notes = tmp_path / "notes.txt"
    notes.write_text("keep me")
    code, _, err = run(capsys, "segment", "--example", "-o", str(notes / "out"))
    assert code == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    assert f"has a file in its path: {notes}" in err and "give a folder with -o" in err
    assert "segments in" not in err  # it stopped before segmenting
    assert notes.read_text() == "keep me"


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs /proc (Linux)")
def test_an_output_folder_that_takes_no_files_is_refused_up_front(capsys) -> None:
    # /proc takes no new files, not even from root
    code, _, err = run(capsys, "segment", "--example", "-o", "/proc/meshseg-out")
    assert code == 2 and "Traceback" not in err
    assert "does not take new files" in err and "give a writable folder with -o" in err


def test_a_config_that_is_not_utf8_gets_one_line(capsys, tmp_path: Path) -> None:
    config = tmp_path / "latin1.yaml"
    config.write_bytes("seed: 0\n# r\xe9glages\nstages: [distance]\n".encode("latin-1"))
    code, _, err = run(capsys, "validate", str(config))
    assert code == 2 and "Traceback" not in err
    assert f"{config}:2:" in err and "not UTF-8 text (byte 0xe9)" in err
    # a UTF-8 byte order mark is fine
    bom = tmp_path / "bom.yaml"
    bom.write_bytes(b"\xef\xbb\xbfseed: 0\nstages: [distance, affinity, embed, seed, kmeans]\n")
    code, _, err = run(capsys, "validate", str(bom))
    assert code == 0, err
