"""The benchmark runner on tiny Princeton-style folders built from the synthetic shapes."""

from __future__ import annotations

import csv
import json
import math
import os
import signal
from pathlib import Path

import numpy as np
import pytest
from scipy.sparse import csgraph

import meshseg.evaluation.benchmark as bm
from meshseg import Param, Stage
from meshseg.api import resolve_config
from meshseg.batch.engine import LocalExecutor
from meshseg.cli import main
from meshseg.errors import MeshsegError
from meshseg.evaluation.contact_sheet import SHEET_SIZE, SHEET_VIEWS
from meshseg.evaluation.dataset import (
    MODEL_K_FILE,
    MeshEntry,
    category_of,
    fold_of,
    parse_ids,
    read_model_k,
    scan_dataset,
)
from meshseg.evaluation.metrics import METRIC_KEYS, MeshScorer, human_consistency, score_many
from meshseg.evaluation.plan import model_k, parse_k_from, plan_ks
from meshseg.evaluation.report import category_table, markdown_table
from meshseg.evaluation.row import empty_row
from meshseg.evaluation.run import pool_overrides, run_mesh
from meshseg.evaluation.summary import summarize
from meshseg.io.meshes import load_mesh
from meshseg.io.segfile import read_seg
from meshseg.mesh.geometry import dual_graph
from meshseg.outputs import seg_text
from meshseg.pipeline.stage import COMPONENT_SCOPE
from meshseg.runtime import set_blas_threads

from shapes import bead_chain, body_with_limbs, dumbbell


class DualDistance(Stage):
    """Katz-Tal distances by all-pairs Dijkstra on the dual graph (a small distance stage)."""

    scope = COMPONENT_SCOPE
    provides = ("distances",)
    params = {
        "delta": Param(float, 0.5, "geodesic share of the distance", low=0.0, high=1.0),
        "n_jobs": Param(int, 2, "processes (ignored; here to test the worker override)", low=1),
    }

    def run(self, state):
        graph = dual_graph(state.mesh)
        weights = graph.katz_tal_weights(self.delta, 0.15)
        state.distances = csgraph.shortest_path(graph.adjacency(weights)).astype(np.float32)
        return state


class Explode(Stage):
    """Fails on meshes above ``max_faces`` faces (to test failing meshes)."""

    requires = ("labels",)
    provides = ("labels",)
    params = {"max_faces": Param(int, 10**9, "fail above this many faces", low=0)}

    def run(self, state):
        if len(state.mesh.faces) > self.max_faces:
            raise RuntimeError(f"boom on {len(state.mesh.faces)} faces")
        return state


def run_benchmark(*args, **kwargs):
    """``bm.run_benchmark`` with ``allow_code=True``: CONFIG names stages of this module."""
    return bm.run_benchmark(*args, allow_code=True, **kwargs)


CONFIG = {
    "seed": 0,
    "stages": [
        {"test_benchmark:DualDistance": {"delta": 0.5}},
        {"affinity": {"kernel": "gaussian"}},
        {"embed": {"k": "auto", "k_max": 6}},
        "seed",
        "kmeans",
    ],
}


def _write_mesh(root: Path, mesh_id: int, mesh, segs: list[np.ndarray]) -> None:
    (root / "off").mkdir(parents=True, exist_ok=True)
    (root / "off" / f"{mesh_id}.off").write_text(mesh.export(file_type="off"))
    folder = root / "seg" / "Benchmark" / str(mesh_id)
    folder.mkdir(parents=True, exist_ok=True)
    for j, labels in enumerate(segs):
        (folder / f"{mesh_id}_{j}.seg").write_text(seg_text(labels))


def _merged(labels: np.ndarray, src: int, dst: int) -> np.ndarray:
    out = labels.copy()
    out[out == src] = dst
    return out


def build_dataset(root: Path) -> Path:
    """Meshes 1 (Human; counts 5, 4, 5), 21 (Cup; 3, 2: a tie) and 401 (unknown; one seg)."""
    body, body_gt = body_with_limbs(4, target_faces=400)
    _write_mesh(root, 1, body, [body_gt, _merged(body_gt, 4, 0), body_gt])
    bell, bell_gt = dumbbell(target_faces=300)
    _write_mesh(root, 21, bell, [bell_gt, _merged(bell_gt, 1, 0)])
    chain, chain_gt = bead_chain(target_faces=300)
    _write_mesh(root, 401, chain, [chain_gt])
    return root


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    return build_dataset(tmp_path_factory.mktemp("psb"))


@pytest.fixture(scope="module")
def model_run(data: Path, tmp_path_factory):
    out = tmp_path_factory.mktemp("out")
    return run_benchmark(data, CONFIG, out, k_from="model")


