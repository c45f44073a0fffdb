"""Stage registry: entry-point discovery, lazy import, clear failures."""

from __future__ import annotations

import importlib.metadata as metadata
import sys
import types

import pytest

import meshseg.pipeline.registry as registry_module
from meshseg import Param, Stage
from meshseg.errors import ConfigError, PluginError
from meshseg.pipeline.config import config_from_data
from meshseg.pipeline.registry import Registry, default_registry


class Dummy(Stage):
    """A stage for registry tests."""

    requires = ("labels",)
    provides = ("labels",)
    params = {"rounds": Param(int, 1, "rounds", low=1)}

    def run(self, state):
        return state


class FakeDist:
    def __init__(self, name: str) -> None:
        self.name = name


def fake_entry_point(name: str, value: str, dist: str) -> metadata.EntryPoint:
    ep = metadata.EntryPoint(name, value, registry_module.ENTRY_POINT_GROUP)
    object.__setattr__(ep, "dist", FakeDist(dist))
    return ep


@pytest.fixture
def plugin_module(monkeypatch: pytest.MonkeyPatch) -> str:
    module = types.ModuleType("fake_meshseg_plugin")
    module.Dummy = Dummy
    monkeypatch.setitem(sys.modules, "fake_meshseg_plugin", module)
    return "fake_meshseg_plugin"


def test_builtin_stages_come_through_entry_points() -> None:
    names = default_registry.names()
    for name in ("simplify", "distance", "affinity", "embed", "seed", "kmeans", "project"):
        assert name in names
        assert default_registry.source(name).package == "meshseg"
        assert issubclass(default_registry.get(name), Stage)


def test_plugin_found_through_entry_points(
    monkeypatch: pytest.MonkeyPatch, plugin_module: str
) -> None:
    eps = [
        fake_entry_point("dummy", f"{plugin_module}:Dummy", "dummy-plugin"),
        fake_entry_point("broken", "missing_module_for_test:Stage", "broken-plugin"),
    ]
    monkeypatch.setattr(registry_module.metadata, "entry_points", lambda group: eps)
    reg = Registry()
    assert reg.names() == ["broken", "dummy"]  # listing imports nothing
    assert reg.get("dummy") is Dummy
    assert reg.source("dummy").package == "dummy-plugin"
    with pytest.raises(PluginError) as info:
        reg.get("broken")
    assert str(info.value) == (
        "stage 'broken' from package broken-plugin failed: cannot import module "
        "'missing_module_for_test' for stage 'missing_module_for_test:Stage': "
        "ModuleNotFoundError: No module named 'missing_module_for_test'"
    )


