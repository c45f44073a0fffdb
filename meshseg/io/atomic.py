"""Atomic file output: stage to temporary files beside the targets, then rename.

A reader never sees a half-written file, and a failure leaves the previous
file (if any) untouched. Files get the usual permissions (0666 less the
umask), not the private 0600 of a bare temporary file.

Sets of outputs (:func:`write_output_set`) go further: every file of the set
is staged first; then, holding a lock on the folder and with SIGINT and
SIGTERM held back, the previous set's manifest is removed, the files are
renamed into place, files of the previous set that the new one lacks are
removed, and the new manifest is renamed into place last. The manifest names
every file of its set with its size and SHA-256, so a folder holds either the
complete set its manifest describes, or (only after the process was killed
with SIGKILL or the machine stopped during the rename phase) no manifest.

Within :func:`hold_after_commit` the signals stay held after the renames, to
the end of the block, so that a command says one true thing: "wrote ..."
(and then ignores the signals, exit 0), or, if a signal came, only what it
wrote when interrupted.

A full disk (``ENOSPC``, ``EDQUOT``) or a file-size limit (``EFBIG``) while
staging is a :class:`~meshseg.errors.MeshsegError` naming the file; the
temporary files are removed and the previous outputs are left as they were.
"""

from __future__ import annotations

import contextlib
import contextvars
import errno
import glob
import hashlib
import json
import logging
import os
import signal
import tempfile
import threading
import time
import uuid
from collections.abc import Callable, Iterator, Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import IO, Any

from meshseg.errors import MeshsegError

try:
    import fcntl
except ImportError:  # not POSIX: commits are not serialized between processes
    fcntl = None  # type: ignore[assignment]

log = logging.getLogger(__name__)

#: errno values that mean "no room for this file": reported as such, with advice
DISK_FULL = {errno.ENOSPC, errno.EFBIG, getattr(errno, "EDQUOT", errno.ENOSPC)}
#: the signals held back while files are renamed into place
DEFERRED_SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: temporary files of a dead process older than this (seconds) are removed by the next commit
STALE_TEMP_SECONDS = 600.0

# Files renamed into place since reset_committed(): what an interrupted command did write.
_COMMITTED: list[Path] = []


def committed_files() -> list[Path]:
    """Files this process renamed into place since :func:`reset_committed`, in order."""
    return list(_COMMITTED)


def reset_committed() -> None:
    """Forget the files recorded by :func:`committed_files` (the command line does, per command)."""
    _COMMITTED.clear()


def _file_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def _temp_beside(target: Path) -> tuple[int, str]:
    """A new temporary file ``.<name>.<pid>.<random>.tmp`` in the target's folder."""
    fd, tmp = tempfile.mkstemp(
        prefix=f".{target.name}.{os.getpid()}.", suffix=".tmp", dir=target.parent
    )
    os.fchmod(fd, _file_mode())
    return fd, tmp


def _write_error(target: Path, exc: OSError, option: str) -> MeshsegError:
    """The one-line error for a file that could not be written."""
    if exc.errno in DISK_FULL:
        why = {
            errno.ENOSPC: "the disk is full",
            errno.EFBIG: "the file is larger than this system allows (file size limit)",
        }.get(exc.errno, "the disk quota is used up")
        advice = f"free some space or choose another folder with {option}"
    else:
        why = exc.strerror or str(exc)
        advice = f"check the folder or choose another with {option}"
    return MeshsegError(
        f"cannot write {target}: {why}; {advice} (nothing was changed: previous outputs are intact)"
    )


