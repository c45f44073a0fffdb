"""Read and write ``.seg`` label files, the Princeton Segmentation Benchmark format.

A ``.seg`` file has one line per face of its mesh; line ``i`` holds the
integer segment label of face ``i``. The labels refer to the mesh's face order
as stored in the file, so a ``.seg`` file only makes sense next to the exact
mesh it was made for, loaded without merging or reordering faces.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from meshseg.errors import SegFileError
from meshseg.io.atomic import atomic_open
from meshseg.labels import as_labels, distinct

_INTEGER = re.compile(r"[+-]?[0-9]+", re.ASCII)
#: Line breaks of a .seg file. Not str.splitlines(), which also breaks at form feeds,
#: vertical tabs and the ASCII separators 0x1c-0x1e and would shift every later label.
_LINE_BREAK = re.compile(r"\r\n|\r|\n")
_LONG_NUMBER = re.compile(rb"[0-9]{19}")
_INT64_MAX = np.iinfo(np.int64).max


def _parse_plain(data: bytes) -> np.ndarray | None:
    """Fast path: labels of a file of plain digit lines, or None for anything else."""
    body = data.rstrip(b" \t\r\n")
    if not body or body.translate(None, b"0123456789\n") or b"\n\n" in body:
        return None
    if body.startswith(b"\n") or _LONG_NUMBER.search(body):
        return None
    labels = np.fromstring(body, dtype=np.int64, sep="\n")
    return labels if len(labels) == body.count(b"\n") + 1 else None


def _parse_lines(path: Path, data: bytes) -> np.ndarray:
    """Slow path: parse line by line, raising an error that names the bad line."""
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError as exc:
        raise SegFileError(
            f"{path}: not a .seg text file (byte {exc.start} is not ASCII); "
            "a .seg file holds one integer label per line"
        ) from None
    lines = _LINE_BREAK.split(text)
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise SegFileError(f"{path}: segmentation file has no labels; expected one per face")
    values = []
    for number, line in enumerate(lines, start=1):
        token = line.strip()
        if not _INTEGER.fullmatch(token):
            shown = token[:40] or "<blank line>"
            raise SegFileError(
                f"{path}:{number}: {shown!r} is not an integer label; "
                "a .seg file holds one integer label per line (face i on line i)"
            )
        value = int(token)
        if abs(value) > _INT64_MAX:
            raise SegFileError(f"{path}:{number}: label {token[:40]} is too large")
        values.append(value)
    return np.array(values, dtype=np.int64)


def read_seg(
    path: str | os.PathLike[str],
    n_faces: int | None = None,
    *,
    mesh_name: str | None = None,
) -> np.ndarray:
    """Read a ``.seg`` file: one integer label per line.

    Lines end at ``\\n``, ``\\r\\n`` or ``\\r``. Blank lines at the end of the file
    are ignored; a blank line anywhere else is an error, because it would shift
    every later label to the wrong face.

    Parameters
    ----------
    path : path-like
        The ``.seg`` file.
    n_faces : int, optional
        Face count of the mesh the labels belong to. When given, the file
        must have exactly this many labels.
    mesh_name : str, optional
        Name of that mesh, only used in error messages.

    Returns
    -------
    labels : (n,) int64
        Label of each face, in file order.

    Raises
    ------
    SegFileError
        The file cannot be read, a line is not a non-negative integer, the
        file has no labels, or the label count differs from ``n_faces``.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise SegFileError(f"{path}: segmentation file not found; check the path") from None
    except OSError as exc:
        raise SegFileError(f"{path}: cannot read segmentation file: {exc.strerror}") from None
    labels = _parse_plain(data)
    if labels is None:
        labels = _parse_lines(path, data)
    negative = np.flatnonzero(labels < 0)
    if len(negative):
        first = int(negative[0])
        raise SegFileError(
            f"{path}:{first + 1}: label {labels[first]} is negative; "
            "segment labels must be 0 or greater"
        )
    if n_faces is not None and len(labels) != n_faces:
        mesh = f"mesh {mesh_name}" if mesh_name else "the mesh"
        raise SegFileError(
            f"{path}: has {len(labels)} labels but {mesh} has {n_faces} faces; "
            f"pair it with the mesh it was made for (one with {len(labels)} faces, "
            "loaded without merging vertices or reordering faces)"
        )
    return labels


def seg_text(labels: np.ndarray) -> str:
    """Labels in the Princeton benchmark's ``.seg`` format: one integer per line.

    The text :func:`write_seg` writes; ``labels`` are not checked here.
    """
    values = np.asarray(labels).astype(np.int64, copy=False).reshape(-1)
    if values.size == 0:
        return ""
    # each distinct label is formatted once, as a row of bytes padded with zeros;
    # the text is the rows of the faces' labels with the padding left out
    ids, inverse = distinct(values)
    table = [f"{v}\n".encode() for v in ids.tolist()]
    width = max(len(line) for line in table)
    chars = np.zeros((len(table), width), dtype=np.uint8)
    for row, line in enumerate(table):
        chars[row, : len(line)] = np.frombuffer(line, dtype=np.uint8)
    rows = chars[inverse]
    if all(len(line) == width for line in table):
        return rows.tobytes().decode("ascii")
    return rows[rows != 0].tobytes().decode("ascii")


def write_seg(path: str | os.PathLike[str], labels: np.ndarray) -> None:
    """Write ``labels`` as a ``.seg`` file (one label per line), atomically.

    Parameters
    ----------
    path : path-like
        Destination; its directory must exist.
    labels : (n,) int
        Non-negative integer label of each face.

    Raises
    ------
    SegFileError
        ``labels`` is not a non-empty 1-D array of non-negative integers.
    """
    values = as_labels(labels, str(path))
    if len(values) == 0:
        raise SegFileError(f"{path}: labels must be non-empty (one per face)")
    if values.min() < 0:
        face = int(np.flatnonzero(values < 0)[0])
        raise SegFileError(f"{path}: label of face {face} is {values[face]}; labels must be >= 0")
    with atomic_open(path, "w") as handle:
        handle.write(seg_text(values))
