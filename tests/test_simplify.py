"""Decimation reaches its target, keeps components whole, and cleans decimation defects."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

import meshseg.algorithms.decimation as simplify_module
from meshseg.algorithms.decimation import simplify_mesh
from meshseg.errors import StageError
from meshseg.mesh.geometry import face_components
from meshseg.mesh.repair import clean_faces, component_problems

from shapes import body_with_limbs, dumbbell


@pytest.fixture(scope="module")
def mesh20k() -> trimesh.Trimesh:
    return body_with_limbs(4, target_faces=20000)[0]


def _n_components(mesh: trimesh.Trimesh) -> int:
    return int(face_components(mesh).max()) + 1


def _n_duplicates(faces: np.ndarray) -> int:
    key = np.sort(faces, axis=1)
    return len(key) - len(np.unique(key, axis=0))


@pytest.mark.parametrize("backend", ["fast-simplification", "pymeshlab", "meshoptimizer"])
@pytest.mark.parametrize("target", [500, 2000])
def test_reaches_target_as_one_closed_component(
    mesh20k: trimesh.Trimesh, backend: str, target: int
) -> None:
    out = simplify_mesh(mesh20k, target, backend=backend)
    assert out is not mesh20k
    assert abs(len(out.faces) - target) <= 0.05 * target
    assert _n_components(out) == 1
    assert out.is_watertight
    assert _n_duplicates(out.faces) == 0
    assert out.faces.dtype == np.int64
    # the shape is kept: the bounding box and volume barely move
    assert np.allclose(out.bounds, mesh20k.bounds, atol=0.05)
    # meshoptimizer keeps input vertices, all on the surface: a convex part loses volume
    shrink = 0.08 if backend == "meshoptimizer" else 0.05
    assert out.volume == pytest.approx(mesh20k.volume, rel=shrink)


def test_input_is_not_modified(mesh20k: trimesh.Trimesh) -> None:
    vertices, faces = mesh20k.vertices.copy(), mesh20k.faces.copy()
    simplify_mesh(mesh20k, 1000)
    assert np.array_equal(mesh20k.vertices, vertices)
    assert np.array_equal(mesh20k.faces, faces)


def test_small_mesh_passes_through_untouched() -> None:
    mesh = dumbbell(target_faces=800)[0]
    assert simplify_mesh(mesh, 5000) is mesh
    assert simplify_mesh(mesh, len(mesh.faces)) is mesh


def test_large_coordinates_still_reach_target(mesh20k: trimesh.Trimesh) -> None:
    # fast-simplification's threshold is absolute; without unit scaling this stalls
    big = trimesh.Trimesh(mesh20k.vertices * 1000.0 + 5e4, mesh20k.faces, process=False)
    out = simplify_mesh(big, 2000)
    assert abs(len(out.faces) - 2000) <= 100
    assert _n_components(out) == 1


def test_components_of_a_multi_part_mesh_survive() -> None:
    a = dumbbell(target_faces=6000)[0]
    b = a.copy()
    b.apply_translation([5.0, 0.0, 0.0])
    both = trimesh.util.concatenate([a, b])
    assert _n_components(both) == 2
    out = simplify_mesh(both, 1000)
    assert _n_components(out) == 2
    assert abs(len(out.faces) - 1000) <= 50


def test_injected_duplicate_faces_are_removed(mesh20k: trimesh.Trimesh) -> None:
    rng = np.random.default_rng(0)
    picked = rng.choice(len(mesh20k.faces), 40, replace=False)
    copies = mesh20k.faces[picked[:20]]
    flipped = mesh20k.faces[picked[20:]][:, ::-1]
    faces = np.concatenate([mesh20k.faces, copies, flipped])
    dirty = trimesh.Trimesh(mesh20k.vertices, faces, process=False)
    assert _n_duplicates(dirty.faces) == 40
    assert _n_components(dirty) > 1
    out = simplify_mesh(dirty, 2000)
    assert _n_duplicates(out.faces) == 0
    assert _n_components(out) == 1


def test_clean_faces_cancels_fins_and_keeps_single_copies() -> None:
    sphere = trimesh.creation.icosphere(subdivisions=2)
    faces = np.asarray(sphere.faces)
    # a fin: an opposite pair over a new vertex, hanging off edge (f0[0], f0[1])
    apex = len(sphere.vertices)
    vertices = np.vstack([sphere.vertices, sphere.vertices[faces[0]].mean(axis=0) * 1.2])
    fin = np.array([[faces[0, 0], faces[0, 1], apex], [faces[0, 1], faces[0, 0], apex]])
    same = faces[[5, 7]]  # same-orientation copies
    dirty = np.concatenate([faces, fin, same])
    out_v, out_f = clean_faces(vertices, dirty)
    assert len(out_f) == len(faces)
    assert len(out_v) == len(sphere.vertices)
    cleaned = trimesh.Trimesh(out_v, out_f, process=False)
    assert cleaned.is_watertight
    assert cleaned.is_winding_consistent


def test_clean_faces_merges_micro_triangles() -> None:
    sphere = trimesh.creation.icosphere(subdivisions=2)
    faces = np.asarray(sphere.faces)
    a, b, c = faces[0]
    near = len(sphere.vertices)
    vertices = np.vstack([sphere.vertices, sphere.vertices[a] + 1e-9])
    # split face 0 around a vertex a hair away from a: two of the three are needles
    split = np.array([[a, b, near], [b, c, near], [c, a, near]])
    dirty = np.concatenate([faces[1:], split])
    out_v, out_f = clean_faces(vertices, dirty)
    assert len(out_f) == len(faces)
    assert len(out_v) == len(sphere.vertices)
    assert trimesh.Trimesh(out_v, out_f, process=False).is_watertight


def test_component_problems_reports_splits_and_vanished_parts() -> None:
    a = trimesh.creation.icosphere(subdivisions=2)
    b = a.copy()
    b.apply_translation([4.0, 0.0, 0.0])
    both = trimesh.util.concatenate([a, b])
    comps = face_components(both)
    origin = np.repeat([0, 1], len(a.vertices))
    assert component_problems(comps, both, origin, 500) == []
    shard = trimesh.creation.icosphere(subdivisions=1, radius=0.2)
    shard.apply_translation([4.0, 0.0, 0.0])  # inside b, but a piece of a
    pieces = trimesh.util.concatenate([a, b, shard])
    origin3 = np.concatenate([origin, np.zeros(len(shard.vertices), dtype=np.int64)])
    split = component_problems(comps, pieces, origin3, 500)
    assert len(split) == 1 and "component 0" in split[0] and "fell apart" in split[0]
    vanished = component_problems(comps, a, np.zeros(len(a.vertices), dtype=np.int64), 500)
    assert len(vanished) == 1 and "component 1" in vanished[0] and "vanished" in vanished[0]
    # a tiny share of a tiny budget may vanish
    assert component_problems(comps, a, np.zeros(len(a.vertices), dtype=np.int64), 4) == []


def test_interpenetrating_components_are_matched_by_origin() -> None:
    big = trimesh.creation.icosphere(subdivisions=5)  # 20480 faces
    small = trimesh.creation.icosphere(subdivisions=3, radius=0.3)  # 1280 faces
    small.apply_translation([1.0, 0.0, 0.0])  # half inside the big sphere
    both = trimesh.util.concatenate([big, small])
    for backend in ("fast-simplification", "pymeshlab", "meshoptimizer"):
        out = simplify_mesh(both, 1000, backend=backend)
        comps = face_components(out)
        assert comps.max() == 1, backend
        assert np.bincount(comps).min() >= 20, backend


def test_broken_decimation_is_retried_then_reported(
    mesh20k: trimesh.Trimesh, monkeypatch: pytest.MonkeyPatch
) -> None:
    real = simplify_module._decimate
    calls: list[tuple[str, float]] = []

    def broken(vertices, faces, tags, target, backend, agg):
        calls.append((backend, agg))
        out_v, out_f, out_t = real(vertices, faces, tags, target, backend, agg)
        # cut the result in two: drop every face touching a band around z = 0
        z = out_v[out_f].mean(axis=1)[:, 2]
        return out_v, out_f[np.abs(z) > 0.05], out_t

    monkeypatch.setattr(simplify_module, "_decimate", broken)
    with pytest.raises(StageError, match="fell apart") as info:
        simplify_mesh(mesh20k, 1000)
    assert "target_faces" in str(info.value)
    assert [name for name, _ in calls].count("pymeshlab") >= 1
    assert len({agg for name, agg in calls if name == "fast-simplification"}) == 2

    # broken only on the first try: the retry with a lower agg is used
    calls.clear()

    def first_broken(vertices, faces, tags, target, backend, agg):
        if not calls:
            return broken(vertices, faces, tags, target, backend, agg)
        calls.append((backend, agg))
        return real(vertices, faces, tags, target, backend, agg)

    monkeypatch.setattr(simplify_module, "_decimate", first_broken)
    out = simplify_mesh(mesh20k, 1000, agg=5)
    assert _n_components(out) == 1
    assert calls[0] == ("fast-simplification", 5)
    assert calls[-1] == ("fast-simplification", 3)


@pytest.mark.parametrize("target", [0, 3, -10, 2.5])
def test_too_small_target_is_an_error(mesh20k: trimesh.Trimesh, target: float) -> None:
    with pytest.raises(StageError, match="target_faces"):
        simplify_mesh(mesh20k, target)


def test_unknown_backend_is_an_error(mesh20k: trimesh.Trimesh) -> None:
    with pytest.raises(StageError, match="backend"):
        simplify_mesh(mesh20k, 1000, backend="open3d")


@pytest.mark.slow
def test_real_meshes_keep_their_components(shared_data: Path) -> None:
    horse = trimesh.load(shared_data / "meshes" / "horse.ply")
    # agg=7 leaves fins on the horse; cleaning must cancel them
    out = simplify_mesh(horse, 4000, agg=7)
    assert _n_components(out) == 1
    assert out.is_watertight
    assert abs(len(out.faces) - 4000) <= 200
    # 44 components, several of them interpenetrating
    ogre = trimesh.load(shared_data / "meshes" / "ogre.obj")
    assert _n_components(ogre) == 44
    out = simplify_mesh(ogre, 8000)
    assert _n_components(out) == 44


def test_the_stage_decimates_in_two_steps_only_above_prestep_faces() -> None:
    from meshseg.pipeline.runner import Pipeline

    mesh, _ = body_with_limbs(4, 3000)

    def simplify_notes(prestep_faces: int) -> dict:
        stages = [
            {"simplify": {"target_faces": 300, "prestep": 3.0, "prestep_faces": prestep_faces}},
            {"embed": {"method": "nystrom", "k": 2, "landmarks": 20}},
            "seed",
            "kmeans",
            {"project": {"refine": "none"}},
        ]
        result = Pipeline.from_dict({"seed": 0, "stages": stages}).run(mesh)
        return next(s for s in result.report["stages"] if s["stage"] == "simplify")["notes"]

    big = simplify_notes(1000)
    small = simplify_notes(10_000)
    assert big["prestep"] == 3.0 and small["prestep"] is None
    assert abs(big["faces_out"] - 300) <= 30 and abs(small["faces_out"] - 300) <= 30


def test_meshoptimizer_keeps_input_vertices_and_components() -> None:
    # three parts, one of them inside another: meshoptimizer alone reaches the target
    # (no fallback) with every part kept, on vertices taken from the input
    a = dumbbell(target_faces=6000)[0]
    b = a.copy()
    b.apply_translation([5.0, 0.0, 0.0])
    inner = trimesh.creation.icosphere(subdivisions=4, radius=0.3)
    both = trimesh.util.concatenate([a, b, inner])
    assert _n_components(both) == 3
    calls: list[str] = []
    real = simplify_module._decimate

    def spy(vertices, faces, tags, target, backend, agg):
        calls.append(backend)
        return real(vertices, faces, tags, target, backend, agg)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(simplify_module, "_decimate", spy)
        out = simplify_mesh(both, 1500, backend="meshoptimizer")
    assert calls == ["meshoptimizer"]
    assert abs(len(out.faces) - 1500) <= 0.05 * 1500
    assert _n_components(out) == 3
    assert out.is_watertight
    assert _n_duplicates(out.faces) == 0
    assert out.faces.dtype == np.int64 and out.vertices.dtype == np.float64
    # every working vertex is an input vertex (up to the unit scaling's rounding)
    distance, _ = cKDTree(both.vertices).query(out.vertices)
    assert distance.max() < 1e-12


def test_meshoptimizer_overlaps_in_a_thread_with_the_same_result(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    mesh = body_with_limbs(4, target_faces=20000)[0]
    monkeypatch.setattr(simplify_module, "OVERLAP_MIN_FACES", 10_000)
    monkeypatch.setattr(simplify_module, "_can_fork_worker", lambda: False)  # no fork needed
    called = []
    beside = simplify_mesh(mesh, 1000, "meshoptimizer", beside=lambda: called.append(True))
    assert called == [True]
    monkeypatch.setattr(simplify_module, "OVERLAP_MIN_FACES", 10**9)
    here = simplify_mesh(mesh, 1000, "meshoptimizer", beside=lambda: called.append(False))
    assert called == [True]
    assert np.array_equal(beside.vertices, here.vertices)
    assert np.array_equal(beside.faces, here.faces)


def test_a_failed_decimation_thread_is_redone_here(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    import threading

    mesh = body_with_limbs(4, target_faces=20000)[0]
    monkeypatch.setattr(simplify_module, "OVERLAP_MIN_FACES", 10**9)
    expected = simplify_mesh(mesh, 1000, "meshoptimizer")
    monkeypatch.setattr(simplify_module, "OVERLAP_MIN_FACES", 10_000)
    real = simplify_module._raw_decimate
    where: list[str] = []

    def flaky(*args):
        where.append(threading.current_thread().name)
        if where[-1] == "meshseg-simplify":
            raise MemoryError("no room in the thread")
        return real(*args)

    monkeypatch.setattr(simplify_module, "_raw_decimate", flaky)
    called = []
    with caplog.at_level("INFO", logger="meshseg"):
        out = simplify_mesh(mesh, 1000, "meshoptimizer", beside=lambda: called.append(True))
    assert called == [True]
    assert where == ["meshseg-simplify", "MainThread"]
    assert "decimation thread failed (MemoryError: no room in the thread)" in caplog.text
    assert np.array_equal(out.faces, expected.faces)
    assert np.array_equal(out.vertices, expected.vertices)


@pytest.mark.parametrize("prestep_faces", [1000, 10**9])
def test_the_meshoptimizer_stage_projects_the_parts_back(prestep_faces: int) -> None:
    from meshseg.mesh.geometry import face_centroids
    from meshseg.pipeline.state import State
    from meshseg.stages.project import ProjectStage
    from meshseg.stages.simplify import SimplifyStage

    mesh, truth = body_with_limbs(4, 40000)
    state = State(mesh=mesh, full_mesh=mesh, rng=np.random.default_rng(0))
    stage = SimplifyStage(
        target_faces=4000, backend="meshoptimizer", prestep=3.0, prestep_faces=prestep_faces
    )
    state = stage.run(state)
    assert state.notes["prestep"] == (3.0 if prestep_faces == 1000 else None)
    assert abs(len(state.mesh.faces) - 4000) <= 200
    assert _n_components(state.mesh) == 1
    # the true parts on the working mesh, carried back by the project stage
    tree = cKDTree(face_centroids(mesh.vertices, mesh.faces))
    state.labels = truth[tree.query(face_centroids(state.mesh.vertices, state.mesh.faces))[1]]
    labels = ProjectStage().run(state).labels
    assert labels.shape == truth.shape
    assert np.mean(labels == truth) > 0.99


def _icosphere_at(x: float, subdivisions: int) -> trimesh.Trimesh:
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    sphere.apply_translation([x, 0.0, 0.0])
    return sphere


def test_drop_debris_removes_loose_bits_and_keeps_real_parts() -> None:
    from meshseg.mesh.repair import drop_debris

    big, small = _icosphere_at(0.0, 4), _icosphere_at(5.0, 1)
    nb, ns = len(big.vertices), len(small.vertices)
    # one face hanging by a vertex of the big sphere: a piece of the big sphere's component
    loose_v = np.array([[0.0, 0.0, 1.5], [0.1, 0.0, 1.6]])
    vertices = np.vstack([big.vertices, small.vertices, loose_v])
    top = int(np.argmax(big.vertices[:, 2]))
    faces = np.vstack([big.faces, small.faces + nb, [[top, nb + ns, nb + ns + 1]]])
    tags = np.concatenate([np.zeros(nb), np.ones(ns), np.zeros(2)]).astype(np.int64)
    index = np.arange(len(vertices)) + 100
    out_v, out_f, out_index = drop_debris(vertices, faces, index, tags)
    # the loose face and its two vertices went; the small sphere, a component of its own, stayed
    assert len(out_f) == len(faces) - 1
    assert np.array_equal(out_index, np.arange(nb + ns) + 100)
    assert np.array_equal(out_v, vertices[: nb + ns])
    assert np.array_equal(out_f, faces[:-1])
    # two comparable pieces of one component are a split to report, not debris
    same = np.zeros(len(vertices), dtype=np.int64)
    kept = drop_debris(vertices[: nb + ns], faces[:-1], index[: nb + ns], same[: nb + ns])
    assert kept[1] is faces[:-1] or np.array_equal(kept[1], faces[:-1])
    assert len(kept[0]) == nb + ns


def test_the_grid_clustering_runs_first_only_above_its_factor(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import meshoptimizer

    mesh = trimesh.creation.icosphere(subdivisions=6)  # 81920 faces
    asked: list[int] = []
    real = meshoptimizer.simplify_sloppy

    def spy(out, indices, points, target_index_count, target_error):
        asked.append(target_index_count // 3)
        return real(
            out, indices, points, target_index_count=target_index_count, target_error=target_error
        )

    monkeypatch.setattr(meshoptimizer, "simplify_sloppy", spy)
    raw = simplify_module._meshopt_raw(mesh.vertices, mesh.faces, 2000, sloppy=4.0)
    assert asked == [8000]
    assert abs(len(raw) - 2000) <= 100
    assert raw.max() < len(mesh.vertices)  # indices into the input's vertices
    # an input under the factor times the target goes straight to the edge collapses
    simplify_module._meshopt_raw(mesh.vertices, mesh.faces, 30000, sloppy=4.0)
    assert asked == [8000]


def test_a_grid_clustered_prestep_keeps_the_parts_whole(monkeypatch: pytest.MonkeyPatch) -> None:
    # two spheres and a body with limbs; the prestep clusters on a grid first
    body = body_with_limbs(4, target_faces=40000)[0]
    mesh = trimesh.util.concatenate([body, _icosphere_at(6.0, 5)])
    assert _n_components(mesh) == 2
    calls: list[float | None] = []
    real = simplify_module._meshopt_raw

    def spy(vertices, faces, target, sloppy=None):
        calls.append(sloppy)
        return real(vertices, faces, target, sloppy)

    monkeypatch.setattr(simplify_module, "_meshopt_raw", spy)
    out = simplify_mesh(
        mesh,
        1000,
        prestep=5.0,
        prestep_backend="meshoptimizer",
        prestep_sloppy=3.0,
    )
    assert calls == [3.0]
    assert abs(len(out.faces) - 1000) <= 50
    assert _n_components(out) == 2
    assert _n_duplicates(out.faces) == 0


def test_prestep_sloppy_must_be_a_factor_above_one() -> None:
    mesh = trimesh.creation.icosphere(subdivisions=3)
    with pytest.raises(StageError, match=r"prestep_sloppy=1\.0 must be a factor above 1"):
        simplify_mesh(mesh, 100, prestep=3.0, prestep_sloppy=1.0)


def test_the_stage_passes_prestep_sloppy_on(monkeypatch: pytest.MonkeyPatch) -> None:
    from meshseg.pipeline.state import State
    from meshseg.stages.simplify import SimplifyStage

    seen: list[float | None] = []
    real = simplify_module.simplify_mesh

    def spy(*args, **kwargs):
        seen.append(kwargs.get("prestep_sloppy"))
        return real(*args, **kwargs)

    import meshseg.stages.simplify as stage_module

    monkeypatch.setattr(stage_module, "simplify_mesh", spy)
    mesh = trimesh.creation.icosphere(subdivisions=4)
    state = State(mesh=mesh, full_mesh=mesh, rng=np.random.default_rng(0))
    SimplifyStage(target_faces=500, prestep=3.0, prestep_faces=1000, prestep_sloppy=2.0).run(state)
    assert seen == [2.0]


def test_the_grid_keeps_two_nearly_touching_spheres_apart() -> None:
    # a gap far below the grid's cells: no face may join the two
    a = trimesh.creation.icosphere(subdivisions=6)
    b = a.copy()
    b.apply_translation([2.0001, 0.0, 0.0])
    out = simplify_mesh(
        trimesh.util.concatenate([a, b]),
        1000,
        prestep=5.0,
        prestep_backend="meshoptimizer",
        prestep_sloppy=3.0,
    )
    assert _n_components(out) == 2
    sides = out.triangles_center[:, 0] > 1.00005
    assert 400 <= int(sides.sum()) <= 600  # each sphere keeps its share


def _with_spares(mesh: trimesh.Trimesh, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Float32 points of ``mesh`` with unused vertices mixed in, and its faces renumbered.

    The spares: copies of used vertices' positions (some as -0 where the used one
    is 0), points inside the box, and points on the box's faces.
    """
    points = np.asarray(mesh.vertices, dtype=np.float32)
    points[::50, 0] = 0.0  # zeros, so that a spare at -0 shares a position
    twins = points[rng.choice(len(points), 40, replace=False)].copy()
    twins[twins == 0] = -0.0
    inside = rng.uniform(points.min(0) * 0.5, points.max(0) * 0.5, (200, 3)).astype(np.float32)
    on_box = inside[:6].copy()
    for axis in range(3):
        on_box[2 * axis, axis] = points[:, axis].min()
        on_box[2 * axis + 1, axis] = points[:, axis].max()
    spares = np.vstack([twins, inside, on_box])
    order = rng.permutation(len(points) + len(spares))
    everything = np.vstack([points, spares])[order]
    where = np.empty(len(order), dtype=np.int64)
    where[order] = np.arange(len(order))
    return everything, where[np.asarray(mesh.faces)]


