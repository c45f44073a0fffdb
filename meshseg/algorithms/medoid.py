"""The medoid of several segmentations of one mesh: the one closest to all the others.

Segmenting the same mesh on working meshes of slightly different sizes gives
results that differ by as much as the method's error (on the benchmark, 1-RI
varies by 0.03 per mesh from one working size to the next). Keeping the
segmentation that disagrees least with the rest rejects the unlucky ones
without choosing any parameter (docs/quality.md, "An ensemble over working
sizes").

Disagreement is 1 - Rand index over faces, the benchmark's headline metric.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from meshseg.errors import InternalError


def rand_disagreement(a: np.ndarray, b: np.ndarray) -> float:
    """1 - Rand index of two labelings of the same faces (0: the same partition).

    The share of face pairs that one labeling puts in one segment and the
    other apart: ``[sum C(a_i, 2) + sum C(b_j, 2) - 2 sum C(n_ij, 2)] / C(n, 2)``
    over the segment sizes ``a_i``, ``b_j`` and their overlaps ``n_ij``.

    Parameters
    ----------
    a, b : (n,) int
        Any integer labels, one per face.

    Returns
    -------
    float
        In [0, 1].
    """
    a = np.asarray(a)
    b = np.asarray(b)
    if a.shape != b.shape or a.ndim != 1:
        raise InternalError(f"two labelings of {a.shape} and {b.shape} faces cannot be compared")
    n = len(a)
    if n < 2:
        return 0.0
    _, ia = np.unique(a, return_inverse=True)
    _, ib = np.unique(b, return_inverse=True)
    ka = int(ia.max()) + 1
    overlaps = np.bincount(ia.astype(np.int64) * (int(ib.max()) + 1) + ib)

    def pairs(x: np.ndarray) -> float:
        x = x.astype(np.float64)
        return float((x * (x - 1.0) / 2.0).sum())

    disagree = pairs(np.bincount(ia, minlength=ka)) + pairs(np.bincount(ib)) - 2.0 * pairs(overlaps)
    return max(disagree, 0.0) / (n * (n - 1.0) / 2.0)


def medoid(labelings: Sequence[np.ndarray]) -> tuple[int, np.ndarray]:
    """The labeling with the least total disagreement with the others.

    Parameters
    ----------
    labelings : sequence of (n,) int
        At least one labeling of the same n faces.

    Returns
    -------
    index : int
        Position of the medoid in ``labelings``; the first of equals wins.
    disagreement : (m, m) float64
        :func:`rand_disagreement` of every pair, symmetric, zero diagonal.
    """
    m = len(labelings)
    if m == 0:
        raise InternalError("the medoid of no segmentations was asked for")
    table = np.zeros((m, m))
    for i in range(m):
        for j in range(i + 1, m):
            table[i, j] = table[j, i] = rand_disagreement(labelings[i], labelings[j])
    return int(np.argmin(table.sum(axis=1))), table
