"""Data between stages goes through the framework: declared fields, the full-mesh memo, outputs.

A stage adds files to the run's output set through ``state.outputs``; the
runner maps per-face ones to the input's faces and :func:`meshseg.outputs.write_outputs`
writes them with the labels and the report, as one set. Full-mesh data is
computed once, in :class:`~meshseg.pipeline.memo.FullMeshMemo`. ``distance_power``
is a declared field the config check follows.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

from meshseg.cli import main
from meshseg.errors import ConfigError, StageBugError
from meshseg.io.segfile import read_seg
from meshseg.outputs import write_outputs
from meshseg.pipeline.memo import FullMeshMemo
from meshseg.pipeline.runner import Pipeline, RunHooks
from meshseg.pipeline.stage import COMPONENT_SCOPE, Stage
from meshseg.pipeline.state import State
from meshseg.stages.affinity import AffinityStage, affinity_matrix
from meshseg.stages.distance import DistanceStage
from meshseg.stages.embed import EmbedStage
from meshseg.stages.kmeans import KMeansStage
from meshseg.stages.seed import SeedStage

from shapes import body_with_limbs


class Notes(Stage):
    """Adds three outputs: labels (halves of the mesh), JSON and text."""

    requires = ("labels",)
    provides = ("labels",)

    def run(self, state: State) -> State:
        halves = (np.arange(len(state.mesh.faces)) >= len(state.mesh.faces) // 2).astype(int)
        state.outputs.labels("halves", halves)
        state.outputs.json("counts", {"faces": len(state.mesh.faces)})
        state.outputs.text("notes.txt", "hello\n")
        return state


class WrongLength(Stage):
    requires = ("labels",)
    provides = ("labels",)

    def run(self, state: State) -> State:
        state.outputs.labels("short", np.zeros(3, dtype=np.int64))
        return state


class PerComponent(Stage):
    scope = COMPONENT_SCOPE
    requires = ("labels",)
    provides = ("labels",)

    def run(self, state: State) -> State:
        state.outputs.json("part", {})
        return state


class PlainAffinity(Stage):
    """A plugin affinity that does not say how -log W grows with distance."""

    scope = COMPONENT_SCOPE
    requires = ("distances",)
    provides = ("affinity",)

    def run(self, state: State) -> State:
        state.affinity, _ = affinity_matrix(state.distances)
        return state


CALLS: list[int] = []


def expensive(mesh: trimesh.Trimesh) -> int:
    CALLS.append(1)
    return len(mesh.faces)


class Ahead(Stage):
    """Waits on nothing, but computes what later stages declared (as simplify does)."""

    def run(self, state: State) -> State:
        state.full_mesh_memo.prefetch()
        return state


class Asks(Stage):
    """Declares full-mesh data and asks for it."""

    requires = ("labels",)
    provides = ("labels",)

    def full_mesh_needs(self):
        return {"faces": expensive}

    def run(self, state: State) -> State:
        state.notes["faces"] = state.full_mesh_data("faces", expensive)
        return state


def spectral(*extra: Stage, k=3) -> list[Stage]:
    return [DistanceStage(), AffinityStage(), EmbedStage(k=k), SeedStage(), KMeansStage(), *extra]


@pytest.fixture(scope="module")
def mesh() -> trimesh.Trimesh:
    return body_with_limbs(4, 800)[0]


def test_a_plugin_stages_outputs_are_written_with_the_set(mesh, tmp_path: Path) -> None:
    result = Pipeline(spectral(Notes())).run(mesh, hooks=RunHooks())
    assert set(result.outputs) == {"halves", "counts", "notes.txt"}
    written = write_outputs(tmp_path, "m", mesh, result, render=False)
    names = sorted(p.name for p in written)
    assert names == sorted(
        ["m.seg", "m.ply", "m.halves.seg", "m.halves.ply", "m.counts.json", "m.notes.txt", "m.json"]
    )
    assert written[-1].name == "m.json"  # the manifest, last
    manifest = json.loads((tmp_path / "m.json").read_text())
    assert {f["name"] for f in manifest["outputs"]["files"]} == set(names) - {"m.json"}
    assert json.loads((tmp_path / "m.counts.json").read_text()) == {"faces": len(mesh.faces)}
    assert (tmp_path / "m.notes.txt").read_text() == "hello\n"
    halves = read_seg(tmp_path / "m.halves.seg", len(mesh.faces))
    assert set(np.unique(halves)) == {0, 1}


def test_the_cli_writes_a_plugin_stages_outputs(mesh, tmp_path: Path, capsys) -> None:
    path = tmp_path / "m.off"
    path.write_text(trimesh.exchange.off.export_off(mesh))
    config = tmp_path / "c.yaml"
    config.write_text(
        "seed: 0\nstages: [distance, affinity, {embed: {k: 3}}, seed, kmeans,"
        " {'test_stage_outputs:Notes': {}}]\n"
    )
    out = tmp_path / "out"
    assert main(["segment", str(path), "-o", str(out), "-c", str(config), "--allow-code"]) == 0
    capsys.readouterr()
    assert (out / "m.halves.seg").is_file() and (out / "m.counts.json").is_file()
    listed = {f["name"] for f in json.loads((out / "m.json").read_text())["outputs"]["files"]}
    assert {"m.seg", "m.ply", "m.halves.seg", "m.halves.ply", "m.notes.txt"} <= listed


def test_per_face_outputs_are_mapped_to_the_input_faces(mesh) -> None:
    # two duplicate faces: the input check sets them aside, the runner maps them back
    twins = np.array([7, 500])
    faces = np.vstack([mesh.faces, mesh.faces[twins][:, ::-1]])
    doubled = trimesh.Trimesh(mesh.vertices, faces, process=False)
    result = Pipeline(spectral(Notes())).run(doubled, hooks=RunHooks())
    assert result.report["input"]["duplicate_faces"] == 2
    halves = result.outputs["halves"].data
    assert halves.shape == (len(faces),)
    np.testing.assert_array_equal(halves[-2:], halves[twins])


def test_a_per_face_output_of_the_wrong_length_is_the_stages_bug(mesh) -> None:
    with pytest.raises(StageBugError, match=r"per-face output 'short'.*one integer per face"):
        Pipeline(spectral(WrongLength())).run(mesh, hooks=RunHooks())


def test_a_per_component_stage_may_not_add_outputs(mesh) -> None:
    with pytest.raises(StageBugError, match="only whole-mesh stages"):
        Pipeline(spectral(PerComponent())).run(mesh, hooks=RunHooks())


def test_an_affinity_without_distance_power_is_refused_before_automatic_k() -> None:
    stages = [DistanceStage(), PlainAffinity(), EmbedStage(), SeedStage(), KMeansStage()]
    with pytest.raises(ConfigError, match=r"requires 'distance_power'.*provided by: affinity"):
        Pipeline(stages)


def test_an_affinity_without_distance_power_serves_a_fixed_k(mesh) -> None:
    stages = [DistanceStage(), PlainAffinity(), EmbedStage(k=3), SeedStage(), KMeansStage()]
    assert Pipeline(stages).run(mesh, hooks=RunHooks()).k == 3


def test_the_affinity_stage_provides_distance_power() -> None:
    assert "distance_power" in AffinityStage.provides
    assert "distance_power" in EmbedStage.requirements({"k": "auto", "method": "dense"})
    assert "distance_power" not in EmbedStage.requirements({"k": 4, "method": "dense"})
    assert EmbedStage.requirements({"k": "auto", "method": "nystrom"}) == ()


def test_the_full_mesh_memo_computes_once_and_shares(mesh) -> None:
    memo = FullMeshMemo(mesh)
    CALLS.clear()
    memo.want("faces", expensive)
    assert memo.wanted == ("faces",) and "faces" not in memo
    memo.prefetch()
    assert memo.get("faces", expensive) == len(mesh.faces)
    assert memo.get("faces", expensive) == len(mesh.faces)
    assert CALLS == [1] and memo.wanted == ()


def test_declared_full_mesh_data_is_computed_ahead_once(mesh) -> None:
    CALLS.clear()
    result = Pipeline([Ahead(), *spectral(Asks(), Asks())]).run(mesh, hooks=RunHooks())
    assert CALLS == [1]  # computed by Ahead, shared by both Asks
    notes = [r["notes"] for r in result.report["stages"] if r["stage"] == "asks"]
    assert notes == [{"faces": len(mesh.faces)}] * 2
    assert "faces" not in result.state.full_mesh_memo  # freed when the run ended


def test_a_state_for_another_mesh_gets_its_own_memo(mesh) -> None:
    other = body_with_limbs(3, 400)[0]
    state = State(mesh=mesh, full_mesh=mesh, rng=np.random.default_rng(0))
    CALLS.clear()
    state.full_mesh_data("faces", expensive)
    state.full_mesh = other
    assert state.full_mesh_data("faces", expensive) == len(other.faces)
    assert CALLS == [1, 1]


# --------------------------------------------------------------------------- working-mesh data

WORKING_CALLS: list[tuple[int, str]] = []


def working_faces(working: trimesh.Trimesh, memo: FullMeshMemo) -> tuple[int, int]:
    import threading

    WORKING_CALLS.append((len(working.faces), threading.current_thread().name))
    return len(working.faces), len(memo.mesh.faces)


class Halve(Stage):
    """Replaces the working mesh with its first half of faces (as simplify replaces it)."""

    replaces_mesh = True

    def run(self, state: State) -> State:
        faces = np.arange(len(state.mesh.faces) // 2)
        state.mesh = state.mesh.submesh([faces], append=True)
        return state


class AsksWorking(Stage):
    """Declares working-mesh data, asks for it, and carries labels to the full mesh."""

    requires = ("labels",)
    provides = ("labels",)
    restores_mesh = True

    def working_mesh_needs(self):
        return {"sizes": working_faces}

    def run(self, state: State) -> State:
        state.notes["sizes"] = state.working_mesh_data("sizes", working_faces)
        state.labels = np.zeros(len(state.full_mesh.faces), dtype=np.int64)
        state.mesh = state.full_mesh
        return state


@pytest.mark.parametrize(("threshold", "in_thread"), [(0, True), (10**9, False)])
def test_working_mesh_data_starts_in_a_thread_after_the_mesh_is_replaced(
    mesh, monkeypatch, threshold, in_thread
) -> None:
    import meshseg.pipeline.runner as runner

    monkeypatch.setattr(runner, "BACKGROUND_FULL_FACES", threshold)
    WORKING_CALLS.clear()
    result = Pipeline([Halve(), *spectral(AsksWorking(), k=2)]).run(mesh, hooks=RunHooks())
    half = len(mesh.faces) // 2
    notes = [r["notes"] for r in result.report["stages"] if r["stage"] == "asksworking"]
    assert notes == [{"sizes": (half, len(mesh.faces))}]
    # computed once; on a large input in its own thread, else when asked
    assert len(WORKING_CALLS) == 1 and WORKING_CALLS[0][0] == half
    assert (WORKING_CALLS[0][1] == "meshseg-sizes") is in_thread
    assert result.state.full_mesh_memo._started == {}  # nothing left behind


def test_working_mesh_data_started_for_another_mesh_is_not_used(mesh) -> None:
    other = body_with_limbs(3, 400)[0]
    memo = FullMeshMemo(mesh)
    memo.want_with_working("sizes", working_faces)
    WORKING_CALLS.clear()
    memo.start_with_working(other)
    assert memo.get_with_working("sizes", working_faces, mesh) == (len(mesh.faces),) * 2
    assert (len(mesh.faces), "MainThread") in WORKING_CALLS  # computed again, for this mesh
    WORKING_CALLS.clear()
    memo.start_with_working(other)
    got = memo.get_with_working("sizes", working_faces, other)  # waits for the thread
    assert got == (len(other.faces), len(mesh.faces))
    assert WORKING_CALLS == [(len(other.faces), "meshseg-sizes")]  # the thread's, none here


def test_an_error_in_the_working_mesh_thread_is_raised_where_it_is_asked_for(mesh) -> None:
    def broken(working, memo):
        raise ValueError("no nearest face")

    memo = FullMeshMemo(mesh)
    memo.want_with_working("broken", broken)
    memo.start_with_working(mesh)
    with pytest.raises(ValueError, match="no nearest face"):
        memo.get_with_working("broken", broken, mesh)
