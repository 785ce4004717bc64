"""The story of a diagnosis in a few numbers and sentences: what was wrong, what was added,
what is left.

:func:`summarise` builds the ``summary`` object of the JSON report from a fitted (and usually
laddered) :class:`~pfva_dyn.diagnose.Identifier`; :func:`summary_text` writes the same content
as the closing block of ``pfva diagnose``. The HTML headline is rendered from the same object,
so the three always agree. Every number comes from the ladder: ``baseline.rms_total`` is the
first rung's held-out RMS, ``final.rms_total`` the last one's, and each ``added`` entry carries
the held-out RMS after its rung.

Noise floor
-----------
When the identifier estimates a per-channel noise floor (an attribute ``noise_floor_``: a
mapping channel → RMS in channel units, a mapping holding such a mapping under ``channels``,
or a sequence in channel order), the errors are also given in noise-floor units (RMS over the
channels of residual / floor) and the verdict tests the final residual against 1.2 × the floor.
Without one, the verdict rests on whiteness and bias alone. An identifier's own verdict
(``verdict_``: a string, or a dict with ``words``) takes precedence: it decides whether
anything is left, and its words are used where the report's own test disagrees.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .words import (
    KIND_WORDS,
    ChannelUnits,
    and_join,
    channel_units,
    compact,
    effect_words,
    num,
    pct,
    physical_params,
    presliding_words,
    seconds,
    unit_groups,
    where_words,
)

__all__ = ["summarise", "summary_text", "noise_floor", "AT_FLOOR"]

#: A channel is "at the noise floor" when its held-out RMS is at most this many floors.
AT_FLOOR = 1.2


# --------------------------------------------------------------------------------------------
# inputs from the identifier (tolerant of what it provides)
# --------------------------------------------------------------------------------------------


def noise_floor(ident: Any, channels: Sequence[str]) -> dict[str, float] | None:
    """Per-channel noise floor [channel units] if the identifier provides one, else None.

    Looks at ``ident.noise_floor_`` and then at ``ident.diagnostics_["noise_floor"]``; accepts
    {channel: value}, {"channels": {channel: value}, ...} (also under ``per_channel`` or
    ``rms``; a ``held_out`` floor, of a separate validation run, first), or a sequence of
    values in channel order. Entries may be numbers or dicts with ``rms``/``value``.
    """
    nf = getattr(ident, "noise_floor_", None)
    if nf is None:
        nf = (getattr(ident, "diagnostics_", None) or {}).get("noise_floor")
    if nf is None:
        return None

    def val(x: Any) -> float | None:
        if isinstance(x, Mapping):
            x = x.get("rms", x.get("value"))
        try:
            f = float(x)
        except (TypeError, ValueError):
            return None
        return f if math.isfinite(f) and f > 0 else None

    out: dict[str, float | None]
    if isinstance(nf, Mapping):
        if isinstance(nf.get("held_out"), Mapping):  # a separate validation run's own floor
            nf = nf["held_out"]
        for key in ("channels", "per_channel", "rms"):
            if isinstance(nf.get(key), Mapping):
                nf = nf[key]
                break
        out = {c: val(nf[c]) for c in channels if c in nf}
    else:
        try:
            seq = list(np.asarray(nf, dtype=float).ravel())
        except (TypeError, ValueError):
            return None
        if len(seq) != len(channels):
            return None
        out = {c: val(v) for c, v in zip(channels, seq)}
    if len(out) != len(channels) or any(v is None for v in out.values()):
        return None
    return {c: float(v) for c, v in out.items() if v is not None}


def _identifier_verdict(ident: Any) -> tuple[str, bool] | None:
    """The identifier's own verdict (words, nothing left?) if it gives one."""
    v = getattr(ident, "verdict_", None)
    if isinstance(v, str) and v:
        return v, "nothing systematic is left" in v.lower()
    if isinstance(v, Mapping) and isinstance(v.get("words"), str):
        w = v["words"]
        return w, bool(v.get("nothing_left", "nothing systematic is left" in w.lower()))
    return None


# --------------------------------------------------------------------------------------------
# pieces
# --------------------------------------------------------------------------------------------


