"""Reading STL files, binary and ASCII, with the true reason when one cannot be read.

Facet *i* of the file is triangle *i* of the mesh, and its three corners are
vertices ``3i``, ``3i + 1`` and ``3i + 2`` (STL shares no vertices; the caller
welds them). The facet normals of the file are not used: meshseg computes
normals from the corners.

Which kind a file is does not depend on its first word alone, since many
binary STL files begin their 80-byte header with ``solid`` too:

- a file of exactly ``84 + 50 * n`` bytes, ``n`` being the count in its header
  (bytes 80-83), is binary, unless it starts with ``solid`` and holds no NUL
  byte (text, then; a binary file is tried if the text holds no facet);
- otherwise a file that starts with ``solid`` is ASCII, unless it holds NUL
  bytes and no ASCII facet (a binary file whose header count is wrong);
- anything else is a binary STL whose header count does not match its size,
  or, for text, not an STL file at all.

What is read although the file is not quite right is recorded, one sentence
per repair, as a list of str in ``mesh.metadata[READ_REPAIRS_KEY]`` (the key
is absent when nothing was repaired):

- a binary file holding more whole facets than its header says (writers that
  stream facets often leave the count at 0): every whole facet is read;
- an ASCII file whose last ``endsolid`` line is missing: the complete facets
  are read.

Everything else is a :class:`~meshseg.errors.MeshError` of one line naming the
file, what is wrong and what to do. No optional module is imported, so a
missing one is never the reason shown.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import trimesh

from meshseg.errors import MeshError

#: ``mesh.metadata`` key of the repairs made while reading (a list of str)
READ_REPAIRS_KEY = "meshseg_read_repairs"

#: bytes of a binary STL's header (80 free bytes and the uint32 facet count)
HEADER_BYTES = 84
#: bytes of one binary facet: normal and three corners (12 float32), 2 attribute bytes
FACET_BYTES = 50
_BINARY_FACET = np.dtype([("normal", "<f4", (3,)), ("corners", "<f4", (3, 3)), ("attr", "<u2")])

# One complete ASCII facet (in lower case). The three groups are its corners'
# coordinates; any whitespace may separate the tokens. The normal is optional.
_FACET = re.compile(
    rb"\bfacet(?:\s+normal\s+\S+\s+\S+\s+\S+)?\s+outer\s+loop"
    rb"\s+vertex\s+(\S+\s+\S+\s+\S+)"
    rb"\s+vertex\s+(\S+\s+\S+\s+\S+)"
    rb"\s+vertex\s+(\S+\s+\S+\s+\S+)"
    rb"\s+endloop\s+endfacet\b"
)
_BOM = b"\xef\xbb\xbf"
#: corners parsed at once (bounds the memory of the tokens: about 40 MB)
_CHUNK = 300_000
# characters that may stand between facets besides solid/endsolid lines (a DOS end-of-file too)
_BLANK = b" \t\r\n\f\v\x00\x1a"


def read_stl(path: Path) -> trimesh.Trimesh:
    """Read a binary or ASCII STL file; facet *i* of the file is triangle *i*.

    Parameters
    ----------
    path : Path
        The file.

    Returns
    -------
    trimesh.Trimesh
        ``3n`` vertices (float64, not merged: corner *j* of facet *i* is vertex
        ``3i + j``) and faces ``[[0, 1, 2], [3, 4, 5], ...]``, made with
        ``process=False``. ``mesh.metadata[READ_REPAIRS_KEY]`` lists what was
        repaired, when anything was:

        - a binary file with more whole facets than its header's count: all of
          them are read ("the header says 300 facets, the file holds 320
          complete ones; read 320");
        - an ASCII file without its last ``endsolid`` line: its complete facets
          are read ("no endsolid line; read the 320 complete facets").

    Raises
    ------
    MeshError
        One line naming the file and what to do, when the file cannot be read,
        is empty, is no STL, holds no facet, or is damaged:

        - binary: shorter than its header; a size that is not a whole number
          of facets; fewer whole facets than the header's count (the file is
          truncated: facets are missing, so nothing is read). The message
          gives the header's count and what the size implies.
        - ASCII: a facet that is incomplete or malformed (its 1-based number
          and line; "the file ends inside it" when it is the last), text that
          belongs to no facet, a coordinate that is not a number.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise MeshError(
            f"cannot read {path}: {exc.strerror or exc}; check that it is a readable file"
        ) from None
    if not data:
        raise MeshError(f"{path}: the file is empty (0 bytes); export the mesh again")
    has_nul = b"\x00" in data
    starts_solid = data[:1024].removeprefix(_BOM).lstrip().lower().startswith(b"solid")
    count = int.from_bytes(data[80:HEADER_BYTES], "little") if len(data) >= HEADER_BYTES else None
    exact_binary = count is not None and HEADER_BYTES + FACET_BYTES * count == len(data)
    if starts_solid and not (exact_binary and has_nul):
        lower = data.lower()
        if _FACET.search(lower) or not (has_nul or exact_binary):
            return _read_ascii(path, data, lower)
    if not has_nul and not starts_solid and not exact_binary:
        raise MeshError(
            f"{path}: not an STL file: it does not start with 'solid' (ASCII STL), and its "
            f"{len(data)} bytes are not an 84-byte header and 50 bytes per facet (binary STL); "
            "check the file's format"
        )
    return _read_binary(path, data)


