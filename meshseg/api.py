"""The Python entry point: ``meshseg.segment(mesh_or_path, config=...)``."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from meshseg.errors import ConfigError, ConfigProblem
from meshseg.io.meshes import as_mesh
from meshseg.pipeline.config import PipelineSpec, config_from_data, load_config
from meshseg.pipeline.overrides import SEGMENT_COUNT_KEY, Overrides
from meshseg.pipeline.runner import Pipeline, Result, RunHooks
from meshseg.runtime import run_blas_threads

#: Folder of the configs that ship with meshseg (``configs/`` in the repository).
CONFIG_DIR = Path(__file__).resolve().parent / "configs"

#: The small mesh that ships with meshseg, for ``meshseg segment --example``.
EXAMPLE_MESH = Path(__file__).resolve().parent / "data" / "example.ply"


def shipped_configs() -> list[str]:
    """Names of the configs that ship with meshseg (without ``.yaml``)."""
    return sorted(p.stem for p in CONFIG_DIR.glob("*.yaml"))


def config_path(name_or_path: str | Path) -> Path:
    """A config file by path, or by the name of a shipped config (``default``, ``fixed-k``)."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    shipped = CONFIG_DIR / f"{name_or_path}.yaml"
    if shipped.is_file():
        return shipped
    names = ", ".join(shipped_configs())
    raise ConfigError(
        [
            ConfigProblem(
                str(name_or_path),
                None,
                "",
                f"no such config file, nor a shipped config of that name (shipped: {names})",
            )
        ]
    )


def resolve_config(
    config: str | Path | Mapping[str, Any] | PipelineSpec | None,
    overrides: Overrides = (),
    *,
    allow_code: bool = False,
) -> PipelineSpec:
    """Turn a config file, shipped config name, dict or spec into a checked spec.

    Parameters
    ----------
    config : path, str, dict, PipelineSpec or None
        A YAML file, the name of a shipped config, a config as a dict, or a
        checked spec (re-checked only when there are overrides). None: the
        shipped ``default`` config.
    overrides : dict of str to Any, or sequence of str
        ``{"embed.k": 6}`` with typed values (Python), or ``key=value``
        strings as given to ``--set``, their values read as YAML (the
        command line).
    allow_code : bool
        Import the modules of ``module:Class`` stage references (the command
        line's ``--allow-code``); off by default, as that runs code the config
        names. A spec that was checked with it keeps it.

    Raises
    ------
    ConfigError
        Listing every problem of the config.
    """
    if config is None:
        config = "default"
    if isinstance(config, PipelineSpec):
        if overrides:
            return config_from_data(
                config.data,
                None,
                config.source,
                overrides,
                base_dir=config.base_dir,
                allow_code=allow_code or config.allow_code,
            )
        return config
    if isinstance(config, Mapping):
        return config_from_data(dict(config), None, "<python>", overrides, allow_code=allow_code)
    return load_config(config_path(config), overrides, allow_code=allow_code)


def k_override(k: int | None) -> list[str]:
    """The ``--set`` override that a ``k`` argument stands for.

    ``k=N`` sets the number of segments on whichever stage decides it
    (:func:`meshseg.pipeline.overrides.segment_count_target`): ``embed.k`` in the paper's
    pipeline, ``merge.k`` in one that merges an over-segmentation.
    """
    return [] if k is None else [f"k={int(k)}"]


def segment(
    mesh_or_path: Any,
    config: str | Path | Mapping[str, Any] | PipelineSpec | None = None,
    *,
    k: int | None = None,
    seed: int | None = None,
    overrides: Mapping[str, Any] | None = None,
    hooks: RunHooks | None = None,
    allow_code: bool = False,
) -> Result:
    """Segment a mesh.

    Parameters
    ----------
    mesh_or_path : path, trimesh.Trimesh or (vertices, faces)
        The mesh; a path is read with :func:`meshseg.io.meshes.load_mesh`.
    config : path, str, dict or PipelineSpec, optional
        A YAML file, the name of a shipped config (``"default"``,
        ``"fixed-k"``), a config as a dict, or an already checked spec.
        Default: the shipped ``default`` config.
    k : int, optional
        Number of segments (the ``k`` override: ``embed.k`` or ``merge.k``,
        whichever decides it); default from the config.
    seed : int, optional
        Overrides the config's ``seed``.
    overrides : dict of str to Any, optional
        ``{"stage.param": value}``, e.g. ``{"merge.threshold": 3.0}``, checked
        like the config itself. Values are taken as they are, never read
        back from text (``key=value`` strings are the command line's
        ``--set``). ``k`` and ``seed``, when given, are applied after them.
    hooks : RunHooks, optional
        Progress callbacks.
    allow_code : bool
        Let the config name stages as ``module:Class``, whose modules are
        then imported (running their code). Off by default: only set it for
        configs you trust. Installed plugins and stages registered with
        :func:`meshseg.register_stage` need no permission.

    Returns
    -------
    Result
        ``result.labels`` (n_faces,) int64 and ``result.report``.

    Notes
    -----
    The run follows the command line's BLAS thread rule
    (:func:`meshseg.runtime.run_blas_threads`: one thread unless
    ``OPENBLAS_NUM_THREADS``, ``MKL_NUM_THREADS`` or ``OMP_NUM_THREADS`` is
    set; the previous counts are restored afterwards), so ``meshseg.segment()``
    and ``meshseg segment`` give the same labels on any machine.
    """
    if overrides is not None and not isinstance(overrides, Mapping):
        raise ConfigError(
            [
                ConfigProblem(
                    "overrides",
                    None,
                    "",
                    f"meshseg.segment takes overrides as a dict, e.g. {{'merge.threshold': 3.0}}, "
                    f"not a {type(overrides).__name__} ('key=value' strings are for --set)",
                )
            ]
        )
    extra = dict(overrides or {})
    if k is not None:
        extra.pop(SEGMENT_COUNT_KEY, None)  # applied last, as --k after --set
        extra[SEGMENT_COUNT_KEY] = int(k)
    if seed is not None:
        extra.pop("seed", None)
        extra["seed"] = int(seed)
    spec = resolve_config(config, extra, allow_code=allow_code)
    mesh = as_mesh(mesh_or_path)
    source = str(mesh_or_path) if isinstance(mesh_or_path, str | os.PathLike) else "<mesh>"
    pipeline = Pipeline.from_spec(spec)
    with run_blas_threads():  # the command line's rule: same labels from both
        return pipeline.run(mesh, hooks=hooks, source=source)
