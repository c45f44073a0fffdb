"""A set of outputs made from another input is not replaced silently.

``a.off`` and ``a.obj`` have one stem, so ``meshseg segment`` writes both into
``out/a.{seg,ply,json}``. The second run refuses in one line naming both
inputs, unless ``--replace`` is given; then it says whose outputs it
replaced. Running the same input again into its folder stays silent. The
commands run through ``main``, as ``meshseg segment`` runs them, in this process
(their exit code and everything they print on stderr are checked), and one case
has a second, real process race this one for the folder.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import trimesh

from meshseg.cli import main
from meshseg.io.atomic import check_output_set

from cli_helpers import run_main
from shapes import body_with_limbs

FAST = ["--set", "simplify.target_faces=800", "--k", "3"]
TIMEOUT = 120


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> dict[str, Path]:
    """The same body as ``a.off`` and as ``a.obj``, and a copy as ``other/a.off``."""
    folder = tmp_path_factory.mktemp("inputs")
    mesh, _ = body_with_limbs(4, 2000)
    paths = {"off": folder / "a.off", "obj": folder / "a.obj", "copy": folder / "other" / "a.off"}
    paths["copy"].parent.mkdir()
    paths["off"].write_text(trimesh.exchange.off.export_off(mesh))
    paths["obj"].write_text(trimesh.exchange.obj.export_obj(mesh))
    paths["copy"].write_bytes(paths["off"].read_bytes())
    return paths


def segment(*argv: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """``meshseg segment ARGV`` (fast settings) through ``main`` in this process."""
    return run_main(["segment", *argv, *FAST], cwd=cwd)


def made_from(out: Path) -> str:
    report = json.loads((out / "a.json").read_text())
    assert check_output_set(out, "a.json") == []
    return report["mesh_absolute"]


def refusal(old: Path, new: Path, out: Path) -> str:
    return (
        f"meshseg: error: {old} and {new} would write the same outputs ({out / 'a'}.seg, ...): "
        f"{out} holds those of {old}; give --replace to replace them, or another folder with -o\n"
    )


def test_a_set_of_another_input_is_refused_before_any_work(inputs, tmp_path: Path) -> None:
    out = tmp_path / "out"
    first = segment(str(inputs["off"]), "-o", str(out), "-q")
    assert first.returncode == 0, first.stderr
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    second = segment(str(inputs["obj"]), "-o", str(out))
    assert second.returncode == 2
    assert second.stderr == refusal(inputs["off"], inputs["obj"], out)  # no progress: no work
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert made_from(out) == str(inputs["off"])


def test_same_name_in_another_folder_is_another_input(inputs, tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert segment(str(inputs["off"]), "-o", str(out), "-q").returncode == 0
    second = segment(str(inputs["copy"]), "-o", str(out), "-q")
    assert second.returncode == 2
    assert second.stderr == refusal(inputs["off"], inputs["copy"], out)


def test_replace_replaces_and_says_whose_outputs(inputs, tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert segment(str(inputs["off"]), "-o", str(out), "-q").returncode == 0
    second = segment(str(inputs["obj"]), "-o", str(out), "--replace")
    assert second.returncode == 0, second.stderr
    lines = second.stderr.splitlines()
    assert lines[-2] == f"meshseg: replaced the outputs of {inputs['off']} in {out}"
    assert lines[-1].endswith(f"; wrote a.seg, a.ply, a.json to {out}")
    assert made_from(out) == str(inputs["obj"])
    # and the other way round, quietly: -q prints nothing
    third = segment(str(inputs["off"]), "-o", str(out), "--replace", "-q")
    assert (third.returncode, third.stderr) == (0, "")
    assert made_from(out) == str(inputs["off"])


def test_the_same_input_again_is_silent_however_it_is_named(inputs, tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert segment(str(inputs["off"]), "-o", str(out), "-q").returncode == 0
    link = tmp_path / "link.off"
    os.symlink(inputs["off"], link)
    again = [
        segment("a.off", "-o", str(out), "-q", cwd=inputs["off"].parent),  # relative
        segment(str(inputs["off"].parent / "other" / ".." / "a.off"), "-o", str(out), "-q"),
    ]
    for done in again:
        assert (done.returncode, done.stderr) == (0, ""), done.stderr
        assert made_from(out) == str(inputs["off"])
    # a symlink of another name has another stem: a set of its own, beside
    assert segment(str(link), "-o", str(out), "-q").returncode == 0
    assert (out / "link.json").exists() and made_from(out) == str(inputs["off"])


def test_without_o_the_two_inputs_share_their_folder(inputs, tmp_path: Path) -> None:
    folder = tmp_path / "meshes"
    folder.mkdir()
    for kind in ("off", "obj"):
        (folder / f"a.{kind}").write_bytes(inputs[kind].read_bytes())
    assert segment(str(folder / "a.off"), "-q").returncode == 0
    second = segment(str(folder / "a.obj"), "-q")
    assert second.returncode == 2
    assert second.stderr == refusal(folder / "a.off", folder / "a.obj", folder)


def test_a_set_from_before_the_absolute_path_was_recorded(inputs, tmp_path: Path, capsys) -> None:
    """Older reports name the input only as given (``mesh``): its file name decides."""
    out = tmp_path / "out"
    assert main(["segment", str(inputs["off"]), "-o", str(out), "-q", *FAST]) == 0
    report = json.loads((out / "a.json").read_text())
    del report["mesh_absolute"]
    report["mesh"] = "a.off"
    (out / "a.json").write_text(json.dumps(report))
    capsys.readouterr()
    assert main(["segment", str(inputs["obj"]), "-o", str(out), "-q", *FAST]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"meshseg: error: a.off and {inputs['obj']} would write the same")
    # another a.off (the folder it was run from is not known): taken for the same
    assert main(["segment", str(inputs["copy"]), "-o", str(out), "-q", *FAST]) == 0
    assert made_from(out) == str(inputs["copy"])


def test_a_run_whose_folder_changed_during_its_work_is_refused_at_the_commit(
    inputs, tmp_path: Path
) -> None:
    """Both runs pass the check before their work; the later commit sees the other's set."""
    out = tmp_path / "out"
    marker = tmp_path / "committed"
    # the .obj run passes its first check (no set yet), then waits before its commit
    # until the .off run has committed
    driver = r"""
import os, sys, time
import meshseg.cli as cli
import meshseg.outputs
real_check, real_write = cli.check_set_input, meshseg.outputs.write_output_set
def check_set_input(*args, **kwargs):
    result = real_check(*args, **kwargs)
    open(sys.argv[1] + ".checked", "a").close()
    return result
def write_output_set(*args, **kwargs):
    while not os.path.exists(sys.argv[1]):
        time.sleep(0.01)
    return real_write(*args, **kwargs)
cli.check_set_input, meshseg.outputs.write_output_set = check_set_input, write_output_set
sys.exit(cli.main(sys.argv[2:]))
"""
    argv = ["segment", str(inputs["obj"]), "-o", str(out), *FAST]
    later = subprocess.Popen(
        [sys.executable, "-c", driver, str(marker), *argv], stderr=subprocess.PIPE, text=True
    )
    try:
        deadline = time.monotonic() + TIMEOUT
        while not Path(f"{marker}.checked").exists():
            assert later.poll() is None and time.monotonic() < deadline
            time.sleep(0.01)
        first = segment(str(inputs["off"]), "-o", str(out), "-q")
        assert first.returncode == 0, first.stderr
        marker.touch()
        _, err = later.communicate(timeout=TIMEOUT)
    finally:
        later.kill()
    assert later.returncode == 2, err
    assert err.splitlines()[-1] + "\n" == refusal(inputs["off"], inputs["obj"], out)
    assert "; wrote " not in err
    assert made_from(out) == str(inputs["off"])
    assert sorted(p.name for p in out.iterdir()) == ["a.json", "a.ply", "a.seg"]  # no temp file
