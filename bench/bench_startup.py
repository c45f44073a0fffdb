"""Benchmark ``meshseg segment`` on a 4000-face mesh as a whole process (issue 10).

Prints, side by side, the wall time of the command as a process split into
start-up and imports, the pipeline's stages (their wall time: the ensemble's first two
members may run side by side, so the per-stage rows below sum the members) and the rest
(config, input check, reading and writing files), against a plain dense scipy route on the same mesh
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

With ``--base WORKTREE`` (a git worktree of an earlier commit) the command of
that code is timed too, in turns with this one (``--now WORKTREE`` for another
worktree instead of the installed checkout), with the floor beside both and
the labels compared: the whole process base and now, each as is and with
compiled bytecode cached. "As is" is the process as this environment starts
it: with ``PYTHONDONTWRITEBYTECODE`` set (as on the development machine) an
editable checkout's modules are compiled from source in every process, while
the libraries' were compiled when pip installed them. "Cached" runs every
process, the floor's too, with ``PYTHONPYCACHEPREFIX`` set to a folder filled
by a first run, as any process of a regular install (or one that may write
its ``__pycache__``) starts.

    git worktree add /tmp/meshseg-base <commit>
    .venv/bin/python bench/bench_startup.py --base /tmp/meshseg-base --repeat 7
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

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
    best, stages, wall_of_stages, side_by_side = float("inf"), {}, 0.0, False
    for _ in range(repeat):
        start = time.perf_counter()
        subprocess.run(
            [python, "-m", "meshseg.cli", "segment", *args, "-q"], check=True, cwd=RUN_DIR
        )
        wall = time.perf_counter() - start
        if wall < best:
            data = json.loads(report.read_text())
            best = wall
            stages = {}
            for s in data["stages"]:  # an ensemble's members run each stage once each: summed
                stages[s["stage"]] = stages.get(s["stage"], 0.0) + s["seconds"]
            stages["(read+check+write)"] = data["total_seconds"] - data["seconds"]
            wall_of_stages = sum(
                s["seconds"]
                for s in data["stages"]
                if "member" not in s and s["stage"] != "ensemble"
            )
            ensemble = data.get("ensemble", {})
            wall_of_stages += ensemble.get("seconds", 0.0)  # the members' wall, not their sum
            side_by_side = bool(ensemble.get("side_by_side"))
    return {"wall": best, "stages": stages, "stages_wall": wall_of_stages, "side": side_by_side}


def working_mesh(folder: Path) -> Path:
    """The shipped example decimated to 4000 faces by the simplify stage, as an OFF file."""
    from meshseg.api import EXAMPLE_MESH
    from meshseg.io.meshes import load_mesh
    from meshseg.testing import run_stage

    state = run_stage("simplify", load_mesh(EXAMPLE_MESH), target_faces=4000)
    path = folder / "example4000.off"
    state.mesh.export(path)
    return path


def process_env(pythonpath: Path | None, pycache: Path | None) -> dict[str, str]:
    """The environment of a timed process: ``pythonpath`` first on its path, bytecode cached
    in ``pycache`` (None: as this environment has it)."""
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    if pythonpath is not None:
        env["PYTHONPATH"] = str(pythonpath)
    if pycache is not None:
        env["PYTHONPYCACHEPREFIX"] = str(pycache)
        env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def timed_runs(cmd: list[str], env: dict[str, str]) -> float:
    """Wall seconds of one run of ``cmd`` in ``env``."""
    start = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, env=env, cwd=RUN_DIR)
    return time.perf_counter() - start


def compare(base: Path, now: Path | None, mesh: Path, repeat: int) -> None:
    """Whole-process seconds of base and now in turns, as is and with bytecode cached."""
    from bench_huge import import_folder

    python = sys.executable
    floor_code = FLOOR_IMPORTS["the same + trimesh"]
    with tempfile.TemporaryDirectory(prefix="bench_startup_") as tmp:
        folder = Path(tmp)
        paths = {
            "base": import_folder(base.resolve(), folder / "base"),
            "now": import_folder(now.resolve(), folder / "now") if now else None,
        }

        def segment(mesh_out: Path) -> list[str]:
            return [python, "-m", "meshseg.cli", "segment", str(mesh), "-o", str(mesh_out), "-q"]

        seg: dict[str, str] = {}
        for label, path in paths.items():
            out = folder / f"out-{label}"
            timed_runs(segment(out), process_env(path, None))
            seg[label] = hashlib.md5((out / f"{mesh.stem}.seg").read_bytes()).hexdigest()
        rows: dict[str, list[float]] = {}
        for mode in ("as is", "cached"):
            pycache = folder / "pycache" if mode == "cached" else None
            if pycache is not None:  # fill the cache: one run of each
                timed_runs([python, "-c", floor_code], process_env(None, pycache))
                for path in paths.values():
                    timed_runs(segment(folder / "warm-up"), process_env(path, pycache))
            for _ in range(repeat):  # in turns, so a change of load falls on all alike
                for label, path in [("floor", None), *paths.items()]:
                    cmd = [python, "-c", floor_code]
                    if label != "floor":
                        cmd = segment(folder / f"out-{label}")
                    wall = timed_runs(cmd, process_env(path, pycache))
                    rows.setdefault(f"{label} ({mode})", []).append(wall)
    print(f"\nbase {base} against now {now or 'this checkout'}, best of {repeat}, in turns")
    print(f"{'':22} {'floor':>8} {'base':>8} {'now':>8} {'base-floor':>11} {'now-floor':>10}")
    for mode in ("as is", "cached"):
        f, b, n = (min(rows[f"{x} ({mode})"]) for x in ("floor", "base", "now"))
        print(f"{mode:22} {f:7.3f}s {b:7.3f}s {n:7.3f}s {b - f:10.3f}s {n - f:9.3f}s")
    for name, walls in rows.items():
        print(f"  {name}: " + " ".join(f"{w:.3f}" for w in walls))
    same = seg["base"] == seg["now"]
    print("labels: the same .seg" if same else "labels: DIFFER between base and now")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mesh", type=Path, help="a ~4000-face mesh (default: the example)")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--base", type=Path, help="git worktree of earlier code to time beside")
    parser.add_argument(
        "--now", type=Path, help="git worktree of the code to time (default: this checkout)"
    )
    parser.add_argument("--baseline-worker", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.baseline_worker:
        baseline(args.baseline_worker)
        return
    for option, folder in (("--base", args.base), ("--now", args.now)):
        if folder is not None and not (folder / "meshseg" / "__init__.py").is_file():
            raise SystemExit(f"{option} must be a git worktree of meshseg (git worktree add ...)")
    if args.base is not None:
        print(f"load average before: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
        with tempfile.TemporaryDirectory() as tmp:
            mesh = args.mesh.resolve() if args.mesh else working_mesh(Path(tmp))
            compare(args.base, args.now, mesh, args.repeat)
        print(f"load average after: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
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
    stage_sum = ours["stages_wall"]
    rest = ours["wall"] - imports - stage_sum
    plain_steps = sum(v for k, v in plain.items() if k != "imports")
    rows = [
        ("process total (wall)", ours["wall"], scipy_wall),
        ("  interpreter start-up", bare, None),
        ("  start-up + imports (scipy: + read)", imports, scipy_wall - plain_steps),
        ("  stages (wall)", stage_sum, plain_steps),
        ("  rest (config, check, files)", rest, None),
        ("distance (summed over the members)", stages.get("distance"), plain["distance"]),
        (
            "affinity + embed",
            stages.get("affinity", 0) + stages.get("embed", 0),
            plain["affinity+embed"],
        ),
        ("seed + kmeans", stages.get("seed", 0) + stages.get("kmeans", 0), plain["kmeans"]),
        ("merge", stages.get("merge"), None),
        ("simplify + project", stages.get("simplify", 0) + stages.get("project", 0), None),
    ]
    side = "side by side" if ours["side"] else "in turn"
    print(
        f"mesh: {mesh.name}; best of {args.repeat}; python {sys.version.split()[0]}; "
        f"the ensemble's first two members {side}"
    )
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
