"""What a benchmark run writes: the tables, ``summary.md``, the CSVs, ``run.json`` and ``seg/``.

From the per-mesh rows (:mod:`meshseg.evaluation.row`) and their summary
(:func:`meshseg.evaluation.summary.summarize`):

- :func:`summary_markdown` is ``summary.md``, made of :func:`markdown_table`
  (overall), :func:`fold_table`, :func:`levels_table`, :func:`tree_table`,
  :func:`tree_by_count_table`, :func:`category_table` and :func:`timing_table`;
- :func:`per_mesh_csv` and :func:`summary_csv` are the CSV files, undefined
  values (NaN) as empty cells and floats in full precision;
- :func:`run_json` is ``run.json`` (NaN as null);
- :func:`write_seg_files` writes one mesh's labels, stage outputs and report
  into ``seg/`` (:func:`meshseg.outputs.write_outputs`).

Every function but :func:`write_seg_files` returns text and writes nothing.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from meshseg.evaluation.metrics import METRIC_KEYS
from meshseg.evaluation.row import OK, ROW_FIELDS
from meshseg.evaluation.summary import SOURCES
from meshseg.outputs import json_text, seg_text, write_outputs

if TYPE_CHECKING:
    from meshseg.evaluation.run import MeshOutcome

#: Metrics shown in the Markdown tables, in order.
TABLE_KEYS: tuple[str, ...] = ("RI", "HD", "GCE", "LCE", "CD")

#: Column titles of metric keys in the tables.
KEY_TITLES: dict[str, str] = {"RI": "1-RI"}


def fmt(value: float | None, digits: int = 3) -> str:
    """``value`` with ``digits`` decimals; ``n/a`` for None and NaN."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    return f"{value:.{digits}f}"


def _md(rows: Sequence[Sequence[str]], align_right_from: int = 1) -> str:
    header, *body = rows
    marks = ["---" if i < align_right_from else "---:" for i in range(len(header))]
    lines = [header, marks, *body]
    return "".join("| " + " | ".join(cells) + " |\n" for cells in lines)


def markdown_table(summary: Mapping[str, Any], keys: Sequence[str] = TABLE_KEYS) -> str:
    """The overall table, ready to paste into a README.

    ``| | 1-RI | HD | GCE | LCE | CD | seconds/mesh |`` with rows ``meshseg``,
    ``human`` and ``one segment``; lower is better for every metric.
    """
    overall = summary["overall"]
    header = ["", *(KEY_TITLES.get(k, k) for k in keys), "seconds/mesh"]
    rows = [header]
    for source, title in SOURCES:
        seconds = fmt(overall["seconds_per_mesh"], 2) if source == "meshseg" else ""
        rows.append([title, *(fmt(overall[source][k]) for k in keys), seconds])
    return _md(rows)


def category_table(
    summary: Mapping[str, Any], source: str = "meshseg", keys: Sequence[str] = TABLE_KEYS
) -> str:
    """Per-category Markdown table of one source (``meshseg``, ``human``, ``one_segment``)."""
    mine = source == "meshseg"
    header = ["category", "meshes", *(KEY_TITLES.get(k, k) for k in keys)]
    if mine:
        header += ["segments", "human segments", "seconds/mesh"]
    rows = [header]
    groups = [*summary["categories"].values(), summary["overall"]]
    for g in groups:
        meshes = str(g["scored"]) if g["scored"] == g["meshes"] else f"{g['scored']}/{g['meshes']}"
        cells = [g["group"], meshes, *(fmt(g[source][k]) for k in keys)]
        if mine:
            cells += [
                fmt(g.get("segments"), 1),
                fmt(g.get("human_segments"), 1),
                fmt(g["seconds_per_mesh"], 2),
            ]
        rows.append(cells)
    return _md(rows, align_right_from=1)


def fold_table(summary: Mapping[str, Any], keys: Sequence[str] = TABLE_KEYS) -> str:
    """Markdown table of the two cross-validation folds and the whole set (ours)."""
    header = ["", "meshes", "segments", "human segments", *(KEY_TITLES.get(k, k) for k in keys)]
    rows = [header]
    for g in [*summary["folds"].values(), summary["overall"]]:
        rows.append(
            [
                g["group"],
                str(g["scored"]),
                fmt(g["segments"], 1),
                fmt(g["human_segments"], 1),
                *(fmt(g["meshseg"][k]) for k in keys),
            ]
        )
    return _md(rows)


