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

from meshseg.errors import ConfigError, MeshError, MeshsegError, PluginError, StageError
from meshseg.lazy import lazy_names

__version__ = "0.1.0"

#: Public name -> module that defines it, imported on first access (PEP 562).
_LAZY = {
    "segment": "meshseg.api",
    "Param": "meshseg.pipeline.params",
    "Pipeline": "meshseg.pipeline.runner",
    "Registry": "meshseg.pipeline.registry",
    "Result": "meshseg.pipeline.runner",
    "RunHooks": "meshseg.pipeline.runner",
    "Stage": "meshseg.pipeline.stage",
    "State": "meshseg.pipeline.state",
    "default_registry": "meshseg.pipeline.registry",
    "register_stage": "meshseg.pipeline.registry",
}

if TYPE_CHECKING:
    from meshseg.api import segment
    from meshseg.pipeline.params import Param
    from meshseg.pipeline.registry import Registry, default_registry, register_stage
    from meshseg.pipeline.runner import Pipeline, Result, RunHooks
    from meshseg.pipeline.stage import Stage
    from meshseg.pipeline.state import State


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
    "StageError",
    "State",
    "__version__",
    "default_registry",
    "register_stage",
    "segment",
]
