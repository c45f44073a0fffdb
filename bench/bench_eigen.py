"""Benchmark the embed stage's eigensolver: ARPACK on ``N`` through a one-triangle product.

For the shipped example (or ``--mesh``) decimated to the ensemble's working sizes, builds
``N = D^-1/2 W D^-1/2`` as the default config does (distance, affinity) and times the 30
leading eigenpairs two ways, in turns on the same matrix:

- *plain*: ``scipy.sparse.linalg.eigsh`` on the dense array (numpy's ``matrix @ x``);
- *symv*: the same call on :func:`meshseg.algorithms.spectral.symmetric_operator`, whose
  product reads one triangle of the matrix (what the embed stage runs).

Prints each one's best of ``--repeat``, the ratio, and how far apart the two answers are (the
largest eigenvalue difference, and the smallest overlap of matching eigenvectors). Runs with
one BLAS thread, as the benchmark's workers and ``meshseg segment`` do.

    .venv/bin/python bench/bench_eigen.py
    .venv/bin/python bench/bench_eigen.py --mesh some.off --sizes 3000,4000 --repeat 7
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np
import scipy.sparse.linalg as spla

from meshseg.algorithms.kernels import affinity_matrix
from meshseg.algorithms.shortest_paths import face_distance_matrix
from meshseg.algorithms.spectral import (
    ARPACK_TOL,
    deterministic_signs,
    normalize_affinity,
    symmetric_operator,
)
from meshseg.api import EXAMPLE_MESH
from meshseg.io.meshes import load_mesh
from meshseg.testing import run_stage

VECTORS = 30


def normalized_matrix(path: Path, faces: int) -> np.ndarray:
    """``N`` of the default's distance and affinity stages on ``path`` decimated to ``faces``."""
    mesh = run_stage("simplify", load_mesh(path), target_faces=faces).mesh
    distances = face_distance_matrix(mesh, delta=0.03, eta=0.02, n_jobs=1)
    affinity, _ = affinity_matrix(distances, "laplace", out=distances)
    return normalize_affinity(affinity)


def solve(operator, n: int, dtype: np.dtype) -> tuple[float, np.ndarray, np.ndarray]:
    """Seconds, eigenvalues (descending) and vectors of one ARPACK call, start vector fixed."""
    v0 = np.random.default_rng(0).uniform(-1.0, 1.0, size=n).astype(dtype)
    start = time.perf_counter()
    values, vectors = spla.eigsh(
        operator, k=VECTORS, which="LA", v0=v0, tol=ARPACK_TOL, maxiter=n * 20
    )
    seconds = time.perf_counter() - start
    order = np.argsort(values)[::-1]
    return seconds, values[order], deterministic_signs(vectors[:, order].astype(np.float64))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mesh", type=Path, default=EXAMPLE_MESH)
    parser.add_argument("--sizes", default="2800,3000,3200", help="working faces, comma separated")
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    print(f"mesh: {args.mesh.name}; best of {args.repeat}, in turns; load {os.getloadavg()[0]:.2f}")
    header = ("faces", "plain", "symv", "plain/symv", "max |dvalue|", "overlap")
    widths = (6, 9, 9, 11, 13, 8)
    print(" ".join(f"{name:>{width}}" for name, width in zip(header, widths, strict=True)))
    for faces in (int(x) for x in args.sizes.split(",")):
        matrix = normalized_matrix(args.mesh, faces)
        n = matrix.shape[0]
        operator = symmetric_operator(matrix)
        plain, symv = [], []
        for _ in range(args.repeat):
            t_plain, values_plain, vectors_plain = solve(matrix, n, matrix.dtype)
            t_symv, values_symv, vectors_symv = solve(operator, n, matrix.dtype)
            plain.append(t_plain)
            symv.append(t_symv)
        gap = float(np.max(np.abs(values_plain - values_symv)))
        overlap = float(np.min(np.abs(np.sum(vectors_plain * vectors_symv, axis=0))))
        print(
            f"{n:>6} {min(plain):8.3f}s {min(symv):8.3f}s {min(plain) / min(symv):11.2f} "
            f"{gap:13.1e} {overlap:8.5f}"
        )
    print(f"load after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
