"""One self-contained HTML page: the mesh, its segmentations and three.js, all inside the file.

The page works from ``file://`` with no network. Binary data (positions,
faces, labels, boundary edges) and the JavaScript (three.js, OrbitControls,
the viewer's own ``app.js``) are zlib-compressed and base64-encoded into
``<script type="text/plain">`` elements. A short classic script inflates
them with the browser's ``DecompressionStream``, turns the JavaScript into
``blob:`` URLs, adds an import map for ``three`` and imports ``app.js``,
which reads the arrays as typed arrays.
"""

from __future__ import annotations

import base64
import html
import json
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from typing import Any

import numpy as np
import trimesh

from meshseg.mesh.frame import principal_frame
from meshseg.viewer.model import (
    FACE_BUDGET,
    TURNING_FACES,
    Labelling,
    PartsTree,
    boundary_edges,
    decimated_copy,
    display_mesh,
    k_curves,
    piece_boundaries,
    segment_table,
    stage_timings,
    tree_levels,
)

#: The vendored three.js release (meshseg/viewer/vendor/README.md).
THREE_VERSION = "0.182.0"

#: Budgets the page is built and tested against (bench/bench_viewer.py measures them).
PAGE_BUDGET_BYTES = 8_000_000
LOAD_BUDGET_SECONDS = 5.0

_LIBS = (
    ("lib-three-core", "vendor/three.core.min.js"),
    ("lib-three", "vendor/three.module.min.js"),
    ("lib-orbit", "vendor/OrbitControls.js"),
    ("lib-app", "app.js"),
)


def _resource(name: str) -> bytes:
    return resources.files("meshseg.viewer").joinpath(name).read_bytes()


@dataclass
class Pane:
    """One view of the page: a caption and the labelling it shows first."""

    title: str
    labelling: int


class _Blobs:
    """Compressed base64 payloads, each in its own ``<script type="text/plain">``."""

    def __init__(self) -> None:
        self.items: list[tuple[str, str]] = []

    def add(self, data: bytes, prefix: str = "d") -> str:
        name = f"{prefix}{len(self.items)}"
        self.items.append((name, base64.b64encode(zlib.compress(data, 6)).decode("ascii")))
        return name

    def array(self, values: np.ndarray, dtype: str) -> dict[str, Any]:
        arr = np.ascontiguousarray(values, dtype=dtype)
        return {"blob": self.add(arr.tobytes()), "dtype": arr.dtype.name, "length": int(arr.size)}

    def html(self) -> str:
        return "\n".join(
            f'<script type="text/plain" id="{name}">{text}</script>' for name, text in self.items
        )


def _colors(labels: np.ndarray) -> dict[str, str]:
    """Hex color of every label present, from the PNGs' palette (meshseg.render)."""
    from meshseg.render import segment_colors

    ids = np.unique(labels)
    rgb = segment_colors(ids)
    return {
        str(int(i)): "#" + "".join(f"{int(c):02x}" for c in row)
        for i, row in zip(ids, rgb, strict=True)
    }


