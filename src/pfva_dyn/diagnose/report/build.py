"""The JSON report of a diagnosis, and atomic file writing.

:func:`build_report` turns a fitted :class:`~pfva_dyn.diagnose.Identifier` (after
:meth:`~pfva_dyn.diagnose.Identifier.ladder`) into a JSON-serialisable dict::

    summary     the story first (see :mod:`.summary`): baseline, final, added in words and
                numbers with units, verdict, headline
    baseline    rms per channel, rms_total, fit_percent (held-out; train / all below)
    filters     derivative_filter, torque_filter, resample, fit grid
    split       the held-out split
    units       torque unit of each channel (N·m; N for a prismatic joint's channel)
    words       where the baseline model fails, in sentences
    candidates  ranked best first on the baseline: kind, joint, input ∈ {va, fa, joint, null},
                explained, params {name: {value, std}} (input side), rms_total_heldout_after,
                collinear, evidence, physical, unphysical (why not, or None), at_bounds (what
                the fit without the physical bounds gave for the parameters held at them)
    ladder      rungs: added, rms_total, rms_total_heldout, white, merit_rms (the figure of
                merit [N·m] when the ladder was given a merit run, else None)
    refused     {key: why}: candidates the ladder refused (their rung raised the figure of
                merit)
    removed     {key: why}: groups the ladder added and removed once later rungs explained
                them
    fitted      effects of the final model with parameters
    final       the final model: rms, rms_total, fit_percent (held-out), words
    noise_floor per channel (channel units) and total, with its sensor and state parts; with
                weighting, selection (rule, overfitting guard), verdict, nothing_left,
                baseline_verdict, rungs_noise and state_estimation (issue 13), when the
                identifier estimates a floor
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..._atomic import atomic_write
from .summary import summarise
from .words import ChannelUnits, channel_units

__all__ = ["build_report", "write_json", "write_text_atomic"]


def clean(o: Any) -> Any:
    """A JSON-ready copy: numpy scalars and arrays to Python, non-finite floats to None."""
    if isinstance(o, dict):
        return {str(k): clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [clean(v) for v in o]
    if isinstance(o, np.ndarray):
        return clean(o.tolist())
    if isinstance(o, (np.floating, float)):
        f = float(o)
        return f if math.isfinite(f) else None
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    return o


def final_diagnostics(ident: Any) -> dict[str, Any]:
    """:func:`~pfva_dyn.diagnose.residual_diagnostics` of the identifier's final residual
    (against its noise floor when it has one), led by the identifier's verdict sentence."""
    from ..selection.residuals import residual_diagnostics
    from .summary import _null_acf

    d = residual_diagnostics(
        ident.run_, ident.residual(), floor=getattr(ident, "_fl", None), null_acf=_null_acf(ident)
    )
    if hasattr(ident, "noise_floor_") and hasattr(ident, "_verdict_words"):
        d["words"] = [ident._verdict_words(ident.rungs_[-1], "final")] + d["words"]
    return d


