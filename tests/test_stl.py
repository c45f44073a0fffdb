"""meshseg's own STL reader: facet i is triangle i, and a damaged file gets its true reason.

Every file is built byte by byte here: ASCII and binary, a binary one whose
header starts with ``solid``, and the damaged ones users meet (a missing
``endsolid``, a wrong header count, a truncated or malformed facet, an empty
file). Each test pins the faces' order or the exact words of the message.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
import trimesh

from meshseg.errors import MeshError
from meshseg.io.stl import READ_REPAIRS_KEY, read_stl


def corners(n: int) -> np.ndarray:
    """(n, 3, 3) corners whose facet i is marked by x = i (exact in float32 and in text)."""
    base = np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.5]])
    out = np.repeat(base[None], n, axis=0)
    out[:, :, 0] = np.arange(n)[:, None] + np.array([0.0, 0.25, 0.5])
    return out


def facet_text(tri: np.ndarray, newline: str = "\n") -> str:
    rows = [" facet normal 0 0 1", "  outer loop"]
    rows += [f"   vertex {x:.6g} {y:.6g} {z:.6g}" for x, y, z in tri]
    rows += ["  endloop", " endfacet"]
    return newline.join(rows) + newline


def ascii_stl(tris: np.ndarray, *, end: bool = True, newline: str = "\n") -> bytes:
    """An ASCII STL: line 1 is ``solid``; facet i (0-based) starts on line 2 + 7 i."""
    text = "solid part" + newline + "".join(facet_text(t, newline) for t in tris)
    return (text + ("endsolid part" + newline if end else "")).encode()


def binary_stl(tris: np.ndarray, *, header: bytes = b"meshseg test", count: int | None = None):
    """A binary STL; ``count`` overrides the facet count written in the header."""
    records = np.zeros(
        len(tris), dtype=[("normal", "<f4", (3,)), ("corners", "<f4", (3, 3)), ("attr", "<u2")]
    )
    records["corners"] = tris
    records["normal"] = [0.0, 0.0, 1.0]
    head = header.ljust(80, b"\0")[:80] + struct.pack("<I", len(tris) if count is None else count)
    return head + records.tobytes()


def write(tmp_path: Path, data: bytes, name: str = "part.stl") -> Path:
    path = tmp_path / name
    path.write_bytes(data)
    return path


def assert_facets_in_order(mesh: trimesh.Trimesh, tris: np.ndarray) -> None:
    """Triangle i of the mesh is facet i of the file, corner for corner."""
    assert mesh.faces.tolist() == np.arange(3 * len(tris)).reshape(-1, 3).tolist()
    np.testing.assert_array_equal(mesh.vertices[mesh.faces], tris)
    assert mesh.vertices.dtype == np.float64


def refused(path: Path) -> str:
    with pytest.raises(MeshError) as info:
        read_stl(path)
    message = str(info.value)
    assert "\n" not in message and message.startswith(f"{path}: ")
    assert "charset" not in message and "Module" not in message
    return message


def test_ascii_facets_in_file_order(tmp_path: Path) -> None:
    tris = corners(320)
    mesh = read_stl(write(tmp_path, ascii_stl(tris)))
    assert_facets_in_order(mesh, tris)
    assert READ_REPAIRS_KEY not in mesh.metadata


def test_ascii_upper_case_crlf_byte_order_mark_and_several_solids(tmp_path: Path) -> None:
    tris = corners(12)
    first = b"\xef\xbb\xbf" + ascii_stl(tris[:5], newline="\r\n").upper()
    second = ascii_stl(tris[5:], newline="\r\n")
    mesh = read_stl(write(tmp_path, first + second))
    assert_facets_in_order(mesh, tris)
    assert READ_REPAIRS_KEY not in mesh.metadata


def test_binary_facets_in_file_order(tmp_path: Path) -> None:
    tris = corners(320)
    mesh = read_stl(write(tmp_path, binary_stl(tris)))
    assert_facets_in_order(mesh, tris)
    assert READ_REPAIRS_KEY not in mesh.metadata


def test_binary_whose_header_starts_with_solid(tmp_path: Path) -> None:
    tris = corners(40)
    data = binary_stl(tris, header=b"solid exported by a CAD program")
    assert data.startswith(b"solid")
    mesh = read_stl(write(tmp_path, data))
    assert_facets_in_order(mesh, tris)


@pytest.mark.parametrize("kind", ["stl", "stl_ascii"])
def test_same_triangles_as_trimesh_on_a_valid_file(tmp_path: Path, kind: str) -> None:
    sphere = trimesh.creation.icosphere(2)
    exported = sphere.export(file_type=kind)
    path = write(tmp_path, exported if isinstance(exported, bytes) else exported.encode())
    ours = read_stl(path)
    theirs = trimesh.load(path, process=False)
    assert len(ours.faces) == len(theirs.faces) == 320
    np.testing.assert_array_equal(ours.triangles, theirs.triangles)


def test_ascii_without_endsolid_is_read_and_the_repair_said(tmp_path: Path) -> None:
    tris = corners(320)
    mesh = read_stl(write(tmp_path, ascii_stl(tris, end=False)))
    assert_facets_in_order(mesh, tris)
    assert mesh.metadata[READ_REPAIRS_KEY] == ["no endsolid line; read the 320 complete facets"]


def test_ascii_truncated_inside_the_last_facet(tmp_path: Path) -> None:
    data = ascii_stl(corners(320), end=False)
    cut = data[: data.rindex(b"vertex")]  # the file ends inside the last facet's third corner
    message = refused(write(tmp_path, cut))
    line = 2 + 7 * 319
    assert message.endswith(
        f"facet 320 (line {line}) is incomplete: the file ends inside it, so it is truncated "
        "(the 319 facets before it are complete); export it again"
    )


def test_ascii_malformed_facet_in_the_middle(tmp_path: Path) -> None:
    tris = corners(10)
    text = ascii_stl(tris).decode()
    fourth = facet_text(tris[3])
    broken = fourth.replace("  endloop\n", "")
    message = refused(write(tmp_path, text.replace(fourth, broken).encode()))
    assert f"facet 4 (line {2 + 7 * 3}) is incomplete or malformed: 'facet normal 0 0 1'" in message
    assert message.endswith("repair the file or export it again")


def test_ascii_coordinate_that_is_no_number(tmp_path: Path) -> None:
    text = ascii_stl(corners(10)).decode()
    lines = text.splitlines(keepends=True)
    row = 2 + 7 * 6 + 3  # facet 7's second vertex line (1-based)
    lines[row - 1] = "   vertex 6.25 1x5 0\n"
    message = refused(write(tmp_path, "".join(lines).encode()))
    assert message == f"{tmp_path / 'part.stl'}: facet 7 (line {row}): '1x5' is not a number; " + (
        "repair the file or export it again"
    )


def test_ascii_text_between_facets(tmp_path: Path) -> None:
    text = ascii_stl(corners(3)).decode()
    lines = text.splitlines(keepends=True)
    lines.insert(1 + 7, "color 1 0 0\n")  # after facet 1 (lines 2-8), before facet 2
    message = refused(write(tmp_path, "".join(lines).encode()))
    assert "line 9 belongs to no facet (after facet 1): 'color 1 0 0'" in message


def test_binary_header_count_smaller_than_the_facets_reads_them_all(tmp_path: Path) -> None:
    tris = corners(320)
    mesh = read_stl(write(tmp_path, binary_stl(tris, count=300)))
    assert_facets_in_order(mesh, tris)
    assert mesh.metadata[READ_REPAIRS_KEY] == [
        "the header says 300 facets, the file holds 320 complete ones; read 320"
    ]


def test_binary_header_count_zero_as_streaming_writers_leave_it(tmp_path: Path) -> None:
    tris = corners(7)
    mesh = read_stl(write(tmp_path, binary_stl(tris, count=0)))
    assert_facets_in_order(mesh, tris)
    assert mesh.metadata[READ_REPAIRS_KEY] == [
        "the header says 0 facets, the file holds 7 complete ones; read 7"
    ]


def test_binary_header_count_larger_than_the_facets_is_refused(tmp_path: Path) -> None:
    message = refused(write(tmp_path, binary_stl(corners(320), count=330)))
    assert message.endswith(
        "binary STL header says 330 facets (16584 bytes), but the file has 16084 bytes: "
        "320 whole facets; the file is truncated (facets are missing); export it again"
    )


@pytest.mark.parametrize("header", [b"binary", b"solid but binary"])
def test_binary_size_that_is_no_whole_number_of_facets(tmp_path: Path, header: bytes) -> None:
    data = binary_stl(corners(320), header=header)[:-7]
    message = refused(write(tmp_path, data))
    assert message.endswith(
        "binary STL header says 320 facets (16084 bytes), but the file has 16077 bytes: "
        "319 whole facets and 43 bytes more; the file is truncated or damaged; export it again"
    )


def test_empty_file(tmp_path: Path) -> None:
    assert refused(write(tmp_path, b"")).endswith(
        "the file is empty (0 bytes); export the mesh again"
    )


def test_no_facets(tmp_path: Path) -> None:
    assert refused(write(tmp_path, b"solid nothing\nendsolid nothing\n")).endswith(
        "the ASCII STL holds no facets; give a mesh with faces"
    )
    assert refused(write(tmp_path, binary_stl(corners(0)), "b.stl")).endswith(
        "the binary STL holds no facets; give a mesh with faces"
    )


def test_short_binary_and_text_that_is_no_stl(tmp_path: Path) -> None:
    assert "40 bytes is too short for a binary STL" in refused(write(tmp_path, b"\0" * 40))
    message = refused(write(tmp_path, b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n" * 10, "obj.stl"))
    assert "not an STL file: it does not start with 'solid' (ASCII STL)" in message
