"""The large-input path scored on the benchmark: Princeton meshes subdivided until they are large.

Every benchmark mesh is below the 200k faces from which the default config
decimates in two steps, so the benchmark alone never sees that path. Here
each mesh is subdivided ``--subdivide`` times (trimesh's midpoint
subdivision: every face becomes 4 faces per round, 16 for the default 2,
so 2.7k-50k faces become 43k-800k), segmented by each variant below with
``simplify.prestep_faces`` lowered under the subdivided size (so every mesh
takes the prestep), its labels carried back to the original faces (each
face takes the label most of its children have) and scored against every
human segmentation of the mesh with the benchmark's metrics:

``default``
    the default config's two steps: meshoptimizer to 5 times the working
    size (from a grid clustering to 10 times that, on inputs above it),
    then fast-simplification;
``no-grid``
    the same without the grid clustering (meshoptimizer's edge collapses
    from the input);
``grid-2x``
    the grid clustering to twice the first step's size, so on every mesh;
``fast-simplification``
    the decimation before meshoptimizer (both steps by fast-simplification).

Printed per variant: the mean 1 - Rand index and segment count, with
each variant's mean difference to ``default`` and its standard error over
the meshes (paired), and how many meshes' labels differ at all. Times are
per mesh inside a worker (``--jobs`` workers share the machine; see
``bench_scale.py`` for speed).

    MESHSEG_DATA=/work/shared/data .venv/bin/python bench/bench_large_quality.py
    MESHSEG_DATA=/work/shared/data .venv/bin/python bench/bench_large_quality.py \\
        --folder psb-extra --jobs 2
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
import trimesh

from meshseg.api import segment
from meshseg.batch.engine import LocalExecutor
from meshseg.evaluation.dataset import parse_ids, scan_dataset
from meshseg.evaluation.metrics import MeshScorer
from meshseg.io.meshes import load_mesh
from meshseg.io.segfile import read_seg

#: the variants, as overrides of the default config (on top of ``PRESTEP``)
VARIANTS = {
    "default": {},
    "no-grid": {"simplify.prestep_sloppy": None},
    "grid-2x": {"simplify.prestep_sloppy": 2.0},
    "fast-simplification": {"simplify.prestep_backend": "fast-simplification"},
}
#: every subdivided benchmark mesh (43k faces and up) takes the prestep
PRESTEP = {"simplify.prestep_faces": 30000}


def subdivided(mesh: trimesh.Trimesh, rounds: int) -> tuple[trimesh.Trimesh, np.ndarray]:
    """``mesh`` subdivided ``rounds`` times and the original face of each new face (f',)."""
    vertices, faces = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    parent = np.arange(len(faces))
    for _ in range(rounds):
        vertices, faces, children = trimesh.remesh.subdivide(vertices, faces, return_index=True)
        mapped = np.empty(len(faces), dtype=np.int64)
        for face, kids in children.items():
            mapped[kids] = parent[face]
        parent = mapped
    return trimesh.Trimesh(vertices, faces, process=False), parent


def carried_back(labels: np.ndarray, parent: np.ndarray, n_faces: int) -> np.ndarray:
    """Each original face's most common label among its children (ties: the smallest label)."""
    k = int(labels.max()) + 1
    votes = np.zeros((n_faces, k), dtype=np.int64)
    np.add.at(votes, (parent, labels), 1)
    return votes.argmax(axis=1)


def score_one(task: tuple[int, str, str, list[str], int]) -> dict:
    """Segment one subdivided mesh with one variant and score it (in a worker, one BLAS thread)."""
    mesh_id, off, variant, segs, rounds = task
    mesh = load_mesh(off)
    big, parent = subdivided(mesh, rounds)
    start = time.perf_counter()
    result = segment(big, overrides={**PRESTEP, **VARIANTS[variant]})
    seconds = time.perf_counter() - start
    labels = carried_back(np.asarray(result.labels), parent, len(mesh.faces))
    humans = [read_seg(path, len(mesh.faces)) for path in segs]
    scores = MeshScorer(mesh).score_many(labels, humans)
    return {
        "id": mesh_id,
        "variant": variant,
        "faces": len(big.faces),
        "seconds": seconds,
        "k": len(np.unique(labels)),
        "RI": float(scores["RI"]),
        "labels": labels,
    }


def preload() -> None:
    """Import everything a run uses before the workers fork, so they all run the same code."""
    import importlib
    import pkgutil

    import meshseg.algorithms
    import meshseg.mesh
    import meshseg.stages

    for package in (meshseg.stages, meshseg.algorithms, meshseg.mesh):
        for module in pkgutil.iter_modules(package.__path__, package.__name__ + "."):
            importlib.import_module(module.name)
    for name in ("meshoptimizer", "fast_simplification", "maxflow"):
        importlib.import_module(name)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--folder", default="psb", help="data set under MESHSEG_DATA")
    parser.add_argument("--ids", type=parse_ids, help="only these meshes, e.g. 1-40,101")
    parser.add_argument("--subdivide", type=int, default=2, help="subdivision rounds")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes")
    parser.add_argument(
        "--variants",
        default=",".join(VARIANTS),
        help="comma-separated, from: " + ", ".join(VARIANTS),
    )
    args = parser.parse_args()
    data = os.environ.get("MESHSEG_DATA")
    if not data:
        sys.exit("set MESHSEG_DATA to the folder holding psb/ (and psb-extra/)")
    root = Path(data) / args.folder
    if not root.is_dir():
        sys.exit(f"MESHSEG_DATA={data}: no folder {args.folder}/ there")
    variants = args.variants.split(",")
    unknown = sorted(set(variants) - set(VARIANTS))
    if unknown:
        sys.exit(f"--variants: unknown {unknown}; choose from {list(VARIANTS)}")
    dataset = scan_dataset(root, args.ids)
    tasks = [
        (e.id, str(e.off), v, [str(p) for p in e.segs], args.subdivide)
        for e in dataset.meshes
        for v in variants
    ]
    print(
        f"{len(dataset.meshes)} meshes of {root}, subdivided {args.subdivide}x, "
        f"{len(variants)} variants, {args.jobs} workers; load {os.getloadavg()[0]:.2f}"
    )
    preload()
    start = time.perf_counter()
    # the benchmark's pool: one BLAS thread per worker, workers die with this process
    executor = LocalExecutor(args.jobs)
    try:
        rows = []
        for task, outcome in executor.map_unordered(score_one, tasks):
            if isinstance(outcome, BaseException):
                raise SystemExit(f"mesh {task[0]} ({task[2]}) failed: {outcome}")
            rows.append(outcome)
    finally:
        executor.close()
    print(f"done in {time.perf_counter() - start:.0f} s\n")
    by = {(r["id"], r["variant"]): r for r in rows}
    ids = [e.id for e in dataset.meshes]
    base = variants[0]
    print(
        f"{'variant':22} {'1-RI':>7} {'segs':>6} {'d(1-RI)':>9} {'+-se':>7} "
        f"{'differ':>7} {'s/mesh':>7}"
    )
    for v in variants:
        ri = np.array([by[i, v]["RI"] for i in ids])
        ks = np.array([by[i, v]["k"] for i in ids])
        diff = ri - np.array([by[i, base]["RI"] for i in ids])
        se = diff.std(ddof=1) / np.sqrt(len(diff)) if len(diff) > 1 else float("nan")
        differ = sum(not np.array_equal(by[i, v]["labels"], by[i, base]["labels"]) for i in ids)
        seconds = np.mean([by[i, v]["seconds"] for i in ids])
        print(
            f"{v:22} {ri.mean():7.4f} {ks.mean():6.2f} {diff.mean():+9.4f} {se:7.4f} "
            f"{differ:4d}/{len(ids):<3d}{seconds:6.2f}"
        )
    print(f"\n(d: the difference to {base}, paired over the meshes)")


if __name__ == "__main__":
    main()
