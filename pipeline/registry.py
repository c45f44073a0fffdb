"""Stage registry: built-in and plugin stages, found by name.

Stages are announced through the entry-point group ``meshseg.stages``; the
built-in ones are listed in meshseg's own ``pyproject.toml`` exactly as a
plugin lists its own. Entry points are read lazily and a stage's module is
imported only when a config uses it, so a broken plugin is reported by the
config that names it and bothers nobody else.

Installed entry-point plugins and classes registered in code
(:func:`register_stage`, :meth:`Registry.register`) are trusted: naming them
in a config needs no permission, since the user installed or wrote them.

A config may also name an unpackaged class as ``package.module:ClassName``.
Importing that module runs whatever code it holds, so a config downloaded from
somewhere could run arbitrary code. meshseg therefore imports nothing named
this way unless the user opts in: ``--allow-code`` on the command line, or
``allow_code=True`` from Python (:func:`meshseg.segment`,
:func:`meshseg.pipeline.config.load_config`, ...). Without it the reference is reported
as a config problem (file and line) that says how to opt in; the module is not
imported, so none of its code runs. A reference that is exactly the
``module:Class`` target of an installed or registered stage is trusted like
that stage.
"""

from __future__ import annotations

import importlib
import importlib.metadata as metadata
import inspect
from collections.abc import Callable
from dataclasses import dataclass

from meshseg.errors import PluginError
from meshseg.pipeline.params import suggest
from meshseg.pipeline.stage import Stage, check_param_names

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


def _check_reference(target: str) -> None:
    if target.count(":") != 1 or not all(target.split(":")):
        raise PluginError(
            f"{target!r} is not a valid stage reference; write it as 'package.module:ClassName'"
        )


def _import_target(target: str) -> type[Stage]:
    _check_reference(target)
    module_name, _, attr = target.partition(":")
    try:
        module = importlib.import_module(module_name)
    except (Exception, SystemExit) as exc:  # a plugin calling sys.exit() on import, too
        raise PluginError(
            f"cannot import module {module_name!r} for stage {target!r}: "
            f"{type(exc).__name__}: {exc}"
        ) from exc
    try:
        obj = getattr(module, attr)
    except AttributeError as exc:
        raise PluginError(f"module {module_name!r} has no attribute {attr!r}") from exc
    except Exception as exc:  # a module-level __getattr__ that fails
        raise PluginError(
            f"cannot get {attr!r} from module {module_name!r}: {type(exc).__name__}: {exc}"
        ) from exc
    if not (inspect.isclass(obj) and issubclass(obj, Stage)):
        raise PluginError(f"{target!r} is not a subclass of meshseg.Stage")
    try:
        check_param_names(obj)
    except TypeError as exc:
        raise PluginError(f"stage {target!r} declares a parameter it cannot have: {exc}") from None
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
        self._references: dict[str, type[Stage]] = {}
        self._conflicts: dict[str, list[StageSource]] = {}

    def _discover(self) -> dict[str, StageSource]:
        if self._sources is None:
            self._sources = {}
            if self._use_entry_points:
                # a distribution's name is read from its metadata file: once per distribution,
                # not once per stage it announces (parsing it took about 1 ms each time)
                names: dict[int, str] = {}
                for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
                    dist = ep.dist
                    if dist is None:
                        package = "<unknown>"
                    elif id(dist) in names:
                        package = names[id(dist)]
                    else:
                        package = names[id(dist)] = dist.name
                    source = StageSource(ep.name, ep.value, package)
                    if ep.name in self._sources and self._sources[ep.name].target != ep.value:
                        self._conflicts.setdefault(ep.name, [self._sources[ep.name]]).append(source)
                        continue
                    self._sources[ep.name] = source
        return self._sources

    def register(self, name: str, cls: type[Stage]) -> type[Stage]:
        """Register ``cls`` under ``name``; a second registration of a name raises.

        A parameter named like a :class:`Stage` attribute (``run``, ``name``,
        ``params``...) is refused here as when the class is made.

        Returns ``cls`` so it can be used as ``registry.register("x", X)``.
        """
        sources = self._discover()
        if not (inspect.isclass(cls) and issubclass(cls, Stage)):
            raise PluginError(f"cannot register {cls!r} as stage {name!r}: not a Stage subclass")
        try:
            check_param_names(cls)  # again: params may have changed since the class was made
        except TypeError as exc:
            raise PluginError(f"cannot register stage {name!r}: {exc}") from None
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

    def get(self, name: str, *, allow_code: bool = False) -> type[Stage]:
        """The stage class for ``name`` or a ``module:Class`` reference.

        Parameters
        ----------
        name : str
            A registered stage name, or ``package.module:ClassName``.
        allow_code : bool
            Import the module of a ``module:Class`` reference. Without it such a
            reference is refused and nothing is imported, unless it is exactly
            the target of an installed or registered stage (those are trusted).

        Raises
        ------
        PluginError
            Unknown name (with the registered names and a suggestion), a
            plugin that fails to import, a name two packages claim, or a
            ``module:Class`` reference without ``allow_code``.
        """
        if ":" in name and name not in self._classes:
            return self._get_reference(name, allow_code)
        if name in self._classes:
            return self._classes[name]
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

    def source_of(self, name: str) -> StageSource:
        """Where the stage a config names as ``name`` comes from.

        Like :meth:`source`, but also for ``module:Class`` references (package
        ``<module:Class in a config>``, or the installed or registered stage
        whose target it is) and for names that are not registered.
        """
        sources = self._discover()
        if name in sources:
            return sources[name]
        for source in sources.values():
            if source.target == name:
                return source
        package = "<module:Class in a config>" if ":" in name else "<unknown>"
        return StageSource(name, name, package)

    def _get_reference(self, target: str, allow_code: bool) -> type[Stage]:
        _check_reference(target)
        trusted = [s for s in self._discover().values() if s.target == target]
        if trusted:
            return self.get(trusted[0].name)
        if not allow_code:
            raise PluginError(
                f"stage {target!r} names Python code to import; meshseg imports nothing named "
                "in a config unless you allow it, as that runs the module's code: if you trust "
                "this config, run with --allow-code (or pass allow_code=True from Python), or "
                "install the stage as a plugin"
            )
        if target not in self._references:
            self._references[target] = _import_target(target)
        return self._references[target]


#: The registry configs use unless given another.
default_registry = Registry()


def register_stage(name: str) -> Callable[[type[Stage]], type[Stage]]:
    """Class decorator registering a stage in the default registry (for code, not packages).

    A stage registered this way is trusted: configs may name it without
    ``--allow-code``.
    """

    def decorate(cls: type[Stage]) -> type[Stage]:
        return default_registry.register(name, cls)

    return decorate
