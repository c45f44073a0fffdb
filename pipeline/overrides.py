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
from meshseg.pipeline.params import suggest
from meshseg.pipeline.registry import Registry, default_registry
from meshseg.pipeline.yaml_reader import Marks, parse_scalar

#: The keys a config may have at its top level.
TOP_LEVEL_KEYS = ("seed", "stages", "description", "ensemble")
#: The keys of its ``ensemble`` block (:mod:`meshseg.pipeline.ensemble`).
ENSEMBLE_KEYS = ("vary", "values", "through", "max_faces", "agree", "jobs")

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


def stage_position(
    names: list[str | None], target: str, param: str
) -> tuple[int | None, str | None]:
    """The position of the one stage ``target`` names (a stage name or ``stages[i]``).

    ``names`` are the config's stage names (None for a malformed entry); ``param``
    (or none, ``""``) only shapes the hint when a name appears more than once.

    Returns
    -------
    index : int or None
    problem : str or None
        Why ``target`` names no single stage (then ``index`` is None).
    """
    if target.startswith("stages[") and target.endswith("]"):
        try:
            index = int(target[7:-1])
        except ValueError:
            index = -1
        if not 0 <= index < len(names):
            return None, f"no such stage; the config has {len(names)}"
        return index, None
    hits = [i for i, name in enumerate(names) if name == target]
    if not hits:
        valid = sorted({n for n in names if n})
        return None, (
            f"no stage named {target!r} in the config{suggest(target, valid)} "
            f"(stages: {', '.join(valid) or 'none'})"
        )
    if len(hits) > 1:
        forms = ", ".join(f"stages[{i}]" + (f".{param}" if param else "") for i in hits)
        return None, f"stage {target!r} appears more than once; use {forms}"
    return hits[0], None


def _apply_ensemble_override(data: dict[str, Any], key: str, value: Any) -> str | None:
    """Apply ``ensemble`` or ``ensemble.<key>`` to a config's data; a problem, or None.

    ``ensemble=null`` removes the block (a single run with the stages' own values).
    """
    if key == "ensemble":
        data["ensemble"] = value
        return None
    sub = key.partition(".")[2]
    if sub not in ENSEMBLE_KEYS:
        return f"unknown key{suggest(sub, ENSEMBLE_KEYS)} (valid: {', '.join(ENSEMBLE_KEYS)})"
    block = data.get("ensemble")
    if not isinstance(block, Mapping):
        return "the config has no ensemble block to change; give the whole block or none"
    data["ensemble"] = {**block, sub: value}
    return None


def _varies(data: Mapping[str, Any], index: int, param: str, names: list[str | None]) -> bool:
    """Whether the config's ensemble block varies parameter ``param`` of stage ``index``."""
    block = data.get("ensemble")
    if not isinstance(block, Mapping) or not isinstance(block.get("vary"), str):
        return False
    target, _, varied = str(block["vary"]).rpartition(".")
    return varied == param and stage_position(names, target, param) == (index, None)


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
            problem = _apply_ensemble_override(data, key, value)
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
        names = [stage_entry(entry)[0] for entry in stages]
        index, problem = stage_position(names, target, param)
        if problem is not None:
            problems.append(ConfigProblem(source, None, target, problem))
            continue
        assert index is not None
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
        if _varies(data, index, param, names):
            # the value asked for runs alone: an ensemble over it would ignore it
            data["ensemble"] = {**data["ensemble"], "values": [value]}
    return problems
