"""``meshseg batch --scheduler``: a real Dask LocalCluster on loopback (issue 11).

Labels equal a local batch's byte for byte, the rows name the Dask workers,
and a worker killed mid-run loses nothing: every mesh is done, once.
"""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import sys
import threading
import time
from pathlib import Path

import pytest

from meshseg.batch.store import STORE_NAME
from meshseg.cli import main
from meshseg.io.atomic import check_output_set, read_manifest

from batch_helpers import CONFIG, capsule, rows

try:
    import distributed
except ImportError:  # the [dask] extra is not installed: only the install hint is tested
    distributed = None

#: Set by .ci/run, which installs the [dask] extra: the Dask tests then fail instead of
#: skipping when distributed cannot be imported (as MESHSEG_REQUIRE_BROWSER does for the viewer).
REQUIRE_DASK = "MESHSEG_REQUIRE_DASK"


@pytest.fixture(scope="module")
def dask_available() -> None:
    """Skip without dask[distributed], or fail when ``MESHSEG_REQUIRE_DASK=1``."""
    if distributed is None:
        if os.environ.get(REQUIRE_DASK) == "1":
            pytest.fail(
                f"{REQUIRE_DASK}=1 but dask[distributed] cannot be imported; "
                "install the extra: pip install -e '.[dask]'"
            )
        pytest.skip("dask[distributed] not installed")


needs_dask = pytest.mark.usefixtures("dask_available")


@pytest.fixture(scope="module")
def cluster(dask_available):
    with distributed.LocalCluster(
        n_workers=2,
        processes=True,
        threads_per_worker=1,
        host="127.0.0.1",
        dashboard_address=None,
    ) as cluster:
        with distributed.Client(cluster) as client:
            client.wait_for_workers(2, timeout=60)
            yield cluster, client


@pytest.fixture(scope="module")
def meshes(tmp_path_factory) -> tuple[Path, list[str]]:
    """Ten meshes of ~2000-3400 faces (about half a second each), one in a sub-folder."""
    src = tmp_path_factory.mktemp("dask_in")
    (src / "sub").mkdir()
    rels = []
    for i in range(10):
        rel = f"sub/m{i:02d}.off" if i == 3 else f"m{i:02d}.off"
        capsule(32 + i).export(src / rel)
        rels.append(rel)
    return src, sorted(rels)


def test_without_dask_scheduler_says_how_to_install_it(capsys, tmp_path, monkeypatch) -> None:
    capsule(10).export(tmp_path / "a.off")
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed: ImportError
    code = main(["batch", str(tmp_path / "a.off"), "-o", str(tmp_path / "o"), "--scheduler", "x"])
    err = capsys.readouterr().err
    assert code == 2 and "pip install 'meshseg[dask]'" in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "o").exists()


@pytest.mark.slow  # a Dask LocalCluster of two worker processes
@needs_dask
def test_labels_equal_a_local_run_and_rows_name_the_dask_workers(
    capsys, cluster, meshes, tmp_path
) -> None:
    cl, client = cluster
    src, rels = meshes
    local, dask = tmp_path / "local", tmp_path / "dask"
    assert main(["batch", str(src), *CONFIG, "-o", str(local), "--jobs", "2", "-q"]) == 0
    code = main(["batch", str(src), *CONFIG, "-o", str(dask), "--scheduler", cl.scheduler_address])
    err = capsys.readouterr().err
    assert code == 0, err
    assert f"Dask scheduler {cl.scheduler_address}" in err
    for rel in rels:
        seg = Path(rel).with_suffix(".seg")
        assert (dask / seg).read_bytes() == (local / seg).read_bytes(), rel
    worker_pids = set(client.run(os.getpid).values())
    found = rows(dask)
    assert sorted(found) == rels
    assert {row["status"] for row in found.values()} == {"done"}
    pids = {int(row["worker"].rsplit(":", 1)[1]) for row in found.values()}
    assert pids <= worker_pids and os.getpid() not in pids

    # re-run through the cluster: everything is done already, nothing is submitted
    missing = str(tmp_path / "no-such-file.json")
    assert main(["batch", str(src), *CONFIG, "-o", str(dask), "--scheduler-file", missing]) == 2
    assert "no-such-file.json" in capsys.readouterr().err
    code = main(["batch", str(src), *CONFIG, "-o", str(dask), "--scheduler", cl.scheduler_address])
    assert code == 0 and "0 to run, 10 done before" in capsys.readouterr().err


@pytest.mark.slow  # a Dask LocalCluster of two worker processes
@needs_dask
def test_a_worker_killed_mid_run_loses_nothing_and_counts_each_mesh_once(
    capsys, cluster, meshes, tmp_path
) -> None:
    cl, client = cluster
    src, rels = meshes
    out = tmp_path / "out"
    killed: list[int] = []
    running_at_kill: list[str] = []
    stop = threading.Event()

    def kill_a_busy_worker() -> None:
        deadline = time.monotonic() + 60
        while not stop.is_set() and time.monotonic() < deadline:
            done = 0
            if (out / STORE_NAME).is_file():
                try:
                    done = sum(r["status"] == "done" for r in rows(out).values())
                except sqlite3.OperationalError:
                    pass
            busy = {w: keys for w, keys in client.processing().items() if keys} if done else {}
            if busy:
                address, keys = next(iter(busy.items()))
                pid = client.run(os.getpid, workers=[address])[address]
                os.kill(pid, signal.SIGKILL)  # the nanny starts a new worker
                killed.append(pid)
                running_at_kill.extend(
                    str(k).rsplit("-", 1)[0].removeprefix("meshseg-") for k in keys
                )
                return
            time.sleep(0.02)

    killer = threading.Thread(target=kill_a_busy_worker)
    killer.start()
    try:
        code = main(
            ["batch", str(src), *CONFIG, "-o", str(out), "--scheduler", cl.scheduler_address]
        )
    finally:
        stop.set()
        killer.join()
    err = capsys.readouterr().err
    assert killed, "no worker was killed while it ran a mesh"
    assert code == 0, err
    found = rows(out)
    assert sorted(found) == rels  # one row per mesh
    assert all(row["status"] == "done" for row in found.values())
    assert all(row["attempts"] == 1 for row in found.values())  # Dask's retry is one attempt
    # what the killed worker was running was run again on another one
    rerun = [rel for rel in running_at_kill if not found[rel]["worker"].endswith(f":{killed[0]}")]
    assert rerun, (running_at_kill, killed, found)
    assert "10 done, 0 failed" in err
    for rel in rels:  # every output set is whole and is the run its row records
        folder, stem = (out / rel).parent, Path(rel).stem
        assert not check_output_set(folder, f"{stem}.json"), rel
        assert read_manifest(folder / f"{stem}.json")["run_id"] == found[rel]["run_id"]
    client.wait_for_workers(2, timeout=60)  # the nanny's replacement is back


