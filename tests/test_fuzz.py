"""Fuzzing of the parsers meshseg runs on user files: ``.seg``, YAML configs, mesh files.

Every input must end in the parser's result or in a :class:`~meshseg.errors.MeshsegError`
with a usable message: never another exception, never a hang, never gigabytes of memory.
Each parse runs under a time limit (:data:`PARSE_SECONDS`, SIGALRM) and an address-space
limit (:data:`PARSE_MEMORY`, RLIMIT_AS, above what the process already maps), so a huge
count in a header (``OFF\\n999999999 1 0``) that makes a reader allocate shows up as a
``MemoryError`` instead of taking the machine.

Inputs start from valid files (seg labels, the shipped configs, small meshes in OFF, OBJ,
PLY and STL, ASCII and binary) and are mutated by hypothesis: bit flips, truncation,
deleted and repeated chunks, inserted garbage and hostile tokens, and numbers replaced by
huge, negative or non-finite ones. Hypothesis shrinks a failure to a minimal input.

The fuzz runs for a fixed time: ``MESHSEG_FUZZ_SECONDS`` split among the parsers (default
2, a quick local run: at least one round a parser, more on a fast machine;
``.ci/run`` sets 20), in rounds of :data:`ROUND_EXAMPLES` inputs; round ``r`` always draws
the same inputs (``@seed(r)``), so a faster machine, or a longer budget, only runs more
rounds. Hostile inputs that must always be tried are plain parametrized tests below.
"""

from __future__ import annotations

import contextlib
import inspect
import os
import re
import resource
import shutil
import signal
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

from meshseg.errors import ConfigError, MeshError, MeshsegError, PluginError, SegFileError
from meshseg.io.meshes import load_mesh
from meshseg.io.segfile import read_seg
from meshseg.mesh.check import check_mesh as check_faces
from meshseg.mesh.polygons import file_faces
from meshseg.pipeline.config import PipelineSpec, config_from_data, load_config
from meshseg.pipeline.registry import Registry
from meshseg.pipeline.yaml_reader import load_yaml

from mesh_files import write_glb_nodes, write_obj_relative, write_off, write_ply

#: Total fuzz time in seconds, shared by the parsers in the proportions of SHARES.
BUDGET = float(os.environ.get("MESHSEG_FUZZ_SECONDS", "2"))
SHARES = {"seg": 0.2, "config": 0.2, "config-data": 0.1, "mesh": 0.4, "mesh-scale": 0.1}
ROUND_EXAMPLES = 60
#: Longest one parse of a fuzz input (a few kilobytes) may take.
PARSE_SECONDS = 10.0
#: Address space one parse may add to the process.
PARSE_MEMORY = 1 << 30

_INT64_MAX = np.iinfo(np.int64).max


# ---------------------------------------------------------------------------
# limits


class ParseHang(BaseException):
    """A parse ran past PARSE_SECONDS."""


def _mapped_bytes() -> int:
    with open("/proc/self/statm") as handle:
        return int(handle.read().split()[0]) * resource.getpagesize()


@contextlib.contextmanager
def bounded(seconds: float = PARSE_SECONDS, memory: int = PARSE_MEMORY):
    """Run the block with a time limit and at most ``memory`` more address space."""

    def alarm(signum, frame):
        raise ParseHang(f"parse took more than {seconds} s")

    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    limit = _mapped_bytes() + memory
    if hard != resource.RLIM_INFINITY:
        limit = min(limit, hard)
    previous = signal.signal(signal.SIGALRM, alarm)
    resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))
        signal.signal(signal.SIGALRM, previous)


def check_message(exc: MeshsegError) -> None:
    """A user error's message: not empty, one line, and no sign of an allocation failure."""
    message = str(exc)
    assert message.strip(), f"{type(exc).__name__} with an empty message"
    if isinstance(exc, ConfigError):
        lines = [str(problem) for problem in exc.problems]  # one line per problem
    else:
        lines = [message]
    for line in lines:
        assert "\n" not in line and "\r" not in line, f"message is not one line: {line!r}"
    assert "MemoryError" not in message, f"the parser ran out of memory: {message}"


