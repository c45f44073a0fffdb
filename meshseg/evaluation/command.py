"""The ``meshseg benchmark`` command: its argument parser and what it runs.

:func:`add_benchmark_parser` adds the subcommand to :mod:`meshseg.cli`'s
parser; :func:`cmd_benchmark` runs
:func:`meshseg.evaluation.benchmark.run_benchmark` with the arguments,
prints progress and a closing line on stderr and gives the exit code. Only
the parser is built at start-up: the benchmark itself is imported when the
command runs.
"""

from __future__ import annotations

import sys
from typing import Any

from meshseg.cli_options import (
    add_cluster_options,
    add_override_options,
    check_cluster_options,
    on_cluster,
)


def add_benchmark_parser(sub: Any) -> None:
    """Add the ``benchmark`` subcommand to the ``meshseg`` argument parser's subparsers."""
    parser = sub.add_parser(
        "benchmark",
        help="segment and score a Princeton-style data set",
        description="Segment every mesh of a Princeton-style folder (off/<id>.off, "
        "seg/Benchmark/<id>/<id>_<j>.seg) with a config and score it against the human "
        "segmentations; writes per_mesh.csv, summary.md, summary.csv, run.json and seg/.",
    )
    parser.add_argument(
        "data_dir",
        metavar="DATA_DIR",
        nargs="+",
        help="Princeton-style data folder; several make one data set (e.g. psb psb-extra)",
    )
    parser.add_argument(
        "-c", "--config", default="default", help="YAML config file or shipped config name"
    )
    parser.add_argument("-o", "--outdir", required=True, help="output folder")
    parser.add_argument(
        "--k-from",
        default="model",
        metavar="segmentation|model|auto|N",
        help="number of segments: one run per human segment count (segmentation), the most "
        "common human count (model, default), the config's choice (auto), or N",
    )
    parser.add_argument(
        "--jobs",
        type=int,
        default=None,
        help="meshes segmented at once (default 1; on a cluster: at most this many, "
        "default every worker thread)",
    )
    parser.add_argument(
        "--render", action="store_true", help="also write contact_sheet.png (ours | human)"
    )
    parser.add_argument("--ids", default=None, help="only these mesh ids, e.g. 1,21,40-42")
    parser.add_argument(
        "--html",
        action="store_true",
        help="also write index.html (tables, sortable per-mesh scores) and meshes/<id>.html "
        "(ours | closest | farthest human, in the browser)",
    )
    add_override_options(parser, " for every run")
    add_cluster_options(parser)
    parser.set_defaults(func=cmd_benchmark)


def _command_line(args: Any) -> str:
    """The command line of ``args``, as ``run.json`` records it."""
    import shlex

    parts = ["meshseg", "benchmark", *map(str, args.data_dir), "-c", str(args.config)]
    parts += ["-o", str(args.outdir), "--k-from", str(args.k_from)]
    if args.jobs is not None:
        parts += ["--jobs", str(args.jobs)]
    if args.render:
        parts.append("--render")
    if args.ids:
        parts += ["--ids", args.ids]
    for item in args.overrides:
        parts += ["--set", item]
    if args.seed is not None:
        parts += ["--seed", str(args.seed)]
    if getattr(args, "allow_code", False):
        parts.append("--allow-code")
    for option in ("scheduler", "scheduler_file", "local_cluster"):
        if getattr(args, option, None):
            parts += ["--" + option.replace("_", "-"), str(getattr(args, option))]
    return shlex.join(parts)


def cmd_benchmark(args: Any) -> int:
    """Run ``meshseg benchmark``; progress on stderr, exit 0 when any mesh was scored."""
    from meshseg.evaluation.benchmark import run_benchmark
    from meshseg.evaluation.dataset import parse_ids
    from meshseg.evaluation.report import fmt

    def show(line: str) -> None:
        sys.stderr.write(line + "\n")
        sys.stderr.flush()

    check_cluster_options(args)
    executor = None
    if on_cluster(args):
        from meshseg.batch.dask_executor import connect

        executor = connect(args.scheduler, args.scheduler_file, args.local_cluster, args.jobs)
    result = run_benchmark(
        args.data_dir[0] if len(args.data_dir) == 1 else args.data_dir,
        args.config,
        args.outdir,
        k_from=args.k_from,
        n_jobs=args.jobs or 1,
        render=args.render,
        ids=parse_ids(args.ids) if args.ids else None,
        overrides=args.overrides,
        seed=args.seed,
        progress=show,
        command=_command_line(args),
        allow_code=args.allow_code,
        executor=executor,
    )
    overall = result.summary["overall"]
    show(
        f"meshseg benchmark: {result.succeeded}/{len(result.rows)} meshes scored in "
        f"{result.wall_seconds:.1f} s; 1-RI {fmt(overall['meshseg']['RI'])} "
        f"(human {fmt(overall['human']['RI'])}, one segment "
        f"{fmt(overall['one_segment']['RI'])}); wrote {result.outdir}/summary.md"
    )
    if not result.succeeded:
        show("meshseg benchmark: every mesh failed; see per_mesh.csv for the errors")
    if getattr(args, "html", False):  # the pages read what the benchmark wrote
        from meshseg.viewer.benchmark import write_benchmark_pages

        pages = write_benchmark_pages(result.outdir, result.rows, args.data_dir, progress=show)
        show(f"meshseg benchmark: wrote {pages[0]} and {len(pages) - 1} mesh pages")
    return result.exit_code
