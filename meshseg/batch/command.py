"""The ``meshseg batch`` subcommand: plan, run, record, summarize.

``meshseg batch INPUTS... -c CONFIG -o OUTDIR`` segments every mesh of the
inputs into OUTDIR (mirroring the input tree), records one row per mesh in
OUTDIR's results store (:mod:`meshseg.batch.store`) and, run again, redoes
only what is not done for the same input content and config.
``meshseg batch --summary OUTDIR [--csv FILE]`` prints (exports) the rows.
"""

from __future__ import annotations

import argparse
import csv
import io
import sys
import time
from pathlib import Path
from typing import Any, TextIO

from meshseg.api import resolve_config, shipped_configs
from meshseg.batch.engine import (
    BatchTask,
    Executor,
    LocalExecutor,
    config_hash,
    error_line,
    estimate_peak,
    run_one,
    shipped_config,
)
from meshseg.batch.inputs import collect_inputs, face_count_hint
from meshseg.batch.store import (
    COLUMNS,
    DONE,
    FAILED,
    ResultsStore,
    coordinator_lock,
)
from meshseg.cli_options import (
    add_cluster_options,
    add_override_options,
    check_cluster_options,
    on_cluster,
)
from meshseg.errors import MeshsegError
from meshseg.export.command import add_export_options, export_choice
from meshseg.io.atomic import (
    check_output_dir,
    check_output_set,
    file_sha256,
    read_manifest,
    write_text_atomic,
)
from meshseg.parallel import Terminated, available_cpus
from meshseg.resources import gigabytes

#: Seconds between progress lines when stderr is not a terminal.
PROGRESS_SECONDS = 10.0


def add_batch_parser(sub: Any) -> None:
    """Register ``meshseg batch`` on the command line's subparsers."""
    bat = sub.add_parser(
        "batch",
        help="segment many meshes, in parallel and resumably",
        description=__doc__.split("\n\n")[1],
    )
    bat.add_argument("inputs", nargs="*", metavar="INPUT", help="mesh files, folders or globs")
    bat.add_argument(
        "-c",
        "--config",
        default="default",
        help=f"YAML config file or shipped config name ({', '.join(shipped_configs())}); "
        "default: default",
    )
    bat.add_argument("-o", "--outdir", help="output folder (the results store goes here too)")
    bat.add_argument(
        "--jobs", type=int, default=None, help="meshes at once (default: the CPUs available)"
    )
    bat.add_argument("--render", action="store_true", help="also write <stem>.png")
    bat.add_argument(
        "--html",
        action="store_true",
        help="also write <stem>.html, a browser viewer of each mesh (in its worker, one more "
        "file of the mesh's output set)",
    )
    add_export_options(bat)
    bat.add_argument(
        "--retry-failed", action="store_true", help="rerun only the meshes that failed before"
    )
    bat.add_argument("--summary", metavar="OUTDIR", help="print the results of a batch folder")
    bat.add_argument("--csv", metavar="FILE", help="with --summary: export every row as CSV")
    bat.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    add_cluster_options(bat)
    add_override_options(bat, " for every mesh")
    bat.set_defaults(func=cmd_batch)


def cmd_batch(args: argparse.Namespace) -> int:
    """Run a batch, or with ``--summary`` print one's results."""
    if args.summary is not None:
        if args.inputs:
            raise MeshsegError("--summary takes the batch's output folder only, no INPUTs")
        return summarize(Path(args.summary), args.csv)
    if args.csv:
        raise MeshsegError("--csv goes with --summary OUTDIR")
    if not args.outdir:
        raise MeshsegError("give the output folder with -o OUTDIR")
    if args.jobs is not None and args.jobs < 1:
        raise MeshsegError(f"--jobs {args.jobs}: give 1 or more")
    check_cluster_options(args)
    exports, parts_format = export_choice(args)
    overrides = list(args.overrides) + ([] if args.seed is None else [f"seed={args.seed}"])
    spec = resolve_config(args.config, overrides, allow_code=args.allow_code)
    outdir = check_output_dir(Path(args.outdir))
    items = collect_inputs(args.inputs, exclude=outdir)
    chash = config_hash(spec, overrides, args.render, args.html, exports, parts_format)
    stream = sys.stderr
    with coordinator_lock(outdir):
        store = ResultsStore(outdir)
        try:
            return _run_batch(args, spec, overrides, chash, outdir, items, store, stream)
        finally:
            store.close()


def _executor(args: argparse.Namespace, tasks: list[BatchTask]) -> Executor:
    """A :class:`LocalExecutor`, or with a scheduler option a connected DaskExecutor."""
    if not on_cluster(args):
        return LocalExecutor(min(args.jobs or available_cpus(), max(1, len(tasks))))
    from meshseg.batch.dask_executor import connect

    return connect(
        args.scheduler, args.scheduler_file, args.local_cluster, args.jobs, wait=bool(tasks)
    )


