"""Errors meshseg raises for bad input, each with a message a user can act on.

Every user-facing error derives from :class:`MeshsegError`; the command line
prints its message on one line and exits non-zero, with no traceback.
"""

from __future__ import annotations

from dataclasses import dataclass


class MeshsegError(Exception):
    """Base class of errors caused by the user's input (files, configs, parameters)."""


class MeshError(MeshsegError):
    """A mesh file cannot be read or is unusable (names the file and what to do)."""


class LabelError(MeshsegError):
    """Segment labels (one integer per face) are malformed or do not match their mesh."""


class SegFileError(LabelError):
    """A ``.seg`` label file is malformed or does not match its mesh."""


class StageError(MeshsegError):
    """A stage cannot run on its input (for example the mesh is above the face budget)."""


class PluginError(MeshsegError):
    """A stage plugin cannot be found or imported, or a config names code it may not import."""


class InternalError(MeshsegError):
    """A check inside meshseg's own computation failed: a bug in meshseg, not in the input.

    Raised where the check fails with what went wrong (a NaN edge weight of
    the dual graph, say); :meth:`meshseg.Pipeline.run` puts the mesh's name
    in front and says the bug is meshseg's, never pointing at the config.
    """


class StageBugError(StageError):
    """A stage broke its contract: a bug in the stage's code, not in the user's input.

    It raised an unexpected exception, returned something that is not a
    :class:`~meshseg.State`, or left out a field it declares in ``provides``.
    The message names the stage, where it comes from (package and
    ``module:Class``), its position in the pipeline and the config line, and
    says the bug is in that stage's code, not in the user's input.
    """


@dataclass(frozen=True)
class ConfigProblem:
    """One problem found while checking a config.

    Attributes
    ----------
    source : str
        File the config came from, or ``<override>`` / ``<python>``.
    line : int or None
        1-based line in ``source``, when known.
    path : str
        YAML path of the offending key, e.g. ``stages[3].k``.
    message : str
        What is wrong and what to do, including the bad value and valid choices.
    column : int or None
        1-based column in ``line``, when known (YAML syntax errors); shown as
        ``file:LINE:COL``.
    """

    source: str
    line: int | None
    path: str
    message: str
    column: int | None = None

    def __str__(self) -> str:
        where = self.source if self.line is None else f"{self.source}:{self.line}"
        if self.line is not None and self.column is not None:
            where += f":{self.column}"
        return f"{where}: {self.path}: {self.message}" if self.path else f"{where}: {self.message}"


class ConfigError(MeshsegError):
    """A config has one or more problems; all of them are listed in the message."""

    def __init__(self, problems: list[ConfigProblem]) -> None:
        self.problems = list(problems)
        count = len(self.problems)
        head = "config has 1 problem" if count == 1 else f"config has {count} problems"
        super().__init__(head + ":\n" + "\n".join(f"  {p}" for p in self.problems))
