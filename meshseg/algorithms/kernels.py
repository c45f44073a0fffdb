"""Affinity kernels: face distances to affinities in (0, 1], for the dense and Nyström paths.

The paper's kernel is ``W = exp(-dist / (2 sigma^2))`` with ``sigma`` the mean
of all pairwise distances. Taken literally that kernel depends on the scale of
the distances: when their mean is about 30, ``W`` lies between roughly 0.96
and 1, almost flat. The scale-free kernels ``exp(-dist^2 / (2 sigma^2))``
("gaussian") and ``exp(-dist / sigma)`` ("laplace") are offered beside it.

The affinity stage applies them to the whole ``(n, n)`` matrix in place
(:func:`affinity_matrix`); :mod:`meshseg.algorithms.nystrom` applies the same
arithmetic to blocks of landmark rows (:func:`kernel_function`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from meshseg.errors import MeshsegError

KERNELS = ("literal", "gaussian", "laplace")

#: ``-log W`` is proportional to ``distance ** DISTANCE_POWER[kernel]``.
DISTANCE_POWER = {"literal": 1.0, "gaussian": 2.0, "laplace": 1.0}

#: Kernel taking distances (any shape, float32) and sigma to affinities of the same shape.
Kernel = Callable[[np.ndarray, float], np.ndarray]


def apply_kernel(
    kernel: str, distances: np.ndarray, sigma: float, out: np.ndarray | None = None
) -> np.ndarray:
    """``exp(-d / (2 s^2))``, ``exp(-d^2 / (2 s^2))`` or ``exp(-d / s)`` of ``distances``.

    Parameters
    ----------
    kernel : {"literal", "gaussian", "laplace"}
    distances : float32 array, any shape
    sigma : float
        Kernel width, positive.
    out : float32 array of the same shape, optional
        Where to write the affinities (may be ``distances`` itself).

    Returns
    -------
    float32 array
        ``out``, or a new array.
    """
    if out is None:
        out = np.empty_like(distances, dtype=np.float32)
    if kernel == "literal":
        np.multiply(distances, np.float32(-1.0 / (2.0 * sigma * sigma)), out=out)
    elif kernel == "gaussian":
        np.multiply(distances, distances, out=out)
        np.multiply(out, np.float32(-1.0 / (2.0 * sigma * sigma)), out=out)
    elif kernel == "laplace":
        np.multiply(distances, np.float32(-1.0 / sigma), out=out)
    else:
        raise ValueError(f"kernel must be one of {KERNELS}; got {kernel!r}")
    np.exp(out, out=out)
    return out


def kernel_function(kernel: str | Kernel) -> Kernel:
    """The affinity function for a kernel name, or ``kernel`` itself if callable.

    Parameters
    ----------
    kernel : {"literal", "gaussian", "laplace"} or callable
        A callable takes ``(d: ndarray, sigma: float)`` and returns affinities
        of the same shape, in [0, 1], decreasing in ``d``.
    """
    if callable(kernel):
        return kernel
    if not isinstance(kernel, str) or kernel not in KERNELS:
        raise MeshsegError(
            f"kernel must be one of {', '.join(KERNELS)} or a callable; got {kernel!r}"
        )
    return lambda d, sigma: apply_kernel(kernel, d, sigma)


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
        See :func:`apply_kernel`.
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
    return apply_kernel(kernel, distances, sigma, out), float(sigma)