def _with_repairs(vertices: np.ndarray, repairs: list[str]) -> trimesh.Trimesh:
    """A mesh of unshared corners, facet *i* = triangle *i*, with the repairs recorded."""
    faces = np.arange(len(vertices), dtype=np.int64).reshape(-1, 3)
    mesh = trimesh.Trimesh(
        np.ascontiguousarray(vertices, dtype=np.float64), faces, process=False, validate=False
    )
    if repairs:
        mesh.metadata[READ_REPAIRS_KEY] = list(repairs)
    return mesh


# ---------------------------------------------------------------------------
# Binary


def _read_binary(path: Path, data: bytes) -> trimesh.Trimesh:
    """The facets of a binary STL (see :func:`read_stl` for what is read and refused)."""
    size = len(data)
    if size < HEADER_BYTES:
        raise MeshError(
            f"{path}: {size} bytes is too short for a binary STL (an 84-byte header, then 50 "
            "bytes per facet) and holds no ASCII STL facet; the file is truncated or no STL; "
            "export it again"
        )
    count = int.from_bytes(data[80:HEADER_BYTES], "little")
    whole, rest = divmod(size - HEADER_BYTES, FACET_BYTES)
    expected = HEADER_BYTES + FACET_BYTES * count
    repairs: list[str] = []
    if rest or whole < count:
        holds = f"{whole} whole facet{'' if whole == 1 else 's'}" + (
            f" and {rest} bytes more" if rest else ""
        )
        why = (
            "the file is truncated or damaged"
            if rest
            else "the file is truncated (facets are missing)"
        )
        raise MeshError(
            f"{path}: binary STL header says {count} facets ({expected} bytes), but the file "
            f"has {size} bytes: {holds}; {why}; export it again"
        )
    if whole > count:
        repairs.append(
            f"the header says {count} facets, the file holds {whole} complete ones; read {whole}"
        )
    if whole == 0:
        raise MeshError(f"{path}: the binary STL holds no facets; give a mesh with faces")
    facets = np.frombuffer(data, dtype=_BINARY_FACET, count=whole, offset=HEADER_BYTES)
    return _with_repairs(facets["corners"].reshape(-1, 3).astype(np.float64), repairs)


# ---------------------------------------------------------------------------
# ASCII

#: the words of a facet: junk starting with one of them (or a piece of one) is a broken facet
_FACET_WORDS = (b"facet", b"normal", b"outer", b"loop", b"vertex", b"endloop", b"endfacet")


def _line_of(data: bytes, offset: int) -> int:
    """1-based line number of byte ``offset``."""
    return data.count(b"\n", 0, offset) + 1


def _snippet(data: bytes, offset: int) -> str:
    """The line at ``offset`` from there on, for a message (at most 60 characters)."""
    end = data.find(b"\n", offset)
    text = data[offset : end if end >= 0 else len(data)].strip()
    return text.decode("utf-8", "replace")[:60]


def _nth_facet(lower: bytes, index: int) -> re.Match[bytes]:
    """Complete facet ``index`` (0-based) of the text (only for messages: it scans up to it)."""
    for number, match in enumerate(_FACET.finditer(lower)):
        if number == index:
            return match
    raise AssertionError(f"the text has no complete facet {index}")  # pragma: no cover


