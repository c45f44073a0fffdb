"""The config checker: every kind of bad config, with the exact message pinned."""

from __future__ import annotations

from pathlib import Path

import pytest

from meshseg.api import CONFIG_DIR, shipped_configs
from meshseg.errors import ConfigError
from meshseg.pipeline.config import config_from_data, load_config
from meshseg.pipeline.registry import Registry, default_registry
from meshseg.pipeline.runner import Pipeline

BUILTIN = (
    "affinity",
    "distance",
    "embed",
    "kmeans",
    "merge",
    "project",
    "recurse",
    "seed",
    "simplify",
)


def builtin_registry() -> Registry:
    """Only meshseg's own stages, so pinned messages don't depend on installed plugins."""
    registry = Registry(entry_points=False)
    for name in BUILTIN:
        registry.register(name, default_registry.get(name))
    return registry


GOOD = """\
seed: 3
stages:
  - simplify: {target_faces: 2000}
  - distance: {delta: 0.03, eta: 0.15}
  - affinity
  - embed: {k: 4}
  - seed
  - kmeans
  - project
"""


def write(tmp_path: Path, text: str, name: str = "run.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def problems_of(path: Path, overrides: tuple[str, ...] = ()) -> list[str]:
    with pytest.raises(ConfigError) as info:
        load_config(path, overrides, registry=builtin_registry())
    return [str(p) for p in info.value.problems]


def test_every_shipped_config_loads() -> None:
    names = shipped_configs()
    assert {"default", "fixed-k"} <= set(names)
    for name in names:
        spec = load_config(CONFIG_DIR / f"{name}.yaml")
        assert spec.stages, name
        Pipeline.from_spec(spec)


def test_good_config_is_checked_and_built(tmp_path: Path) -> None:
    spec = load_config(write(tmp_path, GOOD))
    assert spec.seed == 3
    assert [s.name for s in spec.stages][:3] == ["simplify", "distance", "affinity"]
    assert spec.stages[3].values["k"] == 4
    assert spec.stages[1].values["delta"] == 0.03
    pipeline = Pipeline.from_spec(spec)
    assert pipeline.stages[3].k == 4


def test_yaml_syntax_error_names_file_line_and_column(tmp_path: Path) -> None:
    path = write(tmp_path, "seed: 0\nstages:\n  - distance\n  - affinity: {kernel: gaussian}}\n")
    (message,) = problems_of(path)
    assert message.startswith(f"{path}:4:33: invalid YAML: ")
    assert "fix the syntax there" in message


def test_all_problems_are_reported_at_once(tmp_path: Path) -> None:
    text = """\
seed: 0
stagse: []
stages:
  - simplfy: {target_faces: 2000}
  - distance: {delta: 2.0, etta: 0.1}
  - affinity: {kernel: gausian}
  - embed: {k: 0}
  - seed
  - kmeans: {max_iter: "many"}
"""
    path = write(tmp_path, text)
    assert problems_of(path) == [
        f"{path}:2: stagse: unknown top-level key; did you mean 'stages'? "
        "(valid: seed, stages, description, ensemble)",
        f"{path}:4: stages[0]: unknown stage 'simplfy'; did you mean 'simplify'? "
        "(registered: affinity, distance, embed, kmeans, merge, project, recurse, seed, "
        "simplify)",
        f"{path}:5: stages[1].delta: must be a number in [0.0, 1.0]; got 2.0",
        f"{path}:5: stages[1].etta: unknown parameter; did you mean 'eta'? "
        "(valid: delta, eta, max_faces, n_jobs, thickness)",
        f"{path}:6: stages[2].kernel: must be one of 'literal', 'gaussian', 'laplace'; "
        "got 'gausian'; did you mean 'gaussian'?",
        f"{path}:7: stages[3].k: must be an int in [1, 64] or 'auto'; got 0",
        f"{path}:9: stages[5].max_iter: must be an int in [1, 10000]; got 'many'",
    ]


def test_requirement_not_provided_by_an_earlier_stage(tmp_path: Path) -> None:
    path = write(tmp_path, "stages:\n  - distance\n  - embed\n  - seed\n  - kmeans\n")
    # embed's automatic k also needs the kernel's distance_power, which affinity provides
    assert problems_of(path) == [
        f"{path}:3: stages[1]: stage 'embed' requires {field!r}, which no earlier stage "
        "provides; add a stage that provides it before this one (provided by: affinity)"
        for field in ("affinity", "distance_power")
    ]


def test_simplify_without_project_is_caught(tmp_path: Path) -> None:
    text = "stages:\n  - simplify\n  - distance\n  - affinity\n  - embed\n  - seed\n  - kmeans\n"
    path = write(tmp_path, text)
    assert problems_of(path) == [
        f"{path}:2: stages[0]: stage 'simplify' replaces the working mesh but no later stage "
        "carries the labels back to the full mesh; add '- project' at the end"
    ]


def test_pipeline_without_labels_is_caught(tmp_path: Path) -> None:
    path = write(tmp_path, "stages:\n  - distance\n  - affinity\n")
    (message,) = problems_of(path)
    assert message == (
        f"{path}:3: stages[1]: the pipeline ends without labels; end it with a stage that "
        "provides 'labels' (provided by: kmeans, merge, project, recurse)"
    )


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("", ": a config is a mapping with 'seed' and 'stages' keys; got an empty file"),
        ("seed: 0\n", ":1: missing key 'stages': list the stages to run in order"),
        (
            "seed: -1\nstages: [distance, affinity, embed, seed, kmeans]\n",
            ":1: seed: must be a non-negative int; got -1",
        ),
        (
            "stages: []\n",
            ":1: stages: must be a non-empty list of stages, e.g. "
            "[distance, affinity, embed, seed, kmeans]",
        ),
        (
            "stages:\n  - {distance: {}, affinity: {}}\n",
            ":2: stages[0]: a stage entry is a stage name or a mapping with exactly one key, "
            "the stage name, e.g. '- distance: {delta: 0.03}'; got "
            "{'distance': {}, 'affinity': {}}",
        ),
        (
            "stages:\n  - distance: 3\n",
            ":2: stages[0]: parameters of stage 'distance' must be a mapping, e.g. {k: 4}; got 3",
        ),
        (
            "stages:\n  - distance: {delta: 0.1, delta: 0.2}\n",
            ":2: stages[0].distance.delta: key given twice; keep one",
        ),
    ],
)
def test_malformed_configs(tmp_path: Path, text: str, expected: str) -> None:
    path = write(tmp_path, text)
    messages = problems_of(path)
    assert messages[0] == f"{path}{expected}"