# ---------------------------------------------------------------------------
# mutations


HOSTILE = [
    b"999999999",
    b"2147483648",
    b"4294967295",
    b"18446744073709551617",
    b"99999999999999999999999",
    b"-1",
    b"-2147483649",
    b"0",
    b"nan",
    b"-inf",
    b"1e999",
    b"0x10",
    b"\x00",
    b"\xff\xfe",
    b"\xef\xbb\xbf",
    b"\r",
    b"\r\n",
    b"\n\n",
    b"\x0c",
    b"\x0b",
    b"\x1c",
    b" ",
    b"\t",
    b"#",
    b"\xc3\xa9",
    b"OFF\n999999999 1 0\n",
    b"3 0 1 -1\n",
    b"f 1 2 999999\n",
    b"f -1 -2 -3\n",
    b"v nan nan nan\n",
    b"element vertex 999999999\n",
    b"element face 4294967295\n",
    b"property list uint int vertex_indices\n",
    b"facet normal 0 0 0\n",
    b"endsolid\n",
    b"&a [*a]",
    b"*a",
    b"? [a, b]\n: 1\n",
    b"!!python/object:os.system",
    b"{{{{{{{{",
    b"[[[[[[[[",
    b": : :",
    b"- - -",
    b"stages: 7\n",
    b"k: -3\n",
]
_NUMBER = re.compile(rb"-?[0-9]+(?:\.[0-9]+)?(?:[eE][-+]?[0-9]+)?")


def mutate(data: bytes, steps: list[tuple]) -> bytes:
    """Apply mutation steps drawn by :data:`mutations` to ``data``."""
    buf = bytearray(data)
    for step in steps:
        kind, a, b = step
        n = len(buf)
        if kind == "flip" and n:
            buf[a % n] ^= 1 << (b % 8)
        elif kind == "truncate":
            del buf[a % (n + 1) :]
        elif kind == "delete" and n:
            start = a % n
            del buf[start : start + 1 + b % 64]
        elif kind == "repeat" and n:
            start = a % n
            chunk = bytes(buf[start : start + 1 + b % 64])
            buf[start:start] = chunk * (1 + b % 3)
        elif kind == "insert":
            buf[a % (n + 1) : a % (n + 1)] = b
        elif kind == "number":
            found = list(_NUMBER.finditer(bytes(buf)))
            if found:
                match = found[a % len(found)]
                buf[match.start() : match.end()] = b
    return bytes(buf)


_position = st.integers(0, 1 << 16)
_garbage = st.sampled_from(HOSTILE) | st.binary(min_size=1, max_size=12)
_step = st.one_of(
    st.tuples(st.sampled_from(["flip", "truncate", "delete", "repeat"]), _position, _position),
    st.tuples(st.just("insert"), _position, _garbage),
    st.tuples(st.just("number"), _position, st.sampled_from(HOSTILE[:12])),
)
mutations = st.lists(_step, min_size=1, max_size=4)


def fuzz(share: str, **strategies):
    """Decorator: run the property in seeded rounds of hypothesis examples for its share
    of :data:`BUDGET` (at least one round)."""

    def decorate(prop):
        def test(*args, **kwargs):
            stop = time.monotonic() + BUDGET * SHARES[share]
            rounds = 0
            while rounds == 0 or time.monotonic() < stop:
                runner = seed(rounds)(
                    settings(
                        max_examples=ROUND_EXAMPLES,
                        deadline=None,
                        database=None,
                        print_blob=True,
                        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
                    )(given(**strategies)(lambda **drawn: prop(*args, **kwargs, **drawn)))
                )
                runner()
                rounds += 1

        # pytest passes the fixtures the property names besides the drawn values
        fixtures = [
            p for name, p in inspect.signature(prop).parameters.items() if name not in strategies
        ]
        test.__signature__ = inspect.Signature(fixtures)
        test.__name__ = prop.__name__
        test.__doc__ = prop.__doc__
        return test

    return decorate


# ---------------------------------------------------------------------------
# .seg files


