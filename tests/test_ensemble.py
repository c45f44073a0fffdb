"""The ensemble block: each member is the run --set would give; the medoid is kept."""

from __future__ import annotations

import os

import numpy as np
import pytest
import trimesh

from meshseg.algorithms.medoid import medoid, rand_disagreement
from meshseg.api import resolve_config
from meshseg.errors import ConfigError, StageError
from meshseg.evaluation.metrics import rand_index_error
from meshseg.pipeline.config import config_from_data
from meshseg.pipeline.runner import Pipeline, RunHooks

from shapes import body_with_limbs

STAGES = [
    {"simplify": {"target_faces": 600}},
    {"distance": {"delta": 0.03, "eta": 0.02}},
    {"affinity": {"kernel": "laplace"}},
    {"embed": {"k": 10}},
    "seed",
    "kmeans",
    {"merge": {"threshold": 4.0, "k": 4}},
    {"project": {"eta": 0.02}},
]
VALUES = [420, 500, 560]
NAMES = [next(iter(s)) if isinstance(s, dict) else s for s in STAGES]


def config(ensemble=None, **extra):
    data = {"seed": 0, "stages": [dict(s) if isinstance(s, dict) else s for s in STAGES]}
    if ensemble is not None:
        data["ensemble"] = ensemble
    data.update(extra)
    return data


def block(**changes):
    return {"vary": "simplify.target_faces", "values": VALUES, **changes}


@pytest.fixture(scope="module")
def body():
    """An uneven noisy ellipsoid: four parts of it are cut differently on every working mesh."""
    sphere = trimesh.creation.icosphere(3)
    noise = 1 + 0.05 * np.random.default_rng(0).standard_normal(len(sphere.vertices))
    return trimesh.Trimesh(sphere.vertices * noise[:, None] * [1.6, 1.0, 0.8], sphere.faces)


@pytest.fixture(scope="module")
def plain_runs(body):
    """The run --set simplify.target_faces=v gives, for every member value."""
    return {
        v: Pipeline.from_spec(config_from_data(config(), overrides={"simplify.target_faces": v}))
        .run(body)
        .labels
        for v in VALUES
    }


def problems_of(data, overrides=()):
    with pytest.raises(ConfigError) as info:
        config_from_data(data, overrides=overrides)
    return {p.path: p.message for p in info.value.problems}


# -- the medoid ----------------------------------------------------------------


def test_rand_disagreement_is_the_benchmark_metric():
    rng = np.random.default_rng(3)
    for _ in range(20):
        n = int(rng.integers(2, 400))
        a = rng.integers(0, int(rng.integers(1, 9)), n)
        b = rng.integers(0, int(rng.integers(1, 9)), n) * 7 - 3  # any integers
        assert rand_disagreement(a, b) == pytest.approx(rand_index_error(a, b), abs=1e-12)
    a = rng.integers(0, 5, 100)
    assert rand_disagreement(a, (a + 2) * 10) == 0.0  # the same partition, renamed


def test_medoid_is_the_central_labeling():
    base = np.repeat(np.arange(4), 25)
    near = base.copy()
    near[:3] = 1  # 3 faces moved
    far = np.repeat(np.arange(2), 50)  # a coarser cut
    other = base.copy()
    other[:5] = 2  # 5 faces moved
    index, table = medoid([far, near, base, other])
    assert index == 2
    assert np.allclose(table, table.T) and np.all(np.diag(table) == 0)
    assert medoid([base, base.copy(), far])[0] == 0  # of equals, the first
    with pytest.raises(Exception, match="no segmentations"):
        medoid([])


# -- the block's checks ---------------------------------------------------------


@pytest.mark.parametrize(
    ("changes", "path", "words"),
    [
        ({"vary": "simplfy.target_faces"}, "ensemble.vary", "did you mean 'simplify'"),
        ({"vary": "simplify.faces"}, "ensemble.vary", "no parameter 'faces'"),
        ({"vary": "target_faces"}, "ensemble.vary", "stage.param"),
        ({"values": [400, 500]}, "ensemble.values", "three or more"),
        ({"values": []}, "ensemble.values", "non-empty list"),
        ({"values": [400, 2, 500]}, "ensemble.values[1]", "simplify.target_faces"),
        ({"values": [400, 500, 400]}, "ensemble.values[2]", "listed twice"),
        ({"through": "porject"}, "ensemble.through", "did you mean 'project'"),
        (
            {"through": "distance", "vary": "embed.k", "values": [8, 10, 12]},
            "ensemble.through",
            "comes before",
        ),
        ({"max_faces": 0}, "ensemble.max_faces", "positive int"),
        ({"agree": 1.5}, "ensemble.agree", "in [0, 1)"),
        ({"jobs": 0}, "ensemble.jobs", "positive int"),
        ({"jobs": "two"}, "ensemble.jobs", "'auto'"),
        ({"members": 3}, "ensemble.members", "unknown key"),
    ],
)
def test_bad_blocks_are_named(changes, path, words):
    found = problems_of(config(block(**changes)))
    assert path in found, found
    assert words in found[path]


