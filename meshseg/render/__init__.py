"""Headless pictures of a mesh colored by segment, and the colors every output shares.

No display, OpenGL or VTK: :mod:`~meshseg.render.raster` rasterizes triangles
in numpy with a software z-buffer; :mod:`~meshseg.render.colors` gives every
label its color (the PNGs, the viewer, the glTF export and the Blender add-on
use the same); :mod:`~meshseg.render.views` names the views and up axes; and
:mod:`~meshseg.render.sheet` lays pictures out in a captioned contact sheet
and writes PNG files atomically. The names below are the package's public
ones.
"""

from __future__ import annotations

from meshseg.render.colors import PALETTE, UNLABELED_COLOR, match_labels, segment_colors
from meshseg.render.raster import (
    RENDER_BYTES_PER_PIXEL,
    face_id_image,
    render_face_colors,
    render_labels,
    render_mesh_labels,
)
from meshseg.render.sheet import contact_sheet, encode_png, save_png
from meshseg.render.views import (
    DEFAULT_VIEWS,
    UP_AXES,
    VIEWS,
    resolve_views,
    up_rotation,
    view_rotation,
)

__all__ = [
    "DEFAULT_VIEWS",
    "PALETTE",
    "RENDER_BYTES_PER_PIXEL",
    "UNLABELED_COLOR",
    "UP_AXES",
    "VIEWS",
    "contact_sheet",
    "encode_png",
    "face_id_image",
    "match_labels",
    "render_face_colors",
    "render_labels",
    "render_mesh_labels",
    "resolve_views",
    "save_png",
    "segment_colors",
    "up_rotation",
    "view_rotation",
]