@pytest.mark.parametrize("seed", [0, 1])
def test_meshoptimizer_on_the_vertices_it_reads_gives_the_same_faces(monkeypatch, seed) -> None:
    """The collapse on the kept vertices alone equals the collapse on all of them."""
    rng = np.random.default_rng(seed)
    mesh = body_with_limbs(4, target_faces=40000)[0]
    points, faces = _with_spares(mesh, rng)
    x = points[faces].mean(axis=1)[:, 0]
    part = x < np.quantile(x, 0.4)  # the faces of a part: most vertices unused
    indices = faces[part].astype(np.uint32).reshape(-1)
    kept = simplify_module.meshopt_vertices(indices, points)
    assert kept is not None
    used = np.unique(indices)
    assert np.isin(used, kept).all() and len(kept) < len(points)
    # every unused vertex sharing a position with a used one is kept, -0 as 0
    first = {tuple(p): i for i, p in zip(used, points[used].tolist(), strict=True)}
    shared = [i for i, p in enumerate(points.tolist()) if tuple(p) in first]
    assert len(shared) > len(used) and np.isin(shared, kept).all()
    for axis in range(3):  # and every vertex on the box's faces
        column = points[:, axis]
        assert np.isin(np.flatnonzero(column == column.min()), kept).all()
        assert np.isin(np.flatnonzero(column == column.max()), kept).all()
    triangles = indices.reshape(-1, 3).astype(np.int64)
    compact = simplify_module._meshopt_raw(points, triangles, 3000)
    monkeypatch.setattr(simplify_module, "meshopt_vertices", lambda indices, points: None)
    full = simplify_module._meshopt_raw(points, triangles, 3000)
    assert len(full) <= 3000 and np.array_equal(compact, full)


def test_meshopt_vertices_leaves_a_mesh_that_uses_most_of_its_vertices() -> None:
    points = np.random.default_rng(2).random((30, 3)).astype(np.float32)
    assert simplify_module.meshopt_vertices(np.arange(30, dtype=np.uint32), points) is None
    assert simplify_module.meshopt_vertices(np.arange(6, dtype=np.uint32), points) is not None
