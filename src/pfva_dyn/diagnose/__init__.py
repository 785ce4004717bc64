"""The diagnose stage: compare a model with a measured run, find and add what is missing.

The sub-packages are the rooms of a diagnosis, in the order a run goes through them (each
imports only the ones before it; each ``__init__`` is its API):

1. :mod:`~.long`: long runs in pieces (full-rate arrays in scratch files, columns in time
   chunks), what every later stage stands on;
2. :mod:`~.states`: state estimation (:func:`prepare`: derivatives, filters, the held-out
   split; the sensors, smoothers and cutoff; the noise floor per channel);
3. :mod:`~.library`: the candidate library (effect kinds and their evidence, the candidate
   builder and its switching columns), the model the effects change (:class:`ModelSpec`)
   and the consistent export;
4. :mod:`~.selection`: the :class:`Identifier` (ranking and the ladder) by significance on
   noise-weighted residuals, from per-channel normal equations, judged by the residual
   diagnostics and the free run;
5. :mod:`~.runs`: several runs fitted as one model, prepared one by one or on Dask workers;
6. :mod:`~.report`: the story in JSON (``summary``), HTML and the terminal.

Shaped like PySINDy's three stages (differentiation, library, optimizer), with long runs
below and several runs and the report above them. :mod:`~.synthetic` generates runs with
hidden effects (the data behind the tests).
"""

from . import library, long, report, runs, selection, states, synthetic
from .library import (
    KINDS,
    Candidate,
    ModelSpec,
    apply_effects,
    consistent_link_parameters,
    load_model,
    save_model,
)
from .long import chunks
from .report import build_report, figures, summarise, summary_text, write_html, write_json
from .runs import fit_and_validation_files, prepare_runs, run_columns, run_files, runs_logging
from .selection import (
    Identifier,
    autocorrelation,
    compare,
    cross_correlation,
    describe,
    free_run,
    gram,
    metrics,
    predict_baseline,
    residual_diagnostics,
    whiteness,
)
from .states import ChannelMap, PreparedRun, estimation, noise, noise_floor, prepare, sensors
from .synthetic import Drift, Habits, Truth, generate

__all__ = [
    "ChannelMap",
    "PreparedRun",
    "prepare",
    "predict_baseline",
    "metrics",
    "compare",
    "autocorrelation",
    "cross_correlation",
    "whiteness",
    "residual_diagnostics",
    "describe",
    "free_run",
    "consistent_link_parameters",
    "KINDS",
    "ModelSpec",
    "apply_effects",
    "Candidate",
    "Identifier",
    "save_model",
    "load_model",
    "Truth",
    "Habits",
    "Drift",
    "generate",
    "build_report",
    "write_json",
    "write_html",
    "figures",
    "summarise",
    "summary_text",
    "report",
    "synthetic",
    "estimation",
    "sensors",
    "noise",
    "selection",
    "noise_floor",
    "prepare_runs",
    "run_files",
    "fit_and_validation_files",
    "run_columns",
    "runs_logging",
    "chunks",
    "gram",
    "runs",
    "long",
    "states",
    "library",
]
