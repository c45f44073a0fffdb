"""A segmentation run in a process of its own, watched from Blender's main thread.

Nothing here imports ``bpy`` or meshseg: the add-on hands over the mesh's
arrays, :class:`Job` writes them as a binary PLY (one face per polygon, in
order) and runs :mod:`worker` on it with the Python that has meshseg. The
worker reads the file as ``meshseg segment`` reads a file, so its labels are
the command line's on the same mesh. The worker reports each stage as a JSON
line on its standard output; a thread reads them into a queue that the
operator drains from a timer, so Blender's interface never waits for the run.
Stopping the run ends the process at once.
"""

from __future__ import annotations

import collections
import json
import os
import queue
import shutil
import subprocess
import sys
import tempfile
import threading
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

#: The worker script, run by path (it is part of the add-on and of meshseg.blender).
WORKER = Path(__file__).resolve().parent / "worker.py"


class JobError(Exception):
    """A run that failed, with its one-line message."""


def ply_bytes(vertices: np.ndarray, corners: np.ndarray, sizes: np.ndarray) -> bytes:
    """A binary little-endian PLY of polygons, in the given order.

    Parameters
    ----------
    vertices : (n, 3) float
        Positions, written as float32 (Blender's own precision, so nothing is rounded).
    corners : (sum(sizes),) int
        The polygons' vertex indices, one polygon after the other.
    sizes : (f,) int
        Corners of each polygon.

    Returns
    -------
    bytes
        The file: face ``i`` is polygon ``i``, its corners in the given order.
    """
    vertices = np.ascontiguousarray(vertices, dtype="<f4").reshape(-1, 3)
    corners = np.asarray(corners, dtype="<i4").ravel()
    sizes = np.asarray(sizes, dtype="<i4").ravel()
    starts = np.zeros(len(sizes), dtype=np.int64)
    np.cumsum(sizes[:-1], out=starts[1:])
    records = np.insert(corners, starts, sizes) if len(sizes) else corners
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment written by the meshseg Blender add-on\n"
        f"element vertex {len(vertices)}\nproperty float x\nproperty float y\nproperty float z\n"
        f"element face {len(sizes)}\nproperty list int int vertex_indices\nend_header\n"
    )
    return header.encode("ascii") + vertices.tobytes() + records.astype("<i4").tobytes()


#: The worker's environment variable naming the add-on's site-packages folder.
SITE_PACKAGES_VARIABLE = "MESHSEG_BLENDER_SITE_PACKAGES"


def worker_env(site_packages: str = "") -> dict[str, str]:
    """The worker's environment: the site-packages folder (if given) for it to put first.

    The worker adds the folder as a site directory (:func:`site.addsitedir`),
    so its ``.pth`` files count, as they do for the Python that owns it: an
    editable install of meshseg is found there too.
    """
    env = dict(os.environ)
    env.pop(SITE_PACKAGES_VARIABLE, None)
    if site_packages:
        env[SITE_PACKAGES_VARIABLE] = os.path.expanduser(site_packages)
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


def python_command(python: str = "") -> list[str]:
    """The interpreter that runs the worker: ``python`` if given, else Blender's own."""
    if python:
        path = Path(os.path.expanduser(python))
        if not path.is_file():
            raise JobError(
                f"meshseg: the add-on's Python {str(path)!r} does not exist; fix the path in "
                "Preferences > Add-ons > meshseg, or leave it empty for Blender's own Python"
            )
        return [str(path)]
    if not sys.executable or "python" not in Path(sys.executable).name.lower():
        raise JobError(
            f"meshseg: Blender's Python interpreter was not found (sys.executable is "
            f"{sys.executable!r}); set a Python that has meshseg in Preferences > Add-ons > meshseg"
        )
    return [sys.executable]


