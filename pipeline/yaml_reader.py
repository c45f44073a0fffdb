"""The YAML reader of configs: safe parsing that records the line of every path.

:func:`load_yaml` turns config text into plain Python data and :data:`Marks`,
the file and line of every YAML path (``stages[3].k``), so the checker
(:mod:`meshseg.pipeline.config`) can name the line of every problem it finds.
Hostile input (aliases that expand without bound, nesting too deep, keys that
are not scalars, text that is not UTF-8) is one :class:`ConfigError`, never a
traceback from inside PyYAML.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

from meshseg.errors import ConfigError, ConfigProblem

#: (source, line) of every YAML path, e.g. marks["stages[3].k"] = ("a.yaml", 12).
Marks = dict[str, tuple[str, int | None]]


class ConfigLoader(yaml.SafeLoader):
    """PyYAML's safe loader, reading ``1e-4`` as the number it means.

    PyYAML follows YAML 1.1, where a float needs a dot (``1.0e-4``): ``1e-4``
    would be the string ``"1e-4"``, which a float parameter then refuses. YAML
    1.2 (and every user) reads it as a number, so this loader does too.
    """


ConfigLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


def parse_scalar(text: str) -> Any:
    """``text`` read as one YAML value by :class:`ConfigLoader` (``--set`` values)."""
    return yaml.load(text, Loader=ConfigLoader)  # a SafeLoader subclass: safe


#: Most values (mappings, lists and scalars) a config may expand to; YAML aliases can
#: make a short file expand to billions ("billion laughs"), which is refused.
MAX_CONFIG_NODES = 100_000


def _line(node: yaml.Node) -> int:
    return node.start_mark.line + 1


def _yaml_problem(source: str, node: yaml.Node, path: str, message: str) -> ConfigProblem:
    mark = node.start_mark
    return ConfigProblem(source, mark.line + 1, path, message, mark.column + 1)


def load_yaml(text: str, source: str) -> tuple[Any, Marks]:
    """Parse YAML text, recording the line of every path.

    Parameters
    ----------
    text : str
        The YAML document.
    source : str
        File name used in messages.

    Returns
    -------
    data : Any
        The parsed document (None for an empty one).
    marks : Marks
        ``(source, line)`` of every YAML path.

    Raises
    ------
    ConfigError
        On a YAML syntax error (with line and column), a duplicated or
        unhashable key, an alias that contains itself, a document nested too
        deeply, or one that expands to more than :data:`MAX_CONFIG_NODES` values.
    """
    marks: Marks = {}
    problems: list[ConfigProblem] = []
    built = 0
    loader: yaml.SafeLoader | None = None
    try:
        # the reader refuses control characters and lone surrogates already here
        loader = ConfigLoader(text)
        root = loader.get_single_node()
        open_nodes: set[int] = set()

        def build(node: yaml.Node, path: str) -> Any:
            nonlocal built
            built += 1
            if built > MAX_CONFIG_NODES:
                raise ConfigError(
                    [
                        _yaml_problem(
                            source,
                            node,
                            path,
                            f"the config expands to more than {MAX_CONFIG_NODES} values "
                            "(YAML aliases repeating aliases?); write the config out plainly",
                        )
                    ]
                )
            marks[path] = (source, _line(node))
            if id(node) in open_nodes:
                raise ConfigError(
                    [
                        _yaml_problem(
                            source,
                            node,
                            path,
                            "a YAML alias contains itself, which makes the config infinite; "
                            "remove the alias",
                        )
                    ]
                )
            if isinstance(node, yaml.MappingNode):
                open_nodes.add(id(node))
                result: dict[Any, Any] = {}
                for key_node, value_node in node.value:
                    if not isinstance(key_node, yaml.ScalarNode):
                        problems.append(
                            _yaml_problem(
                                source,
                                key_node,
                                path,
                                "a key must be a plain value (a name or a number), "
                                "not a list or a mapping",
                            )
                        )
                        continue
                    key = loader.construct_object(key_node, deep=True)
                    child = f"{path}.{key}" if path else str(key)
                    if key in result:
                        problems.append(
                            ConfigProblem(
                                source, _line(key_node), child, "key given twice; keep one"
                            )
                        )
                    result[key] = build(value_node, child)
                open_nodes.discard(id(node))
                return result
            if isinstance(node, yaml.SequenceNode):
                open_nodes.add(id(node))
                items = [build(item, f"{path}[{i}]") for i, item in enumerate(node.value)]
                open_nodes.discard(id(node))
                return items
            return loader.construct_object(node, deep=True)

        data = None if root is None else build(root, "")
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark is not None else None
        column = mark.column + 1 if mark is not None else None
        reason = " ".join((exc.problem or str(exc)).split())
        raise ConfigError(
            [
                ConfigProblem(
                    source, line, "", f"invalid YAML: {reason}; fix the syntax there", column
                )
            ]
        ) from None
    except yaml.reader.ReaderError as exc:
        pos = exc.position
        line = text.count("\n", 0, pos) + 1
        column = pos - (text.rfind("\n", 0, pos) + 1) + 1
        char = exc.character if isinstance(exc.character, str) else chr(exc.character)
        raise ConfigError(
            [
                ConfigProblem(
                    source,
                    line,
                    "",
                    f"invalid YAML: the character U+{ord(char):04X} is not allowed in YAML; "
                    "remove it",
                    column,
                )
            ]
        ) from None
    except yaml.YAMLError as exc:
        reason = " ".join(str(exc).split())
        raise ConfigError([ConfigProblem(source, None, "", f"invalid YAML: {reason}")]) from None
    except RecursionError:
        raise ConfigError(
            [
                ConfigProblem(
                    source,
                    None,
                    "",
                    "invalid YAML: the config is nested too deeply to read; a config needs "
                    "only a few levels of lists and mappings",
                )
            ]
        ) from None
    finally:
        if loader is not None:
            loader.dispose()
    if problems:
        raise ConfigError(problems)
    return data, marks


def read_config_text(path: Path) -> str:
    """The text of a config file, which must be UTF-8 (a byte-order mark is fine).

    Raises
    ------
    ConfigError
        When the file cannot be read, or is not UTF-8 (naming the line, the
        column and the byte).
    """
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ConfigError(
            [ConfigProblem(str(path), None, "", f"cannot read config: {exc.strerror}")]
        ) from None
    return decode_config(raw, path)


def decode_config(raw: bytes, path: Path) -> str:
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        line_start = raw.rfind(b"\n", 0, exc.start) + 1
        column = len(raw[line_start : exc.start].decode("utf-8-sig")) + 1
        raise ConfigError(
            [
                ConfigProblem(
                    str(path),
                    line,
                    "",
                    f"the config is not UTF-8 text (byte 0x{raw[exc.start]:02x}); save it as UTF-8",
                    column,
                )
            ]
        ) from None
