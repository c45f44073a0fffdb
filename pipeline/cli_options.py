"""Command-line options shared by the subcommands that run or check a config."""

from __future__ import annotations

import argparse


def add_override_options(parser: argparse.ArgumentParser, scope: str = "") -> None:
    """Add ``--set STAGE.PARAM=VALUE`` (repeatable) and ``--seed N`` to ``parser``.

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