def query_worker(python: str = "", site_packages: str = "", timeout: float = 60.0) -> dict:
    """What the worker's meshseg says of itself: its configs, version, folder and Python.

    Returns ``{"error": message}`` when the worker cannot run or meshseg cannot be imported.
    """
    try:
        done = subprocess.run(
            [*python_command(python), str(WORKER), "--list-configs"],
            capture_output=True,
            text=True,
            env=worker_env(site_packages),
            timeout=timeout,
        )
    except JobError as exc:
        return {"error": str(exc)}
    except (OSError, subprocess.SubprocessError) as exc:
        return {"error": f"meshseg: cannot start the worker: {exc}"}
    for line in done.stdout.splitlines():
        if line.startswith("{"):
            try:
                event = json.loads(line)
            except ValueError:
                continue
            if "configs" in event or "error" in event:
                return event
    last = done.stderr.strip().splitlines()[-1:] or ["no message"]
    return {"error": one_line(f"meshseg: the worker failed (exit {done.returncode}): {last[0]}")}


def list_configs(python: str = "", site_packages: str = "") -> list[str]:
    """Names of meshseg's shipped configs, as the worker's meshseg lists them ([] if it cannot)."""
    return [str(name) for name in query_worker(python, site_packages).get("configs", [])]


def find_meshseg(python: str = "", site_packages: str = "") -> str:
    """One line: which meshseg the add-on runs, or (starting ``meshseg: ``) why it cannot."""
    event = query_worker(python, site_packages)
    if "error" in event:
        return one_line(event["error"])
    return f"meshseg {event.get('version')} in {event.get('folder')} (Python {event.get('python')})"


@dataclass
class Progress:
    """Where a run is: ``done`` of ``total`` stages, and the ones running now.

    The stages that run per connected component start together (stages
    ``start`` to ``end``, ``first`` to ``last`` by name) and end together,
    once every component went through them; ``components`` counts those done.
    """

    total: int = 0
    done: int = 0
    start: int = 0
    end: int = -1
    first: str = ""
    last: str = ""
    components: tuple[int, int] = (0, 0)

    def begin(self, index: int, name: str, total: int) -> None:
        """Stage ``index`` (of ``total``) started."""
        self.total = total
        if self.end < self.done:  # nothing running: a new group of stages
            self.start, self.first, self.components = index, name, (0, 0)
        self.end, self.last = index, name

    def finish(self, index: int) -> None:
        """Stage ``index`` ended."""
        self.done = max(self.done, index + 1)

    def fraction(self) -> float:
        """The part of the run done, 0..1; it never goes back."""
        if not self.total:
            return 0.0
        done, of = self.components
        running = self.start + (self.end - self.start + 1) * (done / of if of else 0.0)
        return min(1.0, max(self.done, running) / self.total)

    def text(self) -> str:
        """One line for Blender's status bar."""
        if not self.total:
            return "meshseg: starting (Esc to stop)"
        if self.end < self.done:
            where = f"{self.done}/{self.total} stages done"
        elif self.end > self.start:
            where = (
                f"stages {self.start + 1}-{self.end + 1}/{self.total} ({self.first}..{self.last})"
            )
        else:
            where = f"stage {self.start + 1}/{self.total} ({self.first})"
        done, of = self.components
        if of > 1:
            where += f", component {done}/{of}"
        return f"meshseg: {where} - {100 * self.fraction():.0f} % (Esc to stop)"


@dataclass
class Outcome:
    """A finished run: one label per polygon, the levels of a hierarchical run, the palette.

    Attributes
    ----------
    labels : (f,) int32
        Part of every polygon, as the ``.seg`` of ``meshseg segment`` on the same mesh.
    levels : (d, f) int32
        Part of every polygon at each level of the tree (hierarchical configs; else (0, f)).
    colors : (k, 3) uint8
        sRGB color of each part (meshseg's palette).
    report : dict
        What the worker said when it finished (k, seconds, config).
    """

    labels: np.ndarray
    levels: np.ndarray
    colors: np.ndarray
    report: dict = field(default_factory=dict)


