"""Each person's count, broken down by how the person's count stands to ours."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from meshseg.evaluation.metrics import rand_index_error
from meshseg.evaluation.report import tree_by_count_table
from meshseg.evaluation.score import COUNT_OFFSET_GROUPS, count_offset_group, score_mesh
from meshseg.evaluation.summary import _tree_by_count


def test_the_groups_are_by_the_difference_of_the_counts():
    assert [count_offset_group(n, 6) for n in (2, 3, 4, 5, 6, 7, 8, 9, 20)] == [
        "3+ fewer",
        "3+ fewer",
        "1-2 fewer",
        "1-2 fewer",
        "the same",
        "1-2 more",
        "1-2 more",
        "3+ more",
        "3+ more",
    ]
    assert COUNT_OFFSET_GROUPS[2] == "the same"


@pytest.fixture
def strip():
    """A strip of 12 faces in a row, and labelings of it into 2, 3 and 6 blocks."""
    vertices = np.array([[x, y, 0.0] for x in range(7) for y in (0, 1)], dtype=float)
    faces = []
    for x in range(6):
        a, b, c, d = 2 * x, 2 * x + 1, 2 * x + 2, 2 * x + 3
        faces += [[a, c, b], [b, c, d]]
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    blocks = {n: np.repeat(np.arange(n), 12 // n) for n in (2, 3, 6)}
    return mesh, blocks


def test_each_persons_group_holds_their_share_and_their_score(strip):
    mesh, blocks = strip
    ours = blocks[3]  # our run: 3 segments
    cut_2 = np.array([0] * 4 + [1] * 8)  # the tree's 2-cut (not the person's halves)
    cuts = {2: cut_2, 3: ours, 6: blocks[6]}
    humans = [blocks[2], blocks[3], blocks[3], blocks[6]]
    scores = score_mesh(mesh, humans, ["a", "b", "c", "d"], {None: ours}, [None] * 4, cuts=cuts)
    groups = scores["tree_by_count"]
    assert list(groups) == ["1-2 fewer", "the same", "3+ more"]
    assert groups["the same"]["share"] == pytest.approx(0.5)
    assert groups["the same"]["RI_sum"] == pytest.approx(0.0)
    assert groups["1-2 fewer"]["RI_sum"] == pytest.approx(rand_index_error(cut_2, blocks[2]) / 4)
    assert groups["1-2 fewer"]["RI_sum"] > 0
    assert sum(g["RI_sum"] for g in groups.values()) == pytest.approx(scores["tree"]["RI"])


def test_the_summary_weighs_every_mesh_alike_and_the_contributions_add_up():
    rows = [
        {"tree_by_count": {"the same": {"share": 1.0, "RI_sum": 0.1}}},
        {
            "tree_by_count": {
                "the same": {"share": 0.5, "RI_sum": 0.05},
                "3+ more": {"share": 0.5, "RI_sum": 0.15},
            }
        },
    ]
    out = _tree_by_count(rows)
    assert out["the same"]["share"] == pytest.approx(0.75)
    assert out["the same"]["contribution"] == pytest.approx(0.075)
    assert out["the same"]["RI"] == pytest.approx(0.1)
    assert out["3+ more"]["RI"] == pytest.approx(0.3)  # 0.15 of a half
    assert sum(g["contribution"] for g in out.values()) == pytest.approx((0.1 + 0.2) / 2)
    table = tree_by_count_table({"overall": {"tree_by_count": out}})
    assert "| the same | 75 % | 0.100 | 0.075 |" in table
    assert "| 3+ more | 25 % | 0.300 | 0.075 |" in table


def test_a_benchmark_with_a_merge_tree_writes_the_figure_and_its_groups(tmp_path):
    import csv

    from meshseg.evaluation.benchmark import run_benchmark
    from meshseg.io.segfile import seg_text

    from shapes import body_with_limbs

    body, gt = body_with_limbs(4, target_faces=400)
    off = tmp_path / "psb" / "off"
    off.mkdir(parents=True)
    body.export(off / "1.off")
    folder = tmp_path / "psb" / "seg" / "Benchmark" / "1"
    folder.mkdir(parents=True)
    coarse = gt.copy()
    coarse[coarse == 4] = 0  # a person with one part fewer
    for j, labels in enumerate([gt, coarse, np.zeros_like(gt)]):
        (folder / f"1_{j}.seg").write_text(seg_text(labels))
    config = {
        "seed": 0,
        "stages": [
            "distance",
            "affinity",
            {"embed": {"k": 10}},
            "seed",
            "kmeans",
            {"merge": {"k": "auto", "thickness": 6.0, "cut": 3.0, "threshold": 4.0}},
        ],
    }
    result = run_benchmark(tmp_path / "psb", config, tmp_path / "out", k_from="auto")
    row = result.rows[0]
    assert row["tree"] and row["tree_by_count"]
    assert sum(g["share"] for g in row["tree_by_count"].values()) == pytest.approx(1.0)
    assert sum(g["RI_sum"] for g in row["tree_by_count"].values()) == pytest.approx(
        row["tree"]["RI"]
    )
    with (tmp_path / "out" / "per_mesh.csv").open(newline="") as handle:
        (line,) = list(csv.DictReader(handle))
    assert float(line["tree_RI"]) == pytest.approx(row["tree"]["RI"])
    text = (tmp_path / "out" / "summary.md").read_text()
    assert "| person's count against ours | share of people | 1-RI | contribution |" in text
    overall = result.summary["overall"]["tree_by_count"]
    assert sum(g["contribution"] for g in overall.values()) == pytest.approx(
        result.summary["overall"]["tree"]["RI"]
    )
