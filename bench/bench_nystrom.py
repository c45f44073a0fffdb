"""Benchmark the Nyström spectral embedding against the dense embedding.

For each size prints: faces, landmark sampling, seconds (wall and CPU), and,
where a dense reference is affordable (``--dense-max`` faces), the adjusted
Rand index between K-means labels of the two embeddings and the largest
principal angle between the two eigenvector subspaces.

    .venv/bin/python bench/bench_nystrom.py
    MESHSEG_DATA=/work/shared/data .venv/bin/python bench/bench_nystrom.py --sizes 4000,20000,50000

Meshes: the body-with-limbs test shape at each size, plus (with MESHSEG_DATA
set) the 50k-face armadillo and its simplifications. The machine may be
shared: the load average is printed, and CPU seconds are less sensitive to
it than wall seconds. On a loaded machine OpenBLAS's threads can make a
400 x 400 ``eigh`` take seconds instead of milliseconds; run with
``OPENBLAS_NUM_THREADS=1`` for stable numbers.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import fast_simplification
import numpy as np
import scipy.sparse.linalg as spla
import trimesh
from scipy.cluster.vq import kmeans2
from scipy.linalg import subspace_angles
from scipy.sparse import csgraph

from meshseg.algorithms.nystrom import kernel_function, nystrom_embedding
from meshseg.mesh.geometry import dual_graph, face_components

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from shapes import body_with_limbs


def adjusted_rand(a: np.ndarray, b: np.ndarray) -> float:
    """Adjusted Rand index of two labelings."""
    _, ai = np.unique(a, return_inverse=True)
    _, bi = np.unique(b, return_inverse=True)
    table = np.zeros((ai.max() + 1, bi.max() + 1))
    np.add.at(table, (ai, bi), 1)

    def pairs(x):
        return float((x * (x - 1) / 2).sum())

    both, rows, cols = pairs(table), pairs(table.sum(1)), pairs(table.sum(0))
    expected = rows * cols / (len(a) * (len(a) - 1) / 2)
    return (both - expected) / (0.5 * (rows + cols) - expected)


def kmeans_labels(points: np.ndarray, k: int, seed: int = 0, restarts: int = 5) -> np.ndarray:
    """Best of ``restarts`` k-means++ runs (lowest inertia)."""
    best = None
    for r in range(restarts):
        centres, labels = kmeans2(points, k, seed=np.random.default_rng(seed + r), minit="++")
        inertia = float(((points - centres[labels]) ** 2).sum())
        if best is None or inertia < best[0]:
            best = (inertia, labels)
    return best[1]


def dense_embedding(graph, k: int, kernel: str) -> np.ndarray:
    """(n, k) leading eigenvectors of the dense D^-1/2 W D^-1/2."""
    dist = csgraph.dijkstra(graph).astype(np.float32)
    w = kernel_function(kernel)(dist, float(dist.mean(dtype=np.float64))).astype(np.float64)
    scale = 1.0 / np.sqrt(w.sum(axis=1))
    w *= scale[:, None]
    w *= scale[None, :]
    values, vectors = spla.eigsh(w, k=k, which="LA", v0=np.ones(len(w)))
    return vectors[:, np.argsort(values)[::-1]]


def simplified(source: trimesh.Trimesh, faces: int) -> trimesh.Trimesh:
    """``source`` simplified to about ``faces`` faces, largest connected piece only."""
    mesh = source
    if len(source.faces) > faces * 1.05:
        v, f = fast_simplification.simplify(
            np.asarray(source.vertices, float),
            np.asarray(source.faces, np.int64),
            target_count=faces,
        )
        mesh = trimesh.Trimesh(v, f, process=True)
    comp = face_components(mesh)
    if comp.max() > 0:
        mesh = mesh.submesh([np.flatnonzero(comp == np.bincount(comp).argmax())])[0]
    return mesh


def run(name: str, mesh: trimesh.Trimesh, args) -> None:
    graph_data = dual_graph(mesh)
    graph = graph_data.adjacency(graph_data.katz_tal_weights(args.delta, args.eta))
    n = len(mesh.faces)
    reference = dense_embedding(graph, args.k, args.kernel) if n <= args.dense_max else None
    ref_labels = None
    if reference is not None:
        rows = reference / np.linalg.norm(reference, axis=1, keepdims=True)
        ref_labels = kmeans_labels(rows, args.k)
    for sampling in args.samplings:
        wall, cpu = time.perf_counter(), time.process_time()
        result = nystrom_embedding(
            graph,
            args.k,
            args.landmarks,
            args.kernel,
            rng=np.random.default_rng(args.seed),
            sampling=sampling,
        )
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        line = f"{name:<22} {n:>7} {sampling:<9} {wall:7.2f} {cpu:7.2f}"
        if reference is not None:
            ari = adjusted_rand(ref_labels, kmeans_labels(result.embedding, args.k))
            angle = float(np.degrees(subspace_angles(reference, result.vectors)).max())
            line += f" {ari:6.3f} {angle:7.2f}"
        print(line, flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="4000,20000,50000")
    parser.add_argument("--landmarks", type=int, default=400)
    parser.add_argument("--k", type=int, default=5)
    parser.add_argument("--kernel", default="gaussian")
    parser.add_argument("--delta", type=float, default=0.5)
    parser.add_argument("--eta", type=float, default=0.15)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--dense-max", type=int, default=5000)
    parser.add_argument("--samplings", default="farthest,uniform")
    args = parser.parse_args()
    args.samplings = args.samplings.split(",")
    sizes = [int(s) for s in args.sizes.split(",")]
    print(f"load average {os.getloadavg()}; {args.landmarks} landmarks, k={args.k}, {args.kernel}")
    header = ("mesh", "faces", "sampling", "wall s", "cpu s", "ARI", "angle")
    print("{:<22} {:>7} {:<9} {:>7} {:>7} {:>6} {:>7}".format(*header))
    for size in sizes:
        mesh, _ = body_with_limbs(4, size)
        run("body_with_limbs", mesh, args)
    data = os.environ.get("MESHSEG_DATA")
    if data:
        armadillo = trimesh.load(Path(data) / "meshes" / "armadillo.obj", process=True)
        for size in sizes:
            run("armadillo", simplified(armadillo, size), args)


if __name__ == "__main__":
    main()
