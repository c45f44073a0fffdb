"""Runs repeat exactly across processes: two CLI runs write the same bytes; the seed matters."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

import meshseg

from shapes import body_with_limbs


def _is_time(key: str) -> bool:
    # a run's identity (its id and when it wrote) differs by design; the files' hashes must not
    return key in ("seconds", "run_id", "written") or key.endswith("_seconds")


def _without_times(value):
    """The report with every field that records time removed (recursively)."""
    if isinstance(value, dict):
        return {k: _without_times(v) for k, v in value.items() if not _is_time(k)}
    if isinstance(value, list):
        return [_without_times(v) for v in value]
    return value


def _cli(mesh: Path, out: Path, *extra: str) -> None:
    subprocess.run(
        [sys.executable, "-m", "meshseg.cli", "segment", str(mesh), "-o", str(out), "-q", *extra],
        check=True,
        capture_output=True,
    )


@pytest.mark.slow
def test_two_cli_runs_write_identical_files(tmp_path: Path) -> None:
    mesh, _ = body_with_limbs(4, 6000)  # simplified, merged, projected and refined
    path = tmp_path / "limbs.ply"
    mesh.export(path)
    _cli(path, tmp_path / "a")
    _cli(path, tmp_path / "b")
    for name in ("limbs.seg", "limbs.ply"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    reports = [json.loads((tmp_path / d / "limbs.json").read_text()) for d in ("a", "b")]
    assert _without_times(reports[0]) == _without_times(reports[1])
    assert reports[0]["stages"]  # the comparison covered the per-stage notes


def test_a_different_seed_changes_a_seed_dependent_segmentation() -> None:
    # a sphere has no parts: which faces fall in which of 4 segments is up to the random
    # start of the eigensolver, hence up to the seed
    sphere = trimesh.creation.icosphere(subdivisions=3)
    config = {"stages": ["distance", "affinity", {"embed": {"k": 4}}, "seed", "kmeans"]}
    a = meshseg.segment(sphere, config, seed=1).labels
    b = meshseg.segment(sphere, config, seed=1).labels
    c = meshseg.segment(sphere, config, seed=2).labels
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
