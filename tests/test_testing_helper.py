"""meshseg.testing.run_stage: one stage on a mesh, for plugin authors' unit tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from meshseg.errors import ConfigError, StageBugError, StageError
from meshseg.pipeline.params import Param
from meshseg.pipeline.stage import COMPONENT_SCOPE, Stage
from meshseg.pipeline.state import State
from meshseg.stages.kmeans import KMeansStage
from meshseg.stages.seed import SeedStage
from meshseg.testing import run_stage

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "meshseg-merge-small"


@pytest.fixture(scope="module")
def mesh() -> trimesh.Trimesh:
    return trimesh.creation.icosphere(2)


@pytest.fixture
def merge_small(monkeypatch: pytest.MonkeyPatch) -> type[Stage]:
    monkeypatch.syspath_prepend(str(EXAMPLE))
    from meshseg_merge_small import MergeSmallStage

    return MergeSmallStage


def test_the_example_plugin_runs_with_its_labels_filled_in(merge_small, mesh) -> None:
    state = run_stage(merge_small, mesh, min_area=0.05)
    assert state.labels.shape == (len(mesh.faces),)
    after = state.notes["segments_after"]
    assert after == state.labels.max() + 1 < state.notes["segments_before"]
    area = np.bincount(state.labels, weights=mesh.area_faces)
    assert area.min() >= 0.05 * mesh.area
    assert state.extras.ns("merge_small")["merged"] == state.notes["segments_before"] - after


def test_given_fields_are_used_and_not_filled(merge_small, mesh) -> None:
    labels = (mesh.triangles_center[:, 0] > 0.9).astype(np.int64)  # a small cap
    state = run_stage(merge_small, mesh, {"labels": labels}, min_area=0.2)
    assert np.all(state.labels == 0)
    assert state.distances is None  # nothing else ran


def test_a_built_in_stage_gets_what_it_needs_from_the_default_pipeline(mesh) -> None:
    state = run_stage(KMeansStage, mesh)
    assert state.embedding is not None and state.seeds is not None
    assert state.labels.shape == (len(mesh.faces),)
    assert state.notes["segments"] == state.labels.max() + 1
    again = run_stage("kmeans", mesh)
    assert np.array_equal(state.labels, again.labels)  # the same seed, the same run


def test_parameters_are_checked_as_from_python(mesh) -> None:
    with pytest.raises(ConfigError, match=r"KMeansStage\.colour: unknown parameter"):
        run_stage(KMeansStage, mesh, colour=1)
    with pytest.raises(TypeError, match="pass the class"):
        run_stage(SeedStage(), mesh, foo=1)


def test_missing_fields_are_named_without_fill(mesh) -> None:
    with pytest.raises(ValueError) as caught:
        run_stage(SeedStage, mesh, fill=False)
    message = str(caught.value)
    assert "SeedStage requires 'embedding', 'k', not given (fill=False)" in message
    assert "fields={'embedding': ..., 'k': ...}" in message


def test_a_field_no_default_stage_provides_is_named(mesh) -> None:
    class NeedsNotes(Stage):
        """Reads another plugin's data."""

        requires = ("extras.other",)
        provides = ("labels",)

        def run(self, state: State) -> State:
            state.labels = np.zeros(len(state.mesh.faces), dtype=np.int64)
            return state

    with pytest.raises(ValueError, match=r"requires 'extras\.other'.*fields=\{'extras': \{'other'"):
        run_stage(NeedsNotes, mesh)
    state = run_stage(NeedsNotes, mesh, {"extras": {"other": {"x": 1}}})
    assert state.labels.max() == 0


def test_unknown_field_names_are_refused(mesh) -> None:
    with pytest.raises(ValueError, match="did you mean 'labels'"):
        run_stage(KMeansStage, mesh, {"lables": np.zeros(3)})


class _Rounds(Stage):
    """Counts its rounds (a parameter named like a run_stage keyword goes through params=)."""

    params = {"seed": Param(int, 0, "a parameter named like run_stage's own keyword")}
    provides = ("labels",)

    def run(self, state: State) -> State:
        state.labels = np.full(len(state.mesh.faces), self.seed, dtype=np.int64)
        state.notes["draw"] = float(state.rng.random())
        return state


def test_params_named_like_keywords_go_through_params(mesh) -> None:
    state = run_stage(_Rounds, mesh, params={"seed": 3}, seed=1)
    assert np.all(state.labels == 3)
    assert state.notes["draw"] != run_stage(_Rounds, mesh, seed=2).notes["draw"]


def test_contract_breaks_are_bugs_and_stage_errors_pass_unchanged(mesh) -> None:
    class Forgets(Stage):
        """Declares labels and leaves them out."""

        provides = ("labels",)

        def run(self, state: State) -> State:
            return state

    class Refuses(Stage):
        """Refuses its input."""

        def run(self, state: State) -> State:
            raise StageError("needs an open mesh")

    with pytest.raises(StageBugError, match="provides 'labels' but left it empty"):
        run_stage(Forgets, mesh)
    with pytest.raises(StageError) as caught:
        run_stage(Refuses, mesh)
    assert str(caught.value) == "needs an open mesh"


def test_per_component_stages_need_one_component(mesh) -> None:
    class PerPart(Stage):
        """Labels one component."""

        scope = COMPONENT_SCOPE
        provides = ("labels",)

        def run(self, state: State) -> State:
            assert state.component is not None and state.component.count == 1
            state.labels = np.zeros(len(state.mesh.faces), dtype=np.int64)
            return state

    run_stage(PerPart, mesh)
    two = trimesh.util.concatenate([mesh, mesh.copy().apply_translation([5, 0, 0])])
    with pytest.raises(ValueError, match="runs per connected component and this mesh has 2"):
        run_stage(PerPart, two)
