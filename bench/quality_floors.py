"""Measure the quality figures the tests hold the default config to, and write them.

    MESHSEG_DATA=../shared/data python bench/quality_floors.py [--write] [--jobs 2]

Runs the shipped ``default`` config with automatic k on the 152 shared benchmark
meshes (``psb/`` and ``psb-extra/``) and with k from the model on the 38 of ``psb/``,
prints the figures beside the committed ones in ``tests/quality_floors.json``, and with
``--write`` replaces that file. Only do that when the figures change on purpose (a new
default, chosen by cross-validation); ``tests/test_quality.py`` fails when a run scores
more than the file's ``slack`` above them.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

import meshseg.evaluation.benchmark as bm
from meshseg.io.atomic import write_text_atomic

FLOORS = Path(__file__).resolve().parents[1] / "tests" / "quality_floors.json"


def measure(data: Path, jobs: int) -> dict:
    """The figures: overall 1-RI, segments, worst category and each person's count."""
    with tempfile.TemporaryDirectory() as out:
        auto = bm.run_benchmark(
            [data / "psb", data / "psb-extra"], "default", Path(out) / "auto", "auto", jobs
        )
        model = bm.run_benchmark(data / "psb", "default", Path(out) / "model", "model", jobs)
    overall = auto.summary["overall"]
    categories = auto.summary["categories"]
    worst = max(categories, key=lambda c: categories[c]["meshseg"]["RI"])
    return {
        "auto_152": {
            "RI": round(overall["meshseg"]["RI"], 4),
            "segments": round(overall["segments"], 2),
            "human_segments": round(overall["human_segments"], 2),
            "each_persons_count_RI": round(overall["tree"]["RI"], 4),
            "worst_category": worst,
            "worst_category_RI": round(categories[worst]["meshseg"]["RI"], 4),
        },
        "model_38": {"RI": round(model.summary["overall"]["meshseg"]["RI"], 4)},
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--write", action="store_true", help=f"replace {FLOORS.name}")
    args = parser.parse_args(argv)
    data = os.environ.get("MESHSEG_DATA")
    if not data:
        sys.exit("set MESHSEG_DATA to the folder holding psb/ and psb-extra/")
    figures = measure(Path(data), args.jobs)
    committed = json.loads(FLOORS.read_text()) if FLOORS.is_file() else {}
    for group, values in figures.items():
        for key, value in values.items():
            old = committed.get(group, {}).get(key)
            print(f"{group:9} {key:24} {value!s:>10}  (committed {old})")
    if args.write:
        limits = committed.get("limits", {"slack": 0.01, "worst_category_RI": 0.25})
        write_text_atomic(FLOORS, json.dumps({**figures, "limits": limits}, indent=2) + "\n")
        print(f"wrote {FLOORS}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