def reference_seg(data: bytes, n_faces: int | None) -> np.ndarray | None:
    """The labels a .seg file holds, or None when it must be refused.

    Lines end at ``\\n``, ``\\r\\n`` or ``\\r``; blank lines at the end are ignored; every
    other line holds one integer in 0..2**63-1, surrounded by whitespace or not.
    """
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError:
        return None
    lines = re.split(r"\r\n|\r|\n", text)
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        return None
    values = []
    for line in lines:
        token = line.strip()
        if not re.fullmatch(r"[+-]?[0-9]+", token, re.ASCII):
            return None
        value = int(token)
        if value < 0 or value > _INT64_MAX:
            return None
        values.append(value)
    if n_faces is not None and len(values) != n_faces:
        return None
    return np.array(values, dtype=np.int64)


def check_seg(path: Path, data: bytes, n_faces: int | None) -> None:
    path.write_bytes(data)
    expected = reference_seg(data, n_faces)
    try:
        with bounded():
            labels = read_seg(path, n_faces)
    except SegFileError as exc:
        check_message(exc)
        assert expected is None, f"refused a valid .seg file ({len(expected)} labels): {exc}"
        return
    assert expected is not None, f"read {len(labels)} labels from a file it must refuse"
    assert labels.dtype == np.int64 and labels.ndim == 1
    assert np.array_equal(labels, expected), "labels differ from the file's lines"


SEG_SEEDS = [
    b"0\n1\n2\n",
    b"0\n0\n1\n1\n2\n",
    b"3\r\n1\r\n4\r\n1\r\n5\r\n",
    b"12\n7\n\n\n",
    b" 1\n+2\n3 \n",
    b"".join(f"{i % 7}\n".encode() for i in range(60)),
    b"9223372036854775807\n0\n",
]


@fuzz(
    "seg",
    base=st.sampled_from(SEG_SEEDS),
    steps=mutations,
    n_faces=st.none() | st.integers(0, 70),
)
def test_fuzz_seg_reader(tmp_path, base, steps, n_faces):
    """read_seg on mutated .seg files: the file's labels, or a SegFileError."""
    check_seg(tmp_path / "fuzz.seg", mutate(base, steps), n_faces)


@pytest.mark.parametrize(
    "data",
    [
        b"",
        b"\n\n",
        b"1\n\n2\n",
        b"\n1\n",
        b"1\x0c2\n",  # a form feed is not a line break
        b"1\x0b2\n",
        b"1\x1c2\n",
        b"1\r2\n",
        b"-0\n",
        b"-1\n",
        b"9223372036854775808\n",
        b"99999999999999999999999999999\n",
        b"1e3\n",
        b"0x10\n",
        b"1_000\n",
        b"\xef\xbb\xbf1\n",
        b"\x00\n",
        b"\xc3\xa9\n",
        b"\xd9\xa3\n",  # an Arabic-Indic digit (int() would take it)
        b"1\n" * 5 + b"\n" + b"1\n",
    ],
)
def test_seg_reader_edge_cases(tmp_path, data):
    check_seg(tmp_path / "case.seg", data, None)


def test_seg_lines_end_only_at_line_breaks(tmp_path):
    """A form feed or vertical tab is whitespace in a line, not a line break (found by fuzzing:
    str.splitlines() broke lines there and shifted every later label)."""
    path = tmp_path / "ff.seg"
    path.write_bytes(b"1\x0c2\n3\n")
    with pytest.raises(SegFileError, match=r"ff\.seg:1: '1\\x0c2' is not an integer"):
        read_seg(path)
    path.write_bytes(b"\x0c0\n1\x0b\r\n2\r3\n\n")
    assert read_seg(path, 4).tolist() == [0, 1, 2, 3]


# ---------------------------------------------------------------------------
# configs


class NoCodeRegistry(Registry):
    """The installed stages, but no ``module:Class`` reference is ever imported."""

    def get(self, name, *args, **kwargs):
        if ":" in str(name):
            raise PluginError(f"fuzz: {name!r} is not imported")
        return super().get(name, *args, **kwargs)


