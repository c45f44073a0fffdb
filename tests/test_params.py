"""Declared parameters: every value goes through one checker with one message style."""

from __future__ import annotations

import pytest

from meshseg.pipeline.params import Param, check_params, suggest

K = Param(int, "auto", "segments", low=1, high=64, literals=("auto",))
SIGMA = Param(float, "mean", "width", low=0.0, low_open=True, literals=("mean",))
KERNEL = Param(str, "gaussian", "kernel", choices=("literal", "gaussian", "laplace"))
FLAG = Param(bool, False, "flag")


@pytest.mark.parametrize(
    ("param", "value", "expected"),
    [
        (K, 4, 4),
        (K, "auto", "auto"),
        (K, 4.0, 4),
        (SIGMA, 2, 2.0),
        (SIGMA, "mean", "mean"),
        (KERNEL, "laplace", "laplace"),
        (FLAG, True, True),
    ],
)
def test_valid_values_are_normalized(param: Param, value: object, expected: object) -> None:
    checked, error = param.check(value)
    assert error is None
    assert checked == expected
    assert type(checked) is type(expected)


@pytest.mark.parametrize(
    ("param", "value", "message"),
    [
        (K, 0, "must be an int in [1, 64] or 'auto'; got 0"),
        (K, 65, "must be an int in [1, 64] or 'auto'; got 65"),
        (K, 2.5, "must be an int in [1, 64] or 'auto'; got 2.5"),
        (K, True, "must be an int in [1, 64] or 'auto'; got true"),
        (K, "autp", "must be an int in [1, 64] or 'auto'; got 'autp'; did you mean 'auto'?"),
        (SIGMA, 0.0, "must be a number in (0.0, inf) or 'mean'; got 0.0"),
        (SIGMA, float("nan"), "must be a number in (0.0, inf) or 'mean'; got nan"),
        (
            KERNEL,
            "gausian",
            "must be one of 'literal', 'gaussian', 'laplace'; got 'gausian'; "
            "did you mean 'gaussian'?",
        ),
        (FLAG, "yes", "must be true or false; got 'yes'"),
    ],
)
def test_bad_values_get_the_exact_message(param: Param, value: object, message: str) -> None:
    _, error = param.check(value)
    assert error == message


def test_check_params_fills_defaults_and_reports_unknown_names() -> None:
    declared = {"k": K, "kernel": KERNEL}
    resolved, problems = check_params(declared, {"k": 3, "kernal": "literal"})
    assert resolved == {"k": 3, "kernel": "gaussian"}
    assert problems == [("kernal", "unknown parameter; did you mean 'kernel'? (valid: k, kernel)")]


def test_suggest_is_empty_when_nothing_is_close() -> None:
    assert suggest("zzz", ["distance", "affinity"]) == ""
    assert suggest("distanse", ["distance", "affinity"]) == "; did you mean 'distance'?"
