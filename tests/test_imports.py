"""What ``import meshseg`` and ``meshseg segment`` do not import (issue 10: start-up time).

Each check runs a fresh interpreter, so modules other tests loaded do not
count, and reads ``sys.modules`` after the import or the run. Some heavy
modules do load in every run because trimesh or scipy import them
(``PIL.Image``, ``PIL.ImageDraw``, ``scipy.optimize``, ``concurrent.futures``):
those are not pinned here.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from shapes import body_with_limbs

#: Never needed by a run that neither decimates above 200k faces, simplifies with
#: pymeshlab, nor renders, nor by the package's front door.
NOT_FOR_A_RUN = (
    "pymeshlab",
    "meshoptimizer",
    "hypothesis",
    "pytest",
    "meshseg.testing",
    "meshseg.evaluation.benchmark",
    "meshseg.evaluation.metrics",
    "meshseg.evaluation.run",
    "PIL.PngImagePlugin",  # encoding a PNG: --render only
    "meshseg.viewer",  # the browser viewer: meshseg view and --html only
)

#: Not needed before a run starts either: the renderer (a run only takes its
#: segment colors for the .ply, after the stages).
NOT_AT_IMPORT = (*NOT_FOR_A_RUN, "meshseg.render")


def _loaded(code: str, tmp_path: Path) -> set[str]:
    script = tmp_path / "probe.py"
    script.write_text(
        textwrap.dedent(code) + "\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))\n"
    )
    out = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, check=True, cwd=tmp_path
    )
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


def test_import_meshseg_loads_no_numerics(tmp_path: Path) -> None:
    loaded = _loaded("import meshseg", tmp_path)
    heavy = {"numpy", "scipy", "trimesh", "PIL", "yaml", "embreex", "meshseg.api"}
    heavy |= {"meshseg.pipeline.runner", *NOT_AT_IMPORT}
    assert not heavy & loaded, f"import meshseg loaded {sorted(heavy & loaded)}"


def test_public_names_still_import(tmp_path: Path) -> None:
    loaded = _loaded(
        """
        import meshseg
        from meshseg import Param, Pipeline, Stage, State
        from meshseg.pipeline import Registry, Result, RunHooks, default_registry
        assert meshseg.segment.__module__ == "meshseg.api"
        assert Pipeline.__module__ == "meshseg.pipeline.runner"
        assert {"segment", "Stage", "Param"} <= set(dir(meshseg))
        try:
            meshseg.no_such_name
        except AttributeError:
            pass
        else:
            raise AssertionError("meshseg.no_such_name did not raise AttributeError")
        """,
        tmp_path,
    )
    assert not set(NOT_AT_IMPORT) & loaded


def test_import_cli_loads_no_renderer_nor_benchmark(tmp_path: Path) -> None:
    loaded = _loaded("import meshseg.cli", tmp_path)
    assert not set(NOT_AT_IMPORT) & loaded, sorted(set(NOT_AT_IMPORT) & loaded)
    # the stages and their algorithms load when a config names them, not before
    assert not {m for m in loaded if m.startswith("meshseg.stages.")}
    assert "fast_simplification" not in loaded


@pytest.mark.parametrize("faces", [1500, 6000], ids=["no-simplify", "simplify"])
def test_segment_run_loads_only_what_it_uses(tmp_path: Path, faces: int) -> None:
    mesh = body_with_limbs(4, faces)[0]
    mesh.export(tmp_path / "m.off")
    loaded = _loaded(
        f"""
        import sys
        from meshseg.cli import main
        code = main(["segment", {str(tmp_path / "m.off")!r}, "-o", {str(tmp_path / "out")!r}, "-q"])
        assert code == 0, code
        """,
        tmp_path,
    )
    assert (tmp_path / "out" / "m.seg").is_file()
    unexpected = set(NOT_FOR_A_RUN) & loaded
    assert not unexpected, f"meshseg segment loaded {sorted(unexpected)}"
    # fast-simplification only when the mesh is above the 4000-face target
    assert ("fast_simplification" in loaded) == (faces > 4000)
    assert {"meshseg.stages.distance", "meshseg.stages.merge"} <= loaded


def test_segment_runs_with_one_blas_thread_unless_the_user_set_one(monkeypatch) -> None:
    from meshseg import runtime

    for name in runtime.BLAS_THREAD_VARIABLES:
        monkeypatch.delenv(name, raising=False)
    session = runtime.set_blas_threads(2)  # the test session runs with one (conftest)
    try:
        before = runtime.blas_thread_counts()
        assert before, "threadpoolctl found no BLAS library (numpy and scipy each ship one)"
        assert set(before.values()) == {2}
        with runtime.run_blas_threads(1):
            assert set(runtime.blas_thread_counts().values()) == {1}
        assert runtime.blas_thread_counts() == before
        monkeypatch.setenv("OPENBLAS_NUM_THREADS", "2")
        with runtime.run_blas_threads(1) as previous:
            assert previous == {}
            assert runtime.blas_thread_counts() == before
    finally:
        runtime.set_blas_threads(session)
