"""Benchmark the exports on a large mesh: GLB and per-part files beside the run's own files.

The mesh is segmented once with the default config (not timed); then, each
the best of ``--repeat`` runs, side by side:

``.seg + .ply``
    the run's usual files (:func:`meshseg.outputs.label_files`): the labels as
    text and the colored PLY;
``glb``
    ``<stem>.glb`` (:func:`meshseg.export.export_files`);
``parts (FORMAT)``
    ``<stem>.parts/``, one file per part, in each format.

and what every run now adds without ``--export`` (the input's SHA-256 and
the part saliences in the report, :func:`meshseg.export.command.run_exports`).

"build" is making the bytes, "write" committing them as an output set into a
temporary folder (:func:`meshseg.io.atomic.write_output_set`: staged, fsynced,
renamed), "MB" the bytes written.

Mesh: ``--mesh FILE``; otherwise the 800k-face armadillo of ``MESHSEG_DATA``
(``meshes/armadillo_subdiv2_800k.ply``); without it, the synthetic
``body_with_limbs`` shape of ``tests/shapes.py`` at 200k faces.

    MESHSEG_DATA=/work/shared/data .venv/bin/python bench/bench_export.py
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from meshseg.api import resolve_config
from meshseg.export import PARTS_FORMATS, export_files, source_from_result
from meshseg.export.command import run_exports
from meshseg.io.atomic import write_output_set
from meshseg.io.meshes import load_mesh
from meshseg.outputs import label_files
from meshseg.pipeline.runner import Pipeline, RunHooks

ARMADILLO = "meshes/armadillo_subdiv2_800k.ply"


def _mesh(path: str | None):
    if path:
        return Path(path).stem, load_mesh(path)
    data = os.environ.get("MESHSEG_DATA")
    if data:
        return "armadillo", load_mesh(Path(data) / ARMADILLO)
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from shapes import body_with_limbs

    return "limbs", body_with_limbs(4, 200_000)[0]


def _best(repeat: int, make: Callable[[], dict]) -> tuple[float, float, int]:
    """Best build and write seconds over ``repeat`` runs, and the bytes written."""
    build = write = float("inf")
    size = 0
    for _ in range(repeat):
        tick = time.perf_counter()
        files = make()
        build = min(build, time.perf_counter() - tick)
        with tempfile.TemporaryDirectory() as folder:
            tick = time.perf_counter()
            write_output_set(folder, files, "bench.json")
            write = min(write, time.perf_counter() - tick)
        size = sum(len(b if isinstance(b, bytes) else b.encode()) for b in files.values())
    return build, write, size


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--mesh", help="mesh file (default: the 800k armadillo of MESHSEG_DATA)")
    parser.add_argument("--repeat", type=int, default=3, help="runs per row (best kept)")
    args = parser.parse_args(argv)
    stem, mesh = _mesh(args.mesh)
    if args.mesh is None and os.environ.get("MESHSEG_DATA"):
        args.mesh = str(Path(os.environ["MESHSEG_DATA"]) / ARMADILLO)
    tick = time.perf_counter()
    result = Pipeline.from_spec(resolve_config("default", [])).run(mesh, hooks=RunHooks())
    print(
        f"{stem}: {len(mesh.faces)} faces, {len(mesh.vertices)} vertices, {result.k} parts "
        f"(segmented in {time.perf_counter() - tick:.1f} s, not counted)"
    )
    source = source_from_result(stem, mesh, result)
    if args.mesh:
        best = float("inf")
        for _ in range(args.repeat):
            tick = time.perf_counter()
            run_exports({}, stem, mesh, args.mesh, result)
            best = min(best, time.perf_counter() - tick)
        print(f"the report's record of every run (input SHA-256, part saliences): {best:.3f} s")
    rows: list[tuple[str, Callable[[], dict]]] = [
        (".seg + .ply", lambda: label_files(stem, mesh, result.labels, ply=True, render=False)),
        ("glb", lambda: export_files(source, ["glb"])[0]),
    ]
    for fmt in PARTS_FORMATS:
        rows.append((f"parts ({fmt})", lambda fmt=fmt: export_files(source, ["parts"], fmt)[0]))
    print(f"{'files':<14} {'build s':>8} {'write s':>8} {'total s':>8} {'MB':>8}")
    for name, make in rows:
        build, write, size = _best(args.repeat, make)
        print(f"{name:<14} {build:8.2f} {write:8.2f} {build + write:8.2f} {size / 1e6:8.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
