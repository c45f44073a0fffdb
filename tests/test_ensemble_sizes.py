"""bench/ensemble_sizes.py: medoid ensembles of benchmark runs, band tables and the CV choice."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from meshseg.io.segfile import write_seg

from bench_scripts import load_bench

bench = load_bench("ensemble_sizes")
#: mesh id -> category: two categories of two meshes, so fold A is ids 1 and 3
CATEGORIES = {1: "Cup", 2: "Cup", 3: "Ant", 4: "Ant"}
TRUTH = np.repeat(np.arange(3), 10)


def write_run(folder: Path, labels: dict[int, np.ndarray], ri: dict[int, float], seconds: float):
    (folder / "seg").mkdir(parents=True)
    with (folder / "per_mesh.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, ["id", "category", "status", "RI", "seconds"])
        writer.writeheader()
        for mesh_id, value in ri.items():
            writer.writerow(
                {
                    "id": mesh_id,
                    "category": CATEGORIES[mesh_id],
                    "status": "ok",
                    "RI": value,
                    "seconds": seconds,
                }
            )
            write_seg(folder / "seg" / f"{mesh_id}.seg", labels[mesh_id])


def moved(count: int) -> np.ndarray:
    labels = TRUTH.copy()
    labels[:count] = 2
    return labels


@pytest.fixture
def runs(tmp_path: Path):
    """Three sizes: 100 and 300 near each other on every mesh, 200 far off on mesh 2."""
    made = {}
    for size, shift, ri in ((100, 1, 0.05), (200, 2, 0.30), (300, 3, 0.10)):
        labels = {i: moved(shift) for i in CATEGORIES}
        labels[2] = moved(9) if size == 200 else moved(shift)
        scores = {i: ri + 0.01 * i for i in CATEGORIES}
        write_run(tmp_path / f"f{size}-auto", labels, scores, seconds=size / 1000)
        made[size] = bench.read_run(tmp_path / f"f{size}-auto")
    return made


def test_folds_are_the_lower_half_of_each_category(runs):
    assert runs[100].fold == {1: "A", 2: "B", 3: "A", 4: "B"}
    assert runs[300].seconds == pytest.approx(0.3)


def test_the_medoid_member_is_scored_as_its_run(runs):
    ensembles = bench.Ensembles(runs)
    scores = ensembles.scores((100, 200, 300))
    # mesh 2: 200 is far from both others, so 100 or 300 is kept (100 is nearer 300 than 200 is)
    assert scores[2] == pytest.approx(runs[100].ri[2]) or scores[2] == pytest.approx(
        runs[300].ri[2]
    )
    assert scores[2] != pytest.approx(runs[200].ri[2])
    # every mesh: the middle labelling (shift 2, size 200) is the medoid where nothing is off
    assert scores[1] == pytest.approx(runs[200].ri[1])
    a, _, every = ensembles.folds(scores)
    assert a == pytest.approx((scores[1] + scores[3]) / 2)
    assert every == pytest.approx(np.mean(list(scores.values())))
    single = ensembles.band((100, 200, 300), 1)
    assert single[3] == 3 and single[2] == pytest.approx(
        np.mean([np.mean(list(r.ri.values())) for r in runs.values()])
    )


def test_the_choice_respects_the_budget_and_trains_on_one_fold():
    table = {
        ("low", "auto", 1): (0.12, 0.10, 0.11, 3),
        ("low", "model", 1): (0.12, 0.10, 0.11, 3),
        ("low", "auto", 3): (0.10, 0.11, 0.105, 1),
        ("low", "model", 3): (0.10, 0.11, 0.105, 1),
    }
    cost = {("low", 1): 0.3, ("low", 3): 0.9}
    assert bench.choose(table, cost, 1.0, "A") == ("low", 3)
    assert bench.choose(table, cost, 1.0, "B") == ("low", 1)
    assert bench.choose(table, cost, 0.5, "A") == ("low", 1)  # three members cost too much
    assert bench.choose(table, cost, 0.1, "A") is None
