"""Work that would exceed memory is refused before allocation, with the figure and advice."""

from __future__ import annotations

import os
import resource
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

import meshseg
from meshseg.cli import main
from meshseg.errors import StageError
from meshseg.render import render_labels
from meshseg.resources import LIMIT_VARIABLE, available_memory, check_memory, parse_size


def test_parse_size_reads_suffixes() -> None:
    assert parse_size("1024") == 1024
    assert parse_size("2K") == 2048
    assert parse_size("1.5g") == 3 << 29
    assert parse_size("64MB") == 64 << 20
    with pytest.raises(ValueError):
        parse_size("lots")


def test_the_environment_variable_lowers_the_memory_available(monkeypatch) -> None:
    monkeypatch.setenv(LIMIT_VARIABLE, "10M")
    assert available_memory() == 10 << 20
    monkeypatch.setenv(LIMIT_VARIABLE, "plenty")
    with pytest.raises(StageError, match="not a size"):
        available_memory()


def test_check_memory_names_the_figures(monkeypatch) -> None:
    monkeypatch.setenv(LIMIT_VARIABLE, "100M")
    check_memory(50 << 20, "small work", "never shown")
    with pytest.raises(
        StageError, match=r"big work would need about 2\.1 GB .* 105 MB is available"
    ):
        check_memory(2 << 30, "big work", "do less")


def test_the_dense_path_is_refused_through_the_cli(capsys, monkeypatch, tmp_path: Path) -> None:
    path = tmp_path / "ball.off"
    path.write_text(trimesh.exchange.off.export_off(trimesh.creation.icosphere(4)))
    monkeypatch.setenv(LIMIT_VARIABLE, "20M")
    code = main(["segment", str(path), "-q", "-o", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2
    # the ensemble's first member, on 3000 faces, is the first to ask
    assert "the dense face-by-face matrices of 3000 faces would need about" in err
    assert "simplify" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists() or not list((tmp_path / "out").iterdir())


def test_nystrom_landmarks_are_refused_before_allocation(monkeypatch) -> None:
    mesh = trimesh.creation.icosphere(4)
    monkeypatch.setenv(LIMIT_VARIABLE, "5M")
    with pytest.raises(StageError, match=r"Nyström embedding of 5120 faces with 2000 landmarks"):
        meshseg.segment(mesh, config="large", overrides={"embed.landmarks": 2000})


def test_a_render_too_large_for_memory_is_refused(monkeypatch) -> None:
    box = trimesh.creation.box()
    monkeypatch.setenv(LIMIT_VARIABLE, "50M")
    with pytest.raises(StageError, match=r"render of 3 views of 4000 x 4000 pixels.*--size"):
        render_labels(box.vertices, box.faces, np.zeros(12, dtype=int), size=4000)
    assert render_labels(box.vertices, box.faces, np.zeros(12, dtype=int), size=64).shape == (
        64,
        192,
        3,
    )


@pytest.mark.skipif(sys.platform != "linux", reason="address-space limits as on Linux")
def test_a_real_address_space_limit_is_respected(tmp_path: Path) -> None:
    # under `ulimit -v`, a mesh whose dense matrices do not fit is refused with a
    # message instead of dying in an allocation
    path = tmp_path / "ball.off"
    path.write_text(trimesh.exchange.off.export_off(trimesh.creation.icosphere(5)))
    limit = 6 << 30  # room for the interpreter and libraries, not for 20480^2 x 20 bytes

    def cap() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    env = {k: v for k, v in os.environ.items() if k != LIMIT_VARIABLE}
    env["OPENBLAS_NUM_THREADS"] = "1"
    argv = ["segment", str(path), "-q", "-o", str(tmp_path / "out")]
    argv += ["--set", "simplify.target_faces=30000", "--set", "distance.max_faces=30000"]
    done = subprocess.run(
        [sys.executable, "-m", "meshseg.cli", *argv],
        capture_output=True,
        text=True,
        env=env,
        preexec_fn=cap,
        timeout=120,
    )
    assert done.returncode == 2, done.stderr
    assert "the dense face-by-face matrices of 20480 faces would need about 8.4 GB" in done.stderr
    assert "Traceback" not in done.stderr
