"""The meshes of a batch: files, folders (recursive) and globs, and where their outputs go.

Each mesh's outputs go under the output folder at the mesh's path relative to
the common root of the inputs: ``meshseg batch data/ -o out/`` writes
``data/chairs/a.off``'s outputs as ``out/chairs/a.{seg,ply,json}``.
"""

from __future__ import annotations

import glob
import os
import re
from dataclasses import dataclass
from pathlib import Path

from meshseg.errors import MeshsegError
from meshseg.io.meshes import MESH_SUFFIXES

_GLOB_CHARS = re.compile(r"[*?\[]")


@dataclass(frozen=True)
class BatchInput:
    """One mesh of a batch.

    Attributes
    ----------
    path : Path
        The mesh file (absolute).
    rel : str
        Its path relative to the common root of the inputs, with ``/``; the
        key of its row in the results store.
    """

    path: Path
    rel: str

    @property
    def stem(self) -> str:
        """Start of every output file's name (as ``meshseg segment`` names them)."""
        return self.path.stem

    def outdir(self, root: Path) -> Path:
        """The folder of this mesh's outputs under the batch's output folder ``root``."""
        parent = Path(self.rel).parent
        return root if str(parent) == "." else root / parent


def _is_mesh(path: Path) -> bool:
    return path.is_file() and path.suffix.lower() in MESH_SUFFIXES


def _inside(path: Path, folder: Path | None) -> bool:
    return folder is not None and (path == folder or folder in path.parents)


def collect_inputs(inputs: list[str], exclude: Path | None = None) -> list[BatchInput]:
    """The meshes named by ``inputs``, in a stable order (sorted by relative path).

    Parameters
    ----------
    inputs : list of str
        Files (any name), folders (searched recursively for files ending in
        :data:`~meshseg.io.meshes.MESH_SUFFIXES`) and globs (``**`` recursive).
    exclude : Path, optional
        A folder whose files are never inputs (the batch's output folder, whose
        ``.ply`` outputs would otherwise become inputs of the next run).

    Raises
    ------
    MeshsegError
        An input that does not exist or matches no mesh, or two meshes whose
        outputs would have the same names.
    """
    if not inputs:
        raise MeshsegError("give the meshes to segment: files, folders or globs")
    exclude = exclude.resolve() if exclude is not None else None
    found: dict[Path, None] = {}
    bases: list[Path] = []
    for text in inputs:
        path = Path(text)
        if path.is_dir():
            base = path.resolve()
            matches = sorted(
                p.resolve()
                for p in base.rglob("*")
                if _is_mesh(p) and not _inside(p.resolve(), exclude)
            )
            if not matches:
                raise MeshsegError(
                    f"{text}: no mesh files in this folder (looked for "
                    f"{', '.join(MESH_SUFFIXES)}, recursively)"
                )
            bases.append(base)
        elif path.is_file():
            matches = [path.resolve()]
            bases.append(matches[0].parent)
        elif _GLOB_CHARS.search(text):
            matches = sorted(
                Path(m).resolve()
                for m in glob.glob(text, recursive=True)
                if _is_mesh(Path(m)) and not _inside(Path(m).resolve(), exclude)
            )
            if not matches:
                raise MeshsegError(f"{text}: the pattern matches no mesh file")
            bases += [m.parent for m in matches]
        else:
            raise MeshsegError(f"{text}: no such file or folder")
        for match in matches:
            found[match] = None
    root = Path(os.path.commonpath([str(b) for b in bases]))
    items = sorted(
        (BatchInput(p, p.relative_to(root).as_posix()) for p in found),
        key=lambda item: item.rel,
    )
    by_output: dict[str, BatchInput] = {}
    for item in items:
        key = str(Path(item.rel).with_suffix(""))
        if key in by_output:
            raise MeshsegError(
                f"{by_output[key].path} and {item.path} would write the same outputs "
                f"({key}.seg, ...); rename one of them or run them in separate batches"
            )
        by_output[key] = item
    return items


def face_count_hint(path: Path) -> int:
    """The number of faces in a mesh file, read from its header where it has one.

    OFF and PLY headers give it, a binary STL's size does; otherwise (OBJ,
    ASCII STL, glTF) it is estimated from the file size. Only for planning
    memory: a file that cannot be read gives 0 (its run will fail quickly).
    """
    try:
        size = path.stat().st_size
        suffix = path.suffix.lower()
        with open(path, "rb") as handle:
            head = handle.read(4096)
        if suffix == ".off":
            tokens = []
            for line in head.decode("latin-1").splitlines():
                line = line.split("#", 1)[0].strip()
                if not line:
                    continue
                if not tokens and line.upper().startswith("OFF"):
                    line = line[3:]
                tokens += line.split()
                if len(tokens) >= 2:
                    return int(tokens[1])
        elif suffix == ".ply":
            match = re.search(rb"element\s+face\s+(\d+)", head)
            if match:
                return int(match.group(1))
        elif suffix == ".stl" and not head.lstrip().startswith(b"solid") and size >= 84:
            return int.from_bytes(head[80:84], "little")
        per_face = {".obj": 40, ".stl": 250}.get(suffix, 25)
        return size // per_face
    except (OSError, ValueError):
        return 0
