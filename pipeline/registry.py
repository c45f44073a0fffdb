"""Stage registry: built-in and plugin stages, found by name.

Stages are announced through the entry-point group ``meshseg.stages``; the
built-in ones are listed in meshseg's own ``pyproject.toml`` exactly as a
plugin lists its own. Entry points are read lazily and a stage's module is
imported only when a config uses it, so a broken plugin is reported by the
config that names it and bothers nobody else.

A config may also name an unpackaged class as ``package.module:ClassName``.
That imports and runs code named in the config: only run configs you trust.
"""

from __future__ import annotations

import importlib
import importlib.metadata as metadata
import inspect
from dataclasses import dataclass

from .errors import PluginError
from .params import suggest
from .stage import Stage

ENTRY_POINT_GROUP = "meshseg.stages"


@dataclass(frozen=True)
class StageSource:
    """Where a registered stage comes from.

    Attributes
    ----------
    name : str
        Name used in configs.
    target : str
        ``module:Class`` reference.
    package : str
        Distribution that provides it (``meshseg`` for built-ins), or
        ``<registered in code>``.
    """

    name: str
    target: str
    package: str


def _import_target(target: str) -> type[Stage]:
    if target.count(":") != 1 or not all(target.split(":")):
        raise PluginError(
            f"{target!r} is not a valid stage reference; write it as 'package.module:ClassName'"
        )
    module_name, _, attr = target.partition(":")
    try:
        module = importlib.import_module(module_name)
    except Exception as exc:
        raise PluginError(
            f"cannot import module {module_name!r} for stage {target!r}: "
            f"{type(exc).__name__}: {exc}"
        ) from exc
    try:
        obj = getattr(module, attr)
    except AttributeError as exc:
        raise PluginError(f"module {module_name!r} has no attribute {attr!r}") from exc
    if not (inspect.isclass(obj) and issubclass(obj, Stage)):
        raise PluginError(f"{target!r} is not a subclass of meshseg.Stage")
    return obj


class Registry:
    """Maps stage names to stage classes.

    Parameters
    ----------
    entry_points : bool
        Read the ``meshseg.stages`` entry-point group (set False for an
        isolated registry in tests).
    """

    def __init__(self, entry_points: bool = True) -> None:
        self._use_entry_points = entry_points
        self._sources: dict[str, StageSource] | None = None
        self._classes: dict[str, type[Stage]] = {}
        self._conflicts: dict[str, list[StageSource]] = {}

    def _discover(self) -> dict[str, StageSource]:
        if self._sources is None:
            self._sources = {}
            if self._use_entry_points:
                for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
                    package = ep.dist.name if ep.dist is not None else "<unknown>"
                    source = StageSource(ep.name, ep.value, package)
                    if ep.name in self._sources and self._sources[ep.name].target != ep.value:
                        self._conflicts.setdefault(ep.name, [self._sources[ep.name]]).append(source)
                        continue
                    self._sources[ep.name] = source
        return self._sources

    def register(self, name: str, cls: type[Stage]) -> type[Stage]:
        """Register ``cls`` under ``name``; a second registration of a name raises.

        Returns ``cls`` so it can be used as ``registry.register("x", X)``.
        """
        sources = self._discover()
        if not (inspect.isclass(cls) and issubclass(cls, Stage)):
            raise PluginError(f"cannot register {cls!r} as stage {name!r}: not a Stage subclass")
        target = f"{cls.__module__}:{cls.__qualname__}"
        if name in sources and sources[name].target != target:
            raise PluginError(
                f"stage {name!r} is already registered by {sources[name].package} "
                f"({sources[name].target}); cannot register {target} under the same name"
            )
        sources[name] = StageSource(name, target, "<registered in code>")
        self._classes[name] = cls
        return cls

    def names(self) -> list[str]:
        """All registered stage names, sorted."""
        return sorted(self._discover())

    def source(self, name: str) -> StageSource:
        """Where stage ``name`` comes from."""
        return self._discover()[name]

    def get(self, name: str) -> type[Stage]:
        """The stage class for ``name`` or a ``module:Class`` reference.

        Raises
        ------
        PluginError
            Unknown name (with the registered names and a suggestion), a
            plugin that fails to import, or a name two packages claim.
        """
        if name in self._classes:
            return self._classes[name]
        if ":" in name:
            cls = _import_target(name)
            self._classes[name] = cls
            return cls
        sources = self._discover()
        if name in self._conflicts:
            who = ", ".join(f"{s.package} ({s.target})" for s in self._conflicts[name])
            raise PluginError(f"stage {name!r} is registered by more than one package: {who}")
        if name not in sources:
            known = self.names()
            raise PluginError(
                f"unknown stage {name!r}{suggest(name, known)} "
                f"(registered: {', '.join(known) or 'none'})"
            )
        source = sources[name]
        try:
            cls = _import_target(source.target)
        except PluginError as exc:
            raise PluginError(
                f"stage {name!r} from package {source.package} failed: {exc}"
            ) from exc
        self._classes[name] = cls
        return cls


#: The registry configs use unless given another.
default_registry = Registry()


def register_stage(name: str):
    """Class decorator registering a stage in the default registry (for code, not packages)."""

    def decorate(cls: type[Stage]) -> type[Stage]:
        return default_registry.register(name, cls)

    return decorate
