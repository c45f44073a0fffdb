"""Stage-by-stage seconds of the dense path beside Liu & Zhang's Table 1.

For synthetic meshes (a body with limbs, built at the paper's face counts) or a
given mesh simplified to them, runs distance -> affinity -> embed -> seed ->
kmeans through meshseg's own pipeline and prints, side by side:

- our seconds per stage (best of ``--repeat`` runs; the machine may be shared),
- the paper's Table 1 (affinity, eigen, clustering, total; 2.8 GHz Xeon, 2004),
- the ratio paper / ours.

Each row names both face counts, the paper's and that of our mesh (the synthetic
shape is built within a few per cent of it; ``--mesh`` simplifies to it).

    .venv/bin/python bench/bench_table1.py
    .venv/bin/python bench/bench_table1.py --mesh $MESHSEG_DATA/meshes/horse.off
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import meshseg
from meshseg.algorithms.decimation import simplify_mesh
from meshseg.io.meshes import load_mesh

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from shapes import body_with_limbs

#: Liu & Zhang 2004, Table 1: faces -> (affinity, eigen, clustering, total) seconds.
PAPER = {
    496: (0.17, 0.16, 0.02, 0.35),
    800: (0.51, 0.37, 0.03, 0.91),
    1200: (1.7, 0.52, 0.09, 2.31),
    1619: (2.7, 1.1, 0.17, 3.97),
    2000: (4.76, 1.44, 0.29, 6.49),
    4000: (21.35, 6.5, 1.72, 29.57),
}
STAGES = ["distance", "affinity", {"embed": {"k": 6}}, "seed", "kmeans"]


def stage_seconds(mesh, repeat: int) -> dict[str, float]:
    """Best-of-``repeat`` seconds per stage for the dense path on ``mesh``."""
    best: dict[str, float] = {}
    pipeline = meshseg.Pipeline.from_dict({"seed": 0, "stages": STAGES})
    for _ in range(repeat):
        report = pipeline.run(mesh, hooks=meshseg.RunHooks()).report
        for record in report["stages"]:
            name = record["stage"]
            best[name] = min(best.get(name, float("inf")), record["seconds"])
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mesh", help="simplify this mesh to each size instead of a synthetic one")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    source = load_mesh(args.mesh) if args.mesh else None
    print(f"load average before: {os.getloadavg()[0]:.2f}; best of {args.repeat} runs")
    header = (
        f"{'paper':>6} {'ours':>6} | "
        f"{'dist':>6} {'affin':>6} {'eigen':>6} {'seed+km':>7} {'total':>6} | "
        f"{'paper aff':>9} {'eigen':>6} {'clust':>6} {'total':>6} | {'aff x':>6} {'eig x':>6} "
        f"{'clu x':>6} {'total x':>7}"
    )
    print(header)
    print("-" * len(header))
    for faces, (p_aff, p_eig, p_clu, p_tot) in PAPER.items():
        if source is None:
            mesh, _ = body_with_limbs(5, faces)
        else:
            mesh = simplify_mesh(source, faces)
        s = stage_seconds(mesh, args.repeat)
        aff = s["distance"] + s["affinity"]
        eig = s["embed"]
        clu = s["seed"] + s["kmeans"]
        tot = aff + eig + clu
        print(
            f"{faces:>6} {len(mesh.faces):>6} | "
            f"{s['distance']:6.3f} {s['affinity']:6.3f} {eig:6.3f} "
            f"{clu:7.3f} {tot:6.3f} | {p_aff:9.2f} {p_eig:6.2f} {p_clu:6.2f} {p_tot:6.2f} | "
            f"{p_aff / aff:6.1f} {p_eig / eig:6.1f} {p_clu / max(clu, 1e-4):6.1f} "
            f"{p_tot / tot:7.1f}"
        )
    print("target: 4000 faces through distance -> kmeans under 1.5 s")


if __name__ == "__main__":
    t0 = time.perf_counter()
    main()
    print(f"bench time {time.perf_counter() - t0:.1f} s")
