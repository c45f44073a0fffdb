"""The ``meshseg`` command line.

Every user error (bad file, bad config, bad parameter) ends the program with
a one-line message per problem and a non-zero exit code, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import signal
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path

from meshseg import __version__
from meshseg.api import EXAMPLE_MESH, config_path, k_override, resolve_config, shipped_configs
from meshseg.batch.command import add_batch_parser
from meshseg.cli_options import add_override_options
from meshseg.errors import MeshsegError, PluginError
from meshseg.evaluation.command import add_benchmark_parser
from meshseg.export.command import (
    add_export_options,
    add_export_parser,
    export_choice,
    run_exports,
    shown_files,
)
from meshseg.io.atomic import (
    DEFERRED_SIGNALS,
    SignalHold,
    check_output_dir,
    committed_files,
    deferred_signals,
    hold_after_commit,
    read_manifest,
    replace_check,
    reset_committed,
    write_files_atomic,
)
from meshseg.io.meshes import load_mesh
from meshseg.io.segfile import read_seg, seg_text
from meshseg.labels import renumber
from meshseg.outputs import format_tree, package_versions, tree_from_record, write_outputs
from meshseg.parallel import Terminated, sigterm_raises, stop_children
from meshseg.pipeline.registry import default_registry
from meshseg.pipeline.runner import Pipeline, RunHooks
from meshseg.runtime import (
    keep_freed_memory,
    prefer_small_pages,
    run_blas_threads,
    skip_exit_collections,
)

log = logging.getLogger("meshseg")


class TerminalProgress(RunHooks):
    """One line per stage on stderr, and a live component counter on a terminal."""

    def __init__(self, stream=None, total: int = 0) -> None:
        self.stream = stream or sys.stderr
        self.total = total
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()

    def after_stage(self, index: int, stage, faces: int, seconds: float) -> None:
        width = len(str(self.total))
        self.stream.write(
            f"[{index + 1:>{width}}/{self.total}] {stage.name:<10} {faces:>9} faces "
            f"{seconds:8.3f} s\n"
        )
        self.stream.flush()

    def on_member(self, text: str) -> None:
        self.stream.write(f"{text}\n")
        self.stream.flush()

    def on_component(self, done: int, total: int) -> None:
        if self.tty and total > 1:
            filled = int(30 * done / total)
            bar = "#" * filled + "-" * (30 - filled)
            end = "\n" if done == total else ""
            self.stream.write(f"\r  components [{bar}] {done}/{total}{end}")
            self.stream.flush()


def _add_config_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "-c",
        "--config",
        default="default",
        help=f"YAML config file or shipped config name ({', '.join(shipped_configs())}); "
        "default: default",
    )
    add_override_options(parser)


def _overrides(args: argparse.Namespace) -> list[str]:
    extra = list(args.overrides)
    if getattr(args, "k", None) is not None:
        extra += k_override(args.k)
    if args.seed is not None:
        extra.append(f"seed={args.seed}")
    return extra


def cmd_segment(args: argparse.Namespace) -> int:
    """Segment one mesh and write <stem>.seg, <stem>.ply, <stem>.json (and .png)."""
    if args.example and args.mesh:
        raise MeshsegError("give a MESH or --example, not both")
    if not args.example and not args.mesh:
        raise MeshsegError("give a MESH file to segment, or --example for the shipped mesh")
    mesh_path = EXAMPLE_MESH if args.example else Path(args.mesh)
    spec = resolve_config(args.config, _overrides(args), allow_code=args.allow_code)
    exports, parts_format = export_choice(args)  # --export, --parts-format: checked before work
    outdir = check_output_dir(Path(args.outdir) if args.outdir else mesh_path.parent)
    manifest = outdir / f"{mesh_path.stem}.json"
    check_set_input(manifest, mesh_path, replace=args.replace)  # before any work
    keep_freed_memory()  # see meshseg.runtime: one mesh per process, faster at 3.2M faces
    start = time.perf_counter()
    mesh = load_mesh(mesh_path)
    read_seconds = time.perf_counter() - start
    if not args.quiet:
        sys.stderr.write(f"meshseg: {mesh_path.name}: {len(mesh.faces)} faces\n")
    pipeline = Pipeline.from_spec(spec)
    hooks = RunHooks() if args.quiet else TerminalProgress(total=len(pipeline.stages))
    with run_blas_threads():  # the API's thread rule: see meshseg.runtime.run_blas_threads
        result = pipeline.run(mesh, hooks=hooks, source=str(mesh_path))
    if not args.quiet:
        for repair in result.report["input"]["repairs"]:
            sys.stderr.write(f"meshseg: {mesh_path.name}: {repair}\n")
    report = dict(result.report)
    report["mesh"] = str(mesh_path)
    report["mesh_absolute"] = str(mesh_path.resolve())  # which input the set is of
    report["read_seconds"] = round(read_seconds, 4)
    report["versions"] = package_versions()
    # <stem>.json is the set's manifest: renamed into place last, it names every
    # file of the run with its size and SHA-256 (see meshseg.io.atomic.write_output_set)
    extra = None
    if args.html:  # <stem>.html, the browser viewer, is one more file of the set
        from meshseg.viewer.sources import result_files

        extra = result_files(mesh_path.stem, mesh, result, report, mesh_path.name)
    # <stem>.glb, <stem>.parts/ (--export), and what `meshseg export` needs later, in the report
    extra = run_exports(
        report, mesh_path.stem, mesh, mesh_path, result, exports, parts_format, extra
    )
    replaced: list[str] = []

    def same_input_or_replace(path: Path) -> None:  # under the folder's lock, before the commit
        replaced[:] = [old] if (old := check_set_input(path, mesh_path, args.replace)) else []

    # from the commit on: "wrote ..." or one interrupt message (see _finish)
    with replace_check(same_input_or_replace), hold_after_commit() as held:
        written = write_outputs(
            outdir,
            mesh_path.stem,
            mesh,
            result,
            render=args.render,
            report=report,
            started=start,
            extra=extra,
        )
        names = shown_files(written, outdir)  # a parts folder as one entry
        total = time.perf_counter() - start
        lines = [f"meshseg: replaced the outputs of {old} in {outdir}\n" for old in replaced]
        lines.append(f"meshseg: {result.k} segments in {total:.2f} s; wrote {names} to {outdir}\n")
        _finish(held, [] if args.quiet else lines)
    return 0


def recorded_input(manifest: Path) -> str | None:
    """The input a set of outputs was made from, as its manifest records it; None if unknown.

    ``<stem>.json`` names it: ``mesh_absolute`` (the file's absolute path) in
    reports written since it exists, ``mesh`` (the path as given) before, and
    in those of ``meshseg batch`` (absolute there). None when ``manifest`` is
    no set's manifest (:func:`~meshseg.io.atomic.read_manifest`) or names no
    input.
    """
    if read_manifest(manifest) is None:
        return None
    try:
        data = json.loads(manifest.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    value = data.get("mesh_absolute") or data.get("mesh")
    return value if isinstance(value, str) and value else None


def _same_input(recorded: str, mesh_path: Path) -> bool:
    old = Path(recorded)
    if old.is_absolute():
        return old.resolve() == mesh_path.resolve()
    return old.name == mesh_path.name  # a path as given, from an unknown folder: its name only


def check_set_input(manifest: Path, mesh_path: Path, replace: bool = False) -> str | None:
    """Refuse to replace a set of outputs made from another input, unless ``replace``.

    Two meshes of one stem (``a.off``, ``a.obj``) write the same files into
    one folder. Running one again on its own set is the usual case and passes
    silently; replacing the set of the other is refused, naming both.

    Parameters
    ----------
    manifest : Path
        The set's manifest, ``<folder>/<stem>.json`` (it may not exist).
    mesh_path : Path
        The input of this run.
    replace : bool
        Allow replacing the set of another input (``--replace``).

    Returns
    -------
    str or None
        The other input whose set this run replaces (with ``replace``), or None.

    Raises
    ------
    MeshsegError
        The set is another input's and ``replace`` is false.
    """
    old = recorded_input(manifest)
    if old is None or _same_input(old, mesh_path):
        return None
    if replace:
        return old
    new = str(mesh_path.resolve())
    stem = manifest.name.removesuffix(".json")
    folder = manifest.parent
    raise MeshsegError(
        f"{old} and {new} would write the same outputs ({folder / stem}.seg, ...): {folder} "
        f"holds those of {old}; give --replace to replace them, or another folder with -o"
    )


def _finish(held: SignalHold, lines: Sequence[str], stream=None) -> None:
    """Say that a command's outputs are written, unless a signal came during or after the commit.

    Called inside :func:`~meshseg.io.atomic.hold_after_commit`, where Ctrl-C
    and SIGTERM are still held back. If one arrived, nothing is said: the
    block's end delivers it and :func:`main` prints the one message of what was
    written (exit 130 or 143). Otherwise ``lines`` are written and the command
    is finished: from then on the signals are ignored, so the process exits 0
    with nothing more (:meth:`~meshseg.io.atomic.SignalHold.finish`).
    """
    if held.arrived():
        return
    stream = stream or sys.stderr
    for line in lines:
        stream.write(line)
    stream.flush()
    held.finish()


def cmd_tree(args: argparse.Namespace) -> int:
    """Print a segment tree written by a hierarchical run, or cut it at --k parts."""
    path = Path(args.tree)
    try:
        data = json.loads(path.read_text())
        nodes = data["nodes"]
    except FileNotFoundError:
        raise MeshsegError(f"tree file {str(path)!r} not found") from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise MeshsegError(
            f"{path}: not a meshseg tree file ({type(exc).__name__}: {exc}); give the "
            "<stem>.tree.json written by a config with a recurse stage"
        ) from None
    if args.k is None:
        if args.output:
            raise MeshsegError("-o writes a cut of the tree: give the number of parts with --k")
        print(format_tree(nodes))
        return 0
    if not args.output:
        raise MeshsegError("--k cuts the tree: give the .seg file to write with -o")
    record = data.get("merge_tree")
    if not isinstance(record, dict):
        raise MeshsegError(
            f"{path}: the tree file holds no merge order (written by an older meshseg, or by a "
            "config without a merge stage); run the mesh again with -c hierarchical"
        )
    pieces_path = path.parent / str(record.get("pieces", ""))
    try:
        pieces = read_seg(pieces_path)
        tree = tree_from_record(record, pieces)
    except MeshsegError as exc:
        raise MeshsegError(f"{path}: its pieces file cannot be used: {exc}") from None
    except (KeyError, TypeError, ValueError) as exc:
        raise MeshsegError(
            f"{path}: its merge order does not fit its pieces file {pieces_path.name} "
            f"({type(exc).__name__}: {exc}); run the mesh again"
        ) from None
    count, which = tree.nearest_cut(args.k)
    if which is not None:
        sys.stderr.write(
            f"meshseg: {path.name}: the tree holds {tree.min_count} to {tree.n_pieces} parts; "
            f"{args.k} asked for, writing its {which} cut ({count} parts)\n"
        )
    labels = renumber(tree.labels(count))
    output = Path(args.output)
    write_files_atomic({output: seg_text(labels)})
    if not args.quiet:
        sys.stderr.write(
            f"meshseg: wrote {output} ({len(labels)} faces, {int(labels.max()) + 1} parts)\n"
        )
    return 0


def cmd_validate(args: argparse.Namespace) -> int:
    """Check a config without running it."""
    spec = resolve_config(args.config, _overrides(args), allow_code=args.allow_code)
    names = " -> ".join(s.name for s in spec.stages)
    print(f"{config_path(args.config) if not Path(args.config).is_file() else args.config}: ok")
    print(f"  seed {spec.seed}; stages: {names}")
    return 0


def stages_markdown(names: Sequence[str]) -> str:
    """Markdown reference of stages and their parameters (docs/configs.md's config reference)."""
    out: list[str] = []
    for name in names:
        cls = default_registry.get(name)
        scope = "per connected component" if cls.scope == "component" else "on the whole mesh"
        out.append(
            f"**`{name}`**: {cls.summary()} Requires: {', '.join(cls.requires) or '-'}; "
            f"provides: {', '.join(cls.provides) or '-'}; runs {scope}.\n"
        )
        rows = [
            f"| `{p}` | `{_shown(par.default)}` | {par.describe()} | {par.doc} |"
            for p, par in cls.params.items()
        ]
        rows += [
            f"| `{p}` | (required) | a list of stages, or the path of a config | sub-pipeline |"
            for p in cls.nested_pipelines
        ]
        if rows:
            out.append("| parameter | default | allowed | meaning |\n|---|---|---|---|")
            out.append("\n".join(rows) + "\n")
    return "\n".join(out)


def _shown(value: object) -> str:
    return value if isinstance(value, str) else json.dumps(value)


def cmd_stages(args: argparse.Namespace) -> int:
    """List registered stages with their parameters."""
    if args.markdown:
        names = [
            n for n in default_registry.names() if default_registry.source(n).package == "meshseg"
        ]
        print(stages_markdown(names), end="")
        return 0
    for name in default_registry.names():
        source = default_registry.source(name)
        try:
            cls = default_registry.get(name)
        except PluginError as exc:
            print(f"{name}  [{source.package}]  (failed to load: {exc})")
            continue
        print(f"{name}  [{source.package}]  {cls.summary()}")
        scope = "per component" if cls.scope == "component" else "whole mesh"
        needs = ", ".join(cls.requires) or "-"
        gives = ", ".join(cls.provides) or "-"
        print(f"    runs on: {scope}; requires: {needs}; provides: {gives}")
        for pname, param in cls.params.items():
            print(f"    {pname} = {_shown(param.default)}  ({param.describe()})")
            print(f"        {param.doc}")
    return 0


def cmd_eval(args: argparse.Namespace) -> int:
    """Score a segmentation against one or more ground truths."""
    from meshseg.evaluation.metrics import score_many
    from meshseg.io.segfile import read_seg

    mesh = load_mesh(args.mesh) if not args.raw_mesh else _load_raw(args.mesh)
    n = len(mesh.faces)
    pred = read_seg(args.pred, n)
    gts = [read_seg(path, n) for path in args.gt]
    scores = score_many(mesh, pred, gts)
    keys = ("RI", "HD", "Rm", "Rf", "GCE", "LCE", "CD")
    if args.json:
        print(json.dumps({k: _json_number(scores[k]) for k in keys}))
    else:
        print(f"{Path(args.pred).name} vs {len(gts)} ground truth(s) on {n} faces")
        for key in keys:
            label = "1-RI" if key == "RI" else key
            value = scores[key]
            print(f"  {label:<5} {'undefined' if math.isnan(value) else f'{value:.4f}'}")
    return 0


def _json_number(value: float) -> float | None:
    return None if value is None or (isinstance(value, float) and math.isnan(value)) else value


def _load_raw(path: str):
    import trimesh

    from meshseg.io.meshes import validate_mesh

    mesh = trimesh.load(path, force="mesh", process=False)
    return validate_mesh(mesh, path)


def cmd_view(args: argparse.Namespace) -> int:
    """Write a self-contained HTML viewer of a run's JSON report, or of a mesh and .seg files."""
    from meshseg.viewer.sources import page_for, write_page

    page = page_for(args.inputs, budget=args.face_budget)
    with hold_after_commit() as held:
        path = write_page(args.output, page)
        _finish(held, [f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB)\n"], sys.stdout)
    return 0


def cmd_render(args: argparse.Namespace) -> int:
    """Draw a mesh colored by the labels in a .seg file."""
    from meshseg.io.segfile import read_seg
    from meshseg.render import encode_png, render_mesh_labels

    mesh = load_mesh(args.mesh)
    labels = read_seg(args.labels, len(mesh.faces))
    views = tuple(args.view) if args.view else ("front", "iso", "back")
    image = render_mesh_labels(mesh, labels, views=views, size=args.size)
    with hold_after_commit() as held:
        write_files_atomic({Path(args.output): encode_png(image)})
        _finish(held, [f"wrote {args.output}\n"], sys.stdout)
    return 0


def cmd_blender_addon(args: argparse.Namespace) -> int:
    """Build the Blender add-on's zip (install it with Blender's Install from Disk)."""
    from meshseg.blender.build import write_addon_zip

    with hold_after_commit() as held:
        path = write_addon_zip(args.output)
        _finish(held, [f"wrote {path}\n"], sys.stdout)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``meshseg`` command."""
    parser = argparse.ArgumentParser(
        prog="meshseg",
        description="Spectral segmentation of triangle meshes (Liu & Zhang 2004).",
    )
    parser.add_argument("--version", action="version", version=f"meshseg {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    seg = sub.add_parser("segment", help="segment a mesh", description=cmd_segment.__doc__)
    seg.add_argument("mesh", nargs="?", help="mesh file (OFF, OBJ, PLY, STL, GLB)")
    seg.add_argument("--example", action="store_true", help="segment the mesh shipped with meshseg")
    seg.add_argument("-o", "--outdir", help="output folder (default: beside the mesh)")
    seg.add_argument(
        "--k",
        type=int,
        default=None,
        help="number of segments (the k of embed, or of merge in a config that merges)",
    )
    seg.add_argument("--render", action="store_true", help="also write <stem>.png")
    seg.add_argument(
        "--html", action="store_true", help="also write <stem>.html, a browser viewer of the run"
    )
    add_export_options(seg)
    seg.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    seg.add_argument(
        "--replace",
        action="store_true",
        help="replace the outputs in the folder even if they were made from another input "
        "of the same stem (a.obj replacing those of a.off)",
    )
    _add_config_args(seg)
    seg.set_defaults(func=cmd_segment)

    val = sub.add_parser("validate", help="check a config", description=cmd_validate.__doc__)
    val.add_argument("config", help="YAML config file or shipped config name")
    add_override_options(val)
    val.set_defaults(func=cmd_validate)

    stg = sub.add_parser("stages", help="list registered stages", description=cmd_stages.__doc__)
    stg.add_argument(
        "--markdown", action="store_true", help="print meshseg's own stages as a Markdown reference"
    )
    stg.set_defaults(func=cmd_stages)

    ev = sub.add_parser("eval", help="score a segmentation", description=cmd_eval.__doc__)
    ev.add_argument("pred", help="our .seg file")
    ev.add_argument("gt", nargs="+", help="ground-truth .seg file(s)")
    ev.add_argument("--mesh", required=True, help="the mesh the labels refer to")
    ev.add_argument("--json", action="store_true", help="print the scores as one JSON object")
    ev.add_argument(
        "--raw-mesh", action="store_true", help="do not merge duplicate vertices of the mesh"
    )
    ev.set_defaults(func=cmd_eval)

    tre = sub.add_parser(
        "tree", help="print a segment tree, or cut it at N parts", description=cmd_tree.__doc__
    )
    tre.add_argument("tree", help="<stem>.tree.json from a hierarchical run")
    tre.add_argument(
        "--k",
        type=int,
        default=None,
        metavar="N",
        help="cut the run's merge tree at N parts (with -o); no segmentation runs again",
    )
    tre.add_argument("-o", "--output", default=None, help="the .seg file to write (with --k)")
    tre.add_argument("-q", "--quiet", action="store_true", help="no message on success")
    tre.set_defaults(func=cmd_tree)

    ren = sub.add_parser("render", help="draw a segmentation", description=cmd_render.__doc__)
    ren.add_argument("mesh")
    ren.add_argument("labels", help=".seg file with one label per face")
    ren.add_argument("-o", "--output", required=True, help="PNG file to write")
    ren.add_argument("--view", action="append", help="view name (repeatable), e.g. front, iso")
    ren.add_argument("--size", type=int, default=600, help="pixels per view")
    ren.set_defaults(func=cmd_render)

    vw = sub.add_parser("view", help="write a browser viewer page", description=cmd_view.__doc__)
    vw.add_argument(
        "inputs",
        nargs="+",
        metavar="RESULT",
        help="a run's <stem>.json (then .seg files to compare with), or MESH SEG [SEG...]",
    )
    vw.add_argument("-o", "--output", required=True, help="HTML file to write")
    vw.add_argument(
        "--face-budget",
        type=int,
        default=200_000,
        help="above this many faces the page draws a decimated copy (default 200000)",
    )
    vw.set_defaults(func=cmd_view)

    add_benchmark_parser(sub)
    add_batch_parser(sub)
    add_export_parser(sub)

    bla = sub.add_parser(
        "blender-addon",
        help="build the Blender add-on's zip",
        description=cmd_blender_addon.__doc__,
    )
    bla.add_argument("-o", "--output", default="meshseg_blender.zip", help="zip file to write")
    bla.set_defaults(func=cmd_blender_addon)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    prefer_small_pages()  # see meshseg.runtime: less system time on large meshes
    if argv is None:  # the program itself: the process ends with the command
        skip_exit_collections()  # see meshseg.runtime: a faster exit
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    reset_committed()
    in_main = threading.current_thread() is threading.main_thread()
    handlers = {signum: signal.getsignal(signum) for signum in DEFERRED_SIGNALS} if in_main else {}
    try:
        with sigterm_raises():  # a `kill` unwinds the run like Ctrl-C: temp files go, workers stop
            return int(args.func(args) or 0)
    except MeshsegError as exc:
        sys.stderr.write(f"meshseg: error: {exc}\n")
        return 2
    except BrokenPipeError:  # output piped into `head` and the like
        sys.stderr.close()
        return 0
    except KeyboardInterrupt as exc:
        with deferred_signals() as held:  # a second Ctrl-C neither interrupts the report
            stop_children()
            terminated = isinstance(exc, Terminated)
            sys.stderr.write(_interrupted_message(terminated))
            sys.stderr.flush()
            held.finish()  # nor adds to it: the command has ended
        return 143 if terminated else 130
    finally:
        # A command that finished ignores Ctrl-C and SIGTERM (see _finish) until the process
        # exits, through the interpreter's shutdown. Called from Python, the caller lives on:
        # it gets its handlers back.
        if argv is not None:
            for signum, handler in handlers.items():
                if handler is not None:
                    signal.signal(signum, handler)


def _interrupted_message(terminated: bool) -> str:
    """What an interrupted command wrote (files are only ever renamed into place whole)."""
    what = "terminated (SIGTERM)" if terminated else "interrupted"
    done = committed_files()
    if not done:
        return f"meshseg: {what}; no output was written\n"
    names = [p.name for p in done[:4]] + ([f"and {len(done) - 4} more"] if len(done) > 4 else [])
    folders = sorted({str(p.parent) for p in done})
    where = folders[0] if len(folders) == 1 else f"{len(folders)} folders"
    return (
        f"meshseg: {what} after writing {', '.join(names)} to {where} (each file complete); "
        "nothing else was written\n"
    )


if __name__ == "__main__":
    raise SystemExit(main())