def _group_rms(rms: Mapping[str, float], units: Sequence[ChannelUnits]) -> dict[str, float]:
    """RMS over the channels of each unit (equal sample counts: RMS of the channel RMS)."""
    out = {}
    for unit, ks in unit_groups(units).items():
        out[unit] = float(math.sqrt(np.mean([rms[units[k].channel] ** 2 for k in ks])))
    return out


def _noise_units(rms: Mapping[str, float], nf: Mapping[str, float] | None) -> float | None:
    if not nf:
        return None
    return float(math.sqrt(np.mean([(rms[c] / nf[c]) ** 2 for c in nf])))


def _error_block(
    rms_total: float,
    metrics: Mapping[str, Any],
    units: Sequence[ChannelUnits],
    nf: Mapping[str, float] | None,
) -> dict[str, Any]:
    rms = {c: float(v) for c, v in metrics["rms"].items()}
    by_unit = _group_rms(rms, units)
    unit = next(iter(by_unit)) if len(by_unit) == 1 else "mixed"
    d = {
        "rms_total": float(rms_total),
        "unit": unit,
        "by_unit": by_unit,
        "fit_percent": metrics.get("fit_percent_total"),
        "rms": rms,
        "fit_percent_channels": dict(metrics.get("fit_percent") or {}),
        "noise_units": _noise_units(rms, nf),
    }
    if nf:
        d["noise_units_channels"] = {c: rms[c] / nf[c] for c in nf}
    return d


def _added(ident: Any, units: Sequence[ChannelUnits]) -> list[dict[str, Any]]:
    """The effects in ladder order, with their final fitted parameters in physical words."""
    fitted = {f["key"]: f for f in ident.fitted_effects()}
    run = ident.run_
    out = []
    for i, g in enumerate(ident.rungs_[1:], start=1):
        key = g["added"]
        f = fitted.get(key)
        cand = ident.candidates_.get(key)
        kind = g.get("kind") or (f["kind"] if f else str(key).split("@")[0])
        joint = f["joint"] if f else g.get("joint")
        inp = f["input"] if f else g.get("input")
        u = next(
            (
                x
                for x in units
                if x.joint == joint and x.role == ("motor" if inp == "joint" else inp)
            ),
            None,
        )
        extra = dict(getattr(cand, "extra", {}) or {})
        links = extra.get("link_joints")
        params = physical_params(kind, f["params"], u, links) if f else {}
        where = where_words(units, joint, inp)
        words = effect_words(kind, where, params, extra=extra)
        contrib: dict[str, float] = {}
        X = getattr(cand, "X", None)
        if f is not None and X is not None and X.shape[-1] == len(f["theta"]):
            c = X @ np.asarray(f["theta"], float)
            r = np.sqrt(np.mean(c**2, axis=0))
            contrib = {run.channels[k]: float(r[k]) for k in range(r.size) if r[k] > 0}
        elif f is not None and key in getattr(ident, "effect_rms_", {}):  # fitted on ranks
            r = ident.effect_rms_[key]
            contrib = {run.channels[k]: float(r[k]) for k in range(r.size) if r[k] > 0}
        notes = list(extra.get("clipped") or [])
        if f and f.get("at_bounds"):
            notes.append("held at its physical bound where the fit without the bound "
                         "gives " + "; ".join(f["at_bounds"]))
        if g.get("replaces"):
            notes.append(
                f"replaces {g['replaces']}, which the ladder had added here: "
                + g.get("replaces_why", "it is not significantly better once the later "
                        "rungs were added"))
        if kind == "coulomb" and any(
            (params.get(n) or {}).get("value", 0) < 0 for n in ("fc_pos", "fc_neg")
        ):
            notes.append("a level is negative: saved as symmetric Coulomb friction plus an offset")
        if kind == "efficiency" and any(
            (params.get(n) or {}).get("value", 0) > 1 for n in ("eta_forward", "eta_backdrive")
        ):
            notes.append("η > 1 is unphysical: the saved model clips it to 1")
        if kind in ("inertial", "payload") and contrib:
            tot = math.sqrt(sum(v**2 for v in contrib.values()) / len(run.channels))
            unit = units[0].torque if len(unit_groups(units)) == 1 else "channel units"
            top = max(contrib, key=contrib.get)
            tu = next(x for x in units if x.channel == top)
            words += (
                f", changing the predicted torques by {num(tot, 2)} {unit} RMS "
                f"(most on {tu.where}, {num(contrib[top], 2)} {tu.torque})"
            )
        out.append(
            {
                "rung": i,
                "key": key,
                "kind": kind,
                "joint": joint,
                "input": inp,
                "where": where,
                "words": words,
                "params": params,
                "effect_rms": contrib,
                "notes": notes,
                "rms_total_heldout": float(g["rms_total_heldout"]),
                "rms_total_train": float(g["rms_total"]),
            }
        )
    return out


