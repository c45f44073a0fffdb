"""Readers that keep the file's faces in order: face *i* of the file is face *i* of the mesh.

trimesh's readers reorder faces in several ordinary cases: an OBJ with
relative (negative) indices or several objects, a PLY or OFF mixing
triangles and quads (every triangle first, then the quads' halves), a glTF
scene whose meshes it joins in its own order. meshseg reads OFF, OBJ, PLY
and glTF/GLB with the readers here instead (STL with :mod:`meshseg.io.stl`).

A polygon of ``m`` corners becomes ``m - 2`` triangles, a fan from its first
corner, in file order. When a file holds any polygon, the mesh records which
file face each triangle came from (``mesh.metadata``;
:func:`meshseg.mesh.polygons.file_faces`), so that labels can be given per face
of the file (:mod:`meshseg.mesh.polygons`).
"""

from __future__ import annotations

import base64
import json
import re
import struct
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import trimesh

from meshseg.errors import MeshError
from meshseg.mesh.polygons import FILE_FACES_KEY


def fan_triangles(flat: np.ndarray, sizes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fan-triangulate polygons given as one flat index array.

    Parameters
    ----------
    flat : (sum(sizes),) int
        The polygons' corners, one polygon after the other.
    sizes : (n,) int
        Corners of each polygon, each at least 3.

    Returns
    -------
    triangles : (t, 3) int64
        ``(c0, c_j, c_j+1)`` for ``j = 1 .. m - 2`` of every polygon, in order.
    face : (t,) int64
        The polygon of every triangle.
    """
    sizes = np.asarray(sizes, dtype=np.int64)
    flat = np.asarray(flat, dtype=np.int64)
    if len(sizes) and (sizes == 3).all():
        return flat.reshape(-1, 3), np.arange(len(sizes), dtype=np.int64)
    starts = np.zeros(len(sizes), dtype=np.int64)
    np.cumsum(sizes[:-1], out=starts[1:])
    counts = sizes - 2
    face = np.repeat(np.arange(len(sizes), dtype=np.int64), counts)
    first = np.zeros(len(sizes), dtype=np.int64)
    np.cumsum(counts[:-1], out=first[1:])
    j = np.arange(len(face), dtype=np.int64) - first[face] + 1
    start = starts[face]
    triangles = np.stack([flat[start], flat[start + j], flat[start + j + 1]], axis=1)
    return triangles, face


def _mesh(
    path: Path, vertices: np.ndarray, triangles: np.ndarray, face: np.ndarray, n_faces: int
) -> trimesh.Trimesh:
    """A mesh of the triangles, recording their file faces when any face is a polygon."""
    if len(triangles) == 0:
        raise MeshError(f"{path}: the file has no faces; give a triangle mesh")
    if len(vertices) == 0 or triangles.min() < 0 or triangles.max() >= len(vertices):
        bad = int(np.flatnonzero(((triangles < 0) | (triangles >= len(vertices))).any(axis=1))[0])
        raise MeshError(
            f"{path}: face {int(face[bad])} refers to a vertex that does not exist (the file "
            f"has {len(vertices)} vertices); repair the file"
        )
    mesh = trimesh.Trimesh(
        np.ascontiguousarray(vertices, dtype=np.float64),
        np.ascontiguousarray(triangles, dtype=np.int64),
        process=False,
        validate=False,
    )
    if len(triangles) != n_faces:
        mesh.metadata[FILE_FACES_KEY] = face
    return mesh


def _floats(rows: list[str], path: Path, what: str, line_of: Callable[[int], int]) -> np.ndarray:
    """(n, 3) float64 coordinates from text rows whose first three numbers are x, y, z.

    ``line_of(i)`` is row i's 1-based line in the file, for the message naming a bad row.
    """
    tokens = [row.split() for row in rows]
    widths = {len(t) for t in tokens}
    try:
        if min(widths, default=3) < 3:
            raise ValueError
        if len(widths) == 1:
            values = np.array(" ".join(rows).split(), dtype=np.float64)
            return values.reshape(len(rows), widths.pop())[:, :3]
        return np.array([[float(x) for x in t[:3]] for t in tokens], dtype=np.float64)
    except ValueError:
        bad = next((i for i, row in enumerate(rows) if not _three_numbers(row)), 0)
        raise MeshError(
            f"{path}: {what} {bad} (line {line_of(bad)}) is not three numbers: "
            f"{rows[bad].strip()[:60]!r}; repair the file"
        ) from None


def read_off(path: Path) -> trimesh.Trimesh:
    """An ASCII OFF file (``OFF``, ``COFF``, ``NOFF``...), polygons of any size, in file order.

    Raises
    ------
    MeshError
        A binary or 4D OFF, missing counts, or a face line that does not
        parse, naming the line.
    """
    try:
        text = path.read_bytes().decode("ascii")
    except UnicodeDecodeError:
        raise MeshError(
            f"{path}: not an ASCII OFF file (binary OFF is not read); convert it to ASCII OFF, "
            "PLY or OBJ"
        ) from None
    fast = _plain_triangle_off(text)
    if fast is not None:
        vertices, triangles = fast
        return _mesh(path, vertices, triangles, np.arange(len(triangles)), len(triangles))
    numbered = []
    for number, line in enumerate(text.splitlines(), start=1):
        content = line.split("#", 1)[0].strip()
        if content:
            numbered.append((number, content))
    if not numbered or not re.fullmatch(r"[A-Za-z]*OFF", numbered[0][1].split()[0]):
        raise MeshError(f"{path}: an OFF file starts with 'OFF'; this one does not")
    keyword, *rest = numbered[0][1].split()
    if "4" in keyword or keyword.startswith("n") or "BINARY" in rest:
        raise MeshError(f"{path}: {keyword} {' '.join(rest)} files are not read; give a 3D OFF")
    body = numbered[1:]
    if not rest:
        if not body:
            raise MeshError(f"{path}: the OFF file has no vertex and face counts")
        rest, body = body[0][1].split(), body[1:]
    try:
        n_vertices, n_faces = int(rest[0]), int(rest[1])
    except (ValueError, IndexError):
        raise MeshError(
            f"{path}: the OFF counts line {' '.join(rest)!r} is not 'vertices faces edges'"
        ) from None
    if n_vertices < 0 or n_faces < 0 or len(body) < n_vertices + n_faces:
        raise MeshError(
            f"{path}: the header promises {n_vertices} vertices and {n_faces} faces, but the "
            f"file has {len(body)} lines after it; the file is truncated or its counts are wrong"
        )
    vertex_rows = [row for _, row in body[:n_vertices]]
    vertices = _floats(vertex_rows, path, "vertex", lambda i: body[i][0])
    face_rows = body[n_vertices : n_vertices + n_faces]
    flat, sizes = _face_rows(path, face_rows)
    triangles, face = fan_triangles(flat, sizes)
    return _mesh(path, vertices, triangles, face, n_faces)


_OFF_HEAD = re.compile(r"\A[ \t]*OFF[ \t]*\r?\n[ \t]*(\d+)[ \t]+(\d+)[ \t]+\d+[ \t]*\r?\n")
_CONTENT_LINE = re.compile(rb"^[ \t]*\S", re.M)


def _plain_triangle_off(text: str) -> tuple[np.ndarray, np.ndarray] | None:
    """Vertices and triangles of the commonest OFF layout, parsed in one pass; else None.

    The layout: ``OFF``, the counts line, one line of three numbers per vertex
    and one line ``3 i j k`` per face, no comments, nothing after. Every
    number of the body is read at once (numpy's text parser, in C), and the
    result is used only when the body has exactly one line per vertex and face,
    ``3`` heads every face line and every index is a whole number: anything
    else (polygons, colours, comments, a bad line) gets None, and the careful
    line-by-line reader, with its messages naming the line.
    """
    head = _OFF_HEAD.match(text)
    if head is None or "#" in text:
        return None
    n_vertices, n_faces = int(head.group(1)), int(head.group(2))
    body = text[head.end() :]
    expected = 3 * n_vertices + 4 * n_faces
    if n_faces == 0 or len(body) < expected:  # every number takes a character and a space
        return None
    with warnings.catch_warnings():  # text that is not all numbers: a short array, then None
        warnings.simplefilter("ignore")
        try:
            values = np.fromstring(body, dtype=np.float64, sep=" ")
        except ValueError:
            return None
    if len(values) != expected:
        return None
    lines = body.count("\n") + (not body.endswith("\n"))  # blank lines: counted below
    if lines != n_vertices + n_faces and (
        len(_CONTENT_LINE.findall(body.encode("ascii"))) != n_vertices + n_faces
    ):
        return None
    rows = values[3 * n_vertices :].reshape(n_faces, 4)
    corners = rows[:, 1:]
    whole = (np.abs(corners) < 2**53) & (corners == np.floor(corners))  # False for inf, nan
    if not (rows[:, 0] == 3).all() or not whole.all():
        return None
    return values[: 3 * n_vertices].reshape(n_vertices, 3), corners.astype(np.int64)


def _face_rows(path: Path, rows: list[tuple[int, str]]) -> tuple[np.ndarray, np.ndarray]:
    """Corners and sizes of OFF face lines ``m i1 .. im [color]``."""
    texts = [row for _, row in rows]
    tokens = [t.split() for t in texts]
    widths = {len(t) for t in tokens}
    if len(widths) == 1 and widths.pop() >= 4:
        try:
            table = np.array(" ".join(texts).split(), dtype=np.int64).reshape(len(texts), -1)
        except ValueError:
            table = None
        if table is not None and (table[:, 0] == table[0, 0]).all():
            size = int(table[0, 0])
            if 3 <= size < table.shape[1]:
                return table[:, 1 : 1 + size].ravel(), np.full(len(texts), size)
    flat: list[int] = []
    sizes = np.zeros(len(tokens), dtype=np.int64)
    for i, t in enumerate(tokens):
        try:
            size = int(t[0])
            ids = [int(x) for x in t[1 : 1 + size]]
        except (ValueError, IndexError):
            size, ids = -1, []
        if size < 3 or len(ids) != size:
            raise MeshError(
                f"{path}: face {i} (line {rows[i][0]}) is not 'm v1 .. vm' with m >= 3: "
                f"{texts[i][:60]!r}; repair the file"
            )
        sizes[i] = size
        flat.extend(ids)
    return np.asarray(flat, dtype=np.int64), sizes


_CORNER = re.compile(r"(?<=\S)/\S*")
_OBJ_LINE = re.compile(r"^([vf])[ \t]+(.*?)\s*$", re.M)


def _three_numbers(row: str) -> bool:
    """Whether a text row starts with three numbers."""
    parts = row.split()
    try:
        [float(x) for x in parts[:3]]
    except ValueError:
        return False
    return len(parts) >= 3


def read_obj(path: Path) -> trimesh.Trimesh:
    """An OBJ file's ``v`` and ``f`` lines in file order.

    Every ``f`` line is one face (polygons fan-triangulated); objects,
    groups, materials, texture coordinates and normals are ignored. Relative
    (negative) indices count back from the vertices defined before the line.

    Raises
    ------
    MeshError
        A ``v`` or ``f`` line that does not parse, or an index 0, naming the line.
    """
    text = path.read_bytes().decode("utf-8", errors="replace").replace("\\\n", " ")
    found = _OBJ_LINE.findall(text)
    kinds = np.array([kind == "f" for kind, _ in found], dtype=bool)
    vertex_rows = [row for kind, row in found if kind == "v"]
    face_rows = [row for kind, row in found if kind == "f"]

    def line_of(kind: str, i: int) -> int:
        """1-based line of the i-th row of that kind (for messages)."""
        match = [m for m in _OBJ_LINE.finditer(text) if m.group(1) == kind][i]
        return text.count("\n", 0, match.start()) + 1

    vertices = np.zeros((0, 3), dtype=np.float64)
    if vertex_rows:
        vertices = _floats(vertex_rows, path, "vertex", lambda i: line_of("v", i))
    if not face_rows:
        raise MeshError(f"{path}: the file has no faces ('f' lines); give a triangle mesh")
    joined = "\n".join(face_rows)
    if "/" in joined:
        joined = _CORNER.sub("", joined)
    stripped = [row.split() for row in joined.split("\n")]
    sizes = np.fromiter((len(t) for t in stripped), dtype=np.int64, count=len(stripped))
    try:
        flat = np.array(joined.split(), dtype=np.int64)
    except ValueError:
        flat = None
    if flat is None or (sizes < 3).any() or (flat == 0).any():
        for i, t in enumerate(stripped):
            try:
                ok = len(t) >= 3 and all(int(x) != 0 for x in t)
            except ValueError:
                ok = False
            if not ok:
                raise MeshError(
                    f"{path}: face {i} (line {line_of('f', i)}) is not 'f v1 v2 v3 ..' with "
                    "three or more vertex numbers (1-based, or negative to count back): "
                    f"{face_rows[i].strip()[:60]!r}; repair the file"
                )
    assert flat is not None
    if (flat < 0).any():  # relative: count back from the vertices defined before the line
        defined = np.cumsum(~kinds)[kinds]
        flat = np.where(flat > 0, flat - 1, np.repeat(defined, sizes) + flat)
    else:
        flat -= 1
    triangles, face = fan_triangles(flat, sizes)
    return _mesh(path, vertices, triangles, face, len(face_rows))


_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}  # fmt: skip


def _ply_header(path: Path, data: bytes) -> tuple[str, list[tuple[str, int, list]], int]:
    """The format, the elements and where the body starts.

    Elements are ``(name, count, [(property, type, list count type or None)])``.
    """
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise MeshError(f"{path}: not a PLY file (no 'ply' ... 'end_header' header)")
    body = data.index(b"\n", end) + 1 if b"\n" in data[end:] else len(data)
    fmt, elements = "", []
    for line in data[:end].decode("ascii", errors="replace").splitlines()[1:]:
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        try:
            if words[0] == "format":
                fmt = words[1]
            elif words[0] == "element":
                elements.append((words[1], int(words[2]), []))
            elif words[0] == "property" and words[1] == "list":
                elements[-1][2].append((words[4], _PLY_TYPES[words[3]], _PLY_TYPES[words[2]]))
            elif words[0] == "property":
                elements[-1][2].append((words[2], _PLY_TYPES[words[1]], None))
        except (IndexError, KeyError, ValueError):
            raise MeshError(
                f"{path}: the PLY header line {line.strip()!r} does not parse"
            ) from None
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise MeshError(f"{path}: unknown PLY format {fmt!r}")
    return fmt, elements, body


def _ply_binary_element(
    path: Path, data: bytes, start: int, count: int, props: list, order: str
) -> tuple[dict[str, object], int]:
    """One binary element's properties, and where it ends.

    A list property is an (n, m) array when all its lists have m entries,
    else a list of arrays.
    """
    lists = [i for i, (_, _, c) in enumerate(props) if c is not None]
    if not lists:
        dtype = np.dtype([(name, order + t) for name, t, _ in props])
        if start + count * dtype.itemsize > len(data):
            raise MeshError(f"{path}: the PLY file is truncated (its data ends early)")
        rec = np.frombuffer(data, dtype=dtype, count=count, offset=start)
        return {name: rec[name] for name, _, _ in props}, start + count * dtype.itemsize
    if len(lists) == 1 and count:  # one list: try the usual case, every list of one size
        name = props[lists[0]][0]
        prefix = sum(np.dtype(t).itemsize for _, t, _ in props[: lists[0]])
        if start + prefix + np.dtype(props[lists[0]][2]).itemsize <= len(data):
            size = int(np.frombuffer(data, order + props[lists[0]][2], 1, start + prefix)[0])
            fields = []
            for prop, t, c in props:
                fields.append((prop + "#n", order + c) if c else (prop, order + t))
                if c:
                    fields.append((prop, order + t, (size,)))
            dtype = np.dtype(fields)
            if start + count * dtype.itemsize <= len(data):
                rec = np.frombuffer(data, dtype=dtype, count=count, offset=start)
                if (rec[name + "#n"] == size).all():
                    out = {p: rec[p] for p, _, _ in props}
                    return out, start + count * dtype.itemsize
    # lists of several sizes: walk the records
    out: dict[str, list] = {p: [] for p, _, _ in props}
    position = start
    try:
        for _ in range(count):
            for prop, t, c in props:
                item = np.dtype(order + t)
                if c is None:
                    out[prop].append(np.frombuffer(data, item, 1, position)[0])
                    position += item.itemsize
                else:
                    head = np.dtype(order + c)
                    n = int(np.frombuffer(data, head, 1, position)[0])
                    position += head.itemsize
                    out[prop].append(np.frombuffer(data, item, n, position))
                    position += n * item.itemsize
    except ValueError:
        raise MeshError(f"{path}: the PLY file is truncated (its data ends early)") from None
    return out, position


def _ply_ascii_element(
    path: Path, lines: list[str], start: int, count: int, props: list
) -> dict[str, object]:
    """One ASCII element's properties, one record per line."""
    rows = lines[start : start + count]
    if len(rows) < count:
        raise MeshError(f"{path}: the PLY file is truncated (it has fewer lines than elements)")
    tokens = [row.split() for row in rows]
    widths = {len(t) for t in tokens}
    try:
        if len(widths) == 1:
            table = np.array(" ".join(rows).split(), dtype=np.float64).reshape(count, -1)
            out, column = {}, 0
            for prop, _, c in props:
                if c is None:
                    out[prop] = table[:, column]
                    column += 1
                else:
                    size = int(table[0, column]) if count else 0
                    if count and not (table[:, column] == size).all():
                        raise ValueError
                    block = table[:, column + 1 : column + 1 + size]
                    whole = np.isfinite(block) & (block == np.round(block)) & (abs(block) < 2**53)
                    if not whole.all():
                        raise ValueError  # the record-by-record parse names the line
                    out[prop] = block.astype(np.int64)
                    column += 1 + size
            return out
    except ValueError:
        pass
    out_lists: dict[str, list] = {p: [] for p, _, _ in props}
    for i, t in enumerate(tokens):
        try:
            column = 0
            for prop, _, c in props:
                if c is None:
                    out_lists[prop].append(float(t[column]))
                    column += 1
                else:
                    size = int(t[column])
                    out_lists[prop].append(np.array(t[column + 1 : column + 1 + size], np.int64))
                    if len(out_lists[prop][-1]) != size:
                        raise IndexError
                    column += 1 + size
        except (IndexError, ValueError):
            raise MeshError(
                f"{path}: PLY element line {start + i + 1} after the header does not match "
                f"the header: {rows[i][:60]!r}; repair the file"
            ) from None
    return out_lists


def read_ply(path: Path) -> trimesh.Trimesh:
    """A PLY file's vertices and faces (lists of any size) in file order.

    ASCII and binary (either byte order); faces of mixed sizes are
    fan-triangulated in place (trimesh's reader puts every triangle first,
    then the quads' halves, and cannot read binary files of mixed sizes).
    """
    data = path.read_bytes()
    fmt, elements, position = _ply_header(path, data)
    order = ">" if fmt == "binary_big_endian" else "<"
    lines = data[position:].decode("ascii", errors="replace").splitlines() if fmt == "ascii" else []
    line = 0
    found: dict[str, dict[str, object]] = {}
    for name, count, props in elements:
        if "vertex" in found and "face" in found:
            break
        if fmt == "ascii":
            values = _ply_ascii_element(path, lines, line, count, props)
            line += count
        else:
            values, position = _ply_binary_element(path, data, position, count, props, order)
        found.setdefault(name, values)
    vertex = found.get("vertex", {})
    if not all(axis in vertex for axis in "xyz"):
        raise MeshError(f"{path}: the PLY file has no vertex x, y, z properties")
    vertices = np.column_stack([np.asarray(vertex[axis], dtype=np.float64) for axis in "xyz"])
    face = found.get("face", {})
    corners = next((face[k] for k in ("vertex_indices", "vertex_index") if k in face), None)
    if corners is None:
        raise MeshError(
            f"{path}: the PLY file has no 'face' element with 'vertex_indices'; give a "
            "triangle mesh"
        )
    if isinstance(corners, np.ndarray) and corners.ndim == 2:
        n_faces = len(corners)
        sizes = np.full(n_faces, corners.shape[1], dtype=np.int64)
        flat = corners.astype(np.int64).ravel()
    else:
        rows = [np.asarray(row, dtype=np.int64).ravel() for row in corners]
        n_faces = len(rows)
        sizes = np.fromiter((len(r) for r in rows), dtype=np.int64, count=n_faces)
        flat = np.concatenate(rows) if rows else np.zeros(0, dtype=np.int64)
    bad = np.flatnonzero(sizes < 3)
    if len(bad):
        raise MeshError(
            f"{path}: face {int(bad[0])} has {int(sizes[bad[0]])} vertices ({len(bad)} such "
            "faces); every face needs three or more"
        )
    triangles, face_of = fan_triangles(flat, sizes)
    return _mesh(path, vertices, triangles, face_of, n_faces)


# glTF 2.0 -------------------------------------------------------------------------------

_COMPONENTS = {5120: "i1", 5121: "u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


def _gltf_parts(path: Path) -> tuple[dict, bytes | None]:
    """The JSON document and the GLB binary chunk (None for a .gltf)."""
    data = path.read_bytes()
    if data[:4] == b"glTF":
        if len(data) < 20:
            raise MeshError(f"{path}: the GLB file is truncated (no JSON chunk)")
        _, version, _length = struct.unpack_from("<III", data, 0)
        if version != 2:
            raise MeshError(f"{path}: GLB version {version}; meshseg reads glTF 2.0")
        offset, doc, binary = 12, None, None
        while offset + 8 <= len(data):
            size, kind = struct.unpack_from("<II", data, offset)
            chunk = data[offset + 8 : offset + 8 + size]
            if len(chunk) < size:
                raise MeshError(f"{path}: the GLB file is truncated (a chunk ends early)")
            if kind == 0x4E4F534A:
                doc = json.loads(chunk.decode("utf-8"))
            elif kind == 0x004E4942 and binary is None:
                binary = chunk
            offset += 8 + size + (-size % 4)
        if doc is None:
            raise MeshError(f"{path}: the GLB file has no JSON chunk")
        return doc, binary
    try:
        return json.loads(data.decode("utf-8")), None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise MeshError(f"{path}: not a glTF file (its JSON does not parse: {exc})") from None


def _gltf_buffer(path: Path, doc: dict, index: int, binary: bytes | None) -> bytes:
    buffer = doc["buffers"][index]
    uri = buffer.get("uri")
    if uri is None:
        if binary is None:
            raise MeshError(f"{path}: buffer {index} has no uri and the file no binary chunk")
        return binary
    if uri.startswith("data:"):
        return base64.b64decode(uri.split(",", 1)[1])
    target = path.parent / uri
    if not target.is_file():
        raise MeshError(f"{path}: buffer {index} names {uri!r}, which is not beside the file")
    return target.read_bytes()


def _gltf_accessor(path: Path, doc: dict, index: int, buffers: dict, binary: bytes | None):
    accessor = doc["accessors"][index]
    if "sparse" in accessor:
        raise MeshError(f"{path}: accessor {index} is sparse, which meshseg does not read")
    dtype = np.dtype(_COMPONENTS[accessor["componentType"]])
    width = _WIDTH[accessor["type"]]
    count = int(accessor["count"])
    if "bufferView" not in accessor:
        return np.zeros((count, width), dtype=dtype)
    view = doc["bufferViews"][accessor["bufferView"]]
    key = view["buffer"]
    if key not in buffers:
        buffers[key] = _gltf_buffer(path, doc, key, binary)
    start = view.get("byteOffset", 0) + accessor.get("byteOffset", 0)
    stride = view.get("byteStride") or dtype.itemsize * width
    need = start + stride * (count - 1) + dtype.itemsize * width if count else start
    if need > len(buffers[key]):
        raise MeshError(f"{path}: accessor {index} reads past the end of its buffer")
    raw = np.frombuffer(buffers[key], dtype=np.uint8, count=need - start, offset=start)
    rows = np.lib.stride_tricks.as_strided(
        raw, shape=(count, dtype.itemsize * width), strides=(stride, 1)
    )
    return np.ascontiguousarray(rows).view(dtype).reshape(count, width)


def _node_matrix(node: dict) -> np.ndarray:
    if "matrix" in node:
        return np.asarray(node["matrix"], dtype=np.float64).reshape(4, 4).T
    matrix = np.eye(4)
    if "scale" in node:
        matrix = np.diag([*node["scale"], 1.0]) @ matrix
    if "rotation" in node:
        x, y, z, w = node["rotation"]
        matrix = trimesh.transformations.quaternion_matrix([w, x, y, z]) @ matrix
    if "translation" in node:
        matrix[:3, 3] += node["translation"]
    return matrix


def gltf_node_order(doc: dict) -> list[tuple[int, np.ndarray]]:
    """The scene's nodes that hold a mesh, in the order of the file's ``nodes`` array.

    Returns
    -------
    list of (node index, (4, 4) world transform)
        Nodes of the default scene (``scene``, else the first) reachable
        from its roots, sorted by index.
    """
    nodes = doc.get("nodes", [])
    scenes = doc.get("scenes", [])
    if scenes:
        roots = scenes[doc.get("scene", 0)].get("nodes", [])
    else:
        children = {c for node in nodes for c in node.get("children", [])}
        roots = [i for i in range(len(nodes)) if i not in children]
    world: dict[int, np.ndarray] = {}
    stack = [(r, np.eye(4)) for r in roots]
    while stack:
        index, parent = stack.pop()
        if index in world:
            continue
        world[index] = parent @ _node_matrix(nodes[index])
        stack.extend((c, world[index]) for c in nodes[index].get("children", []))
    return [(i, world[i]) for i in sorted(world) if "mesh" in nodes[i]]


def read_gltf(path: Path) -> trimesh.Trimesh:
    """A glTF 2.0 file (``.glb`` or ``.gltf``) as one mesh, faces in node order.

    Faces are numbered node by node in the order of the file's ``nodes``
    array (the nodes of the default scene that hold a mesh), within a node
    primitive by primitive, within a primitive in index order. Each node's
    triangles are placed by its world transform; a mirroring transform keeps
    the faces' outward side. Points and lines are skipped.
    """
    try:
        doc, binary = _gltf_parts(path)
        buffers: dict[int, bytes] = {}
        vertices, triangles, offset = [], [], 0
        for _node, matrix in gltf_node_order(doc):
            mesh = doc["meshes"][doc["nodes"][_node]["mesh"]]
            for primitive in mesh.get("primitives", []):
                mode = primitive.get("mode", 4)
                if mode not in (4, 5, 6):
                    continue
                if "KHR_draco_mesh_compression" in primitive.get("extensions", {}):
                    raise MeshError(
                        f"{path}: its meshes are Draco-compressed, which meshseg does not read; "
                        "export the file without compression"
                    )
                position = _gltf_accessor(
                    path, doc, primitive["attributes"]["POSITION"], buffers, binary
                )
                if position.dtype != np.float32 or position.shape[1] != 3:
                    raise MeshError(
                        f"{path}: positions of mesh {doc['nodes'][_node]['mesh']} are not float "
                        "VEC3 (quantized meshes are not read); export them as floats"
                    )
                if "indices" in primitive:
                    ids = _gltf_accessor(path, doc, primitive["indices"], buffers, binary)
                    ids = ids.ravel().astype(np.int64)
                else:
                    ids = np.arange(len(position), dtype=np.int64)
                tri = _primitive_triangles(ids, mode)
                if len(tri) and (tri.max() >= len(position)):
                    raise MeshError(f"{path}: a primitive's index exceeds its vertex count")
                if np.linalg.det(matrix[:3, :3]) < 0:
                    tri = tri[:, [0, 2, 1]]
                placed = position.astype(np.float64) @ matrix[:3, :3].T + matrix[:3, 3]
                vertices.append(placed)
                triangles.append(tri + offset)
                offset += len(position)
    except (KeyError, IndexError, TypeError, ValueError) as exc:
        raise MeshError(
            f"{path}: not a readable glTF 2.0 file ({type(exc).__name__}: {exc})"
        ) from None
    if not triangles:
        raise MeshError(f"{path}: the file's scene holds no triangle mesh")
    all_triangles = np.concatenate(triangles)
    return _mesh(
        path,
        np.concatenate(vertices),
        all_triangles,
        np.arange(len(all_triangles), dtype=np.int64),
        len(all_triangles),
    )


def _primitive_triangles(ids: np.ndarray, mode: int) -> np.ndarray:
    """Triangles of a primitive's indices in mode 4 (list), 5 (strip) or 6 (fan)."""
    if mode == 4:
        return ids[: len(ids) - len(ids) % 3].reshape(-1, 3)
    n = len(ids) - 2
    if n <= 0:
        return np.zeros((0, 3), dtype=np.int64)
    j = np.arange(n)
    if mode == 5:  # strips alternate winding
        even = j % 2 == 0
        a = ids[j]
        b = np.where(even, ids[j + 1], ids[j + 2])
        c = np.where(even, ids[j + 2], ids[j + 1])
        return np.stack([a, b, c], axis=1)
    return np.stack([np.full(n, ids[0]), ids[j + 1], ids[j + 2]], axis=1)
