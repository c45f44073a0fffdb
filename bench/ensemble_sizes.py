"""The default's ensemble over working sizes: how many members, which sizes, cross-validated.

One benchmark run per working size and mode (the default config with that size alone,
``--set simplify.target_faces=N``, which runs N as a single member)::

    meshseg benchmark $D/psb $D/psb-extra -c default --k-from auto --jobs 2 \\
        --set simplify.target_faces=N -o DIR/fN-auto

Then, from the runs' labels (``seg/<id>.seg``) and scores (``per_mesh.csv``), without
segmenting again: for every band of sizes and every member count m, the mean 1-RI over all
m-member subsets of the band of the medoid ensemble (per mesh, the member with the least total
1-RI to the other members, scored as that member's run scored), on fold A, fold B and all 152
(fold A: the lower half of each category's ids). Finally 2-fold cross-validation of the band
and m: each fold picks, among the choices whose members cost at most ``--budget`` seconds of
segmentation per mesh in all, the one with the lowest training-fold mean in both modes
together, scored on the other fold.

    MESHSEG_DATA=/work/shared/data .venv/bin/python bench/ensemble_sizes.py -o DIR
    .venv/bin/python bench/ensemble_sizes.py --from DIR --set 3000,2800,3200

The first runs every size and mode whose ``DIR/fN-MODE/per_mesh.csv`` is missing (about 40 s
each on 2 cores), then prints; the second only reads, and ``--set`` adds one member set's
own figures.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import os
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from meshseg.algorithms.medoid import medoid
from meshseg.evaluation.dataset import fold_of
from meshseg.io.segfile import read_seg

#: The sizes run by default, in three bands.
BANDS = {
    "2000-2600": (2000, 2100, 2200, 2300, 2400, 2600),
    "2800-3200": (2800, 2900, 3000, 3100, 3200),
    "3500-4300": (3500, 3700, 4000, 4300),
}
MODES = ("auto", "model")


@dataclass
class Run:
    """One benchmark run at one working size: scores, folds and labels (read when asked)."""

    directory: Path
    ri: dict[int, float]
    fold: dict[int, str]
    seconds: float
    _labels: dict[int, np.ndarray] = field(default_factory=dict, repr=False)

    def labels(self, mesh_id: int) -> np.ndarray:
        if mesh_id not in self._labels:
            self._labels[mesh_id] = read_seg(self.directory / "seg" / f"{mesh_id}.seg")
        return self._labels[mesh_id]


def folds_of(rows: list[dict[str, str]]) -> dict[int, str]:
    """Fold of every mesh (:func:`meshseg.evaluation.dataset.fold_of`, per category)."""
    by_category: dict[str, list[int]] = {}
    for row in rows:
        by_category.setdefault(row["category"], []).append(int(row["id"]))
    return {i: fold_of(i, ids) for ids in by_category.values() for i in ids}


def read_run(directory: Path) -> Run:
    """A run's per-mesh 1-RI (meshes that failed are left out) and seconds per mesh."""
    with (directory / "per_mesh.csv").open(newline="") as handle:
        rows = [row for row in csv.DictReader(handle) if row["status"] == "ok"]
    if not rows:
        raise SystemExit(f"{directory}/per_mesh.csv: no mesh scored; run the benchmark again")
    seconds = float(np.mean([float(row["seconds"]) for row in rows]))
    ri = {int(row["id"]): float(row["RI"]) for row in rows}
    return Run(directory, ri, folds_of(rows), seconds)


class Ensembles:
    """Medoid ensembles of runs, with every pair's disagreement computed once."""

    def __init__(self, runs: dict[int, Run]) -> None:
        self.runs = runs
        first = next(iter(runs.values()))
        self.ids = sorted(set.intersection(*(set(r.ri) for r in runs.values())))
        self.fold = first.fold
        self._pairs: dict[tuple[int, int, int], float] = {}

    def _pair(self, a: int, b: int, mesh_id: int) -> float:
        key = (min(a, b), max(a, b), mesh_id)
        if key not in self._pairs:
            la, lb = self.runs[a].labels(mesh_id), self.runs[b].labels(mesh_id)
            self._pairs[key] = float(medoid([la, lb])[1][0, 1])
        return self._pairs[key]

    def scores(self, sizes: tuple[int, ...]) -> dict[int, float]:
        """Per mesh, the 1-RI of the medoid member among ``sizes`` (the first wins a tie)."""
        out = {}
        for mesh_id in self.ids:
            totals = [sum(self._pair(a, b, mesh_id) for b in sizes if b != a) for a in sizes]
            out[mesh_id] = self.runs[sizes[int(np.argmin(totals))]].ri[mesh_id]
        return out

    def folds(self, scores: dict[int, float]) -> tuple[float, float, float]:
        """Mean 1-RI on fold A, fold B and all meshes."""
        a = [v for i, v in scores.items() if self.fold[i] == "A"]
        b = [v for i, v in scores.items() if self.fold[i] == "B"]
        return float(np.mean(a)), float(np.mean(b)), float(np.mean(list(scores.values())))

    def band(self, sizes: tuple[int, ...], members: int) -> tuple[float, float, float, int]:
        """Mean (fold A, fold B, all) over every ``members``-subset of ``sizes``, and how many."""
        rows = [self.folds(self.scores(s)) for s in itertools.combinations(sizes, members)]
        a, b, c = (float(np.mean(col)) for col in zip(*rows, strict=True))
        return a, b, c, len(rows)


