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
        ``segments`` and the metric keys, and ``tree``: the metric keys of
        each person's count (empty without ``cuts``).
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
    if cuts:
        cut = {n: scorer.prepare(labels, f"tree cut at {n}") for n, labels in cuts.items()}
        own = [
            scorer.score(cut[segment_count(g)], p)
            for g, p in zip(humans, prepared, strict=True)
            if segment_count(g) in cut
        ]
        if own:
            scores["tree"] = dict(mean_scores(own))
    return scores