def _run_batch(args, spec, overrides, chash, outdir, items, store, stream) -> int:
    rows = store.rows()
    shipped = shipped_config(spec)
    exports, parts_format = export_choice(args)
    base_dir = "" if spec.base_dir is None else str(Path(spec.base_dir).resolve())
    tasks: list[BatchTask] = []
    plan: dict[str, dict[str, Any]] = {}
    skipped_done = skipped_failed = 0
    for item in items:
        content = file_sha256(item.path)
        prev = rows.get(item.rel)
        same = prev is not None and (prev["content_hash"], prev["config_hash"]) == (content, chash)
        if args.retry_failed:
            run = prev is not None and prev["status"] == FAILED
        elif same and prev["status"] == DONE and _outputs_complete(outdir, item, prev):
            run = False
        elif same and prev["status"] == FAILED:
            run = False
        else:
            run = True
        if not run:
            if prev is not None and prev["status"] == DONE:
                skipped_done += 1
            elif prev is not None and prev["status"] == FAILED:
                skipped_failed += 1
            continue
        task = BatchTask(
            rel=item.rel,
            path=str(item.path),
            outdir=str(item.outdir(outdir)),
            config=str(args.config),
            overrides=tuple(overrides),
            allow_code=bool(args.allow_code),
            render=bool(args.render),
            html=bool(args.html),
            exports=exports,
            parts_format=parts_format,
            estimate=estimate_peak(spec, face_count_hint(item.path)),
            config_data=shipped,
            config_source=spec.source,
            base_dir=base_dir,
        )
        tasks.append(task)
        plan[item.rel] = {
            "rel": item.rel,
            "input": str(item.path),
            "content_hash": content,
            "config_hash": chash,
            "estimate": task.estimate,
        }
    executor = _executor(args, tasks)
    jobs = executor.jobs
    # the memory gate is this machine's: Dask workers keep to their own --memory-limit
    budget = executor.memory_budget()
    if not args.quiet:
        note = [f"{len(items)} meshes", f"{len(tasks)} to run"]
        if skipped_done:
            note.append(f"{skipped_done} done before")
        if skipped_failed:
            note.append(f"{skipped_failed} failed before (--retry-failed reruns them)")
        if on_cluster(args):
            where = f"Dask scheduler {getattr(executor, 'address', '?')}"
            limit = f"{jobs} worker threads"
        else:
            where = f"{jobs} jobs"
            limit = "no memory limit known" if budget is None else f"memory {gigabytes(budget)}"
        stream.write(f"meshseg batch: {', '.join(note)}; {where}, {limit}\n")
        stream.flush()
    batch = store.start_batch(str(args.config), chash, jobs, sys.argv[1:])
    progress = Progress(len(tasks), stream, quiet=args.quiet)
    failed = 0
    try:
        for task, outcome in executor.map_unordered(
            run_one,
            tasks,
            budget=budget,
            cost=lambda t: t.estimate,
            started=lambda t: store.mark_running(batch, plan[t.rel]),
        ):
            if isinstance(outcome, BaseException):
                outcome = {
                    "status": FAILED,
                    "error": f"worker process died (killed, or out of memory?): "
                    f"{error_line(outcome)}",
                }
            store.record(task.rel, outcome)
            failed += outcome["status"] == FAILED
            if outcome["status"] == FAILED and not args.quiet:
                progress.note(f"meshseg batch: {task.rel}: failed: {outcome.get('error')}")
            progress.update(failed)
    except KeyboardInterrupt as exc:
        stopped = store.mark_interrupted(batch)
        what = "terminated (SIGTERM)" if isinstance(exc, Terminated) else "interrupted"
        stream.write(
            f"\nmeshseg batch: {what}; {progress.done} meshes finished and recorded, "
            f"{stopped} running were stopped (redone by the next run); every output set "
            "is complete or absent\n"
        )
        return 143 if isinstance(exc, Terminated) else 130
    store.finish_batch(batch)
    all_rows = store.rows()
    failed_total = sum(1 for item in items if all_rows.get(item.rel, {}).get("status") == FAILED)
    if not args.quiet:
        progress.finish()
        stream.write(
            f"meshseg batch: {progress.done - failed} done, {failed} failed in "
            f"{time.monotonic() - progress.start:.1f} s; results in {store.path}\n"
        )
        if failed_total:
            stream.write(
                f"meshseg batch: {failed_total} of {len(items)} meshes failed; "
                f"'meshseg batch --summary {outdir}' lists them, --retry-failed reruns them\n"
            )
    return 1 if failed_total else 0


