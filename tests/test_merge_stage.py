"""The merge stage and the default config on shapes whose parts are known."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

import meshseg
from meshseg.algorithms.thickness import shape_diameter
from meshseg.errors import ConfigError
from meshseg.evaluation.metrics import rand_index_error
from meshseg.mesh.geometry import dual_graph
from meshseg.outputs import hierarchy_levels
from meshseg.pipeline.config import config_from_data

from shapes import bead_chain, body_with_limbs, limbs_with_joints, t_shape

#: The dense pipeline up to kmeans, for configs that end with a merge stage.
SPECTRAL = ["distance", "affinity", "embed", "seed", "kmeans"]


def _merge_notes(result: meshseg.Result) -> dict:
    return next(s for s in result.report["stages"] if s["stage"] == "merge")["notes"]


@pytest.mark.parametrize(
    ("name", "build"),
    [
        ("body with 4 limbs", lambda: body_with_limbs(4, 3000)),
        ("body with 6 thin limbs", lambda: body_with_limbs(6, 3000, limb_radius=0.2)),
        ("T", lambda: t_shape(3000)),
        ("snowman", lambda: bead_chain(target_faces=3000)),
    ],
)
def test_automatic_k_finds_the_true_parts(name: str, build) -> None:
    mesh, truth = build()
    result = meshseg.segment(mesh)  # the shipped default config, automatic k
    assert result.k == len(np.unique(truth)), name
    assert rand_index_error(result.labels, truth) < 0.01
    notes = _merge_notes(result)
    assert notes["pieces"] >= result.k


def _limbs_of_four_thicknesses():
    mesh, truth = body_with_limbs(4, 4000, limb_radius=[0.15, 0.25, 0.35, 0.45])
    # the limbs really are of four thicknesses, thinner than the body
    sdf = shape_diameter(mesh)
    medians = [float(np.median(sdf[truth == part])) for part in range(5)]
    assert medians[1] < medians[2] < medians[3] < medians[4] < medians[0]
    return mesh, truth


def test_limbs_of_differing_thickness_are_each_one_part() -> None:
    mesh, truth = _limbs_of_four_thicknesses()
    result = meshseg.segment(mesh, overrides={"ensemble": None})  # one run, at 4000 faces
    assert result.k == 5
    assert rand_index_error(result.labels, truth) < 0.01


def test_the_default_keeps_each_limb_of_differing_thickness_one_part() -> None:
    """Once a known failure: on some of the ensemble's working sizes (3200 and 2800 faces) the
    thinnest limb is cut across (salience 4.3-4.7 against the old threshold of 4). Two things
    now merge the slice back, each alone: the relative rule (merge.relative) raises the stop to
    a quarter of the sharpest crease, and the shipped salience with its visibility term (the two
    slices of a straight limb see each other) and threshold 7.0 keeps it below the stop. The
    salience before the visibility term, without the rule, cuts it on that working mesh."""
    mesh, truth = _limbs_of_four_thicknesses()
    result = meshseg.segment(mesh)
    assert result.k == 5
    assert rand_index_error(result.labels, truth) < 0.01
    assert _merge_notes(result)["threshold"] > 8.0  # raised: a quarter of the sharpest crease
    assert meshseg.segment(mesh, overrides={"merge.relative": 0.0}).k == 5
    single = {"ensemble": None, "simplify.target_faces": 3200}  # a member that used to cut it
    old = {"merge.visibility": 0.0, "merge.threshold": 4.0}
    assert meshseg.segment(mesh, overrides={**single, **old, "merge.relative": 0.0}).k == 6
    assert meshseg.segment(mesh, overrides={**single, **old}).k == 5  # the rule alone
    assert meshseg.segment(mesh, overrides={**single, "merge.relative": 0.0}).k == 5  # the term


def test_thin_limbs_sliced_across_merge_back_beside_sharp_creases() -> None:
    """Two thin limbs (radius 0.12) and a thick one: at the threshold alone each thin limb is
    sliced across into pieces whose boundaries score just above 4 (18 parts); beside the
    limbs' own creases (salience above 30) those slices are soft, and the shipped relative
    rule merges them: the body and its three limbs."""
    mesh, truth = body_with_limbs(3, 1500, limb_radius=[0.12, 0.12, 0.55])
    result = meshseg.segment(mesh)
    assert result.k == 4
    assert rand_index_error(result.labels, truth) < 0.002
    assert meshseg.segment(mesh, overrides={"merge.relative": 0.0}).k > 8


@pytest.mark.parametrize(
    "mesh",
    [
        trimesh.creation.capsule(height=2.0, radius=0.6, count=[48, 48]),
        trimesh.creation.icosphere(subdivisions=4),
        trimesh.creation.capsule(height=4.0, radius=0.5, count=[64, 64]),
    ],
    ids=["capsule", "sphere", "long capsule"],
)
def test_a_smooth_body_stays_one_part(mesh: trimesh.Trimesh) -> None:
    result = meshseg.segment(mesh)
    assert result.k == 1


def test_boundaries_lie_on_the_creases() -> None:
    mesh, truth = body_with_limbs(4, 12000)  # simplified to 4000, projected back, refined
    result = meshseg.segment(mesh)
    assert result.k == 5
    graph = dual_graph(mesh)
    ours = result.labels[graph.pairs[:, 0]] != result.labels[graph.pairs[:, 1]]
    crease = truth[graph.pairs[:, 0]] != truth[graph.pairs[:, 1]]
    length = graph.edge_length
    # nearly all of our boundary length is on the true creases, and covers them
    assert length[ours & crease].sum() / length[ours].sum() > 0.9
    assert length[ours & crease].sum() / length[crease].sum() > 0.9


def test_a_fixed_k_merges_down_to_exactly_k() -> None:
    mesh, coarse, fine = limbs_with_joints(4, 3000)
    for k, truth in ((5, coarse), (9, fine)):
        result = meshseg.segment(mesh, k=k)
        assert result.k == k
        assert _merge_notes(result)["k"] == k
        assert rand_index_error(result.labels, truth) < 0.02


def test_k_sets_the_merge_stage_in_a_merging_config_and_embed_otherwise() -> None:
    merging = config_from_data(
        {"stages": ["distance", "affinity", {"embed": {"k": 12}}, "seed", "kmeans", "merge"]},
        overrides=["k=4"],
    )
    assert merging.stages[2].values["k"] == 12
    assert merging.stages[5].values["k"] == 4
    plain = config_from_data({"stages": SPECTRAL}, overrides=["k=4"])
    assert plain.stages[2].values["k"] == 4
    with pytest.raises(ConfigError, match="no stage of this config sets the number"):
        config_from_data({"stages": ["distance", "affinity"]}, overrides=["k=4"])
    with pytest.raises(ConfigError, match=r"sets merge\.k"):
        config_from_data({"stages": [*SPECTRAL, "merge"]}, overrides=["k=0"])


@pytest.mark.parametrize(
    ("merge", "problem"),
    [({"k_min": 5, "k_max": 3}, "k_min"), ({"threshold": -1}, "threshold"), ({"k": 0}, "k")],
)
def test_merge_parameters_are_checked(merge: dict, problem: str) -> None:
    with pytest.raises(ConfigError, match=problem):
        config_from_data({"stages": [*SPECTRAL, {"merge": merge}]})


def test_the_merge_stage_is_reproducible_and_reports_its_salience() -> None:
    mesh, _ = body_with_limbs(3, 2500)
    a = meshseg.segment(mesh, seed=3)
    b = meshseg.segment(mesh, seed=3)
    assert np.array_equal(a.labels, b.labels)
    notes = _merge_notes(a)
    salience = [s for s in notes["salience"] if s is not None]
    assert len(notes["salience"]) == notes["pieces"] - 1
    # the merges that did not happen (limb from body) are the most salient ones
    kept = a.k - 1
    assert set(sorted(salience)[-kept:]) == set(salience[-kept:])
    assert min(salience[-kept:]) > 4.0 > max(salience[:-kept])


def test_the_hierarchical_config_splits_parts_only_at_their_own_creases() -> None:
    mesh, truth = body_with_limbs(4, 6000, limb_length=2.0)
    result = meshseg.segment(mesh, "hierarchical")
    levels = hierarchy_levels(result.outputs)
    assert len(levels) == 3
    # level 1 is the flat default's result: the body and its four limbs
    flat = meshseg.segment(mesh)
    assert np.array_equal(levels[0], flat.labels)
    assert rand_index_error(levels[0], truth) < 0.01
    # a smooth body and smooth capsule limbs have no creases of their own: no level splits them
    for level in levels[1:]:
        assert rand_index_error(level, truth) < 0.01
    stops = [n["stop"] for n in result.outputs["tree"].data["nodes"] if n["depth"] == 1]
    assert stops.count("one_part") == 5


def test_the_hierarchical_config_finds_joints_below_the_limbs() -> None:
    mesh, _coarse, fine = limbs_with_joints(4, 4000)
    result = meshseg.segment(mesh, "hierarchical")
    levels = hierarchy_levels(result.outputs)
    # the joints' V-grooves are creases as sharp as the limbs' own, so level 1 finds them
    # already, and the deeper levels keep what level 1 found
    assert rand_index_error(levels[0], fine) < 0.01
    assert all(rand_index_error(level, fine) < 0.01 for level in levels)


def test_the_shipped_threshold_is_pinned_to_25_percent() -> None:
    """A body with three thin limbs, each sliced across by the over-segmentation, whose merge
    saliences straddle the default's threshold: 5.25, 7.0 and 8.75 give 7, 5 and 4 parts
    (the slices' boundaries score about 5.5, 6.5 and 7.4). So moving the shipped threshold (7.0,
    chosen by cross-validation) by 25 % either way fails here. The limbs meet the body at
    sharp creases, so the shipped relative rule raises the stop on this mesh (to 12, where it
    finds the 4 true parts); the threshold is what decides on meshes without such creases,
    and it is pinned here with the rule off."""
    mesh, _ = body_with_limbs(3, 1500, limb_radius=[0.12, 0.2, 0.3])
    assert meshseg.segment(mesh).k == 4
    off = {"merge.relative": 0.0}
    assert meshseg.segment(mesh, overrides=off).k == 5
    assert meshseg.segment(mesh, overrides={**off, "merge.threshold": 5.25}).k == 7
    assert meshseg.segment(mesh, overrides={**off, "merge.threshold": 8.75}).k == 4


def test_below_the_automatic_count_the_order_keeps_the_parts_large_for_their_count() -> None:
    """size_count (shipped 0.8) only orders the merges past the automatic count: the automatic
    labels are the plain order's, and at 3 parts the two thick limbs stay apart instead of
    the thin one (4 % of the area) that the plain minima-rule order keeps longest."""
    mesh, truth = body_with_limbs(3, 2000, limb_radius=[0.12, 0.45, 0.5])
    plain = meshseg.segment(mesh, overrides={"merge.size_count": 0})
    counted = meshseg.segment(mesh)
    assert counted.k == plain.k == 4  # the relative rule merges a slice of the thin limb
    assert np.array_equal(counted.labels, plain.labels)
    for count in range(plain.k, plain.tree.n_pieces + 1):
        assert np.array_equal(counted.at(count), plain.at(count))

    def limbs_apart(labels: np.ndarray) -> set[int]:
        """The true parts (0 body, 1-3 limbs) that are each a part of their own."""
        parts = {int(np.bincount(truth[labels == p]).argmax()) for p in np.unique(labels)}
        return parts - {0}

    assert limbs_apart(plain.at(3)) == {1, 2}  # the thin limb and one thick one
    assert limbs_apart(counted.at(3)) == {2, 3}  # both thick limbs
    # the merges past the switch record each boundary's own salience, all above the threshold
    stop = plain.tree.n_pieces - plain.k
    assert (counted.tree.scores[stop:] > 7.0).all()
    assert np.array_equal(counted.tree.merges[:stop], plain.tree.merges[:stop])
