"""Writers of mesh files for the tests, in the forms that used to reorder faces.

Plain OFF; OBJ with each face after its own vertices and relative indices;
PLY (ASCII or binary) with polygons of any size; a GLB of one node per mesh,
placed by the node's transform, with the scene listing the nodes in any order.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import trimesh


def write_off(path: Path, vertices: np.ndarray, polygons: list[list[int]]) -> None:
    lines = ["OFF", f"{len(vertices)} {len(polygons)} 0"]
    lines += [" ".join(repr(float(x)) for x in v) for v in vertices]
    lines += [" ".join(map(str, [len(p), *p])) for p in polygons]
    path.write_text("\n".join(lines) + "\n")


def write_obj_relative(path: Path, vertices: np.ndarray, polygons: list[list[int]]) -> None:
    """Each face right after its own vertices, with negative (relative) indices."""
    lines = []
    for k, p in enumerate(polygons):
        lines.append(f"o part{k % 3}")
        lines += [f"v {float(v[0])!r} {float(v[1])!r} {float(v[2])!r}" for v in vertices[p]]
        lines.append("f " + " ".join(f"{j - len(p)}/{j + 1}" for j in range(len(p))))
    path.write_text("\n".join(lines) + "\n")


def write_ply(path: Path, vertices: np.ndarray, polygons: list[list[int]], binary: bool) -> None:
    header = [
        "ply",
        f"format {'binary_little_endian' if binary else 'ascii'} 1.0",
        f"element vertex {len(vertices)}",
        "property float x",
        "property float y",
        "property float z",
        f"element face {len(polygons)}",
        "property list uchar int vertex_indices",
        "end_header",
    ]
    head = ("\n".join(header) + "\n").encode()
    if binary:
        body = np.asarray(vertices, dtype="<f4").tobytes()
        body += b"".join(struct.pack(f"<B{len(p)}i", len(p), *p) for p in polygons)
    else:
        rows = [" ".join(repr(float(x)) for x in v) for v in vertices]
        rows += [" ".join(map(str, [len(p), *p])) for p in polygons]
        body = ("\n".join(rows) + "\n").encode()
    path.write_bytes(head + body)


def write_glb_nodes(path: Path, meshes: list[trimesh.Trimesh], scene_order: list[int]) -> None:
    """A GLB of one node per mesh, node i holding mesh i; the scene lists them in scene_order.

    Node i is translated by (i, 0, 0) through its transform, not its vertices.
    """
    blob = b""
    doc: dict = {
        "asset": {"version": "2.0"},
        "buffers": [],
        "bufferViews": [],
        "accessors": [],
        "meshes": [],
        "nodes": [],
        "scenes": [{"nodes": scene_order}],
        "scene": 0,
    }
    for i, mesh in enumerate(meshes):
        position = np.asarray(mesh.vertices, dtype="<f4")
        index = np.asarray(mesh.faces, dtype="<u4")
        for data, kind, count, component in (
            (position, "VEC3", len(position), 5126),
            (index, "SCALAR", index.size, 5125),
        ):
            doc["bufferViews"].append(
                {"buffer": 0, "byteOffset": len(blob), "byteLength": data.nbytes}
            )
            accessor = {
                "bufferView": len(doc["bufferViews"]) - 1,
                "componentType": component,
                "count": int(count),
                "type": kind,
            }
            if kind == "VEC3":
                accessor["min"] = position.min(axis=0).tolist()
                accessor["max"] = position.max(axis=0).tolist()
            doc["accessors"].append(accessor)
            blob += data.tobytes()
        n = len(doc["accessors"])
        primitive = {"attributes": {"POSITION": n - 2}, "indices": n - 1}
        doc["meshes"].append({"primitives": [primitive]})
        doc["nodes"].append({"mesh": i, "translation": [float(i), 0.0, 0.0], "name": f"n{i}"})
    doc["buffers"].append({"byteLength": len(blob)})
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    blob += b"\0" * (-len(blob) % 4)
    chunks = struct.pack("<II", len(text), 0x4E4F534A) + text
    chunks += struct.pack("<II", len(blob), 0x004E4942) + blob
    path.write_bytes(struct.pack("<III", 0x46546C67, 2, 12 + len(chunks)) + chunks)
