"""Configs: load, override and check everything before any work (the checker).

A config names a ``seed`` and the stages in order, each with its parameters::

    seed: 0
    stages:
      - simplify: {target_faces: 3000}
      - distance: {delta: 0.03, eta: 0.15}
      - affinity
      - embed: {k: auto}
      - seed
      - kmeans
      - project

Checking collects every problem at once (YAML syntax, unknown stage or
parameter, wrong type or range, a requirement no earlier stage provides) and
each message names the file, the line, the YAML path, the bad value, the valid
choices and a suggestion where one is close.

The YAML reader that records those lines is :mod:`meshseg.pipeline.yaml_reader`;
overrides (``--set``, and ``{key: value}`` from Python) are
:mod:`meshseg.pipeline.overrides`. :func:`load_config` and
:func:`config_from_data` run the three in turn.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from meshseg.errors import ConfigError, ConfigProblem, PluginError
from meshseg.pipeline.ensemble import EnsembleSpec, check_ensemble
from meshseg.pipeline.overrides import TOP_LEVEL_KEYS, Overrides, apply_overrides, stage_entry
from meshseg.pipeline.params import check_params, suggest
from meshseg.pipeline.registry import Registry, StageSource, default_registry
from meshseg.pipeline.stage import COMPONENT_SCOPE, Stage
from meshseg.pipeline.state import INITIAL_FIELDS
from meshseg.pipeline.yaml_reader import Marks, decode_config, load_yaml, read_config_text


@dataclass
class StageSpec:
    """One checked stage entry of a config.

    Attributes
    ----------
    name : str
        Registry name or ``module:Class`` reference as written.
    cls : type[Stage]
    values : dict
        Checked parameter values, defaults filled in.
    path : str
        YAML path of the entry, e.g. ``stages[2]``.
    nested : dict of str to PipelineSpec
        Checked sub-pipelines of parameters listed in ``cls.nested_pipelines``.
    source : str
        File the entry is written in (``<python>`` for configs given as data).
    line : int or None
        Line of the entry in ``source``, when known.
    package : str
        Distribution the stage comes from (``meshseg`` for built-ins,
        ``<registered in code>``, ``<module:Class in a config>``).
    target : str
        The stage's ``module:Class``.
    """

    name: str
    cls: type[Stage]
    values: dict[str, Any]
    path: str
    nested: dict[str, PipelineSpec] = field(default_factory=dict)
    source: str = "<python>"
    line: int | None = None
    package: str = ""
    target: str = ""

    def location(self, name: bool = True) -> str:
        """Where the entry is written, ``file:line: stages[i] (name)`` (as much as is known)."""
        where = f"{self.path} ({self.name})" if name else self.path
        if self.source.startswith("<"):
            return where
        return f"{self.source}:{self.line}: {where}" if self.line else f"{self.source}: {where}"

    def build(self) -> Stage:
        """Instantiate the stage (nested sub-pipelines are passed as PipelineSpec)."""
        values = dict(self.values)
        values.update(self.nested)
        stage = self.cls.from_checked(values)
        stage.name = self.name
        return stage


@dataclass
class PipelineSpec:
    """A fully checked config.

    Attributes
    ----------
    seed : int
    stages : list of StageSpec
    source : str
        File name, or ``<python>`` for configs given as dicts.
    data : dict
        The config as run (overrides applied), for the run report.
    allow_code : bool
        It was checked with ``allow_code=True`` (``module:Class`` references
        imported); re-checking it with overrides keeps that permission.
    base_dir : Path or None
        Folder relative sub-pipeline paths are read from.
    """

    seed: int
    stages: list[StageSpec]
    source: str
    data: dict[str, Any]
    allow_code: bool = False
    base_dir: Path | None = None
    ensemble: EnsembleSpec | None = None


class ConfigChecker:
    """Collects problems while checking one config (and its sub-pipelines).

    :func:`check_config` and :func:`check_stage_flow` are its entry points; it
    checks every value once, so the stages built from the resulting specs take
    their values as checked.

    ``chain`` holds the resolved files of the configs that include this one,
    outermost first (this one last), so a sub-pipeline file that includes
    itself, directly or through others, is reported instead of followed.
    """

    def __init__(
        self,
        marks: Marks,
        source: str,
        registry: Registry,
        base_dir: Path | None,
        allow_code: bool = False,
        chain: tuple[Path, ...] = (),
    ):
        self.marks = marks
        self.source = source
        self.registry = registry
        self.base_dir = base_dir
        self.allow_code = allow_code
        self.chain = chain
        self.problems: list[ConfigProblem] = []
        self.entry_names: dict[str, str] = {}

    def where(self, path: str) -> tuple[str, int | None]:
        """(source, line) of ``path``, or of the closest enclosing path that has a line.

        Problems name stage entries as ``stages[2].k``, while the YAML path of
        that value is ``stages[2].embed.k``; both are tried (a ``--set``
        override is marked under the first).
        """
        if path in self.marks:
            return self.marks[path]
        parent = self._yaml_path(path)
        while parent and parent not in self.marks:
            parent = parent.rpartition(".")[0] if "." in parent else ""
        return self.marks.get(parent, (self.source, None))

    def _yaml_path(self, path: str) -> str:
        """``stages[5].stages[2].k`` as written: ``stages[5].recurse.stages[2].embed.k``."""
        reported = written = ""
        for part in path.split("."):
            reported = f"{reported}.{part}" if reported else part
            written = f"{written}.{part}" if written else part
            if reported in self.entry_names:
                written += f".{self.entry_names[reported]}"
        return written

    def add(self, path: str, message: str) -> None:
        source, line = self.where(path)
        self.problems.append(ConfigProblem(source, line, path, message))

    def check_stage_list(self, stages: Any, path: str) -> list[StageSpec]:
        if not isinstance(stages, list) or not stages:
            self.add(
                path,
                "must be a non-empty list of stages, "
                "e.g. [distance, affinity, embed, seed, kmeans]",
            )
            return []
        specs: list[StageSpec] = []
        for i, entry in enumerate(stages):
            entry_path = f"{path}[{i}]"
            name, params = stage_entry(entry)
            if name is not None:
                self.entry_names[entry_path] = name
            if name is None:
                self.add(
                    entry_path,
                    "a stage entry is a stage name or a mapping with exactly one key, the stage "
                    f"name, e.g. '- distance: {{delta: 0.03}}'; got {entry!r}",
                )
                continue
            if not isinstance(params, Mapping):
                self.add(
                    entry_path,
                    f"parameters of stage {name!r} must be a mapping, e.g. {{k: 4}}; "
                    f"got {params!r}",
                )
                continue
            try:
                cls = self.registry.get(name, allow_code=self.allow_code)
            except PluginError as exc:
                self.add(entry_path, str(exc))
                continue
            origin = self.registry.source_of(name)
            plain = {k: v for k, v in params.items() if k not in cls.nested_pipelines}
            values, problems = check_params(cls.params, plain)
            if not problems:
                try:
                    problems = list(cls.check_values(values))
                except Exception as exc:  # plugin code: its bug, reported as a problem
                    self.add(entry_path, _bug_text(name, origin, "check_values", exc))
                    continue
            for param, message in problems:
                self.add(f"{entry_path}.{param}", message)
            source, line = self.where(entry_path)
            spec = StageSpec(
                name,
                cls,
                values,
                entry_path,
                source=source,
                line=line,
                package=origin.package,
                target=f"{cls.__module__}:{cls.__qualname__}",
            )
            for param in cls.nested_pipelines:
                if param not in params:
                    self.add(
                        f"{entry_path}.{param}", "is required: a list of stages or a config file"
                    )
                    continue
                nested = self.check_nested(params[param], f"{entry_path}.{param}")
                if nested is not None:
                    spec.nested[param] = nested
            specs.append(spec)
        return specs

    def check_nested(self, value: Any, path: str) -> PipelineSpec | None:
        if isinstance(value, str):
            file = Path(value)
            if not file.is_absolute() and self.base_dir is not None:
                file = self.base_dir / file
            resolved = file.resolve()
            if resolved in self.chain:
                loop = [*self.chain[self.chain.index(resolved) :], resolved]
                self.add(
                    path,
                    f"sub-pipeline config {str(file)!r} includes itself "
                    f"({' -> '.join(_shown_path(f) for f in loop)}); a sub-pipeline cannot "
                    "contain a config that contains it: give its stages as a list instead",
                )
                return None
            try:
                raw = file.read_bytes()
            except OSError as exc:
                self.add(path, f"cannot read sub-pipeline config {str(file)!r}: {exc.strerror}")
                return None
            try:
                data, marks = load_yaml(decode_config(raw, file), str(file))
            except ConfigError as exc:
                self.problems.extend(exc.problems)
                return None
            sub = ConfigChecker(
                marks,
                str(file),
                self.registry,
                file.parent,
                self.allow_code,
                (*self.chain, resolved),
            )
            stages = data.get("stages") if isinstance(data, dict) else None
            if isinstance(data, dict) and data.get("ensemble") is not None:
                self.add(
                    path,
                    f"sub-pipeline config {str(file)!r} has an 'ensemble' block, which a "
                    "sub-pipeline does not run (it runs once per part); remove it from that file",
                )
            specs = sub.check_stage_list(stages, "stages")
            self.problems.extend(sub.problems)
            return PipelineSpec(
                0,
                specs,
                str(file),
                data if isinstance(data, dict) else {},
                self.allow_code,
                file.parent,
            )
        specs = self.check_stage_list(value, path)
        return PipelineSpec(
            0, specs, self.source, {"stages": value}, self.allow_code, self.base_dir
        )

    def add_at(self, spec: StageSpec, message: str) -> None:
        """A problem of a checked entry, which may sit in a sub-pipeline file."""
        if spec.source != self.source and not spec.source.startswith("<"):
            self.problems.append(ConfigProblem(spec.source, spec.line, spec.path, message))
        else:
            self.add(spec.path, message)

    def check_flow(self, specs: list[StageSpec], initial: frozenset[str] = INITIAL_FIELDS) -> None:
        available = set(initial)
        replaced: StageSpec | None = None
        group_start: set[str] | None = None
        for spec in specs:
            cls = spec.cls
            if cls.scope == COMPONENT_SCOPE and group_start is None:
                group_start = set(available)
            elif cls.scope != COMPONENT_SCOPE and group_start is not None:
                # per-component results other than labels do not survive the join
                available = group_start | ({"labels"} & available)
                group_start = None
            try:
                needed = tuple(cls.requirements(spec.values))
            except Exception as exc:  # plugin code: its bug, reported as a problem
                origin = self.registry.source_of(spec.name)
                self.add_at(spec, _bug_text(spec.name, origin, "requirements", exc))
                needed = ()
            missing = [name for name in needed if name not in available]
            for name in missing:
                providers = self._providers(name)
                hint = f" (provided by: {', '.join(providers)})" if providers else ""
                self.add_at(
                    spec,
                    f"stage {spec.name!r} requires {name!r}, which no earlier stage provides; "
                    f"add a stage that provides it before this one{hint}",
                )
            available.update(cls.provides)
            if cls.replaces_mesh:
                replaced = spec
                available.discard("labels")
            if cls.restores_mesh:
                replaced = None
        if group_start is not None:
            available = group_start | ({"labels"} & available)
        if specs and "labels" not in available:
            self.add_at(
                specs[-1],
                "the pipeline ends without labels; end it with a stage that provides 'labels' "
                f"(provided by: {', '.join(self._providers('labels')) or 'kmeans'})",
            )
        if replaced is not None:
            self.add_at(
                replaced,
                f"stage {replaced.name!r} replaces the working mesh but no later stage carries the "
                "labels back to the full mesh; add '- project' at the end",
            )

    def _providers(self, field_name: str) -> list[str]:
        # only installed and registered stages (names without ':'), so nothing new is imported
        found = []
        for name in self.registry.names():
            try:
                cls = self.registry.get(name)
            except PluginError:
                continue
            if field_name in cls.provides:
                found.append(name)
        return found


def _shown_path(path: Path) -> str:
    try:
        return str(path.relative_to(Path.cwd()))
    except ValueError:
        return str(path)


def _bug_text(name: str, origin: StageSource, method: str, exc: BaseException) -> str:
    return (
        f"stage {name!r} ({_origin_text(origin)}) raised {type(exc).__name__} in {method}: "
        f"{' '.join(str(exc).split())}; {whose_bug(origin.package)}"
    )


def _origin_text(origin: StageSource) -> str:
    return origin_text(origin.name, origin.package, origin.target)


def origin_text(name: str, package: str, target: str) -> str:
    """Where a stage comes from, for messages: ``package P, module:Class`` and the like."""
    if not package:
        return target
    if package == "<module:Class in a config>":
        return "module:Class named in the config" + ("" if target == name else f", {target}")
    if package.startswith("<"):
        return f"{package.strip('<>')}, {target}"
    return f"package {package}, {target}"


def whose_bug(package: str) -> str:
    """Whose bug a stage's failure is, and what to do (the end of a StageBugError message)."""
    if package == "meshseg":
        return "this is a bug in meshseg, not in your input: please report it (-v logs details)"
    if not package or package.startswith("<"):
        return "this is a bug in that stage's code, not in your input (-v logs details)"
    return (
        f"this is a bug in the plugin {package}, not in your input: report it to its authors "
        "(-v logs details)"
    )