_REGISTRY = NoCodeRegistry()
CONFIG_DIR = Path(__file__).resolve().parents[1] / "configs"
CONFIG_SEEDS = [p.read_bytes() for p in sorted(CONFIG_DIR.glob("*.yaml"))] + [
    b"seed: 1\nstages: [distance, affinity, embed, seed, kmeans]\n",
    b"stages:\n  - distance: {eta: 0.2}\n  - affinity\n  - embed: {k: 4}\n  - seed\n  - kmeans\n",
    b"a: &x [1, 2]\nb: *x\nstages: [distance, affinity, {embed: {k: 3}}, seed, kmeans]\n",
]


def check_config_outcome(call) -> None:
    try:
        with bounded():
            spec = call()
    except MeshsegError as exc:
        check_message(exc)
        return
    assert isinstance(spec, PipelineSpec)
    assert spec.stages, "a config without stages was accepted"


@fuzz("config", base=st.sampled_from(CONFIG_SEEDS), steps=mutations)
def test_fuzz_config_loader(tmp_path, base, steps):
    """load_config on mutated YAML files: a checked spec, or a ConfigError."""
    path = tmp_path / "fuzz.yaml"
    path.write_bytes(mutate(base, steps))
    check_config_outcome(lambda: load_config(path, registry=_REGISTRY))


_scalars = st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8)
_yaml_data = st.recursive(
    _scalars,
    lambda inner: (
        st.lists(inner, max_size=4)
        | st.dictionaries(
            st.sampled_from(["seed", "stages", "k", "embed", "eta"]), inner, max_size=3
        )
    ),
    max_leaves=12,
)


@fuzz("config-data", data=_yaml_data)
def test_fuzz_config_from_data(data):
    """config_from_data on random Python data: a checked spec, or a ConfigError."""
    check_config_outcome(lambda: config_from_data(data, registry=_REGISTRY))


_CONFIG_BUG: tuple = ()  # every hostile YAML below is now a one-line ConfigError


@pytest.mark.parametrize(
    "text",
    [
        pytest.param("a: &x [*x]\nstages: [distance]\n", id="self-alias", marks=_CONFIG_BUG),
        pytest.param("? [a, b]\n: 1\n", id="list-key", marks=_CONFIG_BUG),
        pytest.param("[" * 5000 + "]" * 5000, id="deep", marks=_CONFIG_BUG),
        pytest.param(
            "\n".join(
                [f"l0: &l0 [{', '.join(['x'] * 9)}]"]
                + [f"l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * 9)}]" for i in range(1, 9)]
                + ["stages: *l8"]
            ),
            id="billion-laughs",
            marks=_CONFIG_BUG,
        ),
        pytest.param("stages: !!python/object/apply:os.system [echo]\n", id="python-tag"),
        pytest.param("seed: !!binary aGVsbG8=\nstages: [distance]\n", id="binary"),
        pytest.param("seed: 2001-12-14\nstages: [distance]\n", id="date"),
        pytest.param("\ufeffstages: [distance]\n", id="bom"),
        pytest.param("stages: [\ud800]\n", id="surrogate", marks=_CONFIG_BUG),
        pytest.param("\x03seed: 0\nstages: [distance]\n", id="control-char", marks=_CONFIG_BUG),
    ],
)
def test_config_hostile_yaml(text):
    def call():
        data, marks = load_yaml(text, "<fuzz>")
        return config_from_data(data, marks, "<fuzz>", registry=_REGISTRY)

    check_config_outcome(call)


# ---------------------------------------------------------------------------
# mesh files


