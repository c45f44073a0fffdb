"""meshseg: spectral segmentation of triangle meshes as a pipeline of pluggable stages.

>>> import meshseg
>>> result = meshseg.segment("horse.off", k=6)        # doctest: +SKIP
>>> result.labels.shape, result.report["k"]           # doctest: +SKIP
"""

from .api import segment
from .errors import ConfigError, MeshError, MeshsegError, PluginError, StageError
from .params import Param
from .registry import Registry, default_registry, register_stage
from .runner import Pipeline, Result, RunHooks
from .stage import Stage
from .state import State

__version__ = "0.1.0"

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
