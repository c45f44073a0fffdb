"""Quality against speed: the working mesh size and the eigensolver's tolerance, cross-validated.

Each point of the curve is one benchmark run of the default config on the 152
meshes (``psb`` and ``psb-extra``, automatic segment count, ``--jobs 2``) with
``simplify.target_faces`` (the working mesh size) and ``embed.tol`` (ARPACK's
relative tolerance) overridden::

    meshseg benchmark $D/psb $D/psb-extra -c default --k-from auto --jobs 2 \\
        --set simplify.target_faces=N --set embed.tol=T -o DIR/facesN-tolT

Printed per point: 1-RI on fold A, fold B and all 152 (fold A holds the lower
half of each category's ids, as in the benchmark's summary), the mean segment
count, the mean per-mesh difference to the default point with its standard
error, how many meshes score differently from the default point, the
segmentation's seconds per mesh and those of ``distance`` plus ``embed``
(inside the workers, as the benchmark's per_mesh.csv records them), both as a
ratio to the default point's (the mean of its run and of its repeat,
``DIR/faces4000-tol1e-06-repeat``, when there is one), and the machine's 1-minute load at the run's
start and end (the machine is shared: compare times within one load).

Then 2-fold cross-validation: each fold in turn is the training fold; the rule
picks the fastest point (segmentation seconds/mesh) whose training-fold 1-RI
is within ``--margin`` (0.001) of the best training-fold 1-RI, and the pick is
scored on the other fold. The held-out 1-RI is the mean of the two.

    MESHSEG_DATA=/work/shared/data .venv/bin/python bench/speed_curve.py -o DIR
    .venv/bin/python bench/speed_curve.py --from DIR

The first runs the points whose ``DIR/<name>/per_mesh.csv`` is missing (about
2-4 minutes each on 2 cores), then prints; the second only reads.

The runs' times share the machine with whatever else runs then. ``--paired M``
adds times that do not: in this one process, M benchmark meshes (spread over
the categories) are segmented at every point in turn, ``--rounds`` times in a
rotating order, and each point's time is divided by the default's on the same
mesh in the same round; printed are the medians of those ratios, saved as
``DIR/paired.md`` (read back by later ``--from DIR``), and the CV rule then
ranks speed by them::

    MESHSEG_DATA=/work/shared/data .venv/bin/python bench/speed_curve.py --from DIR --paired 8
"""

from __future__ import annotations

import argparse
import csv
import os
import re
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

#: The shipped default's working size and tolerance.
DEFAULT_FACES = 4000
DEFAULT_TOL = 1e-6


@dataclass(frozen=True)
class Point:
    """One configuration of the curve."""

    faces: int
    tol: float

    @property
    def name(self) -> str:
        return f"faces{self.faces}-tol{self.tol:g}"

    @property
    def overrides(self) -> list[str]:
        return [f"simplify.target_faces={self.faces}", f"embed.tol={self.tol:g}"]


#: Sizes at the default tolerance, tolerances at the default size, and one mix.
POINTS = (
    *(Point(n, DEFAULT_TOL) for n in (2000, 3000, 4000, 6000)),
    *(Point(DEFAULT_FACES, t) for t in (1e-4, 1e-3, 1e-2, 1e-1)),
    Point(3000, 1e-2),
)


@dataclass
class Run:
    """One point's benchmark output, per mesh."""

    point: Point
    rows: list[dict[str, str]]
    load: tuple[float | None, float | None]
    #: a second run of the same point (``DIR/<name>-repeat``): shown, not chosen
    repeat: bool = False


def fold_of(rows: list[dict[str, str]]) -> dict[str, str]:
    """``{id: 'A' | 'B'}``: fold A is the lower half of each category's ids."""
    by_category: dict[str, list[int]] = {}
    for row in rows:
        by_category.setdefault(row["category"], []).append(int(row["id"]))
    folds = {}
    for ids in by_category.values():
        ids.sort()
        half = len(ids) // 2
        for i, mesh_id in enumerate(ids):
            folds[str(mesh_id)] = "A" if i < half else "B"
    return folds