def _read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def _num(text: str) -> float:
    return float("nan") if text == "" else float(text)


def _gts(data: Path, mesh_id: int, n: int) -> list[np.ndarray]:
    folder = data / "seg" / "Benchmark" / str(mesh_id)
    paths = sorted(folder.glob("*.seg"), key=lambda p: int(p.stem.split("_")[1]))
    return [read_seg(p, n) for p in paths]


def _close(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, rel=1e-12, abs=1e-15)


# --------------------------------------------------------------------------- pure helpers


def test_category_of_follows_the_benchmark_blocks() -> None:
    assert category_of(1) == "Human"
    assert category_of(20) == "Human"
    assert category_of(21) == "Cup"
    assert category_of(121) == "Octopus"
    assert category_of(141) == "Table"
    assert category_of(261) == "Spring"
    assert category_of(400) == "FourLeg"
    assert category_of(0) == "unknown"
    assert category_of(401) == "unknown"


def test_model_k_takes_the_mode_then_closest_to_median_then_smaller() -> None:
    assert model_k([5, 4, 5]) == 5
    assert model_k([3, 2]) == 2  # tie, both 0.5 from the median: smaller
    assert model_k([2, 2, 4, 4]) == 2
    assert model_k([1, 3, 3, 5, 5, 9]) == 3  # median 4: tie again
    # PSB mesh 9: modes 6 and 16, median 12 -> 16 (as the benchmark's table says)
    assert model_k([3, 6, 6, 6, 7, 10, 10, 12, 13, 15, 16, 16, 16, 20, 52]) == 16
    assert model_k([7, 10, 10, 11, 11, 12, 12, 13, 13, 15, 16, 16, 17]) == 12
    with pytest.raises(MeshsegError, match="no human segmentations"):
        model_k([])


def test_plan_ks_for_every_mode() -> None:
    counts = [5, 4, 5]
    assert plan_ks(counts, "segmentation") == ([5, 4, 5], "segmentation")
    assert plan_ks(counts, "model") == ([5, 5, 5], "model")
    assert plan_ks(counts, "model", meta_k=7) == ([7, 7, 7], "meta")
    assert plan_ks(counts, "auto") == ([None, None, None], "auto")
    assert plan_ks(counts, 3) == ([3, 3, 3], "fixed")


def test_parse_k_from_and_ids() -> None:
    assert parse_k_from("Model") == "model"
    assert parse_k_from("6") == 6
    assert parse_k_from(4) == 4
    for bad in ("0", "many", -2, True):
        with pytest.raises(MeshsegError, match="--k-from"):
            parse_k_from(bad)
    assert parse_ids("1, 21,40-42") == [1, 21, 40, 41, 42]
    for bad in ("x", "5-3", ",", "1.5"):
        with pytest.raises(MeshsegError, match="--ids"):
            parse_ids(bad)


def test_read_model_k_skips_zero_lines_and_names_bad_lines(tmp_path: Path) -> None:
    path = tmp_path / "nseg.txt"
    path.write_text("5\n0\n\n7\n")
    assert read_model_k(path) == {1: 5, 4: 7}
    path.write_text("5\nseven\n")
    with pytest.raises(MeshsegError, match=r"nseg.txt:2: 'seven'"):
        read_model_k(path)


def test_scan_dataset_names_what_is_missing(tmp_path: Path) -> None:
    with pytest.raises(MeshsegError, match="not found"):
        scan_dataset(tmp_path / "nothing")
    with pytest.raises(MeshsegError, match=r"no off/ folder"):
        scan_dataset(tmp_path)
    (tmp_path / "off").mkdir()
    with pytest.raises(MeshsegError, match=r"no seg/Benchmark/ folder"):
        scan_dataset(tmp_path)
    (tmp_path / "seg" / "Benchmark").mkdir(parents=True)
    with pytest.raises(MeshsegError, match=r"holds no <id>.off files"):
        scan_dataset(tmp_path)
    (tmp_path / "off" / "3.off").write_text("OFF\n")
    (tmp_path / "off" / "notes.off").write_text("OFF\n")
    folder = tmp_path / "seg" / "Benchmark" / "3"
    folder.mkdir()
    for name in ("3_10.seg", "3_2.seg", "4_0.seg", "3_x.seg"):
        (folder / name).write_text("0\n")
    found = scan_dataset(tmp_path)
    assert [m.id for m in found.meshes] == [3]
    assert [p.name for p in found.meshes[0].segs] == ["3_2.seg", "3_10.seg"]
    assert found.model_k is None
    with pytest.raises(MeshsegError, match=r"--ids: no mesh file .* id\(s\) 5"):
        scan_dataset(tmp_path, ids=[3, 5])


