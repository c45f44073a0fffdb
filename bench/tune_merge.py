"""Choose the merge stage's parameters by 2-fold cross-validation on the Princeton meshes.

    MESHSEG_DATA=../shared/data python bench/tune_merge.py [--jobs 2] [--quick]

For every mesh of ``psb/`` and ``psb-extra/`` the default pipeline runs up to
``kmeans`` on the 4000-face working mesh once per over-segmentation size
``K``; then, for every combination of merge parameters, the whole merge tree
is built and every level of it is scored (1 - Rand index against each human
segmentation, labels carried to the full mesh by the nearest working face,
without the boundary refinement of ``project``). That makes the threshold
sweep free: automatic k at threshold t is the level where the first merge
more salient than t would happen.

The default grid is the neighbourhood of the shipped choice (18 combinations,
about 12 minutes on 2 cores); the wider exploration behind it (over-segmentation
sizes 16-40, size factors, thickness inside the distance) is summarized in
docs/quality.md.

Folds (the issue's protocol): fold A holds the 4 lowest ids of each
category, fold B the 4 highest. For each direction the (parameters,
threshold) with the lowest mean 1-RI on the training fold, among those whose
mean segment count is within 25 % of the humans' mean there, is scored on the
other fold; the same for k from the model (each mesh's most common human
count). The script prints both folds' held-in and held-out scores and every
combination's score on the whole set.

The shipped choice includes the line-of-sight term
(:mod:`meshseg.algorithms.visibility`, weight 16, traced once per mesh and combination,
``visibility_samples`` segments per pair of pieces); ``--grid '{"visibility_weight": [0, 16]}'``
compares it with none. Its weight, like every other, is chosen on the full pipeline in
docs/quality.md.

``--ceilings`` instead scores each person's count (the tree cut at each
person's number of parts) for the shipped merge order beside two oracles
that read the human segmentations: the merge order people agree on, and the
pieces' best labels. They bound what a better salience could reach with the
same pieces.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import pickle
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from meshseg.algorithms.decimation import simplify_mesh
from meshseg.algorithms.parts import MergeTree, connected_pieces, merge_tree
from meshseg.algorithms.projection import nearest_face_labels
from meshseg.algorithms.thickness import shape_diameter
from meshseg.algorithms.visibility import DEFAULT_SAMPLES, piece_visibility
from meshseg.evaluation.dataset import category_of, fold_of, scan_dataset
from meshseg.evaluation.metrics import rand_index_error
from meshseg.evaluation.plan import model_k
from meshseg.io.meshes import load_mesh
from meshseg.io.segfile import read_seg
from meshseg.mesh.geometry import dual_graph
from meshseg.pipeline.runner import Pipeline, RunHooks

#: Over-segmentation sizes, merge parameters and thresholds searched.
GRID_K = (30,)
GRID = {
    "thickness_weight": (2.0, 4.0, 6.0),
    "cut_weight": (1.0, 2.0, 3.0),
    "size_area": (0.05,),
    "size_power": (0.5,),
    "min_area": (0.005, 0.01),
    "visibility_weight": (16.0,),
}
#: The wider grid around the shipped choice: every value the neighbourhood's best sat on
#: the edge of (thickness 6, cut 3, floor 0.5%) has neighbours on both sides.
WIDE = {
    "thickness_weight": (4.0, 6.0, 8.0, 10.0, 13.0),
    "cut_weight": (2.0, 3.0, 4.0, 5.0),
    "size_area": (0.05,),
    "size_power": (0.5,),
    "min_area": (0.0025, 0.005),
}
#: The shipped choice (configs/default.yaml), the values a --grid leaves out.
SHIPPED = {
    "thickness_weight": (6.0,),
    "cut_weight": (3.0,),
    "size_area": (0.05,),
    "size_power": (0.5,),
    "min_area": (0.005,),
    "visibility_weight": (16.0,),
}
#: The shipped threshold (merge.threshold), after which the order is count-aware (size_count).
SHIPPED_THRESHOLD = 7.0
#: The count-aware size term around the shipped choice (merge.size_count).
COUNT = {
    "thickness_weight": (6.0,),
    "cut_weight": (3.0,),
    "size_area": (0.05,),
    "size_power": (0.5,),
    "min_area": (0.005,),
    "visibility_weight": (16.0,),
    "size_count": (0.0, 0.2, 0.4, 0.8, 1.6),
}
QUICK_K = (30,)
QUICK = {
    "thickness_weight": (4.0,),
    "cut_weight": (0.0, 2.0),
    "size_area": (0.05,),
    "size_power": (0.5,),
    "min_area": (0.005,),
}
THRESHOLDS = np.round(np.arange(0.0, 9.01, 0.25), 2)
COUNT_SLACK = 0.25


@dataclass
class Prepared:
    """What one mesh's scoring needs: the working mesh, its over-segmentations, the map."""

    id: int
    working: trimesh.Trimesh
    face_map: np.ndarray
    humans: list[np.ndarray]
    over: dict[int, np.ndarray]
    thickness: np.ndarray


