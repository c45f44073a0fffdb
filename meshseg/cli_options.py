"""Command-line options shared by the subcommands that run or check a config."""

from __future__ import annotations

import argparse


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
