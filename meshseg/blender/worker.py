"""The add-on's worker: segments one mesh file with meshseg, in a process of its own.

Run as ``python worker.py --mesh MESH.ply --config NAME_OR_FILE --k K --out DIR``
by :class:`job.Job` (``--list-configs`` prints the shipped configs' names). It
calls :func:`meshseg.segment` on the file, as ``meshseg segment`` does, and
writes ``DIR/result.npz``: ``labels`` (one per face of the file: the
``.seg``'s lines), ``levels`` (one row per level of a hierarchical run) and
``colors`` (meshseg's palette). Progress, the end and any error are JSON lines
on standard output; an error is one line, never a traceback.
"""

from __future__ import annotations

import os
import site
import sys

# Run by path, this folder comes first on sys.path; its modules are the add-on's, not
# the standard library's or meshseg's, so the worker does not look there.
if sys.path and sys.path[0] and __name__ == "__main__":
    sys.path.pop(0)

# The add-on's site-packages preference: a site directory (its .pth files count, so an
# editable install is found), put before everything else on the path.
if os.environ.get("MESHSEG_BLENDER_SITE_PACKAGES") and __name__ == "__main__":
    _before = list(sys.path)
    site.addsitedir(os.environ["MESHSEG_BLENDER_SITE_PACKAGES"])
    sys.path[:] = [p for p in sys.path if p not in _before] + _before

import argparse
import json
import re
import time
from pathlib import Path


def emit(**event: object) -> None:
    """One JSON line on standard output, at once."""
    sys.stdout.write(json.dumps(event) + "\n")
    sys.stdout.flush()


def _hooks():
    from meshseg import RunHooks

    class Hooks(RunHooks):
        """Every stage start and end, and each component, as an event."""

        def __init__(self, total: int) -> None:
            self.total = total

        def before_stage(self, index: int, stage, faces: int) -> None:
            emit(before=stage.name, index=index, total=self.total, faces=faces)

        def after_stage(self, index: int, stage, faces: int, seconds: float) -> None:
            emit(after=stage.name, index=index, total=self.total, seconds=round(seconds, 4))

        def on_component(self, done: int, total: int) -> None:
            emit(components=done, of=total)

    return Hooks


def stage_count(config: str) -> int:
    """Stages of the config (for the progress bar); 0 when it cannot be read here."""
    try:
        from meshseg.api import resolve_config

        return len(resolve_config(config).stages)
    except Exception:  # the run itself reports a bad config
        return 0


def level_rows(result, sizes) -> list:
    """One row per level of a hierarchical run (its ``level<d>`` outputs), per face of the file.

    The run's per-face outputs have one label per triangle; a polygon of ``m``
    corners is ``m - 2`` triangles in its place (a fan), all of one label, so
    a polygon's label is that of its first triangle.
    """
    import numpy as np

    first = np.zeros(len(sizes), dtype=np.int64)
    np.cumsum(np.asarray(sizes, dtype=np.int64)[:-1] - 2, out=first[1:])
    found = []
    for name, output in result.outputs.items():
        match = re.fullmatch(r"level(\d+)", name)
        if match and output.per_face:
            found.append((int(match.group(1)), np.asarray(output.data)[first]))
    return [row for _, row in sorted(found, key=lambda item: item[0])]


def run(mesh: Path, config: str, k: int, out: Path) -> dict:
    """Segment ``mesh``, write ``out/result.npz``; returns what to report."""
    import numpy as np

    import meshseg
    from meshseg.render import segment_colors

    start = time.perf_counter()
    sizes = np.load(out / "sizes.npy")
    hooks = _hooks()(stage_count(config))
    result = meshseg.segment(mesh, config, k=k or None, hooks=hooks)
    labels = np.asarray(result.file_labels, dtype=np.int32)
    if len(labels) != len(sizes):
        raise RuntimeError(f"{len(labels)} labels for {len(sizes)} polygons")
    levels = np.array(level_rows(result, sizes), dtype=np.int32).reshape(-1, len(labels))
    colors = segment_colors(np.arange(result.k))
    temp = out / "result.tmp.npz"
    np.savez(temp, labels=labels, levels=levels, colors=colors)
    temp.replace(out / "result.npz")
    return {
        "k": result.k,
        "levels": len(levels),
        "faces": len(labels),
        "seconds": round(time.perf_counter() - start, 3),
        "meshseg": meshseg.__version__,
    }


def main(argv: list[str] | None = None) -> int:
    """Run the worker; every outcome is an event on standard output."""
    parser = argparse.ArgumentParser(prog="meshseg-blender-worker")
    parser.add_argument("--mesh")
    parser.add_argument("--config", default="default")
    parser.add_argument("--k", type=int, default=0)
    parser.add_argument("--out")
    parser.add_argument("--list-configs", action="store_true")
    args = parser.parse_args(argv)
    try:
        import meshseg
        from meshseg.errors import MeshsegError
    except ImportError as exc:
        emit(
            error=f"meshseg: {sys.executable} cannot import meshseg ({exc}); install it into "
            "that Python (python -m pip install <meshseg folder>) or point the add-on's "
            "preferences at a Python or site-packages folder that has it"
        )
        return 1
    if args.list_configs:
        from meshseg.api import shipped_configs

        emit(
            configs=shipped_configs(),
            version=meshseg.__version__,
            folder=str(Path(meshseg.__file__).resolve().parent),
            python=sys.executable,
        )
        return 0
    try:
        report = run(Path(args.mesh), args.config, args.k, Path(args.out))
    except MeshsegError as exc:
        emit(error=f"meshseg: {exc}")
        return 2
    except MemoryError:
        emit(error="meshseg: out of memory; simplify the mesh or use -c large")
        return 1
    except Exception as exc:  # a bug: still one line, with what it was
        text = " ".join(str(exc).split())
        emit(
            error=f"meshseg {meshseg.__version__}: internal error {type(exc).__name__}: {text} "
            "(a bug in meshseg; please report it with the mesh)"
        )
        return 1
    emit(done=report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
