"""Benchmark ``meshseg batch`` on the Princeton subset (issue 11): 1 and 2 jobs, and Dask.

Runs the 38 meshes of ``$MESHSEG_DATA/psb/off`` through ``meshseg batch`` as a
process, once per job count and once on a 2-worker Dask ``LocalCluster``
(``--scheduler``; the cluster is started first, as ``--local-cluster`` starts
one, and its start-up is printed apart), each into a fresh output folder,
and prints wall time, meshes per minute and the speed-up over one job side
by side, with the load average before and after (the machine may be shared).
Each run must finish with every mesh ``done``, and the labels of every run
must be byte-identical.

    MESHSEG_DATA=/path/to/shared/data .venv/bin/python bench/bench_batch.py
    .venv/bin/python bench/bench_batch.py --data /path/to/psb/off --jobs 1 2 4 -c paper
    .venv/bin/python bench/bench_batch.py --dask-workers 0   # no Dask column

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


def run(
    folder: Path, out: Path, jobs: int, config: str, scheduler: str = ""
) -> tuple[float, float, float]:
    """One ``meshseg batch`` process: wall seconds, and the rows' summed seconds.

    The sums are of ``total_seconds`` (a worker's whole task: read, stages,
    write) and of ``seconds`` (the stages alone), so the gap between wall x
    workers and them is what happens outside the tasks (start-up, shipping,
    scheduling).
    """
    cmd = [sys.executable, "-m", "meshseg.cli", "batch", str(folder), "-c", config]
    cmd += ["-o", str(out)]
    cmd += ["--scheduler", scheduler] if scheduler else ["--jobs", str(jobs)]
    tick = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - tick
    if proc.returncode != 0:
        raise SystemExit(f"bench_batch: {' '.join(cmd)} exited {proc.returncode}:\n{proc.stderr}")
    db = sqlite3.connect(out / "meshseg-batch.sqlite")
    statuses = [s for (s,) in db.execute("SELECT status FROM meshes")]
    task, stages = db.execute("SELECT sum(total_seconds), sum(seconds) FROM meshes").fetchone()
    db.close()
    if set(statuses) != {"done"}:
        raise SystemExit(f"bench_batch: jobs {jobs}: not every mesh done: {statuses}")
    return wall, float(task), float(stages)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", help="folder of meshes (default: $MESHSEG_DATA/psb/off)")
    parser.add_argument("--jobs", type=int, nargs="+", default=[1, 2])
    parser.add_argument("-c", "--config", default="default")
    parser.add_argument(
        "--dask-workers",
        type=int,
        default=2,
        help="worker processes of the Dask LocalCluster column (0: none; needs meshseg[dask])",
    )
    args = parser.parse_args()
    folder = psb_folder(args.data)
    meshes = sorted(folder.glob("*.off"))
    print(f"{len(meshes)} meshes from {folder}, config {args.config}, {os.cpu_count()} CPUs")
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    walls: dict[str, tuple[float, float, float]] = {}
    workers: dict[str, int] = {}
    with tempfile.TemporaryDirectory(prefix="bench_batch.") as tmp:
        for jobs in args.jobs:
            name = f"{jobs} job{'s' if jobs > 1 else ''}"
            walls[name] = run(folder, Path(tmp) / name, jobs, args.config)
            workers[name] = jobs
        if args.dask_workers:
            name = f"dask {args.dask_workers}w"
            walls[name] = run_dask(folder, Path(tmp) / name, args.dask_workers, args.config)
            workers[name] = args.dask_workers
        first, *others = walls
        for name in others:
            for mesh in meshes:
                a = (Path(tmp) / first / f"{mesh.stem}.seg").read_bytes()
                b = (Path(tmp) / name / f"{mesh.stem}.seg").read_bytes()
                if a != b:
                    raise SystemExit(f"bench_batch: {mesh.name}: labels differ, {first}/{name}")
    print(f"load average after:  {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(
        f"\n{'run':>9}  {'wall s':>8}  {'meshes/min':>10}  {'speed-up':>8}  "
        f"{'task s':>7}  {'stages s':>8}  {'busy':>5}"
    )
    for name, (wall, task, stages) in walls.items():
        rate = 60 * len(meshes) / wall
        busy = task / (wall * workers[name])
        print(
            f"{name:>9}  {wall:8.1f}  {rate:10.1f}  {walls[first][0] / wall:7.2f}x  "
            f"{task:7.1f}  {stages:8.1f}  {busy:5.0%}"
        )
    print("task s, stages s: summed over the meshes (a worker's whole task; the stages alone)")
    print("busy: task s / (wall s x workers), the share of worker time spent in tasks")
    print("labels: identical for every run")


def run_dask(folder: Path, out: Path, workers: int, config: str) -> tuple[float, float, float]:
    """``meshseg batch --scheduler`` on a LocalCluster of ``workers`` one-thread processes."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise SystemExit(
            "bench_batch: the Dask column needs pip install 'meshseg[dask]' (or --dask-workers 0)"
        ) from None
    from meshseg.batch.dask_executor import start_local_cluster

    tick = time.perf_counter()
    with start_local_cluster(workers, host="127.0.0.1") as cluster:
        print(f"dask: {workers}-worker LocalCluster up in {time.perf_counter() - tick:.1f} s")
        return run(folder, out, workers, config, scheduler=cluster.scheduler_address)


if __name__ == "__main__":
    main()
