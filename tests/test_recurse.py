"""Hierarchical segmentation: levels, stopping rules, order-independent seeds, outputs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

import meshseg
from meshseg.algorithms.hierarchy import cut_contrast
from meshseg.cli import main
from meshseg.errors import ConfigError
from meshseg.evaluation.metrics import rand_index_error
from meshseg.io.atomic import write_files_atomic
from meshseg.outputs import format_tree, hierarchy_levels
from meshseg.pipeline.config import config_from_data
from meshseg.pipeline.runner import Pipeline

from shapes import limbs_with_joints

SUB = ["distance", "affinity", {"embed": {"k": "auto", "k_min": 1}}, "seed", "kmeans"]


def config(**recurse) -> dict:
    params = {"max_depth": 2, "min_faces": 100, "stages": SUB, **recurse}
    return {
        "seed": 0,
        "stages": [
            "distance",
            "affinity",
            {"embed": {"k": 5}},
            "seed",
            "kmeans",
            {"recurse": params},
        ],
    }


@pytest.fixture(scope="module")
def jointed():
    return limbs_with_joints(4, 3000)


@pytest.fixture(scope="module")
def tree_result(jointed):
    mesh, _, _ = jointed
    return meshseg.segment(mesh, config())


def test_levels_recover_parts_and_sub_parts(jointed, tree_result) -> None:
    mesh, coarse, fine = jointed
    levels = hierarchy_levels(tree_result.outputs)
    assert len(levels) == 2
    assert all(level.shape == (len(mesh.faces),) for level in levels)
    assert rand_index_error(levels[0], coarse) < 0.01
    assert rand_index_error(levels[1], fine) < 0.01
    np.testing.assert_array_equal(tree_result.labels, levels[1])


def test_tree_records_every_node(jointed, tree_result) -> None:
    mesh, _, _ = jointed
    nodes = tree_result.outputs["tree"].data["nodes"]
    root = nodes[0]
    assert root["parent"] is None and root["faces"] == len(mesh.faces) and root["k"] == 5
    level1 = [n for n in nodes if n["depth"] == 1]
    assert len(level1) == 5
    assert sum(n["faces"] for n in level1) == len(mesh.faces)
    split = [n for n in level1 if n["children"]]
    assert len(split) == 4  # the four jointed limbs split, the body does not
    body = next(n for n in level1 if not n["children"])
    assert body["stop"] in ("one_part", "low_contrast")
    for n in nodes:
        if n["depth"] == 2:
            assert n["stop"] == "max_depth"
    text = format_tree(nodes)
    assert text.splitlines()[0].startswith(f"mesh: {len(mesh.faces)} faces")
    assert text.count("\n    segment") == 8


def test_node_results_depend_only_on_seed_and_path(jointed, tree_result) -> None:
    mesh, _, _ = jointed
    store = tree_result.state.extras["recurse"]
    nodes = tree_result.outputs["tree"].data["nodes"]
    node = next(n for n in nodes if n["depth"] == 1 and n["children"])
    leaf_nodes = store["leaf_nodes"]
    faces = np.flatnonzero(np.isin(leaf_nodes, node["children"]))
    # the node's sub-pipeline run alone, with the same seed and path, gives the same split
    alone = Pipeline.from_spec(config_from_data({"seed": store["base_seed"], "stages": SUB}))
    result = alone.run(mesh.submesh([faces], append=True), seed_key=tuple(node["path"]))
    assert rand_index_error(result.labels, leaf_nodes[faces]) == 0.0
    again = meshseg.segment(mesh, config())

    def timeless(nodes):
        return [{k: v for k, v in n.items() if k != "seconds"} for n in nodes]

    assert timeless(again.outputs["tree"].data["nodes"]) == timeless(nodes)


@pytest.mark.parametrize(
    ("params", "reason"),
    [
        ({"max_depth": 1}, "max_depth"),
        ({"min_faces": 10_000}, "min_faces"),
        ({"min_area": 0.5}, "min_area"),
        ({"min_contrast": 1000.0}, "low_contrast"),
    ],
)
def test_each_stopping_rule_stops_where_it_should(jointed, params, reason) -> None:
    mesh, coarse, _ = jointed
    result = meshseg.segment(mesh, config(**params))
    nodes = result.outputs["tree"].data["nodes"]
    level1 = [n for n in nodes if n["depth"] == 1]
    stops = [n["stop"] for n in level1]
    if reason == "low_contrast":  # the body has no sub-parts: automatic k stops it first
        assert stops.count("low_contrast") == 4 and set(stops) <= {"low_contrast", "one_part"}
    else:
        assert stops == [reason] * 5, stops
    assert rand_index_error(result.labels, coarse) < 0.01


def test_one_part_stops_a_segment_without_sub_parts() -> None:
    mesh, _, _ = limbs_with_joints(4, 3000, joint_depth=0.0)
    result = meshseg.segment(mesh, config(min_contrast=0.0))
    level1 = [n for n in result.outputs["tree"].data["nodes"] if n["depth"] == 1]
    limbs = [n for n in level1 if n["faces"] < 600]
    assert limbs and all(n["stop"] == "one_part" for n in limbs), [n["stop"] for n in level1]


def test_cut_contrast() -> None:
    angular = np.array([0.0, 0.0, 1.0, 1.0])
    assert cut_contrast(angular, np.array([False, False, True, True])) == 2.0
    assert np.isnan(cut_contrast(angular, np.zeros(4, bool)))
    assert cut_contrast(np.zeros(3), np.array([True, False, False])) == float("inf")


def test_mistakes_deep_in_the_sub_pipeline_are_reported_at_load() -> None:
    bad = config(stages=["distance", {"embed": {"k": 0}}, "seed", "kmeans"])
    with pytest.raises(ConfigError) as info:
        config_from_data(bad)
    messages = [str(p) for p in info.value.problems]
    assert messages == [
        "<python>: stages[5].stages[1].k: must be an int in [1, 64] or 'auto'; got 0"
    ]
    missing = config(stages=["distance", "embed", "seed", "kmeans"])
    with pytest.raises(ConfigError) as info:
        config_from_data(missing)
    assert "stage 'embed' requires 'affinity'" in str(info.value)
    with pytest.raises(ConfigError) as info:
        config_from_data({"stages": [*config()["stages"][:5], {"recurse": {"max_depth": 2}}]})
    assert "stages[5].stages: is required" in str(info.value)


def test_sub_pipeline_from_a_file(tmp_path: Path, jointed) -> None:
    sub = tmp_path / "sub.yaml"
    sub.write_text("stages: [distance, affinity, {embed: {k: 2}}, seed, kmeans]\n")
    main_cfg = tmp_path / "main.yaml"
    main_cfg.write_text(
        "stages: [distance, affinity, {embed: {k: 5}}, seed, kmeans,"
        " {recurse: {max_depth: 2, min_contrast: 0.0, stages: sub.yaml}}]\n"
    )
    mesh, _, _ = jointed
    result = meshseg.segment(mesh, str(main_cfg))
    assert result.k == 10  # every one of the 5 segments split in two


def test_cli_writes_tree_and_levels(tmp_path: Path, jointed, capsys) -> None:
    mesh, _, _ = jointed
    mesh_path = tmp_path / "jointed.ply"
    write_files_atomic({mesh_path: mesh.export(file_type="ply")})
    cfg = tmp_path / "h.yaml"
    cfg.write_text(json.dumps(config()))
    argv = ["segment", str(mesh_path), "-c", str(cfg), "-o", str(tmp_path / "out"), "-q"]
    assert main([*argv, "--render"]) == 0
    out = tmp_path / "out"
    names = sorted(p.name for p in out.iterdir())
    assert names == [
        "jointed.json",
        "jointed.level1.ply",
        "jointed.level1.png",
        "jointed.level1.seg",
        "jointed.level2.ply",
        "jointed.level2.png",
        "jointed.level2.seg",
        "jointed.ply",
        "jointed.png",
        "jointed.seg",
        "jointed.tree.json",
    ]
    level1 = (out / "jointed.level1.seg").read_text().split()
    assert len(level1) == len(mesh.faces) and len(set(level1)) == 5
    capsys.readouterr()
    assert main(["tree", str(out / "jointed.tree.json")]) == 0
    printed = capsys.readouterr().out
    assert printed.startswith(f"mesh: {len(mesh.faces)} faces")
    assert main(["tree", str(out / "missing.tree.json")]) == 2


def test_parallel_levels_give_the_same_tree(jointed, tree_result) -> None:
    mesh, _, _ = jointed
    serial = meshseg.segment(mesh, config(n_jobs=1))
    forked = meshseg.segment(mesh, config(n_jobs=2))
    np.testing.assert_array_equal(serial.labels, forked.labels)

    def timeless(nodes):
        return [{k: v for k, v in n.items() if k != "seconds"} for n in nodes]

    assert timeless(forked.outputs["tree"].data["nodes"]) == timeless(
        serial.outputs["tree"].data["nodes"]
    )


def test_grow_tree_applies_the_stop_rules_to_any_split_function() -> None:
    # the tree is pure algorithm: a split that halves every node by face order
    # (min_contrast 0: any cut passes) stops at max_depth, or at min_faces
    from meshseg.algorithms.hierarchy import StopRules, grow_tree, level_labels

    mesh = trimesh.creation.icosphere(3)  # 1280 faces
    top = (np.arange(len(mesh.faces)) >= 640).astype(np.int64)
    calls = []

    def halves(work):
        calls.append(len(work))
        return [((np.arange(len(f)) >= len(f) // 2).astype(np.int64), 2, 0.0) for _, f in work]

    rules = StopRules(max_depth=3, min_faces=200, min_area=0.0, min_contrast=0.0, eta=0.2)
    tree = grow_tree(mesh, top, halves, rules)
    assert calls == [2, 4, 0]  # level 1: 2 nodes of 640; level 2: 4 of 320; 3: max_depth
    assert tree.depth == 3
    assert sorted(n.stop for n in tree.nodes if not n.children) == ["max_depth"] * 8
    assert [len(np.unique(level_labels(tree.leaf_of_face, tree.nodes, d))) for d in (1, 2, 3)] == [
        2,
        4,
        8,
    ]
    strict = StopRules(max_depth=3, min_faces=400, min_area=0.0, min_contrast=0.0, eta=0.2)
    assert grow_tree(mesh, top, halves, strict).depth == 2  # 320-face nodes: min_faces