def _mesh_seeds() -> dict[str, list[bytes]]:
    sphere = trimesh.creation.icosphere(subdivisions=0)
    box = trimesh.creation.box()
    seeds: dict[str, list[bytes]] = {".off": [], ".obj": [], ".ply": [], ".stl": []}
    for mesh in (sphere, box):
        seeds[".off"].append(mesh.export(file_type="off").encode())
        seeds[".obj"].append(mesh.export(file_type="obj").encode())
        seeds[".ply"].append(mesh.export(file_type="ply", encoding="ascii"))
        seeds[".ply"].append(mesh.export(file_type="ply", encoding="binary"))
        seeds[".stl"].append(mesh.export(file_type="stl_ascii").encode())
        seeds[".stl"].append(mesh.export(file_type="stl"))
    # polygons of mixed sizes, read by meshseg's own OFF reader
    seeds[".off"].append(
        b"OFF\n6 5 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n0.5 0.5 1\n0.5 -0.5 0.5\n"
        b"4 0 1 2 3\n3 0 1 4\n3 1 2 4\n5 2 3 4 0 5\n3 3 0 4\n"
    )
    # the forms that used to reorder faces: relative OBJ indices, PLY of mixed polygon
    # sizes (ASCII and binary), a GLB of several nodes listed out of order
    vertices = np.array(
        [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 1], [0.5, -0.5, 0.5]]
    )
    polygons = [[0, 1, 2, 3], [0, 1, 4], [1, 2, 4], [2, 3, 4, 0, 5], [3, 0, 4]]
    folder = Path(tempfile.mkdtemp())
    try:
        write_obj_relative(folder / "a.obj", vertices, polygons)
        seeds[".obj"].append((folder / "a.obj").read_bytes())
        for binary in (False, True):
            write_ply(folder / "a.ply", vertices, polygons, binary=binary)
            seeds[".ply"].append((folder / "a.ply").read_bytes())
        write_glb_nodes(folder / "a.glb", [sphere, box, sphere], scene_order=[2, 0, 1])
        seeds[".glb"] = [(folder / "a.glb").read_bytes()]
    finally:
        shutil.rmtree(folder)
    return seeds


MESH_SEEDS = _mesh_seeds()
_mesh_seed = st.sampled_from(
    [(suffix, data) for suffix, items in MESH_SEEDS.items() for data in items]
)


def check_mesh(path: Path, data: bytes) -> None:
    path.write_bytes(data)
    try:
        with bounded():
            mesh = load_mesh(path)
    except MeshError as exc:
        check_message(exc)
        return
    assert isinstance(mesh, trimesh.Trimesh)
    faces, vertices = np.asarray(mesh.faces), np.asarray(mesh.vertices)
    assert faces.ndim == 2 and faces.shape[1] == 3 and len(faces) > 0
    assert faces.min() >= 0 and faces.max() < len(vertices)
    assert np.isfinite(vertices).all()
    face = file_faces(mesh)
    if face is not None:  # polygons: every file face has its triangles, in order
        assert face[0] == 0 and (np.diff(face) >= 0).all() and (np.diff(face) <= 1).all()


@fuzz("mesh", base=_mesh_seed, steps=mutations)
def test_fuzz_mesh_readers(tmp_path, base, steps):
    """load_mesh on mutated OFF, OBJ, PLY and STL files: a valid mesh, or a MeshError."""
    suffix, data = base
    check_mesh(tmp_path / f"fuzz{suffix}", mutate(data, steps))


_SCALE_SHAPES = {
    "sphere": trimesh.creation.icosphere(subdivisions=1),
    "box": trimesh.creation.box(),
    "torus": trimesh.creation.torus(1.0, 0.3, major_sections=12, minor_sections=6),
}


@fuzz(
    "mesh-scale",
    shape=st.sampled_from(sorted(_SCALE_SHAPES)),
    power=st.floats(-300.0, 300.0),
    suffix=st.sampled_from([".off", ".obj", ".ply"]),
)
def test_fuzz_mesh_scale(tmp_path, shape, power, suffix):
    """A mesh at a random scale 1e-300 .. 1e300 reads and checks as it does at scale 1."""
    mesh = _SCALE_SHAPES[shape]
    scaled = trimesh.Trimesh(mesh.vertices * 10.0**power, mesh.faces, process=False)
    path = tmp_path / f"scaled{suffix}"
    if suffix == ".ply":
        write_ply(path, scaled.vertices, scaled.faces.tolist(), binary=False)
    elif suffix == ".obj":
        write_obj_relative(path, scaled.vertices, scaled.faces.tolist())
    else:
        write_off(path, scaled.vertices, scaled.faces.tolist())
    with np.errstate(all="raise"), bounded():
        try:
            read = load_mesh(path)
        except MeshError as exc:  # only for coordinates float64 cannot span
            check_message(exc)
            assert "out of range" in str(exc)
            return
        checked = check_faces(read, str(path))
    assert len(read.faces) == len(mesh.faces) and len(read.vertices) == len(mesh.vertices)
    assert checked.report["repairs"] == [], checked.report["repairs"]
    assert 1.0 <= np.linalg.norm(np.ptp(checked.mesh.vertices, axis=0)) < 2.0