class SignalHold:
    """SIGINT and SIGTERM held back in this thread: noted, and delivered when the hold ends.

    In the main thread the handlers are replaced by ones that only take note,
    and the signals are blocked for this thread (``pthread_sigmask``); when the
    hold ends, a signal that arrived is handed to the previous handler (so
    Ctrl-C raises :class:`KeyboardInterrupt` right after it, and a default
    action such as termination happens then). In other threads, where Python
    runs no signal handlers anyway, the signals are only blocked.
    See :func:`deferred_signals` and :func:`hold_after_commit`.
    """

    def __init__(self, signals: tuple[int, ...] = DEFERRED_SIGNALS) -> None:
        self.signals = tuple(signals)
        self.active = False
        self._arrived: list[int] = []
        self._previous: dict[int, Any] = {}
        self._old_mask: set[int] | None = None
        self._finished = False

    def start(self) -> None:
        """Begin holding the signals back (nothing happens when the hold is active already)."""
        if self.active:
            return
        self.active = True
        if threading.current_thread() is threading.main_thread():
            for signum in self.signals:
                handler = signal.getsignal(signum)
                if handler is None:  # set outside Python: cannot be restored, leave it
                    continue
                self._previous[signum] = signal.signal(signum, self._note)
        if hasattr(signal, "pthread_sigmask"):
            self._old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, self.signals)

    def _note(self, signum: int, frame: Any) -> None:
        self._arrived.append(signum)

    def arrived(self) -> bool:
        """Whether one of the signals arrived since the hold began (noted or still pending)."""
        if self._arrived:
            return True
        pending = signal.sigpending() if hasattr(signal, "sigpending") else set()
        return self.active and any(signum in pending for signum in self.signals)

    def finish(self) -> None:
        """The command is done: drop what arrived, and ignore the signals from the hold's end on.

        For the moment a command has committed its outputs and said so (exit
        0, "wrote ..."): a Ctrl-C or SIGTERM after that is too late to stop
        anything, and must neither kill the process with no word nor add a
        second message. The handlers become ``SIG_IGN``, which Python keeps
        until the process exits (even through the interpreter's shutdown); the
        caller restores them if the process lives on (:func:`meshseg.cli.main`
        called from Python does).
        """
        self._finished = True

    def stop(self) -> None:
        """End the hold: unblock, restore the handlers, deliver what arrived (unless finished)."""
        if not self.active:
            return
        self.active = False
        if self._old_mask is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, self._old_mask)  # pending ones noted now
        for signum, handler in self._previous.items():
            signal.signal(signum, signal.SIG_IGN if self._finished else handler)
        arrived, previous = self._arrived, self._previous
        self._arrived, self._previous = [], {}
        if arrived and not self._finished:
            signum = signal.SIGTERM if signal.SIGTERM in arrived else arrived[0]
            handler = previous.get(signum)
            if callable(handler):
                handler(signum, None)
            elif handler == signal.SIG_DFL:
                signal.raise_signal(signum)


@contextlib.contextmanager
def deferred_signals(signals: tuple[int, ...] = DEFERRED_SIGNALS) -> Iterator[SignalHold]:
    """Hold SIGINT and SIGTERM back for the duration of the block; deliver them after it.

    Yields the :class:`SignalHold` (see it for how signals are held in the
    main thread and in others). Holds nest: an inner one delivers to the
    outer one, which notes it.
    """
    hold = SignalHold(signals)
    hold.start()
    try:
        yield hold
    finally:
        hold.stop()


# The holds of hold_after_commit() blocks, innermost last (main thread only).
_KEEP_HELD: list[SignalHold] = []


@contextlib.contextmanager
def hold_after_commit() -> Iterator[SignalHold]:
    """Within the block, signals held back by a commit stay held until the block ends.

    A commit (:func:`write_output_set`, :func:`write_files_atomic`,
    :func:`atomic_open`) holds SIGINT and SIGTERM back while it renames files
    into place. Inside this block the hold begins there and lasts to the end
    of the block, so the command can decide, uninterrupted, what to say: if
    :meth:`SignalHold.arrived`, say nothing and let the block end, which
    delivers the signal (the command then reports what it wrote, exit 130 or
    143); otherwise print "wrote ..." and call :meth:`SignalHold.finish`, after
    which the signals are ignored and the process exits 0. A signal before the
    commit interrupts as usual, and nothing was written. Outside the main
    thread the block changes nothing.
    """
    hold = SignalHold(DEFERRED_SIGNALS)
    in_main = threading.current_thread() is threading.main_thread()
    if in_main:
        _KEEP_HELD.append(hold)
    try:
        yield hold
    finally:
        if in_main:
            _KEEP_HELD.remove(hold)
        hold.stop()


@contextlib.contextmanager
def _commit_signals() -> Iterator[None]:
    """Hold signals back for a commit's renames, to their end or that of hold_after_commit."""
    if _KEEP_HELD and threading.current_thread() is threading.main_thread():
        _KEEP_HELD[-1].start()
        yield
        return
    with deferred_signals():
        yield


