"""Diagnosis reports that tell the story first: what was wrong, what was added, what is left.

Three outputs with the same content:

* the JSON report (:func:`build_report`, :func:`write_json`), whose ``summary`` object
  (:func:`summarise`) holds the baseline and final held-out errors, the effects added in
  words and numbers with units, and the verdict;
* the closing block of ``pfva diagnose`` (:func:`summary_text`);
* a self-contained HTML file (:func:`write_html`): the headline and the ladder figure first,
  where the model fails per channel next, the audit trail at the bottom.

Modules: :mod:`.words` (units per channel, rounding, effects in words), :mod:`.summary`,
:mod:`.build` (JSON, atomic writing), :mod:`.figures` (matplotlib), :mod:`.html` (Jinja2
template ``templates/report.html.j2``).
"""

from .build import build_report, write_json, write_text_atomic
from .figures import Figure, figures
from .html import render_html, write_html
from .summary import noise_floor, summarise, summary_text
from .words import channel_units, effect_words

__all__ = [
    "build_report",
    "write_json",
    "write_html",
    "render_html",
    "figures",
    "Figure",
    "summarise",
    "summary_text",
    "noise_floor",
    "channel_units",
    "effect_words",
    "write_text_atomic",
]