def test_broken_plugin_only_fails_the_config_that_uses_it(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    reg = Registry(entry_points=False)
    for name in ("distance", "affinity", "embed", "seed", "kmeans"):
        reg.register(name, default_registry.get(name))
    reg._sources["broken"] = registry_module.StageSource(
        "broken", "missing_module_for_test:Stage", "broken-plugin"
    )
    good = {"stages": ["distance", "affinity", "embed", "seed", "kmeans"]}
    assert len(config_from_data(good, registry=reg).stages) == 5
    with pytest.raises(ConfigError) as info:
        config_from_data({"stages": [*good["stages"], "broken"]}, registry=reg)
    (problem,) = info.value.problems
    assert problem.path == "stages[5]"
    assert problem.message.startswith("stage 'broken' from package broken-plugin failed")


def test_two_packages_claiming_one_name(monkeypatch: pytest.MonkeyPatch, plugin_module) -> None:
    eps = [
        fake_entry_point("dummy", f"{plugin_module}:Dummy", "first-plugin"),
        fake_entry_point("dummy", "other_module:Other", "second-plugin"),
    ]
    monkeypatch.setattr(registry_module.metadata, "entry_points", lambda group: eps)
    with pytest.raises(PluginError) as info:
        Registry().get("dummy")
    assert str(info.value) == (
        "stage 'dummy' is registered by more than one package: first-plugin "
        f"({plugin_module}:Dummy), second-plugin (other_module:Other)"
    )


def test_second_registration_names_both_places() -> None:
    reg = Registry(entry_points=False)
    reg.register("dummy", Dummy)
    reg.register("dummy", Dummy)  # the same class again is harmless

    class Other(Dummy):
        pass

    with pytest.raises(PluginError) as info:
        reg.register("dummy", Other)
    assert "already registered" in str(info.value)
    assert f"{__name__}:Dummy" in str(info.value)
    assert "Other" in str(info.value)


def test_unknown_stage_lists_registered_names() -> None:
    reg = Registry(entry_points=False)
    reg.register("dummy", Dummy)
    with pytest.raises(PluginError) as info:
        reg.get("dumy")
    assert str(info.value) == "unknown stage 'dumy'; did you mean 'dummy'? (registered: dummy)"


@pytest.mark.parametrize(
    ("reference", "message"),
    [
        ("nocolon", "'nocolon' is not a valid stage reference"),
        ("a:b:c", "'a:b:c' is not a valid stage reference"),
        ("meshseg.stages.kmeans:Missing", "module 'meshseg.stages.kmeans' has no attribute"),
    ],
)
def test_bad_module_references(reference: str, message: str) -> None:
    with pytest.raises(PluginError) as info:
        registry_module._import_target(reference)
    assert message in str(info.value)


def test_stage_declarations_are_checked_when_the_class_is_made() -> None:
    with pytest.raises(TypeError, match="unknown state field 'labelz'"):

        class Bad(Stage):
            requires = ("labelz",)

    with pytest.raises(TypeError, match="scope must be"):

        class Bad2(Stage):
            scope = "everywhere"


@pytest.mark.parametrize(
    "name", ["run", "name", "params", "requires", "provides", "scope", "values", "from_checked"]
)
def test_parameters_named_like_stage_attributes_are_refused(name: str) -> None:
    with pytest.raises(TypeError) as info:
        type("Clash", (Stage,), {"params": {name: Param(int, 1, "x")}, "run": Dummy.run})
    message = str(info.value)
    assert f"Clash.params[{name!r}]: the name {name!r} is taken by the Stage interface" in message
    assert "rename the parameter" in message


def test_parameters_named_like_the_class_own_attributes_are_refused() -> None:
    with pytest.raises(TypeError, match=r"Helper already has an attribute 'smooth'"):

        class Helper(Stage):
            """Has a method and a parameter of the same name."""

            params = {"smooth": Param(int, 1, "rounds")}

            def smooth(self, labels):
                return labels

    with pytest.raises(TypeError, match="must be a Python identifier"):
        type("Dashed", (Stage,), {"params": {"min-area": Param(float, 0.1, "x")}})
    with pytest.raises(TypeError, match="names starting with '_'"):
        type("Private", (Stage,), {"params": {"_cache": Param(int, 1, "x")}})


def test_a_clash_added_after_the_class_is_refused_at_registration() -> None:
    class Later(Stage):
        """Gets a bad parameter after it is made."""

    Later.params = {"provides": Param(int, 1, "x")}
    with pytest.raises(
        PluginError, match=r"cannot register stage 'later': .*Later\.params\['provides'\]: the name"
    ):
        Registry(entry_points=False).register("later", Later)


def test_a_clashing_plugin_is_one_config_problem(tmp_path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "clashing_plugin.py").write_text(
        "from meshseg import Param, Stage\n\n\n"
        "class Clash(Stage):\n"
        "    params = {'run': Param(int, 1, 'x')}\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(ConfigError) as info:
        config_from_data({"stages": ["clashing_plugin:Clash"]}, allow_code=True)
    (problem,) = info.value.problems
    assert "cannot import module 'clashing_plugin'" in str(problem)
    assert "Clash.params['run']: the name 'run' is taken by the Stage interface" in str(problem)


def test_built_in_stages_pass_the_name_check() -> None:
    for name in default_registry.names():
        cls = default_registry.get(name)
        if cls.__module__.startswith("meshseg."):
            Registry(entry_points=False).register(name, cls)


def test_python_keyword_arguments_are_checked_like_yaml() -> None:
    with pytest.raises(ConfigError) as info:
        Dummy(rounds=0, colour="red")
    assert [str(p) for p in info.value.problems] == [
        "<python>: Dummy.rounds: must be an int in [1, inf); got 0",
        "<python>: Dummy.colour: unknown parameter (valid: rounds)",
    ]
    assert Dummy(rounds=3).rounds == 3


def test_a_distribution_name_is_read_once_for_all_its_stages(
    monkeypatch: pytest.MonkeyPatch, plugin_module: str
) -> None:
    class CountingDist:
        reads = 0

        def __init__(self, name: str) -> None:
            self._name = name

        @property
        def name(self) -> str:  # importlib.metadata parses the METADATA file here
            CountingDist.reads += 1
            return self._name

    first, second = CountingDist("first-plugin"), CountingDist("second-plugin")
    eps = []
    for name, dist in (("a", first), ("b", first), ("c", first), ("d", second)):
        ep = metadata.EntryPoint(name, f"{plugin_module}:Dummy", registry_module.ENTRY_POINT_GROUP)
        object.__setattr__(ep, "dist", dist)
        eps.append(ep)
    monkeypatch.setattr(registry_module.metadata, "entry_points", lambda group: eps)
    reg = Registry()
    assert [reg.source(n).package for n in "abcd"] == ["first-plugin"] * 3 + ["second-plugin"]
    assert CountingDist.reads == 2
