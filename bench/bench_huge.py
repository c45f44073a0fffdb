"""Earlier code against this checkout at 3.2M and 12.8M faces: per stage, seconds and memory.

Each mesh runs the default config (``meshseg segment``'s work: read, the
input check, the stages, write the outputs) in fresh processes, in turns:

``base``
    the code of a git worktree of an earlier commit (``--base``), imported
    from a folder that maps its ``pipeline/`` and ``stages/`` folders to
    ``meshseg.pipeline`` and ``meshseg.stages`` as the install does;
``now``
    the code of this checkout, or of another worktree (``--now``; a
    checkout others edit holds their unfinished work too).

The two alternate, ``--repeat`` times each (``base``, ``now``, ``base``,
``now``, ...), so a change of the load on a shared machine falls on both
alike; the load average is printed beside every run. Each row is the best
of the repeats (load only ever adds time); peak memory is the largest
resident set seen (sampled every 10 ms, and the process's high-water mark
for the total), per row. The rows: ``read``; ``check``, the input check
before the first stage; every stage (the per-component stages together);
``between``, the time between stages and after the last (mapping labels
back); ``write``; ``total``.
The last column is base / now (above 1: now is faster or smaller). The
labels of every run (the ``.seg`` file) must be byte-identical between the
two; a difference is reported.

Meshes: the 800k-face armadillo of ``$MESHSEG_DATA/meshes`` subdivided once
(3.2M faces, as ``bench_scale.py`` makes it) and twice (12.8M faces), by
``trimesh``, cached in ``$MESHSEG_BENCH_CACHE`` or the temp folder (made
once, about 30 s; the 12.8M file is 243 MB).

    git worktree add /tmp/meshseg-base <commit>
    MESHSEG_DATA=/work/shared/data .venv/bin/python bench/bench_huge.py \\
        --base /tmp/meshseg-base --repeat 3
    # the last commit alone, without uncommitted edits of this checkout:
    git worktree add /tmp/meshseg-now HEAD
    MESHSEG_DATA=/work/shared/data .venv/bin/python bench/bench_huge.py \\
        --base /tmp/meshseg-base --now /tmp/meshseg-now --repeat 3
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import resource
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

#: name of the 12.8M-face mesh in the cache folder
HUGE_NAME = "armadillo_subdiv4_12800k.ply"
#: name of the row for the time from reading to the first stage: the input check
CHECK_ROW = "check"
#: name of the row for the time between stages and after the last (labels mapped back)
REST_ROW = "between"


def _rss_mb() -> float:
    """Resident set size of this process now, MB."""
    with open("/proc/self/statm") as statm:
        return int(statm.read().split()[1]) * resource.getpagesize() / 2**20


def _peak_mb() -> float:
    """High-water resident set size of this process, MB."""
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


class Phases:
    """Wall seconds and peak sampled RSS of named phases, one after another."""

    def __init__(self) -> None:
        self.rows: list[list] = []  # [name, seconds, peak MB]
        self._name = None
        self._start = 0.0
        self._peak = 0.0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)
        self._thread.start()

    def _sample(self) -> None:
        while not self._stop.wait(0.01):
            rss = _rss_mb()
            with self._lock:
                self._peak = max(self._peak, rss)

    def begin(self, name: str) -> None:
        """End the current phase (if any) and start ``name``."""
        now = time.perf_counter()
        rss = _rss_mb()
        with self._lock:
            if self._name is not None:
                self.rows.append([self._name, now - self._start, max(self._peak, rss)])
            self._name, self._start, self._peak = name, now, rss

    def rename(self, name: str) -> None:
        """Give the current phase another name."""
        with self._lock:
            self._name = name

    def end(self) -> None:
        """End the current phase and the sampling."""
        self.begin("")
        self._stop.set()
        self._thread.join()


def segment_run(mesh_path: Path, outdir: Path) -> dict:
    """What ``meshseg segment`` does with the default config, phase by phase."""
    from meshseg.api import resolve_config
    from meshseg.io.meshes import load_mesh
    from meshseg.outputs import package_versions, write_outputs
    from meshseg.pipeline.runner import Pipeline, RunHooks
    from meshseg.runtime import keep_freed_memory, prefer_small_pages, run_blas_threads

    class Hooks(RunHooks):
        def __init__(self, phases: Phases) -> None:
            self.phases = phases
            self.group: list[str] = []  # the stages running now (a per-component group)

        def before_stage(self, index, stage, faces) -> None:
            if not self.group:
                self.phases.begin(stage.name)
            self.group.append(stage.name)

        def after_stage(self, index, stage, faces, seconds) -> None:
            if stage.name in self.group[:-1] or len(self.group) == 1:
                names = list(dict.fromkeys(self.group))
                self.phases.rename(names[0] if len(names) == 1 else f"{names[0]}-{names[-1]}")
                self.group.clear()
                self.phases.begin(REST_ROW)

    prefer_small_pages()
    keep_freed_memory()
    pipeline = Pipeline.from_spec(resolve_config("default", []))
    phases = Phases()
    start = time.perf_counter()
    phases.begin("read")
    mesh = load_mesh(mesh_path)
    phases.begin(CHECK_ROW)
    with run_blas_threads(1):
        result = pipeline.run(mesh, hooks=Hooks(phases))
    phases.begin("write")
    report = dict(result.report, mesh=str(mesh_path), versions=package_versions())
    write_outputs(outdir, mesh_path.stem, mesh, result, report=report)
    phases.end()
    total = time.perf_counter() - start
    # the per-component stages run interleaved: group them, then sum rows of one name
    rows: dict[str, list[float]] = {}
    for name, seconds, peak in phases.rows:
        row = rows.setdefault(name, [0.0, 0.0])
        row[0] += seconds
        row[1] = max(row[1], peak)
    seg = outdir / f"{mesh_path.stem}.seg"
    return {
        "faces": len(mesh.faces),
        "k": result.k,
        "rows": rows,
        "total": total,
        "peak_mb": _peak_mb(),
        "seg_md5": hashlib.md5(seg.read_bytes()).hexdigest(),
    }


def import_folder(worktree: Path, into: Path) -> Path:
    """A folder under ``into`` from which ``import meshseg`` gets ``worktree``'s code.

    The install maps ``pipeline/`` and ``stages/`` to ``meshseg.pipeline``
    and ``meshseg.stages``; the folder's ``meshseg`` holds links to every
    entry of the worktree's ``meshseg/`` and to those two.
    """
    package = into / "meshseg"
    package.mkdir(parents=True)
    for entry in (worktree / "meshseg").iterdir():
        if entry.name not in ("__pycache__", "pipeline", "stages"):
            (package / entry.name).symlink_to(entry)
    for name in ("pipeline", "stages"):
        (package / name).symlink_to(worktree / name)
    return into


def run_child(mesh_path: Path, pythonpath: Path | None) -> dict:
    """One :func:`segment_run` in a fresh interpreter, with ``pythonpath`` first on its path."""
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = str(pythonpath)
    else:
        env.pop("PYTHONPATH", None)
    with tempfile.TemporaryDirectory(prefix="bench_huge_") as outdir:
        command = [sys.executable, __file__, "--child", str(mesh_path), "--outdir", outdir]
        # started from the temp folder, so the checkout's own folder is not on the path
        done = subprocess.run(command, capture_output=True, text=True, env=env, cwd=outdir)
    if done.returncode != 0:
        raise RuntimeError(f"run on {mesh_path} failed:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def meshes() -> list[tuple[str, Path]]:
    """(name, path) of the 3.2M and 12.8M-face meshes, made on first use."""
    from bench_scale import ARMADILLO, cache_dir, subdivided

    data = os.environ.get("MESHSEG_DATA")
    armadillo = Path(data or "") / "meshes" / ARMADILLO
    if not data or not armadillo.is_file():
        raise SystemExit(
            f"set MESHSEG_DATA to the shared data folder (with meshes/{ARMADILLO}); got {data!r}"
        )
    big = subdivided(armadillo)
    huge = cache_dir() / HUGE_NAME
    if not huge.is_file():
        import trimesh

        print(f"making {huge} from {big.name} (once) ...", flush=True)
        mesh = trimesh.load(big, process=False).subdivide()
        partial = huge.with_suffix(f".{os.getpid()}.partial")
        partial.write_bytes(mesh.export(file_type="ply"))
        partial.replace(huge)  # atomic: a half-written file is never taken for the cache
    return [("armadillo 3.2M", big), ("armadillo 12.8M", huge)]


def load() -> str:
    """The 1, 5 and 15-minute load averages."""
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def table(name: str, runs: dict[str, list[dict]]) -> str:
    """Rows of best seconds and peak MB, base beside now, with base / now."""
    base, now = runs["base"], runs["now"]
    names: list[str] = []
    for run in base + now:
        for row in run["rows"]:
            if row not in names:
                names.append(row)
    lines = [
        f"{name}: {now[0]['faces']} faces, k = {base[0]['k']} (base), {now[0]['k']} (now)",
        f"  {'':<16}{'base s':>9}{'now s':>9}{'ratio':>7}   "
        f"{'base MB':>8}{'now MB':>8}{'ratio':>7}",
    ]

    for row in names:
        b = [r["rows"][row] for r in base if row in r["rows"]]
        n = [r["rows"][row] for r in now if row in r["rows"]]
        bs, ns = min(x[0] for x in b), min(x[0] for x in n)
        bm, nm = max(x[1] for x in b), max(x[1] for x in n)
        lines.append(
            f"  {row:<16}{bs:9.2f}{ns:9.2f}{bs / max(ns, 1e-9):7.2f}   "
            f"{bm:8.0f}{nm:8.0f}{bm / max(nm, 1e-9):7.2f}"
        )
    bt, nt = min(r["total"] for r in base), min(r["total"] for r in now)
    bp, np_ = max(r["peak_mb"] for r in base), max(r["peak_mb"] for r in now)
    lines.append(
        f"  {'total':<16}{bt:9.2f}{nt:9.2f}{bt / nt:7.2f}   {bp:8.0f}{np_:8.0f}{bp / np_:7.2f}"
    )
    lines.append(
        "  totals, run by run (s): base "
        + " ".join(f"{r['total']:.1f}" for r in base)
        + "; now "
        + " ".join(f"{r['total']:.1f}" for r in now)
    )
    seg = {r["seg_md5"] for r in base + now}
    lines.append(
        "  labels: the same .seg in every run"
        if len(seg) == 1
        else f"  labels: DIFFER ({len(seg)} distinct .seg files)"
    )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", type=Path, help="git worktree of the code to compare with")
    parser.add_argument(
        "--now",
        type=Path,
        help="git worktree of the code to measure (default: this checkout, as installed)",
    )
    parser.add_argument("--repeat", type=int, default=3, help="runs of each, in turns")
    parser.add_argument("--only", choices=("3.2M", "12.8M"), help="run one of the meshes")
    parser.add_argument("--child", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--outdir", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child is not None:
        print(json.dumps(segment_run(args.child, args.outdir)))
        return
    for option, folder in (("--base", args.base), ("--now", args.now)):
        if (folder is not None or option == "--base") and not (
            folder is not None and (folder / "meshseg" / "__init__.py").is_file()
        ):
            raise SystemExit(
                f"{option} must be a git worktree of meshseg "
                "(git worktree add /tmp/meshseg-base <commit>)"
            )
    chosen = [(n, p) for n, p in meshes() if args.only is None or n.endswith(args.only)]
    print(f"load average before: {load()}")
    with tempfile.TemporaryDirectory(prefix="bench_huge_base_") as tmp:
        base_path = import_folder(args.base.resolve(), Path(tmp) / "base")
        now_path = import_folder(args.now.resolve(), Path(tmp) / "now") if args.now else None
        for name, path in chosen:
            runs: dict[str, list[dict]] = {"base": [], "now": []}
            for i in range(args.repeat):
                for label, pythonpath in (("base", base_path), ("now", now_path)):
                    before = load()
                    run = run_child(path, pythonpath)
                    runs[label].append(run)
                    print(
                        f"  {name} {label} run {i + 1}: {run['total']:.2f} s, "
                        f"{run['peak_mb']:.0f} MB (load before {before}, after {load()})",
                        flush=True,
                    )
            print(table(name, runs), flush=True)
    print(f"load average after: {load()}")


if __name__ == "__main__":
    main()
