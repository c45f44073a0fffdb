"""Time meshseg's software renderer on synthetic and (optionally) shared meshes.

Usage::

    .venv/bin/python bench/bench_render.py [--size 800] [--views front,iso,back]
        [--repeat 3] [--save-dir /tmp/render_bench] [--big]

Prints a table: mesh, faces, views, size, best and median seconds over
``--repeat`` runs of ``render_labels`` (mesh loading excluded). Synthetic
meshes always run; with ``MESHSEG_DATA`` set, horse.ply (97k faces) and
igea.ply (269k) run too, and a missing file is an error. ``--big`` adds the
800k-face armadillo. ``--save-dir`` writes one PNG per mesh there (keep it
outside the repository).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import trimesh

from meshseg.io.meshes import load_mesh
from meshseg.render import render_labels, resolve_views, save_png

SHARED = {"horse": "meshes/horse.ply", "igea": "meshes/igea.ply"}
BIG = {"armadillo_800k": "meshes/armadillo_subdiv2_800k.ply"}


def band_labels(mesh: trimesh.Trimesh, k: int = 6) -> np.ndarray:
    """k segments: equal-count bands of face centers along the mesh's longest axis."""
    centers = mesh.triangles_center
    axis = int(np.argmax(np.ptp(centers, axis=0)))
    edges = np.quantile(centers[:, axis], np.linspace(0, 1, k + 1)[1:-1])
    return np.digitize(centers[:, axis], edges)


def synthetic() -> dict[str, trimesh.Trimesh]:
    """Synthetic meshes: icospheres of growing size and a 12-face box (huge triangles)."""
    return {
        "icosphere(5)": trimesh.creation.icosphere(subdivisions=5),
        "icosphere(6)": trimesh.creation.icosphere(subdivisions=6),
        "icosphere(7)": trimesh.creation.icosphere(subdivisions=7),
        "box (12 faces)": trimesh.creation.box(extents=(2.0, 1.5, 1.0)),
    }


def shared(big: bool) -> dict[str, trimesh.Trimesh]:
    """Shared-data meshes when MESHSEG_DATA is set; raises when a file is missing."""
    root = os.environ.get("MESHSEG_DATA")
    if not root:
        return {}
    files = dict(SHARED, **(BIG if big else {}))
    meshes = {}
    for name, rel in files.items():
        path = Path(root) / rel
        if not path.is_file():
            raise SystemExit(f"MESHSEG_DATA={root} is set but {path} is missing")
        meshes[name] = load_mesh(path)
    return meshes


def time_render(
    mesh: trimesh.Trimesh, labels: np.ndarray, views: list, size: int, repeat: int
) -> tuple[list[float], np.ndarray]:
    """Seconds of each of ``repeat`` renders, and the last image."""
    times = []
    image = None
    for _ in range(repeat):
        start = time.perf_counter()
        image = render_labels(mesh.vertices, mesh.faces, labels, views=views, size=size)
        times.append(time.perf_counter() - start)
    return times, image


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=800, help="pixels per view (default 800)")
    parser.add_argument("--views", default="front,iso,back", help="comma-separated views")
    parser.add_argument("--repeat", type=int, default=3, help="runs per mesh (default 3)")
    parser.add_argument("--save-dir", type=Path, help="write <mesh>.png here (not the repo)")
    parser.add_argument("--big", action="store_true", help="add the 800k-face armadillo")
    args = parser.parse_args(argv)
    views = resolve_views(args.views)
    meshes = {**synthetic(), **shared(args.big)}
    if args.save_dir:
        args.save_dir.mkdir(parents=True, exist_ok=True)

    header = f"{'mesh':<16} {'faces':>9} {'views':>5} {'size':>5} {'best s':>8} {'median s':>9}"
    print(header)
    print("-" * len(header))
    for name, mesh in meshes.items():
        labels = band_labels(mesh)
        times, image = time_render(mesh, labels, views, args.size, args.repeat)
        print(
            f"{name:<16} {len(mesh.faces):>9,} {len(views):>5} {args.size:>5} "
            f"{min(times):>8.3f} {statistics.median(times):>9.3f}",
            flush=True,
        )
        if args.save_dir:
            stem = "_".join("".join(c if c.isalnum() else " " for c in name).split())
            save_png(args.save_dir / f"{stem}.png", image)
    return 0


if __name__ == "__main__":
    sys.exit(main())
