"""Golden labels: the shipped configs on synthetic shapes give exactly the stored labels.

A refactoring must not move a single label. These files pin the labels the
shipped configs give on the shapes of ``tests/shapes.py``; a change that is
*meant* to move labels (a better algorithm) regenerates them on purpose:

    MESHSEG_REGENERATE_GOLDEN=1 python -m pytest tests/test_golden.py

and says so, with the benchmark's before and after, in its commit.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

import meshseg
from meshseg.io.segfile import read_seg, write_seg

from shapes import bead_chain, body_with_limbs, dumbbell, limbs_with_joints, t_shape

GOLDEN = Path(__file__).resolve().parent / "golden"
REGENERATE = os.environ.get("MESHSEG_REGENERATE_GOLDEN") == "1"

SHAPES = {
    "limbs4": lambda: body_with_limbs(4, 2000)[0],
    "t_shape": lambda: t_shape(2000)[0],
    "dumbbell": lambda: dumbbell(2000)[0],
    "beads": lambda: bead_chain(target_faces=2000)[0],
    "jointed": lambda: limbs_with_joints(4, 3000)[0],
    "limbs6_big": lambda: body_with_limbs(6, 9000)[0],
}

#: (shape, config, k or None)
CASES = [
    ("limbs4", "default", None),
    ("limbs4", "default", 3),
    ("limbs4", "paper", None),
    ("limbs4", "fixed-k", None),
    ("t_shape", "default", None),
    ("t_shape", "paper", 4),
    ("dumbbell", "default", None),
    ("beads", "default", None),
    ("beads", "paper", 3),
    ("jointed", "default", None),
    ("jointed", "hierarchical", None),
    ("limbs6_big", "default", None),
    ("limbs6_big", "large", None),
]


@pytest.fixture(scope="module")
def meshes() -> dict:
    return {}


def _mesh(cache: dict, name: str):
    if name not in cache:
        cache[name] = SHAPES[name]()
    return cache[name]


@pytest.mark.parametrize(("shape", "config", "k"), CASES, ids=lambda v: str(v))
def test_labels_equal_the_golden_file(meshes, shape: str, config: str, k: int | None) -> None:
    mesh = _mesh(meshes, shape)
    result = meshseg.segment(mesh, config, k=k, seed=0)
    path = GOLDEN / f"{shape}.{config}.{'auto' if k is None else f'k{k}'}.seg"
    if REGENERATE:
        GOLDEN.mkdir(exist_ok=True)
        write_seg(path, result.labels)
    assert path.is_file(), f"{path.name} missing: regenerate with MESHSEG_REGENERATE_GOLDEN=1"
    expected = read_seg(path, len(mesh.faces))
    np.testing.assert_array_equal(result.labels, expected)
    if k is not None:
        assert result.k == k