def _json_script(data: Any) -> str:
    text = json.dumps(data, separators=(",", ":"), allow_nan=False)
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def _svg_chart(chart: Mapping[str, Any], width: int = 300, height: int = 150) -> str:
    """A small line chart as inline SVG, with the chosen k marked."""
    xs, ys = list(chart["x"]), list(chart["y"])
    pad_l, pad_r, pad_t, pad_b = 40, 8, 8, 24
    x0, x1 = min(xs), max(xs)
    y0, y1 = min([*ys, 0.0]), max(ys)
    if x1 == x0:
        x1 = x0 + 1
    if y1 == y0:
        y1 = y0 + 1

    def sx(x: float) -> float:
        return pad_l + (x - x0) / (x1 - x0) * (width - pad_l - pad_r)

    def sy(y: float) -> float:
        return height - pad_b - (y - y0) / (y1 - y0) * (height - pad_t - pad_b)

    points = " ".join(f"{sx(x):.1f},{sy(y):.1f}" for x, y in zip(xs, ys, strict=True))
    mark = chart.get("mark")
    parts = [
        f'<svg class="chart" viewBox="0 0 {width} {height}" width="{width}" height="{height}">',
        f'<line x1="{pad_l}" y1="{sy(y0):.1f}" x2="{width - pad_r}" y2="{sy(y0):.1f}" '
        'stroke="#999"/>',
        f'<line x1="{pad_l}" y1="{pad_t}" x2="{pad_l}" y2="{height - pad_b}" stroke="#999"/>',
    ]
    if mark is not None and x0 <= mark <= x1:
        parts.append(
            f'<line x1="{sx(mark):.1f}" y1="{pad_t}" x2="{sx(mark):.1f}" y2="{height - pad_b}" '
            'stroke="#d62728" stroke-dasharray="3,2"/>'
            f'<text x="{sx(mark) + 3:.1f}" y="{pad_t + 10}" fill="#d62728">k={mark}</text>'
        )
    parts.append(f'<polyline fill="none" stroke="#1f77b4" stroke-width="1.5" points="{points}"/>')
    parts += [
        f'<circle cx="{sx(x):.1f}" cy="{sy(y):.1f}" r="2" fill="#1f77b4"/>'
        for x, y in zip(xs, ys, strict=True)
    ]
    parts += [
        f'<text x="{pad_l}" y="{height - 6}">{x0:g}</text>',
        f'<text x="{width - pad_r}" y="{height - 6}" text-anchor="end">{x1:g}</text>',
        f'<text x="{(width + pad_l) / 2:.0f}" y="{height - 6}" text-anchor="middle">'
        f"{html.escape(chart['xlabel'])}</text>",
        f'<text x="{pad_l - 4}" y="{pad_t + 8}" text-anchor="end">{y1:.3g}</text>',
        f'<text x="{pad_l - 4}" y="{sy(y0):.1f}" text-anchor="end">{y0:.3g}</text>',
        "</svg>",
    ]
    caption = f"<figcaption>{html.escape(chart['title'])}</figcaption>"
    return f"<figure>{caption}{''.join(parts)}</figure>"


def _timings_html(rows: Sequence[tuple[str, float]]) -> str:
    if not rows:
        return ""
    top = max(s for _, s in rows) or 1.0
    body = "".join(
        f'<tr><td>{html.escape(name)}</td><td class="num">{seconds:.3f}</td>'
        f'<td><span class="bar" style="width:{100 * seconds / top:.0f}px"></span></td></tr>'
        for name, seconds in rows
    )
    total = sum(s for _, s in rows)
    return (
        f'<table class="timings"><tr><th>stage</th><th>s</th><th></th></tr>{body}'
        f'<tr><td>total</td><td class="num">{total:.3f}</td><td></td></tr></table>'
    )