def _added_phrase(added: Sequence[Mapping[str, Any]], units: Sequence[ChannelUnits]) -> str:
    """``link inertial parameters, Coulomb friction on all 7 joints and ...``."""
    by_kind: dict[str, list[str]] = {}
    for a in added:
        by_kind.setdefault(a["kind"], []).append(a["where"])
    n_places = len({u.where for u in units})
    single_input = all(u.joint_side for u in units)
    parts = []
    for kind, wheres in by_kind.items():
        name = KIND_WORDS.get(kind, (kind, kind))[1]
        wheres = list(dict.fromkeys(wheres))
        if wheres == ["all links"]:
            parts.append(name)
        elif len(wheres) == n_places and n_places > 2:
            parts.append(f"{name} on all {n_places} {'joints' if single_input else 'inputs'}")
        else:
            parts.append(f"{name} on {compact(wheres)}")
    return and_join(parts)


_FEATURES = [
    ("low_velocity", "concentrated at low velocity"),
    ("sign", "sign-dependent"),
    ("velocity", "proportional to velocity"),
    ("other_velocity", "dragged by the other input's velocity"),
    ("acceleration", "correlated with acceleration"),
    ("periodic", "periodic in shaft angle"),
    ("bias", "biased"),
    ("timing", "in step with the torque's rate of change, as a delay between the torque and "
     "angle channels would be"),
    ("torque_reversal", "concentrated where the torque changes sign, as backlash or a dead "
     "zone would be"),
    ("drift", "with a sign-dependent part that changes over the run, as friction drifting "
     "(warming up) would"),
]


def _features(d: Mapping[str, Any]) -> list[str]:
    """Which signatures a channel's residual shows (thresholds of :func:`describe`)."""
    f = []
    vz = d.get("velocity_zone") or {}
    if vz.get("low_velocity") is not None and (vz.get("low_share") or 0) > 0.3:
        f.append("low_velocity")
    if abs(d.get("corr_sign", 0)) > 0.3:
        f.append("sign")
    if abs(d.get("corr_velocity", 0)) > 0.3:
        f.append("velocity")
    ov = d.get("corr_other_velocity")
    if ov is not None and abs(ov) > 0.3:
        f.append("other_velocity")
    if abs(d.get("corr_accel", 0)) > 0.3:
        f.append("acceleration")
    sp = d.get("spatial_spectrum") or {}
    if any(sp.get("significant") or []):
        f.append("periodic")
    if d.get("rms", 0) > 0 and abs(d.get("mean", 0)) > 0.5 * d["rms"]:
        f.append("bias")
    from ..selection.residuals import cause_signatures

    return f + cause_signatures(d.get("causes"))