def prepare(args: tuple[Path, list[Path], tuple[int, ...]]) -> Prepared:
    off, segs, ks = args
    full = load_mesh(off)
    humans = [read_seg(p, len(full.faces)) for p in segs]
    simple = simplify_mesh(full, 4000)
    working = trimesh.Trimesh(simple.vertices, simple.faces, process=False)
    face_map = nearest_face_labels(working, np.arange(len(working.faces)), full)
    over = {}
    for k in ks:
        stages = [
            {"distance": {"delta": 0.03, "eta": 0.02}},
            {"affinity": {"kernel": "laplace"}},
            {"embed": {"k": k}},
            "seed",
            "kmeans",
        ]
        over[k] = Pipeline.from_dict({"seed": 0, "stages": stages}).run(working, RunHooks()).labels
    return Prepared(int(off.stem), working, face_map, humans, over, shape_diameter(working))


def traced_tree(mesh: Prepared, k: int, params: dict) -> MergeTree:
    """The merge tree of ``merge_tree`` keyword arguments ``params`` over the ``K = k``
    over-segmentation, with the line-of-sight matrix traced when its weight is set
    (``visibility_samples`` segments per pair of pieces, taken out of ``params``)."""
    graph = dual_graph(mesh.working)
    params = dict(params)
    samples = int(params.pop("visibility_samples", DEFAULT_SAMPLES))
    if params.get("visibility_weight"):
        pieces = connected_pieces(graph.pairs, mesh.over[k])
        params["visibility"] = piece_visibility(
            mesh.working, pieces, samples, rng=np.random.default_rng(0)
        )
    return merge_tree(graph, mesh.working.area_faces, mesh.over[k], mesh.thickness, **params)


def level_scores(
    args: tuple[Prepared, int, dict],
) -> tuple[int, np.ndarray, np.ndarray, int, float]:
    """One combination on one mesh.

    Returns (id, 1-RI of every count 1..n_pieces, merge saliences, n_pieces,
    each person's count: the mean over the humans of the tree's cut at that
    person's number of parts scored against that person).
    """
    mesh, k, params = args
    tree = traced_tree(mesh, k, params)
    scores = np.full(tree.n_pieces + 1, np.nan)
    per_human = np.full((tree.n_pieces + 1, len(mesh.humans)), np.nan)
    for count in range(tree.min_count, tree.n_pieces + 1):
        full = tree.labels(count)[mesh.face_map]
        per_human[count] = [rand_index_error(full, h) for h in mesh.humans]
        scores[count] = np.mean(per_human[count])
    scores[: tree.min_count] = scores[tree.min_count]
    per_human[: tree.min_count] = per_human[tree.min_count]
    own = [
        per_human[min(max(int(h.max()) + 1, 1), tree.n_pieces), j]
        for j, h in enumerate(mesh.humans)
    ]
    return mesh.id, scores, tree.scores, tree.n_pieces, float(np.mean(own))


def shipped_tree(mesh: Prepared, **changes: float) -> MergeTree:
    """The merge tree of the shipped merge parameters (``changes`` over them) on one mesh."""
    return traced_tree(mesh, 30, {**{k: v[0] for k, v in SHIPPED.items()}, **changes})


def order_scores(args: tuple[Prepared, float, float]) -> tuple[int, float, float]:
    """(id, 1-RI at the model's k, each person's count) with the count-aware order below the
    automatic count (the merge stage's ``size_count`` at ``threshold``), shipped parameters."""
    mesh, size_count, threshold = args
    tree = shipped_tree(
        mesh, size_count=size_count, size_count_after=threshold if size_count else None
    )
    counts = [int(h.max()) + 1 for h in mesh.humans]

    def cut(n: int) -> np.ndarray:
        return tree.labels(min(max(n, tree.min_count), tree.n_pieces))[mesh.face_map]

    model = model_k(counts)
    model_ri = float(np.mean([rand_index_error(cut(model), h) for h in mesh.humans]))
    own = float(
        np.mean([rand_index_error(cut(c), h) for c, h in zip(counts, mesh.humans, strict=True)])
    )
    return mesh.id, model_ri, own


