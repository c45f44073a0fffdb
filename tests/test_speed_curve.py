"""The helpers of bench/speed_curve.py: folds, the CV rule, reading runs and paired tables."""

from __future__ import annotations

import csv
from pathlib import Path

from bench_scripts import load_bench

bench = load_bench("speed_curve")
FIELDS = [
    "id",
    "category",
    "status",
    "RI",
    "segments",
    "seconds",
    "seconds_distance",
    "seconds_embed",
]


def write_run(directory: Path, point, ri: dict[int, float], seconds: float) -> None:
    out = directory / point.name
    out.mkdir(parents=True)
    with (out / "per_mesh.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, FIELDS)
        writer.writeheader()
        for mesh_id, value in ri.items():
            category = "Cup" if mesh_id < 10 else "Ant"
            writer.writerow(
                {
                    "id": mesh_id,
                    "category": category,
                    "status": "ok",
                    "RI": value,
                    "segments": 3,
                    "seconds": seconds,
                    "seconds_distance": seconds / 4,
                    "seconds_embed": seconds / 4,
                }
            )


def test_fold_a_is_the_lower_half_of_each_category() -> None:
    rows = [{"id": str(i), "category": "Cup" if i < 10 else "Ant"} for i in (3, 1, 2, 4, 11, 12)]
    assert bench.fold_of(rows) == {"1": "A", "2": "A", "3": "B", "4": "B", "11": "A", "12": "B"}


def test_overrides_write_the_tolerance_as_a_decimal() -> None:
    # "1e-4" would reach the config as a string
    assert bench.Point(3000, 1e-4).overrides == ["simplify.target_faces=3000", "embed.tol=0.0001"]
    assert bench.Point(4000, 1e-6).name == "faces4000-tol1e-06"


def test_each_fold_chooses_the_fastest_point_near_its_best(tmp_path: Path) -> None:
    default, small, loose = bench.Point(4000, 1e-6), bench.Point(2000, 1e-6), bench.Point(4000, 0.1)
    # ids 1, 11 are fold A; 2, 12 fold B
    write_run(tmp_path, default, {1: 0.100, 2: 0.100, 11: 0.100, 12: 0.100}, 2.0)
    write_run(tmp_path, small, {1: 0.1005, 2: 0.130, 11: 0.1005, 12: 0.130}, 1.0)
    write_run(tmp_path, loose, {1: 0.120, 2: 0.1008, 11: 0.120, 12: 0.1008}, 1.5)
    runs = [bench.read_run(tmp_path, p, {}) for p in (default, small, loose)]
    assert bench.choose(runs, "A", 0.001).point == small
    assert bench.choose(runs, "B", 0.001).point == loose
    assert bench.choose(runs, "B", 0.0005).point == default
    # the paired ratios, when given, decide which is fastest
    assert bench.choose(runs, "A", 0.001, {default: 0.5, small: 1.0, loose: 1.0}).point == default
    text = bench.report(runs, 0.001)
    assert "| 2000 | 1e-06 | 0.1005 | 0.1300 |" in text
    assert "Held-out 1-RI of the rule: 0.1250" in text  # small on B 0.130, loose on A 0.120


def test_a_saved_paired_table_reads_back() -> None:
    text = "| ---: | ---: |\n| 2000 | 1e-06 | 0.24 | 0.16 |\n| 4000 | 0.0001 | 1.25 | 1.31 |"
    assert bench.read_paired(text) == {bench.Point(2000, 1e-6): 0.24, bench.Point(4000, 1e-4): 1.25}
