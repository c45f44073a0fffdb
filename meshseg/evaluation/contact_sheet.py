"""The contact sheet: each mesh rendered with our labels next to a matched human segmentation.

:func:`render_pair` draws one mesh (ours | the human segmentation with our
segment count, its labels matched to ours) and :func:`sheet_png` puts the
meshes' pictures together into ``contact_sheet.png``. :mod:`meshseg.render`
is imported only here, and only when a sheet is drawn.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from meshseg.evaluation.plan import segment_count

if TYPE_CHECKING:
    import trimesh

    from meshseg.evaluation.run import MeshOutcome

#: Views and pixels per view of the contact sheet.
SHEET_VIEWS: tuple[str, ...] = ("front", "iso")
SHEET_SIZE = 256


def render_pair(
    mesh: trimesh.Trimesh,
    ours: np.ndarray,
    humans: Sequence[np.ndarray],
    counts: Sequence[int],
    names: Sequence[str],
    row: Mapping[str, Any],
    views: Sequence[str] = SHEET_VIEWS,
    size: int = SHEET_SIZE,
) -> tuple[list[np.ndarray], str]:
    """One mesh's pictures for the sheet: ours and the first human segmentation of our count.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The mesh, n faces.
    ours : (n,) int64
        Our labels.
    humans : sequence of (n,) int64
        The human segmentations; the first with our segment count is shown
        (the first of all when none has it), its labels matched to ours.
    counts : sequence of int
        Segment count of each of ``humans``.
    names : sequence of str
        Name of each of ``humans`` (its file's stem), for the caption.
    row : mapping
        The mesh's row (``id``, ``category``, ``RI``), for the caption.
    views : sequence of str
    size : int
        Pixels of each view.

    Returns
    -------
    images : list of (H, W, 3) uint8
        Ours, then the human segmentation.
    caption : str
    """
    from meshseg.render import match_labels, render_mesh_labels

    k = segment_count(ours)
    j = next((i for i, c in enumerate(counts) if c == k), 0)
    human = match_labels(humans[j], ours)
    images = [
        render_mesh_labels(mesh, ours, views=views, size=size),
        render_mesh_labels(mesh, human, views=views, size=size),
    ]
    caption = (
        f"{row['id']} {row['category']}: meshseg k={k}, 1-RI {row['RI']:.3f} "
        f"| human {names[j]} ({counts[j]} segments)"
    )
    return images, caption


def sheet_png(outcomes: Sequence[MeshOutcome]) -> bytes | None:
    """``contact_sheet.png`` of the meshes that have pictures, None when none has.

    Parameters
    ----------
    outcomes : sequence of MeshOutcome
        In sheet order; ``images`` and ``caption`` as :func:`render_pair` gives them.
    """
    from meshseg.render import contact_sheet, encode_png

    shown = [o for o in outcomes if o.images]
    if not shown:
        return None
    return encode_png(contact_sheet([o.images for o in shown], [o.caption for o in shown]))