def order_table(pool, meshes: list[Prepared], fold: dict[int, str]) -> None:
    """The count-aware order (``size_count``) by fold: the model's k and each person's count."""
    values = (0.0, 0.2, 0.4, 0.8, 1.6)
    rows = {
        v: list(pool.map(order_scores, [(m, v, SHIPPED_THRESHOLD) for m in meshes])) for v in values
    }

    def mean(v: float, f: str | None, col: int) -> float:
        return float(np.mean([r[col] for r in rows[v] if f is None or fold[r[0]] == f]))

    print("| size_count | model k A | model k B | model k all | own A | own B | own all |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    for v in values:
        cells = [mean(v, f, c) for c in (1, 2) for f in ("A", "B", None)]
        print(f"| {v} | " + " | ".join(f"{x:.4f}" for x in cells) + " |")
    for col, name in ((2, "each person's count"), (1, "model k")):
        for train, test in (("A", "B"), ("B", "A")):
            best = min(values, key=lambda v: mean(v, train, col))
            print(
                f"{name}, {train}->{test}: size_count {best}, held-in {mean(best, train, col):.4f}"
                f", held-out {mean(best, test, col):.4f}"
            )


def consensus_tree(mesh: Prepared) -> MergeTree:
    """The merge order people agree on: an oracle, not a method.

    Greedy, like :func:`merge_tree`, but the pair merged next is the adjacent
    pair of pieces that the most people keep together (both pieces' largest
    share of faces falls in the same one of that person's segments); ties go
    to the longer boundary. It bounds what any salience could reach with the
    same pieces and a single merge order for everyone.
    """
    graph = dual_graph(mesh.working)
    pieces = connected_pieces(graph.pairs, mesh.over[30])
    m = int(pieces.max()) + 1
    a, b = pieces[graph.pairs[:, 0]], pieces[graph.pairs[:, 1]]
    cross = a != b
    lo, hi = np.minimum(a, b)[cross], np.maximum(a, b)[cross]
    keys, inverse = np.unique(lo * m + hi, return_inverse=True)
    length = np.bincount(inverse, graph.edge_length[cross], len(keys))
    border: list[dict[int, float]] = [{} for _ in range(m)]
    for key, blen in zip(keys.tolist(), length.tolist(), strict=True):
        i, j = divmod(key, m)
        border[i][j] = border[j][i] = blen
    full = pieces[mesh.face_map]
    shares = []
    for human in mesh.humans:
        table = np.zeros((m, int(human.max()) + 1))
        np.add.at(table, (full, human), 1)
        shares.append(table)
    merges = []
    while True:
        best = None
        for i in range(m):
            for j, blen in border[i].items():
                if i < j:
                    kept = sum(int(t[i].argmax() == t[j].argmax()) for t in shares)
                    key = (-kept, -blen, i, j)
                    if best is None or key < best:
                        best = key
        if best is None:
            break
        _, _, i, j = best
        for x, blen in list(border[j].items()):
            if x != i:
                border[i][x] = border[x][i] = border[i].get(x, 0.0) + blen
            del border[x][j]
        border[j] = {}
        for t in shares:
            t[i] += t[j]
        merges.append((i, j))
    order = np.asarray(merges, dtype=np.int64).reshape(-1, 2)
    return MergeTree(pieces, order, np.zeros(len(order)))


def ceiling_scores(mesh: Prepared) -> tuple[int, float, float, float]:
    """(id, each person's count for the shipped tree, the consensus order, and the pieces).

    The pieces' figure gives every piece the segment holding most of its faces,
    for each person: the best any merge of these pieces could do.
    """
    shipped = shipped_tree(mesh, size_count=0.8, size_count_after=SHIPPED_THRESHOLD)
    oracle = consensus_tree(mesh)
    top = oracle.labels(oracle.n_pieces)[mesh.face_map]
    own, order, best = [], [], []
    for human in mesh.humans:
        count = int(human.max()) + 1
        for tree, out in ((shipped, own), (oracle, order)):
            cut = tree.labels(min(max(count, tree.min_count), tree.n_pieces))[mesh.face_map]
            out.append(rand_index_error(cut, human))
        table = np.zeros((int(top.max()) + 1, count))
        np.add.at(table, (top, human), 1)
        best.append(rand_index_error(table.argmax(axis=1)[top], human))
    return mesh.id, float(np.mean(own)), float(np.mean(order)), float(np.mean(best))


def ceiling_table(pool, meshes: list[Prepared], fold: dict[int, str]) -> None:
    """Each person's count: the shipped order against the two oracles, by fold."""
    rows = list(pool.map(ceiling_scores, meshes))
    print("| each person's count | fold A | fold B | all |")
    print("|---|---:|---:|---:|")
    names = ("shipped merge order", "the order people agree on (oracle)", "the pieces (oracle)")
    for col, name in enumerate(names, start=1):
        cells = [
            np.mean([r[col] for r in rows if f is None or fold[r[0]] == f])
            for f in ("A", "B", None)
        ]
        print(f"| {name} | " + " | ".join(f"{x:.4f}" for x in cells) + " |")


def auto_count(saliences: np.ndarray, n_pieces: int, threshold: float) -> int:
    above = np.flatnonzero(saliences > threshold)
    return n_pieces - (int(above[0]) if len(above) else len(saliences))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--quick", action="store_true", help="a 2-combination grid")
    parser.add_argument(
        "--wide",
        action="store_true",
        help="the wider grid around the choice (40 combinations, about 30 minutes)",
    )
    parser.add_argument(
        "--size-count", action="store_true", help="the count-aware size term (5 values)"
    )
    parser.add_argument(
        "--order",
        action="store_true",
        help="only the count-aware order below the automatic count (merge.size_count) at the "
        "shipped parameters, scored at the model's k and each person's count, by fold",
    )
    parser.add_argument(
        "--ceilings",
        action="store_true",
        help="each person's count for the shipped merge order beside two oracles: the order "
        "people agree on, and the pieces' best labels",
    )
    parser.add_argument(
        "--grid",
        default=None,
        help="a grid of its own as JSON, e.g. '{\"cut_weight\": [5, 6]}' (merge_tree's keyword "
        "arguments; values missing take the shipped choice)",
    )
    parser.add_argument(
        "--cache",
        default=None,
        help="keep the prepared meshes (working meshes, over-segmentations) in this file",
    )
    parser.add_argument("--ids", default=None, help="only these ids (comma separated)")
    args = parser.parse_args(argv)
    data = os.environ.get("MESHSEG_DATA")
    if not data:
        sys.exit("set MESHSEG_DATA to the folder holding psb/ and psb-extra/")
    dataset = scan_dataset([Path(data) / "psb", Path(data) / "psb-extra"])
    entries = dataset.meshes
    if args.ids:
        wanted = {int(i) for i in args.ids.split(",")}
        entries = [e for e in entries if e.id in wanted]
    if args.quick:
        ks, grid = QUICK_K, QUICK
    else:
        ks, grid = GRID_K, WIDE if args.wide else COUNT if args.size_count else GRID
    if args.grid:
        given = json.loads(args.grid)
        grid = {**SHIPPED, **{name: tuple(values) for name, values in given.items()}}
    combos = [dict(zip(grid, values, strict=True)) for values in itertools.product(*grid.values())]
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    with ProcessPoolExecutor(args.jobs) as pool:
        cache = Path(args.cache) if args.cache else None
        if cache is not None and cache.is_file():
            with open(cache, "rb") as handle:
                meshes = [m for m in pickle.load(handle) if m.id in {e.id for e in entries}]
        else:
            meshes = list(pool.map(prepare, [(e.off, list(e.segs), ks) for e in entries]))
            if cache is not None:
                with open(cache, "wb") as handle:
                    pickle.dump(meshes, handle)
        humans_k = {m.id: model_k([int(h.max()) + 1 for h in m.humans]) for m in meshes}
        if args.order or args.ceilings:
            by_cat: dict[str, list[int]] = {}
            for m in meshes:
                by_cat.setdefault(category_of(m.id), []).append(m.id)
            folds_of = {i: fold_of(i, ids) for ids in by_cat.values() for i in ids}
            (ceiling_table if args.ceilings else order_table)(pool, meshes, folds_of)
            return 0
        table = {}
        for k, params in itertools.product(ks, combos):
            rows = pool.map(level_scores, [(m, k, params) for m in meshes])
            table[(k, tuple(params.items()))] = {i: (s, sal, n, own) for i, s, sal, n, own in rows}
    by_category: dict[str, list[int]] = {}
    for m in meshes:
        by_category.setdefault(category_of(m.id), []).append(m.id)
    fold = {i: fold_of(i, ids) for ids in by_category.values() for i in ids}
    folds = {f: [i for i in fold if fold[i] == f] for f in ("A", "B")}

    def auto_stats(res, t, ids):
        counts = [auto_count(res[i][1], res[i][2], t) for i in ids]
        ri = [res[i][0][c] for i, c in zip(ids, counts, strict=True)]
        human = float(np.mean([humans_k[i] for i in ids]))
        return float(np.mean(ri)), float(np.mean(counts)), human

    def model_stats(res, ids):
        return float(np.mean([res[i][0][min(humans_k[i], res[i][2])] for i in ids]))

    def own_stats(res, ids):
        return float(np.mean([res[i][3] for i in ids]))

    def on_edge(key, t) -> list[str]:
        """The parameters (and threshold) whose chosen value is the grid's first or last."""
        edges = [
            f"{name}={value}"
            for name, value in key[1]
            if len(grid[name]) > 1 and value in (grid[name][0], grid[name][-1])
        ]
        if t is not None and t in (THRESHOLDS[0], THRESHOLDS[-1]):
            edges.append(f"threshold={t}")
        return edges

    held_out: dict[str, list[float]] = {"auto": [], "model": [], "own": []}
    print("| direction | chosen | threshold | held-in 1-RI | held-out 1-RI | held-out segments |")
    print("|---|---|---:|---:|---:|---:|")
    for train, test in (("A", "B"), ("B", "A")):
        best = None
        for key, res in table.items():
            for t in THRESHOLDS:
                ri, count, human = auto_stats(res, t, folds[train])
                if abs(count / human - 1) <= COUNT_SLACK and (best is None or ri < best[0]):
                    best = (ri, key, t)
        if best is None:
            print(f"| {train}->{test} | no combination within the count slack | | | | |")
            continue
        ri_in, key, t = best
        ri_out, count, human = auto_stats(table[key], t, folds[test])
        held_out["auto"].append(ri_out)
        edge = on_edge(key, t)
        print(
            f"| auto, {train}->{test} | K={key[0]} {dict(key[1])} | {t} | {ri_in:.4f} | "
            f"{ri_out:.4f} | {count:.1f} (humans {human:.1f}) |"
            + (f" on the grid's edge: {', '.join(edge)}" if edge else "")
        )
    for train, test in (("A", "B"), ("B", "A")):
        key = min(table, key=lambda c: model_stats(table[c], folds[train]))
        held_out["model"].append(model_stats(table[key], folds[test]))
        edge = on_edge(key, None)
        print(
            f"| model k, {train}->{test} | K={key[0]} {dict(key[1])} | | "
            f"{model_stats(table[key], folds[train]):.4f} | "
            f"{model_stats(table[key], folds[test]):.4f} | |"
            + (f" on the grid's edge: {', '.join(edge)}" if edge else "")
        )
    for train, test in (("A", "B"), ("B", "A")):
        key = min(table, key=lambda c: own_stats(table[c], folds[train]))
        held_out["own"].append(own_stats(table[key], folds[test]))
        print(
            f"| each person's count, {train}->{test} | K={key[0]} {dict(key[1])} | | "
            f"{own_stats(table[key], folds[train]):.4f} | "
            f"{own_stats(table[key], folds[test]):.4f} | |"
        )
    print()
    print("Nested-CV estimates (mean of the two held-out folds: what choosing on data gives):")
    for mode, values in held_out.items():
        if values:
            folds_text = ", ".join(f"{v:.4f}" for v in values)
            print(f"- {mode}: {np.mean(values):.4f} (folds {folds_text})")
    print()
    print(
        "| K | parameters | best threshold (all) | 1-RI auto (all) | 1-RI model k (all) "
        "| each person's count (all) |"
    )
    print("|---:|---|---:|---:|---:|---:|")
    every = folds["A"] + folds["B"]
    for key, res in table.items():
        t = min(THRESHOLDS, key=lambda x: auto_stats(res, x, every)[0])
        print(
            f"| {key[0]} | {dict(key[1])} | {t} | {auto_stats(res, t, every)[0]:.4f} | "
            f"{model_stats(res, every):.4f} | {own_stats(res, every):.4f} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
