"""Declared stage parameters and the one checker every value goes through.

A stage lists its parameters as :class:`Param` objects; configs, command-line
overrides and Python keyword arguments are all checked by :func:`check_params`,
so every error reads the same way wherever the value came from.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

_KIND_NAMES = {int: "an int", float: "a number", bool: "true or false", str: "a string"}


def suggest(word: str, options: list[str] | tuple[str, ...]) -> str:
    """Return ``" (did you mean 'x'?)"`` for the closest option, or an empty string."""
    close = difflib.get_close_matches(str(word), [str(o) for o in options], n=1, cutoff=0.6)
    return f"; did you mean '{close[0]}'?" if close else ""


def _format_value(value: Any) -> str:
    """Show a value the way it would be written in YAML."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    return repr(value) if isinstance(value, str) else str(value)


@dataclass(frozen=True)
class Param:
    """One declared parameter of a stage.

    Parameters
    ----------
    kind : type
        ``int``, ``float``, ``bool``, ``str``, ``list`` or ``dict``. A float
        parameter also accepts ints.
    default : object
        Value used when the config does not set the parameter.
    doc : str
        One-line description, shown by ``meshseg stages``.
    low, high : float, optional
        Inclusive bounds for numbers (``low`` exclusive when ``low_open``).
    choices : tuple of str, optional
        Allowed values of a string parameter.
    literals : tuple of str
        Extra string values a numeric parameter accepts, such as ``"auto"``.
    """

    kind: type
    default: Any
    doc: str
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    choices: tuple[str, ...] | None = None
    literals: tuple[str, ...] = field(default_factory=tuple)

    def describe(self) -> str:
        """Describe the allowed values, e.g. ``an int in [1, 50] or 'auto'``."""
        if self.choices is not None:
            text = "one of " + ", ".join(repr(c) for c in self.choices)
        else:
            text = _KIND_NAMES.get(self.kind, f"a {self.kind.__name__}")
            if self.low is not None or self.high is not None:
                lo = "-inf" if self.low is None else _format_value(self.low)
                hi = "inf" if self.high is None else _format_value(self.high)
                left = "(" if self.low_open or self.low is None else "["
                right = ")" if self.high is None else "]"
                text += f" in {left}{lo}, {hi}{right}"
        if self.literals:
            text += " or " + " or ".join(repr(lit) for lit in self.literals)
        return text

    def check(self, value: Any) -> tuple[Any, str | None]:
        """Check one value.

        Returns
        -------
        value : object
            The value, normalized (ints become floats for a float parameter).
        error : str or None
            Why the value is not allowed, or None when it is.
        """
        bad = f"must be {self.describe()}; got {_format_value(value)}"
        if value is None and self.default is None:
            return None, None  # "not set", for parameters whose default is null
        if isinstance(value, str) and value in self.literals:
            return value, None
        if self.choices is not None:
            if isinstance(value, str) and value in self.choices:
                return value, None
            hint = suggest(value, self.choices) if isinstance(value, str) else ""
            return value, bad + hint
        if self.kind is bool:
            return (value, None) if isinstance(value, bool) else (value, bad)
        if self.kind in (int, float):
            if isinstance(value, bool) or not isinstance(value, int | float):
                hint = suggest(value, self.literals) if isinstance(value, str) else ""
                return value, bad + hint
            if self.kind is int and not isinstance(value, int):
                if isinstance(value, float) and value.is_integer():
                    value = int(value)
                else:
                    return value, bad
            if self.kind is float:
                value = float(value)
                if not math.isfinite(value):
                    return value, bad
            if self.low is not None and (value < self.low or (self.low_open and value == self.low)):
                return value, bad
            if self.high is not None and value > self.high:
                return value, bad
            return value, None
        if not isinstance(value, self.kind):
            return value, bad
        return value, None


def check_params(
    declared: Mapping[str, Param], values: Mapping[str, Any]
) -> tuple[dict[str, Any], list[tuple[str, str]]]:
    """Check ``values`` against ``declared`` and fill in defaults.

    Parameters
    ----------
    declared : mapping of str to Param
    values : mapping of str to object

    Returns
    -------
    resolved : dict
        Every declared parameter with its checked or default value.
    problems : list of (name, message)
        One entry per unknown or invalid parameter.
    """
    problems: list[tuple[str, str]] = []
    resolved = {name: param.default for name, param in declared.items()}
    for name, value in values.items():
        if name not in declared:
            valid = sorted(declared)
            listing = ", ".join(valid) if valid else "none"
            problems.append(
                (str(name), f"unknown parameter{suggest(name, valid)} (valid: {listing})")
            )
            continue
        checked, error = declared[name].check(value)
        if error is None:
            resolved[name] = checked
        else:
            problems.append((name, error))
    return resolved, problems