def _row(mesh_id, status="ok", ri=0.1, human_ri=0.05, cd=0.2, seconds=1.0, **extra):
    row = empty_row(MeshEntry(mesh_id, Path(f"{mesh_id}.off"), ()))
    row.update(status=status, faces=1000)
    if status != "failed":
        row.update({k: ri for k in METRIC_KEYS}, CD=cd, seconds=seconds)
        row.update({f"human_{k}": human_ri for k in METRIC_KEYS})
        row.update({f"one_segment_{k}": 0.9 for k in METRIC_KEYS}, one_segment_CD=float("nan"))
        row["stage_seconds"] = {"distance": seconds * 0.75, "embed": seconds * 0.25}
    row.update(extra)
    return row


def test_summarize_means_over_scored_meshes_and_defined_values() -> None:
    rows = [
        _row(1, ri=0.1, cd=float("nan"), seconds=2.0),
        _row(2, ri=0.3, cd=0.4, seconds=4.0, human_RI=float("nan")),
        _row(3, status="failed", error="boom"),
        _row(21, ri=0.5, seconds=1.0, status="partial"),
        _row(999, ri=0.7),
    ]
    summary = summarize(rows)
    assert list(summary["categories"]) == ["Human", "Cup", "unknown"]
    human = summary["categories"]["Human"]
    assert (human["meshes"], human["ok"], human["failed"], human["scored"]) == (3, 2, 1, 2)
    assert human["meshseg"]["RI"] == pytest.approx(0.2)
    assert human["meshseg"]["CD"] == pytest.approx(0.4)  # mean over defined values
    assert human["human"]["RI"] == pytest.approx(0.05)  # NaN left out
    assert math.isnan(human["one_segment"]["CD"])
    assert human["seconds_per_mesh"] == pytest.approx(3.0)
    assert human["stage_seconds_per_mesh"] == pytest.approx({"distance": 2.25, "embed": 0.75})
    overall = summary["overall"]
    assert (overall["meshes"], overall["scored"], overall["partial"]) == (5, 4, 1)
    assert overall["meshseg"]["RI"] == pytest.approx((0.1 + 0.3 + 0.5 + 0.7) / 4)
    assert overall["seconds_total"] == pytest.approx(8.0)


def test_markdown_table_is_the_readme_table() -> None:
    summary = summarize([_row(1, ri=0.1234, cd=0.5), _row(2, ri=0.2, cd=0.25)])
    lines = markdown_table(summary).splitlines()
    assert lines[0] == "|  | 1-RI | HD | GCE | LCE | CD | seconds/mesh |"
    assert lines[1] == "| --- | ---: | ---: | ---: | ---: | ---: | ---: |"
    assert lines[2] == "| meshseg | 0.162 | 0.162 | 0.162 | 0.162 | 0.375 | 1.00 |"
    assert lines[3] == "| human | 0.050 | 0.050 | 0.050 | 0.050 | 0.050 |  |"
    assert lines[4] == "| one segment | 0.900 | 0.900 | 0.900 | 0.900 | n/a |  |"
    assert len(lines) == 5
    table = category_table(summary, "human")
    assert "| Human | 2 | 0.050 |" in table
    assert table.splitlines()[-1].startswith("| all | 2 |")


# --------------------------------------------------------------------------- runs


def test_model_run_scores_match_the_metrics(data: Path, model_run) -> None:
    out = model_run.outdir
    rows = _read_csv(out / "per_mesh.csv")
    header = list(rows[0])
    for column in ("id", "category", "faces", "k", "status", "error", "seconds"):
        assert column in header
    for key in METRIC_KEYS:
        assert {key, f"human_{key}", f"one_segment_{key}"} <= set(header)
    assert "seconds_embed" in header
    assert [r["id"] for r in rows] == ["1", "21", "401"]
    assert [r["category"] for r in rows] == ["Human", "Cup", "unknown"]
    # k from model: 5 for counts (5, 4, 5), 2 for the tie (3, 2), 3 for the single seg
    assert [r["k"] for r in rows] == ["5", "2", "3"]
    assert [r["k_source"] for r in rows] == ["model"] * 3
    assert [r["segments"] for r in rows] == ["5", "2", "3"]
    assert all(r["status"] == "ok" for r in rows)
    for r in rows:
        mesh_id = int(r["id"])
        mesh = load_mesh(data / "off" / f"{mesh_id}.off")
        assert int(r["faces"]) == len(mesh.faces)
        ours = read_seg(out / "seg" / f"{mesh_id}.seg", len(mesh.faces))
        gts = _gts(data, mesh_id, len(mesh.faces))
        expected = score_many(mesh, ours, gts)
        one = score_many(mesh, np.zeros(len(mesh.faces), int), gts)
        human = human_consistency(mesh, gts) if len(gts) > 1 else None
        for key in METRIC_KEYS:
            assert _close(_num(r[key]), expected[key]), (mesh_id, key)
            assert _close(_num(r[f"one_segment_{key}"]), one[key]), (mesh_id, key)
            if human is None:
                assert r[f"human_{key}"] == ""
            else:
                assert _close(_num(r[f"human_{key}"]), human[key]), (mesh_id, key)
        assert float(r["seconds"]) > 0