def test_a_block_that_is_not_a_mapping_is_named():
    found = problems_of(config([420, 500, 560]))
    assert "must be a mapping" in found["ensemble"]


def test_through_defaults_to_project_and_must_exist():
    data = config(block())
    data["stages"] = [*data["stages"][:-1], {"project": {"eta": 0.02}}]
    spec = config_from_data(data).ensemble
    assert spec is not None and spec.through == len(STAGES) - 1 and spec.index == 0
    no_project = {"seed": 0, "stages": ["distance", "affinity", "embed", "seed", "kmeans"]}
    found = problems_of({**no_project, "ensemble": {"vary": "embed.k", "values": [3, 4, 5]}})
    assert "default, 'project'" in found["ensemble.through"]


# -- overrides ------------------------------------------------------------------


def test_overrides_of_the_block():
    assert config_from_data(config(block()), overrides=["ensemble=null"]).ensemble is None
    one = config_from_data(config(block()), overrides=["ensemble.values=[450]"]).ensemble
    assert one.values == (450,) and not one.active(1500)
    found = problems_of(config(block()), overrides=["ensemble.valeus=[1, 2, 3]"])
    assert "unknown key; did you mean 'values'" in found["ensemble.valeus"]
    found = problems_of(config(), overrides=["ensemble.values=[1, 2, 3]"])
    assert "no ensemble block" in found["ensemble.values"]


def test_setting_the_varied_parameter_runs_that_value_alone():
    spec = config_from_data(config(block()), overrides=["simplify.target_faces=450"])
    assert spec.ensemble.values == (450,)
    assert spec.stages[0].values["target_faces"] == 450
    assert spec.data["ensemble"]["values"] == [450]  # the report's config says so
    spec = config_from_data(config(block()), overrides={"stages[0].target_faces": 470})
    assert spec.ensemble.values == (470,)
    # another stage's parameter leaves the members alone
    assert config_from_data(config(block()), overrides=["merge.threshold=5"]).ensemble.values == (
        tuple(VALUES)
    )


# -- runs -----------------------------------------------------------------------


def test_the_ensemble_keeps_the_medoid_of_the_plain_runs(body, plain_runs):
    result = Pipeline.from_spec(config_from_data(config(block()))).run(body)
    runs = [plain_runs[v] for v in VALUES]
    expected, table = medoid(runs)
    assert len({tuple(r) for r in runs}) == 3  # the members differ, so the choice means something
    notes = result.report["ensemble"]
    assert notes["chosen"] == expected and notes["value"] == VALUES[expected]
    assert np.array_equal(result.labels, runs[expected])
    for m, row in enumerate(notes["members"]):
        assert row["value"] == VALUES[m]
        assert row["parts"] == int(runs[m].max()) + 1
        assert row["disagreement"] == pytest.approx(table[m].sum() / 2, abs=1e-6)
    members = [r for r in result.report["stages"] if "member" in r]
    assert [r["member"] for r in members] == [m for m in range(3) for _ in STAGES]
    assert result.report["stages"][-1]["stage"] == "ensemble"
    assert result.tree is not None  # the kept member's merge tree, cut at once
    assert np.array_equal(result.at(result.k), result.labels)


def test_the_ensemble_is_reproducible(body):
    spec = config_from_data(config(block()))
    a = Pipeline.from_spec(spec).run(body).labels
    b = Pipeline.from_spec(spec).run(body).labels
    assert np.array_equal(a, b)


def test_a_small_input_runs_once_per_distinct_member(body):
    small = body_with_limbs(4, 500)[0]
    assert len(small.faces) < 550
    result = Pipeline.from_spec(config_from_data(config(block(values=[550, 600, 700])))).run(small)
    notes = result.report["ensemble"]
    assert [row.get("same_as") for row in notes["members"]] == [None, 0]  # the mesh untouched
    assert notes["not_run"] == [700]  # the first two are the same run: a third cannot win
    ran = [(r["member"], r["stage"]) for r in result.report["stages"] if "member" in r]
    assert ran == [(0, name) for name in NAMES] + [(1, "simplify")]
    alone = Pipeline.from_spec(config_from_data(config())).run(small).labels
    assert np.array_equal(result.labels, alone)