def _verdict(
    ident: Any,
    diag: Mapping[str, Any],
    final: Mapping[str, Any],
    units: Sequence[ChannelUnits],
    nf: Mapping[str, float] | None,
) -> dict[str, Any]:
    chans = diag["channels"]
    where = {u.channel: u.where for u in units}
    unit_of = {u.channel: u.torque for u in units}
    left: list[str] = []
    feats: dict[str, list[str]] = {}
    plain: list[str] = []
    above: list[str] = []
    # "at the floor": 1.2x, or the identifier's own tolerance when it is wider (the sampling
    # spread of the floor at the run's few effective samples, see Identifier)
    at = AT_FLOOR
    try:
        at = max(at, float(ident.rungs_[-1]["verdict"]["tolerance"]))
    except (AttributeError, IndexError, KeyError, TypeError, ValueError):
        pass
    for u in units:
        d = chans[u.channel]
        fs = _features(d)
        white = bool(d["whiteness"]["white"])
        over = bool(nf) and final["rms"][u.channel] > at * nf[u.channel]
        if over:
            above.append(u.channel)
        if white and "bias" not in fs and not over:
            continue
        left.append(u.channel)
        for f in fs:
            feats.setdefault(f, []).append(u.channel)
        if not fs:
            plain.append(u.channel)
    if "timing" in feats:  # a delay also drifts the residual and gathers it at torque turns
        for k in ("drift", "torque_reversal"):
            feats.pop(k, None)
    white_all = all(bool(chans[c]["whiteness"]["white"]) for c in chans)
    nothing = not left
    if nothing:
        why = "the residual is white on every channel"
        if nf:
            why = f"the residual is white and within {at:.2g}× the noise floor on every channel"
        words = f"Nothing systematic is left: {why}."
    else:
        n_nw = sum(not chans[c]["whiteness"]["white"] for c in left)
        n_bias = sum("bias" in _features(chans[c]) for c in left)
        why = []
        if n_nw:
            why.append("not white" if n_nw == len(left) else f"{n_nw} not white")
        if n_bias:
            why.append("biased" if n_bias == len(left) else f"{n_bias} biased")
        if nf and above:
            why.append(
                f"{'all' if len(above) == len(left) else len(above)} above "
                f"{at:.2g}× the noise floor"
            )
        head = f"Something systematic is left on {len(left)} of {len(units)} channels"
        if why:
            head += f" ({', '.join(why)})"
        phrases = []
        for key, text in _FEATURES:
            if key in feats:
                phrases.append(f"{text} on {compact([where[c] for c in feats[key]])}")
        if plain:
            phrases.append(
                f"no single state signal explains it on {compact([where[c] for c in plain])}"
            )
        big = max(left, key=lambda c: final["rms"][c] / (nf[c] if nf else 1.0))
        big_txt = f"{where[big]}, {num(final['rms'][big])} {unit_of[big]}"
        if nf:
            big_txt += f" = {num(final['rms'][big] / nf[big], 2)}× its noise floor"
        words = f"{head}: " + "; ".join(phrases) + f". Largest: {big_txt}."
    report_words = words
    own = _identifier_verdict(ident)
    if own is not None:
        # the identifier decides (its floor test is calibrated to the effective samples, its
        # bias test to the standard error); where the report agrees, its words say where and
        # what, else the identifier's own words stand
        if own[1] != nothing:
            words = own[0]
            if own[1] and own[0].strip().lower() == "nothing systematic is left":
                # Identifier.verdict_'s bare words: judged on the fitted residual over the
                # whole fitting grid (the report's figures are the exported model's)
                words = (
                    "Nothing systematic is left: the fitted residual is white, unbiased "
                    f"and within {at:.2g}× the noise floor on every channel."
                )
        nothing = own[1]
    return {
        "nothing_left": nothing,
        "words": words,
        "source": "identifier" if own else "report",
        "report_words": report_words,
        "white": white_all,
        "channels_left": left,
        "features": feats,
        "at_floor": (not above) if nf else None,
        "channels_above_floor": above,
    }


def _run_words(ident: Any) -> dict[str, Any]:
    run = ident.run_
    meta = run.meta
    src = meta.get("source")
    sp = meta.get("split") or {}
    if src is None and meta.get("generator"):
        src = f"generated by {meta['generator']}"
        if meta.get("seed") is not None and len(sp.get("runs") or ()) < 2:  # the first run's
            src += f" (seed {meta['seed']})"
    t0, t1 = getattr(run, "span", (float(run.t[0]), float(run.t[-1])))  # ranks: the runs'
    t0, t1 = float(t0), float(t1)
    # the measured samples: an irregular run's raw ones, not those of the grid it is on
    smp = getattr(run, "sampling", None)
    n_meas = (
        int(smp.t_raw.size)
        if smp is not None
        else int(getattr(run, "raw_samples", 0) or run.t.size)
    )  # several runs' ranks: theirs
    return {
        "robot": str(ident.robot.name),
        "source": src,
        "samples": n_meas,
        "duration_s": t1 - t0,
        "dt_s": float(run.dt),
        "channels": list(run.channels),
        "held_out": {
            "fraction": sp.get("held_out"),
            "t_split_s": sp.get("t_split"),
            "t_end_s": t1,
            "samples": sp.get("held_samples"),
            "train_samples": sp.get("train_samples"),
            "runs": [r.get("role") for r in sp.get("runs") or []],
        },
        # where the velocities came from when the run logs them (``None`` otherwise)
        "velocities": velocity_words((meta.get("state_estimation") or {}).get("velocities")),
        # the torques' delay behind the angles, when one was removed (``None`` otherwise)
        "torque_delay_s": _delay_of(meta),
        "timing": delay_words(_delay_of(meta)),
        # the low pass the torques were stored through, when one was found (``None``)
        "torque_lowpass_hz": (meta.get("sensor_lowpass") or {}).get("corner_hz"),
        "stored_lowpass": lowpass_words((meta.get("sensor_lowpass") or {}).get("corner_hz")),
        # the Coulomb frictions' presliding displacements, when the run has them (``None``)
        "presliding_rad": meta.get("presliding") or None,
        "presliding": presliding_words(meta.get("presliding")),
    }


