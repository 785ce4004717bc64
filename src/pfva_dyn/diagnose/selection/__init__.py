"""Selection: the :class:`Identifier` fits the library, ranks it and climbs the ladder.

* :mod:`.identify`: the estimator (:class:`Identifier`: ``fit``, ``ladder``, ``add``,
  ``predict``, the fitted model);
* :mod:`.ranking`: each candidate fitted with what is added, scored and nested;
* :mod:`.evidence`: significance on noise-weighted residuals (held-out Δχ² per channel,
  training F-test: :func:`significance`);
* :mod:`.gram`: the weighted least squares from per-channel normal equations
  (:class:`GramSolver`);
* :mod:`.residuals`: how a model is judged (:func:`compare`, :func:`whiteness`,
  :func:`residual_diagnostics`: where it fails, in words), and :mod:`.free_run`, the windowed
  free-run comparison;
* :mod:`.stats`: the runs as :class:`~.stats.Runs` (in this process, or Dask futures):
  map, reduce (a left fold in run order) and update of the runs' states, and the statistics
  built on them (quantiles, least squares, Gram parts);
* :mod:`.merit`: one figure of merit for every run, cutoff and tool (the held-out error in
  a fixed band: :func:`figure_of_merit`), ordinary least squares beside it
  (:func:`least_squares`) and the cutoff chosen for prediction (:func:`choose_cutoff`);
* :mod:`.parts`: a run's state in a fit (:func:`~.parts.new_part`) and the per-run parts
  of the Identifier's work, which it drives from where it is.
"""

from . import evidence, gram, merit, residuals
from .evidence import GUARD, RULE, significance
from .free_run import free_run
from .gram import GramSolver
from .identify import WEIGHTINGS, Identifier
from .merit import MERIT_BAND_HZ, choose_cutoff, figure_of_merit, least_squares, merit_run
from .residuals import (
    autocorrelation,
    compare,
    cross_correlation,
    describe,
    metrics,
    predict_baseline,
    residual_diagnostics,
    whiteness,
    whiteness_all,
)

__all__ = [
    "Identifier",
    "WEIGHTINGS",
    "significance",
    "GUARD",
    "RULE",
    "GramSolver",
    "free_run",
    "predict_baseline",
    "metrics",
    "compare",
    "autocorrelation",
    "cross_correlation",
    "whiteness",
    "whiteness_all",
    "residual_diagnostics",
    "describe",
    "MERIT_BAND_HZ",
    "merit_run",
    "figure_of_merit",
    "least_squares",
    "choose_cutoff",
    "evidence",
    "gram",
    "merit",
    "residuals",
]
