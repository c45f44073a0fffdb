"""Overrides of a config: ``{key: value}`` from Python, ``key=value`` strings from ``--set``.

Keys are ``seed``, ``k`` (the number of segments, on whichever stage decides
it), ``<stage name>.<param>`` or ``stages[i].<param>``. A mapping's values are
taken as they are; a string's value is read as YAML. Overrides are applied to
the config's data before it is checked, so an overridden value gets the same
checks and messages as one written in the file
(:func:`meshseg.pipeline.config.config_from_data`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import yaml

from meshseg.errors import ConfigError, ConfigProblem, PluginError
from meshseg.pipeline.ensemble import apply_ensemble_override, varies
from meshseg.pipeline.params import suggest
from meshseg.pipeline.registry import Registry, default_registry
from meshseg.pipeline.yaml_reader import Marks, parse_scalar

#: The keys a config may have at its top level.
TOP_LEVEL_KEYS = ("seed", "stages", "description", "ensemble")

#: The override key for the number of segments (``--set k=6``, ``--k 6``): it sets the
#: parameter named by ``segment_count_param`` of the last top-level stage that has one.
SEGMENT_COUNT_KEY = "k"

#: Overrides: ``{key: value}`` with typed values (Python), or ``key=value`` strings whose
#: values are read as YAML (``--set`` on the command line).
Overrides = Mapping[str, Any] | Iterable[str]


def stage_entry(entry: Any) -> tuple[str | None, Any]:
    """Split a stage entry into (name, params); name None when malformed."""
    if isinstance(entry, str):
        return entry, {}
    if isinstance(entry, Mapping) and len(entry) == 1:
        name, params = next(iter(entry.items()))
        return (str(name), {} if params is None else params)
    return None, None


def parse_override(text: str) -> tuple[str, Any]:
    """Split ``key=value`` into the key and the YAML-parsed value.

    Raises
    ------
    ConfigError
        When ``text`` has no ``=`` or an empty key.
    """
    key, sep, raw = text.partition("=")
    source = f"--set {text}"
    if not sep or not key.strip():
        raise ConfigError(
            [
                ConfigProblem(
                    source, None, "", "write overrides as stage.param=value, e.g. embed.k=6"
                )
            ]
        )
    try:
        value = parse_scalar(raw) if raw.strip() else None
    except yaml.YAMLError:
        value = raw
    return key.strip(), value


def override_items(overrides: Overrides) -> list[tuple[str, Any, str]]:
    """(key, value, source) of every override, in order.

    A mapping comes from Python: its values are taken as they are (``6`` stays
    the int 6), and each is named ``overrides['key']`` in messages. Strings
    come from the command line: ``key=value``, the value read as YAML
    (:func:`parse_override`), named ``--set key=value``.

    Raises
    ------
    ConfigError
        For a string without ``=`` or with an empty key, a mapping key that is
        not a non-empty string, or an item that is neither.
    """
    if isinstance(overrides, str):
        overrides = [overrides]
    if isinstance(overrides, Mapping):
        items = []
        for key, value in overrides.items():
            source = f"overrides[{key!r}]"
            if not isinstance(key, str) or not key.strip():
                raise ConfigError(
                    [
                        ConfigProblem(
                            source,
                            None,
                            "",
                            "override keys are 'stage.param' strings, e.g. 'embed.k'",
                        )
                    ]
                )
            items.append((key.strip(), value, source))
        return items
    items = []
    for text in overrides:
        if not isinstance(text, str):
            raise ConfigError(
                [
                    ConfigProblem(
                        f"override {text!r}",
                        None,
                        "",
                        "give overrides as a dict {'stage.param': value} (from Python) or as "
                        "'stage.param=value' strings (as --set takes them)",
                    )
                ]
            )
        key, value = parse_override(text)
        items.append((key, value, f"--set {text}"))
    return items


def segment_count_target(stages: list[Any], registry: Registry) -> tuple[int, str] | None:
    """Where the number of segments is set: (stage index, parameter), or None.

    That is the last top-level stage whose class names a ``segment_count_param``
    (``embed``'s ``k``, or ``merge``'s when the pipeline merges an
    over-segmentation). Stages named by ``module:Class`` are not imported here.
    """
    found = None
    for index, entry in enumerate(stages):
        name, _ = stage_entry(entry)
        if name is None or ":" in name:
            continue
        try:
            cls = registry.get(name)  # never imports a module:Class reference
        except PluginError:
            continue
        param = getattr(cls, "segment_count_param", None)
        if param:
            found = (index, param)
    return found


def apply_overrides(
    data: dict[str, Any],
    marks: Marks,
    overrides: Overrides,
    registry: Registry | None = None,
) -> list[ConfigProblem]:
    """Apply overrides to ``data`` in place.

    Keys are ``seed``, ``k`` (the number of segments, see
    :func:`segment_count_target`), ``<stage name>.<param>`` (the stage must
    appear once) or ``stages[i].<param>``. ``overrides`` is a ``{key: value}``
    mapping (typed values, from Python) or ``key=value`` strings (``--set``;
    see :func:`override_items`). Values are checked later with the rest of
    the config.
    """
    problems: list[ConfigProblem] = []
    stages = data.get("stages") if isinstance(data.get("stages"), list) else []
    if isinstance(overrides, Mapping):
        try:
            entries: list[Any] = override_items(overrides)
        except ConfigError as exc:
            return list(exc.problems)
    else:  # each string on its own, so every malformed one is reported in its place
        entries = [[text] for text in ([overrides] if isinstance(overrides, str) else overrides)]
    for entry in entries:
        if isinstance(entry, list):
            try:
                (entry,) = override_items(entry)
            except ConfigError as exc:
                problems.extend(exc.problems)
                continue
        key, value, source = entry
        if key == SEGMENT_COUNT_KEY:
            target = segment_count_target(stages, registry or default_registry)
            if target is None:
                problems.append(
                    ConfigProblem(
                        source,
                        None,
                        key,
                        "no stage of this config sets the number of segments "
                        "(embed or merge); set a stage parameter with stage.param=value",
                    )
                )
                continue
            index, param = target
            source = f"{source} (sets {stage_entry(stages[index])[0]}.{param})"
            key = f"stages[{index}].{param}"
        if key == "ensemble" or key.startswith("ensemble."):
            problem = apply_ensemble_override(data, key, value)
            if problem:
                problems.append(ConfigProblem(source, None, key, problem))
            else:
                marks[key] = (source, None)
            continue
        if "." not in key:
            if key not in TOP_LEVEL_KEYS or key == "stages":
                problems.append(
                    ConfigProblem(
                        source,
                        None,
                        key,
                        f"unknown top-level key{suggest(key, ['seed', 'k'])}; "
                        "write stage.param=value to set a stage parameter",
                    )
                )
                continue
            data[key] = value
            marks[key] = (source, None)
            continue
        target, _, param = key.rpartition(".")
        index: int | None = None
        if target.startswith("stages[") and target.endswith("]"):
            try:
                index = int(target[7:-1])
            except ValueError:
                index = None
            if index is None or not 0 <= index < len(stages):
                problems.append(
                    ConfigProblem(
                        source, None, target, f"no such stage; the config has {len(stages)}"
                    )
                )
                continue
        else:
            names = [stage_entry(entry)[0] for entry in stages]
            hits = [i for i, name in enumerate(names) if name == target]
            if not hits:
                valid = sorted({n for n in names if n})
                problems.append(
                    ConfigProblem(
                        source,
                        None,
                        target,
                        f"no stage named {target!r} in the config{suggest(target, valid)} "
                        f"(stages: {', '.join(valid) or 'none'})",
                    )
                )
                continue
            if len(hits) > 1:
                forms = ", ".join(f"stages[{i}].{param}" for i in hits)
                problems.append(
                    ConfigProblem(
                        source,
                        None,
                        target,
                        f"stage {target!r} appears more than once; use {forms}",
                    )
                )
                continue
            index = hits[0]
        name, params = stage_entry(stages[index])
        if name is None or not isinstance(params, Mapping):
            problems.append(
                ConfigProblem(source, None, f"stages[{index}]", "malformed stage entry")
            )
            continue
        params = dict(params)
        params[param] = value
        stages[index] = {name: params}
        marks[f"stages[{index}].{param}"] = (source, None)
        if varies(data, index, param, [stage_entry(entry)[0] for entry in stages]):
            # the value asked for runs alone: an ensemble over it would ignore it
            data["ensemble"] = {**data["ensemble"], "values": [value]}
    return problems
