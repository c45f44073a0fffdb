"""The Blender add-on's cost around meshseg's own run, per step, beside ``meshseg segment``.

In Blender's Python module (bpy, the ``blender`` extra) and for each mesh: the
import with Blender's importer, the mesh's arrays read from Blender
(``mesh_arrays``), the PLY the worker reads (``ply_bytes``), the worker's whole
run (start-up, read, segment, write the result), writing the attribute and the
materials, and separating the parts (with an exploded view); beside it, the
wall time of ``meshseg segment`` on the same file as a process. The labels of
the two must be equal. The machine may be shared: the load average is printed.

    MESHSEG_DATA=/path/to/shared/data .venv/bin/python bench/bench_blender.py
    .venv/bin/python bench/bench_blender.py --mesh a.ply --mesh b.ply
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_MESHES = ("meshes/cow.obj", "meshes/armadillo.obj", "meshes/armadillo_subdiv2_800k.ply")


def meshes(given: list[str]) -> list[Path]:
    if given:
        return [Path(m) for m in given]
    data = os.environ.get("MESHSEG_DATA")
    if not data:
        sys.exit("bench_blender: set MESHSEG_DATA to the shared data folder, or give --mesh")
    found = [Path(data) / m for m in DEFAULT_MESHES]
    missing = [str(p) for p in found if not p.is_file()]
    if missing:
        sys.exit(f"bench_blender: missing {', '.join(missing)}")
    return found


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mesh", action="append", default=[], help="mesh file (repeatable)")
    args = parser.parse_args()
    paths = meshes(args.mesh)
    with tempfile.TemporaryDirectory(prefix="bench-blender-") as folder:
        os.environ["BLENDER_USER_RESOURCES"] = str(Path(folder) / "user")
        rows = [measure(path, Path(folder)) for path in paths]
    header = (
        "mesh", "faces", "import", "arrays", "ply", "worker", "apply", "separate", "k",
        "CLI", "same",
    )  # fmt: skip
    print(f"load average before/after: {rows[0].pop('load')} / {os.getloadavg()[0]:.2f}")
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for row in rows:
        row.pop("load", None)
        print("| " + " | ".join(str(row[h]) for h in header) + " |")
    print("seconds; worker = the add-on's whole meshseg run (process start-up included);")
    print("CLI = meshseg segment -q on the file, as a process; same = equal labels")
    return 0


def measure(path: Path, folder: Path) -> dict:
    import bpy
    import numpy as np

    from meshseg.blender import job
    from meshseg.io.segfile import read_seg

    load = f"{os.getloadavg()[0]:.2f}"
    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj)
    for mesh in list(bpy.data.meshes):
        bpy.data.meshes.remove(mesh)
    tick = time.perf_counter()
    if path.suffix == ".ply":
        bpy.ops.wm.ply_import(filepath=str(path))
    else:
        bpy.ops.wm.obj_import(filepath=str(path), forward_axis="Y", up_axis="Z")
    seconds = {"import": time.perf_counter() - tick}
    source = bpy.context.active_object
    from importlib import import_module

    zip_path = folder / "meshseg_blender.zip"
    if not zip_path.exists():
        from meshseg.blender.build import write_addon_zip

        write_addon_zip(zip_path)
        bpy.ops.extensions.package_install_files(
            filepath=str(zip_path), repo="user_default", enable_on_install=True
        )
    scene = import_module("bl_ext.user_default.meshseg.scene")

    tick = time.perf_counter()
    arrays = scene.mesh_arrays(source.data)
    seconds["arrays"] = time.perf_counter() - tick
    tick = time.perf_counter()
    job.ply_bytes(*arrays)
    seconds["ply"] = time.perf_counter() - tick
    tick = time.perf_counter()
    outcome = job.Job(*arrays, config="default").wait()
    seconds["worker"] = time.perf_counter() - tick
    tick = time.perf_counter()
    scene.apply_outcome(bpy.context, source, outcome.labels, outcome.levels, outcome.colors)
    seconds["apply"] = time.perf_counter() - tick
    tick = time.perf_counter()
    scene.apply_outcome(
        bpy.context, source, outcome.labels, outcome.levels, outcome.colors, True, 0.5
    )
    seconds["separate"] = time.perf_counter() - tick - seconds["apply"]

    # the command line on the mesh Blender has (its file, when Blender's importer kept it)
    mesh_file = folder / f"{path.stem}.ply"
    mesh_file.write_bytes(job.ply_bytes(*arrays))
    tick = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "meshseg.cli", "segment", "-q", str(mesh_file), "-o", str(folder)],
        check=True,
    )
    seconds["CLI"] = time.perf_counter() - tick
    same = np.array_equal(read_seg(folder / f"{path.stem}.seg"), outcome.labels)
    row = {key: f"{value:.2f}" for key, value in seconds.items()}
    row.update(mesh=path.name, faces=len(arrays[2]), k=len(outcome.colors), same=same, load=load)
    return row


if __name__ == "__main__":
    raise SystemExit(main())
