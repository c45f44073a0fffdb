"""End to end: the spectral pipeline recovers known parts of synthetic shapes."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

import meshseg
from meshseg.errors import StageError
from meshseg.evaluation.metrics import rand_index_error
from meshseg.stages.affinity import AffinityStage
from meshseg.stages.distance import DistanceStage
from meshseg.stages.embed import EmbedStage
from meshseg.stages.kmeans import KMeansStage
from meshseg.stages.seed import SeedStage

from shapes import bead_chain, body_with_limbs, dumbbell, t_shape

DENSE = {
    "seed": 0,
    "stages": ["distance", "affinity", {"embed": {"k": "auto"}}, "seed", "kmeans"],
}

SHAPES = {
    "body_with_4_limbs": lambda: body_with_limbs(4, 1500),
    "t_shape": lambda: t_shape(1500),
    "dumbbell": lambda: dumbbell(1500),
    "snowman": lambda: bead_chain(target_faces=1500),
}


@pytest.mark.parametrize("name", sorted(SHAPES))
def test_known_parts_are_recovered_with_the_true_k(name: str) -> None:
    mesh, truth = SHAPES[name]()
    k = len(np.unique(truth))
    result = meshseg.segment(mesh, DENSE, k=k)
    assert result.k == k
    assert rand_index_error(result.labels, truth) < 0.02


@pytest.mark.parametrize("name", sorted(SHAPES))
def test_automatic_k_finds_the_known_count(name: str) -> None:
    mesh, truth = SHAPES[name]()
    result = meshseg.segment(mesh, DENSE)
    embed = next(s for s in result.report["stages"] if s["stage"] == "embed")
    assert embed["notes"]["k_auto"] == len(np.unique(truth))
    assert len(embed["notes"]["affinity_curve"]) == 10
    assert rand_index_error(result.labels, truth) < 0.02


def test_default_config_simplifies_and_projects_back() -> None:
    mesh, truth = body_with_limbs(4, 9000)
    result = meshseg.segment(mesh, "default")
    assert result.labels.shape == (len(mesh.faces),)
    stages = {s["stage"]: s for s in result.report["stages"]}
    assert stages["simplify"]["faces_in"] == len(mesh.faces)
    assert stages["distance"]["faces_in"] <= 4000
    assert result.k == 5
    assert rand_index_error(result.labels, truth) < 0.03


def test_same_seed_same_labels_and_report_records_seed() -> None:
    mesh, _ = t_shape(1200)
    a = meshseg.segment(mesh, DENSE, seed=7)
    b = meshseg.segment(mesh, DENSE, seed=7)
    np.testing.assert_array_equal(a.labels, b.labels)
    assert a.report["seed"] == 7


def test_components_are_segmented_separately() -> None:
    left, left_truth = body_with_limbs(4, 1200)
    right, right_truth = dumbbell(1000)
    right.apply_translation([10.0, 0, 0])
    both = trimesh.util.concatenate([left, right])
    truth = np.concatenate([left_truth, right_truth + 10])
    n_left = len(left.faces)
    result = meshseg.segment(both, DENSE)
    assert not set(result.labels[:n_left]) & set(result.labels[n_left:])
    assert result.k == 5 + 3
    assert rand_index_error(result.labels, truth) < 0.02
    embed = next(s for s in result.report["stages"] if s["stage"] == "embed")
    assert embed["components"] == 2
    assert [c["k_auto"] for c in embed["notes"]["components"]] == [5, 3]
    fixed = meshseg.segment(both, DENSE, k=6)
    assert fixed.k == 6


def test_face_budget_stops_before_allocating() -> None:
    mesh, _ = body_with_limbs(4, 3000)
    config = {"stages": [{"distance": {"max_faces": 1000}}, *DENSE["stages"][1:]]}
    with pytest.raises(StageError) as info:
        meshseg.segment(mesh, config)
    message = str(info.value)
    assert message.startswith("stages[0] (distance): the working mesh has")
    assert "max_faces=1000" in message
    assert "simplify" in message


def test_pipeline_built_from_stage_objects() -> None:
    mesh, truth = dumbbell(1200)
    pipeline = meshseg.Pipeline(
        [DistanceStage(), AffinityStage(), EmbedStage(k=3), SeedStage(), KMeansStage()], seed=1
    )
    result = pipeline.run(mesh)
    assert rand_index_error(result.labels, truth) < 0.02
    assert [r["stage"] for r in result.report["stages"]] == [
        "distance",
        "affinity",
        "embed",
        "seed",
        "kmeans",
    ]
    assert all(r["seconds"] >= 0 for r in result.report["stages"])


def test_pipeline_from_stage_objects_is_checked() -> None:
    with pytest.raises(meshseg.ConfigError) as info:
        meshseg.Pipeline([DistanceStage(), EmbedStage(), SeedStage(), KMeansStage()])
    assert "stage 'embed' requires 'affinity'" in str(info.value)


def test_nystrom_embedding_runs_without_dense_matrices() -> None:
    mesh, truth = body_with_limbs(4, 3000)
    config = {"stages": [{"embed": {"method": "nystrom", "landmarks": 200}}, "seed", "kmeans"]}
    result = meshseg.segment(mesh, config)
    embed = next(s for s in result.report["stages"] if s["stage"] == "embed")
    assert embed["notes"]["landmarks"] == 200
    assert embed["notes"]["k_auto"] == 5
    assert rand_index_error(result.labels, truth) < 0.02


def test_nystrom_only_parameters_are_rejected_on_the_dense_method() -> None:
    with pytest.raises(meshseg.ConfigError) as info:
        meshseg.Pipeline.from_dict(
            {"stages": [*DENSE["stages"][:2], {"embed": {"eta": 0.2}}, "seed", "kmeans"]}
        )
    assert str(info.value.problems[0]) == (
        "<python>: stages[2].eta: is only used with method: nystrom; with the dense method "
        "set it on the distance stage"
    )
