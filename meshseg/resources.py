"""Memory a run may use, checked before the large arrays are allocated.

A dense face-by-face matrix on 50,000 faces takes 10 GB; a Nyström
embedding of a 3-million-face mesh with 4,000 landmarks takes 100 GB. Rather
than let the operating system kill the run (or swap the machine to a halt),
each stage that allocates such arrays first asks :func:`check_memory`, which
refuses with the figure and what to do when the estimate exceeds the memory
this process can get.

The memory available is the smallest of: the system's available memory
(``MemAvailable`` in ``/proc/meminfo``), the room left under the cgroup's
limit (containers), and the room left under the address-space limit
(``ulimit -v``). ``MESHSEG_MEMORY_LIMIT`` (bytes, or with a ``K``/``M``/``G``
suffix) lowers it further, for a machine shared with other work.
"""

from __future__ import annotations

import os
import resource
from pathlib import Path

from meshseg.errors import StageError

#: Environment variable capping the memory a run may plan to use.
LIMIT_VARIABLE = "MESHSEG_MEMORY_LIMIT"

_SUFFIXES = {"": 1, "K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}


def _read_int(path: Path) -> int | None:
    try:
        text = path.read_text().strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None


def _meminfo(key: str) -> int | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith(key + ":"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def _own_virtual_size() -> int:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return 0


def parse_size(text: str) -> int:
    """Bytes in ``text``: a number with an optional K, M, G or T suffix (powers of 1024).

    Raises
    ------
    ValueError
        When ``text`` is not such a size.
    """
    value = text.strip().upper().removesuffix("B")
    suffix = value[-1:] if value[-1:] in _SUFFIXES and value[-1:] else ""
    number = float(value[: len(value) - len(suffix)])
    if not number >= 0:
        raise ValueError(text)
    return int(number * _SUFFIXES[suffix])


def available_memory() -> int | None:
    """Bytes this process can still allocate, or None when nothing is known.

    Raises
    ------
    StageError
        When ``MESHSEG_MEMORY_LIMIT`` is set but is not a size.
    """
    candidates: list[int] = []
    system = _meminfo("MemAvailable")
    if system is not None:
        candidates.append(system)
    cgroup_max = _read_int(Path("/sys/fs/cgroup/memory.max"))
    if cgroup_max is not None:
        used = _read_int(Path("/sys/fs/cgroup/memory.current")) or 0
        candidates.append(max(cgroup_max - used, 0))
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft != resource.RLIM_INFINITY:
        candidates.append(max(soft - _own_virtual_size(), 0))
    setting = os.environ.get(LIMIT_VARIABLE)
    if setting:
        try:
            candidates.append(parse_size(setting))
        except (ValueError, IndexError):
            raise StageError(
                f"{LIMIT_VARIABLE}={setting!r} is not a size; give bytes or a number with "
                "K, M or G (e.g. 8G)"
            ) from None
    return min(candidates) if candidates else None


def gigabytes(n_bytes: float) -> str:
    """``n_bytes`` as a short figure in GB (``"12.3 GB"``)."""
    return f"{n_bytes / 1e9:.1f} GB" if n_bytes >= 1e9 else f"{n_bytes / 1e6:.0f} MB"


def check_memory(needed: int, what: str, advice: str) -> None:
    """Refuse, before allocating, work that needs more memory than is available.

    Parameters
    ----------
    needed : int
        Estimated peak bytes of the work.
    what : str
        What needs it, e.g. ``"the dense distance matrices of 60000 faces"``.
    advice : str
        What to do instead.

    Raises
    ------
    StageError
        Naming the estimate, the memory available and the advice.
    """
    available = available_memory()
    if available is not None and needed > available:
        raise StageError(
            f"{what} would need about {gigabytes(needed)} of memory, but "
            f"{gigabytes(available)} is available; {advice}"
        )
