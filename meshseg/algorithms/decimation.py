"""Mesh decimation: quadric edge collapse to a working face count.

The spectral pipeline runs on a working mesh of a few thousand faces;
:func:`simplify_mesh` produces it with one of two decimators:

``"fast-simplification"`` (default)
    Fast Quadric Mesh Simplification. Its collapse threshold is an absolute quadric
    error, so the mesh is scaled to a unit bounding-box diagonal first
    (without that, a large-coordinate mesh stops far above the target).
``"pymeshlab"``
    MeshLab's quadric edge collapse with normal, topology and planar
    preservation; much slower, topologically the safest.
``"meshoptimizer"``
    meshoptimizer's topology-preserving edge collapse (``meshopt_simplify``):
    it keeps a subset of the input vertices (no new positions), reaches the
    target in one pass at any size, and releases the GIL, so it overlaps
    other work in a thread (no fork).

Decimation can leave small defects that break the dual graph into pieces:
fast-simplification in particular leaves "fins", two opposite copies of one
triangle hanging off an edge, each fin its own dual-graph component. Every
result is therefore cleaned (near-coincident vertices merged, repeated-vertex
faces removed, opposite duplicate faces cancelled, unreferenced vertices
dropped; see :mod:`meshseg.mesh.repair`) and its connected components are compared with the
input's, exactly: every vertex carries the input component it came from
through the decimation (fast-simplification's collapse record, MeshLab's
vertex quality; meshoptimizer keeps input vertices), since matching by
position misjudges components that interpenetrate (ogre.obj: 44 components,
20 of them falsely "vanished"). A result that split a component is retried
(lower ``agg``, then the other backends) before a
:class:`~meshseg.errors.StageError` is raised.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import time
from collections.abc import Callable

import numpy as np
import trimesh

from meshseg.errors import StageError
from meshseg.mesh.geometry import MeshAdjacency, face_components
from meshseg.mesh.repair import clean_faces, component_problems, drop_debris, problem_summary
from meshseg.parallel import in_thread, stop_process, worker_setup

logger = logging.getLogger(__name__)

BACKENDS = ("fast-simplification", "pymeshlab", "meshoptimizer")
#: meshoptimizer's error bound (relative to the mesh extent): far above any real
#: decimation's error, so the face count alone stops it
MESHOPT_MAX_ERROR = 1.0
#: a result within this factor of the target counts as having reached it
TARGET_SLACK = 1.05
#: from this many input faces the first decimation runs in a forked worker
#: while this process does other work (components, the caller's ``beside``)
OVERLAP_MIN_FACES = 100_000

# Every parameter of MeshLab's filter is passed explicitly: pymeshlab keeps the
# values of a previous call as the defaults of the next one in the same process.
PYMESHLAB_OPTIONS = {
    "targetperc": 0.0,
    "qualitythr": 0.3,
    "preserveboundary": False,
    "boundaryweight": 1.0,
    "preservenormal": True,
    "preservetopology": True,
    "optimalplacement": True,
    "planarquadric": True,
    "planarweight": 0.001,
    "qualityweight": False,
    "autoclean": True,
    "selected": False,
}


def _carry_tags(
    vertices: np.ndarray,
    faces: np.ndarray,
    tags: np.ndarray,
    raw: tuple[np.ndarray, np.ndarray, np.ndarray],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """fast-simplification's output ``raw`` (vertices, faces, collapses) with the tags carried."""
    import fast_simplification

    out_v, out_f, collapses = raw
    # survivors keep their input order: referenced and never collapsed away
    alive = np.zeros(len(vertices), dtype=bool)
    alive[faces.reshape(-1)] = True
    alive[np.asarray(collapses, dtype=np.int64).reshape(-1, 2)[:, 1]] = False
    survivors = np.nonzero(alive)[0]
    if len(survivors) == len(out_v):
        out_tags = tags[survivors]
    else:  # some survivor lost all its faces: ask the library for the exact mapping
        _, _, mapping = fast_simplification.replay_simplification(
            np.ascontiguousarray(vertices), np.ascontiguousarray(faces), collapses
        )
        out_tags = np.zeros(len(out_v), dtype=np.int64)
        kept = mapping >= 0
        out_tags[mapping[kept]] = tags[kept]
    return np.asarray(out_v, dtype=np.float64), np.asarray(out_f, dtype=np.int64), out_tags


