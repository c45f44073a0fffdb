"""The results store of a batch: ``OUTDIR/meshseg-batch.sqlite``, one row per mesh.

Only the coordinating process writes it. It runs in WAL mode and every
change is its own transaction, so killing the coordinator (even with
``SIGKILL``) loses no row that was committed: a mesh is recorded ``done``
only after its outputs were renamed into place, and a mesh that was
``running`` when its coordinator died is redone by the next run. A lock file
beside the database keeps two coordinators off the same folder.

It is a plain SQLite database; query it with any client::

    sqlite3 out/meshseg-batch.sqlite "select rel, k, seconds from meshes where status='done'"
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import sqlite3
import time
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from meshseg.errors import MeshsegError

#: File name of the database in the output folder.
STORE_NAME = "meshseg-batch.sqlite"
LOCK_NAME = ".meshseg-batch.lock"

DONE, FAILED, RUNNING, INTERRUPTED = "done", "failed", "running", "interrupted"

#: Columns of the ``meshes`` table, in order (``--csv`` writes them all).
COLUMNS = (
    "rel",  # path relative to the inputs' common root: the row's key and the outputs' place
    "input",  # the mesh file as read (absolute)
    "content_hash",  # SHA-256 of the file
    "config_hash",  # SHA-256 of the resolved config, the overrides, the seed and --render
    "status",  # done, failed, running, interrupted
    "error",  # one line, for failed meshes
    "faces",
    "k",
    "seconds",  # the pipeline's seconds
    "stage_seconds",  # JSON: seconds by stage
    "total_seconds",  # the whole task in the worker: read, pipeline, write
    "peak_memory",  # bytes: the worker's peak resident set while it ran the mesh
    "estimate",  # bytes: the planned peak the scheduler used
    "worker",  # hostname:pid
    "run_id",  # the output set's run id (its manifest <stem>.json)
    "batch",  # id of the batch run that last ran the mesh
    "attempts",  # how many times the mesh was started
    "started",  # unix time
    "finished",
)

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meshes (
    rel TEXT PRIMARY KEY, input TEXT, content_hash TEXT, config_hash TEXT,
    status TEXT, error TEXT, faces INTEGER, k INTEGER, seconds REAL, stage_seconds TEXT,
    total_seconds REAL, peak_memory INTEGER, estimate INTEGER, worker TEXT, run_id TEXT,
    batch INTEGER, attempts INTEGER DEFAULT 0, started REAL, finished REAL
);
CREATE TABLE IF NOT EXISTS batches (
    id INTEGER PRIMARY KEY AUTOINCREMENT, started REAL, finished REAL, host TEXT,
    pid INTEGER, config TEXT, config_hash TEXT, jobs INTEGER, argv TEXT
);
"""
assert all(c in _SCHEMA for c in COLUMNS)


