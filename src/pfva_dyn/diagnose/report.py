"""Diagnosis reports: JSON and a self-contained HTML file (figures as base64 PNG).

:func:`build_report` turns a fitted :class:`~pfva_dyn.diagnose.Identifier` (after
:meth:`~pfva_dyn.diagnose.Identifier.ladder`) into a JSON-serialisable dict::

    baseline    rms per channel, rms_total, fit_percent (train / held_out / all)
    filters     derivative_filter, torque_filter, fit grid, split
    words       where the model fails, in sentences
    candidates  ranked best first on the baseline: kind, joint, input ∈ {va, fa, joint, null},
                explained, params {name: {value, std}}, rms_total_heldout_after, collinear,
                evidence
    ladder      rungs: added, rms_total, rms_total_heldout, white
    fitted      effects of the final model with parameters

:func:`write_html` renders it with the figures: residual against time, against each input's
velocity, against shaft angle with its spatial spectrum, against acceleration; residual
autocorrelation with 95 % bounds; cross-correlation with the state signals; the ladder.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["build_report", "write_json", "write_html", "figures"]


def _clean(o: Any) -> Any:
    if isinstance(o, dict):
        return {str(k): _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, np.ndarray):
        return _clean(o.tolist())
    if isinstance(o, (np.floating, float)):
        f = float(o)
        return f if math.isfinite(f) else None
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.bool_,)):
        return bool(o)
    return o


def build_report(ident: Any, *, free_run: dict[str, Any] | None = None,
                 timing: dict[str, float] | None = None, max_candidates: int = 30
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
    max_candidates : int
        Candidates listed (best first).
    """
    run = ident.run_
    b = ident.baseline_
    cands = []
    for d in ident.initial_ranking_[:max_candidates]:
        cands.append({k: d.get(k) for k in ("key", "kind", "joint", "input", "explained",
                                             "params", "rms_total_heldout_after",
                                             "rms_total_train_after", "collinear",
                                             "collinear_with", "cond", "evidence",
                                             "significant", "significance")})
    fitted = [{k: f[k] for k in ("key", "kind", "joint", "input", "params")}
              for f in ident.fitted_effects()]
    final = ident.score()
    rep = {
        "robot": ident.robot.name,
        "channels": list(run.channels),
        "inputs": list(run.cmap.inputs),
        "samples": int(run.t.size),
        "duration_s": float(run.t[-1] - run.t[0]),
        "filters": {"derivative_filter": run.meta.get("derivative_filter"),
                    "torque_filter": run.meta.get("torque_filter"),
                    "resample": run.meta.get("resample"),
                    "fit_grid": run.meta.get("fit_grid")},
        "split": run.meta.get("split"),
        "baseline": {"rms": b["held_out"]["rms"], "rms_total": b["held_out"]["rms_total"],
                     "fit_percent": b["held_out"]["fit_percent"],
                     "fit_percent_total": b["held_out"]["fit_percent_total"],
                     "note": "held-out part; train and all below",
                     "train": _strip(b["train"]), "all": _strip(b["all"]),
                     "windows": b["windows"],
                     "white": ident.diagnostics_["white"]},
        "words": ident.diagnostics_["words"],
        "candidates": cands,
        "ladder": [{k: g[k] for k in ("added", "kind", "joint", "input", "rms_total",
                                      "rms_total_heldout", "white", "explained")}
                   for g in ident.rungs_],
        "stop_reason": getattr(ident, "stop_reason_", None),
        "fitted": fitted,
        **_noise_section(ident),
        "final": {"rms": final["held_out"]["rms"], "rms_total": final["held_out"]["rms_total"],
                  "fit_percent": final["held_out"]["fit_percent"],
                  "rms_total_train": final["train"]["rms_total"],
                  "words": _final_words(ident)},
    }
    if free_run is not None:
        rep["free_run"] = free_run
    if timing:
        rep["timing_s"] = timing
    return _clean(rep)


