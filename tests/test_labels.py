"""meshseg.labels: distinct labels, renumbering by first appearance and by sorted id."""

from __future__ import annotations

import numpy as np
import pytest

from meshseg.labels import compact, distinct, renumber

CASES = {
    "small": np.array([3, 3, 0, 7, 0, 3, 9]),
    "with negatives": np.array([-1, 4, -1, 2, 4, 4]),
    "large ids": np.array([10**12, 5, 10**12, 7, 5]),
    "one label": np.zeros(5, dtype=np.int64),
    "int32": np.array([2, 1, 2, 0], dtype=np.int32),
    "many faces": np.random.default_rng(0).integers(0, 40, 100_000),
}


@pytest.mark.parametrize("name", list(CASES))
def test_distinct_is_unique_with_its_inverse(name: str) -> None:
    labels = CASES[name]
    ids, inverse = distinct(labels)
    expected_ids, expected_inverse = np.unique(labels, return_inverse=True)
    assert np.array_equal(ids, expected_ids)
    assert np.array_equal(inverse, expected_inverse.reshape(-1))
    assert inverse.dtype == np.int64
    assert np.array_equal(ids[inverse], labels)


@pytest.mark.parametrize("name", list(CASES))
def test_renumber_counts_from_zero_in_order_of_first_appearance(name: str) -> None:
    labels = CASES[name]
    out = renumber(labels)
    number: dict[int, int] = {}
    for label in labels.tolist():
        number.setdefault(label, len(number))
    assert out.tolist() == [number[label] for label in labels.tolist()]
    assert out[0] == 0 and out.dtype == np.int64


def test_renumber_and_compact_on_a_small_example() -> None:
    labels = np.array([7, 7, 2, 9, 2, 7])
    assert renumber(labels).tolist() == [0, 0, 1, 2, 1, 0]
    values, k = compact(labels)
    assert values.tolist() == [1, 1, 0, 2, 0, 1] and k == 3


def test_distinct_of_no_labels_is_empty() -> None:
    ids, inverse = distinct(np.zeros(0, dtype=np.int64))
    assert len(ids) == 0 and len(inverse) == 0
