"""Benchmark ``meshseg batch`` on the Princeton subset (issue 11): 1 job against 2.

Runs the 38 meshes of ``$MESHSEG_DATA/psb/off`` through ``meshseg batch`` as a
process, once per job count, each into a fresh output folder, and prints wall
time, meshes per minute and the speed-up over one job side by side, with the
load average before and after (the machine may be shared). Each run must
finish with every mesh ``done``, and the labels of every job count must be
byte-identical.

    MESHSEG_DATA=/path/to/shared/data .venv/bin/python bench/bench_batch.py
    .venv/bin/python bench/bench_batch.py --data /path/to/psb/off --jobs 1 2 4 -c paper

Without ``--data``, ``MESHSEG_DATA`` must be set; set but missing, it fails loudly.
"""

from __future__ import annotations

import argparse
import os
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def psb_folder(given: str | None) -> Path:
    if given:
        path = Path(given)
    else:
        value = os.environ.get("MESHSEG_DATA")
        if not value:
            sys.exit("bench_batch: set MESHSEG_DATA to the shared data folder, or give --data")
        path = Path(value) / "psb" / "off"
    if not path.is_dir() or not any(path.glob("*.off")):
        raise SystemExit(f"bench_batch: {path} is missing or holds no .off files")
    return path


def run(folder: Path, out: Path, jobs: int, config: str) -> float:
    cmd = [sys.executable, "-m", "meshseg.cli", "batch", str(folder), "-c", config]
    cmd += ["-o", str(out), "--jobs", str(jobs)]
    tick = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - tick
    if proc.returncode != 0:
        raise SystemExit(f"bench_batch: {' '.join(cmd)} exited {proc.returncode}:\n{proc.stderr}")
    db = sqlite3.connect(out / "meshseg-batch.sqlite")
    statuses = [s for (s,) in db.execute("SELECT status FROM meshes")]
    db.close()
    if set(statuses) != {"done"}:
        raise SystemExit(f"bench_batch: jobs {jobs}: not every mesh done: {statuses}")
    return wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", help="folder of meshes (default: $MESHSEG_DATA/psb/off)")
    parser.add_argument("--jobs", type=int, nargs="+", default=[1, 2])
    parser.add_argument("-c", "--config", default="default")
    args = parser.parse_args()
    folder = psb_folder(args.data)
    meshes = sorted(folder.glob("*.off"))
    print(f"{len(meshes)} meshes from {folder}, config {args.config}, {os.cpu_count()} CPUs")
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    walls: dict[int, float] = {}
    with tempfile.TemporaryDirectory(prefix="bench_batch.") as tmp:
        for jobs in args.jobs:
            walls[jobs] = run(folder, Path(tmp) / f"jobs{jobs}", jobs, args.config)
        first = args.jobs[0]
        for jobs in args.jobs[1:]:
            for mesh in meshes:
                a = (Path(tmp) / f"jobs{first}" / f"{mesh.stem}.seg").read_bytes()
                b = (Path(tmp) / f"jobs{jobs}" / f"{mesh.stem}.seg").read_bytes()
                if a != b:
                    raise SystemExit(
                        f"bench_batch: {mesh.name}: labels differ, jobs {first}/{jobs}"
                    )
    print(f"load average after:  {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"\n{'jobs':>4}  {'wall s':>8}  {'meshes/min':>10}  {'speed-up':>8}")
    for jobs, wall in walls.items():
        rate = 60 * len(meshes) / wall
        print(f"{jobs:>4}  {wall:8.1f}  {rate:10.1f}  {walls[args.jobs[0]] / wall:7.2f}x")
    print("labels: identical for every job count")


if __name__ == "__main__":
    main()