def mean(values: list[float]) -> float:
    return sum(values) / len(values) if values else float("nan")


def score(run: Run, fold: str | None = None) -> float:
    """Mean 1 - Rand index over the fold's meshes (all when ``fold`` is None)."""
    folds = fold_of(run.rows)
    return mean([float(r["RI"]) for r in run.rows if fold is None or folds[r["id"]] == fold])


def column_mean(run: Run, *columns: str) -> float:
    return mean([sum(float(r[c] or 0.0) for c in columns) for r in run.rows])


def paired_difference(run: Run, base: Run) -> tuple[float, float]:
    """Mean per-mesh 1-RI difference ``run - base`` and its standard error."""
    ri = {r["id"]: float(r["RI"]) for r in base.rows}
    diffs = [float(r["RI"]) - ri[r["id"]] for r in run.rows if r["id"] in ri]
    if len(diffs) < 2:
        return mean(diffs), float("nan")
    return mean(diffs), statistics.stdev(diffs) / len(diffs) ** 0.5


def read_loads(directory: Path) -> dict[str, list[float]]:
    """The 1-minute load averages the runner logged for each point (start, end)."""
    loads: dict[str, list[float]] = {}
    log = directory / "load.log"
    if not log.exists():
        return loads
    for line in log.read_text().splitlines():
        match = re.match(r"(\S+) (start|end) .*load average: ([\d.]+)", line)
        if match:
            loads.setdefault(match.group(1), []).append(float(match.group(3)))
    return loads


def read_run(
    directory: Path, point: Point, loads: dict[str, list[float]], repeat: bool = False
) -> Run | None:
    """The point's run under ``directory`` (its repeat with ``repeat``), None if absent."""
    name = point.name + ("-repeat" if repeat else "")
    path = directory / name / "per_mesh.csv"
    if not path.exists():
        return None
    with path.open(newline="") as handle:
        rows = [r for r in csv.DictReader(handle) if r["status"] == "ok"]
    logged = loads.get(name, [])
    start = logged[0] if logged else None
    end = logged[1] if len(logged) > 1 else None
    return Run(point, rows, (start, end), repeat)


def run_point(directory: Path, point: Point, data: Path, jobs: int) -> None:
    """Run the benchmark for one point, logging the load before and after."""
    out = directory / point.name
    command = [
        str(Path(sys.executable).with_name("meshseg")),
        "benchmark",
        str(data / "psb"),
        str(data / "psb-extra"),
        "-c",
        "default",
        "--k-from",
        "auto",
        "--jobs",
        str(jobs),
        *(a for o in point.overrides for a in ("--set", o)),
        "-o",
        str(out),
    ]
    log = directory / "load.log"

    def note(what: str) -> None:
        uptime = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
        with log.open("a") as handle:
            handle.write(f"{point.name} {what} {time.strftime('%H:%M:%S')} {uptime}\n")

    note("start")
    print("running:", " ".join(command), file=sys.stderr)
    with (directory / f"{point.name}.log").open("w") as handle:
        subprocess.run(command, check=True, stdout=handle, stderr=subprocess.STDOUT)
    note("end")


def choose(
    runs: list[Run], train: str, margin: float, speed: dict[Point, float] | None = None
) -> Run:
    """The fastest run within ``margin`` of the best 1-RI on the training fold.

    Fastest by ``speed`` (the paired time ratios) when given, else by the runs'
    own seconds per mesh.
    """
    best = min(score(r, train) for r in runs)
    near = [r for r in runs if score(r, train) <= best + margin]
    if speed is not None:
        return min(near, key=lambda r: speed[r.point])
    return min(near, key=lambda r: column_mean(r, "seconds"))


def fmt_load(load: tuple[float | None, float | None]) -> str:
    return " / ".join("?" if v is None else f"{v:.1f}" for v in load)


