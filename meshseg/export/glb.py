"""glTF 2.0 binary (GLB) of a segmented mesh: one node, mesh and material per part.

Written with numpy, :mod:`json` and :mod:`struct` (the container of the glTF
2.0 specification, section 4.4): a 12-byte header, a JSON chunk, a BIN chunk.

Layout
------
- one scene, whose node is the mesh (named after the input's stem); its
  children are the parts (``part 0 .. part k-1``), or, for a hierarchical
  run, the tree of :func:`meshseg.export.model.part_tree`, with the geometry
  in the leaves only;
- every leaf has a glTF mesh of one triangle primitive: ``POSITION``
  (float32, the part's own vertices: a vertex on a part boundary is repeated
  once per part it touches, no other is repeated) and ``indices`` (uint32),
  in the order of the input's triangles; no normals (glTF readers then
  compute flat ones, as the specification requires);
- one material per leaf, named like it, with the part's color of the PNGs
  and the viewer (:func:`meshseg.render.segment_colors`) as its base color
  (converted from sRGB to the linear values glTF holds), not metallic, fully
  rough, double sided;
- the nodes' ``extras`` carry the numbers of :func:`~meshseg.export.model.part_tree`.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from meshseg.export.model import PartGeometry, PartNode

GLB_MAGIC = 0x46546C67  # "glTF"
CHUNK_JSON = 0x4E4F534A
CHUNK_BIN = 0x004E4942
FLOAT = 5126
UNSIGNED_INT = 5125
ARRAY_BUFFER = 34962
ELEMENT_ARRAY_BUFFER = 34963
TRIANGLES = 4


def srgb_to_linear(rgb: np.ndarray) -> np.ndarray:
    """8-bit sRGB colors to linear floats in [0, 1], shape (..., 3) float64."""
    c = np.asarray(rgb, dtype=np.float64) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _pad(data: bytes, fill: bytes) -> bytes:
    return data + fill * (-len(data) % 4)


def glb_bytes(
    vertices: np.ndarray,
    roots: Sequence[PartNode],
    geometry: Mapping[int, PartGeometry],
    colors: Mapping[int, np.ndarray],
    *,
    scene_name: str = "",
    root_extras: Mapping[str, Any] | None = None,
    generator: str = "meshseg",
) -> bytes:
    """A GLB holding ``roots`` (and their children) as nodes.

    Parameters
    ----------
    vertices : (v, 3) float
        The input mesh's vertices.
    roots : sequence of PartNode
        The top nodes (:func:`meshseg.export.model.part_tree`).
    geometry : mapping of int to PartGeometry
        Every leaf label's triangles (:func:`meshseg.export.model.split_parts`).
    colors : mapping of int to (3,) uint8
        Every leaf label's sRGB color.
    scene_name : str
        With a name, the scene holds one node of that name whose children are
        ``roots`` (with ``root_extras``); without, the scene holds ``roots``.
    generator : str
        The ``asset.generator`` string.

    Returns
    -------
    bytes
        The GLB file.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    gltf: dict[str, Any] = {
        "asset": {"version": "2.0", "generator": generator},
        "scene": 0,
        "scenes": [],
        "nodes": [],
        "meshes": [],
        "materials": [],
        "accessors": [],
        "bufferViews": [],
        "buffers": [],
    }
    blobs: list[bytes] = []
    offset = [0]

    def view(data: bytes, target: int) -> int:
        gltf["bufferViews"].append(
            {"buffer": 0, "byteOffset": offset[0], "byteLength": len(data), "target": target}
        )
        blobs.append(data)
        offset[0] += len(data)  # every view is a multiple of 4 bytes long
        return len(gltf["bufferViews"]) - 1

    def leaf_mesh(node: PartNode) -> int:
        part = geometry[node.label]
        positions = np.ascontiguousarray(vertices[part.vertices], dtype="<f4")
        indices = np.ascontiguousarray(part.triangles.reshape(-1), dtype="<u4")
        accessors = gltf["accessors"]
        accessors.append(
            {
                "bufferView": view(positions.tobytes(), ARRAY_BUFFER),
                "componentType": FLOAT,
                "count": len(positions),
                "type": "VEC3",
                "min": [float(v) for v in positions.min(axis=0)],
                "max": [float(v) for v in positions.max(axis=0)],
            }
        )
        accessors.append(
            {
                "bufferView": view(indices.tobytes(), ELEMENT_ARRAY_BUFFER),
                "componentType": UNSIGNED_INT,
                "count": len(indices),
                "type": "SCALAR",
            }
        )
        red, green, blue = (float(round(c, 6)) for c in srgb_to_linear(colors[node.label]))
        gltf["materials"].append(
            {
                "name": node.name,
                "pbrMetallicRoughness": {
                    "baseColorFactor": [red, green, blue, 1.0],
                    "metallicFactor": 0.0,
                    "roughnessFactor": 1.0,
                },
                "doubleSided": True,
            }
        )
        primitive = {
            "attributes": {"POSITION": len(accessors) - 2},
            "indices": len(accessors) - 1,
            "material": len(gltf["materials"]) - 1,
            "mode": TRIANGLES,
        }
        gltf["meshes"].append({"name": node.name, "primitives": [primitive]})
        return len(gltf["meshes"]) - 1

    def add(node: PartNode) -> int:
        index = len(gltf["nodes"])
        entry: dict[str, Any] = {"name": node.name, "extras": dict(node.extras)}
        gltf["nodes"].append(entry)
        if node.label is not None:
            entry["mesh"] = leaf_mesh(node)
        if node.children:
            entry["children"] = [add(child) for child in node.children]
        return index

    if scene_name:
        top = {"name": scene_name, "extras": dict(root_extras or {})}
        gltf["nodes"].append(top)
        top["children"] = [add(node) for node in roots]
        gltf["scenes"].append({"name": scene_name, "nodes": [0]})
    else:
        gltf["scenes"].append({"nodes": [add(node) for node in roots]})
    binary = b"".join(blobs)
    gltf["buffers"].append({"byteLength": len(binary)})
    text = json.dumps(gltf, separators=(",", ":"), allow_nan=False).encode("utf-8")
    json_chunk = _pad(text, b" ")
    bin_chunk = _pad(binary, b"\0")
    length = 12 + 8 + len(json_chunk) + 8 + len(bin_chunk)
    return b"".join(
        [
            struct.pack("<III", GLB_MAGIC, 2, length),
            struct.pack("<II", len(json_chunk), CHUNK_JSON),
            json_chunk,
            struct.pack("<II", len(bin_chunk), CHUNK_BIN),
            bin_chunk,
        ]
    )
