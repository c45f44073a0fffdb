"""The summary of a run: per-category, per-fold and overall means of the per-mesh rows.

:func:`summarize` groups the rows (:mod:`meshseg.evaluation.row`) by
category (:func:`meshseg.evaluation.dataset.category_of`), by
cross-validation fold (:func:`meshseg.evaluation.dataset.fold_of`) and all
together, and takes the means of our scores, the human baseline and the
one-segment baseline (:data:`SOURCES`), segment counts and seconds.
:mod:`meshseg.evaluation.report` turns the summary into tables.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from meshseg.evaluation.dataset import CATEGORIES, UNKNOWN_CATEGORY, fold_of
from meshseg.evaluation.metrics import METRIC_KEYS
from meshseg.evaluation.row import FAILED, OK, PARTIAL
from meshseg.evaluation.score import COUNT_OFFSET_GROUPS

#: The three score sources of a summary, with their row titles.
SOURCES: tuple[tuple[str, str], ...] = (
    ("meshseg", "meshseg"),
    ("human", "human"),
    ("one_segment", "one segment"),
)


def _nanmean(values: Iterable[float]) -> float:
    arr = np.array([v for v in values if v is not None], dtype=np.float64)
    arr = arr[~np.isnan(arr)]
    return float(arr.mean()) if len(arr) else float("nan")


def _tree_by_count(rows: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, float]]:
    """Each person's count by how the person's count stands to ours, over meshes.

    Every mesh weighs the same, as in the ``tree`` figure: a group's ``share`` is
    the mean over meshes of its share of each mesh's people, ``contribution`` the
    mean of its 1-RI sums (the groups' contributions add up to the ``tree`` 1-RI),
    and ``RI`` their ratio, the group's own mean 1-RI.
    """
    rows = [r for r in rows if r.get("tree_by_count")]
    if not rows:
        return {}
    out = {}
    for name in COUNT_OFFSET_GROUPS:
        share = sum(r["tree_by_count"].get(name, {}).get("share", 0.0) for r in rows) / len(rows)
        total = sum(r["tree_by_count"].get(name, {}).get("RI_sum", 0.0) for r in rows)
        contribution = total / len(rows)
        if share > 0:
            out[name] = {"share": share, "contribution": contribution, "RI": contribution / share}
    return out


def _group(name: str, rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    scored = [r for r in rows if r["status"] in (OK, PARTIAL)]
    group: dict[str, Any] = {
        "group": name,
        "meshes": len(rows),
        "ok": sum(1 for r in rows if r["status"] == OK),
        "partial": sum(1 for r in rows if r["status"] == PARTIAL),
        "failed": sum(1 for r in rows if r["status"] == FAILED),
        "scored": len(scored),
        "faces": _nanmean(float(r["faces"]) for r in scored),
        "segments": _nanmean(_first_count(r["segments"]) for r in scored),
        "human_segments": _nanmean(
            float("nan") if r.get("human_k") is None else float(r["human_k"]) for r in scored
        ),
    }
    for source, _ in SOURCES:
        prefix = "" if source == "meshseg" else f"{source}_"
        group[source] = {k: _nanmean(r[f"{prefix}{k}"] for r in scored) for k in METRIC_KEYS}
    depth = max((len(r.get("levels") or []) for r in scored), default=0)
    group["levels"] = [
        {
            key: _nanmean(r["levels"][d][key] for r in scored if len(r.get("levels") or []) > d)
            for key in ("segments", *METRIC_KEYS)
        }
        for d in range(depth)
    ]
    with_tree = [r for r in scored if r.get("tree")]
    group["tree"] = (
        {key: _nanmean(r["tree"][key] for r in with_tree) for key in METRIC_KEYS}
        if with_tree
        else {}
    )
    group["tree_by_count"] = _tree_by_count(with_tree)
    group["seconds_per_mesh"] = _nanmean(r["seconds"] for r in scored)
    group["load_seconds_per_mesh"] = _nanmean(r["load_seconds"] for r in scored)
    group["score_seconds_per_mesh"] = _nanmean(r["score_seconds"] for r in scored)
    group["seconds_total"] = float(sum(r["seconds"] for r in scored))
    stages: dict[str, list[float]] = {}
    for r in scored:
        for stage, sec in r.get("stage_seconds", {}).items():
            stages.setdefault(stage, []).append(sec)
    group["stage_seconds_per_mesh"] = {s: float(np.mean(v)) for s, v in stages.items()}
    return group


def _first_count(text: Any) -> float:
    """Our segment count of a row (its first run), NaN when there is none."""
    head = str(text or "").split(";")[0]
    return float(head) if head.isdigit() else float("nan")


def summarize(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Per-category and overall means of per-mesh rows.

    Every mean is over the meshes that were scored (status ``ok`` or
    ``partial``): our scores and both baselines over the same meshes. NaN
    values (an undefined ``CD``, a human baseline of a mesh with a single
    human segmentation) are left out of a mean.

    Parameters
    ----------
    rows : sequence of dict
        Rows as in ``per_mesh.csv`` (keys
        :data:`meshseg.evaluation.row.ROW_FIELDS`, optionally ``stage_seconds``:
        stage name to seconds, and ``levels``).

    Returns
    -------
    dict
        ``{"categories": {name: group}, "folds": {"A": group, "B": group},
        "overall": group}``, categories in benchmark order; the folds (see
        :func:`meshseg.evaluation.dataset.fold_of`) only when every category
        has two meshes or more. A group has ``meshes``, ``ok``, ``partial``, ``segments`` (our mean
        count), ``human_segments`` (mean of the humans' most common count),
        ``failed``, ``scored``, ``faces`` (mean), ``meshseg``, ``human`` and
        ``one_segment`` (metric key to mean), ``seconds_per_mesh``,
        ``seconds_total``, ``stage_seconds_per_mesh`` (stage to mean seconds)
        ``levels`` (per tree level: mean ``segments`` and scores) and
        ``tree`` (each person's count: the merge tree's cut at each human
        segmentation's count, scored against it; empty without a tree) and
        ``tree_by_count`` (the same by how the person's count stands to ours:
        group to ``share``, ``contribution`` and ``RI``).
    """
    order = {name: i for i, name in enumerate((*CATEGORIES, UNKNOWN_CATEGORY))}
    by_category: dict[str, list[Mapping[str, Any]]] = {}
    for r in rows:
        by_category.setdefault(r["category"], []).append(r)
    names = sorted(by_category, key=lambda c: (order.get(c, len(order)), c))
    folds: dict[str, list[Mapping[str, Any]]] = {}
    if by_category and all(len(group) >= 2 for group in by_category.values()):
        for group in by_category.values():
            ids = [int(r["id"]) for r in group]
            for r in group:
                folds.setdefault(fold_of(int(r["id"]), ids), []).append(r)
    return {
        "categories": {c: _group(c, by_category[c]) for c in names},
        "folds": {f: _group(f"fold {f}", folds[f]) for f in sorted(folds)},
        "overall": _group("all", rows),
    }
