"""Benchmark ``meshseg segment`` end to end on large meshes: per-stage seconds and peak memory.

For each mesh, three configurations run in fresh processes, side by side:

``refine``
    the default config (simplify to 4000 faces, the dense spectral stages,
    nearest-centroid projection, min-cut refinement on the full mesh);
``no refine``
    the same with ``--set project.refine=none``;
``dense@work``
    the default config on the simplified working mesh itself (written to a
    file first), i.e. the dense path at the same working size: what the
    spectral core costs without the full-mesh work around it.

Each run is what ``meshseg segment`` does, from reading the file to the last
output written (the .seg, colored .ply and .json, atomically): read, every
stage, write, total; wall seconds and, in brackets, CPU seconds of the run's
process and its forked workers (other load on a shared machine disturbs
wall time, not CPU time). With ``--repeat`` every row is its best over the
repeats (load only ever adds time). Peak memory is the run process's high-water RSS
(VmHWM) and, separately, the largest forked worker's (their pages are
mostly shared with the run process, so they are not added).

Meshes: those given with ``--mesh``; otherwise, with ``MESHSEG_DATA`` set,
horse (97k faces), igea (269k) and the 800k-face armadillo from its
``meshes/`` folder (missing files are an error); without it, the synthetic
``body_with_limbs`` shape of ``tests/shapes.py`` at 100k and 400k faces.
The totals are checked against the targets: 800k faces under 10 s and
3 GB, 100k faces under 3 s.

    .venv/bin/python bench/bench_large.py
    MESHSEG_DATA=/work/shared/data .venv/bin/python bench/bench_large.py --repeat 3
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from meshseg.algorithms.decimation import simplify_mesh
from meshseg.api import resolve_config
from meshseg.io.meshes import load_mesh
from meshseg.outputs import package_versions, write_outputs
from meshseg.pipeline.runner import Pipeline, RunHooks
from meshseg.runtime import keep_freed_memory, prefer_small_pages, run_blas_threads

SHARED_MESHES = ("horse.ply", "igea.ply", "armadillo_subdiv2_800k.ply")
SYNTHETIC_FACES = (100_000, 400_000)
#: (faces, seconds, GB): a mesh of about ``faces`` faces should take at most this.
TARGETS = ((800_000, 10.0, 3.0), (100_000, 3.0, None))


def _cpu() -> float:
    """CPU seconds of this process and its waited-for children so far."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


class StageClock(RunHooks):
    """Records wall and CPU seconds of every stage.

    Per-component stages run interleaved (all of them on one component,
    then on the next), so only their CPU time together is known: it is put
    on the group's last stage, marked as a group total.
    """

    def __init__(self) -> None:
        self.rows: list[list] = []  # [stage, faces, wall, cpu or None, group total?]
        self._open: set[int] = set()
        self._group: list[int] = []
        self._group_cpu = 0.0

    def before_stage(self, index: int, stage, faces: int) -> None:
        if not self._open:
            self._group, self._group_cpu = [], _cpu()
        self._open.add(index)

    def after_stage(self, index: int, stage, faces: int, seconds: float) -> None:
        self._open.discard(index)
        self.rows.append([stage.name, faces, seconds, None, False])
        self._group.append(len(self.rows) - 1)
        if not self._open:
            self.rows[-1][3] = _cpu() - self._group_cpu
            self.rows[-1][4] = len(self._group) > 1


