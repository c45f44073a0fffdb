"""A run's output files: labels as ``.seg`` text, a colored PLY, the JSON report.

Pure functions from arrays to bytes or text; writing them to disk, all or
nothing, is :mod:`meshseg.io.atomic`'s job.
"""

from __future__ import annotations

import importlib.metadata as metadata
import json
import platform
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import trimesh


def package_versions() -> dict[str, str]:
    """Versions of meshseg and the libraries a run depends on."""
    versions = {"python": platform.python_version()}
    for name in ("meshseg", "numpy", "scipy", "trimesh", "fast-simplification", "pymeshlab"):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def seg_text(labels: np.ndarray) -> str:
    """Labels in the Princeton benchmark's ``.seg`` format: one integer per line."""
    values = np.asarray(labels)
    if values.size == 0:
        return ""
    # each distinct label is formatted once, then looked up per face
    distinct, inverse = np.unique(values.astype(np.int64), return_inverse=True)
    lines = np.array([f"{v}\n" for v in distinct.tolist()], dtype=object)
    return "".join(lines[inverse.reshape(-1)].tolist())


def colored_ply(mesh: trimesh.Trimesh, labels: np.ndarray) -> bytes:
    """Binary PLY of ``mesh`` with one distinct color per segment.

    Float32 vertex positions and one RGBA color per face, the layout
    trimesh's PLY exporter writes for a mesh with face colors, packed with
    numpy directly.
    """
    from meshseg.render import segment_colors

    vertices = np.asarray(mesh.vertices)
    faces = np.asarray(mesh.faces)
    rgb = segment_colors(labels)
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment meshseg segmentation\n"
        f"element vertex {len(vertices)}\n"
        "property float x\nproperty float y\nproperty float z\n"
        f"element face {len(faces)}\n"
        "property list uchar int vertex_indices\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\nproperty uchar alpha\n"
        "end_header\n"
    )
    packed = np.zeros(
        len(faces), dtype=[("count", "<u1"), ("index", "<i4", (3,)), ("rgba", "<u1", (4,))]
    )
    packed["count"] = 3
    packed["index"] = faces
    packed["rgba"][:, :3] = rgb
    packed["rgba"][:, 3] = 255
    return b"".join(
        [header.encode(), np.asarray(vertices, dtype="<f4").tobytes(), packed.tobytes()]
    )


def _json_default(value: Any) -> Any:
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"cannot write {type(value).__name__} to JSON")


def json_text(data: Mapping[str, Any]) -> str:
    """Indented JSON with numpy values converted."""
    return json.dumps(data, indent=2, default=_json_default) + "\n"
