"""Griffe extension for the API reference: ``meshseg.pipeline`` and ``meshseg.stages``.

pyproject.toml installs the top-level folders ``pipeline/`` and ``stages/`` as
``meshseg.pipeline`` and ``meshseg.stages`` (``package-dir``). Griffe finds a package's
submodules in its own folder only, so mkdocstrings would not find them under ``meshseg/``;
this extension loads each folder and hangs it under the ``meshseg`` package it belongs to.
"""

from __future__ import annotations

from typing import Any

import griffe

#: Subpackages of meshseg that live in a top-level folder of the same name.
FOLDERS = ("pipeline", "stages")


class FoldersAsSubpackages(griffe.Extension):
    """Load ``pipeline/`` and ``stages/`` as ``meshseg.pipeline`` and ``meshseg.stages``."""

    def on_package(self, *, pkg: griffe.Module, loader: griffe.GriffeLoader, **kwargs: Any) -> None:
        if pkg.name != "meshseg":
            return
        for name in FOLDERS:
            pkg.set_member(name, loader.load(name))