def test_inputs_above_max_faces_run_once_with_the_stages_own_value(body, plain_runs):
    spec = config_from_data(config(block(max_faces=1000)))
    assert len(body.faces) > 1000
    result = Pipeline.from_spec(spec).run(body)
    assert "ensemble" not in result.report
    alone = Pipeline.from_spec(config_from_data(config())).run(body).labels
    assert np.array_equal(result.labels, alone)
    assert not any(np.array_equal(alone, plain_runs[v]) for v in VALUES)  # not a member's


def test_members_that_end_off_the_full_mesh_are_refused(body):
    spec = config_from_data(config(block(through="merge")))
    with pytest.raises(StageError, match=r"ensemble.through.*'project'"):
        Pipeline.from_spec(spec).run(body)


def test_the_shipped_default_is_an_ensemble_of_distinct_odd_members():
    spec = resolve_config("default", [])
    assert spec.ensemble is not None and spec.ensemble.vary == "simplify.target_faces"
    values = spec.ensemble.values
    assert len(values) >= 3 and len(values) % 2 == 1 and len(set(values)) == len(values)
    assert spec.stages[spec.ensemble.through].name == "project"
    assert resolve_config("default", ["ensemble=null"]).ensemble is None


def test_members_that_agree_stop_the_ensemble(body, plain_runs):
    first, second = plain_runs[VALUES[0]], plain_runs[VALUES[1]]
    gap = rand_disagreement(first, second)
    assert gap > 0
    near = Pipeline.from_spec(config_from_data(config(block(agree=gap)))).run(body)
    assert near.report["ensemble"]["not_run"] == [VALUES[2]]
    assert near.report["ensemble"]["chosen"] == 0 and np.array_equal(near.labels, first)
    assert {r["member"] for r in near.report["stages"] if "member" in r} == {0, 1}
    apart = Pipeline.from_spec(config_from_data(config(block(agree=gap / 2)))).run(body)
    assert "not_run" not in apart.report["ensemble"]
    assert len(apart.report["ensemble"]["members"]) == 3


def test_the_hooks_hear_each_run_and_the_choice(body):
    from meshseg.pipeline.runner import RunHooks

    class Heard(RunHooks):
        def __init__(self):
            self.lines = []

        def on_member(self, text):
            self.lines.append(text)

    heard = Heard()
    result = Pipeline.from_spec(config_from_data(config(block()))).run(body, hooks=heard)
    lines = [line for line in heard.lines if line != "ensemble: runs 1 and 2 side by side"]
    assert len(heard.lines) - len(lines) == int(result.report["ensemble"]["side_by_side"])
    assert lines[:3] == [
        f"ensemble: run {m + 1} of 3, simplify.target_faces={v}" for m, v in enumerate(VALUES)
    ]
    chosen = result.report["ensemble"]["chosen"]
    assert lines[3].startswith(f"ensemble: kept run {chosen + 1} ")


# -- the first two members side by side ------------------------------------------


class Heard(RunHooks):
    """Hooks that note every stage line and ensemble line, in order."""

    def __init__(self):
        self.stages = []
        self.lines = []

    def after_stage(self, index, stage, faces, seconds):
        self.stages.append((index, stage.name, faces))

    def on_member(self, text):
        self.lines.append(text)


def without_seconds(records):
    return [{k: v for k, v in r.items() if k not in ("seconds", "notes")} for r in records]


@pytest.mark.parametrize("agree", [0.0, 0.99])  # three members, and two that agree
def test_side_by_side_members_give_the_run_one_after_the_other_gives(body, agree):
    runs = {}
    for jobs in (1, 2):
        heard = Heard()
        spec = config_from_data(config(block(jobs=jobs, agree=agree)))
        runs[jobs] = (Pipeline.from_spec(spec).run(body, hooks=heard), heard)
    (alone, heard_alone), (both, heard_both) = runs[1], runs[2]
    assert np.array_equal(both.labels, alone.labels)
    assert np.array_equal(both.tree.merges, alone.tree.merges)
    assert np.array_equal(both.tree.pieces, alone.tree.pieces)
    assert both.report["ensemble"]["chosen"] == alone.report["ensemble"]["chosen"]
    strip = [
        {k: v for k, v in m.items() if k != "seconds"} for m in both.report["ensemble"]["members"]
    ]
    assert strip == [
        {k: v for k, v in m.items() if k != "seconds"} for m in alone.report["ensemble"]["members"]
    ]
    # every member's stage records, in member order, and every stage line was shown
    assert without_seconds(both.report["stages"]) == without_seconds(alone.report["stages"])
    assert sorted(heard_both.stages) == sorted(heard_alone.stages)
    # the ensemble's wall time: at least the slower member side by side, their sum in turn
    assert both.report["ensemble"]["side_by_side"] and not alone.report["ensemble"]["side_by_side"]
    seconds = [[m["seconds"] for m in r.report["ensemble"]["members"]] for r in (alone, both)]
    assert alone.report["ensemble"]["seconds"] >= sum(seconds[0]) - 1e-3
    assert both.report["ensemble"]["seconds"] >= max(seconds[1][:2]) - 1e-3
    assert "ensemble: runs 1 and 2 side by side" in heard_both.lines
    assert "ensemble: runs 1 and 2 side by side" not in heard_alone.lines
    assert len(both.report["ensemble"]["members"]) == (2 if agree else 3)


