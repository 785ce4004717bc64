"""The HTML report: one self-contained file (figures as base64 PNG, no external resources),
rendered with a Jinja2 template shipped with the package.

Order: the headline (robot and run, held-out split, baseline → final error, what was added in
physical words, the verdict), the ladder figure beside the rung-by-rung list, the per-channel
before/after chart, then where the model fails per channel (words and small multiples), and
the audit trail at the bottom in collapsible sections (errors per channel, ladder rungs, the
full candidate table, the fitted model, filters, resampling, split, timing, figure list).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .build import build_report, final_diagnostics, write_text_atomic
from .figures import BASELINE, FINAL, HELD_OUT, Figure, figures
from .summary import error_words, fit_words, merit_words, split_words
from .words import (
    KIND_WORDS,
    channel_units,
    num,
    pct,
    physical_params,
    seconds,
    where_words,
    with_std,
)

__all__ = ["write_html", "render_html"]

#: Parameter vectors longer than this are summarised (count and largest) in tables.
LONG_VECTOR = 6


def _env() -> Any:
    import jinja2

    return jinja2.Environment(
        loader=jinja2.PackageLoader("pfva_dyn.diagnose.report", "templates"),
        autoescape=jinja2.select_autoescape(["html", "j2"]),
        trim_blocks=True,
        lstrip_blocks=True,
        undefined=jinja2.StrictUndefined,
    )


def _params_cell(
    ident: Any,
    key: str,
    kind: str,
    params: Mapping[str, Any],
    units: Sequence[Any],
    joint: str | None,
    inp: str | None,
) -> dict[str, Any]:
    """Parameters rounded to their uncertainty, with units; a long vector is summarised by
    count and its largest contributions to the torque (value × RMS of its column)."""
    cand = getattr(ident, "candidates_", {}).get(key)
    extra = getattr(cand, "extra", {}) or {}
    u = next(
        (x for x in units if x.joint == joint and x.role == ("motor" if inp == "joint" else inp)),
        None,
    )
    phys = physical_params(kind, params, u, extra.get("link_joints"))
    rows = [(p["label"], with_std(p["value"], p["std"]), p["unit"]) for p in phys.values()]
    if len(rows) <= LONG_VECTOR:
        return {
            "short": ", ".join(f"{a} = {b} {c}".rstrip() for a, b, c in rows),
            "full": None,
            "count": len(rows),
        }
    vals = np.array([abs(p["value"] or 0.0) for p in phys.values()])
    X = getattr(cand, "X", None)
    how = "largest by torque effect"
    if X is not None and X.shape[-1] == len(vals):
        vals = vals * np.sqrt(np.mean(X**2, axis=(0, 1)))
    else:
        how = "largest"
    top = np.argsort(-vals)[:3]
    short = f"{len(rows)} parameters; {how}: " + ", ".join(
        f"{rows[i][0]} = {rows[i][1]} {rows[i][2]}".rstrip() for i in top
    )
    return {"short": short, "full": rows, "count": len(rows)}


def _flat(d: Any, prefix: str = "") -> list[tuple[str, str]]:
    """Nested settings as (key, value) rows, numbers rounded, long lists shortened."""
    rows: list[tuple[str, str]] = []
    if isinstance(d, Mapping):
        for k, v in d.items():
            rows += _flat(v, f"{prefix}{k}" if not prefix else f"{prefix}.{k}")
        return rows
    if isinstance(d, (list, tuple)):
        items = [
            num(x, 4, trim=True)
            if isinstance(x, (int, float)) and not isinstance(x, bool)
            else str(x)
            for x in d
        ]
        txt = (
            ", ".join(items)
            if len(items) <= 8
            else f"{len(items)} items: " + ", ".join(items[:3]) + ", …, " + items[-1]
        )
        return [(prefix, txt)]
    if isinstance(d, bool) or d is None:
        return [(prefix, str(d))]
    if isinstance(d, (int, float)):
        return [(prefix, num(d, 4, trim=True))]
    return [(prefix, str(d))]


def _split_rows(split: Mapping[str, Any] | None) -> list[tuple[str, str]]:
    """The split's rows, several runs first, one row each (not a list of dicts in one cell)."""
    sp = dict(split or {})
    runs = sp.pop("runs", None) or []
    rows: list[tuple[str, str]] = []  # the runs first, then the rest
    for i, r in enumerate(runs, 1):
        src = r.get("source")
        name = ", ".join(map(str, src.values())) if isinstance(src, Mapping) else str(src)
        seg = r.get("segment") or [0, 0]
        rows.append(
            (
                f"run {i} ({r.get('role')})",
                f"{name}: {r.get('samples')} samples on its uniform grid, "
                f"{seg[1] - seg[0]} on the fitting grid (rows {seg[0]}–{seg[1] - 1}), "
                f"cutoff {num(r.get('cutoff_hz'), 3)} Hz, shifted by "
                f"{num(r.get('time_shift_s'), 4, trim=True)} s",
            )
        )
    return rows + _flat(sp)