def test_overrides_go_through_the_same_checks(tmp_path: Path) -> None:
    path = write(tmp_path, GOOD)
    spec = load_config(path, ["embed.k=7", "seed=11", "stages[1].eta=0.2"])
    assert spec.stages[3].values["k"] == 7
    assert spec.stages[1].values["eta"] == 0.2
    assert spec.seed == 11
    assert spec.data["stages"][3] == {"embed": {"k": 7}}
    assert problems_of(path, ("embed.k=0", "embd.k=3", "stages[9].k=2", "nonsense")) == [
        "--set embd.k=3: embd: no stage named 'embd' in the config; did you mean 'embed'? "
        "(stages: affinity, distance, embed, kmeans, project, seed, simplify)",
        "--set stages[9].k=2: stages[9]: no such stage; the config has 7",
        "--set nonsense: write overrides as stage.param=value, e.g. embed.k=6",
        "--set embed.k=0: stages[3].k: must be an int in [1, 64] or 'auto'; got 0",
    ]


def test_override_of_a_repeated_stage_must_use_its_index(tmp_path: Path) -> None:
    text = GOOD.replace("  - project\n", "  - project\n  - project\n")
    path = write(tmp_path, text)
    assert problems_of(path, ("project.refine=none",)) == [
        "--set project.refine=none: project: stage 'project' appears more than once; "
        "use stages[6].refine, stages[7].refine"
    ]


def test_module_class_reference_and_plugin_import_failure(tmp_path: Path) -> None:
    data = {
        "stages": [
            "distance",
            "affinity",
            "embed",
            "seed",
            "kmeans",
            "no_such_module_xyz:Stage",
            "meshseg.stages.kmeans:kmeans",
        ]
    }
    with pytest.raises(ConfigError) as info:
        config_from_data(data, registry=builtin_registry(), allow_code=True)
    messages = [p.message for p in info.value.problems]
    assert messages == [
        "cannot import module 'no_such_module_xyz' for stage 'no_such_module_xyz:Stage': "
        "ModuleNotFoundError: No module named 'no_such_module_xyz'",
        "'meshseg.stages.kmeans:kmeans' is not a subclass of meshseg.Stage",
    ]
    # without allow_code neither reference is imported; both say how to opt in
    with pytest.raises(ConfigError) as info:
        config_from_data(data, registry=builtin_registry())
    messages = [p.message for p in info.value.problems]
    assert len(messages) == 2 and all("--allow-code" in m for m in messages)
    # the exact target of an installed stage is trusted like the stage
    ok = config_from_data({"stages": [*data["stages"][:4], "meshseg.stages.kmeans:KMeansStage"]})
    assert ok.stages[-1].cls.__name__ == "KMeansStage"
