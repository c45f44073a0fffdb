"""Shared fixtures: the optional shared data set found through MESHSEG_DATA."""

from __future__ import annotations

import os
from pathlib import Path

import pytest


def shared_data_dir() -> Path | None:
    """The shared data folder named by ``MESHSEG_DATA``, or None when unset.

    Raises an error (never a skip) when the variable is set but the folder is
    missing, so a CI run that expects the data fails loudly.
    """
    value = os.environ.get("MESHSEG_DATA")
    if not value:
        return None
    path = Path(value)
    if not (path / "psb" / "off").is_dir() or not (path / "meshes").is_dir():
        raise RuntimeError(
            f"MESHSEG_DATA={value!r} is set but does not hold psb/off and meshes/; "
            "point it at the shared data folder or unset it"
        )
    return path


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Skip the tests marked ``slow`` unless ``MESHSEG_SLOW=1`` (``.ci/run`` sets it).

    So the README's test command is the same command everywhere: quick on a
    newcomer's machine, everything in CI.
    """
    if os.environ.get("MESHSEG_SLOW") == "1":
        return
    skip = pytest.mark.skip(reason="a slow test: set MESHSEG_SLOW=1 to run it (CI does)")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """Path to the shared data; skips the test when MESHSEG_DATA is unset."""
    path = shared_data_dir()
    if path is None:
        pytest.skip("MESHSEG_DATA is not set")
    return path


@pytest.fixture(scope="module", autouse=True)
def _environment_of_the_session():
    """Every test module leaves ``os.environ`` as it found it.

    Some libraries write into the environment of the process that uses them:
    starting a distributed ``LocalCluster`` (tests/test_batch_dask.py) puts its
    workers' ``OPENBLAS_NUM_THREADS=1``, ``MKL_NUM_THREADS=1``,
    ``OMP_NUM_THREADS=1`` and ``MALLOC_TRIM_THRESHOLD_`` into this process's
    ``os.environ``. Left there, every later test took them for the user's
    choice: meshseg's BLAS rule (:func:`meshseg.runtime.run_blas_threads`) then
    left the libraries at their own count (every core), so the rest of the
    session ran outside the command line's thread rule, and 3-8 times slower
    on a busy machine (the 1200-face runs of test_file_order: 0.14 s alone,
    1.15 s after the Dask tests).
    """
    saved = dict(os.environ)
    yield
    if dict(os.environ) != saved:
        os.environ.clear()
        os.environ.update(saved)


@pytest.fixture(scope="session", autouse=True)
def _one_blas_thread():
    """The session runs with the command line's BLAS thread count (one), unless the user set one.

    ``meshseg.segment()`` and ``meshseg segment`` already run under that rule
    (:func:`meshseg.runtime.run_blas_threads`); tests that call the algorithms
    directly (Nyström against the dense embedding, the spectral helpers) would
    otherwise run with every core's OpenBLAS threads, which spin waiting for a
    busy core on a shared machine. Restored when the session ends.
    """
    from meshseg import runtime

    with runtime.run_blas_threads():
        yield
