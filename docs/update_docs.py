"""Regenerate the documentation's generated sections.

``python docs/update_docs.py`` rewrites the config reference of ``docs/configs.md`` from the
code (the same text as ``meshseg stages --markdown``).

``python docs/update_docs.py --benchmark DIR --hierarchy DIR2`` also rewrites the benchmark
tables from two runs' outputs::

    D=$MESHSEG_DATA
    meshseg benchmark $D/psb $D/psb-extra -c default --k-from auto --jobs 2 -o DIR
    meshseg benchmark $D/psb $D/psb-extra -c hierarchical --k-from auto --jobs 2 -o DIR2

The generated tables of ``docs/quality.md`` (overall, folds, per category) and the
each-person's-count table of ``docs/hierarchy.md`` come from DIR alone; the level table of
``docs/hierarchy.md`` from DIR2. Each says which command made it. Level 1 of a
hierarchical run is the flat default's labels, so the two runs must score it alike: when they do
not (one run is older than the other, or a different data set), nothing is written.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from meshseg.cli import stages_markdown
from meshseg.evaluation.report import fmt
from meshseg.pipeline.registry import default_registry

DOCS = Path(__file__).resolve().parent

#: Metrics a hierarchical run's level 1 and the flat run must agree on.
METRICS = ("RI", "HD", "GCE", "LCE", "CD")


def builtin_stage_names() -> list[str]:
    """meshseg's own stages, in the registry's order."""
    return [n for n in default_registry.names() if default_registry.source(n).package == "meshseg"]


def replace_block(text: str, name: str, body: str) -> str:
    """``text`` with the lines between the ``<!-- name:start -->`` and ``:end`` marks replaced."""
    pattern = re.compile(
        rf"(<!-- {re.escape(name)}:start -->\n).*?(<!-- {re.escape(name)}:end -->)", re.S
    )
    if not pattern.search(text):
        raise SystemExit(f"update_docs: no <!-- {name}:start/end --> markers")
    return pattern.sub(lambda m: m.group(1) + body + m.group(2), text)


def summary_section(summary_md: str, title: str) -> str:
    """The table under ``## title`` in a benchmark's ``summary.md``."""
    match = re.search(rf"^## {re.escape(title)}\n(.*?)(?=^## |\Z)", summary_md, re.S | re.M)
    if not match:
        raise SystemExit(f"update_docs: summary.md has no '## {title}' section")
    table = [line for line in match.group(1).splitlines() if line.startswith("|")]
    return "\n".join(table) + "\n"


def command_of(info: Mapping[str, Any]) -> str:
    """The run's command, with the shared data as ``$MESHSEG_DATA`` and its output as ``DIR``."""
    command = str(info["command"])
    data = os.environ.get("MESHSEG_DATA")
    if data:
        command = command.replace(str(Path(data).resolve()), "$MESHSEG_DATA")
    return re.sub(r"(-o )\S+", r"\1DIR", command)


def provenance(info: Mapping[str, Any]) -> str:
    """One line saying which command made the tables that follow."""
    return (
        f"Generated from one run (`python docs/update_docs.py`): `{command_of(info)}`, "
        f"meshseg {info['versions']['meshseg']}, {info['meshes']} meshes, "
        f"{str(info['started'])[:10]}.\n\n"
    )


def category_table(summary: Mapping[str, Any]) -> str:
    """Per category: our scores with automatic k beside people's 1-RI."""
    rows = [
        "| category | 1-RI | segments (people) | HD | GCE | LCE | CD | people's 1-RI |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for g in [*summary["categories"].values(), summary["overall"]]:
        ours = g["meshseg"]
        rows.append(
            f"| {g['group']} | {fmt(ours['RI'])} | {fmt(g['segments'], 1)} "
            f"({fmt(g['human_segments'], 1)}) | {fmt(ours['HD'])} | {fmt(ours['GCE'])} | "
            f"{fmt(ours['LCE'])} | {fmt(ours['CD'])} | {fmt(g['human']['RI'])} |"
        )
    return "\n".join(rows) + "\n"


def check_same_labels(flat: Mapping[str, Any], hierarchy: Mapping[str, Any]) -> None:
    """Stop unless the hierarchical run's level 1 scores as the flat run does."""
    if flat["ids"] != hierarchy["ids"]:
        raise SystemExit("update_docs: the two runs scored different meshes; use the same data")
    ours = flat["summary"]["overall"]
    level1 = hierarchy["summary"]["overall"]["levels"][0]
    pairs = [(k, ours["meshseg"][k], level1[k]) for k in METRICS]
    pairs.append(("segments", ours["segments"], level1["segments"]))
    for key, a, b in pairs:
        if not (a is None and b is None) and not math.isclose(a, b, rel_tol=0, abs_tol=1e-12):
            raise SystemExit(
                f"update_docs: level 1 of the hierarchical run ({key} {b}) differs from the flat "
                f"run ({a}); run both benchmarks with the same code"
            )


def load_run(outdir: Path) -> tuple[dict[str, Any], str]:
    """A benchmark output folder's ``run.json`` and ``summary.md``."""
    try:
        info = json.loads((outdir / "run.json").read_text())
        summary_md = (outdir / "summary.md").read_text()
    except OSError as exc:
        raise SystemExit(f"update_docs: {exc.filename}: {exc.strerror}") from None
    return info, summary_md


def update_config_reference() -> None:
    path = DOCS / "configs.md"
    text = replace_block(
        path.read_text(), "config-reference", stages_markdown(builtin_stage_names())
    )
    path.write_text(text)


def update_benchmark_tables(flat_dir: Path, hierarchy_dir: Path) -> None:
    flat, flat_md = load_run(flat_dir)
    hierarchy, hierarchy_md = load_run(hierarchy_dir)
    if not hierarchy["summary"]["overall"].get("levels"):
        raise SystemExit(f"update_docs: {hierarchy_dir} is not a run of a hierarchical config")
    check_same_labels(flat, hierarchy)

    quality = DOCS / "quality.md"
    text = quality.read_text()
    default = (
        provenance(flat)
        + "Overall:\n\n"
        + summary_section(flat_md, "Overall")
        + "\nBy fold (*human segments*: the mean of people's most common count):\n\n"
        + summary_section(flat_md, "Folds")
    )
    text = replace_block(text, "benchmark:default", default)
    text = replace_block(
        text, "benchmark:categories", provenance(flat) + category_table(flat["summary"])
    )
    quality.write_text(text)

    page = DOCS / "hierarchy.md"
    text = page.read_text()
    text = replace_block(
        text, "benchmark:tree", provenance(flat) + summary_section(flat_md, "Each person's count")
    )
    text = replace_block(
        text,
        "benchmark:levels",
        provenance(hierarchy) + summary_section(hierarchy_md, "Hierarchy levels"),
    )
    page.write_text(text)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--benchmark", type=Path, metavar="DIR", help="a -c default --k-from auto run"
    )
    parser.add_argument(
        "--hierarchy", type=Path, metavar="DIR", help="a -c hierarchical --k-from auto run"
    )
    args = parser.parse_args(argv)
    if (args.benchmark is None) != (args.hierarchy is None):
        parser.error(
            "give --benchmark and --hierarchy together: their tables must come from the same code"
        )
    update_config_reference()
    if args.benchmark is not None:
        update_benchmark_tables(args.benchmark, args.hierarchy)


if __name__ == "__main__":
    main(sys.argv[1:])
