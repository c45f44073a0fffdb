"""``meshseg batch``: inputs mirrored, rows in SQLite, resumable, failures recorded, memory gate."""

from __future__ import annotations

import itertools
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest
import trimesh

from meshseg.batch.engine import Executor, LocalExecutor, next_task
from meshseg.batch.store import STORE_NAME
from meshseg.cli import main
from meshseg.io.atomic import check_output_set, read_manifest

from batch_helpers import CONFIG, capsule, rows


def make_tree(root: Path) -> list[str]:
    """Four small meshes (~200-400 faces) in a tree, and the relative paths."""
    (root / "animals" / "legs").mkdir(parents=True)
    (root / "tools").mkdir()
    capsule(10).export(root / "a.off")
    capsule(12).export(root / "animals" / "b.off")
    trimesh.creation.icosphere(2).export(root / "animals" / "legs" / "c.ply")
    capsule(11).export(root / "tools" / "d.stl")
    return ["a.off", "animals/b.off", "animals/legs/c.ply", "tools/d.stl"]


def batch(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(["batch", *argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.fixture
def tree(tmp_path: Path) -> tuple[Path, list[str]]:
    return tmp_path / "in", make_tree(tmp_path / "in")


def test_outputs_mirror_the_input_tree_and_rows_are_recorded(capsys, tree, tmp_path) -> None:
    src, rels = tree
    out = tmp_path / "out"
    code, _, err = batch(capsys, str(src), *CONFIG, "-o", str(out), "--jobs", "2")
    assert code == 0, err
    for rel in rels:
        stem = Path(rel).with_suffix("")
        for ext in (".seg", ".ply", ".json"):
            assert (out / f"{stem}{ext}").is_file(), f"{stem}{ext}"
    found = rows(out)
    assert sorted(found) == rels
    for rel, row in found.items():
        assert row["status"] == "done" and row["error"] is None
        assert row["faces"] > 100 and row["k"] >= 1
        assert row["input"] == str((src / rel).resolve())
        assert len(row["content_hash"]) == 64 and len(row["config_hash"]) == 64
        assert row["peak_memory"] > 10 << 20
        assert row["worker"].rsplit(":", 1)[1].isdigit()
        assert "distance" in row["stage_seconds"]
        assert row["attempts"] == 1 and row["batch"] == 1
    assert "4 done, 0 failed" in err

    code, text, _ = batch(capsys, "--summary", str(out), "--csv", str(tmp_path / "rows.csv"))
    assert code == 0
    assert all(rel in text for rel in rels) and "4 meshes: 4 done" in text
    lines = (tmp_path / "rows.csv").read_text().splitlines()
    assert lines[0].startswith("rel,input,content_hash,config_hash,status,error,faces,k")
    assert len(lines) == 5


def test_html_pages_are_written_by_the_workers_as_part_of_each_output_set(
    capsys, tree, tmp_path
) -> None:
    src, rels = tree
    out = tmp_path / "out"
    assert batch(capsys, str(src), *CONFIG, "-o", str(out), "--jobs", "2", "-q")[0] == 0
    plain_hash = next(iter(rows(out).values()))["config_hash"]
    assert not list(out.rglob("*.html"))
    # --html changes the output set: every mesh is redone, its page in its manifest
    assert batch(capsys, str(src), *CONFIG, "-o", str(out), "--jobs", "2", "-q", "--html")[0] == 0
    found = rows(out)
    assert {row["attempts"] for row in found.values()} == {2}
    assert {row["config_hash"] for row in found.values()} != {plain_hash}
    for rel in rels:
        stem = Path(rel).with_suffix("")
        page = out / f"{stem}.html"
        assert page.is_file() and "<html" in page.read_text()[:200].lower()
        manifest = read_manifest(out / f"{stem}.json")
        assert page.name in {entry["name"] for entry in manifest["files"]}
        assert check_output_set(page.parent, f"{Path(rel).stem}.json") == []
    # resumed with --html: nothing to redo
    assert batch(capsys, str(src), *CONFIG, "-o", str(out), "-q", "--html")[0] == 0
    assert {row["attempts"] for row in rows(out).values()} == {2}


def test_globs_and_files_share_a_common_root(capsys, tree, tmp_path) -> None:
    src, _ = tree
    out = tmp_path / "out"
    code, _, err = batch(
        capsys,
        str(src / "animals" / "*.off"),
        str(src / "tools" / "d.stl"),
        *CONFIG,
        "-o",
        str(out),
        "--jobs",
        "1",
    )
    assert code == 0, err
    assert sorted(rows(out)) == ["animals/b.off", "tools/d.stl"]
    assert (out / "animals" / "b.seg").is_file() and (out / "tools" / "d.seg").is_file()


def test_rerun_skips_done_and_redoes_changed_content_config_and_broken_outputs(
    capsys, tree, tmp_path
) -> None:
    src, _ = tree
    out = tmp_path / "out"
    args = [str(src), *CONFIG, "-o", str(out), "--jobs", "2"]
    assert batch(capsys, *args)[0] == 0
    code, _, err = batch(capsys, *args)
    assert code == 0 and "0 to run" in err and "4 done before" in err
    assert {r["attempts"] for r in rows(out).values()} == {1}

    capsule(14).export(src / "a.off")  # new content
    (out / "animals" / "b.seg").write_text("0\n")  # an output that no longer matches its manifest
    assert batch(capsys, *args)[0] == 0
    attempts = {rel: r["attempts"] for rel, r in rows(out).items()}
    assert attempts == {"a.off": 2, "animals/b.off": 2, "animals/legs/c.ply": 1, "tools/d.stl": 1}
    assert rows(out)["a.off"]["faces"] == len(capsule(14).faces)

    assert batch(capsys, *args, "--seed", "5")[0] == 0  # another config: everything again
    assert {r["attempts"] for r in rows(out).values()} == {3, 2}
    assert {r["batch"] for r in rows(out).values()} == {4}


def test_a_failing_mesh_is_recorded_exit_1_and_retry_failed_reruns_only_it(
    capsys, tree, tmp_path
) -> None:
    src, _ = tree
    (src / "broken.off").write_text("OFF\n3 1 0\n0 0 0\n")
    out = tmp_path / "out"
    args = [str(src), *CONFIG, "-o", str(out), "--jobs", "2"]
    code, _, err = batch(capsys, *args)
    assert code == 1
    found = rows(out)
    assert found["broken.off"]["status"] == "failed"
    error = found["broken.off"]["error"]
    assert "broken.off" in error and "truncated" in error and "\n" not in error
    assert sum(r["status"] == "done" for r in found.values()) == 4
    assert "broken.off: failed" in err and "--retry-failed" in err

    code, _, err = batch(capsys, *args)  # the same input fails the same way: not rerun
    assert code == 1 and "0 to run" in err
    assert rows(out)["broken.off"]["attempts"] == 1

    capsule(9).export(src / "broken.off", file_type="off")
    code, _, err = batch(capsys, *args, "--retry-failed")
    assert code == 0, err
    found = rows(out)
    assert found["broken.off"]["status"] == "done" and found["broken.off"]["attempts"] == 2
    assert {r["attempts"] for rel, r in found.items() if rel != "broken.off"} == {1}


def test_user_errors_exit_2_before_any_work(capsys, tmp_path) -> None:
    assert batch(capsys, str(tmp_path / "missing.off"), "-o", str(tmp_path / "o"))[0] == 2
    (tmp_path / "empty").mkdir()
    code, _, err = batch(capsys, str(tmp_path / "empty"), "-o", str(tmp_path / "o"))
    assert code == 2 and "no mesh files" in err
    code, _, err = batch(capsys, "--summary", str(tmp_path / "empty"))
    assert code == 2 and "no batch results" in err
    assert not (tmp_path / "o").exists()


def test_labels_equal_meshseg_segment_and_do_not_depend_on_jobs(capsys, tree, tmp_path) -> None:
    src, rels = tree
    for jobs in ("1", "2"):
        assert batch(capsys, str(src), "-o", str(tmp_path / f"j{jobs}"), "--jobs", jobs)[0] == 0
    for rel in rels:
        stem = Path(rel).with_suffix("")
        one = (tmp_path / "j1" / f"{stem}.seg").read_text()
        assert one == (tmp_path / "j2" / f"{stem}.seg").read_text(), rel
    seg_out = tmp_path / "segment"
    assert main(["segment", str(src / "animals" / "b.off"), "-o", str(seg_out), "-q"]) == 0
    assert (seg_out / "b.seg").read_text() == (tmp_path / "j2" / "animals" / "b.seg").read_text()


class _Future:
    def __init__(self, value) -> None:
        self.value = value

    def result(self):
        return self.value


class RecordingExecutor(Executor):
    """Runs nothing in parallel; records the planned costs running at each start."""

    def __init__(self, jobs: int) -> None:
        self.jobs = jobs
        self.running: list[_Future] = []
        self.seen: list[list[int]] = []

    def submit(self, fn, task):
        future = _Future(fn(task))
        self.running.append(future)
        self.seen.append([f.value for f in self.running])
        return future

    def wait_first(self, futures):
        first = self.running.pop(0)  # the oldest finishes first
        return {first}


def test_memory_gate_starts_a_mesh_only_when_the_estimates_fit() -> None:
    assert next_task([5, 3], [], 4, cost=lambda t: t) == 0  # alone, whatever its size
    assert next_task([5, 3], [1], 4, cost=lambda t: t) == 1  # the first that fits
    assert next_task([5, 4], [1], 4, cost=lambda t: t) is None  # wait for a running one
    assert next_task([5, 4], [1], None, cost=lambda t: t) == 0  # no limit known

    budget = 10  # the fake "available memory"
    costs = [4, 4, 4, 12, 3, 6, 1, 1]
    executor = RecordingExecutor(jobs=3)
    done = list(executor.map_unordered(lambda c: c, costs, budget=budget, cost=lambda c: c))
    assert sorted(c for c, _ in done) == sorted(costs)
    for running in executor.seen:
        assert len(running) <= 3
        assert sum(running) <= budget or running == [12]  # over the budget: only alone
    assert [12] in executor.seen


def kill_on_3(task: int) -> int:
    """Sleeps a little (so the tasks overlap) and kills its own worker on task 3."""
    time.sleep(0.2)
    if task == 3:
        os.kill(os.getpid(), signal.SIGKILL)
    return task * 10


class CountingLocalExecutor(LocalExecutor):
    def __init__(self, jobs: int) -> None:
        super().__init__(jobs)
        self.submitted: list[int] = []

    def submit(self, fn, task):
        self.submitted.append(task)
        return super().submit(fn, task)


def test_a_dead_worker_fails_only_its_own_task_the_ones_beside_it_run_again_alone() -> None:
    executor = CountingLocalExecutor(2)
    out = dict(executor.map_unordered(kill_on_3, [1, 2, 3, 4, 5, 6]))
    assert isinstance(out.pop(3), Exception)  # died twice: its death is its outcome
    assert out == {1: 10, 2: 20, 4: 40, 5: 50, 6: 60}
    assert executor.submitted.count(3) == 2  # one retry
    assert len(executor.submitted) <= 6 + 2  # the culprit and at most one task beside it again


def _times_ten(task: int) -> int:
    return task * 10


def test_a_task_submitted_after_a_worker_died_unseen_starts_on_a_new_pool() -> None:
    """The pool breaks between a wait and the next submit (a worker died, no future waited on
    yet): the submit starts a new pool instead of raising BrokenProcessPool."""
    executor = LocalExecutor(1)
    try:
        pool = executor._get_pool()
        assert pool.submit(_times_ten, 1).result() == 10
        for process in list(pool._processes.values()):
            os.kill(process.pid, signal.SIGKILL)
        deadline = time.monotonic() + 10
        while not pool._broken and time.monotonic() < deadline:
            time.sleep(0.01)
        assert pool._broken
        future = executor.submit(_times_ten, 2)
        assert future.result(timeout=30) == 20
        assert executor._pool is not pool
    finally:
        executor.close(cancel=True)


def test_a_fake_memory_figure_below_every_estimate_runs_one_mesh_at_a_time(
    capsys, tree, tmp_path, monkeypatch
) -> None:
    src, _ = tree
    # the coordinator's figure only: every mesh alone exceeds it, so each one runs alone
    monkeypatch.setattr("meshseg.batch.engine.available_memory", lambda: 1 << 20)
    out = tmp_path / "out"
    assert batch(capsys, str(src), *CONFIG, "-o", str(out), "--jobs", "2")[0] == 0
    spans = sorted((r["started"], r["finished"]) for r in rows(out).values())
    for (_, end), (start, _) in itertools.pairwise(spans):
        assert start >= end - 0.05  # one at a time (the row is started after the last one ended)


@pytest.mark.slow
def test_kill_9_of_the_coordinator_loses_nothing_and_the_rerun_redoes_only_the_rest(
    tmp_path,
) -> None:
    src = tmp_path / "in"
    src.mkdir()
    for i in range(16):
        capsule(10 + i % 5).export(src / f"m{i:02d}.off")
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "meshseg.cli", "batch", str(src), *CONFIG, "-o", str(out)]
    proc = subprocess.Popen([*cmd, "--jobs", "1"], stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    done_at_kill: set[str] = set()
    while time.monotonic() < deadline and proc.poll() is None:
        if (out / STORE_NAME).is_file():
            try:
                done_at_kill = {r for r, row in rows(out).items() if row["status"] == "done"}
            except sqlite3.OperationalError:
                done_at_kill = set()
            if len(done_at_kill) >= 3:
                break
        time.sleep(0.02)
    assert proc.poll() is None, "the batch finished before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    proc.stderr.close()
    after = rows(out)
    done = {r for r, row in after.items() if row["status"] == "done"}
    assert done >= done_at_kill and len(done) < 16
    # A writer killed mid-write cannot remove its temporary file: the kernel kills the mesh's
    # worker with its coordinator (PR_SET_PDEATHSIG, SIGKILL). Such a file is hidden, never an
    # output, and belongs to a dead process (a later run removes it once it is old: see
    # meshseg.io.atomic.STALE_TEMP_SECONDS); no process of the batch may still be writing.
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(_alive(_writer(t)) for t in out.glob(".*.tmp")):
        time.sleep(0.05)
    left = list(out.glob(".*.tmp"))
    assert not [t for t in left if _alive(_writer(t))], "a batch process still writes after kill -9"
    assert len({_writer(t) for t in left}) <= 1, "only the one set being written can be cut off"
    for rel in done:  # every recorded result has its complete outputs
        assert check_output_set(out, f"{Path(rel).stem}.json") == []

    rerun = subprocess.run([*cmd, "--jobs", "2"], capture_output=True, text=True, timeout=120)
    assert rerun.returncode == 0, rerun.stderr
    final = rows(out)
    assert sorted(final) == [f"m{i:02d}.off" for i in range(16)]
    assert all(row["status"] == "done" for row in final.values())
    redone = {r for r, row in final.items() if row["batch"] == 2}
    assert redone == set(final) - done  # only the unfinished meshes were run again
    assert all(final[r]["attempts"] == 1 and final[r]["batch"] == 1 for r in done)
    assert f"{16 - len(done)} to run" in rerun.stderr
    for rel in final:  # the cut-off set too is complete now
        assert check_output_set(out, f"{Path(rel).stem}.json") == []


def _writer(tmp: Path) -> int:
    """The process id in a temporary file's name, ``.<name>.<pid>.<random>.tmp``."""
    return int(tmp.name.split(".")[-3])


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True
