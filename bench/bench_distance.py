"""Benchmark the distance stage's all-pairs shortest paths against plain scipy.

For meshes simplified to a series of face counts, prints a table of: faces,
scipy's single-process Dijkstra from every face, ours (``n_jobs`` workers, and
one process), the speed-up (scipy over ours with ``n_jobs``), the largest
relative difference from scipy, and the time Liu & Zhang's Table 1 gives for
their whole affinity matrix. Single-process runs also show their CPU time,
which other load on the machine disturbs less than wall time.

    .venv/bin/python bench/bench_distance.py
    .venv/bin/python bench/bench_distance.py --mesh /work/shared/data/meshes/horse.off --sizes 4000

The machine may be shared: each time is the best of ``--repeat`` runs, and the
load average before the run is printed with the table.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import fast_simplification
import numpy as np
import trimesh
from scipy.sparse import csgraph

from meshseg.algorithms.shortest_paths import all_pairs_shortest_paths
from meshseg.mesh.geometry import dual_graph, face_components
from meshseg.parallel import available_cpus

#: Liu & Zhang 2004, Table 1: seconds to build the affinity matrix (faces -> s).
PAPER_AFFINITY_SECONDS = {496: 0.17, 800: 0.51, 1200: 1.7, 1619: 2.7, 2000: 4.76, 4000: 21.35}
DEFAULT_SIZES = (496, 800, 1200, 1619, 2000, 4000, 8000)


def simplified(source: trimesh.Trimesh, faces: int) -> trimesh.Trimesh:
    """``source`` simplified to about ``faces`` faces, largest connected piece only."""
    if len(source.faces) > faces:
        vertices, tris = fast_simplification.simplify(
            np.asarray(source.vertices, dtype=np.float64),
            np.asarray(source.faces, dtype=np.int64),
            target_count=faces,
        )
        mesh = trimesh.Trimesh(vertices, tris, process=True)
    else:
        mesh = source.copy()
    labels = face_components(mesh)
    if labels.max() > 0:
        mesh = mesh.submesh([np.flatnonzero(labels == np.bincount(labels).argmax())])[0]
    return mesh


def best_of(repeat: int, fn, *args, **kwargs) -> tuple[float, float, object]:
    """Smallest wall and CPU (this process) time of ``repeat`` calls, and the last result."""
    wall = cpu = float("inf")
    result = None
    for _ in range(repeat):
        start, start_cpu = time.perf_counter(), time.process_time()
        result = fn(*args, **kwargs)
        wall = min(wall, time.perf_counter() - start)
        cpu = min(cpu, time.process_time() - start_cpu)
    return wall, cpu, result


def paper_seconds(faces: int) -> str:
    closest = min(PAPER_AFFINITY_SECONDS, key=lambda k: abs(k - faces))
    return f"{PAPER_AFFINITY_SECONDS[closest]:.2f}" if abs(closest - faces) <= 0.1 * faces else "-"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=list(DEFAULT_SIZES))
    parser.add_argument("--mesh", type=Path, help="simplify this mesh instead of an icosphere")
    parser.add_argument("--jobs", type=int, default=2, help="n_jobs for our timing (default 2)")
    parser.add_argument("--repeat", type=int, default=3, help="best of this many runs (ours)")
    parser.add_argument(
        "--scipy-repeat", type=int, default=1, help="best of this many scipy runs (slow)"
    )
    parser.add_argument("--delta", type=float, default=0.03)
    parser.add_argument("--eta", type=float, default=0.15)
    args = parser.parse_args()

    if args.mesh is not None:
        source = trimesh.load_mesh(args.mesh, process=True)
        name = args.mesh.name
    else:
        source = trimesh.creation.icosphere(subdivisions=6)  # 81920 faces
        name = "icosphere(6)"
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(
        f"source {name}; {available_cpus()} CPUs; load average {load:.2f}; "
        f"best of {args.repeat} (scipy best of {args.scipy_repeat}); "
        f"delta={args.delta} eta={args.eta}"
    )
    header = (
        f"{'faces':>6} {'scipy 1 proc s':>14} {'(CPU s)':>7} {f'ours n_jobs={args.jobs} s':>17} "
        f"{'ours 1 proc s':>13} {'(CPU s)':>7} {'speed-up':>8} {'max rel diff':>12} "
        f"{'paper affinity s':>16}"
    )
    print(header)
    print("-" * len(header))
    for target in args.sizes:
        mesh = simplified(source, target)
        dual = dual_graph(mesh)
        graph = dual.adjacency(dual.katz_tal_weights(args.delta, args.eta))
        n = len(mesh.faces)
        t_scipy, cpu_scipy, ref = best_of(
            args.scipy_repeat, csgraph.dijkstra, graph, directed=False
        )
        t_ours, _, ours = best_of(args.repeat, all_pairs_shortest_paths, graph, n_jobs=args.jobs)
        t_one, cpu_one, _ = best_of(args.repeat, all_pairs_shortest_paths, graph, n_jobs=1)
        diff = float(np.max(np.abs(ours - ref) / np.maximum(ref, 1e-12)))
        del ref, ours
        print(
            f"{n:>6} {t_scipy:>14.3f} {cpu_scipy:>7.3f} {t_ours:>17.3f} {t_one:>13.3f} "
            f"{cpu_one:>7.3f} "
            f"{t_scipy / t_ours:>7.1f}x {diff:>12.1e} {paper_seconds(n):>16}",
            flush=True,
        )


if __name__ == "__main__":
    main()
