"""The README's quality figures hold: the default config on the shared Princeton meshes.

These run only with ``MESHSEG_DATA`` (see ``conftest.py``); the thresholds sit a little
above the figures the README reports, so a real regression fails and platform noise does not.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import meshseg
import meshseg.benchmark as bm
from meshseg.mesh_io import load_mesh


def test_the_default_config_with_automatic_k_scores_as_the_readme_says(
    shared_data: Path, tmp_path: Path
) -> None:
    result = bm.run_benchmark(
        shared_data / "psb", "default", tmp_path / "out", k_from="auto", jobs=2
    )
    overall = result.summary["overall"]
    assert result.succeeded == len(result.rows) == 38
    # README: 1-RI 0.109 with 8.3 segments where people draw 7.6 (paper's method: 0.29, 3.2)
    assert overall["meshseg"]["RI"] < 0.12
    assert abs(overall["segments"] / overall["human_segments"] - 1) <= 0.25
    worst = max(g["meshseg"]["RI"] for g in result.summary["categories"].values())
    assert worst < 0.35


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