def _ply_header(fmt: str, vertices: int, faces: int, face_type: str = "uchar int") -> bytes:
    return (
        f"ply\nformat {fmt} 1.0\nelement vertex {vertices}\n"
        "property float x\nproperty float y\nproperty float z\n"
        f"element face {faces}\nproperty list {face_type} vertex_indices\nend_header\n"
    ).encode()


HOSTILE_MESHES = {
    "off-huge-vertex-count": (".off", b"OFF\n999999999 1 0\n0 0 0\n"),
    "off-huge-face-count": (".off", b"OFF\n3 999999999 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"),
    "off-huge-polygon": (".off", b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n999999999 0 1 2\n"),
    "off-negative-count": (".off", b"OFF\n-3 1 0\n0 0 0\n"),
    "off-negative-index": (".off", b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 -1\n"),
    "off-index-out-of-range": (".off", b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n"),
    "off-nan": (".off", b"OFF\n3 1 0\nnan 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"),
    "off-header-only": (".off", b"OFF\n"),
    "obj-negative-index": (".obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf -1 -2 -9\n"),
    "obj-index-out-of-range": (".obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 999999\n"),
    "obj-zero-index": (".obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n"),
    "obj-no-faces": (".obj", b"v 0 0 0\nv 1 0 0\n"),
    "ply-ascii-huge-count": (".ply", _ply_header("ascii", 999999999, 1) + b"0 0 0\n"),
    "ply-binary-huge-count": (
        ".ply",
        _ply_header("binary_little_endian", 999999999, 999999999) + b"\x00" * 64,
    ),
    "ply-binary-huge-list": (
        ".ply",
        _ply_header("binary_little_endian", 3, 1, "uint int")
        + np.zeros(9, "<f4").tobytes()
        + np.array([0xFFFFFFFF], "<u4").tobytes()
        + b"\x00" * 12,
    ),
    "ply-ascii-negative-index": (
        ".ply",
        _ply_header("ascii", 3, 1) + b"0 0 0\n1 0 0\n0 1 0\n3 0 1 -1\n",
    ),
    "stl-binary-huge-count": (".stl", b"\x00" * 80 + b"\xff\xff\xff\xff" + b"\x00" * 50),
    "stl-binary-truncated": (".stl", b"\x00" * 80 + b"\x02\x00\x00\x00" + b"\x00" * 60),
    "stl-ascii-unclosed": (".stl", b"solid x\nfacet normal 0 0 0\nouter loop\nvertex 0 0 0\n"),
    # found by test_fuzz_mesh_readers:
    "obj-short-vertex": (".obj", b"v 0 0 0\nv 1 0 0\nv 0.5\nf 1 2 3\n"),
    "off-polygon-huge-index": (
        ".off",
        b"OFF\n4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 99999999999999999999\n",
    ),
}
_MESH_BUGS: set[str] = set()


@pytest.mark.parametrize(
    "name",
    [
        pytest.param(
            name,
            marks=pytest.mark.xfail(strict=False, reason="issue 9: mesh_io.py crashes on it")
            if name in _MESH_BUGS
            else (),
        )
        for name in sorted(HOSTILE_MESHES)
    ],
)
def test_mesh_readers_on_hostile_files(tmp_path, name):
    suffix, data = HOSTILE_MESHES[name]
    check_mesh(tmp_path / f"hostile{suffix}", data)


def test_limits_catch_a_hang_and_an_allocation():
    with pytest.raises(ParseHang), bounded(seconds=0.2):
        while True:
            time.sleep(0.01)
    with pytest.raises(MemoryError), bounded(memory=64 << 20):
        np.ones(1 << 30, dtype=np.uint8)
    with bounded():  # the limits are lifted afterwards
        pass
    assert np.ones(1 << 28, dtype=np.uint8).sum() == 1 << 28
