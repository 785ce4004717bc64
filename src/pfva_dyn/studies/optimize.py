"""Continuous RSF ranges explored by a multi-objective optimizer (pymoo's NSGA-II).

The decision variables are log ρ of the varied joints within their ranges; the objectives
are the study's Pareto objectives (maximized ones negated). Each generation's population is
evaluated in one vectorized call (:meth:`Study.evaluate`), so an optimization costs a few
thousand designs' worth of array arithmetic on the task data computed once. Every evaluated
design is kept: the returned table holds all of them with the ``pareto`` flag of the
non-dominated ones (an external archive: nothing good found along the way is dropped by
NSGA-II's crowding truncation, and the dominated designs can be seen).
"""

from __future__ import annotations

import time

import numpy as np
import pandas as pd

from .constraints import evaluate_constraints
from .objectives import objective_info
from .pareto import to_minimization
from .runner import Progress
from .space import DesignSpace
from .study import Study, StudyResult

__all__ = ["optimize", "OptimizationResult"]


class OptimizationResult(StudyResult):
    """A :class:`StudyResult` whose ``table`` holds every design NSGA-II evaluated (in
    evaluation order, ``design`` numbering them) with its ``pareto`` flag."""

    @property
    def archive(self) -> pd.DataFrame:
        """Every design evaluated (the ``table``)."""
        return self.table


def optimize(study: Study, *, pop_size: int = 40, generations: int = 60, seed: int = 0,
             initial: np.ndarray | None = None, progress: bool = False,
             stream=None) -> OptimizationResult:
    """NSGA-II over the study's continuous ranges.

    Parameters
    ----------
    study : Study whose ``space`` is continuous (:meth:`DesignSpace.ranges`)
    pop_size, generations : NSGA-II population and number of generations
    seed : random seed (the result is reproducible; the CLI's ``--seed``, default 0)
    initial : optional (k0, k) ρ designs to start the population from (else random)
    progress : a progress bar over the generations (stderr, or ``stream``)

    The study's constraints steer the search (their least margin is NSGA-II's inequality
    constraint) and flag the table as in a grid study: ``pareto`` is the front of the
    feasible designs among all evaluated ones.

    Returns
    -------
    OptimizationResult
    """
    try:
        from pymoo.algorithms.moo.nsga2 import NSGA2
        from pymoo.core.problem import Problem
        from pymoo.optimize import minimize
    except ImportError as e:  # pragma: no cover
        raise ImportError(f"continuous RSF ranges need pymoo ({e}); pip install "
                          "'pfva-dyn[studies]' (or pymoo)") from None

    space: DesignSpace = study.space
    if space.is_grid:
        raise ValueError("optimize needs a continuous design space (DesignSpace.ranges); a "
                         "grid is evaluated by Study.run")
    t0 = time.perf_counter()
    b = np.array(space.bounds, dtype=float)
    neg = b[:, 1] < 0
    lo = np.log(np.where(neg, -b[:, 1], b[:, 0]))
    hi = np.log(np.where(neg, -b[:, 0], b[:, 1]))
    sign = np.where(neg, -1.0, 1.0)
    unit = study.task_data().response_unit
    senses = [objective_info(p, unit)["sense"] for p in study.pareto]
    archive: list[pd.DataFrame] = []
    cons = list(study.constraints)

    def decode(x: np.ndarray) -> np.ndarray:
        return sign * np.exp(np.clip(x, lo, hi))

    class _Problem(Problem):
        def __init__(self) -> None:
            super().__init__(n_var=len(lo), n_obj=len(senses), n_ieq_constr=int(bool(cons)),
                             xl=lo, xu=hi)

        def _evaluate(self, x, out, *args, **kwargs):
            tab = study.evaluate(decode(np.atleast_2d(x)))
            archive.append(tab)
            F = to_minimization(tab[list(study.pareto)].to_numpy(), senses)
            out["F"] = np.where(np.isfinite(F), F, 1e300)
            if cons:
                g = -evaluate_constraints(tab, cons)["margin"].to_numpy()
                out["G"] = np.where(np.isfinite(g), g, 1e300)[:, None]

    kw = {}
    if initial is not None:
        x0 = np.log(np.abs(np.atleast_2d(np.asarray(initial, dtype=float))))
        if x0.shape[0] < pop_size:
            rng = np.random.default_rng(seed)
            extra = rng.uniform(lo, hi, size=(pop_size - x0.shape[0], len(lo)))
            x0 = np.vstack([x0, extra])
        kw["sampling"] = np.clip(x0, lo, hi)
    algo = NSGA2(pop_size=pop_size, **kw)
    bar = Progress(int(generations), stream=stream, enabled=progress, label="nsga-ii",
                   unit="generations")
    minimize(_Problem(), algo, ("n_gen", int(generations)), seed=seed, verbose=False,
             callback=lambda algorithm: bar.update())
    arch = pd.concat(archive, ignore_index=True)
    arch["design"] = np.arange(len(arch))
    summ = study.summarize(arch, wall_s=time.perf_counter() - t0, chunks=0,
                           extra={"optimizer": {"algorithm": "NSGA-II (pymoo)",
                                                "pop_size": pop_size,
                                                "generations": generations, "seed": seed,
                                                "evaluated": int(len(arch))}})
    rsf_cols = [c for c in arch.columns if c.startswith("rsf.")]
    summ["optimizer"]["pareto_distinct"] = int(
        len(arch[arch["pareto"]].drop_duplicates(subset=rsf_cols)))
    return OptimizationResult(arch, summ, None)
