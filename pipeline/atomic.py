"""Atomic file output: write to a temporary file beside the target, then rename.

A reader never sees a half-written file, and a failure leaves the previous
file (if any) untouched. Files get the usual permissions (0666 less the
umask), not the private 0600 of a bare temporary file.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import IO

from .errors import MeshsegError


def _file_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def _temp_beside(target: Path) -> tuple[int, str]:
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.fchmod(fd, _file_mode())
    return fd, tmp


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "w") -> Iterator[IO]:
    """Open a temporary file next to ``path``; rename it onto ``path`` on success.

    Parameters
    ----------
    path : path-like
        Final destination. Its directory must exist.
    mode : {"w", "wb"}
        Text or binary mode.
    """
    target = Path(path)
    fd, tmp = _temp_beside(target)
    try:
        with os.fdopen(fd, mode) as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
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


def write_files_atomic(files: Mapping[Path, bytes | str]) -> list[Path]:
    """Write several files so that either all appear complete or none changes.

    Every file is first written to a temporary name in its directory; the
    renames happen only after all writes succeeded.

    Returns
    -------
    list of Path
        The files written, in the order given.
    """
    staged: list[tuple[str, Path]] = []
    try:
        for target, content in files.items():
            target.parent.mkdir(parents=True, exist_ok=True)
            data = content.encode() if isinstance(content, str) else content
            fd, tmp = _temp_beside(target)
            staged.append((tmp, target))
            with os.fdopen(fd, "wb") as handle:
                handle.write(data)
                handle.flush()
                os.fsync(handle.fileno())
        for tmp, target in staged:
            os.replace(tmp, target)
    except BaseException:
        for tmp, _ in staged:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
        raise
    return [target for _, target in staged]