def test_side_by_side_members_keep_a_member_that_is_the_input_again(body):
    small = body_with_limbs(4, 500)[0]
    spec = config_from_data(config(block(values=[550, 600, 700], jobs=2)))
    result = Pipeline.from_spec(spec).run(small)
    notes = result.report["ensemble"]
    assert [row.get("same_as") for row in notes["members"]] == [None, 0]
    alone = Pipeline.from_spec(config_from_data(config())).run(small).labels
    assert np.array_equal(result.labels, alone)


def refuse_member_in_kmeans(monkeypatch, body, member: int) -> None:
    """kmeans raises on the given member's working mesh, saying which process it ran in."""
    from meshseg.pipeline.registry import default_registry
    from meshseg.testing import run_stage

    kmeans = default_registry.get("kmeans")
    plain = kmeans.run
    faces = len(run_stage("simplify", body, target_faces=VALUES[member]).mesh.faces)
    parent = os.getpid()

    def refuses(self, state):
        if len(state.mesh.faces) == faces:
            where = "child" if os.getpid() != parent else "parent"
            raise StageError(f"refused the member on {faces} faces in the {where}")
        return plain(self, state)

    monkeypatch.setattr(kmeans, "run", refuses)


def test_a_failing_member_in_the_child_fails_the_run_with_its_own_error(body, monkeypatch):
    refuse_member_in_kmeans(monkeypatch, body, 1)
    spec = config_from_data(config(block(jobs=2)))
    with pytest.raises(
        StageError, match=r"stages\[5\] \(kmeans\).*refused the member on \d+ faces in the child"
    ):
        Pipeline.from_spec(spec).run(body)


def test_a_member_whose_state_does_not_pickle_runs_again_in_the_parent(body, monkeypatch, caplog):
    from meshseg.pipeline.registry import default_registry

    kmeans = default_registry.get("kmeans")
    plain = kmeans.run

    def leaves_a_lambda(self, state):
        state = plain(self, state)
        state.notes["callback"] = lambda: None  # a stage's notes travel in the records
        return state

    monkeypatch.setattr(kmeans, "run", leaves_a_lambda)
    with caplog.at_level("INFO", logger="meshseg"):
        result = Pipeline.from_spec(config_from_data(config(block(jobs=2)))).run(body)
    assert "member 2 runs again here, its state did not pickle" in caplog.text
    assert result.report["ensemble"]["side_by_side"] is False
    alone = Pipeline.from_spec(config_from_data(config(block(jobs=1)))).run(body)
    assert np.array_equal(result.labels, alone.labels)
    assert without_seconds(result.report["stages"]) == without_seconds(alone.report["stages"])


def test_a_failing_first_member_stops_the_child_beside_it(body, monkeypatch):
    import multiprocessing

    refuse_member_in_kmeans(monkeypatch, body, 0)
    with pytest.raises(StageError, match=r"refused the member on \d+ faces in the parent"):
        Pipeline.from_spec(config_from_data(config(block(jobs=2)))).run(body)
    assert multiprocessing.active_children() == []  # the second member's child is gone


@pytest.mark.parametrize(("blas", "side_by_side"), [(1, True), (2, False)])
def test_auto_runs_side_by_side_only_while_blas_runs_one_thread(
    body, monkeypatch, blas, side_by_side
):
    import meshseg.pipeline.runner as runner
    from meshseg import parallel

    monkeypatch.setattr(parallel, "available_cpus", lambda: 2)
    monkeypatch.setattr(runner, "blas_thread_counts", lambda: {"libopenblas.so": blas})
    assert len(body.faces) >= runner.SIDE_BY_SIDE_MIN_FACES
    result = Pipeline.from_spec(config_from_data(config(block()))).run(body)
    assert result.report["ensemble"]["side_by_side"] is side_by_side
    small = body_with_limbs(4, 500)[0]
    assert len(small.faces) < runner.SIDE_BY_SIDE_MIN_FACES
    spec = config_from_data(config(block(values=[300, 350, 400])))
    assert Pipeline.from_spec(spec).run(small).report["ensemble"]["side_by_side"] is False
