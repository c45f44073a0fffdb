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


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """Path to the shared data; skips the test when MESHSEG_DATA is unset."""
    path = shared_data_dir()
    if path is None:
        pytest.skip("MESHSEG_DATA is not set")
    return path
