"""Hierarchical segmentation of a large mesh: seconds per level and peak memory.

Runs ``configs/hierarchical-large.yaml`` (depth 3) on the 800k-face armadillo
when ``MESHSEG_DATA`` is set (failing loudly if the file is missing), or on a
synthetic 400k-face body with jointed limbs otherwise, in a fresh subprocess so
the peak memory is the run's own. Prints reading, the top-level pipeline, each
recursion level and writing, beside the targets (30 s, 3 GB).

    .venv/bin/python bench/bench_hierarchy.py [--mesh PATH] [--depth 3]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET_SECONDS = 30.0
TARGET_GB = 3.0


def default_mesh(workdir: Path) -> Path:
    """The 800k armadillo from the shared data, or a synthetic mesh written to ``workdir``."""
    data = os.environ.get("MESHSEG_DATA")
    if data:
        path = Path(data) / "meshes" / "armadillo_subdiv2_800k.ply"
        if not path.is_file():
            raise SystemExit(f"MESHSEG_DATA={data} is set but {path} is missing")
        return path
    sys.path.insert(0, str(ROOT / "tests"))
    from shapes import limbs_with_joints

    mesh, _, _ = limbs_with_joints(4, 400_000)
    path = workdir / "synthetic_400k.ply"
    path.write_bytes(mesh.export(file_type="ply"))
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mesh", type=Path)
    parser.add_argument("--depth", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        workdir = Path(tmp)
        mesh = args.mesh or default_mesh(workdir)
        out = workdir / "out"
        command = [
            sys.executable,
            "-m",
            "meshseg.cli",
            "segment",
            str(mesh),
            "-q",
            "-o",
            str(out),
            "-c",
            "hierarchical-large",
            "--set",
            f"recurse.max_depth={args.depth}",
        ]
        tick = time.perf_counter()
        subprocess.run(command, check=True)
        wall = time.perf_counter() - tick
        peak_gb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1e6
        report = json.loads((out / f"{mesh.stem}.json").read_text())
        tree = json.loads((out / f"{mesh.stem}.tree.json").read_text())["nodes"]
    print(f"mesh {mesh.name}: {report['n_faces']} faces, depth {args.depth}")
    print(f"  read            {report['read_seconds']:7.2f} s")
    for record in report["stages"]:
        if record["stage"] != "recurse":
            print(f"  {record['stage']:<15} {record['seconds']:7.2f} s")
        else:
            for level, seconds in enumerate(record["notes"]["per_level_seconds"][1:], 1):
                at_level = [n for n in tree if n["depth"] == level]
                split = sum(1 for n in at_level if n["children"])
                stops = sorted({n["stop"] for n in at_level if n["stop"]})
                print(
                    f"  level {level} -> {level + 1}    {seconds:7.2f} s  ({len(at_level)} "
                    f"segments, {split} split; stops: {', '.join(stops) or '-'})"
                )
    print(f"  write           {report['write_seconds']:7.2f} s")
    leaves = sum(1 for n in tree if not n["children"])
    print(
        f"total {wall:.1f} s (target {TARGET_SECONDS:.0f} s, ratio {wall / TARGET_SECONDS:.2f}); "
        f"peak memory {peak_gb:.2f} GB (target {TARGET_GB:.0f} GB); {len(tree)} nodes, "
        f"{leaves} leaves"
    )


if __name__ == "__main__":
    main()
