"""``meshseg benchmark --html``: ``index.html`` beside ``summary.md``, and a page per mesh.

Written after the benchmark, from what it wrote (``summary.md``, ``seg/<id>.seg``
and ``seg/<id>.json``) and its rows. ``index.html`` holds the summary tables
and a sortable table of the meshes with the scores against each human;
``meshes/<id>.html`` shows ours beside the closest and the farthest human
segmentation (by 1 - Rand index), colors matched to ours, with one camera.
"""

from __future__ import annotations

import html
import math
import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from meshseg.io.atomic import write_text_atomic
from meshseg.io.meshes import load_mesh
from meshseg.io.segfile import read_seg
from meshseg.viewer.model import FACE_BUDGET, Labelling
from meshseg.viewer.page import Pane, build_page

#: Scores of the per-mesh table, as (key, title).
SCORES: tuple[tuple[str, str], ...] = (
    ("RI", "1-RI"),
    ("HD", "HD"),
    ("GCE", "GCE"),
    ("LCE", "LCE"),
    ("CD", "CD"),
)


def _cell(value: Any, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return '<td class="num" data-v=""></td>'
    if isinstance(value, int | float | np.integer | np.floating):
        return f'<td class="num" data-v="{float(value)!r}">{float(value):.{digits}f}</td>'
    return f'<td data-v="{html.escape(str(value))}">{html.escape(str(value))}</td>'


def markdown_html(text: str) -> str:
    """The subset of Markdown ``summary.md`` uses: headings, bullets, tables, paragraphs."""

    def inline(s: str) -> str:
        s = html.escape(s)
        s = re.sub(r"`([^`]+)`", r"<code>\1</code>", s)
        return re.sub(r"\*([^*]+)\*", r"<em>\1</em>", s)

    out: list[str] = []
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        line = lines[i]
        if line.startswith("#"):
            level = min(len(line) - len(line.lstrip("#")), 4)
            out.append(f"<h{level}>{inline(line.lstrip('#').strip())}</h{level}>")
        elif line.startswith("|"):
            rows = []
            while i < len(lines) and lines[i].startswith("|"):
                rows.append([c.strip() for c in lines[i].strip().strip("|").split("|")])
                i += 1
            body = [r for r in rows[1:] if not all(set(c) <= set("-:") for c in r)]
            head = "".join(f"<th>{inline(c)}</th>" for c in rows[0])
            cells = "".join(
                "<tr>" + "".join(f"<td>{inline(c)}</td>" for c in r) + "</tr>" for r in body
            )
            out.append(f'<table class="md"><tr>{head}</tr>{cells}</table>')
            continue
        elif line.startswith("- "):
            items = []
            while i < len(lines) and lines[i].startswith("- "):
                items.append(f"<li>{inline(lines[i][2:])}</li>")
                i += 1
            out.append("<ul>" + "".join(items) + "</ul>")
            continue
        elif line.strip():
            para = []
            while i < len(lines) and lines[i].strip() and lines[i][0] not in "#|-":
                para.append(inline(lines[i]))
                i += 1
            out.append("<p>" + " ".join(para) + "</p>")
            continue
        i += 1
    return "\n".join(out)


def mesh_scores(mesh, ours: np.ndarray, humans: Sequence[np.ndarray]) -> list[dict[str, float]]:
    """Our scores against each human segmentation (:meth:`MeshScorer.score`)."""
    from meshseg.evaluation.metrics import MeshScorer

    scorer = MeshScorer(mesh)
    prepared = scorer.prepare(ours, "our labels")
    return [scorer.score(prepared, scorer.prepare(h, f"human {j}")) for j, h in enumerate(humans)]


def mesh_page(
    mesh,
    mesh_id: int,
    ours: np.ndarray,
    humans: Sequence[np.ndarray],
    names: Sequence[str],
    scores: Sequence[Mapping[str, float]],
    report: Mapping[str, Any] | None,
    budget: int = FACE_BUDGET,
) -> str:
    """Ours | the closest human | the farthest human (by 1-RI), colors matched to ours."""
    from meshseg.render import match_labels

    order = sorted(range(len(humans)), key=lambda j: scores[j]["RI"])
    picked = [order[0]] + ([order[-1]] if len(order) > 1 else [])
    k = int(np.unique(ours).size)
    labellings = [Labelling(f"meshseg (k={k})", ours)]
    for j, what in zip(picked, ("closest", "farthest"), strict=False):
        human = match_labels(humans[j], ours)
        count = int(np.unique(humans[j]).size)
        title = f"{what} human: {names[j]} (k={count}, 1-RI {scores[j]['RI']:.3f})"
        labellings.append(Labelling(title, human))
    panes = [Pane(item.name, i) for i, item in enumerate(labellings)]
    return build_page(
        mesh,
        labellings,
        title=f"meshseg benchmark: mesh {mesh_id}",
        panes=panes,
        report=report,
        notes=[f"{len(mesh.faces):,} faces", f"{len(humans)} human segmentations"],
        budget=budget,
    )


_SORT_SCRIPT = """
const sortBy = (th, col) => th.addEventListener("click", () => {
  const table = th.closest("table"), body = table.tBodies[0];
  const up = th.dataset.dir !== "up";
  table.querySelectorAll("th").forEach((h) => delete h.dataset.dir);
  th.dataset.dir = up ? "up" : "down";
  const key = (tr) => tr.children[col].dataset.v;
  const rows = [...body.rows].sort((a, b) => {
    const x = key(a), y = key(b), nx = parseFloat(x), ny = parseFloat(y);
    if (x === "" || y === "") return (x === "") - (y === "");
    const c = !isNaN(nx) && !isNaN(ny) ? nx - ny : x.localeCompare(y);
    return up ? c : -c;
  });
  rows.forEach((r) => body.appendChild(r));
});
document.querySelectorAll("table.sortable th").forEach(sortBy);
"""

_INDEX_CSS = """
body { font: 13px/1.4 system-ui, sans-serif; margin: 16px 24px; color: #222; }
table { border-collapse: collapse; margin: 6px 0 14px; }
td, th { border: 1px solid #ddd; padding: 2px 6px; }
th { background: #f3f3f3; }
table.sortable th { cursor: pointer; user-select: none; white-space: nowrap; }
table.sortable th[data-dir="up"]::after { content: " \\25B2"; }
table.sortable th[data-dir="down"]::after { content: " \\25BC"; }
.num { text-align: right; font-variant-numeric: tabular-nums; }
code { background: #f3f3f3; padding: 0 3px; }
"""


def index_html(summary_md: str, table: str) -> str:
    """``index.html``: the summary, then the per-mesh table; no script or style from outside."""
    return (
        '<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">'
        '<meta http-equiv="Content-Security-Policy" content="default-src \'none\'; '
        "script-src 'unsafe-inline'; style-src 'unsafe-inline'\">"
        f"<title>meshseg benchmark</title><style>{_INDEX_CSS}</style></head><body>"
        f"{markdown_html(summary_md)}"
        "<h2>Per mesh</h2><p>Click a column to sort; a mesh's id opens its page (ours, the "
        "closest and the farthest human). <em>human j</em>: our 1-RI against the mesh's "
        "j-th human segmentation.</p>"
        f"{table}<script>{_SORT_SCRIPT}</script></body></html>"
    )


def write_benchmark_pages(
    outdir: str | Path,
    rows: Sequence[Mapping[str, Any]],
    data_dir: str | Path | Sequence[str | Path],
    *,
    progress: Callable[[str], None] | None = None,
    budget: int = FACE_BUDGET,
) -> list[Path]:
    """Write ``index.html`` and ``meshes/<id>.html`` of a finished benchmark in ``outdir``.

    Parameters
    ----------
    outdir : path-like
        The benchmark's output folder (``summary.md``, ``seg/``).
    rows : sequence of dict
        The benchmark's rows (``id``, ``category``, ``faces``, ``status``, scores...).
    data_dir : path-like or sequence
        The data folders, for the meshes and the human segmentations.
    """
    from meshseg.evaluation.dataset import scan_dataset

    outdir = Path(outdir)
    ids = [int(r["id"]) for r in rows]
    entries = {e.id: e for e in scan_dataset(data_dir, ids).meshes}
    written: list[Path] = []
    table_rows: list[str] = []
    width = max((len(e.segs) for e in entries.values()), default=0)
    for row in rows:
        mesh_id = int(row["id"])
        entry = entries.get(mesh_id)
        seg = outdir / "seg" / f"{mesh_id}.seg"
        per_human: list[float | None] = [None] * width
        link = str(mesh_id)
        if entry is not None and seg.is_file() and entry.segs:
            mesh = load_mesh(entry.off)
            n = len(mesh.faces)
            ours = read_seg(seg, n)
            humans = [read_seg(p, n, mesh_name=entry.off.name) for p in entry.segs]
            names = [p.stem for p in entry.segs]
            scores = mesh_scores(mesh, ours, humans)
            for j, s in enumerate(scores):
                per_human[j] = s["RI"]
            report_path = outdir / "seg" / f"{mesh_id}.json"
            report = None
            if report_path.is_file():
                import json

                report = json.loads(report_path.read_text())
            page = mesh_page(mesh, mesh_id, ours, humans, names, scores, report, budget)
            target = outdir / "meshes" / f"{mesh_id}.html"
            target.parent.mkdir(exist_ok=True)
            write_text_atomic(target, page)
            written.append(target)
            link = f'<a href="meshes/{mesh_id}.html">{mesh_id}</a>'
            if progress:
                progress(f"meshseg benchmark --html: mesh {mesh_id} ({len(written)}/{len(rows)})")
        cells = [f'<td data-v="{mesh_id}">{link}</td>']
        cells += [_cell(row.get(key)) for key in ("category", "status")]
        cells += [_cell(row.get("faces"), 0), _cell(row.get("segments"), 0)]
        cells += [_cell(row.get("human_k"), 0)]
        cells += [_cell(row.get(key)) for key, _ in SCORES]
        cells += [_cell(row.get(f"human_{key}")) for key in ("RI",)]
        cells += [_cell(v) for v in per_human]
        table_rows.append("<tr>" + "".join(cells) + "</tr>")
    head = ["id", "category", "status", "faces", "segments", "human k"]
    head += [title for _, title in SCORES] + ["human 1-RI"]
    head += [f"human {j}" for j in range(width)]
    table = (
        '<table class="sortable" id="meshes"><thead><tr>'
        + "".join(f"<th>{html.escape(h)}</th>" for h in head)
        + "</tr></thead><tbody>"
        + "".join(table_rows)
        + "</tbody></table>"
    )
    summary = outdir / "summary.md"
    summary_md = summary.read_text() if summary.is_file() else "# meshseg benchmark\n"
    index = outdir / "index.html"
    write_text_atomic(index, index_html(summary_md, table))
    return [index, *written]
