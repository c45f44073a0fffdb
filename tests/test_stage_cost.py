"""Stages declare their own cost (:meth:`Stage.cost`): batch plans with it, the runner checks it."""

from __future__ import annotations

import pytest
import trimesh

import meshseg
from meshseg.api import resolve_config
from meshseg.batch.engine import BASE_BYTES, FULL_MESH_BYTES_PER_FACE, estimate_peak
from meshseg.errors import StageError
from meshseg.pipeline.params import Param
from meshseg.pipeline.stage import COMPONENT_SCOPE, Stage, StageCost
from meshseg.resources import LIMIT_VARIABLE
from meshseg.stages.distance import DENSE_BYTES_PER_PAIR

#: faces each run of :class:`PairMatrix` was given
RAN: list[int] = []


class PairMatrix(Stage):
    """A plugin stage holding a float64 (n, n) matrix: it says so in ``cost``."""

    scope = COMPONENT_SCOPE
    requires = ("distances",)
    params = {"bytes_per_pair": Param(int, 8, "bytes of one pair", low=1)}

    @classmethod
    def cost(cls, values, faces):
        return StageCost(
            faces,
            values["bytes_per_pair"] * faces * faces,
            f"the pair matrix of {faces} faces",
            "lower pair_matrix.bytes_per_pair",
        )

    def run(self, state):
        RAN.append(len(state.mesh.faces))
        return state


def _config(bytes_per_pair: int) -> dict:
    return {
        "seed": 0,
        "stages": [
            {"simplify": {"target_faces": 500}},
            "distance",
            {"test_stage_cost:PairMatrix": {"bytes_per_pair": bytes_per_pair}},
            "affinity",
            {"embed": {"k": 3}},
            "seed",
            "kmeans",
            "project",
        ],
    }


def test_the_default_cost_keeps_the_faces_and_needs_nothing() -> None:
    assert Stage.cost({}, 1234) == StageCost(1234)


def test_batch_plans_with_every_stages_declared_cost() -> None:
    # the working mesh after simplify (500 faces) is what distance and the plugin see
    faces = 20_000
    fixed = BASE_BYTES + FULL_MESH_BYTES_PER_FACE * faces
    small = resolve_config(_config(1), allow_code=True)
    assert estimate_peak(small, faces) == fixed + DENSE_BYTES_PER_PAIR * 500 * 500
    large = resolve_config(_config(1000), allow_code=True)
    assert estimate_peak(large, faces) == fixed + 1000 * 500 * 500  # the plugin's, above
    # below the target, simplify leaves the mesh as it is
    assert estimate_peak(large, 300) == BASE_BYTES + FULL_MESH_BYTES_PER_FACE * 300 + 1000 * 300**2


def test_the_runner_refuses_a_stage_whose_cost_does_not_fit(monkeypatch) -> None:
    mesh = trimesh.creation.icosphere(3)  # 1280 faces -> 500
    monkeypatch.setenv(LIMIT_VARIABLE, "200M")
    RAN.clear()
    meshseg.segment(mesh, _config(1), allow_code=True)  # 250 kB: runs
    assert RAN == [500]
    with pytest.raises(StageError) as error:
        meshseg.segment(mesh, _config(1000), allow_code=True)  # 250 MB
    message = str(error.value)
    assert "stages[2]" in message  # the runner names the stage's place, as for its errors
    assert "the pair matrix of 500 faces would need about 250 MB" in message
    assert "lower pair_matrix.bytes_per_pair" in message
    assert RAN == [500]  # refused before it ran