def lowpass_words(corner: float | None) -> str | None:
    """The low pass the torques were stored through in words; None without one."""
    return (None if not corner else f"the torques were stored low-passed at about {corner:.3g} "
            "Hz, and every prediction is filtered alike (the log's, not the robot's dynamics, "
            "so not in the saved model)")


def _delay_of(meta: Mapping[str, Any]) -> float | None:
    """The delay [s] removed from the run's torques (``meta["state_estimation"]
    ["torque_delay"]``), or None."""
    d = ((meta.get("state_estimation") or {}).get("torque_delay") or {}).get("seconds")
    return float(d) if d else None


def delay_words(delay: float | None) -> str | None:
    """The torques' delay in words, e.g. ``"the torques trail the angles by 4.9 ms (removed
    before the fit: the log's timing, not the robot's dynamics)"``; None without one."""
    if not delay:
        return None
    return (f"the torques {_trail(delay)} (removed before the fit: the log's timing, not the "
            "robot's dynamics, so not in the saved model)")


def _trail(d: float) -> str:
    """``"trail the angles by 4.9 ms"`` (``"lead ..."`` for a negative delay ``d`` [s])."""
    return f"{'trail' if d > 0 else 'lead'} the angles by {abs(d) * 1e3:.2g} ms"


def _realigned_stop(reason: Any, meta: Mapping[str, Any]) -> Any:
    """The ladder's stop reason of a realigned run (:func:`_realigned`): "nothing systematic
    is left" only once the torques' delay is removed, said first."""
    d = _delay_of(meta)
    if not d or not isinstance(reason, str) or \
            not reason.lower().startswith("nothing systematic is left"):
        return reason
    return (f"the torques' delay of {abs(d) * 1e3:.2g} ms behind the angles removed, "
            f"{reason}" if d > 0 else
            f"the torques' lead of {abs(d) * 1e3:.2g} ms on the angles removed, {reason}")


def _realigned(verdict: dict[str, Any], meta: Mapping[str, Any]) -> dict[str, Any]:
    """The verdict of a run whose torques were realigned (:func:`_delay_of`): a delay is
    something systematic of the log that the model does not hold, so it is never "nothing
    systematic is left"; the words name it first."""
    d = _delay_of(meta)
    if not d:
        return verdict
    out = dict(verdict)
    lead = (f"The torques {_trail(d)}, as a delay between the torque and angle channels "
            "would be (removed before the fit; a property of the log, not in the saved model)")
    w = str(verdict.get("words", ""))
    if verdict.get("nothing_left"):
        rest = w.split(":", 1)[1].strip() if ":" in w else w
        out["words"] = f"{lead}; with it removed nothing else is left: {rest}"
    else:
        out["words"] = f"{lead}. {w}"
    out["nothing_left"] = False
    out["timing_removed_s"] = d
    return out