def _noise_section(ident: Any) -> dict[str, Any]:
    """Noise floor, whitened RMS, verdict, selection rule and state estimation (issue 13)."""
    nf = getattr(ident, "noise_floor_", None)
    if nf is None:
        return {}
    from .selection import GUARD, RULE

    last, first = ident.rungs_[-1], ident.rungs_[0]
    keys = ("rms_heldout", "rms_whitened", "rms_whitened_heldout", "floor_ratio", "bias",
            "bias_z", "white_channels", "verdict", "significance")
    return {
        "noise_floor": {"channels": nf["channels"], "total": nf["total"],
                        "sensor": nf["sensor"], "states": nf["states"], "method": nf["method"],
                        "unit": "N·m"},
        "weighting": ident.weighting,
        "selection": {"rule": RULE, "overfitting_guard": GUARD, "alpha": ident.alpha,
                      "floor_tolerance": ident.floor_tolerance},
        "verdict": last["verdict"]["text"], "nothing_left": bool(last["verdict"]["done"]),
        "baseline_verdict": first["verdict"]["text"],
        "rungs_noise": [{k: g.get(k) for k in keys} for g in ident.rungs_],
        "state_estimation": ident.run_.meta.get("state_estimation"),
    }


def _strip(m: dict[str, Any]) -> dict[str, Any]:
    return {k: m[k] for k in ("rms", "rms_total", "fit_percent", "fit_percent_total")}


def _final_words(ident: Any) -> list[str]:
    from .residuals import residual_diagnostics

    words = residual_diagnostics(ident.run_, ident.residual(),
                                 floor=getattr(ident, "_fl", None))["words"]
    if hasattr(ident, "noise_floor_"):
        words = [ident._verdict_words(ident.rungs_[-1], "final")] + words
    return words


