"""Property-based tests: ``meshseg.segment`` on random, damaged small meshes.

Hypothesis draws a *recipe* (a few trimesh primitives side by side, the damage
done to them, the face order, a seed for which faces and vertices are hit), a
shipped config ("default", "paper" or "fixed-k"), ``k`` and the run's seed.
:func:`build` turns a recipe into ``(vertices, faces)``, so a falsifying
example printed by hypothesis is a complete reproducer::

    from tests.test_properties import Recipe, build
    vertices, faces, tags = build(Recipe(parts=(("icosphere", 1),), damage=(("dust", 1),)))
    meshseg.segment((vertices, faces), "fixed-k", k=3, seed=0)

What is checked is what docs/input.md and the API promise:

- a run ends in labels or in a :class:`~meshseg.errors.MeshsegError` with a one-line
  message, never in another exception;
- ``result.labels`` holds one int label per input face, numbered 0..k-1 in order of each
  segment's first face (``meshseg.pipeline.runner.Result``), every label used;
- with ``k`` given (``--k N``: "merges to exactly N"), exactly ``k`` segments when the mesh
  has at least ``k`` faces; ``fixed-k`` without ``k`` gives its ``merge.k`` (6);
- with a ``merge`` stage, every segment is connected within each connected component (merge
  only joins adjacent pieces);
- dust (tiny components), degenerate, zero-area and duplicate faces do not take a segment
  of their own when the main component has at least ``k`` faces.

The examples are fixed (``derandomize``), so CI tests the same meshes every run. Shrinking
is off in CI (a failure would re-run the pipeline hundreds of times); set
``MESHSEG_HYPOTHESIS_SHRINK=1`` to get a minimal falsifying example.
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import trimesh
from hypothesis import HealthCheck, Phase, given, note, settings
from hypothesis import strategies as st
from scipy.sparse import csgraph

import meshseg
from meshseg.errors import MeshsegError

# ---------------------------------------------------------------------------
# settings

_SHRINK = os.environ.get("MESHSEG_HYPOTHESIS_SHRINK") == "1"
_PHASES = (Phase.explicit, Phase.generate) + ((Phase.shrink,) if _SHRINK else ())


def examples(count: int) -> settings:
    """Hypothesis settings of one property: ``count`` fixed examples, no deadline."""
    return settings(
        max_examples=count,
        deadline=None,
        derandomize=True,
        database=None,
        phases=_PHASES,
        print_blob=False,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )


# ---------------------------------------------------------------------------
# recipes and meshes

#: Face tags of :func:`build`: a face of the primitives, untouched.
CORE = 0
#: A face added as junk: dust, degenerate, zero-area, or a copy of another face.
JUNK = 1
#: A face of the primitives that has a duplicate.
DUPLICATED = 2
#: A non-manifold fin: a real triangle on an edge that two other faces share.
FIN = 3

#: Primitive kinds and their size parameter (faces: icosphere 80/320, box 48/192,
#: capsule 72/128, cylinder 32/64/96, torus 256).
PRIMITIVES = {
    "icosphere": (1, 2),
    "box": (1, 2),
    "capsule": (6, 8),
    "cylinder": (8, 16, 24),
    "torus": (8,),
}

#: Damage operations and the range of their amount (percent of faces for drop).
DAMAGE = {
    "drop": (1, 30),  # remove faces: open boundaries, maybe pieces that fall apart
    "duplicate": (1, 5),  # copies of faces (some rotated or flipped)
    "degenerate": (1, 5),  # faces [a, a, b] on an edge of the mesh
    "collinear": (1, 5),  # zero-area faces [a, m, b], m on the edge a-b
    "flip": (1, 40),  # faces with reversed orientation
    "split": (1, 20),  # face corners moved to a fresh copy of their vertex
    "unreferenced": (1, 5),  # vertices no face uses
    "nonfinite": (1, 2),  # a coordinate set to nan, inf or -inf
    "dust": (1, 4),  # tiny components of 1-3 faces
    "fin": (1, 3),  # a triangle on an existing edge: a non-manifold edge
}
JUNK_DAMAGE = ("duplicate", "degenerate", "collinear", "dust")


@dataclass(frozen=True)
class Recipe:
    """How :func:`build` makes a test mesh.

    Attributes
    ----------
    parts : tuple of (kind, size)
        Primitives of :data:`PRIMITIVES`, placed side by side along x (4 units apart).
    damage : tuple of (operation, amount)
        Operations of :data:`DAMAGE`, applied in order.
    scale : float
        Size of every part (a unit sphere's radius).
    shuffle : bool
        Randomly permute the faces at the end.
    seed : int
        Seed of the generator that picks the faces and vertices the damage hits.
    """

    parts: tuple[tuple[str, int], ...] = (("icosphere", 1),)
    damage: tuple[tuple[str, int], ...] = ()
    scale: float = 1.0
    shuffle: bool = False
    seed: int = 0


@functools.cache
def _primitive(kind: str, size: int) -> tuple[np.ndarray, np.ndarray]:
    creation = trimesh.creation
    if kind == "icosphere":
        mesh = creation.icosphere(subdivisions=size)
    elif kind == "box":
        mesh = creation.box()
        for _ in range(size):
            mesh = mesh.subdivide()
    elif kind == "capsule":
        mesh = creation.capsule(height=1.0, radius=0.6, count=[size, size])
    elif kind == "cylinder":
        mesh = creation.cylinder(radius=0.8, height=1.6, sections=size)
    elif kind == "torus":
        mesh = creation.torus(1.0, 0.3, major_sections=2 * size, minor_sections=size)
    else:
        raise ValueError(kind)
    return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64)


def _random_edge(rng: np.random.Generator, faces: np.ndarray) -> tuple[int, int, int]:
    """A random face and one of its edges (a, b)."""
    f = int(rng.integers(len(faces)))
    j = int(rng.integers(3))
    return f, int(faces[f, j]), int(faces[f, (j + 1) % 3])


def _damage(
    op: str,
    amount: int,
    rng: np.random.Generator,
    vertices: np.ndarray,
    faces: np.ndarray,
    tags: np.ndarray,
    scale: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    new_vertices: list[np.ndarray] = []
    new_faces: list[list[int]] = []
    new_tags: list[int] = []

    def vertex(point: np.ndarray) -> int:
        new_vertices.append(np.asarray(point, dtype=np.float64))
        return len(vertices) + len(new_vertices) - 1

    if op == "drop":
        drop = rng.choice(len(faces), size=len(faces) * amount // 100, replace=False)
        keep = np.ones(len(faces), dtype=bool)
        keep[drop] = False
        keep[rng.integers(len(faces))] = True  # never drop every face
        return vertices, faces[keep], tags[keep]
    if op == "flip":
        faces = faces.copy()
        hit = rng.choice(len(faces), size=max(1, len(faces) * amount // 100), replace=False)
        faces[hit] = faces[hit][:, ::-1]
        return vertices, faces, tags
    if op == "split":
        faces = faces.copy()
        for _ in range(amount):
            f, j = int(rng.integers(len(faces))), int(rng.integers(3))
            faces[f, j] = vertex(vertices[faces[f, j]])
    elif op == "duplicate":
        tags = tags.copy()
        for _ in range(amount):
            f = int(rng.integers(len(faces)))
            copy = np.roll(faces[f], int(rng.integers(3)))
            if rng.random() < 0.5:
                copy = copy[::-1]
            new_faces.append(copy.tolist())
            new_tags.append(JUNK)
            if tags[f] == CORE:
                tags[f] = DUPLICATED
    elif op == "degenerate":
        for _ in range(amount):
            _, a, b = _random_edge(rng, faces)
            new_faces.append(np.roll([a, a, b], int(rng.integers(3))).tolist())
            new_tags.append(JUNK)
    elif op == "collinear":
        for _ in range(amount):
            _, a, b = _random_edge(rng, faces)
            m = vertex(vertices[a] + rng.uniform(0.2, 0.8) * (vertices[b] - vertices[a]))
            new_faces.append([a, m, b])
            new_tags.append(JUNK)
    elif op == "unreferenced":
        low, high = vertices.min(axis=0), vertices.max(axis=0)
        for _ in range(amount):
            vertex(rng.uniform(low, high))
    elif op == "nonfinite":
        vertices = vertices.copy()
        for _ in range(amount):
            v, c = int(rng.integers(len(vertices))), int(rng.integers(3))
            vertices[v, c] = rng.choice([np.nan, np.inf, -np.inf])
    elif op == "dust":
        finite = vertices[np.isfinite(vertices).all(axis=1)]
        low, high = finite.min(axis=0), finite.max(axis=0)
        size = 1e-3 * scale
        for _ in range(amount):
            centre = rng.uniform(low - scale, high + scale)
            count = int(rng.integers(1, 4))
            hub = vertex(centre)
            angles = np.sort(rng.uniform(0, 2 * np.pi, count + 1))
            rim = [vertex(centre + size * np.array([np.cos(t), np.sin(t), 0.3])) for t in angles]
            for i in range(count):
                new_faces.append([hub, rim[i], rim[i + 1]])
                new_tags.append(JUNK)
    elif op == "fin":
        for _ in range(amount):
            f, a, b = _random_edge(rng, faces)
            pa, pb = vertices[a], vertices[b]
            normal = np.cross(pb - pa, vertices[faces[f]].mean(axis=0) - pa)
            norm = np.linalg.norm(normal)
            normal = normal / norm if np.isfinite(norm) and norm > 0 else np.array([0, 0, 1.0])
            length = np.linalg.norm(pb - pa)
            length = length if np.isfinite(length) and length > 0 else scale
            c = vertex((pa + pb) / 2 + normal * length)
            new_faces.append([a, b, c])
            new_tags.append(FIN)
    else:
        raise ValueError(op)
    if new_vertices:
        vertices = np.vstack([vertices, np.asarray(new_vertices)])
    if new_faces:
        faces = np.vstack([faces, np.asarray(new_faces, dtype=np.int64)])
        tags = np.concatenate([tags, np.asarray(new_tags, dtype=np.int64)])
    return vertices, faces, tags


def build(recipe: Recipe) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The mesh of ``recipe``: vertices (v, 3), faces (f, 3) and a tag of every face.

    Tags are :data:`CORE`, :data:`JUNK`, :data:`DUPLICATED` and :data:`FIN`.
    """
    rng = np.random.default_rng(recipe.seed)
    all_vertices, all_faces = [], []
    offset = 0
    for i, (kind, size) in enumerate(recipe.parts):
        vertices, faces = _primitive(kind, size)
        all_vertices.append(vertices * recipe.scale + [4.0 * recipe.scale * i, 0.0, 0.0])
        all_faces.append(faces + offset)
        offset += len(vertices)
    vertices = np.vstack(all_vertices)
    faces = np.vstack(all_faces)
    tags = np.full(len(faces), CORE, dtype=np.int64)
    for op, amount in recipe.damage:
        vertices, faces, tags = _damage(op, amount, rng, vertices, faces, tags, recipe.scale)
    if recipe.shuffle:
        order = rng.permutation(len(faces))
        faces, tags = faces[order], tags[order]
    return vertices, faces, tags


def _damage_step(ops: tuple[str, ...]) -> st.SearchStrategy[tuple[str, int]]:
    return st.sampled_from(ops).flatmap(lambda op: st.tuples(st.just(op), st.integers(*DAMAGE[op])))


_part = st.sampled_from(sorted(PRIMITIVES)).flatmap(
    lambda kind: st.tuples(st.just(kind), st.sampled_from(PRIMITIVES[kind]))
)


def recipes(
    ops: tuple[str, ...] = tuple(DAMAGE), max_parts: int = 3, max_damage: int = 3
) -> st.SearchStrategy[Recipe]:
    """Recipes of 1..max_parts primitives and up to max_damage damage steps from ``ops``."""
    return st.builds(
        Recipe,
        parts=st.lists(_part, min_size=1, max_size=max_parts).map(tuple),
        damage=st.lists(_damage_step(ops), max_size=max_damage).map(tuple),
        scale=st.sampled_from([1.0, 0.01, 100.0]),
        shuffle=st.booleans(),
        seed=st.integers(0, 2**16),
    )


CONFIGS = ("default", "paper", "fixed-k")
MERGING_CONFIGS = ("default", "fixed-k")
#: merge.k of the shipped fixed-k config
FIXED_K = 6

_k = st.integers(1, 12)
_run_seed = st.integers(0, 1000)


def expected_k(config: str, k: int | None) -> int | None:
    """The segment count a run promises: ``k`` if given, fixed-k's own, or None (automatic)."""
    if k is not None:
        return k
    return FIXED_K if config == "fixed-k" else None


# ---------------------------------------------------------------------------
# checks


def run(vertices, faces, config, k, seed):
    """``meshseg.segment`` on the arrays: the Result, or the MeshsegError it raised.

    Any other exception propagates and fails the property.
    """
    try:
        return meshseg.segment((vertices, faces), config, k=k, seed=seed)
    except MeshsegError as exc:
        return exc


def check_error(exc: MeshsegError) -> None:
    message = str(exc)
    assert message.strip(), f"{type(exc).__name__} with an empty message"
    assert "\n" not in message, f"{type(exc).__name__} message is not one line: {message!r}"


def check_labels(result, n_faces: int) -> np.ndarray:
    """Labels are (n_faces,) ints 0..k-1, every one used, numbered by first face."""
    labels = np.asarray(result.labels)
    assert labels.shape == (n_faces,), f"labels of shape {labels.shape} for {n_faces} faces"
    assert labels.dtype.kind in "iu", f"labels of dtype {labels.dtype}"
    count = int(labels.max()) + 1
    used, first = np.unique(labels, return_index=True)
    assert labels.min() == 0, f"smallest label {labels.min()}"
    assert np.array_equal(used, np.arange(count)), f"labels 0..{count - 1} not all used: {used}"
    assert np.all(np.diff(first) > 0), "labels are not numbered by each segment's first face"
    assert result.report["k"] == count, f"report k {result.report['k']}, labels give {count}"
    return labels


def has_nonfinite(vertices: np.ndarray) -> bool:
    return not np.isfinite(vertices).all()


def clean_faces(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Faces that are real triangles: distinct corners after merging equal positions,
    non-zero area, and not a copy of an earlier face. Returns a mask (f,)."""
    _, inverse = np.unique(vertices, axis=0, return_inverse=True)
    merged = inverse.reshape(-1)[faces]
    distinct = (
        (merged[:, 0] != merged[:, 1])
        & (merged[:, 1] != merged[:, 2])
        & (merged[:, 0] != merged[:, 2])
    )
    tri = vertices[faces]
    area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    nonzero = area > 1e-9 * np.median(area[distinct]) if distinct.any() else distinct
    key = np.sort(merged, axis=1)
    _, first = np.unique(key, axis=0, return_index=True)
    is_first = np.zeros(len(faces), dtype=bool)
    is_first[first] = True
    return distinct & nonzero & is_first


def manifold_pairs(faces: np.ndarray) -> np.ndarray:
    """Pairs of faces on an edge used by exactly those two faces, (m, 2)."""
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    owner = np.repeat(np.arange(len(faces)), 3)
    _, inverse, counts = np.unique(edges, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    order = np.argsort(inverse, kind="stable")
    two = counts[inverse[order]] == 2
    firsts = order[two][0::2]
    seconds = order[two][1::2]
    pairs = np.stack([owner[firsts], owner[seconds]], axis=1)
    return pairs[pairs[:, 0] != pairs[:, 1]]


def components(n: int, pairs: np.ndarray) -> np.ndarray:
    graph = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    return csgraph.connected_components(graph, directed=False)[1]


def same_label_pairs(faces: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Pairs of faces with the same label that share an edge, however many faces use it."""
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    owner = np.repeat(np.arange(len(faces)), 3)
    _, edge_id = np.unique(edges, axis=0, return_inverse=True)
    edge_id = edge_id.reshape(-1)
    label = labels[owner]
    order = np.lexsort((owner, label, edge_id))
    e, lab, own = edge_id[order], label[order], owner[order]
    link = (e[1:] == e[:-1]) & (lab[1:] == lab[:-1]) & (own[1:] != own[:-1])
    return np.stack([own[:-1][link], own[1:][link]], axis=1)


def disconnected_segments(vertices, faces, labels) -> list[int]:
    """Labels whose faces fall apart within one connected component of the clean mesh.

    The clean mesh is the input without degenerate, zero-area and duplicate faces, its
    equal vertex positions merged. Its components are those of the dual graph the
    pipeline segments (faces adjacent across an edge used by exactly two of them). A
    segment counts as connected in a component when its faces there are linked through
    faces of the segment sharing an edge, non-manifold edges included: that holds on the
    dual graph of the mesh as given and on any repair of it that sets faces aside.
    """
    keep = np.flatnonzero(clean_faces(vertices, faces))
    _, inverse = np.unique(vertices, axis=0, return_inverse=True)
    merged = inverse.reshape(-1)[faces[keep]]
    sub_labels = labels[keep]
    comp = components(len(keep), manifold_pairs(merged))
    pieces = components(len(keep), same_label_pairs(merged, sub_labels))
    groups: dict[tuple[int, int], set[int]] = {}
    for c, label, piece in zip(comp.tolist(), sub_labels.tolist(), pieces.tolist(), strict=True):
        groups.setdefault((c, label), set()).add(piece)
    return sorted({label for (_, label), found in groups.items() if len(found) > 1})


def describe(vertices, faces, tags) -> None:
    counts = {name: int((tags == tag).sum()) for name, tag in [("core", CORE), ("junk", JUNK)]}
    note(f"mesh: {len(vertices)} vertices, {len(faces)} faces ({counts})")


# ---------------------------------------------------------------------------
# properties


@examples(50)
@given(
    recipe=recipes(),
    config=st.sampled_from(CONFIGS),
    k=st.none() | _k,
    seed=_run_seed,
)
def test_run_ends_in_labels_or_one_line_error(recipe, config, k, seed):
    vertices, faces, tags = build(recipe)
    describe(vertices, faces, tags)
    outcome = run(vertices, faces, config, k, seed)
    if isinstance(outcome, MeshsegError):
        check_error(outcome)
    else:
        check_labels(outcome, len(faces))


@examples(40)
@given(
    recipe=recipes(tuple(op for op in DAMAGE if op != "nonfinite")),
    config=st.sampled_from(CONFIGS),
    k=st.none() | _k,
    seed=_run_seed,
)
def test_k_is_exact(recipe, config, k, seed):
    """A finite mesh segments; with k given (or fixed-k's), into exactly k segments."""
    vertices, faces, tags = build(recipe)
    describe(vertices, faces, tags)
    outcome = run(vertices, faces, config, k, seed)
    assert not isinstance(outcome, MeshsegError), f"a finite mesh failed: {outcome}"
    labels = check_labels(outcome, len(faces))
    want = expected_k(config, k)
    if want is not None and want <= len(faces):
        assert labels.max() + 1 == want, f"{labels.max() + 1} segments, asked for {want}"


@examples(30)
@given(
    recipe=recipes(tuple(op for op in DAMAGE if op != "nonfinite")),
    config=st.sampled_from(MERGING_CONFIGS),
    k=st.none() | _k,
    seed=_run_seed,
)
def test_merged_segments_are_connected_within_components(recipe, config, k, seed):
    """The merge stage joins only adjacent pieces: no segment is two pieces of one component."""
    vertices, faces, tags = build(recipe)
    describe(vertices, faces, tags)
    outcome = run(vertices, faces, config, k, seed)
    if isinstance(outcome, MeshsegError):
        check_error(outcome)  # test_k_is_exact says whether it should have run
        return
    labels = check_labels(outcome, len(faces))
    broken = disconnected_segments(vertices, faces, labels)
    assert not broken, f"segments {broken} are not connected within one component"


@examples(40)
@given(
    recipe=recipes(JUNK_DAMAGE, max_parts=1, max_damage=2).filter(lambda r: r.damage),
    config=st.sampled_from(CONFIGS),
    k=_k,
    seed=_run_seed,
)
def test_junk_takes_no_segment(recipe, config, k, seed):
    """Dust, degenerate, zero-area and duplicate faces never make a segment of their own."""
    vertices, faces, tags = build(recipe)
    describe(vertices, faces, tags)
    core = tags == CORE
    assert core.sum() >= k  # every primitive has 32 faces or more
    outcome = run(vertices, faces, config, k, seed)
    assert not isinstance(outcome, MeshsegError), f"a finite mesh failed: {outcome}"
    labels = check_labels(outcome, len(faces))
    assert labels.max() + 1 == k, f"{labels.max() + 1} segments, asked for {k}"
    only_junk = sorted(set(labels.tolist()) - set(labels[core].tolist()))
    assert not only_junk, f"segments {only_junk} hold only junk faces or faces with a copy"


# ---------------------------------------------------------------------------
# the helpers themselves


def test_build_is_deterministic_and_tags_faces():
    recipe = Recipe(
        parts=(("icosphere", 1), ("box", 1)),
        damage=(("duplicate", 2), ("dust", 2), ("degenerate", 1), ("fin", 1), ("split", 3)),
        shuffle=True,
        seed=7,
    )
    first, second = build(recipe), build(recipe)
    for a, b in zip(first, second, strict=True):
        assert np.array_equal(a, b)
    vertices, faces, tags = first
    # 128 faces of the primitives, the junk (2 copies, dust, 1 degenerate) and 1 fin
    assert len(faces) == len(tags) == 128 + (tags == JUNK).sum() + 1
    assert (tags == DUPLICATED).sum() in (1, 2)
    assert (tags == FIN).sum() == 1
    assert faces.max() < len(vertices)


def test_disconnected_segments_finds_a_split_label():
    vertices, faces, _ = build(Recipe(parts=(("icosphere", 1),)))
    labels = np.zeros(len(faces), dtype=np.int64)
    assert disconnected_segments(vertices, faces, labels) == []
    # two faces far apart on the sphere, with a label of their own
    far = int(np.argmin(vertices[faces].mean(axis=1) @ vertices[faces[0]].mean(axis=0)))
    labels[[0, far]] = 1
    assert disconnected_segments(vertices, faces, labels) == [1]


def test_clean_faces_drops_junk():
    vertices, faces, tags = build(
        Recipe(damage=(("degenerate", 2), ("collinear", 2), ("duplicate", 2)), seed=3)
    )
    clean = clean_faces(vertices, faces)
    assert not clean[tags == JUNK].any()
    assert clean[tags != JUNK].all()
