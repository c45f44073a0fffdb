"""Metrics against the reference values of the Princeton Segmentation Benchmark subset.

For every mesh: the mean over all pairs of its human segmentations, and the
one-segment baseline scored against each of them, must match
``psb/human_loo_reference.json`` to 1e-3 for every key.
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

from meshseg.evaluation.metrics import MeshScorer
from meshseg.io.segfile import read_seg

MESH_IDS = (
    1, 9, 21, 33, 41, 58, 61, 74, 81, 92, 101, 111, 121, 125, 141, 142, 161, 175, 181,
    200, 201, 213, 221, 227, 241, 243, 281, 293, 301, 309, 321, 337, 341, 344, 361, 367,
    381, 386,
)  # fmt: skip
#: docs/quality.md says the means match the reference to 1e-14; the largest difference is ~1e-14.
TOLERANCE = 1e-12


@functools.cache
def reference(data: Path) -> dict:
    return json.loads((data / "psb" / "human_loo_reference.json").read_text())


def human_segmentations(data: Path, mesh_id: int, n_faces: int) -> list[np.ndarray]:
    folder = data / "psb" / "seg" / "Benchmark" / str(mesh_id)
    paths = sorted(folder.glob(f"{mesh_id}_*.seg"), key=lambda p: int(p.stem.rsplit("_", 1)[1]))
    return [read_seg(p, n_faces, mesh_name=f"{mesh_id}.off") for p in paths]


def test_mesh_ids_are_the_shared_meshes(shared_data):
    found = {int(p.stem) for p in (shared_data / "psb" / "off").glob("*.off")}
    assert found == set(MESH_IDS)


@pytest.mark.parametrize("mesh_id", MESH_IDS)
def test_matches_reference(shared_data, mesh_id):
    expected = reference(shared_data)[str(mesh_id)]
    mesh = trimesh.load(shared_data / "psb" / "off" / f"{mesh_id}.off", process=False)
    scorer = MeshScorer(mesh)
    assert scorer.n_faces == expected["n_faces"]
    gts = human_segmentations(shared_data, mesh_id, scorer.n_faces)
    assert len(gts) == expected["n_human_segs"]
    prepared = [scorer.prepare(g) for g in gts]

    humans = scorer.human_consistency(prepared)
    # the reference's pairwise Rm is the mean of Rm and Rf (pair order is arbitrary)
    humans["Rm"] = (humans["Rm"] + humans["Rf"]) / 2
    for key, value in expected["human_pairwise_mean"].items():
        assert humans[key] == pytest.approx(value, abs=TOLERANCE), key

    one = scorer.score_many(np.zeros(scorer.n_faces, dtype=np.int64), prepared)
    for key, value in expected["one_segment_baseline_mean"].items():
        assert one[key] == pytest.approx(value, abs=TOLERANCE), key
    for key in ("GCE", "LCE", "GCEf", "LCEf"):
        assert one[key] == 0.0
    assert np.isnan(one["CD"])