def velocity_words(record: dict[str, Any] | None) -> str | None:
    """Where the velocities came from, in words (``None`` when no input logs a velocity).

    ``record`` is ``meta["state_estimation"]["velocities"]`` of a prepared run
    (:func:`~.states.velocities.logged_velocities`), e.g.
    ``"velocities and accelerations from the logged velocities of panda_joint1–7 (their lag
    of 5.3 ms behind the angles removed)"``.
    """
    ins = (record or {}).get("inputs") or {}
    if not ins:
        return None

    def name(c: str) -> str:
        return c[:-2] if c.endswith(".q") else c

    used = [c for c, r in ins.items() if r.get("used")]
    kept = [c for c, r in ins.items() if not r.get("used")]
    parts = []
    if used:
        lag = float(np.median([ins[c]["lag_s"] for c in used]))
        when = ("in step with the angles" if abs(lag) < 1e-4 else
                f"their lag of {lag * 1e3:.2g} ms behind the angles removed" if lag > 0 else
                f"their lead of {-lag * 1e3:.2g} ms on the angles removed")
        parts.append(f"velocities and accelerations from the logged velocities of "
                     f"{compact([name(c) for c in used])} ({when})")
    heads: dict[str, list[str]] = {}  # the reasons, without their numbers
    for c in kept:
        heads.setdefault(str(ins[c].get("why", "")).split(" (")[0].split(":")[0], []).append(c)
    for why, cs in heads.items():
        parts.append(f"from the angles for {compact([name(c) for c in cs])} (the logged "
                     f"velocity {why})")
    return "; ".join(parts)


# --------------------------------------------------------------------------------------------
# the summary
# --------------------------------------------------------------------------------------------


def _null_acf(ident: Any) -> Any:
    """The noise floor's own autocorrelation (the whiteness test's null), if it has one."""
    nf = getattr(ident, "noise_floor_", None)
    return nf.get("acf") if isinstance(nf, dict) else None


def _supported(ident: Any) -> dict[str, str]:
    """{channel: words} where the noise floor was raised to what the data support."""
    nf = getattr(ident, "noise_floor_", None)
    return dict(nf.get("supported") or {}) if isinstance(nf, dict) else {}


