"""The OFF reader's one-pass path for plain triangle files reads exactly what the line reader reads.

``read_off`` first tries :func:`meshseg.io.readers._plain_triangle_off` (every number parsed
at once); any file it does not take falls back to the line-by-line reader. Each case below
is read both ways (the one-pass path switched off with monkeypatch) and must give the same
mesh, or the same error naming the same line.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from meshseg.errors import MeshError
from meshseg.io import readers


def off_text(mesh: trimesh.Trimesh) -> str:
    """A plain OFF: header, counts, one vertex per line, ``3 i j k`` per face."""
    lines = ["OFF", f"{len(mesh.vertices)} {len(mesh.faces)} 0"]
    lines += [f"{x!r} {y!r} {z!r}" for x, y, z in mesh.vertices.tolist()]
    lines += [f"3 {a} {b} {c}" for a, b, c in mesh.faces.tolist()]
    return "\n".join(lines) + "\n"


def read_both(path: Path, monkeypatch: pytest.MonkeyPatch):
    """(mesh or error text) from read_off as is, then with the one-pass path off."""
    out = []
    for fast in (True, False):
        with monkeypatch.context() as m:
            if not fast:
                m.setattr(readers, "_plain_triangle_off", lambda text: None)
            try:
                out.append(readers.read_off(path))
            except MeshError as exc:
                out.append(str(exc))
    return out


def same(a, b) -> bool:
    if isinstance(a, str) or isinstance(b, str):
        return a == b
    return (
        np.array_equal(a.vertices, b.vertices)
        and np.array_equal(a.faces, b.faces)
        and a.metadata.keys() == b.metadata.keys()
    )


@pytest.fixture
def sphere() -> trimesh.Trimesh:
    return trimesh.creation.icosphere(subdivisions=2)


def test_a_plain_triangle_off_takes_the_one_pass_path_and_reads_the_same(
    tmp_path: Path, sphere: trimesh.Trimesh, monkeypatch: pytest.MonkeyPatch
) -> None:
    text = off_text(sphere)
    parsed = readers._plain_triangle_off(text)
    assert parsed is not None
    assert np.array_equal(parsed[0], sphere.vertices)
    assert np.array_equal(parsed[1], sphere.faces)
    path = tmp_path / "sphere.off"
    path.write_text(text)
    fast, slow = read_both(path, monkeypatch)
    assert not isinstance(fast, str) and same(fast, slow)
    assert len(fast.faces) == len(sphere.faces)


def _variants(text: str) -> dict[str, str]:
    """The plain file changed in one way each, by name."""
    lines = text.splitlines()
    vertex, face = 2, len(lines) - 1
    n_vertices, n_faces = (int(x) for x in lines[1].split()[:2])

    def last_face(row: str) -> str:
        return "\n".join([*lines[:face], row]) + "\n"

    shifted = list(lines)  # the same count of numbers, one line off
    shifted[vertex] += " 1.0"
    shifted[face] = " ".join(shifted[face].split()[:-1])
    return {
        "crlf line ends": text.replace("\n", "\r\n"),
        "a blank line among the vertices": "\n".join([*lines[:5], "", *lines[5:]]) + "\n",
        "no newline at the end": text.rstrip("\n"),
        "a comment": text.replace("OFF\n", "OFF\n# made by hand\n", 1),
        "a quad": last_face("4 0 1 2 3"),
        "a face with a colour": last_face(lines[face] + " 255 0 0"),
        "a fractional index": last_face("3 0 1 2.5"),
        "a word among the numbers": text.replace(lines[vertex], "0 0 zero", 1),
        "a vertex index out of range": last_face("3 0 1 99999"),
        "a negative index": last_face("3 0 -1 2"),
        "an infinite index": last_face("3 0 1 inf"),
        "an index beyond any integer": last_face("3 0 1 1e300"),
        "counts that promise one face more": text.replace(
            lines[1], f"{n_vertices} {n_faces + 1} 0", 1
        ),
        "one number moved from a face line to a vertex line": "\n".join(shifted) + "\n",
    }


@pytest.mark.parametrize("case", sorted(_variants("OFF\n1 1 0\n0 0 0\n3 0 0 0\n")))
def test_every_other_layout_reads_as_the_line_reader_reads_it(
    tmp_path: Path, sphere: trimesh.Trimesh, monkeypatch: pytest.MonkeyPatch, case: str
) -> None:
    text = _variants(off_text(sphere))[case]
    path = tmp_path / "case.off"
    path.write_bytes(text.encode("ascii"))
    fast, slow = read_both(path, monkeypatch)
    assert same(fast, slow), (fast, slow)
    refused = {
        "a word among the numbers": "(line 3) is not three numbers",
        "a fractional index": "is not 'm v1 .. vm'",
        "a negative index": "refers to a vertex that does not exist",
        "an infinite index": "is not 'm v1 .. vm'",
        "an index beyond any integer": "is not 'm v1 .. vm'",
        "a vertex index out of range": "face 319 refers to a vertex that does not exist",
        "counts that promise one face more": "the file is truncated or its counts are wrong",
        "one number moved from a face line to a vertex line": "face 319 (line 484) is not",
    }
    if case in refused:
        assert isinstance(fast, str) and refused[case] in fast, fast
    else:
        assert not isinstance(fast, str), fast


def test_the_one_pass_path_refuses_what_it_cannot_vouch_for(sphere: trimesh.Trimesh) -> None:
    variants = _variants(off_text(sphere))
    for case in (
        "a comment",
        "a quad",
        "a face with a colour",
        "a fractional index",
        "an infinite index",
        "an index beyond any integer",
        "a word among the numbers",
        "one number moved from a face line to a vertex line",
        "counts that promise one face more",
    ):
        assert readers._plain_triangle_off(variants[case]) is None, case
