"""Outputs appear complete or not at all: through signals, a full disk and concurrent runs.

Every case really happens: real signals to real ``meshseg`` processes, a real
file-size limit (``RLIMIT_FSIZE`` with ``SIGXFSZ`` ignored, so writes fail
with ``EFBIG`` as on a full disk), two real processes writing the same
outputs. A small driver runs ``meshseg.cli.main`` in a subprocess with
``os.replace``, ``os.fsync`` or ``fcntl.flock`` wrapped, to hit the staging
and commit phases deterministically. Afterwards the folder must hold one
complete set, checked against the manifest (``<stem>.json``) by size and
SHA-256, and no temporary file.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from meshseg.cli import main
from meshseg.errors import MeshsegError
from meshseg.io.atomic import check_output_set, read_manifest, write_files_atomic, write_output_set

from shapes import limbs_off_file

FAST = ["--set", "simplify.target_faces=800", "-q"]
TIMEOUT = 120  # seconds for any subprocess

DRIVER = r"""
import fcntl, json, os, signal, sys, time

spec = json.loads(sys.argv[1])
real_replace, real_fsync, real_flock = os.replace, os.fsync, fcntl.flock
count = {"replace": 0, "fsync": 0}

def replace(src, dst, *args, **kwargs):
    real_replace(src, dst, *args, **kwargs)
    count["replace"] += 1
    if count["replace"] == 1 and spec.get("marker"):
        open(spec["marker"], "w").close()
    if count["replace"] == spec.get("signal_after_rename"):
        signal.raise_signal(spec["signal"])
    time.sleep(spec.get("rename_sleep", 0.0))

def fsync(fd):
    real_fsync(fd)
    count["fsync"] += 1
    if count["fsync"] == spec.get("signal_after_fsync"):
        signal.raise_signal(spec["signal"])

def flock(fd, op):
    if spec.get("wait_for"):
        while not os.path.exists(spec["wait_for"]):
            time.sleep(0.01)
    tick = time.perf_counter()
    real_flock(fd, op)
    print(f"flock waited {time.perf_counter() - tick:.3f}", flush=True)

os.replace, os.fsync, fcntl.flock = replace, fsync, flock
from meshseg.cli import main
sys.exit(main(spec["argv"]))
"""


@pytest.fixture(scope="module")
def mesh_file(tmp_path_factory) -> Path:
    return limbs_off_file(tmp_path_factory.mktemp("mesh"), 4, 2500)[0]


@pytest.fixture(scope="module")
def old_set(mesh_file: Path, tmp_path_factory) -> Path:
    """A complete set from an earlier run, with a picture (which a run without --render lacks)."""
    out = tmp_path_factory.mktemp("old")
    assert main(["segment", str(mesh_file), "-o", str(out), "--k", "3", "--render", *FAST]) == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "limbs.json",
        "limbs.ply",
        "limbs.png",
        "limbs.seg",
    ]
    return out


@pytest.fixture
def out(old_set: Path, tmp_path: Path) -> Path:
    """A folder holding a copy of the old set and a file of the user's."""
    folder = tmp_path / "out"
    shutil.copytree(old_set, folder)
    (folder / "limbs.notes.txt").write_text("mine\n")
    return folder


def run_id(folder: Path) -> str | None:
    outputs = read_manifest(folder / "limbs.json")
    return None if outputs is None else outputs["run_id"]


def assert_one_complete_set(folder: Path) -> dict:
    """The folder holds one whole set (as its manifest lists it), the user's file, no temp file."""
    assert check_output_set(folder, "limbs.json") == []
    outputs = read_manifest(folder / "limbs.json")
    listed = {entry["name"] for entry in outputs["files"]} | {"limbs.json"}
    names = {p.name for p in folder.iterdir()}
    assert names == listed | {"limbs.notes.txt"}, names
    assert (folder / "limbs.notes.txt").read_text() == "mine\n"
    report = json.loads((folder / "limbs.json").read_text())
    labels = [int(x) for x in (folder / "limbs.seg").read_text().split()]
    assert report["k"] == max(labels) + 1  # the labels and the report of one run
    return report


def run_driver(spec: dict, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", DRIVER, json.dumps(spec)],
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
        **kwargs,
    )