def run_size(directory: Path, faces: int, mode: str, data: Path, jobs: int) -> None:
    """One benchmark run of the default config at ``faces`` working faces alone."""
    out = directory / f"f{faces}-{mode}"
    command = [
        str(Path(sys.executable).with_name("meshseg")),
        "benchmark",
        str(data / "psb"),
        str(data / "psb-extra"),
        "-c",
        "default",
        "--k-from",
        mode,
        "--jobs",
        str(jobs),
        "--set",
        f"simplify.target_faces={faces}",
        "-o",
        str(out),
    ]
    print("running", " ".join(command[1:]), flush=True)
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL)


def choose(
    table: dict[tuple[str, str, int], tuple[float, float, float, int]],
    cost: dict[tuple[str, int], float],
    budget: float,
    train: str,
) -> tuple[str, int] | None:
    """The (band, members) with the lowest training-fold mean over both modes, within budget."""
    index = 0 if train == "A" else 1
    options = sorted({(band, m) for band, _, m in table if cost[(band, m)] <= budget})
    if not options:
        return None
    return min(options, key=lambda o: sum(table[(o[0], mode, o[1])][index] for mode in MODES) / 2)


def report(
    runs: dict[str, dict[int, Run]],
    bands: dict[str, tuple[int, ...]],
    members: tuple[int, ...],
    budget: float,
    chosen_set: tuple[int, ...] | None,
) -> str:
    """The tables: each size alone, each band by member count, the CV choice, one set."""
    lines = ["| working faces | " + " | ".join(f"{m} A | {m} B | {m} all" for m in MODES)]
    lines.append("| ---: |" + " ---: |" * (3 * len(MODES)) + " ---: |")
    lines[0] += " | seconds/mesh (auto) |"
    ensembles = {mode: Ensembles(runs[mode]) for mode in MODES}
    for faces in sorted(runs["auto"]):
        cells = []
        for mode in MODES:
            e = ensembles[mode]
            cells += [f"{v:.4f}" for v in e.folds({i: e.runs[faces].ri[i] for i in e.ids})]
        lines.append(
            f"| {faces} | " + " | ".join(cells) + f" | {runs['auto'][faces].seconds:.2f} |"
        )
    lines += [
        "",
        "| band | members | sets | " + " | ".join(f"{m} A | {m} B | {m} all" for m in MODES),
    ]
    lines.append("| --- | ---: | ---: |" + " ---: |" * (3 * len(MODES)) + " ---: |")
    lines[-2] += " | seconds/mesh (auto, all members) |"
    table: dict[tuple[str, str, int], tuple[float, float, float, int]] = {}
    cost: dict[tuple[str, int], float] = {}
    for name, sizes in bands.items():
        sizes = tuple(s for s in sizes if s in runs["auto"] and s in runs["model"])
        for m in members:
            if m > len(sizes):
                continue
            cells = []
            for mode in MODES:
                table[(name, mode, m)] = ensembles[mode].band(sizes, m)
                cells += [f"{v:.4f}" for v in table[(name, mode, m)][:3]]
            cost[(name, m)] = m * float(np.mean([runs["auto"][s].seconds for s in sizes]))
            count = table[(name, "auto", m)][3]
            lines.append(
                f"| {name} | {m} | {count} | " + " | ".join(cells) + f" | {cost[(name, m)]:.2f} |"
            )
    lines += ["", f"Cross-validation (members within {budget:.2f} s/mesh):", ""]
    for train, test in (("A", "B"), ("B", "A")):
        pick = choose(table, cost, budget, train)
        if pick is None:
            lines.append(f"- trained on {train}: no choice within the budget")
            continue
        index = 1 if test == "B" else 0
        held = ", ".join(f"{mode} {table[(pick[0], mode, pick[1])][index]:.4f}" for mode in MODES)
        lines.append(
            f"- trained on {train}: band {pick[0]}, {pick[1]} members; held out on {test}: {held}"
        )
    if chosen_set:
        lines += ["", f"The set {', '.join(map(str, chosen_set))}:", ""]
        for mode in MODES:
            a, b, c = ensembles[mode].folds(ensembles[mode].scores(chosen_set))
            lines.append(f"- {mode}: fold A {a:.4f}, fold B {b:.4f}, all {c:.4f}")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("-o", "--out", type=Path, help="run the missing sizes here, then print")
    where.add_argument("--from", dest="source", type=Path, help="only read the runs in DIR")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--members", default="1,3,5", help="member counts (default 1,3,5)")
    parser.add_argument(
        "--budget", type=float, default=1.2, help="most seconds of segmentation per mesh"
    )
    parser.add_argument(
        "--set", dest="members_set", help="one member set to report, e.g. 3000,2800,3200"
    )
    args = parser.parse_args(argv)
    directory = args.out or args.source
    sizes = sorted({s for band in BANDS.values() for s in band})
    if args.out is not None:
        data = os.environ.get("MESHSEG_DATA")
        if not data or not (Path(data) / "psb").is_dir():
            raise SystemExit(
                "set MESHSEG_DATA to the shared data folder (with psb/ and psb-extra/)"
            )
        for mode in MODES:
            for faces in sizes:
                if not (directory / f"f{faces}-{mode}" / "per_mesh.csv").is_file():
                    run_size(directory, faces, mode, Path(data), args.jobs)
    runs: dict[str, dict[int, Run]] = {mode: {} for mode in MODES}
    for mode in MODES:
        for faces in sizes:
            run = directory / f"f{faces}-{mode}"
            if (run / "per_mesh.csv").is_file():
                runs[mode][faces] = read_run(run)
    if not runs["auto"] or not runs["model"]:
        raise SystemExit(f"{directory}: no runs (fN-auto, fN-model); run with -o first")
    members = tuple(int(m) for m in args.members.split(","))
    chosen = tuple(int(s) for s in args.members_set.split(",")) if args.members_set else None
    print(report(runs, BANDS, members, args.budget, chosen), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