def write_json(report: dict[str, Any], path: str | Path) -> Path:
    """Write the report dict as JSON (indent 1)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(_clean(report), indent=1))
    return p


# --------------------------------------------------------------------------------------------
# figures
# --------------------------------------------------------------------------------------------


def _png(fig: Any) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=72, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _grid(n: int) -> tuple[int, int]:
    c = min(n, 4)
    return int(math.ceil(n / c)), c


def figures(ident: Any) -> dict[str, str]:
    """Base64 PNG figures of the diagnosis: name → data."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .residuals import autocorrelation

    run = ident.run_
    idx = run.fit_index
    tt = run.t[idx]
    r0 = ident.baseline_["residual"]
    r1 = ident.residual()
    ch = list(run.channels)
    m = len(ch)
    rows, cols = _grid(m)
    out: dict[str, str] = {}
    sub = max(1, idx.size // 3000)

    def panel(title: str) -> tuple[Any, np.ndarray]:
        fig, ax = plt.subplots(rows, cols, figsize=(3.4 * cols, 2.4 * rows), squeeze=False)
        fig.suptitle(title)
        for a in ax.ravel()[m:]:
            a.axis("off")
        return fig, ax.ravel()

    fig, ax = panel("Residual against time (grey: baseline, blue: final; line: held-out split)")
    ts = run.meta["split"]["t_split"]
    for k in range(m):
        ax[k].plot(tt[::sub], r0[::sub, k], color="0.6", lw=0.6)
        ax[k].plot(tt[::sub], r1[::sub, k], color="C0", lw=0.6)
        ax[k].axvline(ts, color="k", ls="--", lw=0.8)
        ax[k].set_title(ch[k], fontsize=8)
        ax[k].set_xlabel("t [s]", fontsize=7)
    out["residual_time"] = _png(fig)

    fig, ax = panel("Baseline residual against the input's velocity (low-velocity zone)")
    for k in range(m):
        ax[k].plot(run.dphi[idx[::sub], k], r0[::sub, k], ".", ms=1.5, color="C1")
        vz = ident.diagnostics_["channels"][ch[k]]["velocity_zone"]
        if vz["low_velocity"]:
            for s in (-1, 1):
                ax[k].axvline(s * vz["low_velocity"], color="r", lw=0.8)
        ax[k].set_title(ch[k], fontsize=8)
        ax[k].set_xlabel("dφ [rad/s]", fontsize=7)
    out["residual_velocity"] = _png(fig)

    fig, ax = panel("Spatial spectrum of the baseline residual [N·m] vs cycles/rev")
    for k in range(m):
        sp = ident.diagnostics_["channels"][ch[k]]["spatial_spectrum"]
        if sp["harmonics"]:
            ax[k].bar(sp["harmonics"], sp["amplitude"], color="C2")
        else:
            ax[k].text(0.5, 0.5, f"{sp['revolutions']:.2f} rev only", ha="center",
                       transform=ax[k].transAxes, fontsize=7)
        ax[k].set_title(ch[k], fontsize=8)
    out["spatial_spectrum"] = _png(fig)

    def scatter(title: str, x: np.ndarray, color: str, xlabel: str) -> str:
        """One panel per channel: the baseline residual against x (T_grid, m)."""
        fig, ax = panel(title)
        for k in range(m):
            ax[k].plot(x[::sub, k], r0[::sub, k], ".", ms=1.5, color=color)
            ax[k].set_title(ch[k], fontsize=8)
            ax[k].set_xlabel(xlabel, fontsize=7)
        return _png(fig)

    out["residual_angle"] = scatter("Baseline residual against shaft angle (mod 2π)",
                                    np.mod(run.phi[idx], 2 * np.pi), "C4", "φ mod 2π [rad]")
    out["residual_acceleration"] = scatter("Baseline residual against acceleration",
                                           run.ddphi[idx], "C5", "ddφ [rad/s²]")

    fig, ax = panel("Residual autocorrelation with 95 % bounds (grey: baseline, blue: final)")
    ws = run.white_step
    for k in range(m):
        a0 = autocorrelation(r0[::ws, k], 25)
        a1 = autocorrelation(r1[::ws, k], 25)
        bnd = 1.96 / math.sqrt(r0[::ws, k].size)
        lags = np.arange(26)
        ax[k].bar(lags - 0.2, a0, width=0.4, color="0.6")
        ax[k].bar(lags + 0.2, a1, width=0.4, color="C0")
        ax[k].axhline(bnd, color="r", lw=0.8)
        ax[k].axhline(-bnd, color="r", lw=0.8)
        ax[k].set_title(ch[k], fontsize=8)
    out["autocorrelation"] = _png(fig)

    fig, ax = plt.subplots(figsize=(min(14, 1 + 0.5 * 4 * m), 0.6 + 0.35 * m))
    names = list(run.cmap.inputs)
    M = np.zeros((m, 4 * m))
    labels = []
    for nm in names:
        for lab in ("q", "dq", "ddq", "sign_dq"):
            labels.append(f"{nm}.{lab}")
    for k in range(m):
        cc = ident.diagnostics_["channels"][ch[k]]["correlations"]
        M[k] = [cc[lab]["peak"] for lab in labels]
    im = ax.imshow(M, cmap="coolwarm", vmin=-1, vmax=1, aspect="auto")
    ax.set_yticks(range(m), ch, fontsize=7)
    ax.set_xticks(range(len(labels)), labels, rotation=90, fontsize=6)
    ax.set_title("Cross-correlation of the baseline residual with each state signal (peak)")
    fig.colorbar(im, ax=ax)
    out["cross_correlation"] = _png(fig)

    rungs = ident.rungs_
    fig, ax = plt.subplots(figsize=(max(5, 0.6 * len(rungs) + 2), 3.2))
    x = np.arange(len(rungs))
    ax.plot(x, [g["rms_total"] for g in rungs], "o-", label="train")
    ax.plot(x, [g["rms_total_heldout"] for g in rungs], "s-", label="held-out")
    ax.set_xticks(x, ["baseline"] + [str(g["added"]) for g in rungs[1:]], rotation=60,
                  ha="right", fontsize=7)
    ax.set_ylabel("RMS torque error [N·m]")
    ax.set_yscale("log")
    ax.set_title("Ladder: error per rung")
    ax.legend()
    out["ladder"] = _png(fig)
    return out


def _table(rows: list[list[Any]], head: list[str]) -> str:
    h = "".join(f"<th>{html.escape(str(c))}</th>" for c in head)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>"
                   for r in rows)
    return f"<table><tr>{h}</tr>{body}</table>"


def _fmt_params(p: dict[str, Any], n: int = 8) -> str:
    items = []
    for k, v in list(p.items())[:n]:
        s = f"{v['value']:.4g}"
        if v.get("std") is not None:
            s += f" ± {v['std']:.2g}"
        items.append(f"{k}={s}")
    if len(p) > n:
        items.append(f"… ({len(p)} parameters)")
    return ", ".join(items)


