"""The README's quality figures hold: the default config on the shared Princeton meshes.

These run only with ``MESHSEG_DATA`` (see ``conftest.py``). The floors are read from the
README's own table (the ``default`` row under "38 meshes of `psb/`"), so the figures there and
the test cannot drift apart: a run may score at most :data:`SLACK` above them.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

import meshseg
import meshseg.evaluation.benchmark as bm
from meshseg.io.meshes import load_mesh

README = Path(__file__).resolve().parents[1] / "README.md"

#: How far above the README's figure a run may score before the test fails.
SLACK = 0.01


def readme_figures() -> dict[str, float]:
    """The README's ``default`` row on the 38 meshes: automatic-k and model-k 1-RI."""
    text = README.read_text()
    table = text.split("| 38 meshes of `psb/` |", 1)[1]
    row = re.search(r"^\| `default` \| ([0-9.]+) \| ([0-9.]+) \| ([0-9.]+) \|$", table, re.M)
    assert row, "README lost the default row of its 38-mesh table"
    return {
        "auto": float(row.group(1)),
        "segments": float(row.group(2)),
        "model": float(row.group(3)),
    }


def test_the_readme_table_is_read() -> None:
    figures = readme_figures()
    assert 0 < figures["auto"] < 0.5 and 0 < figures["model"] < 0.5 and figures["segments"] > 1


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["auto", "model"])
def test_the_default_config_scores_as_the_readme_says(
    shared_data: Path, tmp_path: Path, mode: str
) -> None:
    figures = readme_figures()
    result = bm.run_benchmark(shared_data / "psb", "default", tmp_path, k_from=mode, n_jobs=2)
    overall = result.summary["overall"]
    assert result.succeeded == len(result.rows) == 38
    assert overall["meshseg"]["RI"] <= figures[mode] + SLACK
    worst = max(g["meshseg"]["RI"] for g in result.summary["categories"].values())
    assert worst < 0.35
    if mode == "auto":
        # within 25 % of the humans' count, and near the README's
        assert abs(overall["segments"] / overall["human_segments"] - 1) <= 0.25
        assert abs(overall["segments"] - figures["segments"]) <= 1.0


def test_the_cow_comes_apart_into_its_parts(shared_data: Path) -> None:
    cow = load_mesh(shared_data / "meshes" / "cow.obj")
    result = meshseg.segment(cow)
    # the paper's rule found 3 (head, front and back halves); people draw 7 or more
    assert 7 <= result.k <= 14
    area = cow.area_faces
    shares = np.bincount(result.labels, area) / area.sum()
    # one big body, and no other part near its size
    assert shares.max() > 0.5
    assert np.sort(shares)[-2] < 0.2
