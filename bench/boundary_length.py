"""Boundary length of a benchmark run's segmentations against the people's.

    MESHSEG_DATA=../shared/data python bench/boundary_length.py RUN_DIR [RUN_DIR ...]

``RUN_DIR`` is the folder ``meshseg benchmark ... -o RUN_DIR`` wrote (its
``seg/<id>.seg``). For every mesh, the total length of the mesh edges between
two different segments is divided by the mean of the same length over the
mesh's human segmentations; the script prints, per run, the median ratio, the
share of meshes above 1.25 and the run's 1-RI and cut discrepancy (from its
``run.json``). Several runs are printed one per line, the first being the
baseline.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from meshseg.evaluation.dataset import scan_dataset
from meshseg.io.meshes import load_mesh
from meshseg.io.segfile import read_seg


def boundary_length(edge_faces: np.ndarray, edge_length: np.ndarray, labels: np.ndarray) -> float:
    """Total length of the edges (m,) whose two faces (m, 2) have different labels (n,)."""
    cut = labels[edge_faces[:, 0]] != labels[edge_faces[:, 1]]
    return float(edge_length[cut].sum())


def _mesh_ratios(args: tuple) -> list[float]:
    """Our boundary length over the people's mean, for each run, on one mesh."""
    off, segs, runs = args
    mesh = load_mesh(off)
    faces = mesh.face_adjacency
    edges = mesh.face_adjacency_edges
    length = np.linalg.norm(mesh.vertices[edges[:, 0]] - mesh.vertices[edges[:, 1]], axis=1)
    people = np.mean([boundary_length(faces, length, read_seg(s, len(mesh.faces))) for s in segs])
    return [
        boundary_length(faces, length, read_seg(run, len(mesh.faces))) / max(people, 1e-300)
        for run in runs
    ]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args(argv)
    data = os.environ.get("MESHSEG_DATA")
    if not data:
        sys.exit("set MESHSEG_DATA to the shared data folder (it holds psb/ and psb-extra/)")
    root = Path(data)
    dataset = scan_dataset([root / "psb", root / "psb-extra"])
    work = []
    for entry in dataset.meshes:
        files = [run / "seg" / f"{entry.id}.seg" for run in args.runs]
        missing = [str(f) for f in files if not f.exists()]
        if missing:
            sys.exit(f"{missing[0]}: not found; is {missing[0].parent.parent} a benchmark run?")
        work.append((entry.off, entry.segs, files))
    with ProcessPoolExecutor(args.jobs) as pool:
        ratios = np.array(list(pool.map(_mesh_ratios, work, chunksize=4)))
    print(f"{len(ratios)} meshes: boundary length, ours over the people's mean")
    print(f"{'run':40s} {'median':>7s} {'> 1.25':>7s} {'1-RI':>6s} {'CD':>6s}")
    for i, run in enumerate(args.runs):
        r = ratios[:, i]
        record = json.loads((run / "run.json").read_text())
        ours = record["summary"]["overall"]["meshseg"]
        ri, cd = ours["RI"], ours["CD"] if ours["CD"] is not None else float("nan")
        print(
            f"{str(run)[-40:]:40s} {np.median(r):7.3f} {np.mean(r > 1.25):7.1%} {ri:6.3f} {cd:6.3f}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