def test_model_run_summary_files(model_run) -> None:
    out = model_run.outdir
    rows = _read_csv(out / "per_mesh.csv")
    summary = {(r["group"], r["source"]): r for r in _read_csv(out / "summary.csv")}
    assert set(summary) >= {("Human", "meshseg"), ("Cup", "human"), ("all", "one_segment")}
    for key in ("RI", "HD", "GCE", "LCE"):
        mean = np.mean([_num(r[key]) for r in rows])
        assert _num(summary[("all", "meshseg")][key]) == pytest.approx(mean, rel=1e-12)
        human = np.nanmean([_num(r[f"human_{key}"]) for r in rows])
        assert _num(summary[("all", "human")][key]) == pytest.approx(human, rel=1e-12)
    assert summary[("all", "meshseg")]["scored"] == "3"
    md = (out / "summary.md").read_text()
    assert markdown_table(model_run.summary) in md
    overall = model_run.summary["overall"]
    assert f"| meshseg | {overall['meshseg']['RI']:.3f} |" in md
    assert "## Per category: human" in md and "| Cup | 1 |" in md
    assert "## Failures" not in md
    run = json.loads((out / "run.json").read_text())
    assert run["k_from"] == "model"
    assert run["config"]["stages"][2] == {"embed": {"k": "auto", "k_max": 6}}
    assert run["versions"]["numpy"] == np.__version__
    assert run["ok"] == 3 and run["failed"] == 0
    assert run["worker_overrides"] == []
    assert model_run.exit_code == 0
    assert not (out / "contact_sheet.png").exists()


def test_segmentation_mode_compares_each_human_seg_with_its_own_count(
    data: Path, tmp_path: Path
) -> None:
    result = run_benchmark(data, CONFIG, tmp_path, k_from="segmentation", ids=[1, 21])
    rows = {r["id"]: r for r in _read_csv(tmp_path / "per_mesh.csv")}
    assert rows["1"]["k"] == "4;5" and rows["21"]["k"] == "2;3"
    assert rows["1"]["k_source"] == "segmentation"
    for mesh_id in (1, 21):
        mesh = load_mesh(data / "off" / f"{mesh_id}.off")
        n = len(mesh.faces)
        gts = _gts(data, mesh_id, n)
        scorer = MeshScorer(mesh)
        runs = {}
        for k in {len(np.unique(g)) for g in gts}:
            runs[k] = read_seg(tmp_path / "seg" / f"{mesh_id}_k{k}.seg", n)
            assert len(np.unique(runs[k])) == k
        scores = [scorer.score(runs[len(np.unique(g))], g) for g in gts]
        for key in ("RI", "HD", "GCE", "LCE", "CD"):
            expected = np.nanmean([s[key] for s in scores])
            assert _num(rows[str(mesh_id)][key]) == pytest.approx(expected, rel=1e-12)
    # seg/<id>.seg is the run of the model's k
    main_1 = read_seg(tmp_path / "seg" / "1.seg")
    assert np.array_equal(main_1, runs_of(tmp_path, 1, 5))
    assert result.exit_code == 0


def runs_of(out: Path, mesh_id: int, k: int) -> np.ndarray:
    return read_seg(out / "seg" / f"{mesh_id}_k{k}.seg")


def test_a_human_count_the_config_rejects_makes_a_partial_mesh(tmp_path: Path) -> None:
    mesh, gt = dumbbell(target_faces=300)
    many = np.arange(len(mesh.faces)) % 70  # 70 segments: above embed.k's limit of 64
    _write_mesh(tmp_path / "data", 5, mesh, [gt, many, gt])
    result = run_benchmark(tmp_path / "data", CONFIG, tmp_path / "out", k_from="segmentation")
    row = result.rows[0]
    assert row["status"] == "partial"
    assert "k=70 failed (1 human segmentations left out)" in row["error"]
    assert "embed" in row["error"]
    loaded = load_mesh(tmp_path / "data" / "off" / "5.off")
    ours = read_seg(tmp_path / "out" / "seg" / "5_k3.seg", len(loaded.faces))
    expected = score_many(loaded, ours, [gt, gt])
    assert row["RI"] == pytest.approx(expected["RI"], rel=1e-12)
    assert "| 5 | Human | partial |" in (tmp_path / "out" / "summary.md").read_text()
    assert result.exit_code == 0