def write_html(ident: Any, path: str | Path, report: dict[str, Any] | None = None) -> Path:
    """Write a self-contained HTML report (figures embedded, readable offline)."""
    rep = report if report is not None else build_report(ident)
    figs = figures(ident)
    b = rep["baseline"]
    parts = ["<!DOCTYPE html><html><head><meta charset='utf-8'>",
             f"<title>pfva diagnose: {html.escape(str(rep['robot']))}</title>",
             "<style>body{font-family:sans-serif;max-width:1200px;margin:auto}"
             "table{border-collapse:collapse;font-size:12px}td,th{border:1px solid #bbb;"
             "padding:2px 6px}img{max-width:100%}</style></head><body>",
             f"<h1>Model versus measurement: {html.escape(str(rep['robot']))}</h1>",
             f"<p>{rep['samples']} samples over {rep['duration_s']:.2f} s; held-out: last "
             f"{100 * rep['split']['held_out']:.0f} % (t ≥ {rep['split']['t_split']:.2f} s)."
             "</p>",
             "<h2>Filters</h2><pre>" + html.escape(json.dumps(rep["filters"], indent=1))
             + "</pre>",
             "<h2>Baseline (held-out)</h2>",
             f"<p>RMS total {b['rms_total']:.4g} N·m, fit {b['fit_percent_total']:.1f} %.</p>",
             _table([[c, f"{b['rms'][c]:.4g}", "" if b['fit_percent'][c] is None
                      else f"{b['fit_percent'][c]:.1f}"] for c in rep["channels"]],
                    ["channel", "RMS [N·m]", "fit [%]"]),
             "<h2>Where the model fails</h2><ul>"
             + "".join(f"<li>{html.escape(w)}</li>" for w in rep["words"]) + "</ul>",
             "<h2 id='ranking'>Candidate ranking (baseline)</h2>",
             _table([[i + 1, c["kind"], c["joint"], c["input"], f"{c['explained']:.4f}",
                      f"{c['rms_total_heldout_after']:.4g}", _fmt_params(c["params"]),
                      "yes: " + ", ".join(c["collinear_with"]) if c["collinear"] else "no",
                      c["evidence"]] for i, c in enumerate(rep["candidates"])],
                    ["#", "kind", "joint", "input", "explained", "held-out RMS after [N·m]",
                     "parameters", "collinear", "evidence"]),
             "<h2 id='ladder'>Ladder</h2>",
             _table([[i, g["added"] or "baseline", f"{g['rms_total']:.4g}",
                      f"{g['rms_total_heldout']:.4g}", g["white"]]
                     for i, g in enumerate(rep["ladder"])],
                    ["rung", "added", "train RMS [N·m]", "held-out RMS [N·m]", "white"]),
             f"<p>Stopped: {html.escape(str(rep.get('stop_reason')))}</p>",
             "<h2>Fitted model</h2>",
             _table([[f["kind"], f["joint"], f["input"], _fmt_params(f["params"])]
                     for f in rep["fitted"]], ["kind", "joint", "input", "parameters"]),
             "<h2>Final residual</h2><ul>"
             + "".join(f"<li>{html.escape(w)}</li>" for w in rep["final"]["words"]) + "</ul>"]
    if "free_run" in rep and rep["free_run"]:
        fr = rep["free_run"]
        line = (f"<h2>Free-run residual</h2><p>Simulated from the measured torques in windows "
                f"of {fr['window_s']:.2f} s, each from the measured state: joint-angle RMS "
                f"{fr['rms_total']:.4g} rad with the nominal model")
        if fr.get("fitted"):
            line += f", {fr['fitted']['rms_total']:.4g} rad with the fitted model"
        for name, f in (("nominal", fr), ("fitted", fr.get("fitted") or {})):
            if f.get("diverged"):
                line += (f"; the {name} model ran away (error above {f['diverge_rad']:g} rad) "
                         f"in {len(f['diverged'])} window(s), first at t = "
                         f"{f['diverged'][0]['t']:.3g} s")
        parts.append(line + ".</p>")
    parts.append("<h2>Figures</h2>")
    for name, data in figs.items():
        parts.append(f"<h3>{html.escape(name)}</h3>"
                     f"<img alt='{html.escape(name)}' src='data:image/png;base64,{data}'>")
    parts.append("</body></html>")
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text("\n".join(parts), encoding="utf-8")
    return p
