"""One mesh file per part: the part's triangles, its vertices compacted and renumbered.

Formats (``--parts-format``):

- ``ply``: binary little-endian PLY, float32 positions (float64 where float32
  cannot hold them) and the part's color on every face, the layout of the
  run's colored ``<stem>.ply`` (:func:`meshseg.outputs.colored_ply`);
- ``obj``: Wavefront OBJ text, positions with 9 significant digits (every
  float32 exactly), one ``o part N`` object;
- ``stl``: binary STL, float32 positions and each triangle's unit normal;
- ``glb``: a GLB of the one part (:mod:`meshseg.export.glb`), its node and
  material as in the whole mesh's GLB.
"""

from __future__ import annotations

import io
import struct

import numpy as np
import trimesh

from meshseg.export.glb import glb_bytes
from meshseg.export.model import PartGeometry, PartNode

#: The formats of ``--parts-format``, the default first.
PARTS_FORMATS = ("ply", "obj", "stl", "glb")


def part_file_name(label: int, k: int, fmt: str) -> str:
    """``part_3.ply``, zero-padded to the width of the largest label (``part_03.ply``)."""
    width = len(str(max(k - 1, 0)))
    return f"part_{label:0{width}d}.{fmt}"


def ply_bytes(vertices: np.ndarray, triangles: np.ndarray, label: int) -> bytes:
    """Binary PLY of one part, every face in the color of ``label`` (that of the run's PLY)."""
    from meshseg.outputs import colored_ply

    mesh = trimesh.Trimesh(vertices, triangles, process=False, validate=False)
    return colored_ply(mesh, np.full(len(triangles), label, dtype=np.int64))


def obj_bytes(vertices: np.ndarray, triangles: np.ndarray, name: str) -> bytes:
    """Wavefront OBJ text of one part (1-based indices)."""
    out = io.StringIO()
    out.write(f"# meshseg part\no {name}\n")
    np.savetxt(out, np.asarray(vertices, dtype=np.float64), fmt="v %.9g %.9g %.9g")
    np.savetxt(out, np.asarray(triangles, dtype=np.int64) + 1, fmt="f %d %d %d")
    return out.getvalue().encode("ascii")


def stl_bytes(vertices: np.ndarray, triangles: np.ndarray, name: str) -> bytes:
    """Binary STL of one part: an 80-byte header, the count, 50 bytes per triangle."""
    corners = np.asarray(vertices, dtype=np.float64)[triangles]
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    length = np.linalg.norm(normal, axis=1, keepdims=True)
    normal = np.divide(normal, length, out=np.zeros_like(normal), where=length > 0)
    rows = np.zeros(len(triangles), dtype=[("n", "<f4", (3,)), ("v", "<f4", (9,)), ("a", "<u2")])
    rows["n"] = normal
    rows["v"] = corners.reshape(-1, 9)
    header = f"meshseg {name}".encode("ascii")[:80].ljust(80, b" ")
    return header + struct.pack("<I", len(triangles)) + rows.tobytes()


def part_bytes(
    vertices: np.ndarray, part: PartGeometry, node: PartNode, color: np.ndarray, fmt: str
) -> bytes:
    """The file of one part in ``fmt`` (one of :data:`PARTS_FORMATS`).

    Parameters
    ----------
    vertices : (v, 3) float
        The input mesh's vertices.
    part : PartGeometry
        The part's triangles (:func:`meshseg.export.model.split_parts`).
    node : PartNode
        Its node (name and extras, for the GLB; name for OBJ and STL).
    color : (3,) uint8
        Its color (the PLY's comes from its label, the same).
    fmt : str
    """
    own = np.asarray(vertices, dtype=np.float64)[part.vertices]
    if fmt == "ply":
        return ply_bytes(own, part.triangles, int(node.label))
    if fmt == "obj":
        return obj_bytes(own, part.triangles, node.name)
    if fmt == "stl":
        return stl_bytes(own, part.triangles, node.name)
    if fmt == "glb":
        local = PartGeometry(part.faces, np.arange(len(own)), part.triangles)
        return glb_bytes(own, [node], {node.label: local}, {node.label: color})
    raise ValueError(f"unknown parts format {fmt!r}")