def report(shown: list[Run], margin: float, speed: dict[Point, float] | None = None) -> str:
    """The curve's table and the cross-validated choice, as Markdown."""
    runs = [r for r in shown if not r.repeat]
    default = next((r for r in runs if r.point == Point(DEFAULT_FACES, DEFAULT_TOL)), runs[0])
    # the default's time: the mean of its run and its repeat (when there is one)
    bases = [r for r in shown if r.point == default.point]
    base_seg = mean([column_mean(r, "seconds") for r in bases])
    base_de = mean([column_mean(r, "seconds_distance", "seconds_embed") for r in bases])
    base_ri = {row["id"]: row["RI"] for row in default.rows}
    lines = [
        "| working faces | embed.tol | fold A 1-RI | fold B 1-RI | all 1-RI | segments "
        "| minus default (± s.e.) | meshes changed | s/mesh | x default "
        "| distance+embed s/mesh | x default | load start / end |",
        "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: "
        "| ---: |",
    ]
    for r in sorted(shown, key=lambda r: (r.point.faces, -r.point.tol, r.repeat)):
        seg = column_mean(r, "seconds")
        changed = sum(row["RI"] != base_ri.get(row["id"]) for row in r.rows)
        delta, se = paired_difference(r, default)
        de = column_mean(r, "seconds_distance", "seconds_embed")
        mark = " (default)" if r is default else " (repeat)" if r.repeat else ""
        lines.append(
            f"| {r.point.faces}{mark} | {r.point.tol:g} | {score(r, 'A'):.4f} "
            f"| {score(r, 'B'):.4f} | {score(r):.4f} | {column_mean(r, 'segments'):.2f} "
            f"| {delta:+.4f} ± {se:.4f} | {changed} | {seg:.2f} | {seg / base_seg:.2f} "
            f"| {de:.2f} | {de / base_de:.2f} "
            f"| {fmt_load(r.load)} |"
        )
    lines += [
        "",
        f"Rule: on the training fold, the fastest point "
        f"({'paired time ratio' if speed else 's/mesh of its run'}) within {margin} of "
        "the best 1-RI.",
        "",
        "| training fold | best there | chosen | its training 1-RI | held-out fold "
        "| held-out 1-RI | default's held-out 1-RI |",
        "| --- | --- | --- | ---: | --- | ---: | ---: |",
    ]
    held = []
    for train, test in (("A", "B"), ("B", "A")):
        best = min(runs, key=lambda r: score(r, train))
        pick = choose(runs, train, margin, speed)
        held.append(score(pick, test))
        lines.append(
            f"| {train} | {best.point.name} | {pick.point.name} | {score(pick, train):.4f} "
            f"| {test} | {score(pick, test):.4f} | {score(default, test):.4f} |"
        )
    lines += [
        "",
        f"Held-out 1-RI of the rule: {mean(held):.4f} "
        f"(the default's, both folds: {score(default):.4f}).",
    ]
    return "\n".join(lines)


def _load_average() -> str:
    """The machine's 1-minute load average, as ``uptime`` prints it."""
    uptime = subprocess.run(["uptime"], capture_output=True, text=True).stdout
    return uptime.split("load average:")[-1].split(",")[0].strip()