def _meshopt_raw(
    vertices: np.ndarray, faces: np.ndarray, target: int, sloppy: float | None = None
) -> np.ndarray:
    """meshoptimizer's simplified faces (f', 3) uint32, indices into ``vertices``.

    With ``sloppy``, an input of more than ``sloppy * target`` faces is first
    reduced to about that many by the library's grid clustering
    (``simplify_sloppy``, a single fast pass that keeps input vertices and
    may leave duplicate faces and loose debris, see :func:`drop_debris`),
    and the usual edge collapses start from there.
    """
    import meshoptimizer

    indices = np.ascontiguousarray(faces, dtype=np.uint32).reshape(-1)
    points = np.ascontiguousarray(vertices, dtype=np.float32)
    if sloppy is not None and len(faces) > sloppy * target:
        grid = np.empty_like(indices)
        count = meshoptimizer.simplify_sloppy(
            grid,
            indices,
            points,
            target_index_count=3 * int(sloppy * target),
            target_error=MESHOPT_MAX_ERROR,
        )
        indices = grid[:count].copy()  # the clustered faces alone: both full buffers freed
        del grid
    kept = meshopt_vertices(indices, points)
    if kept is not None:
        # the collapses on the vertices they can read alone: meshoptimizer's own
        # arrays (about 90 bytes a vertex) then scale with the clustered mesh
        compact = np.empty(len(points), dtype=np.uint32)
        compact[kept] = np.arange(len(kept), dtype=np.uint32)
        indices = compact[indices]
        del compact
        points = points[kept]
    out = np.empty_like(indices)
    count = meshoptimizer.simplify(
        out,
        indices,
        points,
        target_index_count=3 * int(target),
        target_error=MESHOPT_MAX_ERROR,
    )
    out = out[:count]
    if kept is not None:
        out = kept.astype(np.uint32)[out]
    return out.reshape(-1, 3)


#: vertices per chunk of :func:`meshopt_vertices`' hashes
_HASH_CHUNK = 1 << 20


def meshopt_vertices(indices: np.ndarray, points: np.ndarray) -> np.ndarray | None:
    """The vertices (k,) ascending that meshoptimizer's edge collapse of ``indices`` depends on.

    The collapse (``meshopt_simplify``) gives the same faces on these
    vertices alone, renumbered in order, as on all of ``points`` (v, 3)
    float32: a vertex no face uses has no edge and no quadric and is never
    collapsed; it counts only where it bounds the box the library scales
    positions by (so every vertex on a face of that box is kept), or where
    it shares a position with a used vertex (the library joins vertices of
    one position into wedges, so those are kept too). The index order, which
    the library's tie-breaks read, is unchanged by an order-keeping
    renumbering. Returns None when the faces use more than half the
    vertices (nothing worth saving).
    """
    v = len(points)
    used = np.zeros(v, dtype=bool)
    used[indices] = True
    n_used = int(used.sum())
    if n_used == 0 or 2 * n_used > v:
        return None
    for axis in range(3):
        column = points[:, axis]
        used |= column == column.min()
        used |= column == column.max()
    # an unused vertex at a used vertex's position: candidates by a hash of the
    # float32 bits (-0 as 0, as the library's equality), kept when the hash meets
    hashes = np.empty(v, dtype=np.uint64)
    for start in range(0, v, _HASH_CHUNK):
        bits = points[start : start + _HASH_CHUNK].view(np.uint32).astype(np.uint64)
        bits[bits == 0x80000000] = 0
        bits *= np.array([0x9E3779B97F4A7C15, 0xC2B2AE3D27D4EB4F, 0x165667B19E3779F9], np.uint64)
        hashes[start : start + _HASH_CHUNK] = bits[:, 0] ^ bits[:, 1] ^ bits[:, 2]
    known = np.sort(hashes[used])
    unused = np.flatnonzero(~used)
    spot = np.minimum(np.searchsorted(known, hashes[unused]), len(known) - 1)
    used[unused[known[spot] == hashes[unused]]] = True
    return np.flatnonzero(used)