def summarise(ident: Any, final_diagnostics: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The ``summary`` object: baseline, final, added (words and numbers), verdict.

    Parameters
    ----------
    ident : Identifier
        Fitted, usually after :meth:`~pfva_dyn.diagnose.Identifier.ladder`.
    final_diagnostics : dict, optional
        :func:`~pfva_dyn.diagnose.residual_diagnostics` of the final residual (computed here
        if not given).

    Returns
    -------
    dict
        ``run`` (robot, source, samples, duration_s, held_out {fraction, t_split_s, ...}),
        ``units`` {channel: "N·m" | "N"}, ``noise_floor`` ({channels, rms_total} or None),
        ``baseline`` and ``final`` ({rms_total [channel units], unit, by_unit, fit_percent,
        rms, noise_units}), ``reduction_percent``, ``added`` (list in ladder order: key, kind,
        joint, input, where, words, params {name: {value, std, unit, label}}, effect_rms,
        rms_total_heldout), ``added_words``, ``verdict`` (nothing_left, words, channels_left,
        ...), ``stop_reason``, ``refused`` ({key: why}: rungs undone for raising the figure
        of merit), ``removed`` ({key: why}: groups removed once later rungs explained them),
        ``headline``.
    """
    from ..selection.residuals import residual_diagnostics

    run = ident.run_
    units = channel_units(ident.robot, run.cmap)
    diag = (
        final_diagnostics
        if final_diagnostics is not None
        else residual_diagnostics(run, ident.residual(), null_acf=_null_acf(ident))
    )
    nf = noise_floor(ident, run.channels)
    rungs = ident.rungs_
    base = _error_block(rungs[0]["rms_total_heldout"], ident.baseline_["held_out"], units, nf)
    final = _error_block(rungs[-1]["rms_total_heldout"], ident.score()["held_out"], units, nf)
    final["rms_total_train"] = float(rungs[-1]["rms_total"])
    added = _added(ident, units)
    verdict = _realigned(_verdict(ident, diag, final, units, nf), run.meta)
    s: dict[str, Any] = {
        "run": _run_words(ident),
        "units": {u.channel: u.torque for u in units},
        "noise_floor": None
        if nf is None
        else {"channels": nf, "rms_total": float(math.sqrt(np.mean([v**2 for v in nf.values()]))),
              # {channel: words}: the floor raised to what the data support
              "supported": _supported(ident)},
        "baseline": base,
        "final": final,
        "reduction_percent": (
            100.0 * (1.0 - final["rms_total"] / base["rms_total"])
            if base["rms_total"] > 0
            else None
        ),
        "added": added,
        "added_words": _added_phrase(added, units),
        "verdict": verdict,
        "stop_reason": _realigned_stop(getattr(ident, "stop_reason_", None), run.meta),
        "refused": dict(getattr(ident, "refused_", {})),
        "removed": dict(getattr(ident, "removed_", {})),
    }
    s["headline"] = headline(s)
    return s


def error_words(s: Mapping[str, Any]) -> str:
    """``1.85 → 0.152 N·m held-out RMS (fit 73.3 % → 97.8 %)``, per unit when mixed, and in
    noise-floor units when known."""
    b, f = s["baseline"], s["final"]
    if b["unit"] != "mixed":
        txt = f"{num(b['rms_total'])} → {num(f['rms_total'])} {b['unit']} held-out RMS"
    else:
        txt = (
            ", ".join(f"{num(b['by_unit'][u])} → {num(f['by_unit'][u])} {u}" for u in b["by_unit"])
            + " held-out RMS"
        )
    if b.get("noise_units") is not None:
        txt += f" ({num(b['noise_units'], 2)} → {num(f['noise_units'], 2)}× the noise floor)"
    txt += f", fit {pct(b['fit_percent'])} → {pct(f['fit_percent'])}"
    return txt


def fit_words(s: Mapping[str, Any]) -> str:
    """``fit 73.3 % → 97.8 %, 92 % less error`` (and noise-floor units when known)."""
    b, f = s["baseline"], s["final"]
    txt = f"fit {pct(b['fit_percent'])} → {pct(f['fit_percent'])}"
    if s.get("reduction_percent") is not None:
        txt += f", {pct(s['reduction_percent'], 0)} less error"
    if b.get("noise_units") is not None:
        txt += f"; {num(b['noise_units'], 2)} → {num(f['noise_units'], 2)}× the noise floor"
    return txt


def headline(s: Mapping[str, Any]) -> str:
    """The one-sentence story: errors, what was added, and the verdict."""
    txt = error_words(s)
    if s["added"]:
        txt += f", by adding {s['added_words']}"
    else:
        txt += " (nothing added)"
    return txt + ". " + s["verdict"]["words"]


def split_words(run: Mapping[str, Any]) -> str:
    """``held out: the last 30 % (t ≥ 14.65 s of 20.8 s, 624 grid samples)``."""
    h = run["held_out"]
    roles = h.get("runs") or []
    if roles:  # several runs (issue 14): each prepared on its own
        nf, nv = roles.count("fit"), roles.count("validation")
        what = (
            (f"the {nv} validation runs" if nv > 1 else "the validation run") + " whole"
            if nv
            else f"the last {100 * h['fraction']:.0f} % of each of the {nf} runs"
        )
        return (
            f"held out: {what} ({h['samples']} grid samples; fitted on {h['train_samples']}"
            f" of {nf} run{'s' if nf > 1 else ''})"
        )
    if h.get("fraction") is None:
        return "no held-out part"
    return (
        f"held out: the last {100 * h['fraction']:.0f} % of the run (t ≥ "
        f"{seconds(h['t_split_s'])} of {seconds(h['t_end_s'])}, {h['samples']} grid samples; "
        f"fitted on the {h['train_samples']} before)"
    )


def merit_words(report: Mapping[str, Any]) -> list[str]:
    """The cutoff chosen for prediction and the figure of merit beside least squares, in
    words (``report["cutoff_choice"]``, ``report["merit"]``: what ``pfva diagnose`` adds,
    :mod:`pfva_dyn.cli._merit`); [] when neither is there."""
    out = []
    cutoff, merit = report.get("cutoff_choice"), report.get("merit")
    if cutoff and cutoff.get("scores"):
        sc = ", ".join(f"{c:.3g} Hz {v:.4g} N·m" for c, v in cutoff["scores"])
        band = f"{cutoff['band_hz']:g} Hz band"
        how = "cross-validating least squares on the training part"
        d, fc = cutoff["default_hz"], cutoff["cutoff_hz"]
        why = dict(cutoff.get("skipped") or [])
        runs = cutoff.get("default_of_runs_hz")
        if runs and runs["validation"] > runs["fitted"]:
            how += (f"; the data's default is the validation run's {runs['validation']:.3g} Hz, "
                    f"which moves faster than the fitted run ({runs['fitted']:.3g} Hz)")
        corner = cutoff.get("torque_corner_hz")
        if cutoff.get("low_passed") and corner:
            how += (f"; the torques look low-passed at about {corner:.3g} Hz, so the highest "
                    f"cutoff within 2 % of the best (the {band} judges the model on those "
                    "same torques)")
        if fc == d:
            out.append(f"cutoff {fc:.3g} Hz: the data's default, kept after {how} (error in "
                       f"the {band}: {sc})")
        elif d in why:
            out.append(f"cutoff {fc:.3g} Hz, chosen by {how}: the data's default {d:.3g} Hz "
                       f"is {why[d]} (error in the {band}: {sc})")
        else:
            out.append(f"cutoff {fc:.3g} Hz, chosen by {how}: the data's default {d:.3g} Hz "
                       f"predicts the {band} worse (error {sc})")
    if not merit:
        return out
    parts = []
    if "fitted" in merit:
        parts.append(f"fitted model {num(merit['fitted']['rms_total'])} N·m")
    else:
        parts.append(f"fitted model not judged ({merit.get('fitted_error', '')})")
    ls = merit["least_squares"]
    parts.append(f"least squares {num(ls['rms_total'])} N·m")
    if "ratio_to_least_squares" in merit:
        parts[-1] += f" (ratio {merit['ratio_to_least_squares']:.2f})"
    parts.append(f"the model as given {num(merit['given']['rms_total'])} N·m")
    out.append(f"figure of merit (held-out RMS in the {merit['band_hz']:g} Hz band, the same "
               "for every cutoff and tool): " + "; ".join(parts))
    return out


def summary_text(report: Mapping[str, Any]) -> str:
    """The closing block of ``pfva diagnose``: the report's ``summary`` in a few lines.

    Parameters
    ----------
    report : dict
        :func:`~pfva_dyn.diagnose.build_report` output (uses ``report["summary"]``).

    Returns
    -------
    str
        Lines without a trailing newline, e.g.::

            summary: panda, 21 s, 21000 samples; held out: the last 30 % of the run ...
              1.85 → 0.152 N·m held-out RMS, fit 73.3 % → 97.8 %
              added, with the held-out RMS after each rung:
                 1  0.337 N·m  link inertial parameters of all links: 43 base parameters, ...
                 2  0.273 N·m  Coulomb friction on panda_joint4: +0.22 / −0.76 N·m
              verdict: Something systematic is left on 6 of 7 channels (not white): ...
              stopped: best candidate ... improves the held-out RMS by 0.74 % < 1 %
    """
    s = report["summary"]
    r = s["run"]
    unit = s["baseline"]["unit"]
    unit = "" if unit == "mixed" else f" {unit}"
    lines = [
        f"summary: {r['robot']}, {seconds(r['duration_s'])}, {r['samples']} samples; "
        f"{split_words(r)}",
        "  " + error_words(s),
    ]
    lines += [f"  {label}: {r[k]}" for k, label in (
        ("velocities", "states"), ("timing", "timing"), ("stored_lowpass", "stored low pass"),
        ("presliding", "presliding"))
        if r.get(k)]
    for ch, w in ((s.get("noise_floor") or {}).get("supported") or {}).items():
        lines.append(f"  noise floor of {ch}: {w}")
    if s["added"]:
        lines.append(
            "  added, with the held-out RMS after each rung"
            + (":" if unit else " (over all channels, mixed units):")
        )
        nums = [f"{num(a['rms_total_heldout'])}{unit}" for a in s["added"]]
        w = max(len(n) for n in nums)
        for a, n in zip(s["added"], nums):
            lines.append(f"    {a['rung']:2d}  {n:>{w}s}  {a['words']}")
            lines += [f"    {'':2s}  {'':{w}s}  ({x})" for x in a.get("notes", [])
                      if x.startswith("held at its physical bound")]
    else:
        lines.append("  added: nothing")
    lines.append(f"  verdict: {s['verdict']['words']}")
    lines += [f"  {what} {key}: {why}" for what in ("refused", "removed")
              for key, why in (s.get(what) or {}).items()]
    if s.get("stop_reason"):
        lines.append(f"  stopped: {s['stop_reason']}")
    lines += ["  " + w for w in merit_words(report)]
    return "\n".join(lines)


def rounded_params(params: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """``label = value ± std unit`` strings of :func:`physical_params` output."""
    from .words import with_std

    return [
        f"{p['label']} = {with_std(p['value'], p['std'])} {p['unit']}".rstrip()
        for p in params.values()
    ]
