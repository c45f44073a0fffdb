"""Values are checked once, at the boundary; errors get their location once, from the runner.

A config checks every parameter value when it loads and builds its stages
with ``Stage.from_checked``, which checks nothing again; ``Stage(**values)``
from Python checks once. Stages and the pure functions under them raise
plain messages, and the runner puts ``file:line: stages[i] (name):`` in
front exactly once.
"""

from __future__ import annotations

import re
import textwrap
from pathlib import Path

import pytest
import trimesh

import meshseg.pipeline.params as params_module
import meshseg.pipeline.stage as stage_module
from meshseg.cli import main
from meshseg.errors import ConfigError, MeshError, MeshsegError, StageError
from meshseg.pipeline.config import config_from_data, load_config
from meshseg.pipeline.runner import Pipeline
from meshseg.stages.distance import DistanceStage

from shapes import limbs_off_file

PLUGIN = '''
from meshseg import Param, Stage, State
from meshseg.errors import MeshError, StageError


class Refuses(Stage):
    """Refuses its input with an actionable message."""

    params = {"why": Param(str, "stage", "which error to raise", choices=("stage", "mesh"))}

    def run(self, state: State) -> State:
        if self.why == "mesh":
            raise MeshError("the mesh has no boundary to cut along; give an open mesh")
        raise StageError("needs at least 2 segments; put it after 'kmeans'")
'''

TAIL = "  - distance\n  - affinity\n  - embed: {k: 3}\n  - seed\n  - kmeans\n"


@pytest.fixture(scope="module")
def mesh_file(tmp_path_factory) -> Path:
    return limbs_off_file(tmp_path_factory.mktemp("mesh"), 4, 600)[0]