def build_page(
    mesh: trimesh.Trimesh,
    labellings: Sequence[Labelling],
    *,
    title: str,
    panes: Sequence[Pane] | None = None,
    report: Mapping[str, Any] | None = None,
    tree: Sequence[Mapping[str, Any]] | None = None,
    levels: Sequence[int] | None = None,
    parts: PartsTree | None = None,
    notes: Sequence[str] = (),
    budget: int = FACE_BUDGET,
    turning: int = TURNING_FACES,
) -> str:
    """The HTML of a viewer page.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The full mesh the labels refer to.
    labellings : sequence of Labelling
        Every segmentation the page can show (one label per face of ``mesh``).
    title : str
    panes : sequence of Pane, optional
        The views side by side (linked cameras); default one view of labelling 0.
    report : dict, optional
        The run's JSON report: its automatic-k curves and stage timings are charted.
    tree : list of dict, optional
        The nodes of ``<stem>.tree.json``; ``levels`` then gives the index in
        ``labellings`` of level 1, 2, ...
    parts : PartsTree, optional
        The run's merge tree: the page then has a "parts" slider whose cuts it
        colors live, from ``parts.min_count`` to ``parts.n_pieces`` parts.
    notes : sequence of str
        Lines shown under the title.
    budget : int
        Face budget; above it the page draws a decimated copy (and says so).
    turning : int
        Above this many drawn faces, a copy of about this many is drawn while
        the view turns (orbit, zoom, pan), so it turns smoothly without a fast
        GPU; the full display copy is back when the mouse is released.
    """
    n_faces = len(mesh.faces)
    for item in labellings:
        if len(item.labels) != n_faces:
            raise ValueError(f"{item.name}: {len(item.labels)} labels for {n_faces} faces")
    panes = list(panes or [Pane(labellings[0].name, 0)])
    frame = principal_frame(mesh.vertices, mesh.faces)
    vertices, faces, source = display_mesh(mesh, budget)
    blobs = _Blobs()
    page_notes = list(notes)
    if source is not None:
        page_notes.append(
            f"Display copy: {len(faces):,} of {n_faces:,} faces (decimated above the "
            f"{budget:,}-face budget, labels by nearest face). Face counts, areas and "
            "boundaries below are the full mesh's."
        )
    labelled = []
    for item in labellings:
        full = np.asarray(item.labels, dtype=np.int64)
        shown = full if source is None else full[source]
        labelled.append(
            {
                "name": item.name,
                "k": int(np.unique(full[full >= 0]).size),
                "labels": blobs.array(shown, "<i4"),
                "boundary": blobs.array(boundary_edges(faces, shown), "<u4"),
                "segments": segment_table(mesh, full),
                "colors": _colors(full),
            }
        )
    meta: dict[str, Any] = {
        "title": title,
        "three": THREE_VERSION,
        "mesh": {
            "faces": n_faces,
            "vertices": len(mesh.vertices),
            "shown_faces": len(faces),
            "shown_vertices": len(vertices),
            "decimated": source is not None,
            "budget": budget,
            "frame": frame.notes,
        },
        "positions": blobs.array(frame.apply(vertices), "<f4"),
        "index": blobs.array(faces, "<u4"),
        "labellings": labelled,
        "panes": [{"title": p.title, "labelling": p.labelling} for p in panes],
        "tree": None,
        "parts": None,
    }
    if len(faces) > turning:
        light_v, light_f, light_source = decimated_copy(vertices, faces, turning)
        meta["turning"] = {
            "faces": len(light_f),
            "positions": blobs.array(frame.apply(light_v), "<f4"),
            "index": blobs.array(light_f, "<u4"),
            "source": blobs.array(light_source, "<u4"),
        }
        page_notes.append(
            f"While the view turns, a lighter copy of {len(light_f):,} faces is drawn."
        )
    if tree is not None and levels:
        level_arrays = [np.asarray(labellings[i].labels) for i in levels]
        meta["tree"] = {"nodes": tree_levels(tree, level_arrays), "levels": list(levels)}
    if parts is not None:
        if len(parts.pieces) != n_faces:
            raise ValueError(f"the merge tree has {len(parts.pieces)} pieces for {n_faces} faces")
        shown = parts.pieces if source is None else parts.pieces[source]
        edges, sides = piece_boundaries(faces, shown)
        meta["parts"] = {
            "pieces": blobs.array(shown, "<i4"),
            "n_pieces": parts.n_pieces,
            "min_count": parts.min_count,
            "present": parts.present,
            "start": parts.start,
            "merges": parts.merges.tolist(),
            "salience": parts.salience,
            "boundary": blobs.array(edges, "<u4"),
            "sides": blobs.array(sides, "<i4"),
            "segments": segment_table(mesh, parts.pieces),
            "colors": _colors(np.arange(max(parts.present, 1))),
        }
    side = []
    if report is not None:
        charts = "".join(_svg_chart(c) for c in k_curves(report))
        timings = _timings_html(stage_timings(report))
        if charts or timings:
            side.append(f'<section id="report"><h2>Run</h2>{charts}{timings}</section>')
    return _html(title, page_notes, meta, blobs, "".join(side))


def _html(title: str, notes: Sequence[str], meta: Mapping[str, Any], blobs: _Blobs, side: str):
    libs = "\n".join(
        f'<script type="text/plain" id="{name}">'
        f"{base64.b64encode(zlib.compress(_resource(path), 9)).decode('ascii')}</script>"
        for name, path in _LIBS
    )
    template = _resource("template.html").decode("utf-8")
    notes_html = "".join(f"<p>{html.escape(n)}</p>" for n in notes)
    return (
        template.replace("{{TITLE}}", html.escape(title))
        .replace("{{NOTES}}", notes_html)
        .replace("{{SIDE}}", side)
        .replace("{{CSS}}", _resource("viewer.css").decode("utf-8"))
        .replace("{{BOOT}}", _resource("boot.js").decode("utf-8"))
        .replace("{{META}}", _json_script(meta))
        .replace("{{DATA}}", blobs.html())
        .replace("{{LIBS}}", libs)
    )