@contextlib.contextmanager
def _folder_lock(folder: Path) -> Iterator[int | None]:
    """Hold an exclusive ``flock`` on ``folder`` (one commit at a time in it); yield its fd.

    The folder itself is locked, so no lock file is left among the user's
    files; where a folder cannot be locked (some network file systems) a
    hidden ``.meshseg.lock`` file in it is locked instead.
    """
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        fd = None
    extra = None
    try:
        if fcntl is not None and fd is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX)
            except OSError:
                extra = os.open(folder / ".meshseg.lock", os.O_RDWR | os.O_CREAT, _file_mode())
                fcntl.flock(extra, fcntl.LOCK_EX)
        yield fd
    finally:
        for handle in (extra, fd):
            if handle is not None:
                os.close(handle)  # releases the lock


def _stage(target: Path, data: bytes, staged: list[tuple[str, Path]], option: str) -> None:
    """Write ``data`` to a new temporary file beside ``target``; append (tmp, target)."""
    try:
        fd, tmp = _temp_beside(target)
    except OSError as exc:
        raise _write_error(target, exc, option) from None
    staged.append((tmp, target))
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
    except OSError as exc:
        raise _write_error(target, exc, option) from None


def _discard(staged: list[tuple[str, Path]]) -> None:
    """Remove the temporary files that were not renamed (safe from a second Ctrl-C)."""
    with deferred_signals():
        for tmp, _ in staged:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)


def _fsync_dir(fd: int | None) -> None:
    if fd is not None:
        with contextlib.suppress(OSError):
            os.fsync(fd)


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "w", option: str = "-o") -> Iterator[IO]:
    """Open a temporary file next to ``path``; rename it onto ``path`` on success.

    Parameters
    ----------
    path : path-like
        Final destination. Its directory must exist.
    mode : {"w", "wb"}
        Text or binary mode.
    option : str
        The option that chose the destination, for the advice in errors.

    Raises
    ------
    MeshsegError
        The file could not be written (a full disk, a size limit, no
        permission); the temporary file is removed and ``path`` is untouched.
    """
    target = Path(path)
    try:
        fd, tmp = _temp_beside(target)
    except OSError as exc:
        raise _write_error(target, exc, option) from None
    try:
        try:
            with os.fdopen(fd, mode) as handle:
                yield handle
                handle.flush()
                os.fsync(handle.fileno())
        except OSError as exc:
            raise _write_error(target, exc, option) from None
        with _commit_signals():
            os.replace(tmp, target)
            _COMMITTED.append(target)
    except BaseException:
        _discard([(tmp, target)])
        raise


def check_output_dir(folder: str | os.PathLike[str], option: str = "-o") -> Path:
    """Check, before any work, that outputs can be written into ``folder``.

    The folder may not exist yet (it is made when the outputs are written),
    but no part of its path may be a file, and the nearest folder that exists
    must take a new file: one is created and removed again to find out.

    Raises
    ------
    MeshsegError
        Naming the folder, the part of the path in the way, and what to do.
    """
    target = Path(folder)
    existing = target
    while not existing.exists():
        if existing.parent == existing:
            break
        existing = existing.parent
    if existing.exists() and not existing.is_dir():
        where = "is a file" if existing == target else f"has a file in its path: {existing}"
        raise MeshsegError(
            f"cannot write outputs to {str(target)!r}: it {where}; give a folder with {option}"
        )
    try:
        fd, probe = tempfile.mkstemp(prefix=".meshseg-probe.", dir=existing)
    except OSError as exc:
        raise MeshsegError(
            f"cannot write outputs to {str(target)!r}: {existing} does not take new files "
            f"({exc.strerror}); give a writable folder with {option}"
        ) from None
    os.close(fd)
    os.unlink(probe)
    return target