def _peak_rss_mb() -> float:
    """High-water resident set size of this process, MB."""
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def segment_run(mesh_path: Path, outdir: Path, config: str, overrides: list[str]) -> dict:
    """What ``meshseg segment`` does, timed: read, stages (one BLAS thread), write the outputs."""
    # the command line's memory settings: small pages for numpy, freed memory kept
    prefer_small_pages()
    keep_freed_memory()
    spec = resolve_config(config, overrides)
    pipeline = Pipeline.from_spec(spec)
    start, cpu0 = time.perf_counter(), _cpu()
    mesh = load_mesh(mesh_path)
    read = (time.perf_counter() - start, _cpu() - cpu0)
    clock = StageClock()
    with run_blas_threads(1):  # as meshseg segment does
        result = pipeline.run(mesh, hooks=clock)
    tick, cpu1 = time.perf_counter(), _cpu()
    report = dict(result.report, mesh=str(mesh_path), versions=package_versions())
    write_outputs(outdir, mesh_path.stem, mesh, result, report=report)
    end = time.perf_counter()
    return {
        "faces": len(mesh.faces),
        "k": result.k,
        "read": read,
        "stages": clock.rows,
        "write": (end - tick, _cpu() - cpu1),
        "total": (end - start, _cpu() - cpu0),
        "peak_mb": _peak_rss_mb(),
        "worker_peak_mb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0,
    }


def run_child(mesh_path: Path, config: str, overrides: list[str]) -> dict:
    """One :func:`segment_run` in a fresh interpreter (fresh memory high-water mark)."""
    with tempfile.TemporaryDirectory(prefix="bench_large_") as outdir:
        command = [sys.executable, __file__, "--child", str(mesh_path), "--outdir", outdir]
        command += ["-c", config] + [arg for o in overrides for arg in ("--set", o)]
        done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"run on {mesh_path} failed:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def best(runs: list[dict]) -> dict:
    """Best of several runs of one configuration, row by row.

    Other load on a shared machine only ever adds time, so each row (read,
    every stage, write, total) is the run with the smallest wall time for
    that row; peak memory is the largest seen.
    """
    out = dict(min(runs, key=lambda r: r["total"][0]))
    for key in ("read", "write", "total"):
        out[key] = min((r[key] for r in runs), key=lambda pair: pair[0])
    out["stages"] = [
        min((r["stages"][i] for r in runs), key=lambda row: row[2])
        for i in range(len(runs[0]["stages"]))
    ]
    out["peak_mb"] = max(r["peak_mb"] for r in runs)
    out["worker_peak_mb"] = max(r["worker_peak_mb"] for r in runs)
    return out


def meshes(workdir: Path, chosen: list[Path]) -> list[tuple[str, Path]]:
    """(name, path) of the meshes to run: ``chosen``, the shared ones, or synthetic ones."""
    if chosen:
        missing = [str(path) for path in chosen if not path.is_file()]
        if missing:
            raise SystemExit(f"no such mesh file: {', '.join(missing)}")
        return [(path.name, path) for path in chosen]
    data = os.environ.get("MESHSEG_DATA")
    if data:
        folder = Path(data) / "meshes"
        missing = [name for name in SHARED_MESHES if not (folder / name).is_file()]
        if missing:
            raise SystemExit(
                f"MESHSEG_DATA={data!r} is set but {', '.join(missing)} missing from {folder}; "
                "point it at the shared data folder or unset it for synthetic meshes"
            )
        return [(name, folder / name) for name in SHARED_MESHES]
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
    from shapes import body_with_limbs

    out = []
    for faces in SYNTHETIC_FACES:
        mesh, _ = body_with_limbs(4, faces)
        path = workdir / f"body_with_limbs_{faces // 1000}k.ply"
        path.write_bytes(mesh.export(file_type="ply"))
        out.append((path.name, path))
    return out


def working_mesh_file(path: Path, workdir: Path, target: int) -> Path:
    """The mesh at ``path`` simplified as the default config does, written beside the others."""
    working = simplify_mesh(load_mesh(path), target)
    out = workdir / f"{path.stem}_working{len(working.faces)}.ply"
    out.write_bytes(working.export(file_type="ply"))
    return out


def _cell(pair: tuple[float, float | None] | None, group: bool = False) -> str:
    if pair is None:
        return "-"
    cpu = "" if pair[1] is None else f"({pair[1]:5.2f}){'*' if group else ' '}"
    return f"{pair[0]:7.2f} {cpu:>9}"


