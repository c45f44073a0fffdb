"""Segment labels, one integer per face: checking and renumbering, in one place.

Every function that takes labels from a caller (the metrics, refinement,
merging, the ``.seg`` writer) checks them with :func:`as_labels`, so a bad
array gets the same :class:`~meshseg.errors.LabelError` wherever it enters.
Two numberings are in use: :func:`renumber` (0..k-1 in order of first
appearance: what the pipeline returns, so labels do not depend on the ids a
stage happened to use) and :func:`compact` (0..k-1 in sorted id order, for
contingency tables and per-segment arrays).
"""

from __future__ import annotations

import numpy as np

from meshseg.errors import LabelError


def as_labels(
    labels: np.ndarray,
    name: str = "labels",
    n: int | None = None,
    other: str = "the mesh has {n} faces",
) -> np.ndarray:
    """Check a label array (against length ``n`` when given); return it as (n,) int64.

    Integer and boolean arrays are accepted, and float arrays whose values are
    all whole numbers. The result is ``labels`` itself when it already is int64.

    Parameters
    ----------
    labels : array-like
    name : str
        What the labels are, for the message.
    n : int, optional
        Required length (the number of faces).
    other : str
        What holds ``n`` faces, for the message; ``{n}`` is replaced.

    Raises
    ------
    LabelError
        Not a 1-D array of integers, or of another length than ``n``.
    """
    values = np.asarray(labels)
    if values.ndim != 1:
        raise LabelError(f"{name}: labels must be a 1-D array (one per face), got {values.shape}")
    if values.dtype.kind == "f":
        if not np.all(np.isfinite(values)) or not np.all(values == np.round(values)):
            raise LabelError(f"{name}: labels must be integers, got non-integer values")
    elif values.dtype.kind not in "iub":
        raise LabelError(f"{name}: labels must be integers, got dtype {values.dtype}")
    if n is not None and len(values) != n:
        raise LabelError(
            f"{name} has {len(values)} labels but {other.format(n=n)}; "
            "use labels made for the same mesh, in its face order"
        )
    return values.astype(np.int64, copy=False)


def distinct(labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct labels and where each label is among them.

    ``np.unique(labels, return_inverse=True)``, but small non-negative
    labels (the usual case: below twice their count) are counted instead of
    sorted, which on millions of faces takes a fraction of the time.

    Parameters
    ----------
    labels : (n,) int

    Returns
    -------
    ids : (k,) int
        The distinct labels, ascending.
    inverse : (n,) int64
        Index of each label in ``ids``.
    """
    labels = np.asarray(labels).reshape(-1)
    if len(labels) and labels.min() >= 0 and labels.max() < 2 * len(labels) + 1024:
        present = np.bincount(labels) > 0
        return np.flatnonzero(present), (np.cumsum(present) - 1)[labels]
    ids, inverse = np.unique(labels, return_inverse=True)
    return ids, inverse.reshape(-1).astype(np.int64, copy=False)


def renumber(labels: np.ndarray) -> np.ndarray:
    """Relabel to 0..k-1 in order of first appearance, shape (n,) int64."""
    ids, inverse = distinct(labels)
    first = np.full(len(ids), len(inverse), dtype=np.int64)
    np.minimum.at(first, inverse, np.arange(len(inverse), dtype=np.int64))
    rank = np.empty(len(first), dtype=np.int64)
    rank[np.argsort(first)] = np.arange(len(first))
    return rank[inverse]


def compact(labels: np.ndarray) -> tuple[np.ndarray, int]:
    """Labels renumbered 0..k-1 in sorted id order, shape (n,) int64, and k."""
    ids, inverse = distinct(labels)
    return inverse, len(ids)