def write_text_atomic(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    with atomic_open(path, "w") as handle:
        handle.write(text)


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_open(path, "wb") as handle:
        handle.write(data)


def _as_bytes(content: bytes | str) -> bytes:
    return content.encode() if isinstance(content, str) else bytes(content)


def _make_dirs(folder: Path, option: str) -> None:
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _write_error(folder, exc, option) from None


def write_files_atomic(files: Mapping[Path, bytes | str], option: str = "-o") -> list[Path]:
    """Write several files so that either all appear complete or none changes.

    Every file is first written to a temporary name in its directory; the
    renames happen only after all writes succeeded, with SIGINT and SIGTERM
    held back until the last one is done.

    Parameters
    ----------
    files : mapping of Path to bytes or str
        Destinations and contents (str is written as UTF-8).
    option : str
        The option that chose the destinations, for the advice in errors.

    Returns
    -------
    list of Path
        The files written, in the order given.

    Raises
    ------
    MeshsegError
        A file could not be written (a full disk, a size limit, no
        permission): no destination was changed and no temporary file is left.
    """
    staged: list[tuple[str, Path]] = []
    try:
        for target, content in files.items():
            target = Path(target)
            _make_dirs(target.parent, option)
            _stage(target, _as_bytes(content), staged, option)
        with _commit_signals():
            for tmp, target in staged:
                os.replace(tmp, target)
                _COMMITTED.append(target)
    except BaseException:
        _discard(staged)
        raise
    return [target for _, target in staged]


# ---------------------------------------------------------------------------
# Sets of outputs with a manifest

# The check of replace_check(): called under the folder's lock before a set is replaced.
_REPLACE_CHECK: contextvars.ContextVar[Callable[[Path], None] | None] = contextvars.ContextVar(
    "meshseg_replace_check", default=None
)


@contextlib.contextmanager
def replace_check(check: Callable[[Path], None]) -> Iterator[None]:
    """Within the block, :func:`write_output_set` calls ``check(manifest_path)`` before a commit.

    It is called holding the folder's lock, with the path of the manifest the
    set will replace (which may not exist), before anything is renamed: what
    it reads there cannot change before the commit. Raising (a
    :class:`~meshseg.errors.MeshsegError`) refuses the commit; the staged
    files are removed and the folder is left as it was. ``meshseg segment``
    refuses so to replace a set made from another input
    (:func:`meshseg.cli.check_set_input`).
    """
    token = _REPLACE_CHECK.set(check)
    try:
        yield
    finally:
        _REPLACE_CHECK.reset(token)


def _plain_name(name: str) -> bool:
    return bool(name) and name not in (".", "..") and "/" not in name and os.sep not in name


def _set_name(name: str) -> bool:
    """A name a set may hold: a plain file name, or one in subfolders (``a.parts/part_0.ply``).

    Relative, ``/``-separated, every part a plain name (no ``.``, ``..`` or empty part).
    """
    return bool(name) and all(_plain_name(part) for part in name.split("/"))


def _inside(folder: Path, path: Path) -> bool:
    """Whether ``path`` (resolved, symlinks followed) lies in ``folder``."""
    try:
        path.resolve().relative_to(folder.resolve())
    except (OSError, ValueError):
        return False
    return True


def _default_manifest(outputs: Mapping[str, Any]) -> str:
    return json.dumps({"outputs": outputs}, indent=2) + "\n"


def read_manifest(path: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The ``outputs`` record of a manifest written by :func:`write_output_set`, or None.

    None when the file is missing, is not JSON, or holds no well-formed
    ``outputs`` record (``run_id`` and ``files``, each file a ``name`` with
    ``bytes`` and ``sha256``; a name is a plain file name or a relative path
    into subfolders, ``a.parts/part_0.ply``, never ``..``): such a file is
    not treated as a manifest.
    """
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    outputs = data.get("outputs") if isinstance(data, dict) else None
    if not isinstance(outputs, dict) or not isinstance(outputs.get("files"), list):
        return None
    for entry in outputs["files"]:
        if not (
            isinstance(entry, dict)
            and isinstance(entry.get("name"), str)
            and _set_name(entry["name"])
            and isinstance(entry.get("bytes"), int)
            and isinstance(entry.get("sha256"), str)
        ):
            return None
    return outputs


def file_sha256(path: str | os.PathLike[str]) -> str:
    """SHA-256 of a file's bytes (hex), read in 1 MiB blocks."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def check_output_set(folder: str | os.PathLike[str], manifest_name: str) -> list[str]:
    """Check a folder's set of outputs against its manifest; return the problems (none: complete).

    Parameters
    ----------
    folder : path-like
    manifest_name : str
        File name of the manifest in ``folder`` (for ``meshseg segment``:
        ``<stem>.json``).
    """
    folder = Path(folder)
    outputs = read_manifest(folder / manifest_name)
    if outputs is None:
        return [f"{folder / manifest_name}: missing or not a manifest"]
    problems = []
    for entry in outputs["files"]:
        path = folder / entry["name"]
        if not path.is_file():
            problems.append(f"{path}: missing")
        elif path.stat().st_size != entry["bytes"] or file_sha256(path) != entry["sha256"]:
            problems.append(f"{path}: not the file of run {outputs.get('run_id')}")
    return problems


def _matches(path: Path, entry: Mapping[str, Any]) -> bool:
    """Whether ``path`` is still the file a manifest entry describes."""
    try:
        if path.is_symlink() or not path.is_file() or path.stat().st_size != entry["bytes"]:
            return False
        return file_sha256(path) == entry["sha256"]
    except OSError:
        return False


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    return True


def _remove_stale_temps(folder: Path, names: list[str]) -> None:
    """Remove temporary files of these names left by processes that died long ago."""
    now = time.time()
    for name in names:
        where, _, name = name.rpartition("/")  # a file in a subfolder: its temps are there
        for tmp in (folder / where).glob(glob.escape(f".{name}.") + "*.tmp"):
            parts = tmp.name[len(name) + 2 :].split(".")
            if len(parts) != 3 or not parts[0].isdigit():
                continue
            pid = int(parts[0])
            try:
                old = now - tmp.stat().st_mtime > STALE_TEMP_SECONDS
            except OSError:
                continue
            if pid != os.getpid() and old and not _pid_alive(pid):
                with contextlib.suppress(OSError):
                    tmp.unlink()
                    log.info("removed %s, left by an interrupted run", tmp)


def write_output_set(
    folder: str | os.PathLike[str],
    files: Mapping[str | os.PathLike[str], bytes | str],
    manifest_name: str,
    manifest: Callable[[dict[str, Any]], bytes | str] | None = None,
    *,
    option: str = "-o",
    run_id: str | None = None,
) -> list[Path]:
    """Write a set of outputs that appears complete or not at all, replacing the previous set.

    Parameters
    ----------
    folder : path-like
        Where the set goes (made if missing). Other files in it are left alone.
    files : mapping of name (or path in ``folder``) to bytes or str
        The files of the set, except the manifest. A name (a ``str``) is a
        file name in ``folder``, or a relative ``/``-separated path into
        subfolders of it (``a.parts/part_0.ply``), which are made when
        missing and removed again when a later set leaves them empty; a
        :class:`~pathlib.Path` is a file's path, which must lie in ``folder``
        (in a subfolder or not).
    manifest_name : str
        File name of the manifest, renamed into place last.
    manifest : callable, optional
        Gets the ``outputs`` record (``run_id``, ``written``, and ``files``: name,
        bytes and sha256 of each file) and returns the manifest's content, a JSON
        object holding that record under the key ``"outputs"``. Default: just
        that object. (``meshseg segment`` puts it in its ``<stem>.json`` report.)
    option : str
        The option that chose the folder, for the advice in errors.
    run_id : str, optional
        Identifies this run in the manifest (default: a random UUID).

    Returns
    -------
    list of Path
        The files written, the manifest last.

    Raises
    ------
    MeshsegError
        A file could not be staged (a full disk, a size limit, no permission):
        the previous set is untouched and no temporary file is left. Or a
        rename failed half-way (rare: the folder changed under the run); the
        message says the folder then holds no complete set.

    Notes
    -----
    The commit, under an exclusive lock on the folder so that concurrent runs
    commit one after the other (the later one's set wins whole; the check of
    :func:`replace_check`, if any, is called first), with SIGINT
    and SIGTERM held back (:func:`deferred_signals`): remove the old manifest,
    rename every staged file into place, remove the files the old manifest
    lists that the new set lacks (only those still as the old run wrote them),
    rename the manifest into place, fsync the folder.
    """
    folder = Path(folder)
    names: dict[str, bytes] = {}
    for key, content in files.items():
        name = _name_in(folder, key)
        if not _set_name(name) or name == manifest_name:
            raise ValueError(f"bad output name {name!r}")
        names[name] = _as_bytes(content)
    if not _plain_name(manifest_name):
        raise ValueError(f"bad manifest name {manifest_name!r}")
    outputs: dict[str, Any] = {
        "run_id": run_id or uuid.uuid4().hex,
        "written": datetime.now(UTC).isoformat(timespec="seconds"),
        "files": [
            {"name": name, "bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}
            for name, data in names.items()
        ],
    }
    manifest_data = _as_bytes((manifest or _default_manifest)(outputs))

    _make_dirs(folder, option)
    staged: list[tuple[str, Path]] = []
    made: list[Path] = []  # subfolders this call made: removed again if it fails
    try:
        for name, data in names.items():
            _make_subfolders(folder, name, made, option)
            _stage(folder / name, data, staged, option)
        _stage(folder / manifest_name, manifest_data, staged, option)
        with _folder_lock(folder) as dir_fd:
            check = _REPLACE_CHECK.get()
            if check is not None:
                check(folder / manifest_name)
            with _commit_signals():
                _commit(folder, staged, manifest_name, set(names))
                _fsync_dir(dir_fd)
                _fsync_subfolders(folder, names)
    except BaseException:
        _discard(staged)
        _remove_empty(made)
        raise
    return [target for _, target in staged]


def _name_in(folder: Path, key: str | os.PathLike[str]) -> str:
    """The set's name of a file given by name (``str``) or by path (in ``folder``)."""
    if isinstance(key, str):
        return key
    path = Path(key)
    try:
        relative = path.absolute().relative_to(folder.absolute())
    except ValueError:
        try:
            relative = path.resolve().relative_to(folder.resolve())
        except ValueError:
            raise ValueError(f"{path} is not a file in {folder}") from None
    return relative.as_posix()


def _fsync_subfolders(folder: Path, names: Mapping[str, bytes]) -> None:
    """Flush the renames into the set's subfolders too (the folder's own: :func:`_fsync_dir`)."""
    for where in sorted({name.rpartition("/")[0] for name in names} - {""}):
        with contextlib.suppress(OSError):
            fd = os.open(folder / where, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
            try:
                os.fsync(fd)
            finally:
                os.close(fd)


def _make_subfolders(folder: Path, name: str, made: list[Path], option: str) -> None:
    """Make the subfolders of a set's file name that are missing; note them in ``made``."""
    current = folder
    for part in name.split("/")[:-1]:
        current = current / part
        if current.is_dir():
            continue
        try:
            current.mkdir()
        except OSError as exc:
            raise _write_error(current, exc, option) from None
        made.append(current)


def _remove_empty(folders: list[Path]) -> None:
    """Remove these folders, deepest first, where they are empty (others are left)."""
    for path in sorted(folders, key=lambda p: len(p.parts), reverse=True):
        with contextlib.suppress(OSError):
            path.rmdir()


def _commit(folder: Path, staged: list[tuple[str, Path]], manifest_name: str, new: set) -> None:
    """The rename phase of :func:`write_output_set` (lock held, signals deferred)."""
    manifest_path = folder / manifest_name
    old = read_manifest(manifest_path)
    _remove_stale_temps(folder, [*new, manifest_name])
    current = manifest_name
    try:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(manifest_path)
        for tmp, target in staged[:-1]:
            current = target.name
            os.replace(tmp, target)
            _COMMITTED.append(target)
        emptied: set[Path] = set()
        for entry in (old or {}).get("files", []):
            name = entry["name"]
            if name in new or name == manifest_name:
                continue
            path = folder / name
            if _inside(folder, path) and _matches(path, entry):
                current = name
                path.unlink()
                emptied.update(
                    folder.joinpath(*name.split("/")[:i]) for i in range(1, name.count("/") + 1)
                )
            elif path.exists():
                log.warning("kept %s: listed by the previous run but changed since", path)
        _remove_empty(sorted(emptied))  # the old set's subfolders the new one left empty
        current = manifest_name
        os.replace(staged[-1][0], manifest_path)
        _COMMITTED.append(manifest_path)
    except OSError as exc:
        raise MeshsegError(
            f"writing the outputs in {folder} failed at {current} ({exc.strerror or exc}); "
            f"the folder holds no complete set of them now (no {manifest_name}); run again"
        ) from None
