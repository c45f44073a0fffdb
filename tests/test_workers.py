"""Worker processes never outlive the run: real signals to real ``meshseg segment`` processes.

Each run starts in a session of its own, so its process group holds the
command and every worker it forks. Once workers exist the run gets a signal
(Ctrl-C to the whole group as a terminal sends it, SIGTERM to the command
only, or SIGKILL to the command, which then cannot clean up); afterwards no
process of the group may remain.

A driver keeps the workers busy where needed: it wraps ``worker_setup`` (as
the stage module sees it) so a worker, once set up, sleeps, and it lowers
thresholds so a small mesh has the workers of one place only.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import trimesh

from shapes import body_with_limbs, limbs_off_file

TIMEOUT = 120

DRIVER = r"""
import importlib, json, os, sys, time

spec = json.loads(sys.argv[1])
import meshseg.algorithms.shortest_paths as distance
import meshseg.algorithms.decimation as simplify

distance.PARALLEL_MIN_FACES = spec.get("distance_min", distance.PARALLEL_MIN_FACES)
simplify.OVERLAP_MIN_FACES = spec.get("simplify_min", simplify.OVERLAP_MIN_FACES)
module = importlib.import_module(spec["module"])
real_setup = module.worker_setup

def sleepy_setup(parent):
    real_setup(parent)
    time.sleep(60)  # a busy worker, long after the test's deadline

module.worker_setup = sleepy_setup
from meshseg.cli import main
sys.exit(main(spec["argv"]))
"""

# where the workers are: the forking module, thresholds, extra command-line arguments, workers
PLACES = {
    "simplify": (
        "meshseg.algorithms.decimation",
        {"simplify_min": 1000, "distance_min": 10**9},
        ["--set", "simplify.target_faces=1000"],
        1,
    ),
    "distance": ("meshseg.parallel", {}, ["--set", "distance.n_jobs=2"], 1),
    "ensemble": (  # the second member's child, beside the first (ensemble.jobs)
        "meshseg.parallel",
        {"distance_min": 10**9},
        ["--set", "ensemble.jobs=2"],
        1,
    ),
    "recurse": (
        "meshseg.stages.recurse",
        {"distance_min": 10**9},
        ["-c", "hierarchical", "--set", "recurse.n_jobs=2", "--set", "recurse.max_depth=2"],
        2,
    ),
}


@pytest.fixture(scope="module")
def mesh_file(tmp_path_factory) -> Path:
    return limbs_off_file(tmp_path_factory.mktemp("mesh"), 4, 3000)[0]


def group_members(pgid: int) -> list[int]:
    """Processes of the process group ``pgid`` (zombies included), from /proc."""
    members = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if int(fields[2]) == pgid:
            members.append(int(entry))
    return members


def _ignores_sigint(pid: int) -> bool:
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    ignored = next(line for line in status.splitlines() if line.startswith("SigIgn:"))
    return bool(int(ignored.split()[1], 16) & (1 << (signal.SIGINT - 1)))


def wait_for_workers(proc: subprocess.Popen, count: int, deadline: float = 60.0) -> None:
    """Wait until ``count`` workers run and are set up (they ignore SIGINT then)."""
    end = time.monotonic() + deadline
    while True:
        workers = [pid for pid in group_members(proc.pid) if pid != proc.pid]
        if len(workers) >= count and all(_ignores_sigint(pid) for pid in workers):
            return
        if proc.poll() is not None:
            pytest.fail(f"the run ended (exit {proc.returncode}) before its workers started")
        if time.monotonic() > end:
            pytest.fail("no workers appeared")
        time.sleep(0.02)


def assert_group_gone(pgid: int, within: float = 5.0) -> None:
    end = time.monotonic() + within
    while True:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return
        if time.monotonic() > end:
            left = group_members(pgid)
            for pid in left:  # don't leave them to the next test
                os.kill(pid, signal.SIGKILL)
            pytest.fail(f"worker processes outlived the run: {left}")
        time.sleep(0.05)


def start(argv: list[str]) -> subprocess.Popen:
    return subprocess.Popen(
        argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True
    )


needs_proc = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")


@pytest.mark.slow
@needs_proc
@pytest.mark.parametrize(
    ("place", "how"),
    # a parent killed by SIGKILL cannot clean up: every kind of worker must die with it;
    # Ctrl-C and SIGTERM unwind the parent, which stops its workers (recurse: below)
    [(place, "sigkill") for place in PLACES]
    + [("simplify", "ctrl-c"), ("distance", "sigterm"), ("ensemble", "ctrl-c")]
    + [("recurse", "ctrl-c")],
)
def test_workers_end_with_the_run(place: str, how: str, mesh_file: Path, tmp_path: Path) -> None:
    module, limits, extra, workers = PLACES[place]
    argv = ["segment", str(mesh_file), "-o", str(tmp_path), "-q", *extra]
    spec = {"module": module, "argv": argv, **limits}
    proc = start([sys.executable, "-c", DRIVER, json.dumps(spec)])
    try:
        wait_for_workers(proc, workers)
        if how == "ctrl-c":
            os.killpg(proc.pid, signal.SIGINT)  # what a terminal does: the whole group
        elif how == "sigterm":
            os.kill(proc.pid, signal.SIGTERM)
        else:
            os.kill(proc.pid, signal.SIGKILL)
        _, err = proc.communicate(timeout=TIMEOUT)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=TIMEOUT)
    expected = {"ctrl-c": 130, "sigterm": 143, "sigkill": -signal.SIGKILL}[how]
    assert proc.returncode == expected, err
    if how != "sigkill":
        word = "interrupted" if how == "ctrl-c" else "terminated (SIGTERM)"
        assert err == f"meshseg: {word}; no output was written\n"
    assert_group_gone(proc.pid)
    assert not list(tmp_path.iterdir())


@pytest.mark.slow
@needs_proc
def test_a_real_hierarchical_run_stopped_by_sigterm_leaves_no_worker(
    mesh_file: Path, tmp_path: Path
) -> None:
    """No driver: the recurse pool of a real `meshseg segment` run, stopped mid-level."""
    mesh, _ = body_with_limbs(4, 12000)
    big = tmp_path / "big.off"
    big.write_text(trimesh.exchange.off.export_off(mesh))
    out = tmp_path / "out"
    argv = [sys.executable, "-m", "meshseg.cli", "segment", str(big), "-o", str(out), "-q"]
    proc = start([*argv, "-c", "hierarchical", "--set", "recurse.n_jobs=2"])
    try:
        wait_for_workers(proc, 2)  # the pool's two workers
        os.kill(proc.pid, signal.SIGTERM)
        _, err = proc.communicate(timeout=TIMEOUT)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=TIMEOUT)
    assert proc.returncode == 143, err
    assert err == "meshseg: terminated (SIGTERM); no output was written\n"
    assert_group_gone(proc.pid)
    assert not out.exists() or not list(out.iterdir())


# --------------------------------------------------------------------------- huge pages

HUGEPAGE_PROBE = """
import os, subprocess, sys
import numpy
core = getattr(numpy, "_core", None) or numpy.core
from meshseg.cli import main
main(["stages"])
child = [sys.executable, "-c", "import os; print(os.environ.get('NUMPY_MADVISE_HUGEPAGE'))"]
inherited = subprocess.run(child, capture_output=True, text=True).stdout.strip()
print(core.multiarray._get_madvise_hugepage(), inherited, file=sys.stderr)
"""


@pytest.mark.parametrize(("given", "expected"), [(None, "False 0"), ("1", "True 1")])
def test_the_command_line_stops_numpy_asking_for_huge_pages_unless_told(given, expected) -> None:
    env = {k: v for k, v in os.environ.items() if k != "NUMPY_MADVISE_HUGEPAGE"}
    if given is not None:
        env["NUMPY_MADVISE_HUGEPAGE"] = given
    proc = subprocess.run(
        [sys.executable, "-c", HUGEPAGE_PROBE], env=env, capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0, proc.stderr
    # this process's numpy, and what a child process (a spawned worker) inherits
    assert proc.stderr.strip().splitlines()[-1] == expected


MALLOC_PROBE = """
import sys
import numpy as np
from meshseg.runtime import keep_freed_memory
switched = keep_freed_memory() if sys.argv[1] == "keep" else False
big = np.ones(50_000_000)  # 400 MB: glibc would give it a mapping of its own
address = big.ctypes.data
for line in open("/proc/self/maps"):
    if line.rstrip().endswith("[heap]"):
        low, high = (int(x, 16) for x in line.split()[0].split("-"))
        break