class ResultsStore:
    """The SQLite results store of one output folder (see the module doc)."""

    def __init__(self, outdir: Path, *, create: bool = True) -> None:
        self.path = Path(outdir) / STORE_NAME
        if not create and not self.path.is_file():
            raise MeshsegError(f"{outdir}: no batch results here ({STORE_NAME} not found)")
        try:
            self.db = sqlite3.connect(self.path, timeout=30, isolation_level=None)
            self.db.row_factory = sqlite3.Row
            if create:
                self.db.execute("PRAGMA journal_mode=WAL")
                self.db.execute("PRAGMA synchronous=NORMAL")
                self.db.executescript(_SCHEMA)
        except sqlite3.DatabaseError as exc:
            raise MeshsegError(f"{self.path}: not a meshseg batch database ({exc})") from None

    def close(self) -> None:
        self.db.close()

    @contextlib.contextmanager
    def transaction(self) -> Iterator[sqlite3.Connection]:
        """One transaction: committed whole at the end of the block, or not at all."""
        self.db.execute("BEGIN IMMEDIATE")
        try:
            yield self.db
        except BaseException:
            self.db.execute("ROLLBACK")
            raise
        self.db.execute("COMMIT")

    def rows(self) -> dict[str, dict[str, Any]]:
        """Every mesh's row, by ``rel``."""
        cursor = self.db.execute(f"SELECT {', '.join(COLUMNS)} FROM meshes ORDER BY rel")
        return {row["rel"]: dict(row) for row in cursor}

    def start_batch(self, config: str, config_hash: str, jobs: int, argv: list[str]) -> int:
        """Record the start of a batch run; returns its id."""
        with self.transaction() as db:
            cursor = db.execute(
                "INSERT INTO batches (started, host, pid, config, config_hash, jobs, argv) "
                "VALUES (?, ?, ?, ?, ?, ?, ?)",
                (
                    time.time(),
                    os.uname().nodename,
                    os.getpid(),
                    config,
                    config_hash,
                    jobs,
                    json.dumps(argv),
                ),
            )
            return int(cursor.lastrowid)

    def finish_batch(self, batch: int) -> None:
        with self.transaction() as db:
            db.execute("UPDATE batches SET finished = ? WHERE id = ?", (time.time(), batch))

    def mark_running(self, batch: int, item: Mapping[str, Any]) -> None:
        """A mesh was handed to a worker (its previous result, if any, no longer counts)."""
        with self.transaction() as db:
            db.execute(
                "INSERT INTO meshes (rel, attempts) VALUES (?, 0) ON CONFLICT(rel) DO NOTHING",
                (item["rel"],),
            )
            db.execute(
                "UPDATE meshes SET input = ?, content_hash = ?, config_hash = ?, status = ?, "
                "error = NULL, estimate = ?, batch = ?, attempts = attempts + 1, started = ?, "
                "finished = NULL WHERE rel = ?",
                (
                    item["input"],
                    item["content_hash"],
                    item["config_hash"],
                    RUNNING,
                    item["estimate"],
                    batch,
                    time.time(),
                    item["rel"],
                ),
            )

    def record(self, rel: str, result: Mapping[str, Any]) -> None:
        """A mesh's outcome (``status`` done or failed, and what the worker measured)."""
        stage_seconds = result.get("stage_seconds")
        with self.transaction() as db:
            db.execute(
                "UPDATE meshes SET status = ?, error = ?, faces = ?, k = ?, seconds = ?, "
                "stage_seconds = ?, total_seconds = ?, peak_memory = ?, worker = ?, "
                "run_id = ?, finished = ? WHERE rel = ?",
                (
                    result["status"],
                    result.get("error"),
                    result.get("faces"),
                    result.get("k"),
                    result.get("seconds"),
                    None if stage_seconds is None else json.dumps(stage_seconds),
                    result.get("total_seconds"),
                    result.get("peak_memory"),
                    result.get("worker"),
                    result.get("run_id"),
                    time.time(),
                    rel,
                ),
            )

    def mark_interrupted(self, batch: int) -> int:
        """Rows of ``batch`` still running become ``interrupted`` (redone next time)."""
        with self.transaction() as db:
            cursor = db.execute(
                "UPDATE meshes SET status = ? WHERE status = ? AND batch = ?",
                (INTERRUPTED, RUNNING, batch),
            )
            return cursor.rowcount


@contextlib.contextmanager
def coordinator_lock(outdir: Path) -> Iterator[None]:
    """Hold the output folder's batch lock; a second coordinator is refused at once.

    The kernel drops the lock when its process dies, however it dies, so rows
    left ``running`` by a coordinator that no longer holds it are stale.
    """
    outdir.mkdir(parents=True, exist_ok=True)
    fd = os.open(outdir / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise MeshsegError(
                f"{outdir}: another 'meshseg batch' is writing to this folder; wait for it "
                "or give another -o"
            ) from None
        yield
    finally:
        os.close(fd)
