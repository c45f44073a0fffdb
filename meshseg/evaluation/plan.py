"""Which k each mesh runs with: ``--k-from`` and the segment counts of the human segmentations.

The number of segments comes from ``k_from``:

``"segmentation"``
    one run per distinct human segment count; each human segmentation is
    compared only with the run of its own count.
``"model"``
    the most common count among the mesh's human segmentations (ties: the one
    closest to the median, then the smaller); the data set's
    ``nSeg-ByModel`` table (:data:`meshseg.evaluation.dataset.MODEL_K_FILE`)
    is used instead when the folder has it.
``"auto"``
    no override: the config's own choice.
an integer
    that k for every mesh.

:func:`parse_k_from` checks the value, :func:`plan_ks` gives the k of each
human segmentation of one mesh (the distinct values are its runs) and
:func:`describe_k_from` the line ``summary.md`` and ``run.json`` show.
"""

from __future__ import annotations

import collections
from collections.abc import Sequence

import numpy as np

from meshseg.errors import MeshsegError
from meshseg.evaluation.dataset import MODEL_K_FILE

K_FROM_MODES = ("segmentation", "model", "auto")


def parse_k_from(value: str | int) -> str | int:
    """Check a ``--k-from`` value: ``segmentation``, ``model``, ``auto`` or a positive int.

    Raises
    ------
    MeshsegError
    """
    if isinstance(value, bool):
        raise MeshsegError(f"--k-from: {value!r} is not a mode or a number of segments")
    if isinstance(value, int | np.integer):
        if value < 1:
            raise MeshsegError(f"--k-from: {value} segments; give a number of at least 1")
        return int(value)
    text = str(value).strip().lower()
    if text in K_FROM_MODES:
        return text
    if text.isdigit() and int(text) >= 1:
        return int(text)
    raise MeshsegError(
        f"--k-from: {value!r} is not one of {', '.join(K_FROM_MODES)} or a number of segments"
    )


def segment_count(labels: np.ndarray) -> int:
    """Number of distinct labels of a segmentation (n,)."""
    return len(np.unique(np.asarray(labels)))


def model_k(counts: Sequence[int]) -> int:
    """The most common segment count; ties: closest to the median count, then the smaller.

    Parameters
    ----------
    counts : sequence of int
        Segment count of each human segmentation of one mesh.

    Raises
    ------
    MeshsegError
        When ``counts`` is empty.
    """
    if len(counts) == 0:
        raise MeshsegError("no human segmentations to take k from")
    tally = collections.Counter(int(c) for c in counts)
    top = max(tally.values())
    modes = [c for c, n in tally.items() if n == top]
    median = float(np.median(np.asarray(counts, dtype=np.float64)))
    return min(modes, key=lambda c: (abs(c - median), c))


def plan_ks(
    counts: Sequence[int], k_from: str | int, meta_k: int | None = None
) -> tuple[list[int | None], str]:
    """The k each human segmentation is compared with, and where it came from.

    Parameters
    ----------
    counts : sequence of int
        Segment count of each human segmentation of the mesh.
    k_from : str or int
        See :func:`parse_k_from`.
    meta_k : int, optional
        The data set's k "from model" for this mesh (used by ``"model"``).

    Returns
    -------
    ks : list of (int or None)
        One per human segmentation: the k of the run it is scored against
        (``None``: the config's own choice). The distinct values are the runs.
    source : str
        ``"segmentation"``, ``"meta"`` (the data set's table), ``"model"``
        (computed from ``counts``), ``"auto"`` or ``"fixed"``.
    """
    n = len(counts)
    if k_from == "segmentation":
        return [int(c) for c in counts], "segmentation"
    if k_from == "model":
        if meta_k is not None:
            return [int(meta_k)] * n, "meta"
        return [model_k(counts)] * n, "model"
    if k_from == "auto":
        return [None] * n, "auto"
    return [int(k_from)] * n, "fixed"


def describe_k_from(k_from: str | int, use_meta: bool) -> str:
    """Where the k of a run comes from, in words (``run.json``'s ``k_from_text``).

    Parameters
    ----------
    k_from : str or int
        A value checked by :func:`parse_k_from`.
    use_meta : bool
        ``"model"`` takes k from the data set's ``nSeg-ByModel`` table.
    """
    if k_from == "model":
        return (
            f"model: the data set's {MODEL_K_FILE}"
            if use_meta
            else "model: most common human segment count (ties: closest to the median, then "
            "smaller)"
        )
    if k_from == "segmentation":
        return "segmentation: one run per distinct human segment count"
    if k_from == "auto":
        return "auto: the config's own choice"
    return f"fixed: k = {k_from}"