print(switched, low <= address < high)
"""


@pytest.mark.skipif(
    not sys.platform.startswith("linux") or not os.confstr("CS_GNU_LIBC_VERSION"),
    reason="glibc's malloc only",
)
@pytest.mark.parametrize(
    ("mode", "user_set", "expected"),
    [("keep", False, "True True"), ("keep", True, "False False"), ("plain", False, "False False")],
)
def test_keep_freed_memory_puts_large_arrays_on_the_heap_unless_told(mode, user_set, expected):
    env = {k: v for k, v in os.environ.items() if not k.startswith(("MALLOC_", "GLIBC_TUNABLES"))}
    if user_set:  # the user's own setting (glibc's default) is left alone
        env["MALLOC_MMAP_MAX_"] = "65536"
    proc = subprocess.run(
        [sys.executable, "-c", MALLOC_PROBE, mode],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == expected.split()


def test_segment_keeps_freed_memory_and_the_other_commands_do_not(tmp_path, monkeypatch):
    import meshseg.cli as cli

    calls: list[str] = []
    monkeypatch.setattr(cli, "keep_freed_memory", lambda: calls.append("kept") or True)
    assert cli.main(["stages"]) == 0
    assert calls == []
    assert cli.main(["segment", "--example", "-q", "-o", str(tmp_path)]) == 0
    assert calls == ["kept"]


def test_in_thread_gives_the_result_or_raises_the_error_of_its_work() -> None:
    import threading

    from meshseg.parallel import in_thread

    names: list[str] = []

    def work(a: int, b: int) -> int:
        names.append(threading.current_thread().name)
        return a + b

    assert in_thread(work, 2, 3, name="meshseg-test")() == 5
    assert names == ["meshseg-test"]

    def fails() -> None:
        raise MemoryError("no room for the edges")

    result = in_thread(fails)
    with pytest.raises(MemoryError, match="no room"):
        result()


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork")
def test_a_child_forked_while_sigterm_raises_has_a_workers_signals_at_once() -> None:
    # a SIGTERM or Ctrl-C between the fork and worker_setup must not raise inside
    # multiprocessing's start-up code (it printed "Process ForkProcess-2:" and a traceback)
    from meshseg.parallel import sigterm_raises

    with sigterm_raises():
        assert signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL
        pid = os.fork()
        if pid == 0:  # the child: report what it has, then go
            term = signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
            interrupt = signal.getsignal(signal.SIGINT) is signal.SIG_IGN
            os._exit(0 if term and interrupt else 1)
        _, status = os.waitpid(pid, 0)
        assert os.waitstatus_to_exitcode(status) == 0
        # the parent still raises on both
        assert signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL
        assert signal.getsignal(signal.SIGINT) is not signal.SIG_IGN
    # outside the command line's block a fork changes nothing
    pid = os.fork()
    if pid == 0:
        os._exit(0 if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN else 1)
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0