def _meshopt_carry(
    vertices: np.ndarray, tags: np.ndarray, raw: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """meshoptimizer's output faces ``raw`` as a compact mesh, with the tags carried.

    Every output vertex is an input vertex, so its tag is simply its own.
    """
    used, out_f = np.unique(raw.reshape(-1), return_inverse=True)
    return (
        np.asarray(vertices[used], dtype=np.float64),
        out_f.reshape(-1, 3).astype(np.int64),
        tags[used],
    )


def _carry(
    backend: str, vertices: np.ndarray, faces: np.ndarray, tags: np.ndarray, raw: tuple | np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A backend's raw output (from :func:`_raw_decimate`) as (vertices, faces, tags)."""
    if backend == "meshoptimizer":
        return _meshopt_carry(vertices, tags, raw)
    return _carry_tags(vertices, faces, tags, raw)


def _raw_decimate(
    vertices: np.ndarray,
    faces: np.ndarray,
    target: int,
    backend: str,
    agg: float,
    sloppy: float | None = None,
) -> tuple | np.ndarray:
    """The library call alone (fast-simplification or meshoptimizer), before tags are known.

    ``sloppy`` is meshoptimizer's (:func:`_meshopt_raw`); the others ignore it.
    """
    if backend == "meshoptimizer":
        return _meshopt_raw(vertices, faces, target, sloppy)
    import fast_simplification

    out = fast_simplification.simplify(
        np.ascontiguousarray(vertices),
        np.ascontiguousarray(faces),
        target_count=target,
        agg=agg,
        return_collapses=True,
    )
    return tuple(np.asarray(a) for a in out)


def _decimate(
    vertices: np.ndarray,
    faces: np.ndarray,
    tags: np.ndarray,
    target: int,
    backend: str,
    agg: float,
    sloppy: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Raw decimation of a unit-scaled mesh by one backend.

    ``tags`` (v,) int is a per-vertex value carried to the surviving vertices
    (the input component of each vertex: an edge collapse never joins two
    components, so this tells exactly where each output vertex came from).
    """
    if backend in ("fast-simplification", "meshoptimizer"):
        if target >= len(faces):
            return vertices, faces, tags
        raw = _raw_decimate(vertices, faces, target, backend, agg, sloppy)
        return _carry(backend, vertices, faces, tags, raw)
    import pymeshlab

    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(
        pymeshlab.Mesh(
            vertex_matrix=vertices,
            face_matrix=faces.astype(np.int32),
            v_scalar_array=tags.astype(np.float64),  # vertex quality survives collapses
        )
    )
    meshset.meshing_decimation_quadric_edge_collapse(targetfacenum=int(target), **PYMESHLAB_OPTIONS)
    out = meshset.current_mesh()
    return (
        np.asarray(out.vertex_matrix(), dtype=np.float64),
        np.asarray(out.face_matrix(), dtype=np.int64),
        np.rint(out.vertex_scalar_array()).astype(np.int64),
    )


def _decimate_clean(
    vertices: np.ndarray,
    faces: np.ndarray,
    tags: np.ndarray,
    target: int,
    backend: str,
    agg: float,
    raw: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Decimate and clean, with one correction pass when the count is off by over 5 %.

    A decimator that stopped short is run again on its own output; a result
    that cleaning shrank well below the target is redone from the input with
    the target raised by the shortfall (the better of the two is kept).
    ``raw`` is the first decimation's output if it was computed already.
    """

    def once(v: np.ndarray, f: np.ndarray, t: np.ndarray, goal: int, first=None) -> tuple:
        if first is None:
            out_v, out_f, out_t = _decimate(v, f, t, goal, backend, agg)
        else:
            out_v, out_f, out_t = _carry(backend, v, f, t, first)
        out_v, out_f, index = clean_faces(out_v, out_f, return_index=True)
        return out_v, out_f, out_t[index]

    out = once(vertices, faces, tags, target, raw)
    if len(out[1]) > TARGET_SLACK * target:
        out = once(*out, target)
    elif len(out[1]) < (2.0 - TARGET_SLACK) * target:
        ask = min(len(faces) - 1, 2 * target - len(out[1]))
        again = once(vertices, faces, tags, ask)
        if abs(len(again[1]) - target) < abs(len(out[1]) - target):
            logger.debug("simplify: cleaning removed many faces, redid with target %d", ask)
            out = again
    return out


def _can_fork_worker() -> bool:
    """Whether this process may fork a multiprocessing worker."""
    if "fork" not in multiprocessing.get_all_start_methods():
        return False
    return not multiprocessing.current_process().daemon


def _simplify_child(
    points: np.ndarray, triangles: np.ndarray, target: int, agg: float, sender, parent: int
) -> None:
    """Body of the forked worker: one fast-simplification run, sent back whole."""
    try:
        worker_setup(parent)  # dies with the parent; Ctrl-C is the parent's to handle
        out = _raw_decimate(points, triangles, target, "fast-simplification", agg)
        sender.send(("ok", out))
    except Exception as exc:  # reported; the parent reruns the call to raise it itself
        sender.send(("error", f"{type(exc).__name__}: {exc}"))
    except KeyboardInterrupt:  # the parent got it too and reports it
        pass
    finally:
        sender.close()


def _meshopt_beside(
    points: np.ndarray,
    triangles: np.ndarray,
    target: int,
    work: Callable[[], None],
    sloppy: float | None = None,
) -> np.ndarray | None:
    """Run meshoptimizer in a thread while ``work()`` runs in this one.

    meshoptimizer is called through ctypes, which releases the GIL for the
    call, so a thread overlaps it: no fork, no copy of the arrays. Returns
    the library's output (as :func:`_raw_decimate`), or None after ``work``
    ran when the call failed (the caller then decimates again, to raise).
    """
    decimated = in_thread(
        _raw_decimate,
        points,
        triangles,
        target,
        "meshoptimizer",
        0.0,
        sloppy,
        name="meshseg-simplify",
    )
    work()
    try:
        return decimated()
    except Exception as exc:  # reported; the caller reruns the call to raise it itself
        logger.info("simplify: the decimation thread failed (%s: %s)", type(exc).__name__, exc)
        return None


def _simplify_beside(
    points: np.ndarray,
    triangles: np.ndarray,
    target: int,
    agg: float,
    work: Callable[[], None],
    backend: str = "fast-simplification",
    sloppy: float | None = None,
) -> tuple | np.ndarray | None:
    """Run the first decimation beside ``work()``, which runs in this process.

    fast-simplification holds the GIL for its whole run, so other work can
    only overlap it from another process. The worker inherits the arrays by
    fork and returns the library's output unchanged (the same call gives the
    same result in any process). meshoptimizer releases the GIL and runs in
    a thread instead (:func:`_meshopt_beside`), ``sloppy`` being its own.

    Returns
    -------
    the library's output (see :func:`_raw_decimate`) or None
        None, with ``work`` not run, when no worker can be forked here; None
        after ``work`` ran when the worker failed (the caller then decimates
        in this process).
    """
    if backend == "meshoptimizer":
        return _meshopt_beside(points, triangles, target, work, sloppy)
    if not _can_fork_worker():
        return None
    ctx = multiprocessing.get_context("fork")
    receiver, sender = ctx.Pipe(duplex=False)
    proc = ctx.Process(
        target=_simplify_child,
        args=(points, triangles, target, agg, sender, os.getpid()),
        name="meshseg-simplify",
        daemon=True,
    )
    try:
        proc.start()
    except OSError as exc:  # fork refused (memory, process limit)
        logger.info("simplify: cannot fork a decimation worker (%s); decimating here", exc)
        receiver.close()
        sender.close()
        return None
    sender.close()
    answered = False
    try:
        work()
        try:
            status, payload = receiver.recv()
        except EOFError:
            logger.warning("simplify: the decimation worker died; decimating in this process")
            return None
        answered = True
        if status != "ok":
            logger.info("simplify: the decimation worker failed (%s)", payload)
            return None
        return payload
    finally:
        receiver.close()
        if answered:  # the worker is done and exits on its own
            proc.join(timeout=5.0)
        stop_process(proc)  # interrupted or failed: stop it now


def _attempts(backend: str, agg: float) -> list[tuple[str, float]]:
    if backend in ("fast-simplification", "meshoptimizer"):
        tries = [("fast-simplification", agg)]
        if agg > 3:
            tries.append(("fast-simplification", max(3.0, agg - 2)))
        if backend == "meshoptimizer":  # agg is fast-simplification's alone
            tries.insert(0, ("meshoptimizer", agg))
        return [*tries, ("pymeshlab", agg)]
    return [("pymeshlab", agg), ("fast-simplification", min(agg, 5))]


def _run_attempts(
    attempts: list[tuple[str, float]],
    unit: np.ndarray,
    faces: np.ndarray,
    tags: np.ndarray,
    target: int,
    comp_in: np.ndarray,
    raw: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
    frame: tuple[np.ndarray, float],
    n_in: int,
    drop_loose: bool = False,
) -> tuple[trimesh.Trimesh | None, list[str]]:
    """Try the backends in turn on a unit-scaled mesh; the first good result, or None.

    ``frame`` (center, scale) maps the unit mesh back. A result that stopped
    above the target is kept as a fallback when nothing reaches it. With
    ``drop_loose``, each result loses its loose debris (:func:`drop_debris`)
    before its components are checked. Returns the result (None when every
    attempt broke a component) and one line per failed attempt.
    """
    center, scale = frame
    report: list[str] = []
    fallback: tuple[trimesh.Trimesh, str] | None = None
    for name, level in attempts:
        t0 = time.perf_counter()
        out_v, out_f, origin = _decimate_clean(unit, faces, tags, target, name, level, raw)
        raw = None  # only the first attempt's first decimation was computed ahead
        if drop_loose:
            out_v, out_f, origin = drop_debris(out_v, out_f, origin, origin)
        result = trimesh.Trimesh(out_v * scale + center, out_f, process=False)
        label = f"{name} agg={level:g}" if name == "fast-simplification" else name
        problems = component_problems(comp_in, result, origin, target)
        seconds = time.perf_counter() - t0
        if problems:
            report.append(f"{label}: {len(problems)} problem(s): {problem_summary(problems)}")
            logger.warning("simplify: %s, retrying", report[-1])
            continue
        if len(out_f) > TARGET_SLACK * target:
            report.append(f"{label}: stopped at {len(out_f)} faces")
            logger.warning("simplify: %s stopped at %d faces, retrying", label, len(out_f))
            if fallback is None or len(out_f) < len(fallback[0].faces):
                fallback = (result, label)
            continue
        logger.info("simplify: %d -> %d faces with %s in %.2f s", n_in, len(out_f), label, seconds)
        return result, report
    if fallback is not None:
        result, label = fallback
        logger.warning(
            "simplify: no backend reached %d faces; using %s with %d faces",
            target,
            label,
            len(result.faces),
        )
        return result, report
    return None, report


def simplify_mesh(
    mesh: trimesh.Trimesh,
    target_faces: int,
    backend: str = "fast-simplification",
    agg: float = 5,
    *,
    beside: Callable[[], None] | None = None,
    prestep: float | None = None,
    prestep_backend: str | None = None,
    prestep_sloppy: float | None = None,
    adjacency: MeshAdjacency | None = None,
) -> trimesh.Trimesh:
    """Decimate ``mesh`` to about ``target_faces`` faces, keeping its components intact.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Input triangle mesh (not modified).
    target_faces : int
        Face count to reach; at least 4. The result has at most about 5 %
        more faces, usually exactly this many or slightly fewer.
    backend : {"fast-simplification", "pymeshlab", "meshoptimizer"}
        Decimator tried first. fast-simplification (and meshoptimizer) fall
        back to fast-simplification with a lower ``agg``, then pymeshlab;
        pymeshlab falls back to fast-simplification.
    agg : float
        fast-simplification's aggressiveness (meshoptimizer has none). 5 is
        clean where the library's default 7 leaves fins; lower values
        preserve shape better but may stop short of the target on large
        meshes.
    beside : callable, optional
        Work for this process while the first decimation runs: on a mesh of
        at least :data:`OVERLAP_MIN_FACES` faces, fast-simplification runs
        in a forked worker (meshoptimizer in a thread) and ``beside()`` (and
        the input's components) here. Not called when no worker can be
        forked, the mesh is smaller or pymeshlab comes first. The result is
        the same either way.
    prestep : float, optional
        Off by default. With a factor ``f > 1``, a mesh of more than
        ``f * target_faces`` faces is first decimated (and cleaned) to
        ``f * target_faces`` faces, and the target, with any retry, is
        reached from there; if that fails, from the input as usual. When
        cleaning removes too much of a direct decimation it is redone from
        the input (two full-size decimations); with the prestep one
        full-size decimation and the small ones from there suffice. The
        working mesh differs slightly from the direct one. After each of the
        two steps, bits a decimation broke loose from a component are dropped
        (:func:`drop_debris`) instead of failing the component check.
    prestep_backend : {"fast-simplification", "meshoptimizer"}, optional
        Decimator of the prestep (default: ``backend``); the rest runs with
        ``backend`` as usual. meshoptimizer reaches the prestep's target in
        one pass (no rerun); the last step is then ``backend``'s.
    prestep_sloppy : float, optional
        Off by default; only with a meshoptimizer prestep. With a factor
        ``g > 1``, an input of more than ``g`` times the prestep's target is
        first clustered on a grid (meshoptimizer's ``simplify_sloppy``) to
        about that many faces, and the prestep's edge collapses start from
        there. At 3.2M faces to 200k this takes about 0.6 s, against 7-8 s
        for the collapses from the input (docs/performance.md).
    adjacency : MeshAdjacency, optional
        The input's face adjacency, when known (its components are read
        from it instead of sorting its edges again).

    Returns
    -------
    trimesh.Trimesh
        ``mesh`` itself when it already has ``target_faces`` faces or fewer,
        otherwise a new mesh (vertices (v, 3) float64, faces (f, 3) int64).

    Raises
    ------
    StageError
        ``target_faces`` below 4, an unknown backend, or every attempt split
        a connected component of the input (the message lists what happened).
    """
    if backend not in BACKENDS:
        raise StageError(f"unknown backend {backend!r}; choose one of {list(BACKENDS)}")
    if isinstance(target_faces, bool) or int(target_faces) != target_faces or target_faces < 4:
        raise StageError(
            f"target_faces={target_faces!r} is too small; a closed mesh needs at "
            "least 4 faces (use a few thousand for segmentation)"
        )
    if prestep is not None and not (np.isfinite(prestep) and prestep > 1):
        raise StageError(f"prestep={prestep!r} must be a factor above 1, or None")
    if prestep_backend not in (None, "fast-simplification", "meshoptimizer"):
        raise StageError(
            f"unknown prestep_backend {prestep_backend!r}; choose "
            "fast-simplification or meshoptimizer"
        )
    if prestep_sloppy is not None and not (np.isfinite(prestep_sloppy) and prestep_sloppy > 1):
        raise StageError(f"prestep_sloppy={prestep_sloppy!r} must be a factor above 1, or None")
    target = int(target_faces)
    n_in = len(mesh.faces)
    if n_in <= target:
        logger.info("simplify: %d faces already within target %d, unchanged", n_in, target)
        return mesh
    start = time.perf_counter()
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    center = 0.5 * (lo + hi)
    scale = float(np.linalg.norm(hi - lo)) or 1.0
    unit = (vertices - center) / scale
    attempts = _attempts(backend, agg)
    middle = int(prestep * target) if prestep is not None and n_in > prestep * target else None
    first_target = target if middle is None else middle
    # the first decimation: the prestep's when there is one, else the first attempt's
    first = attempts[0] if middle is None else (prestep_backend or backend, agg)
    sloppy = prestep_sloppy if middle is not None else None
    comp_in = None
    raw = None
    if n_in >= OVERLAP_MIN_FACES and first[0] != "pymeshlab":

        def work() -> None:
            nonlocal comp_in
            comp_in = face_components(mesh, adjacency)
            if beside is not None:
                beside()

        raw = _simplify_beside(unit, faces, first_target, first[1], work, first[0], sloppy)
    if comp_in is None:
        comp_in = face_components(mesh, adjacency)
    tags = np.zeros(len(vertices), dtype=np.int64)
    tags[faces.reshape(-1)] = np.repeat(comp_in, 3)
    frame = (center, scale)
    report: list[str] = []
    if middle is not None:
        name, level = first
        if raw is None:
            step = _decimate(unit, faces, tags, middle, name, level, sloppy)
        else:
            step = _carry(name, unit, faces, tags, raw)
        raw = None
        step_v, step_f, index = clean_faces(step[0], step[1], return_index=True)
        step_v, step_f, index = drop_debris(step_v, step_f, index, step[2][index])
        logger.info("simplify: first step %d -> %d faces", n_in, len(step_f))
        result, report = _run_attempts(
            attempts,
            step_v,
            step_f,
            step[2][index],
            target,
            comp_in,
            None,
            frame,
            n_in,
            drop_loose=True,
        )
        if result is not None:
            logger.info("simplify: done in %.2f s", time.perf_counter() - start)
            return result
        logger.warning("simplify: decimating in two steps failed; decimating from the input")
    result, more = _run_attempts(attempts, unit, faces, tags, target, comp_in, raw, frame, n_in)
    report += more
    if result is not None:
        logger.info("simplify: done in %.2f s", time.perf_counter() - start)
        return result
    raise StageError(
        f"decimating {n_in} faces to {target} breaks the mesh's connected "
        f"components with every backend ({' | '.join(report)}). Use a larger target_faces, "
        "or repair the input mesh (remove duplicate faces and non-manifold edges, e.g. in "
        "MeshLab) and try again"
    )
