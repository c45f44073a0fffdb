"""Affinity stage: face-to-face distances to a Gaussian affinity matrix ``W``.

The paper's kernel is ``W = exp(-dist / (2 sigma^2))`` with ``sigma`` the mean
of all pairwise distances. Taken literally that kernel depends on the scale of
the distances: when their mean is about 30, ``W`` lies between roughly 0.96
and 1, almost flat. The scale-free kernels ``exp(-dist^2 / (2 sigma^2))``
("gaussian") and ``exp(-dist / sigma)`` ("laplace") are offered beside it.
"""

from __future__ import annotations

import numpy as np

from meshseg.errors import StageError
from meshseg.pipeline.params import Param
from meshseg.pipeline.stage import COMPONENT_SCOPE, Stage
from meshseg.pipeline.state import State

KERNELS = ("literal", "gaussian", "laplace")

#: ``-log W`` is proportional to ``distance ** DISTANCE_POWER[kernel]``.
DISTANCE_POWER = {"literal": 1.0, "gaussian": 2.0, "laplace": 1.0}


def mean_distance(distances: np.ndarray) -> float:
    """Mean of all n^2 entries (the paper's ``sigma``), accumulated in float64."""
    n = distances.shape[0]
    if n == 0:
        return 0.0
    total = 0.0
    step = max(1, 2**22 // max(n, 1))
    for start in range(0, n, step):
        total += float(distances[start : start + step].sum(dtype=np.float64))
    return total / (n * n)


def affinity_matrix(
    distances: np.ndarray,
    kernel: str = "laplace",
    sigma: float | None = None,
    out: np.ndarray | None = None,
) -> tuple[np.ndarray, float]:
    """Turn distances into affinities.

    Parameters
    ----------
    distances : (n, n) float32
        Symmetric face-to-face distances, zero diagonal.
    kernel : {"literal", "gaussian", "laplace"}
        ``exp(-d / (2 s^2))``, ``exp(-d^2 / (2 s^2))`` or ``exp(-d / s)``.
    sigma : float, optional
        Kernel width; default the mean of all pairwise distances.
    out : (n, n) float32, optional
        Where to write ``W``; pass ``distances`` itself to work in place.

    Returns
    -------
    W : (n, n) float32
        Affinities in (0, 1], ones on the diagonal.
    sigma : float
        The width used.
    """
    if kernel not in KERNELS:
        raise ValueError(f"kernel must be one of {KERNELS}; got {kernel!r}")
    if sigma is None:
        sigma = mean_distance(distances)
    if not sigma > 0:
        # every distance is zero (a single face, or a perfectly flat patch with delta=0)
        sigma = 1.0
    if out is None:
        out = np.empty_like(distances, dtype=np.float32)
    if kernel == "literal":
        np.multiply(distances, np.float32(-1.0 / (2.0 * sigma * sigma)), out=out)
    elif kernel == "gaussian":
        np.multiply(distances, distances, out=out)
        np.multiply(out, np.float32(-1.0 / (2.0 * sigma * sigma)), out=out)
    else:
        np.multiply(distances, np.float32(-1.0 / sigma), out=out)
    np.exp(out, out=out)
    return out, float(sigma)


class AffinityStage(Stage):
    """Gaussian affinity W from face distances (Liu & Zhang, section 3.1)."""

    scope = COMPONENT_SCOPE
    requires = ("distances",)
    provides = ("affinity", "distance_power")
    params = {
        "kernel": Param(
            str,
            "laplace",
            "literal: exp(-d/(2s^2)) as printed in the paper; gaussian: exp(-d^2/(2s^2)); "
            "laplace: exp(-d/s)",
            choices=KERNELS,
        ),
        "sigma": Param(
            float,
            "mean",
            "kernel width s; 'mean' = the mean of all pairwise distances (the paper's choice)",
            low=0.0,
            low_open=True,
            literals=("mean",),
        ),
        "keep_distances": Param(
            bool,
            False,
            "keep the distance matrix for later stages (costs one more n x n float32 matrix)",
        ),
    }

    def run(self, state: State) -> State:
        distances = state.distances
        if distances is None:
            raise StageError("no distances to turn into affinities; add a 'distance' stage first")
        sigma = None if self.sigma == "mean" else float(self.sigma)
        out = None if self.keep_distances else distances
        state.affinity, used = affinity_matrix(distances, self.kernel, sigma, out=out)
        state.distance_power = DISTANCE_POWER[self.kernel]
        if not self.keep_distances:
            state.distances = None
        state.notes["sigma"] = round(used, 6)
        return state