def _check_gap(path: Path, data: bytes, lower: bytes, gap: bytes, index: int, last: bool) -> None:
    """Check the text before complete facet ``index`` (0-based), or after the last one.

    Only blank lines and ``solid`` / ``endsolid`` lines may stand there.
    Anything else is facet ``index + 1`` (1-based) broken: incomplete (the
    file ends inside it) or malformed; or text that belongs to no facet.
    """
    position = 0
    for line in gap.split(b"\n"):
        stripped = line.strip(_BLANK)
        if index == 0 and position == 0:
            stripped = stripped.removeprefix(_BOM)  # a UTF-8 byte-order mark before 'solid'
        word = stripped.split()[0] if stripped else b""
        if word and word not in (b"solid", b"endsolid"):
            begin = 0 if index == 0 else _nth_facet(lower, index - 1).end()
            start = begin + position + len(line) - len(line.lstrip(_BLANK))
            where = f"line {_line_of(data, start)}"
            after = f"after facet {index}" if index else "before the first facet"
            if not any(w.startswith(word) or word.startswith(w) for w in _FACET_WORDS):
                raise MeshError(
                    f"{path}: {where} belongs to no facet ({after}): "
                    f"{_snippet(data, start)!r}; an ASCII STL holds only solid, facet ... "
                    "endfacet and endsolid lines; repair the file or export it again"
                )
            if last and b"endsolid" not in gap[position:]:
                before = (
                    f" (the {index} facet{'s' if index > 1 else ''} before it "
                    f"{'are' if index > 1 else 'is'} complete)"
                    if index
                    else ""
                )
                raise MeshError(
                    f"{path}: facet {index + 1} ({where}) is incomplete: the file ends inside "
                    f"it, so it is truncated{before}; export it again"
                )
            raise MeshError(
                f"{path}: facet {index + 1} ({where}) is incomplete or malformed: "
                f"{_snippet(data, start)!r} (a facet is 'facet normal x y z', 'outer loop', three "
                "'vertex x y z' lines, 'endloop', 'endfacet'); repair the file or export it again"
            )
        position += len(line) + 1


def _ends_with_endsolid(gap: bytes) -> bool:
    """Whether the text after the last facet has an ``endsolid`` line after any ``solid`` one."""
    words = [line.strip(_BLANK).split()[0] for line in gap.split(b"\n") if line.strip(_BLANK)]
    return bool(words) and words[-1] == b"endsolid"


def _coordinates(path: Path, data: bytes, lower: bytes, corners: list[bytes]) -> np.ndarray:
    """(3n, 3) float64 from the corners' coordinate texts (3 per facet), naming a bad number."""
    out = np.empty((len(corners), 3), dtype=np.float64)
    try:
        for first in range(0, len(corners), _CHUNK):  # in chunks: a few tokens in memory at once
            chunk = corners[first : first + _CHUNK]
            out[first : first + len(chunk)] = np.array(
                b" ".join(chunk).split(), dtype=np.float64
            ).reshape(-1, 3)
        return out
    except ValueError:
        pass
    for position, corner in enumerate(corners):
        for token in corner.split():
            try:
                float(token)
            except ValueError:
                facet, corner_index = divmod(position, 3)
                start = _nth_facet(lower, facet).start(1 + corner_index)
                word = data[start : start + len(corner)].split()[corner.split().index(token)]
                raise MeshError(
                    f"{path}: facet {facet + 1} (line {_line_of(data, start)}): "
                    f"{word.decode('utf-8', 'replace')[:30]!r} is not a number; repair the file "
                    "or export it again"
                ) from None
    raise AssertionError("a coordinate failed to parse, but each is a number")  # pragma: no cover


def _read_ascii(path: Path, data: bytes, lower: bytes) -> trimesh.Trimesh:
    """The facets of an ASCII STL (see :func:`read_stl` for what is read and refused)."""
    parts = _FACET.split(lower)  # text before facet 0, its 3 corners, text before facet 1, ...
    gaps = parts[0::4]
    del parts[0::4]
    n = len(parts) // 3
    for index, gap in enumerate(gaps):
        if gap and not gap.isspace():
            _check_gap(path, data, lower, gap, index, last=index == n)
    if n == 0:
        raise MeshError(f"{path}: the ASCII STL holds no facets; give a mesh with faces")
    repairs = (
        [] if _ends_with_endsolid(gaps[-1]) else [f"no endsolid line; read the {n} complete facets"]
    )
    return _with_repairs(_coordinates(path, data, lower, parts), repairs)
