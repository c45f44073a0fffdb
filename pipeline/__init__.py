"""The framework: stages, their typed state and parameters, configs, the registry, the runner.

Nothing here knows about a particular algorithm. Stages (:mod:`meshseg.stages`)
are built on it, and the command line, the Python API, the benchmark and the
renderer sit on top of both.
"""

from meshseg.pipeline.params import Param
from meshseg.pipeline.registry import Registry, default_registry, register_stage
from meshseg.pipeline.runner import Pipeline, Result, RunHooks
from meshseg.pipeline.stage import Stage
from meshseg.pipeline.state import State

__all__ = [
    "Param",
    "Pipeline",
    "Registry",
    "Result",
    "RunHooks",
    "Stage",
    "State",
    "default_registry",
    "register_stage",
]
