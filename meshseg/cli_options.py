"""Command-line options shared by the subcommands that run or check a config."""

from __future__ import annotations

import argparse
from pathlib import Path

from meshseg.errors import MeshsegError


def add_override_options(parser: argparse.ArgumentParser, scope: str = "") -> None:
    """Add ``--set STAGE.PARAM=VALUE`` (repeatable), ``--seed N`` and ``--allow-code``.

    Every subcommand that loads a config takes these; ``--allow-code`` (as
    ``args.allow_code``) lets the config name stages as ``module:Class``,
    whose modules are then imported.

    Parameters
    ----------
    parser : argparse.ArgumentParser
    scope : str
        Appended to the ``--set`` help, e.g. ``" for every run"``.
    """
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="STAGE.PARAM=VALUE",
        help=f"override a config value{scope}, e.g. --set embed.k=6 (repeatable)",
    )
    parser.add_argument("--seed", type=int, default=None, help="override the config's seed")
    parser.add_argument(
        "--allow-code",
        action="store_true",
        help="let the config name stages as module:Class, importing (running) that code; "
        "only for configs you trust (installed plugins need no permission)",
    )


def add_cluster_options(parser: argparse.ArgumentParser) -> None:
    """Add ``--scheduler``, ``--scheduler-file`` and ``--local-cluster`` (one of them).

    The subcommands that run many meshes (``batch``, ``benchmark``) take
    these to run on a Dask cluster instead of local processes
    (:func:`meshseg.batch.dask_executor.connect`); :func:`on_cluster` tells
    whether one was given.
    """
    dask = parser.add_argument_group(
        "Dask cluster (pip install 'meshseg[dask]'; inputs and -o must be the same paths on "
        "every worker)"
    )
    where = dask.add_mutually_exclusive_group()
    where.add_argument("--scheduler", metavar="ADDRESS", help="run on it: tcp://host:8786")
    where.add_argument(
        "--scheduler-file", metavar="FILE", help="run on the scheduler that wrote FILE"
    )
    where.add_argument(
        "--local-cluster",
        type=int,
        metavar="N",
        help="run on a Dask LocalCluster of N worker processes on this machine",
    )


def on_cluster(args: argparse.Namespace) -> bool:
    """Whether ``args`` name a Dask cluster (:func:`add_cluster_options`)."""
    return bool(
        getattr(args, "scheduler", None)
        or getattr(args, "scheduler_file", None)
        or getattr(args, "local_cluster", None)
    )


def check_cluster_options(args: argparse.Namespace) -> None:
    """Refuse bad cluster options before any work, with one line each.

    ``--local-cluster`` below 1, a ``--scheduler-file`` that does not exist,
    or any cluster option without Dask installed (the message says how to
    install it).

    Raises
    ------
    MeshsegError
    """
    local = getattr(args, "local_cluster", None)
    if local is not None and local < 1:
        raise MeshsegError(f"--local-cluster {local}: give 1 or more")
    if on_cluster(args):
        from meshseg.batch.dask_executor import import_distributed

        import_distributed()
    scheduler_file = getattr(args, "scheduler_file", None)
    if scheduler_file and not Path(scheduler_file).is_file():
        raise MeshsegError(f"--scheduler-file {scheduler_file}: no such file")
