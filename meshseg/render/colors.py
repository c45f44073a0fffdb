"""Segment colors: a fixed palette, then golden-ratio hues, the same for a label everywhere.

The PNGs, the viewer, the glTF export and the Blender add-on all color label ``i``
with :func:`segment_colors`; :func:`match_labels` renumbers a segmentation so that
its parts take the colors of the reference parts they overlap most.
"""

from __future__ import annotations

import colorsys
from collections.abc import Sequence

import numpy as np

from meshseg.errors import MeshsegError
from meshseg.labels import as_labels, distinct

#: Well-separated qualitative colors for labels 0..len-1 (Tableau 10 without its gray,
#: then colors from Kelly's list of maximum contrast). Labels beyond use golden-ratio hues.
PALETTE: np.ndarray = np.array(
    [
        (0x1F, 0x77, 0xB4),  # blue
        (0xFF, 0x7F, 0x0E),  # orange
        (0x2C, 0xA0, 0x2C),  # green
        (0xD6, 0x27, 0x28),  # red
        (0x94, 0x67, 0xBD),  # purple
        (0x8C, 0x56, 0x4B),  # brown
        (0xE3, 0x77, 0xC2),  # pink
        (0x17, 0xBE, 0xCF),  # cyan
        (0xF3, 0xC3, 0x00),  # yellow
        (0x0B, 0x3D, 0x91),  # navy
        (0xA1, 0xCA, 0xF1),  # light blue
        (0xF9, 0x93, 0x79),  # salmon
        (0x00, 0x88, 0x56),  # dark green
        (0xB3, 0x44, 0x6C),  # raspberry
        (0xC2, 0xB2, 0x80),  # tan
        (0x60, 0x4E, 0x97),  # violet
        (0x8D, 0xB6, 0x00),  # yellow green
        (0x65, 0x45, 0x22),  # dark brown
        (0xFF, 0x00, 0xFF),  # magenta
        (0xBC, 0xBD, 0x22),  # olive
    ],
    dtype=np.uint8,
)

#: Color of negative labels (unlabeled faces).
UNLABELED_COLOR: tuple[int, int, int] = (170, 170, 170)

_GOLDEN = 0.6180339887498949


def _label_color(label: int) -> tuple[int, int, int]:
    """RGB of one label: palette entry, golden-ratio hue, or gray when negative."""
    if label < 0:
        return UNLABELED_COLOR
    if label < len(PALETTE):
        r, g, b = PALETTE[label]
        return int(r), int(g), int(b)
    step = label - len(PALETTE)
    hue = (0.11 + step * _GOLDEN) % 1.0
    sat = (0.85, 0.55, 0.7)[step % 3]
    val = (0.85, 0.95, 0.65)[(step // 3) % 3]
    r, g, b = colorsys.hsv_to_rgb(hue, sat, val)
    return round(r * 255), round(g * 255), round(b * 255)


def segment_colors(labels: np.ndarray | Sequence[int]) -> np.ndarray:
    """Deterministic color of each label.

    The color depends only on the label value: label ``i`` is ``PALETTE[i]`` for
    the first 20 labels, then golden-ratio hue steps; negative labels are gray.

    Parameters
    ----------
    labels : (n,) int
        Segment id per face (or any integer ids).

    Returns
    -------
    colors : (n, 3) uint8
        RGB per entry of ``labels``.
    """
    arr = as_labels(labels)
    ids, inverse = distinct(arr)
    table = np.array([_label_color(int(u)) for u in ids], dtype=np.uint8).reshape(-1, 3)
    return table[inverse]


def match_labels(labels: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Renumber ``labels`` so segments overlapping a reference segment take its id.

    Useful before rendering two segmentations of one mesh side by side: matched
    parts then share a color. The matching maximises the total number of faces
    shared by matched pairs (Hungarian assignment); unmatched segments get ids
    above the largest reference id.

    Parameters
    ----------
    labels : (n,) int
        Segmentation to renumber.
    reference : (n,) int
        Segmentation whose ids to adopt.

    Returns
    -------
    relabeled : (n,) int64
        Same partition as ``labels`` with new ids.
    """
    from scipy.optimize import linear_sum_assignment

    ours = as_labels(labels)
    ref = as_labels(reference, "reference")
    if ours.shape != ref.shape:
        raise MeshsegError(
            f"labels has {ours.size} entries but reference has {ref.size}; "
            "both must label the same faces"
        )
    ours_u, ours_i = np.unique(ours, return_inverse=True)
    ref_u, ref_i = np.unique(ref, return_inverse=True)
    overlap = np.zeros((ours_u.size, ref_u.size), dtype=np.int64)
    np.add.at(overlap, (ours_i, ref_i), 1)
    rows, cols = linear_sum_assignment(overlap, maximize=True)
    mapping = np.full(ours_u.size, -1, dtype=np.int64)
    keep = overlap[rows, cols] > 0
    mapping[rows[keep]] = ref_u[cols[keep]]
    free = np.flatnonzero(mapping < 0)
    start = int(max(ref_u.max(initial=-1), -1)) + 1
    mapping[free] = start + np.arange(free.size)
    return mapping[ours_i]
