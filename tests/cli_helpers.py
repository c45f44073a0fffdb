"""Running the command line through ``main`` in the test process, as a process would run it."""

from __future__ import annotations

import contextlib
import io
import logging
import os
import subprocess
from collections.abc import Sequence
from pathlib import Path

from meshseg.cli import main


def run_main(argv: Sequence[str], cwd: Path | None = None) -> subprocess.CompletedProcess:
    """``meshseg ARGV`` through ``main`` here: its exit code, stdout and stderr.

    Everything the command would print on stderr is kept, log lines included (in
    the format ``main`` gives them), so a run that must be silent is seen to be;
    an exception escaping ``main`` fails the test, as a traceback would. ``cwd``:
    the folder to run from (the test's own is restored). Starting a Python
    process for a run costs 0.55 s of start-up and imports, often more than the
    run itself.
    """
    out, err = io.StringIO(), io.StringIO()
    log = logging.StreamHandler(err)
    log.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    log.setLevel(logging.WARNING)
    root = logging.getLogger()
    previous = os.getcwd()
    root.addHandler(log)
    try:
        if cwd is not None:
            os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(list(argv))
    finally:
        os.chdir(previous)
        root.removeHandler(log)
    return subprocess.CompletedProcess(["meshseg", *argv], code, out.getvalue(), err.getvalue())
