"""The command line of the exports: ``--export`` of ``segment`` and ``batch``, ``meshseg export``.

``meshseg export RUN.json --export glb|parts [-o DIR]`` makes the exports of
a finished run from its files, without segmenting again: the labels of its
``<stem>.seg`` (and ``<stem>.levelN.seg``), the part saliences its report
keeps (``part_salience``) and its input mesh, which must be the file the run
read (its SHA-256 is in the report as ``mesh_sha256``). Into the run's own
folder (the default) the exports join the run's output set, as if the run
had been made with ``--export``; into another folder (``-o DIR``) they form a
set of their own, whose manifest is ``<stem>.export.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from meshseg.errors import MeshsegError
from meshseg.export import (
    EXPORT_KINDS,
    PARTS_FORMATS,
    ExportSource,
    check_parts_format,
    export_files,
    parse_exports,
    salience_record,
    source_from_result,
)
from meshseg.io.atomic import (
    check_output_set,
    file_sha256,
    hold_after_commit,
    read_manifest,
    replace_check,
    write_output_set,
)
from meshseg.mesh.polygons import file_faces


def add_export_options(parser: argparse.ArgumentParser) -> None:
    """Add ``--export KIND`` (repeatable, or ``glb,parts``) and ``--parts-format FORMAT``."""
    parser.add_argument(
        "--export",
        action="append",
        default=[],
        metavar="KIND",
        help="also write the parts for other programs: glb (<stem>.glb, a node per part) or "
        "parts (<stem>.parts/, a mesh file per part); repeat it or give glb,parts",
    )
    parser.add_argument(
        "--parts-format",
        default=PARTS_FORMATS[0],
        metavar="FORMAT",
        help=f"file format of --export parts: {', '.join(PARTS_FORMATS)} (default ply)",
    )


def export_choice(args: argparse.Namespace) -> tuple[tuple[str, ...], str]:
    """The exports and parts format the options ask for, checked before any work."""
    kinds = parse_exports(getattr(args, "export", None))
    return kinds, check_parts_format(getattr(args, "parts_format", None))


def run_exports(
    report: dict[str, Any],
    stem: str,
    mesh: trimesh.Trimesh,
    mesh_path: str | Path,
    result: Any,
    kinds: tuple[str, ...] = (),
    parts_format: str = "ply",
    extra: Mapping[str, bytes | str] | None = None,
) -> dict[str, bytes | str] | None:
    """Record what a later ``meshseg export`` needs in ``report``; make the exports asked for.

    ``report`` gets ``mesh_sha256`` (of the input file), ``part_salience``
    (:func:`meshseg.export.salience_record`) and, with ``kinds``, ``export``
    (:func:`meshseg.export.export_files`' record).

    Returns
    -------
    dict or None
        ``extra`` with the export files added (None when both are empty): the
        files to write with the run's set (:func:`meshseg.outputs.write_outputs`).
    """
    source = source_from_result(stem, mesh, result)
    report["mesh_sha256"] = file_sha256(mesh_path)
    report["part_salience"] = salience_record(source)
    if not kinds:
        return dict(extra) if extra else None
    files, record = export_files(source, kinds, parts_format)
    report["export"] = record
    return {**(extra or {}), **files}


# --------------------------------------------------------------------------- meshseg export


def add_export_parser(sub: Any) -> None:
    """Register ``meshseg export`` on the command line's subparsers."""
    exp = sub.add_parser(
        "export",
        help="export a finished run's parts (GLB, a mesh file per part)",
        description="Write the exports of a finished run (its <stem>.json) without segmenting "
        "again. Into the run's folder they join the run's output set; into another (-o) they "
        "form a set of their own, <stem>.export.json its manifest.",
    )
    exp.add_argument("run", metavar="RUN.json", help="the <stem>.json report of a meshseg run")
    add_export_options(exp)
    exp.add_argument("-o", "--outdir", help="output folder (default: the run's folder)")
    exp.add_argument(
        "--mesh", help="the run's input mesh, if it moved (it must be the same file's content)"
    )
    exp.add_argument("-q", "--quiet", action="store_true", help="no message on success")
    exp.set_defaults(func=cmd_export)


def _read_run(path: Path) -> dict[str, Any]:
    """The report of a run, or a one-line error saying why ``path`` is not one."""
    if not path.is_file():
        what = "is a folder" if path.is_dir() else "not found"
        raise MeshsegError(f"run {str(path)!r} {what}; give the <stem>.json a meshseg run wrote")
    try:
        report = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise MeshsegError(
            f"{path}: not a meshseg run ({type(exc).__name__}); give the <stem>.json "
            "a meshseg run wrote"
        ) from None
    if (
        not isinstance(report, dict)
        or read_manifest(path) is None
        or not isinstance(report.get("n_faces"), int)
        or not (report.get("mesh_absolute") or report.get("mesh"))
    ):
        raise MeshsegError(
            f"{path}: not a meshseg run (no input mesh or no list of outputs in it); give the "
            "<stem>.json a meshseg run wrote"
        )
    return report


def _run_mesh(run: Path, report: Mapping[str, Any], given: str | None) -> Path:
    """The run's input mesh file, checked to be the one it read."""
    if given:
        path = Path(given)
        if not path.is_file():
            raise MeshsegError(f"--mesh {given}: no such file")
    else:
        recorded = [report.get("mesh_absolute"), report.get("mesh")]
        candidates = [Path(p) for p in recorded if isinstance(p, str) and p]
        found = [p for p in candidates if p.is_file()]
        if not found:
            raise MeshsegError(
                f"{run}: its input mesh {candidates[0]} is not there (moved or deleted); give "
                "its new place with --mesh FILE"
            )
        path = found[0]
    expected = report.get("mesh_sha256")
    if isinstance(expected, str) and file_sha256(path) != expected:
        raise MeshsegError(
            f"{run}: the mesh {path} is not the file the run segmented (its SHA-256 differs: "
            "changed since?); segment it again, or give the run's input with --mesh FILE"
        )
    return path


def _labels_of_run(folder: Path, stem: str, names: list[str], mesh: trimesh.Trimesh, run: Path):
    """The run's labels and levels, one per triangle of ``mesh``."""
    from meshseg.io.segfile import read_seg

    polygon = file_faces(mesh)
    count = len(mesh.faces) if polygon is None else int(polygon[-1]) + 1

    def per_triangle(name: str) -> np.ndarray:
        try:
            labels = read_seg(folder / name, count)
        except MeshsegError as exc:
            raise MeshsegError(f"{run}: its labels cannot be used: {exc}") from None
        return labels if polygon is None else labels[polygon]

    labels = per_triangle(f"{stem}.seg")
    levels = []
    while f"{stem}.level{len(levels) + 1}.seg" in names:
        levels.append(per_triangle(f"{stem}.level{len(levels) + 1}.seg"))
    return labels, tuple(levels)


def cmd_export(args: argparse.Namespace) -> int:
    """``meshseg export RUN.json --export glb|parts [-o DIR]``."""
    from meshseg.io.meshes import load_mesh
    from meshseg.outputs import json_text

    kinds, fmt = export_choice(args)
    if not kinds:
        raise MeshsegError(
            f"give what to export with --export: {', '.join(EXPORT_KINDS)}, or glb,parts"
        )
    run = Path(args.run)
    report = _read_run(run)
    folder, stem = run.parent, run.name.removesuffix(".json")
    problems = check_output_set(folder, run.name)
    if problems:
        raise MeshsegError(
            f"{run}: the run's files are not as it wrote them ({problems[0]}"
            f"{f' and {len(problems) - 1} more' if len(problems) > 1 else ''}); run it again"
        )
    outputs = read_manifest(run) or {}
    names = [entry["name"] for entry in outputs["files"]]
    if f"{stem}.seg" not in names:
        raise MeshsegError(f"{run}: the run has no {stem}.seg; run it again")
    mesh_path = _run_mesh(run, report, args.mesh)
    mesh = load_mesh(mesh_path)
    if len(mesh.faces) != report["n_faces"]:
        raise MeshsegError(
            f"{run}: the mesh {mesh_path} has {len(mesh.faces)} triangles, the run's had "
            f"{report['n_faces']}; give the run's input with --mesh FILE"
        )
    labels, levels = _labels_of_run(folder, stem, names, mesh, run)
    salience = None
    record = report.get("part_salience")
    top_name = f"{stem}.level1.seg" if levels else f"{stem}.seg"
    if isinstance(record, dict) and record.get("labels") == top_name:
        values = record.get("values")
        top = levels[0] if levels else labels
        if isinstance(values, list) and len(values) == int(top.max()) + 1:
            salience = values
    source = ExportSource(stem, mesh, labels, levels, salience)
    files, made = export_files(source, kinds, fmt)
    outdir = Path(args.outdir) if args.outdir else folder
    with hold_after_commit() as held:
        if outdir.resolve() == folder.resolve():
            written = _join_run_set(run, report, outputs, names, files, made)
        else:
            body = {
                "run": str(run.resolve()),
                "run_id": outputs.get("run_id"),
                "mesh": str(mesh_path.resolve()),
                "mesh_sha256": report.get("mesh_sha256") or file_sha256(mesh_path),
                "export": made,
            }
            written = write_output_set(
                outdir,
                files,
                f"{stem}.export.json",
                lambda record: json_text({**body, "outputs": record}),
            )
        if held.arrived():  # the end of the block delivers it; main says what was written
            return 0
        if not args.quiet:
            ours = {*files, f"{stem}.export.json", run.name}
            shown = shown_files([p for p in written if _name(p, outdir) in ours], outdir)
            sys.stderr.write(f"meshseg: exported {', '.join(kinds)}; wrote {shown} to {outdir}\n")
            sys.stderr.flush()
        held.finish()
    return 0


def shown_files(written: list[Path], folder: Path) -> str:
    """The names of the files written, a parts folder as one entry (``a.parts/ (9 files)``)."""
    shown: list[str] = []
    counts: dict[str, int] = {}
    for path in written:
        top, sep, _ = _name(path, folder).partition("/")
        if sep:
            if top not in counts:
                shown.append(top)
            counts[top] = counts.get(top, 0) + 1
        else:
            shown.append(top)
    return ", ".join(f"{n}/ ({counts[n]} files)" if n in counts else n for n in shown)


def _name(path: Path, folder: Path) -> str:
    return path.relative_to(folder).as_posix() if path.is_relative_to(folder) else path.name


def _join_run_set(
    run: Path,
    report: dict[str, Any],
    outputs: Mapping[str, Any],
    names: list[str],
    files: dict[str, bytes],
    made: dict[str, Any],
) -> list[Path]:
    """Commit the run's set again, with the exports in it (replacing earlier ones of a kind)."""
    from meshseg.outputs import json_text

    folder = run.parent
    previous = report.get("export") if isinstance(report.get("export"), dict) else {}
    dropped: set[str] = set()
    if "parts" in made and isinstance(previous.get("parts"), dict):
        prefix = f"{previous['parts'].get('folder')}/"
        dropped |= {name for name in names if name.startswith(prefix)}
    keep: dict[str, bytes | str] = {}
    for name in names:
        if name not in files and name not in dropped:
            keep[name] = (folder / name).read_bytes()
    body = {key: value for key, value in report.items() if key != "outputs"}
    body["export"] = {**previous, **made}
    run_id = outputs.get("run_id")

    def same_run(manifest: Path) -> None:  # under the folder's lock, before the commit
        now = read_manifest(manifest) or {}
        if now.get("run_id") != run_id:
            raise MeshsegError(
                f"{run}: the run was replaced while exporting; export the new one again"
            )

    with replace_check(same_run):
        return write_output_set(
            folder,
            {**keep, **files},
            run.name,
            lambda record: json_text({**body, "outputs": record}),
            run_id=run_id,
        )
