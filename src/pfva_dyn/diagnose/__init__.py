"""The diagnose stage: compare a model with a measured run, find and add what is missing.

Shaped like PySINDy's three stages:

* state estimation, :mod:`~.states` (:func:`prepare`: derivatives, filters, the held-out
  split), :mod:`~.sensors` (encoder resolution and jitter, torque-sensor noise, encoder
  fusion), :mod:`~.estimation` (smoothers, data-driven cutoff, settling length, parallel
  resampling), :mod:`~.noise` (the noise floor per channel, bias, verdict)
  and :mod:`~.free_run`;
* the candidate library, :mod:`~.library` (effect kinds and their evidence), with the model
  they change in :mod:`~.modelspec` and the consistent export in :mod:`~.export`;
* selection, :mod:`~.identify` (:class:`Identifier`: ranking and the ladder) with its
  candidate builder :mod:`~.candidates`, by significance on noise-weighted residuals
  (:mod:`~.selection`), judged by :mod:`~.residuals` (compare, whiteness, where it fails).

Long runs are built in time chunks (:mod:`~.chunks`) and fitted from per-channel normal
equations (:mod:`~.gram`); several runs are fitted together, prepared one by one or on Dask
workers (:mod:`~.runs`, :func:`prepare_runs`). :mod:`~.synthetic` generates runs with hidden
effects; :mod:`~.report` tells the story in JSON
(``summary``), HTML and the terminal.
"""

from . import chunks, estimation, gram, noise, report, runs, selection, sensors, synthetic
from .export import consistent_link_parameters
from .free_run import free_run
from .identify import Identifier
from .library import KINDS, Candidate
from .modelspec import ModelSpec, apply_effects, load_model, save_model
from .noise import noise_floor
from .report import build_report, figures, summarise, summary_text, write_html, write_json
from .residuals import (
    autocorrelation,
    compare,
    cross_correlation,
    describe,
    metrics,
    predict_baseline,
    residual_diagnostics,
    whiteness,
)
from .runs import fit_and_validation_files, prepare_runs, run_columns, run_files, runs_logging
from .states import ChannelMap, PreparedRun, prepare
from .synthetic import Truth, generate

__all__ = ['ChannelMap', 'PreparedRun', 'prepare', 'predict_baseline', 'metrics', 'compare',
           'autocorrelation', 'cross_correlation', 'whiteness', 'residual_diagnostics',
           'describe', 'free_run', 'consistent_link_parameters', 'KINDS', 'ModelSpec',
           'apply_effects', 'Candidate', 'Identifier', 'save_model', 'load_model', 'Truth',
           'generate', 'build_report', 'write_json', 'write_html', 'figures', 'summarise',
           'summary_text', 'report', 'synthetic', 'estimation', 'sensors', 'noise', 'selection',
           'noise_floor', 'prepare_runs', 'run_files', 'fit_and_validation_files', 'run_columns',
           'runs_logging', 'chunks', 'gram', 'runs']
