"""meshseg: spectral segmentation of triangle meshes as a pipeline of pluggable stages.

>>> import meshseg
>>> result = meshseg.segment("horse.off", k=6)        # doctest: +SKIP
>>> result.labels.shape, result.report["k"]           # doctest: +SKIP

``import meshseg`` loads only the error types: ``segment`` and the framework's
names (``Pipeline``, ``Stage``, ``State``, ``Param``, ...) are imported on first
use, so the command line and a plugin pay only for what they use.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from meshseg import pipeline as _pipeline
from meshseg.errors import ConfigError, MeshError, MeshsegError, PluginError, StageError
from meshseg.lazy import lazy_names

__version__ = "0.1.0"

#: Public name -> module that defines it, imported on first access (PEP 562); the
#: framework's names come through meshseg.pipeline, which loads them lazily in turn.
_LAZY = {"segment": "meshseg.api", **{name: "meshseg.pipeline" for name in _pipeline.__all__}}

if TYPE_CHECKING:
    from meshseg.api import segment
    from meshseg.pipeline import (
        Param,
        Pipeline,
        Registry,
        Result,
        RunHooks,
        Stage,
        StageCost,
        State,
        default_registry,
        register_stage,
    )


__getattr__, __dir__ = lazy_names(__name__, globals(), _LAZY)


__all__ = [
    "ConfigError",
    "MeshError",
    "MeshsegError",
    "Param",
    "Pipeline",
    "PluginError",
    "Registry",
    "Result",
    "RunHooks",
    "Stage",
    "StageCost",
    "StageError",
    "State",
    "__version__",
    "default_registry",
    "register_stage",
    "segment",
]
