"""A config's ``ensemble`` block: one run per value of a stage parameter, the medoid kept.

.. code-block:: yaml

    ensemble:
      vary: simplify.target_faces   # one stage parameter, as --set names it
      values: [3000, 2800, 3200]    # one member run per value (one value: no ensemble)
      through: project              # members run the stages up to this one; the rest run once
      max_faces: 200000             # larger inputs run once, with the stage's own value
      agree: 0.005                  # the first two within this 1-RI: the rest are not run
      jobs: auto                    # the first two side by side when a CPU is free (1: never)

Every member is exactly the run that ``--set vary=value`` would give, up to
and including ``through``; the runner keeps the member whose labels disagree
least with the other members' (:func:`meshseg.algorithms.medoid.medoid`) and
runs the stages after ``through`` on it. This module checks the block
(:func:`check_ensemble`); :mod:`meshseg.pipeline.overrides` applies its overrides;
:mod:`meshseg.pipeline.runner` runs it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from meshseg.pipeline.overrides import ENSEMBLE_KEYS, stage_position
from meshseg.pipeline.params import suggest

#: ``through`` when the block does not name it.
DEFAULT_THROUGH = "project"
#: ``max_faces`` when the block does not give it: the inputs the default decimates in one step.
DEFAULT_MAX_FACES = 200_000


@dataclass(frozen=True)
class EnsembleSpec:
    """A checked ``ensemble`` block.

    Attributes
    ----------
    vary : str
        The parameter as written (``simplify.target_faces``).
    index : int
        Position of its stage in the config's ``stages``.
    param : str
        The parameter's name in that stage.
    values : tuple
        Checked values, one member each.
    through : int
        Position of the last stage the members run.
    max_faces : int
        Inputs with more faces run once, with the stage's own value.
    agree : float
        When the first two members' labels differ by at most this 1-RI, the other members
        are not run and the first is kept. With three members that changes no mesh's score
        against anyone by more than ``agree``: the third could only have been kept by lying
        within that distance of both, and 1-RI is a metric.
    jobs : int or None
        Processes for the first two members, which always run: 2 runs the second in a forked
        child beside the first, 1 one after the other; None (``auto``) runs them side by side
        when this process is not itself a worker, the machine has a second CPU and BLAS runs
        one thread (:func:`meshseg.runtime.run_blas_threads`). The labels
        are the same either way (every stage's generator comes from the seed and its position).
    """

    vary: str
    index: int
    param: str
    values: tuple[Any, ...]
    through: int
    max_faces: int
    agree: float = 0.0
    jobs: int | None = None

    def active(self, faces: int) -> bool:
        """Whether an input of ``faces`` faces is segmented by several members."""
        return len(self.values) > 1 and faces <= self.max_faces


def check_ensemble(
    block: Any, names: list[str | None], params: list[Mapping[str, Any] | None], add: Any
) -> EnsembleSpec | None:
    """Check an ``ensemble`` block against the config's checked stages.

    Parameters
    ----------
    block : Any
        The block as loaded (None: no ensemble).
    names : list of str or None
        Every top-level stage's name (None where its entry was malformed).
    params : list of mapping of str to Param, or None
        Every top-level stage's declared parameters (None where unknown).
    add : callable
        ``add(path, message)`` records a problem at a YAML path.

    Returns
    -------
    EnsembleSpec or None
        None when there is no block, or when it has problems (they were added).
    """
    if block is None:
        return None
    if not isinstance(block, Mapping):
        add(
            "ensemble",
            "must be a mapping such as {vary: simplify.target_faces, values: [3000, 2800, 3200]}, "
            f"or null for none; got {block!r}",
        )
        return None
    problems = 0
    for key in block:
        if key not in ENSEMBLE_KEYS:
            problems += 1
            valid = ", ".join(ENSEMBLE_KEYS)
            add(
                f"ensemble.{key}", f"unknown key{suggest(str(key), ENSEMBLE_KEYS)} (valid: {valid})"
            )
    vary = block.get("vary")
    index = param = None
    if not isinstance(vary, str) or "." not in vary:
        add("ensemble.vary", f"must name one stage parameter as stage.param; got {vary!r}")
        problems += 1
    else:
        target, _, param = vary.rpartition(".")
        index, problem = stage_position(names, target, param)
        if problem:
            add("ensemble.vary", problem)
            problems += 1
        elif params[index] is None:
            problems += 1  # the stage itself was reported
        elif param not in params[index]:
            valid = sorted(params[index])
            add(
                "ensemble.vary",
                f"stage {names[index]!r} has no parameter {param!r}{suggest(param, valid)} "
                f"(valid: {', '.join(valid) or 'none'})",
            )
            problems += 1
    values = block.get("values")
    checked: list[Any] = []
    if not isinstance(values, list) or not values:
        add("ensemble.values", f"must be a non-empty list, one value per member; got {values!r}")
        problems += 1
    elif len(values) == 2:
        add(
            "ensemble.values",
            "give one value (a single run) or three or more: of two members neither is "
            "closer to the other",
        )
        problems += 1
    elif index is not None and param is not None and params[index] and param in params[index]:
        for j, value in enumerate(values):
            value, error = params[index][param].check(value)
            if error:
                add(f"ensemble.values[{j}]", f"{vary}: {error}")
                problems += 1
            elif value in checked:
                add(f"ensemble.values[{j}]", f"{value!r} is listed twice; each member once")
                problems += 1
            checked.append(value)
    through_name = block.get("through", DEFAULT_THROUGH)
    through = None
    if not isinstance(through_name, str):
        add("ensemble.through", f"must be a stage name; got {through_name!r}")
        problems += 1
    else:
        through, problem = stage_position(names, through_name, "")
        if problem:
            where = "" if "through" in block else f" (the default, {DEFAULT_THROUGH!r})"
            add("ensemble.through", f"{problem}{where}; name the last stage the members run")
            problems += 1
        elif index is not None and through < index:
            add(
                "ensemble.through",
                f"stage {through_name!r} comes before {vary!r}: the members must run the "
                "stage they vary",
            )
            problems += 1
    max_faces = block.get("max_faces", DEFAULT_MAX_FACES)
    if isinstance(max_faces, bool) or not isinstance(max_faces, int) or max_faces < 1:
        add("ensemble.max_faces", f"must be a positive int (faces); got {max_faces!r}")
        problems += 1
    agree = block.get("agree", 0.0)
    if isinstance(agree, bool) or not isinstance(agree, int | float) or not 0 <= agree < 1:
        add(
            "ensemble.agree",
            f"must be a 1-RI in [0, 1) (0: only two identical runs stop the rest); got {agree!r}",
        )
        problems += 1
    jobs = block.get("jobs", "auto")
    if jobs != "auto" and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
        add(
            "ensemble.jobs",
            "must be 'auto' (the first two members side by side when a CPU is free) or a "
            f"positive int (1: one after the other); got {jobs!r}",
        )
        problems += 1
    if problems or index is None or through is None or param is None:
        return None
    return EnsembleSpec(
        str(vary),
        index,
        param,
        tuple(checked),
        through,
        int(max_faces),
        float(agree),
        None if jobs == "auto" else int(jobs),
    )