def _outputs_complete(outdir: Path, item: Any, row: dict[str, Any]) -> bool:
    """The mesh's output set is whole (manifest hashes check out) and is the row's run."""
    folder = item.outdir(outdir)
    manifest = f"{item.stem}.json"
    if check_output_set(folder, manifest):
        return False
    outputs = read_manifest(folder / manifest) or {}
    return row.get("run_id") is not None and outputs.get("run_id") == row["run_id"]


class Progress:
    """Done, failed, remaining and the expected finish on stderr.

    A bar redrawn in place on a terminal; otherwise a plain line every
    :data:`PROGRESS_SECONDS` seconds (and after the last mesh).
    """

    def __init__(self, total: int, stream: TextIO, *, quiet: bool = False) -> None:
        self.total, self.stream, self.quiet = total, stream, quiet
        self.tty = hasattr(stream, "isatty") and stream.isatty()
        self.start = time.monotonic()
        self.done = self.failed = 0
        self._last_line = self.start

    def line(self) -> str:
        remaining = self.total - self.done
        elapsed = time.monotonic() - self.start
        text = f"{self.done - self.failed} done, {self.failed} failed, {remaining} remaining"
        if self.done and remaining:
            left = elapsed / self.done * remaining
            finish = time.strftime("%H:%M:%S", time.localtime(time.time() + left))
            text += f", finish ~{finish} (in {_duration(left)})"
        return text

    def update(self, failed: int) -> None:
        self.done += 1
        self.failed = failed
        if self.quiet:
            return
        if self.tty:
            filled = int(30 * self.done / max(self.total, 1))
            bar = "#" * filled + "-" * (30 - filled)
            self.stream.write(f"\r\x1b[K[{bar}] {self.line()}")
            self.stream.flush()
        elif time.monotonic() - self._last_line >= PROGRESS_SECONDS or self.done == self.total:
            self._last_line = time.monotonic()
            self.stream.write(f"meshseg batch: {self.line()}\n")
            self.stream.flush()

    def note(self, text: str) -> None:
        """A line of its own (a failure), above the bar on a terminal."""
        self.stream.write(("\r\x1b[K" if self.tty else "") + text + "\n")
        self.stream.flush()

    def finish(self) -> None:
        if self.tty and self.done:
            self.stream.write("\n")
            self.stream.flush()


def _duration(seconds: float) -> str:
    seconds = round(seconds)
    if seconds < 60:
        return f"{seconds}s"
    if seconds < 3600:
        return f"{seconds // 60}m{seconds % 60:02d}s"
    return f"{seconds // 3600}h{seconds % 3600 // 60:02d}m"


# --------------------------------------------------------------------------- --summary


def summary_text(rows: list[dict[str, Any]]) -> str:
    """The rows as an aligned table, then the counts."""
    head = ("mesh", "status", "faces", "k", "seconds", "peak MB", "worker", "error")
    table = [head]
    for row in rows:
        table.append(
            (
                row["rel"],
                row["status"] or "",
                "" if row["faces"] is None else str(row["faces"]),
                "" if row["k"] is None else str(row["k"]),
                "" if row["total_seconds"] is None else f"{row['total_seconds']:.2f}",
                "" if row["peak_memory"] is None else f"{row['peak_memory'] / 2**20:.0f}",
                row["worker"] or "",
                row["error"] or "",
            )
        )
    widths = [max(len(r[i]) for r in table) for i in range(len(head) - 1)]
    lines = [
        "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=False)) + "  " + r[-1] for r in table
    ]
    counts: dict[str, int] = {}
    for row in rows:
        counts[row["status"]] = counts.get(row["status"], 0) + 1
    seconds = sum(r["total_seconds"] or 0.0 for r in rows if r["status"] == DONE)
    tally = ", ".join(f"{n} {status}" for status, n in sorted(counts.items()))
    lines.append(f"{len(rows)} meshes: {tally}; {seconds:.1f} s of work in the done ones")
    return "\n".join(line.rstrip() for line in lines) + "\n"


def csv_text(rows: list[dict[str, Any]]) -> str:
    """Every column of every row as CSV (``stage_seconds`` as its JSON)."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(COLUMNS), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({c: row[c] for c in COLUMNS})
    return buffer.getvalue()


def summarize(outdir: Path, csv_file: str | None) -> int:
    """``--summary``: print the table; with ``csv_file``, also write the CSV there."""
    store = ResultsStore(outdir, create=False)
    try:
        rows = list(store.rows().values())
    finally:
        store.close()
    sys.stdout.write(summary_text(rows))
    if csv_file:
        write_text_atomic(csv_file, csv_text(rows))
        sys.stderr.write(f"meshseg batch: wrote {len(rows)} rows to {csv_file}\n")
    return 0