@pytest.fixture
def plugin(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    folder = tmp_path / "site"
    folder.mkdir()
    (folder / "errplug_layered.py").write_text(PLUGIN)
    monkeypatch.syspath_prepend(str(folder))
    return "errplug_layered:Refuses"


def line_of(path: Path, text: str) -> int:
    return next(i for i, line in enumerate(path.read_text().splitlines(), 1) if text in line)


def cli_error(capsys, *argv: str) -> str:
    code = main(list(argv))
    err = capsys.readouterr().err
    assert code == 2, err
    lines = [line for line in err.splitlines() if line.startswith("meshseg: error: ")]
    assert len(lines) == 1, err
    return lines[0].removeprefix("meshseg: error: ")


def test_a_stage_error_gets_exactly_one_location_through_the_cli(
    capsys, tmp_path: Path, mesh_file: Path, plugin: str
) -> None:
    config = tmp_path / "run.yaml"
    config.write_text(f"seed: 0\nstages:\n  - {plugin}\n" + TAIL)
    line = line_of(config, plugin)
    message = cli_error(
        capsys,
        *("segment", str(mesh_file), "-c", str(config), "-o", str(tmp_path / "out")),
        "--allow-code",
        "-q",
    )
    assert message == (
        f"{config}:{line}: stages[0] ({plugin}): needs at least 2 segments; put it after 'kmeans'"
    )
    assert message.count("stages[") == 1


def test_a_domain_error_from_below_gets_the_location_and_keeps_its_class(
    tmp_path: Path, plugin: str
) -> None:
    config = tmp_path / "run.yaml"
    config.write_text(f"seed: 0\nstages:\n  - {plugin}: {{why: mesh}}\n" + TAIL)
    pipeline = Pipeline.from_spec(load_config(config, allow_code=True))
    with pytest.raises(MeshError) as caught:
        pipeline.run(trimesh.creation.icosphere(1))
    assert str(caught.value) == (
        f"{config}:{line_of(config, plugin)}: stages[0] ({plugin}): "
        "the mesh has no boundary to cut along; give an open mesh"
    )


def _tail() -> dict:
    return {"stages": ["distance", "affinity", {"embed": {"k": 3}}, "seed", "kmeans"]}


def test_stage_objects_from_python_get_the_position_and_name(plugin: str) -> None:
    from errplug_layered import Refuses

    pipeline = Pipeline([Refuses(), *Pipeline.from_dict(_tail()).stages])
    with pytest.raises(StageError) as caught:
        pipeline.run(trimesh.creation.icosphere(1))
    assert str(caught.value) == (
        "stages[0] (refuses): needs at least 2 segments; put it after 'kmeans'"
    )


def test_an_error_inside_a_sub_pipeline_names_each_stage_once(
    capsys, tmp_path: Path, mesh_file: Path, plugin: str
) -> None:
    config = tmp_path / "nested.yaml"
    config.write_text(
        "seed: 0\nstages:\n"
        + TAIL
        + textwrap.indent(
            "- recurse:\n    min_faces: 20\n    min_contrast: 0\n    stages:\n"
            f"      - {plugin}\n"
            + "".join(f"      - {s}\n" for s in ("distance", "affinity", "embed: {k: 2}"))
            + "      - seed\n      - kmeans\n",
            "  ",
        )
    )
    outer, inner = line_of(config, "- recurse"), line_of(config, plugin)
    message = cli_error(
        capsys,
        *("segment", str(mesh_file), "-c", str(config), "-o", str(tmp_path / "out")),
        "--allow-code",
        "-q",
    )
    assert message == (
        f"{config}:{outer}: stages[5] (recurse): "
        f"{config}:{inner}: stages[5].stages[0] ({plugin}): "
        "needs at least 2 segments; put it after 'kmeans'"
    )


def test_a_bad_value_is_reported_once_at_the_config_boundary(capsys, tmp_path: Path) -> None:
    config = tmp_path / "bad.yaml"
    config.write_text(
        "seed: 0\nstages:\n  - simplify: {target_faces: 2}\n" + TAIL + "  - project\n"
    )
    code = main(["validate", str(config)])
    err = capsys.readouterr().err
    assert code == 2
    assert err == (
        "meshseg: error: config has 1 problem:\n"
        f"  {config}:3: stages[0].target_faces: must be an int in [4, inf); got 2\n"
    )


def test_validate_names_the_bad_value_once(tmp_path: Path) -> None:
    config = tmp_path / "bad.yaml"
    config.write_text(
        "seed: 0\nstages:\n  - simplify: {target_faces: 2}\n" + TAIL + "  - project\n"
    )
    with pytest.raises(ConfigError) as caught:
        load_config(config)
    (problem,) = caught.value.problems
    assert str(problem) == (
        f"{config}:3: stages[0].target_faces: must be an int in [4, inf); got 2"
    )
    assert not re.search(r"simplify\W+simplify", str(caught.value))


class _Spy:
    def __init__(self, wrapped):
        self.wrapped = wrapped
        self.calls = 0

    def __call__(self, *args, **kwargs):
        self.calls += 1
        return self.wrapped(*args, **kwargs)


def test_a_checked_spec_builds_its_stages_without_checking_again(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    spy = _Spy(params_module.check_params)
    monkeypatch.setattr("meshseg.pipeline.config.check_params", spy)
    monkeypatch.setattr(stage_module, "check_params", spy)
    spec = config_from_data(
        {"stages": ["distance", "affinity", {"embed": {"k": 3}}, "seed", "kmeans"]}
    )
    assert spy.calls == 5  # once per stage, by the config
    pipeline = Pipeline.from_spec(spec)
    assert spy.calls == 5  # building from the checked spec checks nothing again
    assert pipeline.stages[2].k == 3 and pipeline.stages[2].values == spec.stages[2].values
    DistanceStage(delta=0.1)  # Python is a boundary too: checked once
    assert spy.calls == 6


def test_check_values_runs_once_per_boundary(monkeypatch: pytest.MonkeyPatch) -> None:
    from meshseg.stages.embed import EmbedStage

    calls = []
    original = EmbedStage.check_values.__func__

    def counting(cls, values):
        calls.append(dict(values))
        return original(cls, values)

    monkeypatch.setattr(EmbedStage, "check_values", classmethod(counting))
    spec = config_from_data({"stages": ["distance", "affinity", "embed", "seed", "kmeans"]})
    Pipeline.from_spec(spec)
    assert len(calls) == 1
    EmbedStage(k=4)
    assert len(calls) == 2


def test_a_bad_value_from_python_is_one_config_problem() -> None:
    with pytest.raises(ConfigError) as caught:
        DistanceStage(delta=2.0)
    (problem,) = caught.value.problems
    assert str(problem).startswith("<python>: DistanceStage.delta: must be a number in")


def test_pure_functions_raise_domain_errors_without_a_stage_prefix() -> None:
    from meshseg.algorithms.nystrom import nystrom_embedding

    with pytest.raises(MeshsegError) as caught:
        nystrom_embedding(trimesh.creation.icosphere(1), 3, rng=None)
    assert not re.match(r"\w+: ", str(caught.value)), str(caught.value)