def check_stage_flow(
    entries: list[StageSpec],
    registry: Registry | None = None,
    initial: frozenset[str] = INITIAL_FIELDS,
) -> None:
    """Check that every stage's requirements are provided by an earlier one.

    For pipelines assembled from stage objects in Python (their values were
    checked when each stage was constructed).

    Raises
    ------
    ConfigError
        Listing every missing requirement, with the stage's position.
    """
    checker = ConfigChecker({}, "<python>", registry or default_registry, None)
    checker.check_flow(entries, initial)
    if checker.problems:
        raise ConfigError(checker.problems)


def check_config(
    data: Any,
    marks: Marks,
    source: str,
    registry: Registry | None = None,
    base_dir: Path | None = None,
    *,
    allow_code: bool = False,
) -> PipelineSpec:
    """Check a loaded config and return its spec.

    Parameters
    ----------
    data : Any
        The loaded config.
    marks : Marks
        Lines of its paths (see :func:`load_yaml`).
    source : str
        File name, or ``<python>``.
    registry : Registry, optional
        Where stage names are looked up (default: the global registry).
    base_dir : Path, optional
        Folder relative sub-pipeline paths are read from; when ``source`` is
        a file in it, a sub-pipeline that includes ``source`` is reported.
    allow_code : bool
        Import the modules of ``module:Class`` stage references. Without it
        they are reported as problems and nothing is imported.

    Raises
    ------
    ConfigError
        Listing every problem found.
    """
    chain: tuple[Path, ...] = ()
    if base_dir is not None and Path(source).is_file():
        chain = (Path(source).resolve(),)
    checker = ConfigChecker(
        marks, source, registry or default_registry, base_dir, allow_code, chain
    )
    if not isinstance(data, Mapping):
        checker.add(
            "",
            "a config is a mapping with 'seed' and 'stages' keys; got "
            f"{type(data).__name__ if data is not None else 'an empty file'}",
        )
        raise ConfigError(checker.problems)
    for key in data:
        if key not in TOP_LEVEL_KEYS:
            checker.add(
                str(key),
                f"unknown top-level key{suggest(str(key), TOP_LEVEL_KEYS)} "
                f"(valid: {', '.join(TOP_LEVEL_KEYS)})",
            )
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        checker.add("seed", f"must be a non-negative int; got {seed!r}")
        seed = 0
    if "stages" not in data:
        checker.add("", "missing key 'stages': list the stages to run in order")
        specs: list[StageSpec] = []
    else:
        specs = checker.check_stage_list(data["stages"], "stages")
    if not checker.problems:
        checker.check_flow(specs)
        for spec in specs:
            for nested in spec.nested.values():
                checker.check_flow(nested.stages)
    ensemble = None
    if not checker.problems and data.get("ensemble") is not None:
        ensemble = check_ensemble(
            data["ensemble"],
            [spec.name for spec in specs],
            [spec.cls.params for spec in specs],
            checker.add,
        )
    if checker.problems:
        raise ConfigError(checker.problems)
    return PipelineSpec(
        seed, specs, source, copy.deepcopy(dict(data)), allow_code, base_dir, ensemble
    )


