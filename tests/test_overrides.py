"""Overrides: typed ``{key: value}`` from Python, ``key=value`` strings (YAML values) from --set."""

from __future__ import annotations

import pytest
import trimesh

import meshseg
from meshseg.api import resolve_config
from meshseg.errors import ConfigError
from meshseg.pipeline import overrides as overrides_module
from meshseg.pipeline.config import config_from_data
from meshseg.pipeline.overrides import apply_overrides, override_items
from meshseg.pipeline.params import Param
from meshseg.pipeline.stage import Stage


class Tagged(Stage):
    """Keeps a text parameter (to see whether an override's text was read as YAML)."""

    params = {"tag": Param(str, "plain", "any text")}
    requires = ("labels",)
    provides = ("labels",)

    def run(self, state):
        state.notes["tag"] = self.tag
        return state


TAGGED = {"stages": ["distance", "affinity", {"embed": {"k": 2}}, "seed", "kmeans",
                     "test_overrides:Tagged"]}  # fmt: skip


def test_python_values_are_taken_as_they_are_and_strings_are_read_as_yaml() -> None:
    # "on" and "007" read as YAML are True and 7; from Python they stay text
    typed = config_from_data(TAGGED, overrides={"test_overrides:Tagged.tag": "on"},
                             allow_code=True)  # fmt: skip
    assert typed.stages[-1].values["tag"] == "on"
    with pytest.raises(ConfigError, match="tag"):  # True is not a str
        config_from_data(TAGGED, overrides=["test_overrides:Tagged.tag=on"], allow_code=True)
    assert override_items({"embed.k": 6, "seed": 3}) == [
        ("embed.k", 6, "overrides['embed.k']"),
        ("seed", 3, "overrides['seed']"),
    ]
    assert override_items(["embed.k=6", "merge.threshold=3.0"]) == [
        ("embed.k", 6, "--set embed.k=6"),
        ("merge.threshold", 3.0, "--set merge.threshold=3.0"),
    ]


def test_segment_passes_k_seed_and_overrides_without_text(monkeypatch) -> None:
    # meshseg.segment(k=6) must not become "k=6" parsed back as YAML
    def no_text(text):
        raise AssertionError(f"parsed {text!r} back from text")

    monkeypatch.setattr(overrides_module, "parse_override", no_text)
    mesh = trimesh.creation.icosphere(2, radius=0.5)
    result = meshseg.segment(mesh, "fixed-k", k=3, seed=5, overrides={"kmeans.max_iter": 50})
    assert result.k == 3
    assert result.report["seed"] == 5
    kmeans = next(s for s in result.report["config"]["stages"] if "kmeans" in s)
    assert kmeans["kmeans"]["max_iter"] == 50


def test_the_api_and_the_command_line_forms_give_the_same_spec() -> None:
    typed = resolve_config("default", {"merge.threshold": 3.5, "k": 4, "seed": 2})
    text = resolve_config("default", ["merge.threshold=3.5", "k=4", "seed=2"])
    assert typed.data == text.data and typed.seed == text.seed == 2


def test_segment_refuses_override_strings_with_one_line() -> None:
    mesh = trimesh.creation.icosphere(1)
    with pytest.raises(ConfigError, match=r"takes overrides as a dict.*--set"):
        meshseg.segment(mesh, overrides=["merge.threshold=3.0"])


def test_bad_python_overrides_name_their_key() -> None:
    with pytest.raises(ConfigError, match=r"overrides\['nosuch.param'\].*no stage named"):
        resolve_config("default", {"nosuch.param": 1})
    with pytest.raises(ConfigError, match=r"overrides\['embed.k'\]: stages\[3\].k: .*got 'six'"):
        resolve_config("default", {"embed.k": "six"})
    problems = apply_overrides({"stages": []}, {}, {3: 1})
    assert problems and "override keys are 'stage.param' strings" in problems[0].message


@pytest.mark.parametrize(
    ("text", "value"),
    [("1e-4", 1e-4), ("2.5E-3", 2.5e-3), ("+3e-2", 0.03), (".5e-1", 0.05), ("0.1", 0.1)],
)
def test_exponent_floats_are_numbers_on_the_command_line_and_in_files(text, value, tmp_path):
    """PyYAML's YAML 1.1 reads 1e-4 as a string; a config and --set read it as the number."""
    assert override_items([f"embed.tol={text}"]) == [
        ("embed.tol", value, f"--set embed.tol={text}")
    ]
    path = tmp_path / "tol.yaml"
    stages = ["distance", "affinity", f"embed: {{k: 2, tol: {text}}}", "seed", "kmeans"]
    path.write_text("stages:\n" + "".join(f"  - {entry}\n" for entry in stages))
    from meshseg.pipeline.config import load_config

    spec = load_config(path)
    assert spec.stages[2].values["tol"] == value
    # what is not a number stays text, and a float parameter names it
    assert override_items(["embed.tol=1e-4x"])[0][1] == "1e-4x"