def tree_table(summary: Mapping[str, Any], keys: Sequence[str] = TABLE_KEYS) -> str:
    """Markdown table of each person's count (the merge tree's cuts), by fold and overall."""
    rows = [["", "meshes", *(KEY_TITLES.get(k, k) for k in keys)]]
    for g in [*summary["folds"].values(), summary["overall"]]:
        if g.get("tree"):
            rows.append([g["group"], str(g["scored"]), *(fmt(g["tree"][k]) for k in keys)])
    return _md(rows)


def tree_by_count_table(summary: Mapping[str, Any]) -> str:
    """Markdown table of each person's count by how the person's count stands to ours."""
    rows = [["person's count against ours", "share of people", "1-RI", "contribution"]]
    for name, g in summary["overall"].get("tree_by_count", {}).items():
        rows.append([name, f"{100 * g['share']:.0f} %", fmt(g["RI"]), fmt(g["contribution"])])
    return _md(rows)


def timing_table(summary: Mapping[str, Any]) -> str:
    """Mean seconds per mesh of every stage (overall), as a Markdown table."""
    stages = summary["overall"]["stage_seconds_per_mesh"]
    total = sum(stages.values()) or float("nan")
    rows = [["stage", "seconds/mesh", "share"]]
    for name, sec in stages.items():
        rows.append([name, fmt(sec, 3), f"{100 * sec / total:.0f} %"])
    return _md(rows)


def levels_table(summary: Mapping[str, Any], keys: Sequence[str] = TABLE_KEYS) -> str:
    """Markdown table of a hierarchical run: each tree level scored like the leaves."""
    header = ["level", "segments", *("1-RI" if k == "RI" else k for k in keys)]
    body = [
        [f"level {d}", fmt(level["segments"], 1), *(fmt(level[k]) for k in keys)]
        for d, level in enumerate(summary["overall"]["levels"], start=1)
    ]
    return _md([header, *body])


def summary_markdown(summary: Mapping[str, Any], info: Mapping[str, Any]) -> str:
    """The whole ``summary.md``: overall table, per-category tables, timings, failures."""
    overall = summary["overall"]
    lines = [
        "# meshseg benchmark",
        "",
        f"- data: `{info.get('data_dir', '')}`, {overall['meshes']} meshes "
        f"({overall['ok']} ok, {overall['partial']} partial, {overall['failed']} failed), "
        f"mean {fmt(overall['faces'], 0)} faces",
        f"- config: `{info.get('config_source', '')}`"
        + (f", overrides `{' '.join(info['overrides'])}`" if info.get("overrides") else ""),
        f"- k from: {info.get('k_from_text', info.get('k_from', ''))}",
        f"- jobs: {info.get('jobs', 1)}; wall time {fmt(info.get('wall_seconds'), 1)} s",
        "",
        "Errors against the human segmentations, lower is better. A mesh's score is the",
        "mean over its human segmentations, the data set's the plain mean over the meshes",
        "that were scored (CD over the values that are defined). *human*: mean over all",
        "pairs of a mesh's human segmentations; *one segment*: the whole mesh as one segment.",
        "seconds/mesh: segmentation time (all runs of the mesh), without reading and scoring.",
        "",
        "## Overall",
        "",
        markdown_table(summary).rstrip("\n"),
        "",
    ]
    if summary.get("folds"):
        lines += [
            "## Folds",
            "",
            "Fold A holds the lower half of each category's ids, fold B the rest; "
            "*human segments*: the mean of the humans' most common segment count.",
            "",
            fold_table(summary).rstrip("\n"),
            "",
        ]
    if overall.get("levels"):
        lines += ["## Hierarchy levels", "", levels_table(summary).rstrip("\n"), ""]
    if overall.get("tree"):
        lines += [
            "## Each person's count",
            "",
            "The run's merge tree cut at each human segmentation's number of parts "
            "(`Result.at(n)`), scored against that segmentation.",
            "",
            tree_table(summary).rstrip("\n"),
            "",
        ]
        if overall.get("tree_by_count"):
            lines += [
                "By how each person's count stands to ours (every mesh weighs the same; "
                "the contributions add up to the 1-RI of *all* above):",
                "",
                tree_by_count_table(summary).rstrip("\n"),
                "",
            ]
    for source, title in SOURCES:
        table = category_table(summary, source).rstrip("\n")
        lines += [f"## Per category: {title}", "", table, ""]
    lines += [
        "## Timings",
        "",
        f"- segmentation {fmt(overall['seconds_per_mesh'], 2)} s/mesh "
        f"({fmt(overall['seconds_total'], 1)} s in all), reading "
        f"{fmt(overall['load_seconds_per_mesh'], 2)} s/mesh, scoring "
        f"{fmt(overall['score_seconds_per_mesh'], 2)} s/mesh",
        f"- wall time {fmt(info.get('wall_seconds'), 1)} s for {overall['meshes']} meshes "
        f"with {info.get('jobs', 1)} job(s)",
        "",
    ]
    if overall["stage_seconds_per_mesh"]:
        lines += [timing_table(summary).rstrip("\n"), ""]
    rows = info.get("rows", [])
    bad = [r for r in rows if r["status"] != OK]
    if bad:
        lines += ["## Failures", "", "| id | category | status | error |", "|---|---|---|---|"]
        for r in bad:
            error = str(r["error"]).replace("|", "\\|")
            lines.append(f"| {r['id']} | {r['category']} | {r['status']} | {error} |")
        lines.append("")
    return "\n".join(lines)


