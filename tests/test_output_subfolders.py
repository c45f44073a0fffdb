"""Sets of outputs with files in subfolders (``<stem>.parts/part_0.ply``): whole or not at all."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from meshseg.errors import MeshsegError
from meshseg.io.atomic import check_output_set, read_manifest, write_output_set


def tree(folder: Path) -> list[str]:
    """Every file and folder under ``folder``, as relative POSIX paths."""
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*"))


def test_a_set_holds_files_in_subfolders(tmp_path: Path) -> None:
    folder = tmp_path / "out"
    files = {"a.seg": "0\n", "a.parts/part_0.ply": b"zero", "a.parts/part_1.ply": b"one"}
    written = write_output_set(folder, files, "a.json")
    assert [p.relative_to(folder).as_posix() for p in written] == [*files, "a.json"]
    assert tree(folder) == [
        "a.json",
        "a.parts",
        "a.parts/part_0.ply",
        "a.parts/part_1.ply",
        "a.seg",
    ]
    names = [entry["name"] for entry in read_manifest(folder / "a.json")["files"]]
    assert names == ["a.seg", "a.parts/part_0.ply", "a.parts/part_1.ply"]
    assert check_output_set(folder, "a.json") == []
    (folder / "a.parts" / "part_1.ply").write_bytes(b"changed")
    assert check_output_set(folder, "a.json") == [
        f"{folder / 'a.parts' / 'part_1.ply'}: not the file of run "
        f"{read_manifest(folder / 'a.json')['run_id']}"
    ]


def test_a_path_in_a_subfolder_names_the_same_file(tmp_path: Path) -> None:
    folder = tmp_path / "out"
    write_output_set(folder, {folder / "a.parts" / "part_0.ply": b"x"}, "a.json")
    assert read_manifest(folder / "a.json")["files"][0]["name"] == "a.parts/part_0.ply"
    with pytest.raises(ValueError, match="is not a file in"):
        write_output_set(folder, {tmp_path / "elsewhere.ply": b"x"}, "a.json")


def test_the_next_set_removes_the_old_subfolder_files_it_lacks(tmp_path: Path) -> None:
    folder = tmp_path / "out"
    parts = {f"a.parts/part_{i}.ply": f"{i}" for i in range(4)}
    write_output_set(folder, {"a.seg": "x\n", "b.parts/part_0.ply": "b", **parts}, "a.json")
    (folder / "b.parts" / "mine.txt").write_text("the user's\n")
    fewer = {f"a.parts/part_{i}.ply": f"new {i}" for i in range(2)}
    write_output_set(folder, {"a.seg": "y\n", **fewer}, "a.json")
    assert tree(folder) == [
        "a.json",
        "a.parts",
        "a.parts/part_0.ply",
        "a.parts/part_1.ply",
        "a.seg",
        "b.parts",  # kept: it holds a file of the user's
        "b.parts/mine.txt",
    ]
    assert (folder / "a.parts" / "part_1.ply").read_text() == "new 1"
    write_output_set(folder, {"a.seg": "z\n"}, "a.json")
    assert tree(folder) == ["a.json", "a.seg", "b.parts", "b.parts/mine.txt"]  # a.parts: gone
    assert check_output_set(folder, "a.json") == []


def test_a_failed_staging_leaves_the_old_set_and_no_new_folder(tmp_path: Path) -> None:
    folder = tmp_path / "out"
    write_output_set(folder, {"a.seg": "old\n"}, "a.json")
    (folder / "blocked").write_text("a file where the set wants a folder\n")
    before = tree(folder)
    files = {"a.seg": "new\n", "a.parts/part_0.ply": "0", "blocked/part_0.ply": "0"}
    with pytest.raises(MeshsegError, match=r"^cannot write .*blocked.*nothing was changed"):
        write_output_set(folder, files, "a.json")
    assert tree(folder) == before  # no a.parts/, no temporary file
    assert (folder / "a.seg").read_text() == "old\n"
    assert check_output_set(folder, "a.json") == []


@pytest.mark.parametrize(
    "name", ["a.parts/../b.seg", "/abs/a.seg", "a.parts//x.ply", "a.parts/", "./a.seg", ""]
)
def test_names_that_leave_the_folder_are_refused(tmp_path: Path, name: str) -> None:
    with pytest.raises(ValueError, match="bad output name"):
        write_output_set(tmp_path, {name: "x"}, "a.json")
    assert list(tmp_path.iterdir()) == []


def test_a_manifest_naming_a_path_out_of_the_folder_is_no_manifest(tmp_path: Path) -> None:
    folder = tmp_path / "out"
    folder.mkdir()
    (tmp_path / "x.ply").write_text("not the set's\n")
    (folder / "a.json").write_text(
        '{"outputs": {"run_id": "r", "files": [{"name": "a.parts/../../x.ply", "bytes": 14, '
        '"sha256": "0"}]}}'
    )
    assert read_manifest(folder / "a.json") is None
    write_output_set(folder, {"a.seg": "y\n"}, "a.json")
    assert (tmp_path / "x.ply").read_text() == "not the set's\n"


def test_stale_temp_files_in_a_subfolder_are_removed(tmp_path: Path) -> None:
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait(timeout=60)
    sub = tmp_path / "a.parts"
    sub.mkdir()
    stale = sub / f".part_0.ply.{dead.pid}.abc123.tmp"
    stale.write_text("partial")
    os.utime(stale, (time.time() - 3600, time.time() - 3600))
    write_output_set(tmp_path, {"a.parts/part_0.ply": "0"}, "a.json")
    assert not stale.exists()
    assert tree(tmp_path) == ["a.json", "a.parts", "a.parts/part_0.ply"]
