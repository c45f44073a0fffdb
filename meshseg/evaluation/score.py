"""Scoring one mesh: our runs, the human baseline and the one-segment baseline.

:func:`score_mesh` compares each human segmentation of a mesh with the run of
its planned k (:func:`meshseg.evaluation.plan.plan_ks`) and takes the mean
(:func:`meshseg.evaluation.metrics.mean_scores`), adds the human baseline
(mean over all pairs of human segmentations, when there are two or more), the
one-segment baseline (the whole mesh as one segment) and the scores of each
tree level of a hierarchical run. The metrics themselves are in
:mod:`meshseg.evaluation.metrics`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from meshseg.evaluation.metrics import MeshScorer, mean_scores
from meshseg.evaluation.plan import segment_count

if TYPE_CHECKING:
    import trimesh

#: The groups of "each person's count" by how the person's count stands to ours
#: (:func:`count_offset_group`), coarsest first.
COUNT_OFFSET_GROUPS = ("3+ fewer", "1-2 fewer", "the same", "1-2 more", "3+ more")


def count_offset_group(person: int, ours: int) -> str:
    """Which of :data:`COUNT_OFFSET_GROUPS` a person's segment count falls in against ours."""
    d = person - ours
    if d == 0:
        return COUNT_OFFSET_GROUPS[2]
    if d < 0:
        return COUNT_OFFSET_GROUPS[0] if d <= -3 else COUNT_OFFSET_GROUPS[1]
    return COUNT_OFFSET_GROUPS[4] if d >= 3 else COUNT_OFFSET_GROUPS[3]


def score_mesh(
    mesh: trimesh.Trimesh,
    humans: Sequence[np.ndarray],
    names: Sequence[str],
    labels: Mapping[int | None, np.ndarray],
    ks: Sequence[int | None],
    levels: Sequence[np.ndarray] = (),
    cuts: Mapping[int, np.ndarray] | None = None,
) -> dict[str, Any]:
    """The score columns of one mesh's row.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The mesh, n faces.
    humans : sequence of (n,) int64
        The human segmentations.
    names : sequence of str
        Where each of ``humans`` came from, for error messages.
    labels : mapping of (int or None) to (n,) int64
        Our labels of each run that succeeded, by requested k.
    ks : sequence of (int or None)
        The k each human segmentation is compared with (one per ``humans``);
        a human segmentation whose run failed is left out.
    levels : sequence of (n,) int64
        Labels of each tree level of a hierarchical run.
    cuts : mapping of int to (n,) int64, optional
        A merge tree's cut at each human segment count: every human
        segmentation is compared with the cut at its own count ("each
        person's count").

    Returns
    -------
    dict
        The metric keys (ours, the mean over the compared pairs),
        ``human_<key>`` (only with two human segmentations or more),
        ``one_segment_<key>``, ``levels``: per level a dict of
        ``segments`` and the metric keys, ``tree``: the metric keys of
        each person's count (empty without ``cuts``), and ``tree_by_count``:
        the same by how each person's count stands to the count of our run
        compared with that person (:data:`COUNT_OFFSET_GROUPS`): per group its
        ``share`` of this mesh's compared people and ``RI_sum``, the sum of
        their 1-RI over all of them, so that the groups' sums add up to
        ``tree["RI"]`` (empty without ``cuts``).
    """
    scorer = MeshScorer(mesh)
    prepared = [scorer.prepare(g, name) for g, name in zip(humans, names, strict=True)]
    ours = {k: scorer.prepare(lab, "our labels") for k, lab in labels.items()}
    pairs = [(ours[k], g) for k, g in zip(ks, prepared, strict=True) if k in ours]
    scores: dict[str, Any] = dict(mean_scores([scorer.score(a, b) for a, b in pairs]))
    if len(prepared) >= 2:
        human = scorer.human_consistency(prepared)
        scores.update({f"human_{k}": v for k, v in human.items()})
    one = scorer.score_many(np.zeros(len(mesh.faces), dtype=np.int64), prepared)
    scores.update({f"one_segment_{k}": v for k, v in one.items()})
    scores["levels"] = [
        {
            "segments": segment_count(level),
            **scorer.score_many(scorer.prepare(level, f"level {depth}"), prepared),
        }
        for depth, level in enumerate(levels, start=1)
    ]
    scores["tree"] = {}
    scores["tree_by_count"] = {}
    if cuts:
        cut = {n: scorer.prepare(labels, f"tree cut at {n}") for n, labels in cuts.items()}
        ours_count = {k: segment_count(lab) for k, lab in labels.items()}
        own, groups = [], []
        for g, p, k in zip(humans, prepared, ks, strict=True):
            n = segment_count(g)
            if n in cut:
                own.append(scorer.score(cut[n], p))
                ref = ours_count.get(k)
                groups.append(None if ref is None else count_offset_group(n, ref))
        if own:
            scores["tree"] = dict(mean_scores(own))
            by_group: dict[str, dict[str, float]] = {}
            for group, result in zip(groups, own, strict=True):
                if group is not None:
                    entry = by_group.setdefault(group, {"share": 0.0, "RI_sum": 0.0})
                    entry["share"] += 1.0 / len(own)
                    entry["RI_sum"] += float(result["RI"]) / len(own)
            scores["tree_by_count"] = {g: by_group[g] for g in COUNT_OFFSET_GROUPS if g in by_group}
    return scores
