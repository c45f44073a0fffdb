"""The classic test meshes segmented by a config, one labelled row of views each.

    MESHSEG_DATA=../shared/data python bench/classic_sheet.py -o docs/classic-meshes.png
    python bench/classic_sheet.py --cut-faces -o docs/cut-faces.png MESH...
    python bench/classic_sheet.py --at 3,6,12 -o docs/cow-tree.png $MESHSEG_DATA/meshes/cow.obj

Each row is one mesh of ``$MESHSEG_DATA/meshes`` (cow, horse, hand,
armadillo, bunny by default) with the config's parts, seen from the front,
at an angle and from the back, captioned with the number of parts. It is
the picture of the default that the quality docs describe.

With ``--cut-faces`` each row shows the parts twice, as the faces' labels and
with the faces cut along smooth boundaries (the ``cut_faces`` stage), and the
caption gives both boundaries' lengths. With ``--at`` each row shows the run's
merge tree cut at those numbers of parts (``Result.at``), side by side.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import trimesh

from meshseg.algorithms.smooth_cut import smooth_cut
from meshseg.api import segment
from meshseg.io.meshes import load_mesh
from meshseg.mesh.geometry import boundary_length as edge_boundary_length
from meshseg.mesh.geometry import dual_graph
from meshseg.render import render_labels, render_mesh_labels
from meshseg.render.sheet import contact_sheet, save_png

#: The classic meshes of the shared data, in the order of the sheet.
CLASSIC = ("cow.obj", "horse.off", "hand.off", "armadillo.obj", "stanford-bunny.obj")


def boundary_length(vertices: np.ndarray, faces: np.ndarray, labels: np.ndarray) -> float:
    """Total length of the edges between faces of different labels."""
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    return edge_boundary_length(dual_graph(mesh), labels)


def classic_sheet(
    paths: Sequence[Path],
    config: str = "default",
    size: int = 400,
    cut_faces: bool = False,
    at: Sequence[int] = (),
) -> tuple[np.ndarray, list[int]]:
    """Segment every mesh and lay out its views, one captioned row per mesh.

    Parameters
    ----------
    paths : sequence of path
        Mesh files.
    config : str
        Shipped config name or YAML file.
    size : int
        Pixels of each square view.
    cut_faces : bool
        Show each mesh also with its faces cut along smooth boundaries
        (:func:`meshseg.algorithms.smooth_cut.smooth_cut`), front and iso views.
    at : sequence of int
        Show each mesh at these numbers of parts instead, cut from its run's merge tree.

    Returns
    -------
    image : (H, W, 3) uint8
    counts : list of int
        Number of parts of each mesh, in the order of ``paths``.
    """
    rows, captions, counts = [], [], []
    for path in paths:
        mesh = load_mesh(path)
        result = segment(mesh, config)
        counts.append(result.k)
        caption = f"{Path(path).stem}: {result.k} parts ({len(mesh.faces)} faces)"
        if at:
            rows.append([render_mesh_labels(mesh, result.at(n), size=size) for n in at])
            captions.append(f"{caption}; its merge tree cut at {', '.join(map(str, at))} parts")
            continue
        if not cut_faces:
            rows.append([render_mesh_labels(mesh, result.labels, size=size)])
            captions.append(caption)
            continue
        views = ["front", "iso"]
        cut = smooth_cut(mesh.vertices, mesh.faces, result.labels)
        along = boundary_length(mesh.vertices, mesh.faces, result.labels)
        through = boundary_length(cut.vertices, cut.faces, cut.labels)
        rows.append(
            [
                render_mesh_labels(mesh, result.labels, views=views, size=size),
                render_labels(cut.vertices, cut.faces, cut.labels, views=views, size=size),
            ]
        )
        captions.append(
            f"{caption}; left: the faces' labels, boundaries {along:.4g} long; right: faces cut "
            f"along smooth boundaries, {through:.4g} long ({through / along - 1:+.0%})"
        )
    return contact_sheet(rows, captions), counts


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--out", required=True, help="PNG to write")
    parser.add_argument("-c", "--config", default="default")
    parser.add_argument("--size", type=int, default=400, help="pixels of each view")
    parser.add_argument(
        "--cut-faces",
        action="store_true",
        help="each mesh also with its faces cut along smooth boundaries (the cut_faces stage)",
    )
    parser.add_argument(
        "--at", default="", help="counts to cut each run's merge tree at, e.g. 3,6,14"
    )
    parser.add_argument("meshes", nargs="*", help="mesh files (default: the classic five)")
    args = parser.parse_args(argv)
    at = [int(n) for n in args.at.split(",") if n.strip()]
    paths = [Path(p) for p in args.meshes]
    if not paths:
        data = os.environ.get("MESHSEG_DATA")
        if not data:
            sys.exit("set MESHSEG_DATA to the shared data folder, or name the meshes")
        paths = [Path(data) / "meshes" / name for name in CLASSIC]
        missing = [str(p) for p in paths if not p.is_file()]
        if missing:
            sys.exit(f"MESHSEG_DATA is set but these meshes are missing: {', '.join(missing)}")
    image, counts = classic_sheet(paths, args.config, args.size, args.cut_faces, at)
    save_png(args.out, image)
    for path, count in zip(paths, counts, strict=True):
        print(f"{path.stem}: {count} parts")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
