"""The framework: stages, their typed state and parameters, configs, the registry, the runner.

Nothing here knows about a particular algorithm. Stages (:mod:`meshseg.stages`)
are built on it, and the command line, the Python API, the benchmark and the
renderer sit on top of both.

The names below are imported from their modules on first use, so importing one
module of the framework (``meshseg.pipeline.config``, say) does not load the
runner and the mesh code it needs.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from meshseg.lazy import lazy_names

#: Public name -> module that defines it, imported on first access (PEP 562).
_LAZY = {
    "Param": "meshseg.pipeline.params",
    "Pipeline": "meshseg.pipeline.runner",
    "Registry": "meshseg.pipeline.registry",
    "Result": "meshseg.pipeline.runner",
    "RunHooks": "meshseg.pipeline.runner",
    "Stage": "meshseg.pipeline.stage",
    "StageCost": "meshseg.pipeline.stage",
    "State": "meshseg.pipeline.state",
    "default_registry": "meshseg.pipeline.registry",
    "register_stage": "meshseg.pipeline.registry",
}

if TYPE_CHECKING:
    from meshseg.pipeline.params import Param
    from meshseg.pipeline.registry import Registry, default_registry, register_stage
    from meshseg.pipeline.runner import Pipeline, Result, RunHooks
    from meshseg.pipeline.stage import Stage, StageCost
    from meshseg.pipeline.state import State


__getattr__, __dir__ = lazy_names(__name__, globals(), _LAZY)


__all__ = [
    "Param",
    "Pipeline",
    "Registry",
    "Result",
    "RunHooks",
    "Stage",
    "StageCost",
    "State",
    "default_registry",
    "register_stage",
]