def segment_argv(mesh_file: Path, out: Path, *extra: str) -> list[str]:
    return ["segment", str(mesh_file), "-o", str(out), "--k", "4", *FAST, *extra]


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_in_the_commit_phase_finishes_the_new_set_first(signum, mesh_file, out) -> None:
    old = run_id(out)
    spec = {
        "argv": segment_argv(mesh_file, out),
        "signal_after_rename": 1,  # the signal arrives right after the first rename
        "signal": int(signum),
    }
    done = run_driver(spec)
    assert done.returncode == (130 if signum == signal.SIGINT else 143), done.stderr
    report = assert_one_complete_set(out)
    assert report["outputs"]["run_id"] != old and report["k"] == 4  # the new set, whole
    assert not (out / "limbs.png").exists()  # the old set's picture went with it
    line = done.stderr.strip()
    assert "\n" not in line and "Traceback" not in line
    word = "interrupted" if signum == signal.SIGINT else "terminated (SIGTERM)"
    assert line.startswith(f"meshseg: {word} after writing limbs.seg, limbs.ply, limbs.json")
    assert "no output was written" not in line


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_while_staging_keeps_the_old_set(signum, mesh_file, out) -> None:
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    # the second fsync is that of the second staged file (.ply): .seg is staged already
    spec = {"argv": segment_argv(mesh_file, out), "signal_after_fsync": 2, "signal": int(signum)}
    done = run_driver(spec)
    assert done.returncode == (130 if signum == signal.SIGINT else 143), done.stderr
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # no temp file either
    assert_one_complete_set(out)
    word = "interrupted" if signum == signal.SIGINT else "terminated (SIGTERM)"
    assert done.stderr == f"meshseg: {word}; no output was written\n"


@pytest.mark.slow
def test_sigterm_at_any_moment_leaves_the_old_or_the_new_set(mesh_file, out) -> None:
    old = run_id(out)
    outcomes = set()
    for delay in (0.2, 1.4, 1.8):
        proc = subprocess.Popen(
            [sys.executable, "-m", "meshseg.cli", *segment_argv(mesh_file, out)],
            stderr=subprocess.PIPE,
            text=True,
        )
        time.sleep(delay)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=TIMEOUT)
        # -15: killed while Python was still starting, before meshseg could write anything
        assert proc.returncode in (0, 143, -signal.SIGTERM), err
        assert "Traceback" not in err
        assert_one_complete_set(out)
        replaced = run_id(out) != old
        if proc.returncode == 143:
            assert replaced == ("after writing" in err), err
        outcomes.add((proc.returncode, replaced))
        old = run_id(out)
    assert (-signal.SIGTERM, False) in outcomes or (143, False) in outcomes


def _file_size_limit(limit: int):
    def apply() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # writes past the limit fail with EFBIG
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return apply


def test_a_full_disk_keeps_the_old_set_and_says_what_to_do(mesh_file, out) -> None:
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    seg_bytes = len((out / "limbs.seg").read_bytes())
    assert seg_bytes < 20_000 < len((out / "limbs.ply").read_bytes())
    done = subprocess.run(
        [sys.executable, "-m", "meshseg.cli", *segment_argv(mesh_file, out)],
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
        preexec_fn=_file_size_limit(20_000),  # the .seg fits, the .ply does not
    )
    assert done.returncode == 2
    line = done.stderr
    assert line.count("\n") == 1 and line.startswith("meshseg: error: cannot write ")
    assert str(out / "limbs.ply") in line
    assert "free some space or choose another folder with -o" in line
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # intact, no temp file


def test_render_on_a_full_disk_writes_nothing(mesh_file, out, tmp_path) -> None:
    target = tmp_path / "picture.png"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "meshseg.cli",
            "render",
            str(mesh_file),
            str(out / "limbs.seg"),
            "-o",
            str(target),
            "--size",
            "200",
        ],
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
        preexec_fn=_file_size_limit(1000),
    )
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and str(target) in done.stderr
    assert "free some space" in done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


@pytest.mark.slow
def test_two_runs_at_once_leave_the_set_of_one(mesh_file, out) -> None:
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "meshseg.cli", *segment_argv(mesh_file, out, "--k", str(k))],
            stderr=subprocess.PIPE,
            text=True,
        )
        for k in (2, 5)
    ]
    for proc in procs:
        _, err = proc.communicate(timeout=TIMEOUT)
        assert proc.returncode == 0, err
    report = assert_one_complete_set(out)
    assert report["k"] in (2, 5)
    assert not (out / "limbs.png").exists()


