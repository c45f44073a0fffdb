"""Process tuning (:mod:`meshseg.runtime`): the BLAS thread rule the API and the CLI share."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

import meshseg
from meshseg import runtime
from meshseg.api import config_path
from meshseg.cli import main
from meshseg.io.segfile import read_seg
from meshseg.pipeline.stage import COMPONENT_SCOPE, Stage

from shapes import body_with_limbs

#: BLAS thread counts each run of :class:`BlasProbe` saw, in run order
SEEN: list[dict[str, int]] = []


class BlasProbe(Stage):
    """Records the BLAS thread counts while the pipeline runs; changes nothing."""

    scope = COMPONENT_SCOPE  # between embed and seed, in their per-component run
    requires = ("embedding",)

    def run(self, state):
        SEEN.append(runtime.blas_thread_counts())
        return state


@pytest.fixture
def probe_config(tmp_path: Path) -> Path:
    """The shipped default with :class:`BlasProbe` right after ``embed``."""
    data = yaml.safe_load(config_path("default").read_text())
    at = next(i for i, s in enumerate(data["stages"]) if "embed" in s) + 1
    data["stages"].insert(at, "test_runtime:BlasProbe")
    path = tmp_path / "probe.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_api_and_cli_run_the_stages_with_the_same_blas_threads(
    monkeypatch, tmp_path: Path, probe_config: Path
) -> None:
    """``meshseg.segment()`` and ``meshseg segment`` both run under the one thread rule.

    The thread count decides the last bits of the eigenvectors (``embed``'s
    ARPACK products, K-means distances), and through them, rarely, labels.
    Label differences are too rare to pin on a small test mesh (none of the
    shapes of tests/shapes.py, icospheres, a capsule, a box or a torus at
    300-3000 faces changed between 1 and 2 threads), so the test measures the
    cause instead: the thread count the stages run with. This process is set
    to 2 threads first, so a run that forgot the rule would see 2, not the
    rule's 1; and the labels of both runs must be equal.
    """
    for name in runtime.BLAS_THREAD_VARIABLES:
        monkeypatch.delenv(name, raising=False)
    mesh, _ = body_with_limbs(4, target_faces=900)
    mesh_file = tmp_path / "limbs.ply"
    mesh.export(mesh_file)
    previous = runtime.set_blas_threads(2)
    try:
        outside = runtime.blas_thread_counts()
        assert outside and set(outside.values()) == {2}
        SEEN.clear()
        api = meshseg.segment(mesh_file, probe_config, allow_code=True)
        assert main(["segment", str(mesh_file), "-c", str(probe_config), "--allow-code",
                     "-o", str(tmp_path / "out"), "-q"]) == 0  # fmt: skip
        assert runtime.blas_thread_counts() == outside  # both restored the caller's counts
    finally:
        runtime.set_blas_threads(previous)
    rule = {path: runtime.RUN_BLAS_THREADS for path in outside}
    assert SEEN == [rule, rule]
    cli = read_seg(tmp_path / "out" / "limbs.seg", len(mesh.faces))
    np.testing.assert_array_equal(api.labels, cli)


def test_the_users_thread_count_is_left_alone(monkeypatch, tmp_path: Path, probe_config) -> None:
    """With ``OPENBLAS_NUM_THREADS`` set, the API runs with the process's own count."""
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "2")
    mesh, _ = body_with_limbs(4, target_faces=600)
    previous = runtime.set_blas_threads(2)
    try:
        SEEN.clear()
        meshseg.segment(mesh, probe_config, allow_code=True)
    finally:
        runtime.set_blas_threads(previous)
    assert SEEN and set(SEEN[0].values()) == {2}


def test_the_exit_collections_skip_what_lives_at_exit_once_registered(monkeypatch) -> None:
    import subprocess
    import sys

    # in a process of its own: a handler registered before runs after, and sees the freeze
    code = (
        "import atexit, gc\n"
        "atexit.register(lambda: print('frozen', gc.get_freeze_count() > 0))\n"
        "from meshseg import runtime\n"
        "keep = [[i] for i in range(1000)]\n"
        "runtime.skip_exit_collections(); runtime.skip_exit_collections()\n"
        "print('alive', gc.get_freeze_count())\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.split() == ["alive", "0", "frozen", "True"]
    # the command line registers it only as the program, not when called from Python
    calls: list[int] = []
    monkeypatch.setattr("meshseg.cli.skip_exit_collections", lambda: calls.append(1))
    with pytest.raises(SystemExit):
        main(["--version"])
    assert calls == []
    monkeypatch.setattr("sys.argv", ["meshseg", "--version"])
    with pytest.raises(SystemExit):
        main()
    assert calls == [1]
