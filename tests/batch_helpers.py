"""What the batch tests share: small meshes to segment and the rows of a results store."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import trimesh

from meshseg.batch.store import STORE_NAME

#: A fast config for many small meshes.
CONFIG = ["-c", "paper"]


def capsule(count: int) -> trimesh.Trimesh:
    """A capsule whose size and face count grow with ``count`` (about 2 count^2 faces)."""
    return trimesh.creation.capsule(height=1.0 + count / 20, radius=0.4, count=[count, count])


def rows(outdir: Path) -> dict[str, dict]:
    """Every row of ``outdir``'s results store, by the mesh's relative path, read with sqlite3."""
    db = sqlite3.connect(outdir / STORE_NAME)
    db.row_factory = sqlite3.Row
    try:
        return {r["rel"]: dict(r) for r in db.execute("SELECT * FROM meshes")}
    finally:
        db.close()