@pytest.mark.slow
def test_a_run_committing_later_waits_and_then_wins_whole(mesh_file, out, tmp_path) -> None:
    marker = tmp_path / "first-is-committing"
    # the first run's renames are slow; the second asks for the lock while they happen
    spec = {
        "argv": segment_argv(mesh_file, out, "--k", "2"),
        "marker": str(marker),
        "rename_sleep": 0.3,
    }
    first = subprocess.Popen(
        [sys.executable, "-c", DRIVER, json.dumps(spec)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    second = run_driver({"argv": segment_argv(mesh_file, out, "--k", "5"), "wait_for": str(marker)})
    _, err_first = first.communicate(timeout=TIMEOUT)
    assert first.returncode == 0 and second.returncode == 0, (err_first, second.stderr)
    waited = float(second.stdout.split()[-1])
    assert waited > 0.3, second.stdout  # it waited for the first run's commit to end
    report = assert_one_complete_set(out)
    assert report["k"] == 5  # the later commit's set, whole


def test_a_smaller_set_removes_the_old_sets_extra_files(tmp_path: Path) -> None:
    folder = tmp_path / "set"
    levels = {f"a.level{d}.seg": f"{d}\n" for d in (1, 2, 3)}
    write_output_set(folder, {"a.seg": "x\n", **levels}, "a.json")
    (folder / "a.level2.seg").write_text("edited by hand\n")  # no longer the run's file
    (folder / "a.txt").write_text("not ours\n")
    written = write_output_set(folder, {"a.seg": "y\n", "a.level1.seg": "1\n"}, "a.json")
    assert [p.name for p in written] == ["a.seg", "a.level1.seg", "a.json"]
    assert sorted(p.name for p in folder.iterdir()) == [
        "a.json",
        "a.level1.seg",
        "a.level2.seg",  # kept: changed since the old run wrote it
        "a.seg",
        "a.txt",
    ]
    assert check_output_set(folder, "a.json") == []
    assert (folder / "a.seg").read_text() == "y\n"


def test_a_file_that_is_not_a_manifest_removes_nothing(tmp_path: Path) -> None:
    (tmp_path / "a.json").write_text('{"outputs": {"files": [{"name": "../x"}]}}')
    (tmp_path / "a.level1.seg").write_text("mine\n")
    write_output_set(tmp_path, {"a.seg": "y\n"}, "a.json")
    assert (tmp_path / "a.level1.seg").read_text() == "mine\n"
    with pytest.raises(ValueError):
        write_output_set(tmp_path, {"../b.seg": "y\n"}, "a.json")


def test_stale_temp_files_of_dead_runs_are_removed(tmp_path: Path) -> None:
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait(timeout=TIMEOUT)
    stale = tmp_path / f".a.seg.{dead.pid}.abc123.tmp"
    fresh = tmp_path / f".a.seg.{dead.pid}.def456.tmp"
    other = tmp_path / ".a.seg.backup.tmp"
    for path in (stale, fresh, other):
        path.write_text("partial")
    os.utime(stale, (time.time() - 3600, time.time() - 3600))
    write_output_set(tmp_path, {"a.seg": "y\n"}, "a.json")
    assert not stale.exists()
    assert fresh.exists() and other.exists()  # too recent / not named like ours


def test_write_files_atomic_reports_a_failed_write_in_one_line(tmp_path: Path) -> None:
    (tmp_path / "kept.txt").write_text("old")
    (tmp_path / "file").write_text("in the way")
    with pytest.raises(MeshsegError, match=r"^cannot write .*file.*; check the folder"):
        write_files_atomic({tmp_path / "kept.txt": "new", tmp_path / "file" / "new.txt": "x"})
    assert (tmp_path / "kept.txt").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "kept.txt"]


# ---------------------------------------------------------------------------
# Signals once the outputs are committed: "wrote ..." and exit 0, or one true
# message and exit 130 / 143; never both.

# Runs meshseg as the program does (main() reads sys.argv), with hooks that send
# the signal at a chosen moment: as the success line is written ("on_stderr"), or
# right after write_outputs returned ("after_commit"). raise_signal sends it to the main
# thread itself (os.kill may hand it to another thread, which runs the handler later, so
# the main thread could pass its check first). With "linger", the process
# lives on after main() returned (as during a long interpreter shutdown) until the
# test creates the release file.
PROGRAM = r"""
import json, os, signal, sys, time

spec = json.loads(sys.argv[1])
sys.argv = ["meshseg", *spec["argv"]]
import meshseg.cli as cli

if spec.get("after_commit"):
    real_write_outputs = cli.write_outputs

    def write_outputs(*args, **kwargs):
        written = real_write_outputs(*args, **kwargs)
        signal.raise_signal(spec["signal"])
        return written

    cli.write_outputs = write_outputs

if spec.get("on_stderr"):
    real_write = sys.stderr.write

    def write(text):
        count = real_write(text)
        if spec["on_stderr"] in text:
            sys.stderr.flush()
            signal.raise_signal(spec["signal"])
        return count

    sys.stderr.write = write

code = cli.main()
if spec.get("linger"):
    open(spec["linger"] + ".ready", "w").close()
    while not os.path.exists(spec["linger"]):
        time.sleep(0.01)
sys.exit(code)
"""

SIGNALS = [signal.SIGINT, signal.SIGTERM]
#: The same two, SIGTERM run only with the slow tests (CI): both end in the one handler
#: (``Terminated`` and ``KeyboardInterrupt`` take the same way out of ``main``), and the
#: newcomer's run keeps SIGTERM wherever its exit code or words are checked on their own
#: (while staging, in the commit phase, after the commit).
SIGINT_THEN_SIGTERM_SLOW = [signal.SIGINT, pytest.param(signal.SIGTERM, marks=pytest.mark.slow)]


def loud_argv(mesh_file: Path, out: Path) -> list[str]:
    """segment with progress on stderr (no -q), so the success line is written."""
    return ["segment", str(mesh_file), "-o", str(out), "--k", "4", "--set", FAST[1]]


def wrote_line(out: Path) -> str:
    return f"; wrote limbs.seg, limbs.ply, limbs.json to {out}"


def interrupted_line(signum: int, out: Path) -> str:
    word = "interrupted" if signum == signal.SIGINT else "terminated (SIGTERM)"
    return (
        f"meshseg: {word} after writing limbs.seg, limbs.ply, limbs.json to {out} (each file "
        "complete); nothing else was written"
    )


def run_program(spec: dict) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", PROGRAM, json.dumps(spec)],
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
    )