def test_the_shipped_config_is_whole_data_a_worker_checks_without_the_files(tmp_path) -> None:
    from meshseg.api import resolve_config
    from meshseg.batch.engine import _spec, shipped_config

    (tmp_path / "parts.yaml").write_text(
        "stages:\n  - simplify: {target_faces: 500}\n  - distance\n  - affinity\n"
        "  - embed: {k: 4}\n  - seed\n  - kmeans\n  - project\n"
    )
    (tmp_path / "top.yaml").write_text(
        "seed: 3\nstages:\n  - simplify: {target_faces: 1000}\n  - distance\n  - affinity\n"
        "  - embed: {k: 5}\n  - seed\n  - kmeans\n  - project\n"
        "  - recurse: {max_depth: 2, stages: parts.yaml}\n"
    )
    spec = resolve_config(str(tmp_path / "top.yaml"), ["embed.k=6", "seed=7"])
    shipped = shipped_config(spec)
    assert "parts.yaml" not in shipped
    for name in ("top.yaml", "parts.yaml"):
        (tmp_path / name).unlink()  # a remote worker has neither file
    worker = _spec("top.yaml", (), False, shipped, spec.source, "/nonexistent")
    assert worker.seed == spec.seed == 7

    def flat(s):
        return [(st.name, st.values, {k: flat(n) for k, n in st.nested.items()}) for st in s.stages]

    assert flat(worker) == flat(spec)


# --------------------------------------------------------------------------- meshseg benchmark


def test_benchmark_without_dask_says_how_to_install_it(capsys, tmp_path, monkeypatch) -> None:
    from test_benchmark import build_dataset

    data = build_dataset(tmp_path / "psb")
    monkeypatch.setitem(sys.modules, "distributed", None)
    code = main(["benchmark", str(data), "-o", str(tmp_path / "o"), "--local-cluster", "2"])
    err = capsys.readouterr().err
    assert code == 2 and "pip install 'meshseg[dask]'" in err
    assert not (tmp_path / "o").exists()


def test_benchmark_refuses_a_local_cluster_of_no_workers(capsys, tmp_path) -> None:
    from test_benchmark import build_dataset

    data = build_dataset(tmp_path / "psb")
    code = main(["benchmark", str(data), "-o", str(tmp_path / "o"), "--local-cluster", "0"])
    err = capsys.readouterr().err
    assert code == 2 and "--local-cluster 0: give 1 or more" in err


@pytest.mark.slow  # a Dask LocalCluster of two worker processes
@needs_dask
def test_benchmark_on_a_dask_cluster_gives_the_bytes_of_one_job(capsys, cluster, tmp_path) -> None:
    from test_benchmark import build_dataset, seg_bytes, seg_reports, timeless_rows

    cl, _ = cluster
    data = build_dataset(tmp_path / "psb")
    one, dask = tmp_path / "one", tmp_path / "dask"
    assert main(["benchmark", str(data), "-o", str(one), "--jobs", "1"]) == 0
    code = main(["benchmark", str(data), "-o", str(dask), "--scheduler", cl.scheduler_address])
    err = capsys.readouterr().err
    assert code == 0, err
    assert f"DaskExecutor at {cl.scheduler_address}" in err
    assert seg_bytes(dask) == seg_bytes(one) and len(seg_bytes(one)) == 3
    assert seg_reports(dask) == seg_reports(one)
    assert timeless_rows(dask) == timeless_rows(one)
    run = json.loads((dask / "run.json").read_text())
    assert run["executor"] == "DaskExecutor" and "--scheduler" in run["command"]


@pytest.mark.slow  # a Dask LocalCluster of two worker processes
@needs_dask
def test_the_local_cluster_meshseg_starts_keeps_the_heap_and_has_no_profiler(
    monkeypatch,
) -> None:
    import dask

    # a nanny sets its variables in its own process too, so an earlier cluster of this test
    # process (the module's fixture) left it here, and workers would inherit it from us
    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)

    from meshseg.batch.dask_executor import start_local_cluster

    assert "MALLOC_TRIM_THRESHOLD_" in dask.config.get("distributed.nanny.pre-spawn-environ")
    with start_local_cluster(1, host="127.0.0.1") as cluster, distributed.Client(cluster) as client:
        client.wait_for_workers(1, timeout=60)
        env = client.run(lambda: os.environ.get("MALLOC_TRIM_THRESHOLD_", "unset"))
        profile = client.run(lambda: dask.config.get("distributed.worker.profile.enabled"))
    assert list(env.values()) == ["unset"]
    assert list(profile.values()) == [False]
