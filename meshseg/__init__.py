"""meshseg: spectral segmentation of triangle meshes as a pipeline of pluggable stages.

>>> import meshseg
>>> result = meshseg.segment("horse.off", k=6)        # doctest: +SKIP
>>> result.labels.shape, result.report["k"]           # doctest: +SKIP
"""

__version__ = "0.1.0"

from meshseg.api import segment
from meshseg.errors import ConfigError, MeshError, MeshsegError, PluginError, StageError
from meshseg.pipeline import (
    Param,
    Pipeline,
    Registry,
    Result,
    RunHooks,
    Stage,
    State,
    default_registry,
    register_stage,
)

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