def test_auto_and_fixed_k(data: Path, tmp_path: Path) -> None:
    auto = run_benchmark(data, CONFIG, tmp_path / "auto", k_from="auto", ids=[21])
    assert auto.rows[0]["k"] == "auto" and auto.rows[0]["k_source"] == "auto"
    assert int(auto.rows[0]["segments"]) >= 2
    fixed = run_benchmark(data, CONFIG, tmp_path / "fixed", k_from="4", ids=[1, 21])
    assert [r["k"] for r in fixed.rows] == ["4", "4"]
    assert [r["segments"] for r in fixed.rows] == ["4", "4"]
    with pytest.raises(MeshsegError, match="embed"):
        run_benchmark(data, CONFIG, tmp_path / "big", k_from=99)


def test_model_k_comes_from_the_meta_table_when_present(tmp_path: Path) -> None:
    root = build_dataset(tmp_path / "data")
    meta = root / "meta"
    meta.mkdir()
    lines = ["0"] * 30
    lines[0] = "3"  # mesh 1: the table says 3, the human counts say 5
    (meta / "util__parameters__nSeg-ByModel.txt").write_text("\n".join(lines) + "\n")
    lines_seen: list[str] = []
    result = run_benchmark(root, CONFIG, tmp_path / "out", ids=[1, 21], progress=lines_seen.append)
    assert [(r["k"], r["k_source"]) for r in result.rows] == [("3", "meta"), ("2", "model")]
    assert "nSeg-ByModel.txt" in lines_seen[0]
    run = json.loads((tmp_path / "out" / "run.json").read_text())
    assert run["model_k_file"].endswith("meta/util__parameters__nSeg-ByModel.txt")


def test_a_failing_mesh_is_reported_and_the_others_run(tmp_path: Path) -> None:
    root = build_dataset(tmp_path / "data")
    (root / "off" / "21.off").write_text("OFF\n3 1 0\n0 0 0\n1 0\n")  # corrupted
    lines: list[str] = []
    result = run_benchmark(root, CONFIG, tmp_path / "out", progress=lines.append)
    rows = {r["id"]: r for r in _read_csv(tmp_path / "out" / "per_mesh.csv")}
    assert rows["21"]["status"] == "failed"
    assert "21.off" in rows["21"]["error"]
    assert rows["21"]["RI"] == "" and rows["21"]["seconds"] == ""
    assert rows["1"]["status"] == "ok" and rows["401"]["status"] == "ok"
    assert not (tmp_path / "out" / "seg" / "21.seg").exists()
    assert (tmp_path / "out" / "seg" / "1.seg").exists()
    assert result.summary["overall"]["scored"] == 2
    md = (tmp_path / "out" / "summary.md").read_text()
    assert "## Failures" in md and "| 21 | Cup | failed |" in md
    assert "| Cup | 0/1 | n/a |" in md
    assert any("21 Cup" in line and "FAILED" in line for line in lines)
    assert result.exit_code == 0


def test_a_stage_exception_fails_only_its_mesh(data: Path, tmp_path: Path) -> None:
    config = {**CONFIG, "stages": [*CONFIG["stages"], {"test_benchmark:Explode": {}}]}
    result = run_benchmark(
        data, config, tmp_path, k_from=2, overrides=["test_benchmark:Explode.max_faces=350"]
    )
    status = {r["id"]: (r["status"], r["error"]) for r in result.rows}
    assert status[1][0] == "failed"
    assert f"raised RuntimeError: boom on {status_faces(data, 1)} faces" in status[1][1]
    assert "stage 'test_benchmark:Explode'" in status[1][1] and "bug" in status[1][1]
    assert status[21][0] == "ok" and status[401][0] == "ok"


def status_faces(data: Path, mesh_id: int) -> int:
    return len(load_mesh(data / "off" / f"{mesh_id}.off").faces)


def timeless_rows(outdir: Path) -> list[dict[str, str]]:
    """``per_mesh.csv`` of a run without its timing columns."""
    return [
        {k: v for k, v in row.items() if "seconds" not in k}
        for row in _read_csv(outdir / "per_mesh.csv")
    ]


def seg_bytes(outdir: Path) -> dict[str, bytes]:
    """The ``.seg`` files a run wrote, by name."""
    return {p.name: p.read_bytes() for p in sorted((outdir / "seg").glob("*.seg"))}


