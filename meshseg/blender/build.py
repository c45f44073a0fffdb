"""The add-on's zip, for Blender's Install from Disk (``meshseg blender-addon -o FILE.zip``).

Not part of the add-on itself: it is left out of the zip.
"""

from __future__ import annotations

import io
import re
import zipfile
from pathlib import Path

from meshseg.io.atomic import write_files_atomic

#: The add-on's folder (this package).
ADDON_DIR = Path(__file__).resolve().parent

#: The files of the package that are not the add-on's.
NOT_IN_ZIP = frozenset({"build.py"})


def addon_files() -> list[Path]:
    """The add-on's files: its manifest and modules (no caches, not this builder)."""
    files = [ADDON_DIR / "blender_manifest.toml"]
    files += sorted(p for p in ADDON_DIR.glob("*.py") if p.name not in NOT_IN_ZIP)
    return files


def manifest_version(text: str) -> str:
    """The ``version`` of a blender_manifest.toml's text."""
    match = re.search(r'^version\s*=\s*"([^"]+)"', text, flags=re.MULTILINE)
    return match.group(1) if match else ""


def addon_zip() -> bytes:
    """The zip's bytes: the add-on's files at its top level, as Blender's extensions want.

    Entries carry a fixed date, so the same files make the same zip.
    """
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for path in addon_files():
            info = zipfile.ZipInfo(path.name, date_time=(2024, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            archive.writestr(info, path.read_bytes())
    return buffer.getvalue()


def write_addon_zip(output: str | Path) -> Path:
    """Write the zip to ``output`` atomically (a temporary file, then a rename); returns it."""
    output = Path(output)
    write_files_atomic({output: addon_zip()})
    return output