@pytest.mark.parametrize("signum", SIGINT_THEN_SIGTERM_SLOW)
def test_a_signal_as_the_success_line_is_written_changes_nothing(signum, mesh_file, out) -> None:
    spec = {"argv": loud_argv(mesh_file, out), "on_stderr": "; wrote ", "signal": int(signum)}
    done = run_program(spec)
    assert done.returncode == 0, done.stderr
    last = done.stderr.splitlines()[-1]
    assert last.startswith("meshseg: 4 segments in ") and last.endswith(wrote_line(out))
    assert "interrupted" not in done.stderr and "terminated" not in done.stderr
    assert "Traceback" not in done.stderr
    assert_one_complete_set(out)


@pytest.mark.slow
@pytest.mark.parametrize("signum", SIGNALS)
def test_a_signal_after_the_run_returned_exits_0_silently(signum, mesh_file, out, tmp_path):
    release = tmp_path / "release"
    spec = {"argv": loud_argv(mesh_file, out), "linger": str(release)}
    proc = subprocess.Popen(
        [sys.executable, "-c", PROGRAM, json.dumps(spec)], stderr=subprocess.PIPE, text=True
    )
    try:
        deadline = time.monotonic() + TIMEOUT
        while not Path(f"{release}.ready").exists():
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.01)
        proc.send_signal(signum)
        time.sleep(0.5)  # time to act on it, were it not ignored
        assert proc.poll() is None  # still there: the signal did not end it
        release.touch()
        _, err = proc.communicate(timeout=TIMEOUT)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    assert err.splitlines()[-1].endswith(wrote_line(out)), err
    assert "interrupted" not in err and "terminated" not in err and "Traceback" not in err


@pytest.mark.parametrize("signum", SIGNALS)
def test_a_signal_after_the_commit_before_the_success_line(signum, mesh_file, out) -> None:
    spec = {"argv": loud_argv(mesh_file, out), "after_commit": True, "signal": int(signum)}
    done = run_program(spec)
    assert done.returncode == (130 if signum == signal.SIGINT else 143), done.stderr
    assert done.stderr.splitlines()[-1] == interrupted_line(signum, out)
    assert "; wrote " not in done.stderr  # one message: the success line is not printed
    assert "Traceback" not in done.stderr
    assert_one_complete_set(out)


@pytest.mark.parametrize("signum", SIGINT_THEN_SIGTERM_SLOW)
def test_a_signal_in_the_commit_phase_gives_one_message(signum, mesh_file, out) -> None:
    spec = {"argv": loud_argv(mesh_file, out), "signal_after_rename": 1, "signal": int(signum)}
    done = run_driver(spec)
    assert done.returncode == (130 if signum == signal.SIGINT else 143), done.stderr
    assert done.stderr.splitlines()[-1] == interrupted_line(signum, out)
    assert "; wrote " not in done.stderr
    assert_one_complete_set(out)


@pytest.mark.parametrize("signum", SIGINT_THEN_SIGTERM_SLOW)
def test_a_second_signal_during_the_interrupt_message_adds_nothing(signum, mesh_file, out):
    spec = {
        "argv": loud_argv(mesh_file, out),
        "after_commit": True,  # the first signal
        "on_stderr": "after writing",  # the second, as the message is written
        "signal": int(signum),
    }
    done = run_program(spec)
    assert done.returncode == (130 if signum == signal.SIGINT else 143), done.stderr
    assert done.stderr.splitlines()[-1] == interrupted_line(signum, out)
    assert "Traceback" not in done.stderr and "; wrote " not in done.stderr


def test_main_called_from_python_gives_the_signal_handlers_back(mesh_file, tmp_path) -> None:
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    assert main(segment_argv(mesh_file, tmp_path / "o")) == 0
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before
    assert before[0] is signal.default_int_handler