#: Keys of a run's report that say when, how fast and in how many processes it ran.
RUN_KEYS = {"seconds", "run_id", "written", "n_jobs"}


def _without_run_keys(value):
    if isinstance(value, dict):
        return {k: _without_run_keys(v) for k, v in value.items() if k not in RUN_KEYS}
    if isinstance(value, list):
        return [_without_run_keys(v) for v in value]
    return value


def seg_reports(outdir: Path) -> dict[str, object]:
    """The reports beside the ``.seg`` files, without their timings and run ids."""
    return {
        p.name: _without_run_keys(json.loads(p.read_text()))
        for p in sorted((outdir / "seg").glob("*.json"))
    }


def test_jobs_2_gives_the_bytes_of_jobs_1(data: Path, model_run, tmp_path: Path) -> None:
    parallel = run_benchmark(data, CONFIG, tmp_path, k_from="model", n_jobs=2)
    for ours, theirs in zip(model_run.rows, parallel.rows, strict=True):
        assert ours["id"] == theirs["id"]
        for key in METRIC_KEYS:
            assert _close(ours[key], theirs[key]), key
    # the per-mesh work is the same bytes in this process and in workers
    assert seg_bytes(tmp_path) == seg_bytes(model_run.outdir)
    assert len(seg_bytes(tmp_path)) == 3
    assert seg_reports(tmp_path) == seg_reports(model_run.outdir) != {}
    assert timeless_rows(tmp_path) == timeless_rows(model_run.outdir)
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["worker_overrides"] == ["stages[0].n_jobs=1"]
    assert run["config"]["stages"][0]["test_benchmark:DualDistance"]["n_jobs"] == 1
    assert run["jobs"] == 2 and run["mp_context"] == "fork"
    assert run["executor"] == "LocalExecutor"
    assert json.loads((model_run.outdir / "run.json").read_text())["executor"] == "InlineExecutor"


def test_jobs_2_with_spawned_workers(data: Path, model_run, tmp_path: Path) -> None:
    parallel = run_benchmark(data, CONFIG, tmp_path, ids=[1, 21], n_jobs=2, mp_context="spawn")
    for ours, theirs in zip(model_run.rows[:2], parallel.rows, strict=True):
        assert theirs["status"] == "ok"
        assert _close(ours["RI"], theirs["RI"]) and _close(ours["CD"], theirs["CD"])


class CountingExecutor(LocalExecutor):
    """A local pool that records how many of its tasks ran at once."""

    def __init__(self, jobs: int) -> None:
        super().__init__(jobs)
        self.running = self.most = self.submitted = 0

    def submit(self, fn, task):
        self.submitted += 1
        self.running += 1
        self.most = max(self.most, self.running)
        return super().submit(fn, task)

    def result(self, future):
        self.running -= 1
        return super().result(future)


def test_the_meshes_run_on_a_batch_executor_under_the_memory_budget(
    data: Path, model_run, tmp_path: Path, monkeypatch
) -> None:
    free = CountingExecutor(2)
    run_benchmark(data, CONFIG, tmp_path / "free", executor=free)
    assert free.submitted == 3 and free.most == 2
    # a memory figure below every mesh's planned peak: each mesh runs alone
    monkeypatch.setattr("meshseg.batch.engine.available_memory", lambda: 1 << 20)
    tight = CountingExecutor(2)
    result = run_benchmark(data, CONFIG, tmp_path / "tight", executor=tight)
    assert tight.submitted == 3 and tight.most == 1
    assert [r["status"] for r in result.rows] == ["ok"] * 3
    assert seg_bytes(tmp_path / "tight") == seg_bytes(model_run.outdir)


def dies_on_mesh_21(task):
    """:func:`run_mesh`, but the worker process is killed on mesh 21."""
    if task.entry.id == 21:
        os.kill(os.getpid(), signal.SIGKILL)
    return run_mesh(task)


def test_a_worker_that_dies_gives_a_failed_row_and_the_run_goes_on(
    data: Path, tmp_path: Path, monkeypatch
) -> None:
    monkeypatch.setitem(bm.run_tasks.__globals__, "run_mesh", dies_on_mesh_21)
    result = run_benchmark(data, CONFIG, tmp_path, n_jobs=2)
    status = {r["id"]: (r["status"], r["error"]) for r in result.rows}
    assert status[21][0] == "failed" and "worker process failed" in status[21][1], status
    assert status[1][0] == "ok" and status[401][0] == "ok", status


def test_pool_overrides_respect_the_users_setting() -> None:
    spec = resolve_config(CONFIG, allow_code=True)
    assert pool_overrides(spec, []) == ["stages[0].n_jobs=1"]
    assert pool_overrides(spec, ["stages[0].n_jobs=2"]) == []
    assert pool_overrides(spec, ["test_benchmark:DualDistance.n_jobs=2"]) == []


