"""Contact sheets with captions, and PNG encoding; files are written atomically.

Pillow encodes the PNG and draws captions; it is imported by the functions
that use it, so rendering alone does not load it.
"""

from __future__ import annotations

import io
import logging
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from meshseg.errors import MeshsegError
from meshseg.io.atomic import write_bytes_atomic
from meshseg.render.raster import _check_background

if TYPE_CHECKING:  # Pillow is imported by the functions that draw or encode
    from PIL import ImageFont

logger = logging.getLogger(__name__)

_ASCII_PUNCTUATION = str.maketrans({"—": "-", "–": "-", "‘": "'", "’": "'", "“": '"', "”": '"'})


def _font(size: int) -> tuple[ImageFont.FreeTypeFont | ImageFont.ImageFont, bool]:
    """Caption font and whether it needs ASCII punctuation.

    DejaVu Sans when the system has it (it has the em dash); else Pillow's
    built-in font, scalable when Pillow has FreeType, whose glyphs stop at Latin-1.
    """
    from PIL import ImageFont

    try:
        return ImageFont.truetype("DejaVuSans.ttf", size), False
    except OSError:
        pass
    try:
        return ImageFont.load_default(size=size), True
    except (TypeError, ImportError, OSError):  # Pillow without FreeType: fixed bitmap font
        return ImageFont.load_default(), True


def _check_image(image: np.ndarray, what: str) -> np.ndarray:
    arr = np.asarray(image)
    if arr.dtype != np.uint8 or not (arr.ndim == 2 or (arr.ndim == 3 and arr.shape[2] in (3, 4))):
        raise MeshsegError(
            f"{what} must be a uint8 array of shape (H, W), (H, W, 3) or (H, W, 4), "
            f"got {arr.dtype} {arr.shape}"
        )
    return arr


def contact_sheet(
    rows: Sequence[Sequence[np.ndarray]],
    captions: Sequence[str],
    background: Sequence[int] = (255, 255, 255),
    gap: int = 8,
    font_size: int | None = None,
) -> np.ndarray:
    """Stack rows of images, each row with a caption line above it.

    Parameters
    ----------
    rows : list of list of (H, W, 3) uint8
        Images of each row, placed side by side with ``gap`` pixels between.
    captions : list of str
        One caption per row, e.g. ``"mesh 1 — ours 1-RI 0.12 | human"``.
    background : (3,) int
        Color of the gaps, padding and caption strips.
    gap : int
        Pixels between images and around rows.
    font_size : int or None
        Caption font size; default scales with the tallest image.

    Returns
    -------
    sheet : (H, W, 3) uint8
        All rows stacked, left-aligned, padded to the widest row.
    """
    bg = _check_background(background)
    if len(rows) != len(captions):
        raise MeshsegError(f"contact_sheet got {len(rows)} rows but {len(captions)} captions")
    if not rows:
        raise MeshsegError("contact_sheet needs at least one row")
    checked: list[list[np.ndarray]] = []
    for r, row in enumerate(rows):
        if len(row) == 0:
            raise MeshsegError(f"row {r} of the contact sheet has no images")
        imgs = []
        for i, img in enumerate(row):
            arr = _check_image(img, f"image {i} of row {r}")
            if arr.ndim == 2:
                arr = np.repeat(arr[..., None], 3, axis=2)
            imgs.append(arr[..., :3])
        checked.append(imgs)
    tallest = max(img.shape[0] for row in checked for img in row)
    fsize = font_size or max(12, min(40, tallest // 22))
    font, ascii_only = _font(fsize)
    strip = fsize + gap + gap // 2
    widths = [sum(img.shape[1] for img in row) + gap * (len(row) + 1) for row in checked]
    heights = [max(img.shape[0] for img in row) + strip for row in checked]
    sheet = np.empty((sum(heights) + gap, max(widths), 3), dtype=np.uint8)
    sheet[...] = bg
    top = 0
    offsets = []
    for row, height in zip(checked, heights, strict=True):
        x = gap
        for img in row:
            h, w = img.shape[:2]
            sheet[top + strip : top + strip + h, x : x + w] = img
            x += w + gap
        offsets.append(top)
        top += height
    from PIL import Image, ImageDraw

    pil = Image.fromarray(sheet)
    draw = ImageDraw.Draw(pil)
    ink = (0, 0, 0) if int(bg.astype(int).sum()) > 384 else (255, 255, 255)
    for caption, y in zip(captions, offsets, strict=True):
        text = str(caption).translate(_ASCII_PUNCTUATION) if ascii_only else str(caption)
        draw.text((gap, y + gap), text, fill=ink, font=font)
    return np.asarray(pil)


def encode_png(image: np.ndarray) -> bytes:
    """PNG bytes of an (H, W), (H, W, 3) or (H, W, 4) uint8 image."""
    from PIL import Image

    arr = _check_image(image, "image")
    buffer = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(arr)).save(buffer, format="PNG", optimize=False)
    return buffer.getvalue()


def save_png(path: str | os.PathLike[str], image: np.ndarray) -> None:
    """Write an image as PNG, atomically.

    Parameters
    ----------
    path : path-like
        Destination; its folder must exist.
    image : (H, W, 3) uint8
        Picture from :func:`render_labels` or :func:`contact_sheet`.
    """
    target = Path(path)
    if not target.parent.is_dir():
        raise MeshsegError(f"cannot write {target}: folder {target.parent} does not exist")
    write_bytes_atomic(target, encode_png(image))
    logger.info("wrote %s", target)
