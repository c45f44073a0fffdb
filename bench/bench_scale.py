"""Old decimation against new at 4k, 800k and 3.2M faces: ``meshseg segment`` per stage and memory.

Each mesh runs the default config twice, in fresh processes, side by side:

``old``
    the decimation as it was before meshoptimizer: fast-simplification for
    both steps above 200k faces (``--set`` :data:`OLD_OVERRIDES`);
``new``
    the default config as shipped.

and the ratio old / new of every row (above 1: the new one is faster or
smaller). Each run is what ``meshseg segment`` does, from reading the file
to the last output written (see ``bench_large.py``, whose runner this
uses): wall seconds with CPU seconds in brackets, the best of ``--repeat``
runs row by row (load only ever adds time), and the peak RSS of the run
process and, separately, of its largest forked worker.

Meshes: the example shipped with meshseg (``meshseg segment --example``,
5842 faces); with ``MESHSEG_DATA`` set, the 800k-face armadillo of its
``meshes/`` folder (an error when missing) and the 3.2M-face mesh made
from it by one more ``trimesh`` subdivision, cached in
``$MESHSEG_BENCH_CACHE`` or the temp folder (made once, about 10 s). The
new totals are checked against the targets: 800k faces under 4 s, 3.2M
faces under 10 s and 2 GB, and printed beside the figures recorded before
the full-mesh work of issue 10 (:data:`RECORDED`) and before its banded
refinement and faster input check (:data:`PREVIOUS`). The first row, ``check
etc.``, is the time outside read, stages and write: mostly the input check.

    .venv/bin/python bench/bench_scale.py
    MESHSEG_DATA=/work/shared/data .venv/bin/python bench/bench_scale.py --repeat 3
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_large import best, run_child, table, verdicts

from meshseg.api import EXAMPLE_MESH

ARMADILLO = "armadillo_subdiv2_800k.ply"
BIG_NAME = "armadillo_subdiv3_3200k.ply"
#: the decimation before meshoptimizer, as overrides of the default config
OLD_OVERRIDES = ["simplify.prestep_backend=fast-simplification"]
#: (faces, seconds, GB): a mesh of about ``faces`` faces should take at most this (new)
TARGETS = ((800_000, 4.0, None), (3_200_000, 10.0, 2.0))
#: the new config's figures before issue 10's full-mesh work (reused input-check
#: adjacency, PyMaxflow cuts, one-sort duplicate test): (faces, total s, peak GB), one
#: run each at load 4-5, printed beside this run's
RECORDED = ((800_000, 8.5, 0.527), (3_200_000, 44.8, 1.60))
#: the same after it, before the banded refinement (seeds from the boundary edges, a
#: full-size region graph, merging on pieces) and the faster edge structure: best of 2
#: at load about 3
PREVIOUS = ((800_000, 6.8, 0.53), (3_200_000, 25.6, 1.55))
#: name of the row for the time outside the stages: the input check, mapping labels back
REST_ROW = "check etc."


def with_rest(run: dict) -> dict:
    """``run`` with a first stage row: its total less read, write and the stages.

    That is mostly the input check (``meshseg.mesh.check.check_mesh``), which
    runs on the full mesh before the first stage, and mapping the labels back.
    """
    rest = run["total"][0] - run["read"][0] - run["write"][0]
    rest -= sum(row[2] for row in run["stages"])
    cpu = run["total"][1] - run["read"][1] - run["write"][1]
    cpu -= sum(row[3] for row in run["stages"] if row[3] is not None)
    # rounding of the per-stage CPU clocks can leave a small negative rest
    row = [REST_ROW, run["faces"], max(rest, 0.0), max(cpu, 0.0), False]
    return dict(run, stages=[row, *run["stages"]])


def cache_dir() -> Path:
    """``$MESHSEG_BENCH_CACHE``, or a fixed folder under the temp folder."""
    folder = os.environ.get("MESHSEG_BENCH_CACHE")
    path = Path(folder) if folder else Path(tempfile.gettempdir()) / "meshseg_bench_cache"
    path.mkdir(parents=True, exist_ok=True)
    return path


def subdivided(source: Path) -> Path:
    """``source`` subdivided once (4x the faces), made on first use and cached."""
    out = cache_dir() / BIG_NAME
    if out.is_file():
        return out
    import trimesh

    print(f"making {out} from {source.name} (once) ...", flush=True)
    mesh = trimesh.load(source, process=False).subdivide()
    partial = out.with_suffix(f".{os.getpid()}.partial")
    partial.write_bytes(mesh.export(file_type="ply"))
    partial.replace(out)  # atomic: a half-written file is never taken for the cache
    return out


def meshes() -> list[tuple[str, Path]]:
    """(name, path): the example, then the armadillo and its subdivision with MESHSEG_DATA."""
    out = [("example", EXAMPLE_MESH)]
    data = os.environ.get("MESHSEG_DATA")
    if not data:
        print("MESHSEG_DATA is unset: only the example runs (set it for 800k and 3.2M faces)")
        return out
    armadillo = Path(data) / "meshes" / ARMADILLO
    if not armadillo.is_file():
        raise SystemExit(
            f"MESHSEG_DATA={data!r} is set but {armadillo} is missing; point it at the "
            "shared data folder (with meshes/armadillo_subdiv2_800k.ply) or unset it"
        )
    return [*out, ("armadillo 800k", armadillo), ("armadillo 3.2M", subdivided(armadillo))]


def with_ratios(text: str, width: int = 17) -> str:
    """``table``'s rows with a last column: old / new wall seconds (or MB).

    ``table`` writes a 2-space indent, a 12-character label, then one
    ``width``-character cell per configuration, the wall figure first.
    """
    lines = text.splitlines()
    out = [*lines[:1], lines[1] + f"{'old/new':>10}"]
    for line in lines[2:]:
        walls = []
        for start in (14, 14 + width):
            cell = line[start : start + width].split()
            try:
                walls.append(float(cell[0]))
            except (IndexError, ValueError):
                walls.append(None)
        if None not in walls and walls[1] > 0:
            line += f"{walls[0] / walls[1]:>10.2f}"
        out.append(line)
    return "\n".join(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=1, help="best of this many runs each")
    args = parser.parse_args()
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    results: dict[str, dict[str, dict]] = {}
    for name, path in meshes():
        plans = {"old": OLD_OVERRIDES, "new": []}
        results[name] = {
            label: best([with_rest(run_child(path, "default", o)) for _ in range(args.repeat)])
            for label, o in plans.items()
        }
        print(with_ratios(table(name, results[name])), flush=True)
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    recorded = (("before issue 10", RECORDED), ("previous", PREVIOUS))
    for line in verdicts(results, "new", TARGETS, recorded):
        print(line)


if __name__ == "__main__":
    main()
