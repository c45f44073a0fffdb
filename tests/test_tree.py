"""The merge tree of a run: the parts at every count, cut at once (``Result.at``).

The ``merge`` stage keeps its whole merge order (``state.tree``); ``project``
carries it to the full mesh with every piece inside its refined part. So a
cut at the run's own count is the run's labels, coarser cuts are unions of
them, and every cut is nested in the next finer one.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pytest
import trimesh

import meshseg
from meshseg.algorithms.projection import pieces_within_parts
from meshseg.cli import main
from meshseg.errors import StageError
from meshseg.io.meshes import load_mesh
from meshseg.io.segfile import read_seg

from shapes import body_with_limbs


def nested(fine: np.ndarray, coarse: np.ndarray) -> bool:
    """Whether every part of ``fine`` lies inside one part of ``coarse``."""
    pairs = np.unique(np.stack([fine, coarse], axis=1), axis=0)
    return len(np.unique(pairs[:, 0])) == len(pairs)


@pytest.fixture(scope="module")
def simplified_run() -> meshseg.Result:
    """The default on a mesh above the 4000-face working size: simplified, projected, refined."""
    mesh, _ = body_with_limbs(6, 9000)
    return meshseg.segment(mesh)


def test_the_cut_at_the_runs_count_is_the_runs_labels(simplified_run) -> None:
    result = simplified_run
    assert result.report["stages"][0]["notes"]["faces_out"] < len(result.mesh.faces)
    kept = result.report["ensemble"]["chosen"]  # the default's ensemble: the kept run's stages
    notes = {
        stage["stage"]: stage["notes"]
        for stage in result.report["stages"]
        if stage.get("member", kept) == kept
    }
    # the merge starts from kmeans' 30 segments, each connected piece of them one piece
    assert notes["kmeans"]["segments"] == 30
    assert result.tree is not None and result.tree.n_pieces == notes["merge"]["pieces"] >= 30
    assert np.array_equal(result.at(result.k), result.labels)


def test_every_cut_has_its_count_and_nests_in_the_next_finer_one(simplified_run) -> None:
    tree = simplified_run.tree
    previous = None
    for count in range(tree.min_count, tree.n_pieces + 1):
        labels = simplified_run.at(count)
        assert labels.max() + 1 == count and len(labels) == len(simplified_run.mesh.faces)
        if previous is not None:
            assert nested(labels, previous), count
        previous = labels


def test_coarser_cuts_are_unions_of_the_runs_refined_parts(simplified_run) -> None:
    result = simplified_run
    for count in range(1, result.k):
        assert nested(result.labels, result.at(count)), count


def test_a_count_beyond_the_tree_gives_its_finest_cut_and_says_so(simplified_run, caplog) -> None:
    tree = simplified_run.tree
    with caplog.at_level(logging.WARNING, logger="meshseg"):
        finest = simplified_run.at(tree.n_pieces + 7)
    assert np.array_equal(finest, simplified_run.at(tree.n_pieces))
    assert f"{tree.n_pieces + 7} asked for" in caplog.text and "finest" in caplog.text
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="meshseg"):
        simplified_run.at(tree.n_pieces + 7, quiet=True)
    assert caplog.text == ""


def test_a_fixed_k_run_cuts_the_same_tree(simplified_run) -> None:
    mesh = simplified_run.mesh
    fixed = meshseg.segment(mesh, k=3)
    assert fixed.k == 3
    assert np.array_equal(fixed.at(3), fixed.labels)
    # one run (no ensemble, whose medoid may keep another member at another count: on this
    # symmetric body the members keep different pairs of its six equal limbs at 3 parts): the
    # same seed gives the same tree, so its cut at 3 is the automatic run's
    single = {"ensemble": None}
    auto = meshseg.segment(mesh, overrides=single)
    fixed = meshseg.segment(mesh, k=3, overrides=single)
    assert auto.k > 3
    assert np.array_equal(auto.at(3), fixed.labels)


def test_a_pipeline_without_merge_has_no_tree_and_says_what_to_do() -> None:
    mesh, _ = body_with_limbs(4, 1200)
    result = meshseg.segment(mesh, "paper")
    assert result.tree is None
    with pytest.raises(StageError, match=r"no merge tree.*'merge'"):
        result.at(3)


def test_pieces_within_parts_keeps_every_piece_inside_its_part() -> None:
    working = trimesh.creation.icosphere(2)
    full = trimesh.creation.icosphere(3)
    x = working.triangles_center[:, 0]
    pieces = np.digitize(x, [-0.5, 0.0, 0.5])  # four slabs
    parts = (pieces >= 2).astype(np.int64)  # two halves
    # the full mesh's halves meet at x = 0.1 instead of 0: refinement moved the boundary
    full_parts = (full.triangles_center[:, 0] > 0.1).astype(np.int64)
    carried = pieces_within_parts(working, pieces, parts, full, full_parts)
    assert nested(carried, full_parts)
    # far from every boundary each face keeps the plain nearest piece
    x_full = full.triangles_center[:, 0]
    far = np.all([np.abs(x_full - b) > 0.15 for b in (-0.5, 0.0, 0.1, 0.5)], axis=0)
    expected = np.digitize(x_full, [-0.5, 0.0, 0.5])
    assert np.array_equal(carried[far], expected[far])
    # faces between 0 and 0.1 belong to part 0 now, so they take part 0's piece 1
    moved = (full.triangles_center[:, 0] > 0.02) & (full.triangles_center[:, 0] < 0.08)
    assert moved.any() and (carried[moved] == 1).all()


# ---------------------------------------------------------- the tree file of a hierarchical run


@pytest.fixture(scope="module")
def hierarchical_run(tmp_path_factory) -> tuple[Path, Path]:
    folder = tmp_path_factory.mktemp("hier")
    mesh, _ = body_with_limbs(4, 2500)
    path = folder / "limbs.off"
    mesh.export(path)
    assert main(["segment", str(path), "-c", "hierarchical", "-o", str(folder / "out"), "-q"]) == 0
    return path, folder / "out"


def test_a_hierarchical_run_writes_its_merge_order_and_pieces(hierarchical_run) -> None:
    path, out = hierarchical_run
    data = json.loads((out / "limbs.tree.json").read_text())
    record = data["merge_tree"]
    assert record["pieces"] == "limbs.pieces.seg" and record["n_pieces"] == 30
    assert len(record["merges"]) == len(record["salience"]) == 29
    pieces = read_seg(out / "limbs.pieces.seg")
    assert len(pieces) == len(load_mesh(path).faces) and pieces.max() == 29
    manifest = json.loads((out / "limbs.json").read_text())["outputs"]
    assert "limbs.pieces.seg" in {entry["name"] for entry in manifest["files"]}


def test_meshseg_tree_cuts_the_file_at_k_as_result_at_does(capsys, hierarchical_run) -> None:
    path, out = hierarchical_run
    result = meshseg.segment(path, "hierarchical")
    for k in (1, 3, 5, 12):
        target = out / f"cut{k}.seg"
        assert main(["tree", str(out / "limbs.tree.json"), "--k", str(k), "-o", str(target)]) == 0
        assert np.array_equal(read_seg(target), result.at(k)), k
    err = capsys.readouterr().err
    assert f"wrote {out / 'cut12.seg'}" in err and "12 parts" in err


def test_meshseg_tree_beyond_the_tree_writes_its_finest_cut_and_says_so(
    capsys, hierarchical_run
) -> None:
    _, out = hierarchical_run
    target = out / "cut99.seg"
    assert main(["tree", str(out / "limbs.tree.json"), "--k", "99", "-o", str(target)]) == 0
    err = capsys.readouterr().err
    assert "the tree holds 1 to 30 parts; 99 asked for, writing its finest cut (30 parts)" in err
    assert read_seg(target).max() == 29


def test_meshseg_tree_without_a_merge_order_or_output_says_what_to_do(
    capsys, tmp_path: Path, hierarchical_run
) -> None:
    _, out = hierarchical_run
    assert main(["tree", str(out / "limbs.tree.json"), "--k", "3"]) == 2
    assert "give the .seg file to write with -o" in capsys.readouterr().err
    old = tmp_path / "old.tree.json"
    data = json.loads((out / "limbs.tree.json").read_text())
    del data["merge_tree"]
    old.write_text(json.dumps(data))
    assert main(["tree", str(old), "--k", "3", "-o", str(tmp_path / "x.seg")]) == 2
    err = capsys.readouterr().err
    assert "holds no merge order" in err and not (tmp_path / "x.seg").exists()