def build_report(
    ident: Any,
    *,
    free_run: dict[str, Any] | None = None,
    timing: dict[str, float] | None = None,
    max_candidates: int | None = None,
    final_diag: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """JSON-serialisable report of an :class:`~pfva_dyn.diagnose.Identifier`.

    Parameters
    ----------
    ident : Identifier
        Fitted (and usually laddered).
    free_run : dict, optional
        :func:`pfva_dyn.diagnose.free_run` results to include.
    timing : dict, optional
        Wall times [s] to record.
    max_candidates : int, optional
        Candidates listed (best first); default all of them.
    final_diag : dict, optional
        Diagnostics of the final residual, if already computed.
    """
    run = ident.run_
    b = ident.baseline_
    fd = final_diag if final_diag is not None else final_diagnostics(ident)
    cands = []
    for d in ident.initial_ranking_[:max_candidates]:
        cands.append(
            {
                k: d.get(k)
                for k in (
                    "key",
                    "kind",
                    "joint",
                    "input",
                    "explained",
                    "params",
                    "rms_total_heldout_after",
                    "rms_total_train_after",
                    "collinear",
                    "collinear_with",
                    "cond",
                    "evidence",
                    "significant",
                    "significance",
                    "physical",
                    "unphysical",
                    "at_bounds",
                )
            }
        )
    fitted = [
        {k: f[k] for k in ("key", "kind", "joint", "input", "params")}
        for f in ident.fitted_effects()
    ]
    final = ident.score()
    summary = summarise(ident, fd)
    units = channel_units(ident.robot, run.cmap)
    span = getattr(run, "span", (run.t[0], run.t[-1]))  # ranks: the runs' (LightRun)
    rep = {
        "summary": summary,
        "robot": ident.robot.name,
        "channels": list(run.channels),
        "units": summary["units"],
        "inputs": list(run.cmap.inputs),
        "samples": summary["run"]["samples"],  # the measured samples (raw, if irregular)
        "grid_samples": int(getattr(run, "grid_samples", 0) or run.t.size),
        "duration_s": float(span[1] - span[0]),
        "filters": {
            "derivative_filter": run.meta.get("derivative_filter"),
            "torque_filter": run.meta.get("torque_filter"),
            "resample": run.meta.get("resample"),
            "fit_grid": run.meta.get("fit_grid"),
        },
        "split": run.meta.get("split"),
        "baseline": {
            "rms": b["held_out"]["rms"],
            "rms_total": b["held_out"]["rms_total"],
            "fit_percent": b["held_out"]["fit_percent"],
            "fit_percent_total": b["held_out"]["fit_percent_total"],
            "note": "held-out part; train and all below",
            "train": _strip(b["train"]),
            "all": _strip(b["all"]),
            "windows": b["windows"],
            "white": ident.diagnostics_["white"],
        },
        "words": channel_words(ident.diagnostics_["words"], units),
        "candidates": cands,
        "ladder": [
            {
                **{
                    k: g[k]
                    for k in (
                        "added",
                        "kind",
                        "joint",
                        "input",
                        "rms_total",
                        "rms_total_heldout",
                        "white",
                        "explained",
                    )
                },
                "merit_rms": g.get("merit_rms"),
                **({"replaces": g["replaces"], "replaces_why": g.get("replaces_why", "")}
                   if g.get("replaces") else {}),
            }
            for g in ident.rungs_
        ],
        "refused": dict(getattr(ident, "refused_", {})),
        "removed": dict(getattr(ident, "removed_", {})),
        "stop_reason": getattr(ident, "stop_reason_", None),
        "fitted": fitted,
        **noise_section(ident),
        "final": {
            "rms": final["held_out"]["rms"],
            "rms_total": final["held_out"]["rms_total"],
            "fit_percent": final["held_out"]["fit_percent"],
            "fit_percent_total": final["held_out"]["fit_percent_total"],
            "rms_total_train": final["train"]["rms_total"],
            "white": fd["white"],
            "words": channel_words(fd["words"], units),
        },
    }
    if free_run is not None:
        rep["free_run"] = free_run
    if timing:
        rep["timing_s"] = timing
    return clean(rep)


def noise_section(ident: Any) -> dict[str, Any]:
    """Noise floor, whitened RMS, verdict, selection rule and state estimation (issue 13);
    empty for an identifier without a noise floor."""
    nf = getattr(ident, "noise_floor_", None)
    if nf is None or not hasattr(ident, "rungs_"):
        return {}
    from ..selection.evidence import GUARD, RULE

    last, first = ident.rungs_[-1], ident.rungs_[0]
    keys = (
        "rms_heldout",
        "rms_whitened",
        "rms_whitened_heldout",
        "floor_ratio",
        "bias",
        "bias_z",
        "white_channels",
        "verdict",
        "significance",
    )
    units = dict(zip(ident.run_.channels, ident.run_.cmap.units))
    return {
        "noise_floor": {
            "channels": nf["channels"],
            "total": nf["total"],
            "sensor": nf["sensor"],
            "states": nf["states"],
            "method": nf["method"],
            "supported": dict(nf.get("supported") or {}),
            "unit": units if len(set(units.values())) > 1 else "N·m",
            **(
                {
                    "held_out": {
                        k: nf["held_out"][k] for k in ("channels", "total", "sensor", "states")
                    },
                    "note": nf.get("note"),
                }
                if "held_out" in nf
                else {}
            ),
            **(
                {"runs": [{k: r[k] for k in ("segment", "channels", "total")} for r in nf["runs"]]}
                if "runs" in nf
                else {}
            ),
        },
        "weighting": ident.weighting,
        "selection": {
            "rule": RULE,
            "overfitting_guard": GUARD,
            "alpha": ident.alpha,
            "floor_tolerance": ident.floor_tolerance,
        },
        "verdict": last["verdict"]["text"],
        "nothing_left": bool(last["verdict"]["done"]),
        "baseline_verdict": first["verdict"]["text"],
        "rungs_noise": [{k: g.get(k) for k in keys} for g in ident.rungs_],
        "state_estimation": ident.run_.meta.get("state_estimation"),
    }


def channel_words(words: Sequence[str], units: Sequence[ChannelUnits]) -> list[str]:
    """Sentences of :func:`~pfva_dyn.diagnose.describe` in each channel's torque unit: a
    prismatic joint's channel is in N (the sentences are written in N·m)."""
    to_n = {u.channel for u in units if u.torque == "N"}
    out = []
    for w in words:
        ch = w.split(":", 1)[0]
        out.append(re.sub(r"(?<=\d) N·m\b", " N", w) if ch in to_n else w)
    return out


def _strip(m: dict[str, Any]) -> dict[str, Any]:
    return {k: m[k] for k in ("rms", "rms_total", "fit_percent", "fit_percent_total")}


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write text (UTF-8) through a unique temporary file in the target folder, then
    :func:`os.replace` it into place: readers see the old file or the new one, never a part.
    """
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write(p, text)


def write_json(report: dict[str, Any], path: str | Path) -> Path:
    """Write the report dict as JSON (indent 1, UTF-8), atomically."""
    return write_text_atomic(path, json.dumps(clean(report), indent=1, ensure_ascii=False))