def _csv_value(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float | np.floating):
        return "" if math.isnan(value) else repr(float(value))
    return str(value)


def _csv_text(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    for row in rows:
        writer.writerow([_csv_value(v) for v in row])
    return buffer.getvalue()


def stage_columns(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """Names of the per-stage seconds columns (``seconds_<stage>``) of ``per_mesh.csv``."""
    names: dict[str, None] = {}
    for r in rows:
        for stage in r.get("stage_seconds", {}):
            names.setdefault(stage)
    return [f"seconds_{s}" for s in names]


def per_mesh_csv(rows: Sequence[Mapping[str, Any]]) -> str:
    """``per_mesh.csv``: :data:`ROW_FIELDS`, ``tree_RI`` (each person's count: the mean 1-RI of
    the tree's cut at each person's count against that person; empty without a tree), then
    one ``seconds_<stage>`` column per stage.

    Undefined values (NaN) are empty cells; floats are written in full precision.
    """
    extra = stage_columns(rows)
    header = [*ROW_FIELDS, "tree_RI", *extra]
    body = []
    for r in rows:
        stages = r.get("stage_seconds", {})
        body.append(
            [r[k] for k in ROW_FIELDS]
            + [(r.get("tree") or {}).get("RI", float("nan"))]
            + [stages.get(c.removeprefix("seconds_"), float("nan")) for c in extra]
        )
    return _csv_text(header, body)


def summary_csv(summary: Mapping[str, Any]) -> str:
    """``summary.csv``: one line per group (categories, then ``all``) and source."""
    header = ["group", "source", "meshes", "scored", *METRIC_KEYS, "seconds_per_mesh"]
    body = []
    for g in [*summary["categories"].values(), summary["overall"]]:
        for source, _ in SOURCES:
            seconds = g["seconds_per_mesh"] if source == "meshseg" else float("nan")
            body.append(
                [g["group"], source, g["meshes"], g["scored"]]
                + [g[source][k] for k in METRIC_KEYS]
                + [seconds]
            )
    return _csv_text(header, body)


def _json_safe(value: Any) -> Any:
    """NaN to None (JSON has no NaN), recursively."""
    if isinstance(value, float | np.floating):
        return None if math.isnan(value) else float(value)
    if isinstance(value, Mapping):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    return value


def run_json(info: Mapping[str, Any]) -> str:
    """The text of ``run.json``: ``info`` with NaN as null."""
    return json_text(_json_safe(info))


@dataclass
class _RunFiles:
    """What :func:`meshseg.outputs.write_outputs` reads of a run, sent back by a worker.

    Attributes
    ----------
    labels : (n,) int64
    outputs : dict
        The stages' additions to the output set.
    report : dict
    """

    labels: np.ndarray
    outputs: dict[str, Any]
    report: dict[str, Any]


def write_seg_files(seg_dir: Path, outcome: MeshOutcome, mode: str | int) -> list[Path]:
    """Write one mesh's set into ``seg/`` as one atomic set.

    ``<id>.seg`` (the main run), the stages' outputs (``<id>.level1.seg``,
    ``<id>.tree.json``...), ``<id>_k<k>.seg`` per run in segmentation mode,
    and the report ``<id>.json`` naming them all.

    Parameters
    ----------
    seg_dir : Path
    outcome : MeshOutcome
        ``labels`` of each run, (n,) int64 by requested k; ``main_k`` the main run.
    mode : str or int
        The run's ``k_from``.

    Returns
    -------
    list of Path
        The files written; none when no run of the mesh gave labels.
    """
    if not outcome.labels:
        return []
    mesh_id, k = outcome.row["id"], outcome.main_k
    main = _RunFiles(outcome.labels[k], outcome.outputs.get(k, {}), outcome.reports.get(k, {}))
    extra = {}
    if mode == "segmentation":
        extra = {f"{mesh_id}_k{kk}.seg": seg_text(labels) for kk, labels in outcome.labels.items()}
    return write_outputs(seg_dir, str(mesh_id), None, main, ply=False, extra=extra)
