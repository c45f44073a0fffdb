"""Benchmark ``meshseg segment`` on a 4000-face mesh as a whole process (issue 10).

Prints, side by side, the wall time of the command as a process split into
start-up and imports, the pipeline's stages and the rest (config, input check,
reading and writing files), against a plain dense scipy route on the same mesh
in its own process: trimesh's face adjacency with the same Katz & Tal weights,
scipy's Dijkstra from every face (a dense all-pairs matrix), ``exp(-d / mean)``,
a dense ``scipy.linalg.eigh`` for the 30 leading eigenvectors (scipy's ARPACK
route crashes on that mesh, issue 10) and ``scipy.cluster.vq.kmeans2`` into 30
clusters, with the ratios (scipy over meshseg). Below that, the floor: the
interpreter with only the imports any process running the method needs
(numpy, scipy's sparse eigensolver and graph routines), then with trimesh too,
each timed as a process of its own.

    .venv/bin/python bench/bench_startup.py
    .venv/bin/python bench/bench_startup.py --mesh some_4000_face_mesh.off --repeat 5

The default mesh is the shipped example (5842 faces) decimated to 4000 faces
by the simplify stage, written as an OFF file, so ``simplify`` and ``project``
have nothing to do; ``meshseg segment --example`` (the same decimation inside
the run) is timed too. The machine may be shared: every time is the best of
``--repeat`` runs, and the load average is printed before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: The processes run outside the repository, so ``python -m meshseg.cli`` imports the
#: installed meshseg (or the one on PYTHONPATH), not the checkout it is started from.
RUN_DIR = Path(tempfile.gettempdir())

#: Katz & Tal weights of the default config's distance stage, and its 30 eigenvectors.
DELTA, ETA, VECTORS = 0.03, 0.02, 30

#: Recorded whole-process seconds on the default mesh (best of 5, shared 2-core
#: machine): before issue 10, and before its full-mesh speed work; the goal.
RECORDED = {"before issue 10": 1.46, "previous": 1.29, "goal": 0.7}

#: What any process running the method must import, and the mesh library meshseg is
#: built on (its ``__init__`` loads scipy.spatial, scipy.optimize and more): timed as
#: processes of their own, the floor under the whole-process time.
FLOOR_IMPORTS = {
    "numpy + scipy's sparse eigensolver and graphs": (
        "import numpy, scipy.sparse.linalg, scipy.sparse.csgraph"
    ),
    "the same + trimesh": "import numpy, scipy.sparse.linalg, scipy.sparse.csgraph, trimesh",
}


def baseline(path: str) -> None:
    """The plain scipy route on ``path``; prints its seconds per step as JSON (one process)."""
    start = time.perf_counter()
    import numpy as np
    import scipy.linalg
    import scipy.sparse as sp
    import trimesh
    from scipy.cluster.vq import kmeans2
    from scipy.sparse import csgraph

    t = {"imports": time.perf_counter() - start}
    mesh = trimesh.load(path, process=False)
    t0 = time.perf_counter()
    pairs, edges = mesh.face_adjacency, mesh.face_adjacency_edges
    centers, normals = mesh.triangles_center, mesh.face_normals
    mid = mesh.vertices[edges].mean(axis=1)
    geodesic = np.linalg.norm(centers[pairs[:, 0]] - mid, axis=1) + np.linalg.norm(
        centers[pairs[:, 1]] - mid, axis=1
    )
    cos = np.clip((normals[pairs[:, 0]] * normals[pairs[:, 1]]).sum(1), -1, 1)
    angular = np.where(mesh.face_adjacency_convex, ETA, 1.0) * (1 - cos)
    weights = DELTA * geodesic / geodesic.mean() + (1 - DELTA) * angular / max(
        angular.mean(), 1e-12
    )
    n = len(mesh.faces)
    graph = sp.coo_matrix((weights, (pairs[:, 0], pairs[:, 1])), shape=(n, n)).tocsr()
    distances = csgraph.dijkstra(graph, directed=False)
    t["distance"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    affinity = np.exp(-distances / distances[np.triu_indices(n, 1)].mean())
    scale = 1 / np.sqrt(affinity.sum(1))
    normalized = affinity * scale[:, None] * scale[None, :]
    _, vectors = scipy.linalg.eigh(normalized, subset_by_index=[n - VECTORS, n - 1])
    vectors /= np.linalg.norm(vectors, axis=1, keepdims=True)
    t["affinity+embed"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    kmeans2(vectors, VECTORS, minit="++", seed=0)
    t["kmeans"] = time.perf_counter() - t0
    print(json.dumps(t))


def best_process(cmd: list[str], repeat: int) -> tuple[float, str]:
    """Smallest wall time of ``repeat`` runs of ``cmd`` and the stdout of that run."""
    best, out = float("inf"), ""
    for _ in range(repeat):
        start = time.perf_counter()
        done = subprocess.run(cmd, check=True, capture_output=True, text=True, cwd=RUN_DIR)
        wall = time.perf_counter() - start
        if wall < best:
            best, out = wall, done.stdout
    return best, out


def segment_runs(python: str, args: list[str], report: Path, repeat: int) -> dict:
    """Best wall time of ``meshseg segment args`` and the per-stage seconds of that run."""
    best, stages = float("inf"), {}
    for _ in range(repeat):
        start = time.perf_counter()
        subprocess.run(
            [python, "-m", "meshseg.cli", "segment", *args, "-q"], check=True, cwd=RUN_DIR
        )
        wall = time.perf_counter() - start
        if wall < best:
            data = json.loads(report.read_text())
            best = wall
            stages = {s["stage"]: s["seconds"] for s in data["stages"]}
            stages["(read+check+write)"] = data["total_seconds"] - data["seconds"]
    return {"wall": best, "stages": stages}


def working_mesh(folder: Path) -> Path:
    """The shipped example decimated to 4000 faces by the simplify stage, as an OFF file."""
    from meshseg.api import EXAMPLE_MESH
    from meshseg.io.meshes import load_mesh
    from meshseg.testing import run_stage

    state = run_stage("simplify", load_mesh(EXAMPLE_MESH), target_faces=4000)
    path = folder / "example4000.off"
    state.mesh.export(path)
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mesh", type=Path, help="a ~4000-face mesh (default: the example)")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--baseline-worker", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.baseline_worker:
        baseline(args.baseline_worker)
        return
    python = sys.executable
    print(f"load average before: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        mesh = args.mesh.resolve() if args.mesh else working_mesh(folder)
        out = folder / "out"
        bare, _ = best_process([python, "-c", "pass"], args.repeat)
        floor = {
            name: best_process([python, "-c", code], args.repeat)[0]
            for name, code in FLOOR_IMPORTS.items()
        }
        imports, _ = best_process([python, "-c", "import meshseg.cli"], args.repeat)
        ours = segment_runs(
            python, [str(mesh), "-o", str(out)], out / f"{mesh.stem}.json", args.repeat
        )
        example = segment_runs(
            python, ["--example", "-o", str(out)], out / "example.json", args.repeat
        )
        scipy_wall, scipy_out = best_process(
            [python, str(Path(__file__).resolve()), "--baseline-worker", str(mesh)], args.repeat
        )
    plain = json.loads(scipy_out)
    stages = ours["stages"]
    stage_sum = sum(v for k, v in stages.items() if not k.startswith("("))
    rest = ours["wall"] - imports - stage_sum
    plain_steps = sum(v for k, v in plain.items() if k != "imports")
    rows = [
        ("process total (wall)", ours["wall"], scipy_wall),
        ("  interpreter start-up", bare, None),
        ("  start-up + imports (scipy: + read)", imports, scipy_wall - plain_steps),
        ("  stages", stage_sum, plain_steps),
        ("  rest (config, check, files)", rest, None),
        ("distance", stages.get("distance"), plain["distance"]),
        (
            "affinity + embed",
            stages.get("affinity", 0) + stages.get("embed", 0),
            plain["affinity+embed"],
        ),
        ("seed + kmeans", stages.get("seed", 0) + stages.get("kmeans", 0), plain["kmeans"]),
        ("merge", stages.get("merge"), None),
        ("simplify + project", stages.get("simplify", 0) + stages.get("project", 0), None),
    ]
    print(f"mesh: {mesh.name}; best of {args.repeat}; python {sys.version.split()[0]}")
    print(f"{'':38} {'meshseg':>9} {'scipy':>9} {'scipy/ours':>10}")
    for name, a, b in rows:
        ratio = f"{b / a:10.1f}" if a and b else f"{'':10}"
        cell_b = f"{b:8.3f}s" if b is not None else f"{'-':>9}"
        print(f"{name:38} {a:8.3f}s {cell_b} {ratio}")
    if not args.mesh:
        recorded = ", ".join(f"{k} {v:g} s" for k, v in RECORDED.items())
        print(f"whole process {ours['wall']:.3f} s; recorded: {recorded}")
    print("\nthe floor: interpreter start-up and imports alone, as processes of their own")
    for name, seconds in floor.items():
        print(f"  {name:60} {seconds:6.3f}s")
    print(
        f"\nmeshseg segment --example (5842 faces, decimated in the run): {example['wall']:.3f} s"
    )
    print("  " + ", ".join(f"{k} {v:.3f}" for k, v in example["stages"].items()))
    print(f"load average after: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