def table(name: str, results: dict[str, dict]) -> str:
    """Rows read, stages, write, total, memory; one column per configuration."""
    stages: list[str] = []
    for result in results.values():
        for row in result["stages"]:
            if row[0] not in stages:
                stages.append(row[0])
    width = 17
    faces = next(iter(results.values()))["faces"]
    lines = [
        f"{name}: {faces} faces, k = " + ", ".join(f"{c} {r['k']}" for c, r in results.items()),
        "  " + f"{'seconds (cpu)':<12}" + "".join(f"{c:>{width}}" for c in results),
    ]

    def line(label: str, cells: list[str]) -> None:
        lines.append("  " + f"{label:<12}" + "".join(f"{c:>{width}}" for c in cells))

    line("read", [_cell(r["read"]) for r in results.values()])
    for stage in stages:
        cells = []
        for result in results.values():
            rows = [row for row in result["stages"] if row[0] == stage]
            if not rows:
                cells.append("-")
                continue
            # an ensemble runs a stage once per member: the members' seconds summed
            cpus = [row[3] for row in rows if row[3] is not None]
            total = (sum(row[2] for row in rows), sum(cpus) if cpus else None)
            cells.append(_cell(total, any(row[4] for row in rows)))
        line(stage, cells)
    line("write", [_cell(r["write"]) for r in results.values()])
    line("total", [_cell(r["total"]) for r in results.values()])
    line("peak MB", [f"{r['peak_mb']:7.0f}" for r in results.values()])
    line("worker MB", [f"{r['worker_peak_mb']:7.0f}" for r in results.values()])
    if any(row[4] for r in results.values() for row in r["stages"]):
        lines.append("  (x.xx* = CPU of the per-component stages above it together)")
    return "\n".join(lines)


def verdicts(
    results: dict[str, dict[str, dict]],
    column: str = "refine",
    targets: tuple[tuple[int, float, float | None], ...] = TARGETS,
    recorded: tuple[tuple[str, tuple[tuple[int, float, float], ...]], ...] = (),
) -> list[str]:
    """The totals of one column against ``targets`` (faces, seconds, GB or None).

    ``recorded`` adds, per label, earlier figures (faces, seconds, GB) beside each target.
    """
    out = []
    for name, by_config in results.items():
        run = by_config[column]
        for faces, seconds, gigabytes in targets:
            if abs(run["faces"] - faces) > 0.1 * faces:
                continue
            ok = run["total"][0] < seconds
            text = f"{name}: {run['total'][0]:.2f} s (target {seconds:g} s)"
            if gigabytes is not None:
                ok &= run["peak_mb"] < 1024 * gigabytes
                text += f", peak {run['peak_mb'] / 1024:.2f} GB (target {gigabytes:g} GB)"
            for label, figures in recorded:
                for size, before, peak in figures:
                    if abs(run["faces"] - size) <= 0.1 * size:
                        text += f"; {label}: {before:g} s, {peak:.2f} GB"
            out.append(("met:    " if ok else "MISSED: ") + text)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=1, help="best of this many runs each")
    parser.add_argument("-c", "--config", default="default", help="config to benchmark")
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--working-faces", type=int, default=4000, help="the config's target")
    parser.add_argument(
        "--mesh", type=Path, action="append", default=[], help="run this mesh file instead"
    )
    parser.add_argument("--child", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--outdir", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child is not None:
        print(json.dumps(segment_run(args.child, args.outdir, args.config, args.overrides)))
        return
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    results: dict[str, dict[str, dict]] = {}
    with tempfile.TemporaryDirectory(prefix="bench_large_meshes_") as tmp:
        workdir = Path(tmp)
        for name, path in meshes(workdir, args.mesh):
            working = working_mesh_file(path, workdir, args.working_faces)
            plans = {
                "refine": (path, args.overrides),
                "no refine": (path, [*args.overrides, "project.refine=none"]),
                "dense@work": (working, args.overrides),
            }
            results[name] = {
                label: best([run_child(p, args.config, o) for _ in range(args.repeat)])
                for label, (p, o) in plans.items()
            }
            print(table(name, results[name]), flush=True)
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    for line in verdicts(results):
        print(line)


if __name__ == "__main__":
    main()