def _blas_threads_in_worker() -> tuple[dict[str, int], dict[str, int], dict[str, int]]:
    set_blas_threads(2)  # not the count set next (the test session runs with one)
    before = set_blas_threads(1)
    during = set_blas_threads(before)
    after = set_blas_threads(before)
    return before, during, after


@pytest.mark.skipif(not Path("/proc/self/maps").exists(), reason="reads /proc/self/maps (Linux)")
def test_set_blas_threads_sets_and_restores() -> None:
    import concurrent.futures
    import multiprocessing

    context = multiprocessing.get_context("fork")  # leave this process's threads alone
    with concurrent.futures.ProcessPoolExecutor(1, mp_context=context) as pool:
        before, during, after = pool.submit(_blas_threads_in_worker).result()
    if not before:
        pytest.skip("no OpenBLAS or MKL library is loaded (another BLAS build of numpy)")
    assert set(before.values()) == {2}
    assert set(during) == set(before) and all(c == 1 for c in during.values())
    assert after == before


def test_render_writes_a_contact_sheet(data: Path, tmp_path: Path) -> None:
    from PIL import Image

    run_benchmark(data, CONFIG, tmp_path, ids=[1, 21], render=True)
    with Image.open(tmp_path / "contact_sheet.png") as image:
        width, height = image.size
    views = len(SHEET_VIEWS)
    assert width >= 2 * views * SHEET_SIZE and width < 2 * views * SHEET_SIZE + 100
    assert 2 * SHEET_SIZE < height < 2 * SHEET_SIZE + 200  # two rows with captions


def test_cli_runs_and_writes_files(data: Path, tmp_path: Path, capsys) -> None:
    config = tmp_path / "quick.yaml"
    config.write_text(
        "seed: 0\nstages:\n  - test_benchmark:DualDistance\n  - affinity\n"
        "  - embed: {k: auto, k_max: 6}\n  - seed\n  - kmeans\n"
    )
    out = tmp_path / "out"
    code = main(
        ["benchmark", str(data), "-c", str(config), "-o", str(out), "--ids", "1,21",
         "--k-from", "3", "--seed", "4", "--set", "affinity.kernel=gaussian", "--allow-code"]
    )  # fmt: skip
    assert code == 0
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert "2 meshes" in lines[0] and "k from fixed: k = 3" in lines[0]
    assert lines[1].startswith("[1/2] 1 Human 406 faces  k=3  1-RI 0.")
    assert lines[1].endswith(" s")
    assert lines[2].startswith("[2/2] 21 Cup 292 faces  k=3  1-RI ")
    assert "2/2 meshes scored" in lines[-1]
    for name in ("per_mesh.csv", "summary.md", "summary.csv", "run.json", "seg/1.seg"):
        assert (out / name).is_file(), name
    run = json.loads((out / "run.json").read_text())
    assert run["command"].startswith(f"meshseg benchmark {data} -c {config} -o {out}")
    assert run["seed"] == 4 and run["overrides"] == ["affinity.kernel=gaussian", "seed=4"]
    assert run["config_source"] == str(config)


def test_cli_errors(data: Path, tmp_path: Path, capsys) -> None:
    assert main(["benchmark", str(tmp_path), "-o", str(tmp_path / "o")]) == 2
    assert "no off/ folder" in capsys.readouterr().err
    assert main(["benchmark", str(data), "-o", str(tmp_path / "o"), "--k-from", "x"]) == 2
    assert "--k-from: 'x'" in capsys.readouterr().err
    # every mesh fails: exit code 1
    root = tmp_path / "bad"
    (root / "seg" / "Benchmark").mkdir(parents=True)
    (root / "off").mkdir()
    (root / "off" / "7.off").write_text("not a mesh")
    config = tmp_path / "c.yaml"
    config.write_text("stages:\n  - test_benchmark:DualDistance\n  - affinity\n  - embed\n"
                      "  - seed\n  - kmeans\n")  # fmt: skip
    argv = ["benchmark", str(root), "-c", str(config), "-o", str(tmp_path / "o"), "--allow-code"]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert "[1/1] 7 Human ? faces  FAILED" in err and "every mesh failed" in err


# --------------------------------------------------------------------------- real data