def _free_run_words(fr: Mapping[str, Any]) -> str:
    line = (
        f"Simulated from the measured torques in windows of {num(fr['window_s'], 3)} s, "
        f"each from the measured state: joint-angle RMS {num(fr['rms_total'], 3)} rad with "
        "the nominal model"
    )
    if fr.get("fitted"):
        line += f", {num(fr['fitted']['rms_total'], 3)} rad with the fitted model"
    for name, f in (("nominal", fr), ("fitted", fr.get("fitted") or {})):
        if f.get("diverged"):
            line += (
                f"; the {name} model ran away (error above {num(f['diverge_rad'], 3)} rad) "
                f"in {len(f['diverged'])} window(s), first at t = "
                f"{num(f['diverged'][0]['t'], 3)} s"
            )
    return line + "."


def render_html(ident: Any, report: Mapping[str, Any], figs: Sequence[Figure]) -> str:
    """The HTML text of a report (see the module doc)."""
    s = report["summary"]
    units = channel_units(ident.robot, ident.run_.cmap)
    unit = s["baseline"]["unit"]
    by_id = {f.id: f for f in figs}
    b, f = s["baseline"], s["final"]
    if unit == "mixed":  # one pair per unit: N·m and N do not add up
        groups = [
            {"unit": u_, "b": num(b["by_unit"][u_]), "f": num(f["by_unit"][u_])}
            for u_ in b["by_unit"]
        ]
    else:
        groups = [{"unit": unit, "b": num(b["rms_total"]), "f": num(f["rms_total"])}]
    tunit = "" if unit == "mixed" else f" {unit}"
    added = [dict(a, after=f"{num(a['rms_total_heldout'])}{tunit}") for a in s["added"]]
    nf = (s.get("noise_floor") or {}).get("channels")
    final_white = {
        c: d["whiteness"]["white"]
        for c, d in report.get("_final_diag", {}).get("channels", {}).items()
    }
    channel_rows = []
    for u in units:
        c = u.channel
        channel_rows.append(
            {
                "channel": c,
                "where": u.where,
                "unit": u.torque,
                "base": num(b["rms"][c]),
                "base_fit": pct(b["fit_percent_channels"].get(c)),
                "final": num(f["rms"][c]),
                "final_fit": pct(f["fit_percent_channels"].get(c)),
                "floor": num(nf[c]) if nf else "",
                "ratio": num(f["rms"][c] / nf[c], 2) if nf else "",
                "white": {True: "yes", False: "no"}.get(final_white.get(c), "–"),
            }
        )
    lad = report["ladder"]
    words_of = {a["key"]: a["words"] for a in s["added"]}
    ladder_rows = []
    for i, g in enumerate(lad):
        prev = lad[i - 1]["rms_total_heldout"] if i else None
        ladder_rows.append(
            {
                "i": i,
                "key": g["added"] or "",
                "words": words_of.get(g["added"], "baseline model"),
                "train": num(g["rms_total"]),
                "held": num(g["rms_total_heldout"]),
                "change": "" if prev is None else pct(100 * (g["rms_total_heldout"] / prev - 1)),
                "white": "yes" if g["white"] else "no",
                "merit": "–" if g.get("merit_rms") is None else num(g["merit_rms"]),
            }
        )
    cand_rows = []
    for i, c in enumerate(report["candidates"], start=1):
        where = where_words(units, c["joint"], c["input"])
        cand_rows.append(
            {
                "i": i,
                "key": c["key"],
                "effect": f"{KIND_WORDS.get(c['kind'], (c['kind'],) * 2)[1]} on {where}"
                if where != "all links"
                else "link inertial parameters (all links)",
                "explained": pct(100 * c["explained"]),
                "after": f"{num(c['rms_total_heldout_after'])}{tunit}",
                "params": _params_cell(
                    ident, c["key"], c["kind"], c["params"], units, c["joint"], c["input"]
                ),
                "collinear": (
                    "yes: " + ", ".join(c["collinear_with"]) if c["collinear_with"] else "yes"
                )
                if c["collinear"]
                else "no",
                "evidence": c["evidence"] + (
                    f"; not physical: {c['unphysical']}" if c.get("unphysical") else "")
                + (f"; held at its physical bounds: {'; '.join(c['at_bounds'])}"
                   if c.get("at_bounds") and not c.get("unphysical") else ""),
            }
        )
    fitted_rows = []
    for fe in report["fitted"]:
        where = where_words(units, fe["joint"], fe["input"])
        label = f"{KIND_WORDS.get(fe['kind'], (fe['kind'],) * 2)[1]} on {where}"
        fitted_rows.append(
            {
                "key": fe["key"],
                "effect": words_of.get(fe["key"], label),
                "params": _params_cell(
                    ident, fe["key"], fe["kind"], fe["params"], units, fe["joint"], fe["input"]
                ),
            }
        )
    filt = report.get("filters") or {}
    audit = [
        {
            "id": "filters",
            "title": "Filters (derivatives and torques)",
            "rows": _flat(
                {
                    "derivative filter": filt.get("derivative_filter"),
                    "torque filter": filt.get("torque_filter"),
                }
            ),
        },
        {
            "id": "resampling",
            "title": "Resampling and fitting grid",
            "rows": _flat({"resample": filt.get("resample"), "fit grid": filt.get("fit_grid")}),
        },
        {"id": "split", "title": "Held-out split", "rows": _split_rows(report.get("split"))},
    ]
    if s.get("noise_floor"):
        audit.append(
            {
                "id": "noise-floor",
                "title": "Noise floor (from the identifier)",
                "rows": _flat(s["noise_floor"]),
            }
        )
    if report.get("timing_s"):
        audit.append({"id": "timing", "title": "Timing [s]", "rows": _flat(report["timing_s"])})
    story_rest = [by_id[k] for k in ("channels",) if k in by_id and by_id[k].png]
    where_figs = [fg for fg in figs if fg.id not in ("ladder", "channels")]
    fl = [fg.record() for fg in figs]
    fr = report.get("free_run")
    ctx = {
        "s": s,
        "errors": error_words(s),
        "fit": fit_words(s),
        "merit": merit_words(report),
        "split": split_words(s["run"]),
        "duration": seconds(s["run"]["duration_s"]),
        "error_groups": groups,
        "colours": {"baseline": BASELINE, "final": FINAL, "held": HELD_OUT},
        "ladder": by_id.get("ladder"),
        "story_rest": story_rest,
        "where": where_figs,
        "words_baseline": report["words"],
        "words_final": report["final"]["words"],
        "free_run": _free_run_words(fr) if fr else None,
        "channel_rows": channel_rows,
        "has_floor": bool(nf),
        "ladder_rows": ladder_rows,
        "refused": list((report.get("refused") or {}).items()),
        "removed": list((report.get("removed") or {}).items()),
        "cand_rows": cand_rows,
        "fitted_rows": fitted_rows,
        "audit_sections": audit,
        "figure_list": fl,
        "figure_json": _safe_json(fl),
    }
    ctx["s"] = dict(s, added=added)  # the template reads copies with the "after" text
    return _env().get_template("report.html.j2").render(**ctx)


def _safe_json(o: Any) -> Any:
    from markupsafe import Markup

    return Markup(json.dumps(o, ensure_ascii=False).replace("</", "<\\/"))


def write_html(ident: Any, path: str | Path, report: dict[str, Any] | None = None) -> Path:
    """Write the self-contained HTML report (atomically) and return its path.

    Parameters
    ----------
    ident : Identifier
        Fitted (and usually laddered).
    path : path
        Target file; written through a temporary file in the same folder.
    report : dict, optional
        :func:`build_report` output (built here if not given). Its ``figures`` entry is set
        to the figure list (id, title, caption, panels, data_panels, channels, notes), so a
        JSON written afterwards records what the HTML shows.
    """
    fd = final_diagnostics(ident)
    rep = report if report is not None else build_report(ident, final_diag=fd)
    figs = figures(ident, rep["summary"], final_diag=fd)
    rep["figures"] = [f.record() for f in figs]
    view = dict(rep, _final_diag=fd)
    return write_text_atomic(path, render_html(ident, view, figs))
