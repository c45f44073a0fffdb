"""The quality figures hold: the default config on the shared Princeton meshes.

These run only with ``MESHSEG_DATA`` (see ``conftest.py``). The floors live in the committed
data file ``tests/quality_floors.json``, which ``bench/quality_floors.py --write`` rewrites
only when the figures change on purpose; a run may score at most its ``slack`` above them.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import meshseg
import meshseg.evaluation.benchmark as bm
from meshseg.io.meshes import load_mesh

FLOORS = Path(__file__).resolve().parent / "quality_floors.json"


def floors() -> dict:
    """The committed figures and limits."""
    return json.loads(FLOORS.read_text())


def test_the_floors_file_is_read() -> None:
    data = floors()
    auto, limits = data["auto_152"], data["limits"]
    assert 0 < auto["RI"] < 0.5 and 0 < data["model_38"]["RI"] < 0.5
    assert auto["segments"] > 1 and 0 < auto["each_persons_count_RI"] < 0.5
    assert 0 < limits["slack"] <= 0.02
    # docs/quality.md's promise: no category above 0.25
    assert limits["worst_category_RI"] <= 0.25 and auto["worst_category_RI"] <= 0.25


@pytest.mark.slow
def test_the_default_scores_as_its_floors_say_with_automatic_k(
    shared_data: Path, tmp_path: Path
) -> None:
    data = floors()
    figures, slack = data["auto_152"], data["limits"]["slack"]
    folders = [shared_data / "psb", shared_data / "psb-extra"]
    result = bm.run_benchmark(folders, "default", tmp_path, k_from="auto", n_jobs=2)
    overall = result.summary["overall"]
    assert result.succeeded == len(result.rows) == 152
    assert overall["meshseg"]["RI"] <= figures["RI"] + slack
    worst = max(g["meshseg"]["RI"] for g in result.summary["categories"].values())
    assert worst <= data["limits"]["worst_category_RI"]
    # within 15 % of the humans' count, and near the recorded one
    assert abs(overall["segments"] / overall["human_segments"] - 1) <= 0.15
    assert abs(overall["segments"] - figures["segments"]) <= 1.0
    # the hierarchy: the merge tree's cut at each person's count, against that person
    assert overall["tree"]["RI"] <= figures["each_persons_count_RI"] + slack


@pytest.mark.slow
def test_the_default_scores_as_its_floors_say_with_k_from_the_model(
    shared_data: Path, tmp_path: Path
) -> None:
    data = floors()
    result = bm.run_benchmark(shared_data / "psb", "default", tmp_path, k_from="model", n_jobs=2)
    assert result.succeeded == len(result.rows) == 38
    assert (
        result.summary["overall"]["meshseg"]["RI"]
        <= data["model_38"]["RI"] + data["limits"]["slack"]
    )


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
