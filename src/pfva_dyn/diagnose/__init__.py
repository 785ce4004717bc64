"""The diagnose stage: compare a model with a measured run, find and add what is missing.

Shaped like PySINDy's three stages:

* state estimation, :mod:`~.states` (:func:`prepare`: derivatives, filters, the held-out
  split) and :mod:`~.free_run`;
* the candidate library, :mod:`~.library` (effect kinds and their evidence), with the model
  they change in :mod:`~.modelspec` and the consistent export in :mod:`~.export`;
* selection, :mod:`~.identify` (:class:`Identifier`: ranking and the ladder), judged by
  :mod:`~.residuals` (compare, whiteness, where the model fails).

:mod:`~.synthetic` generates runs with hidden effects; :mod:`~.report` tells the story in JSON
(``summary``), HTML and the terminal.
"""

from . import report, synthetic
from .export import consistent_link_parameters
from .free_run import free_run
from .identify import Identifier
from .library import KINDS, Candidate
from .modelspec import ModelSpec, apply_effects, load_model, save_model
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
from .states import ChannelMap, PreparedRun, prepare
from .synthetic import Truth, generate

__all__ = ['ChannelMap', 'PreparedRun', 'prepare', 'predict_baseline', 'metrics', 'compare',
           'autocorrelation', 'cross_correlation', 'whiteness', 'residual_diagnostics',
           'describe', 'free_run', 'consistent_link_parameters', 'KINDS', 'ModelSpec',
           'apply_effects', 'Candidate', 'Identifier', 'save_model', 'load_model', 'Truth',
           'generate', 'build_report', 'write_json', 'write_html', 'figures', 'summarise',
           'summary_text', 'report',
           'synthetic']