def load_config(
    path: str | Path,
    overrides: Overrides = (),
    registry: Registry | None = None,
    *,
    allow_code: bool = False,
) -> PipelineSpec:
    """Read, override and check a YAML config file.

    Parameters
    ----------
    path : path-like
        The YAML file.
    overrides : dict of str to Any, or iterable of str
        ``{"embed.k": 6}`` from Python, or ``key=value`` strings as given to
        ``--set`` (see :func:`apply_overrides`).
    registry : Registry, optional
        Where stage names are looked up (default: the global registry).
    allow_code : bool
        Import the modules of ``module:Class`` stage references in the config
        (and its sub-pipelines). That runs code the config names, so it is off
        by default: such references are then reported and nothing is imported.
        Installed plugins and stages registered in code need no permission.

    Raises
    ------
    ConfigError
        Listing every problem, each with file, line and YAML path.
    """
    path = Path(path)
    text = read_config_text(path)
    data, marks = load_yaml(text, str(path))
    return config_from_data(
        data, marks, str(path), overrides, registry, path.parent, allow_code=allow_code
    )


def config_from_data(
    data: Any,
    marks: Marks | None = None,
    source: str = "<python>",
    overrides: Overrides = (),
    registry: Registry | None = None,
    base_dir: Path | None = None,
    *,
    allow_code: bool = False,
) -> PipelineSpec:
    """Check a config given as Python data (for example a dict), with overrides.

    Parameters
    ----------
    data : Any
        The config, e.g. ``{"seed": 0, "stages": [...]}``.
    marks : Marks, optional
        Lines of its paths, when it was read from a file.
    source : str
        File name, or ``<python>``.
    overrides : dict of str to Any, or iterable of str
        ``{"embed.k": 6}`` from Python, or ``key=value`` strings as given to
        ``--set`` (see :func:`apply_overrides`).
    registry : Registry, optional
        Where stage names are looked up (default: the global registry).
    base_dir : Path, optional
        Folder relative sub-pipeline paths are read from.
    allow_code : bool
        Import the modules of ``module:Class`` stage references (see
        :func:`load_config`).

    Raises
    ------
    ConfigError
        Listing every problem.
    """
    data = copy.deepcopy(data)
    marks = dict(marks or {})
    problems: list[ConfigProblem] = []
    if not isinstance(overrides, Mapping | str):
        overrides = list(overrides)
    if overrides:
        if isinstance(data, dict):
            problems = apply_overrides(data, marks, overrides, registry)
    try:
        spec = check_config(data, marks, source, registry, base_dir, allow_code=allow_code)
    except ConfigError as exc:
        raise ConfigError(problems + exc.problems) from None
    if problems:
        raise ConfigError(problems)
    return spec
