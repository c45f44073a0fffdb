"""The data set: Princeton-style folders, their meshes, human segmentations and meta tables.

A Princeton-style folder (Chen, Golovinskiy & Funkhouser 2009) holds::

    off/<id>.off                         the meshes
    seg/Benchmark/<id>/<id>_<j>.seg      every human segmentation of mesh <id>
    meta/util__parameters__nSeg-ByModel.txt   (optional) line i = k "from model" of mesh i

:func:`scan_dataset` finds the meshes and segmentations of one or more such
folders (a :class:`Dataset` of :class:`MeshEntry`), :func:`read_model_k` reads
the ``nSeg-ByModel`` table, :func:`category_of` names a mesh's category and
:func:`fold_of` its cross-validation fold; :func:`parse_ids` reads ``--ids``.
Nothing here reads a mesh or a segmentation: that is the per-mesh work of
:mod:`meshseg.evaluation.run`.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from meshseg.errors import MeshsegError

#: Categories of ids 1-400, in blocks of 20 ids each.
CATEGORIES: tuple[str, ...] = (
    "Human",
    "Cup",
    "Glasses",
    "Airplane",
    "Ant",
    "Chair",
    "Octopus",
    "Table",
    "Teddy",
    "Hand",
    "Plier",
    "Fish",
    "Bird",
    "Spring",
    "Armadillo",
    "Bust",
    "Mech",
    "Bearing",
    "Vase",
    "FourLeg",
)
UNKNOWN_CATEGORY = "unknown"

#: The benchmark's table of k "from model", relative to the data folder.
MODEL_K_FILE = "meta/util__parameters__nSeg-ByModel.txt"

_SEG_NAME = re.compile(r"(\d+)_(\d+)\.seg")


def category_of(mesh_id: int) -> str:
    """Category of a Princeton benchmark id (1-400 in blocks of 20), else ``"unknown"``."""
    if 1 <= mesh_id <= 20 * len(CATEGORIES):
        return CATEGORIES[(mesh_id - 1) // 20]
    return UNKNOWN_CATEGORY


@dataclass(frozen=True)
class MeshEntry:
    """One mesh of a data set.

    Attributes
    ----------
    id : int
    off : Path
        ``off/<id>.off``.
    segs : tuple of Path
        Its human segmentations ``seg/Benchmark/<id>/<id>_<j>.seg``, by j.
    """

    id: int
    off: Path
    segs: tuple[Path, ...]

    @property
    def category(self) -> str:
        """Category name (see :func:`category_of`)."""
        return category_of(self.id)


@dataclass(frozen=True)
class Dataset:
    """A scanned Princeton-style folder.

    Attributes
    ----------
    root : Path
    meshes : list of MeshEntry
        Sorted by id.
    model_k : dict of int to int, optional
        k "from model" by id, from :data:`MODEL_K_FILE` when the folder has it.
    model_k_file : Path, optional
        That file.
    roots : list of Path
        Every folder of the data set (``root`` first).
    """

    root: Path
    meshes: list[MeshEntry]
    model_k: dict[int, int] | None = None
    model_k_file: Path | None = None
    roots: list[Path] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not self.roots:
            object.__setattr__(self, "roots", [self.root])

    @property
    def where(self) -> str:
        """The folders, comma separated."""
        return ", ".join(str(r) for r in self.roots)


def _not_princeton(root: Path, missing: str) -> MeshsegError:
    return MeshsegError(
        f"{root} is not a Princeton-style data folder: {missing}; expected off/<id>.off and "
        "seg/Benchmark/<id>/<id>_<j>.seg (as in the Princeton Segmentation Benchmark)"
    )


def read_model_k(path: str | Path) -> dict[int, int]:
    """Read a ``nSeg-ByModel`` table: line i (from 1) is the k of mesh i.

    Lines holding 0 (the benchmark's Spring meshes) or nothing are left out.

    Raises
    ------
    MeshsegError
        A line that is not a non-negative integer.
    """
    path = Path(path)
    out: dict[int, int] = {}
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        token = line.strip()
        if not token:
            continue
        if not token.isdigit():
            raise MeshsegError(
                f"{path}:{number}: {token[:40]!r} is not a segment count; line i of this "
                "file holds the number of segments of mesh i"
            )
        if int(token) > 0:
            out[number] = int(token)
    return out


def scan_dataset(
    data_dir: str | Path | Sequence[str | Path], ids: Iterable[int] | None = None
) -> Dataset:
    """Find the meshes and human segmentations of one or more Princeton-style folders.

    Several folders (``psb`` and ``psb-extra``) make one data set; an id may
    appear in only one of them, and the k "from model" tables of the folders
    that have one are merged.

    Parameters
    ----------
    data_dir : path-like, or a sequence of them
    ids : iterable of int, optional
        Only these meshes (each must have ``off/<id>.off`` in some folder).

    Raises
    ------
    MeshsegError
        A folder, ``off/``, its ``<id>.off`` files or ``seg/Benchmark/`` is
        missing, an id is in two folders, or an id of ``ids`` has no mesh file.
    """
    if isinstance(data_dir, str | Path):
        return _scan_folder(data_dir, ids)
    folders = [Path(d) for d in data_dir]
    if not folders:
        raise MeshsegError("benchmark: give at least one data folder")
    if len(folders) == 1:
        return _scan_folder(folders[0], ids)
    wanted = None if ids is None else set(int(i) for i in ids)
    parts = [_scan_folder(folder, None) for folder in folders]
    owner: dict[int, Path] = {}
    meshes: list[MeshEntry] = []
    model: dict[int, int] = {}
    for part in parts:
        for entry in part.meshes:
            if entry.id in owner:
                raise MeshsegError(
                    f"benchmark: mesh id {entry.id} is in both {owner[entry.id]} and "
                    f"{part.root}; give folders with distinct ids"
                )
            owner[entry.id] = part.root
            if wanted is None or entry.id in wanted:
                meshes.append(entry)
        model.update(part.model_k or {})
    if wanted is not None:
        absent = sorted(wanted - set(owner))
        if absent:
            shown = ", ".join(map(str, absent[:10]))
            raise MeshsegError(
                f"--ids: no mesh file off/<id>.off in {', '.join(map(str, folders))} for "
                f"id(s) {shown}"
            )
    files = [p.model_k_file for p in parts if p.model_k_file is not None]
    return Dataset(
        parts[0].root,
        sorted(meshes, key=lambda e: e.id),
        model or None,
        files[0] if files else None,
        roots=[p.root for p in parts],
    )


def _scan_folder(data_dir: str | Path, ids: Iterable[int] | None = None) -> Dataset:
    """:func:`scan_dataset` of a single folder."""
    root = Path(data_dir)
    if not root.is_dir():
        raise MeshsegError(f"benchmark data folder {str(root)!r} not found; give a folder")
    off_dir = root / "off"
    if not off_dir.is_dir():
        raise _not_princeton(root, f"it has no off/ folder ({off_dir} is missing)")
    bench_dir = root / "seg" / "Benchmark"
    if not bench_dir.is_dir():
        raise _not_princeton(root, f"it has no seg/Benchmark/ folder ({bench_dir} is missing)")
    found = {int(p.stem): p for p in off_dir.glob("*.off") if p.stem.isdigit()}
    if not found:
        raise _not_princeton(root, f"{off_dir} holds no <id>.off files")
    if ids is not None:
        wanted = list(dict.fromkeys(int(i) for i in ids))
        absent = [i for i in wanted if i not in found]
        if absent:
            shown = ", ".join(map(str, absent[:10]))
            raise MeshsegError(
                f"--ids: no mesh file off/<id>.off in {root} for id(s) {shown}; "
                f"the folder has {len(found)} meshes ({_id_ranges(sorted(found))})"
            )
        chosen = sorted(wanted)
    else:
        chosen = sorted(found)
    meshes = [MeshEntry(i, found[i], _human_segs(bench_dir / str(i), i)) for i in chosen]
    model_file = root / MODEL_K_FILE
    if model_file.is_file():
        return Dataset(root, meshes, read_model_k(model_file), model_file)
    return Dataset(root, meshes)


def _human_segs(folder: Path, mesh_id: int) -> tuple[Path, ...]:
    if not folder.is_dir():
        return ()
    segs = []
    for path in folder.glob(f"{mesh_id}_*.seg"):
        match = _SEG_NAME.fullmatch(path.name)
        if match and int(match.group(1)) == mesh_id:
            segs.append((int(match.group(2)), path))
    return tuple(p for _, p in sorted(segs))


def _id_ranges(ids: Sequence[int]) -> str:
    """``1-3, 7, 9-10`` for [1, 2, 3, 7, 9, 10] (at most 8 ranges shown)."""
    ranges: list[str] = []
    start = prev = None
    for i in [*ids, None]:
        if start is not None and (i is None or i != prev + 1):
            ranges.append(str(start) if start == prev else f"{start}-{prev}")
            start = None
        if i is not None and start is None:
            start = i
        prev = i
    return ", ".join(ranges[:8]) + (", ..." if len(ranges) > 8 else "")


def parse_ids(text: str) -> list[int]:
    """Parse ``--ids 1,21,40-42`` into ids.

    Raises
    ------
    MeshsegError
        An item that is not a positive integer or a range ``a-b`` with a <= b.
    """
    ids: list[int] = []
    for item in text.split(","):
        item = item.strip()
        if not item:
            continue
        low, sep, high = item.partition("-")
        if low.isdigit() and (not sep or high.isdigit()):
            a, b = int(low), int(high) if sep else int(low)
            if a <= b:
                ids.extend(range(a, b + 1))
                continue
        raise MeshsegError(f"--ids: {item!r} is not a mesh id; give ids and ranges like 1,21,40-42")
    if not ids:
        raise MeshsegError("--ids: no ids given; give ids and ranges like 1,21,40-42")
    return ids


def fold_of(mesh_id: int, ids: Sequence[int]) -> str:
    """``"A"`` for the lower half of ``ids`` (the ids of one category), ``"B"`` for the rest.

    With 8 meshes per category, fold A holds each category's 4 lowest ids: the
    two folds of the cross-validation that chose meshseg's parameters.
    """
    ordered = sorted(ids)
    return "A" if ordered.index(mesh_id) < len(ordered) // 2 else "B"