class Job:
    """One segmentation run in a worker process.

    Parameters
    ----------
    vertices, corners, sizes
        The mesh (see :func:`ply_bytes`).
    config : str
        A shipped config's name or a config file.
    k : int
        Number of parts; 0 leaves it to the config (automatic).
    python, site_packages : str
        The add-on's preferences (:func:`python_command`, :func:`worker_env`).
    """

    def __init__(
        self,
        vertices: np.ndarray,
        corners: np.ndarray,
        sizes: np.ndarray,
        config: str,
        k: int = 0,
        python: str = "",
        site_packages: str = "",
    ) -> None:
        self.folder = Path(tempfile.mkdtemp(prefix="meshseg-blender-"))
        self.progress = Progress()
        self.outcome: Outcome | None = None
        self.error: str | None = None
        self._events: queue.Queue = queue.Queue()
        self._stderr: collections.deque[str] = collections.deque(maxlen=20)
        try:
            (self.folder / "mesh.ply").write_bytes(ply_bytes(vertices, corners, sizes))
            np.save(self.folder / "sizes.npy", np.asarray(sizes, dtype=np.int32))
            mesh = str(self.folder / "mesh.ply")
            command = [*python_command(python), str(WORKER), "--mesh", mesh, "--config", config]
            command += ["--k", str(int(k)), "--out", str(self.folder)]
            self.process = subprocess.Popen(
                command,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                stdin=subprocess.DEVNULL,
                text=True,
                encoding="utf-8",
                errors="replace",
                env=worker_env(site_packages),
            )
        except OSError as exc:
            self.cleanup()
            raise JobError(f"meshseg: cannot start the worker: {exc.strerror or exc}") from None
        except JobError:
            self.cleanup()
            raise
        self._threads = [
            threading.Thread(target=self._read_events, daemon=True),
            threading.Thread(target=self._read_stderr, daemon=True),
        ]
        for thread in self._threads:
            thread.start()

    def _read_events(self) -> None:
        for line in self.process.stdout:
            if line.startswith("{"):
                try:
                    self._events.put(json.loads(line))
                except ValueError:
                    continue
        self._events.put({"eof": True})

    def _read_stderr(self) -> None:
        for line in self.process.stderr:
            if line.strip():
                self._stderr.append(line.rstrip())

    def poll(self) -> bool:
        """Take the worker's news; True once the run has ended (see outcome, error)."""
        while True:
            try:
                event = self._events.get_nowait()
            except queue.Empty:
                return False
            if self._take(event):
                return True

    def wait(self, on_progress=None) -> Outcome:
        """Block until the run ends; returns its outcome or raises :class:`JobError`."""
        while True:
            event = self._events.get()
            ended = self._take(event)
            if on_progress is not None and not ended:
                on_progress(replace(self.progress))
            if ended:
                break
        if self.error is not None:
            raise JobError(self.error)
        assert self.outcome is not None
        return self.outcome

    def _take(self, event: dict) -> bool:
        if "before" in event:
            self.progress.begin(int(event["index"]), str(event["before"]), int(event["total"]))
        elif "after" in event:
            self.progress.finish(int(event["index"]))
        elif "components" in event:
            self.progress.components = (int(event["components"]), int(event["of"]))
        elif "error" in event:
            self.error = one_line(event["error"])
        elif "done" in event:
            self._load(event["done"])
        elif "eof" in event:
            self.process.wait()
            if self.error is None and self.outcome is None:
                last = self._stderr[-1] if self._stderr else "no message"
                self.error = one_line(
                    f"meshseg: the worker stopped (exit code {self.process.returncode}): {last}"
                )
            self.cleanup()
            return True
        return False

    def _load(self, report: dict) -> None:
        try:
            with np.load(self.folder / "result.npz") as data:
                self.outcome = Outcome(
                    data["labels"].astype(np.int32),
                    data["levels"].astype(np.int32),
                    data["colors"].astype(np.uint8),
                    report,
                )
        except (OSError, KeyError, ValueError) as exc:
            self.error = f"meshseg: the worker's result cannot be read: {exc}"

    def cancel(self) -> None:
        """Stop the run now (its files go with it)."""
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self.cleanup()

    def cleanup(self) -> None:
        """Remove the run's temporary folder."""
        shutil.rmtree(self.folder, ignore_errors=True)


def one_line(text: str) -> str:
    """A message on one line: its lines joined with '; ', spaces collapsed."""
    lines = [" ".join(line.split()) for line in str(text).splitlines()]
    joined = "; ".join(line for line in lines if line)
    return joined.replace(":;", ":")
