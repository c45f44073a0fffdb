"""One mesh's row of ``per_mesh.csv``: the columns, the status values and an empty row.

A row is a dict with the keys :data:`ROW_FIELDS` (ids, k, status and error,
the scores of :data:`meshseg.evaluation.metrics.METRIC_KEYS` for ours, the
human baseline ``human_<key>`` and the one-segment baseline
``one_segment_<key>``, seconds) plus ``stage_seconds`` (stage name to seconds)
and, once scored, ``levels`` (the scores of each tree level). The per-mesh
work (:mod:`meshseg.evaluation.run`) fills it in, and the summary and the
reports read it.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from meshseg.errors import MeshsegError
from meshseg.evaluation.dataset import MeshEntry
from meshseg.evaluation.metrics import METRIC_KEYS

#: Status of a row: every run scored, some runs failed, nothing scored.
OK, PARTIAL, FAILED = "ok", "partial", "failed"

#: Fixed leading columns of ``per_mesh.csv``; per-stage seconds follow the scores.
ROW_FIELDS: tuple[str, ...] = (
    "id",
    "category",
    "faces",
    "n_human",
    "k",
    "k_source",
    "segments",
    "human_k",
    "status",
    "error",
    *METRIC_KEYS,
    *(f"human_{k}" for k in METRIC_KEYS),
    *(f"one_segment_{k}" for k in METRIC_KEYS),
    "seconds",
    "load_seconds",
    "score_seconds",
)


def _nan_scores() -> dict[str, float]:
    return {k: float("nan") for k in METRIC_KEYS}


def error_text(exc: BaseException) -> str:
    """One line for a failure: a user error's message, else ``Type: message``."""
    text = str(exc) if isinstance(exc, MeshsegError) else f"{type(exc).__name__}: {exc}"
    return " ".join(text.split()) or type(exc).__name__


def ks_text(values: Iterable[int | None]) -> str:
    """``"5;8"`` for the ks of a mesh's runs (``auto`` for the config's own choice)."""
    return ";".join("auto" if v is None else str(v) for v in values)


def empty_row(entry: MeshEntry) -> dict[str, Any]:
    """A ``failed`` row of ``entry`` with every score undefined, to be filled in."""
    nan = float("nan")
    return {
        "id": entry.id,
        "category": entry.category,
        "faces": None,
        "n_human": len(entry.segs),
        "k": "",
        "k_source": "",
        "segments": "",
        "human_k": None,
        "status": FAILED,
        "error": "",
        **_nan_scores(),
        **{f"human_{k}": nan for k in METRIC_KEYS},
        **{f"one_segment_{k}": nan for k in METRIC_KEYS},
        "seconds": nan,
        "load_seconds": nan,
        "score_seconds": nan,
        "stage_seconds": {},
    }