def paired_ratios(data: Path, meshes: int, rounds: int) -> tuple[str, dict[Point, float]]:
    """Each point's time over the default's, same mesh and round, in this process.

    Returns the Markdown table and each point's median segmentation ratio.
    """
    from meshseg.api import segment
    from meshseg.evaluation.dataset import scan_dataset
    from meshseg.io.meshes import load_mesh

    entries = scan_dataset([data / "psb", data / "psb-extra"]).meshes
    step = max(1, len(entries) // meshes)
    chosen = entries[step // 2 :: step][:meshes]
    default = Point(DEFAULT_FACES, DEFAULT_TOL)
    parts = ("segmentation", "distance+embed", "embed")
    ratios: dict[str, dict[Point, list[float]]] = {k: {p: [] for p in POINTS} for k in parts}
    seconds: dict[str, list[float]] = {k: [] for k in parts}  # the default's, for scale
    load = _load_average()
    for entry in chosen:
        mesh = load_mesh(entry.off)
        for round_ in range(rounds):
            times = {}
            shift = (round_ * 3 + entry.id) % len(POINTS)
            for point in POINTS[shift:] + POINTS[:shift]:
                overrides = {
                    "simplify.target_faces": point.faces,
                    "embed.tol": point.tol,
                }
                report = segment(mesh.copy(), overrides=overrides).report
                by_stage: dict[str, float] = {}
                for record in report["stages"]:
                    name = str(record["stage"])
                    by_stage[name] = by_stage.get(name, 0.0) + float(record["seconds"])
                times[point] = {
                    "segmentation": float(report["seconds"]),
                    "distance+embed": by_stage.get("distance", 0.0) + by_stage.get("embed", 0.0),
                    "embed": by_stage.get("embed", 0.0),
                }
            for part in parts:
                seconds[part].append(times[default][part])
                for point in POINTS:
                    ratios[part][point].append(times[point][part] / times[default][part])
    lines = [
        f"Paired in one process: {len(chosen)} meshes (ids "
        f"{', '.join(str(e.id) for e in chosen)}) x {rounds} rounds; 1-minute load "
        f"{load} at the start, {_load_average()} at the end; the default's median "
        + ", ".join(f"{k} {statistics.median(v):.2f} s" for k, v in seconds.items()),
        "",
        "| working faces | embed.tol | " + " | ".join(f"{k} x default" for k in parts) + " |",
        "| ---: | ---: | ---: | ---: | ---: |",
    ]
    for point in sorted(POINTS, key=lambda p: (p.faces, -p.tol)):
        cells = " | ".join(f"{statistics.median(ratios[k][point]):.3f}" for k in parts)
        lines.append(f"| {point.faces} | {point.tol:g} | {cells} |")
    return "\n".join(lines), {p: statistics.median(ratios["segmentation"][p]) for p in POINTS}


def read_paired(text: str) -> dict[Point, float]:
    """The segmentation ratios of a saved paired table (``DIR/paired.md``)."""
    speed = {}
    for match in re.finditer(r"^\| (\d+) \| ([\d.e+-]+) \| ([\d.]+) \|", text, re.M):
        speed[Point(int(match.group(1)), float(match.group(2)))] = float(match.group(3))
    return speed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("-o", "--out", type=Path, help="run the missing points into DIR")
    where.add_argument("--from", dest="source", type=Path, help="only read DIR's runs")
    parser.add_argument("--margin", type=float, default=0.001, help="CV rule's 1-RI margin")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument(
        "--paired", type=int, default=0, metavar="M", help="paired timing on M meshes"
    )
    parser.add_argument("--rounds", type=int, default=2, help="rounds of the paired timing")
    args = parser.parse_args(argv)
    directory = args.out or args.source
    data = os.environ.get("MESHSEG_DATA")
    if (args.out or args.paired) and not data:
        parser.error("set MESHSEG_DATA to the folder holding psb and psb-extra")
    if args.out:
        directory.mkdir(parents=True, exist_ok=True)
        for point in POINTS:
            if not (directory / point.name / "per_mesh.csv").exists():
                run_point(directory, point, Path(data), args.jobs)
    loads = read_loads(directory)
    runs = [
        r
        for p in POINTS
        for repeat in (False, True)
        if (r := read_run(directory, p, loads, repeat)) is not None
    ]
    if not runs:
        print(
            f"speed_curve: no runs under {directory} (expected e.g. "
            f"{directory / POINTS[0].name / 'per_mesh.csv'})",
            file=sys.stderr,
        )
        return 1
    paired, speed = "", None
    saved = directory / "paired.md"
    if args.paired:
        paired, speed = paired_ratios(Path(data), args.paired, args.rounds)
        saved.write_text(paired + "\n")
    elif saved.exists():
        paired = saved.read_text().rstrip("\n")
        speed = read_paired(paired)
        if not all(r.point in speed for r in runs):
            speed = None  # an older paired table: rank by the runs' own times
    print(report(runs, args.margin, speed))
    if paired:
        print()
        print(paired)
    return 0


if __name__ == "__main__":
    sys.exit(main())