@pytest.mark.slow
def test_two_psb_meshes_end_to_end(shared_data: Path, tmp_path: Path) -> None:
    psb = shared_data / "psb"
    result = run_benchmark(psb, "default", tmp_path, ids=[1, 81], n_jobs=2, render=True)
    meta = read_model_k(psb / MODEL_K_FILE)
    reference = json.loads((psb / "human_loo_reference.json").read_text())
    assert result.exit_code == 0
    assert result.info["worker_overrides"] == ["stages[1].n_jobs=1"]  # the distance stage
    for row in result.rows:
        mesh_id = row["id"]
        assert row["status"] == "ok", row["error"]
        assert (row["k"], row["k_source"]) == (str(meta[mesh_id]), "meta")
        mesh = load_mesh(psb / "off" / f"{mesh_id}.off")
        gts = _gts(psb, mesh_id, len(mesh.faces))
        ours = read_seg(tmp_path / "seg" / f"{mesh_id}.seg", len(mesh.faces))
        expected = score_many(mesh, ours, gts)
        for key in METRIC_KEYS:
            assert _close(row[key], expected[key]), key
        # baselines agree with the data set's independent reference
        ref = reference[str(mesh_id)]
        assert row["n_human"] == ref["n_human_segs"] and row["faces"] == ref["n_faces"]
        for key in ("RI", "HD", "GCE", "LCE", "GCEf", "LCEf", "CD"):
            assert abs(row[f"human_{key}"] - ref["human_pairwise_mean"][key]) < 1e-3, key
        for key, value in ref["one_segment_baseline_mean"].items():
            assert abs(row[f"one_segment_{key}"] - value) < 1e-3, key
        assert row["RI"] < row["one_segment_RI"]
        # near the humans' own agreement (README: 0.068 and 0.014 against 0.073 and 0.011)
        assert row["RI"] < row["human_RI"] + 0.03
    assert (tmp_path / "contact_sheet.png").stat().st_size > 10_000
    md = (tmp_path / "summary.md").read_text()
    assert "| Human | 1 |" in md and "| Ant | 1 |" in md


def test_hierarchical_config_scores_every_level(data: Path, tmp_path: Path) -> None:
    sub = ["distance", "affinity", {"embed": {"k": 2}}, "seed", "kmeans"]
    config = {
        "seed": 0,
        "stages": [
            *CONFIG["stages"],
            {"recurse": {"max_depth": 2, "min_faces": 50, "min_contrast": 0.0, "stages": sub}},
        ],
    }
    result = run_benchmark(data, config, tmp_path / "tree", k_from="model", ids=[1])
    row = result.rows[0]
    assert len(row["levels"]) == 2
    # level 1 is the flat segmentation with the model's k, level 2 the leaves
    assert row["levels"][0]["segments"] == int(row["k"])
    assert row["levels"][1]["segments"] > row["levels"][0]["segments"]
    assert row["levels"][1]["RI"] == pytest.approx(row["RI"])
    flat = run_benchmark(data, CONFIG, tmp_path / "flat", k_from="model", ids=[1]).rows[0]
    assert row["levels"][0]["RI"] == pytest.approx(flat["RI"])
    text = (tmp_path / "tree" / "summary.md").read_text()
    assert "## Hierarchy levels" in text
    assert "| level 2 |" in text


def test_several_folders_make_one_data_set_with_two_folds(tmp_path: Path) -> None:
    body, gt = body_with_limbs(4, target_faces=400)
    # two Human meshes in one folder, two more in the other: ids 1, 2 | 3, 4
    for root, ids in ((tmp_path / "a", (1, 2)), (tmp_path / "b", (3, 4))):
        for i in ids:
            _write_mesh(root, i, body, [gt, _merged(gt, 4, 0)])
    data = scan_dataset([tmp_path / "a", tmp_path / "b"])
    assert [e.id for e in data.meshes] == [1, 2, 3, 4]
    assert data.roots == [tmp_path / "a", tmp_path / "b"]
    assert [fold_of(i, [1, 2, 3, 4]) for i in (1, 2, 3, 4)] == ["A", "A", "B", "B"]
    result = run_benchmark(
        [tmp_path / "a", tmp_path / "b"], CONFIG, tmp_path / "out", k_from="model"
    )
    folds = result.summary["folds"]
    assert sorted(folds) == ["A", "B"]
    assert folds["A"]["scored"] == folds["B"]["scored"] == 2
    # both human counts are 5 and 4; the model's k is the tie closest to the median (4)
    assert folds["A"]["human_segments"] == 4.0
    assert result.summary["overall"]["segments"] == 4.0
    text = (tmp_path / "out" / "summary.md").read_text()
    assert "## Folds" in text and "| fold A | 2 |" in text
    assert "| meshseg |" in text

    (tmp_path / "b" / "off" / "1.off").write_text((tmp_path / "a" / "off" / "1.off").read_text())
    with pytest.raises(MeshsegError, match="mesh id 1 is in both"):
        scan_dataset([tmp_path / "a", tmp_path / "b"])
