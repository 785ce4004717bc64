"""Residuals and where the model fails: compare, whiteness, correlations, words."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ...model import PFVARobot
from ..long.scratch import take
from ..states.preparation import ChannelMap, PreparedRun


def predict_baseline(
    robot: PFVARobot, run: PreparedRun, *, efficiency: str = "lossless"
) -> np.ndarray:
    """The robot model's torques for the run, in channel units on the full grid (T, m).

    Uses :func:`pfva_dyn.dynamics.inverse_dynamics` (one RNEA pass per sample); an irregular
    run is predicted at its raw sample times and interpolated like the data.
    """
    from ...dynamics import inverse_dynamics
    from ..states.estimation import sample_states, to_run_grid

    g = inverse_dynamics(robot, *sample_states(run), efficiency=efficiency, series=True)
    return run.cmap.to_channels(to_run_grid(run, g))


# --------------------------------------------------------------------------------------------
# metrics
# --------------------------------------------------------------------------------------------


def metrics(y: np.ndarray, yhat: np.ndarray, channels: Sequence[str]) -> dict[str, Any]:
    """RMS and fit % (MATLAB ``compare``: 100 (1 − ‖y − ŷ‖ / ‖y − ȳ‖)).

    Parameters
    ----------
    y, yhat : (N, m) arrays
        Measured and predicted channels [N·m].
    channels : sequence of m names

    Returns
    -------
    dict
        ``rms`` {channel: N·m}, ``rms_total`` (over all channels and samples),
        ``fit_percent`` {channel: %}, ``fit_percent_total``.
    """
    r = y - yhat
    rms = np.sqrt(np.mean(r**2, axis=0))
    dev = np.linalg.norm(y - y.mean(axis=0), axis=0)
    fit = 100.0 * (1.0 - np.linalg.norm(r, axis=0) / np.where(dev > 0, dev, np.nan))
    dev_all = np.linalg.norm(y - y.mean(axis=0))
    return {
        "rms": {c: float(v) for c, v in zip(channels, rms)},
        "rms_total": float(np.sqrt(np.mean(r**2))),
        "fit_percent": {
            c: (None if not np.isfinite(v) else float(v)) for c, v in zip(channels, fit)
        },
        "fit_percent_total": float(100.0 * (1.0 - np.linalg.norm(r) / dev_all))
        if dev_all
        else None,
    }


def compare(run: PreparedRun, pred: np.ndarray, *, window: float | None = None) -> dict[str, Any]:
    """Inverse-dynamics residual metrics of a prediction on the fitting grid.

    Parameters
    ----------
    run : PreparedRun
    pred : (T, m) array
        Predicted channel torques on the full grid (filtered here like the torques), or
        (N, m) already on the fitting grid.
    window : float, optional
        RMS window [s]; default a tenth of the run.

    Returns
    -------
    dict
        ``all``, ``train``, ``held_out`` metric dicts (see :func:`metrics`), ``windows``
        (``t0`` [s] and ``rms_total`` per window) and ``residual`` ((N, m) on the grid).
    """
    p = run.on_grid(pred) if pred.shape[0] == run.t.shape[0] else np.asarray(pred)
    y = run.tau_fit
    ch = run.channels
    tt = run.t[run.fit_index]
    w = (tt[-1] - tt[0]) / 10.0 if window is None else float(window)
    edges = np.arange(tt[0], tt[-1] + 1e-12, w)
    win = []
    r = y - p
    for a in edges:
        sel = (tt >= a) & (tt < a + w)
        if sel.sum() > 1:
            win.append(
                {
                    "t0": float(a),
                    "rms_total": float(np.sqrt(np.mean(r[sel] ** 2))),
                    "rms": [float(v) for v in np.sqrt(np.mean(r[sel] ** 2, axis=0))],
                }
            )
    return {
        "all": metrics(y, p, ch),
        "train": metrics(y[run.train], p[run.train], ch),
        "held_out": metrics(y[run.held], p[run.held], ch),
        "windows": win,
        "residual": r,
    }


# --------------------------------------------------------------------------------------------
# correlation tools
# --------------------------------------------------------------------------------------------


def autocorrelation(r: np.ndarray, max_lag: int = 25) -> np.ndarray:
    """Normalised autocorrelation ρ(0..max_lag) of a (N,) residual (ρ(0) = 1)."""
    x = np.asarray(r, float) - np.mean(r)
    d = float(x @ x)
    if d == 0:
        return np.zeros(max_lag + 1)
    n = x.size  # lags beyond the residual's length: 0
    return np.array([float(x[: n - k] @ x[k:]) / d if k < n else 0.0 for k in range(max_lag + 1)])


def cross_correlation(r: np.ndarray, u: np.ndarray, max_lag: int = 25) -> np.ndarray:
    """Normalised cross-correlation of residual r with a signal u at lags −L..L, (2L+1,)."""
    x = np.asarray(r, float) - np.mean(r)
    y = np.asarray(u, float) - np.mean(u)
    d = math.sqrt(float(x @ x) * float(y @ y))
    if d == 0:
        return np.zeros(2 * max_lag + 1)
    n = x.size
    out = []
    for k in range(-max_lag, max_lag + 1):  # lags beyond the length: 0
        out.append(
            float(x[max(0, k) : n + min(0, k)] @ y[max(0, -k) : n - max(0, k)]) / d
            if abs(k) < n
            else 0.0
        )
    return np.array(out)


#: The least colour (:func:`whiteness`) a residual must carry beyond its noise's own to be
#: called not white: Σ_k (ρ_k − ρ_null,k)² over the lags, less its sampling expectation.
MIN_COLOUR = 0.05


def whiteness(
    r: np.ndarray,
    max_lag: int = 25,
    confidence: float = 0.95,
    *,
    null: np.ndarray | None = None,
    family: int = 1,
    min_colour: float = MIN_COLOUR,
) -> dict[str, Any]:
    """Residual whiteness test (MATLAB ``resid`` convention), against the noise's own
    autocorrelation when it is known.

    The autocorrelation at lags 1..``max_lag`` is compared with ``null`` (the autocorrelation
    the noise alone would have, e.g. :func:`pfva_dyn.diagnose.noise.noise_floor`'s ``acf``;
    default 0, white noise) ± z σ_k, with σ_k from Bartlett's formula for that null
    (1/√N for white noise; z = 1.96 at 95 %). The residual is called white when the number
    of lags outside the bounds does not exceed the 1 − 0.01/``family`` quantile of its
    binomial distribution under the null (4 of 25 at 95 % for one channel): ``family``
    channels tested together are all called white by pure noise 99 % of the time.

    A long run resolves colourings far too small to matter (at 10 minutes the bounds are
    about ±0.04), so a residual is also called white when its *colour*, the squared distance
    of its autocorrelation from the null over the lags less the sampling part of it
    (Σ_k (ρ_k − ρ_null,k)² − Σ_k σ_k²: about the share of its variance a linear predictor
    from its past could remove beyond the noise's own), is below ``min_colour`` (5 %): an
    effect that leaves less than that is far inside the RMS tolerance of "at the floor" too.

    Parameters
    ----------
    r : (N,) array
        Residual on the whiteness grid.
    max_lag : int
    confidence : float
        Per-lag confidence of the bounds.
    null : (≥ max_lag + 1,) array, optional
        Autocorrelation of the noise at lags 0, 1, ... (lag 0 is 1).
    family : int
        Channels tested together (Bonferroni on the count of lags outside).
    min_colour : float
        Colour below which the residual is white, however many lags are outside.

    Returns
    -------
    dict
        ``acf`` (lags 0..L), ``null`` (lags 0..L), ``bound`` (lags 1..L, half-widths),
        ``outside`` (count), ``allowed``, ``colour``, ``min_colour``, ``white`` (bool),
        ``n``, ``max_lag``.
    """
    from scipy.stats import binom, norm

    r = np.asarray(r, float)
    max_lag = max(1, min(int(max_lag), r.size - 2))  # a short residual has fewer lags
    acf = autocorrelation(r, max_lag)
    z = float(norm.ppf(0.5 + confidence / 2.0))
    n = max(r.size, 1)
    rho = np.zeros(3 * max_lag + 2)
    if null is not None:
        nl = np.asarray(null, float)[: rho.size]
        rho[: nl.size] = nl
    rho[0] = 1.0
    j = np.arange(1, 2 * max_lag + 1)
    sd = np.empty(max_lag)
    for k in range(1, max_lag + 1):  # Bartlett: var r_k = Σ_j (ρ_{j+k} + ρ_{j−k} − 2ρ_jρ_k)² / N
        sd[k - 1] = math.sqrt(
            float(np.sum((rho[j + k] + rho[np.abs(j - k)] - 2.0 * rho[j] * rho[k]) ** 2)) / n
        )
    bound = z * sd
    dev = acf[1:] - rho[1 : max_lag + 1]
    out = int(np.sum(np.abs(dev) > bound))
    allowed = int(binom.ppf(1.0 - 0.01 / max(1, int(family)), max_lag, 1.0 - confidence))
    colour = max(0.0, float(dev @ dev - sd @ sd))
    return {
        "acf": acf.tolist(),
        "null": rho[: max_lag + 1].tolist(),
        "bound": bound.tolist(),
        "outside": out,
        "allowed": allowed,
        "colour": colour,
        "min_colour": float(min_colour),
        "white": bool(out <= allowed or colour < min_colour),
        "n": int(r.size),
        "max_lag": int(max_lag),
    }


# --------------------------------------------------------------------------------------------
# where it fails
# --------------------------------------------------------------------------------------------


def _corr(a: np.ndarray, b: np.ndarray) -> float:
    a = a - a.mean()
    b = b - b.mean()
    d = math.sqrt(float(a @ a) * float(b @ b))
    return float(a @ b) / d if d > 0 else 0.0


def _spatial_spectrum(r: np.ndarray, ang: np.ndarray, h_max: int = 8) -> dict[str, Any]:
    """Amplitude of the residual at h cycles per revolution of a shaft, LS fit h = 1..h_max."""
    span = float(np.ptp(ang)) / (2 * math.pi)
    if span < 1.0:
        return {"revolutions": span, "harmonics": [], "amplitude": [], "significant": []}
    hs = np.arange(1, h_max + 1)
    X = np.column_stack([np.ones_like(ang)] + [f(h * ang) for h in hs for f in (np.sin, np.cos)])
    th, *_ = np.linalg.lstsq(X, r, rcond=None)
    e = r - X @ th
    s2 = float(e @ e) / max(1, r.size - X.shape[1])
    try:
        cov = s2 * np.linalg.inv(X.T @ X)
    except np.linalg.LinAlgError:
        cov = np.full((X.shape[1],) * 2, np.inf)
    amp, sig = [], []
    for i, _h in enumerate(hs):
        a, b = th[1 + 2 * i], th[2 + 2 * i]
        amp.append(float(math.hypot(a, b)))
        sd = math.sqrt(max(cov[1 + 2 * i, 1 + 2 * i] + cov[2 + 2 * i, 2 + 2 * i], 0.0))
        # strong (about 10 sigma) and a visible share of the residual
        sig.append(bool(amp[-1] > 10 * sd and amp[-1] > 0.1 * float(np.std(r))))
    return {"revolutions": span, "harmonics": hs.tolist(), "amplitude": amp, "significant": sig}


def _velocity_zone(r: np.ndarray, v: np.ndarray, bins: int = 10) -> dict[str, Any]:
    """RMS of the residual in |v| decile bins; where the residual concentrates."""
    a = np.abs(v)
    edges = np.quantile(a, np.linspace(0, 1, bins + 1))
    rms, centers = [], []
    for i in range(bins):
        sel = (a >= edges[i]) & (a <= edges[i + 1])
        rms.append(float(np.sqrt(np.mean(r[sel] ** 2))) if sel.any() else 0.0)
        centers.append(float(0.5 * (edges[i] + edges[i + 1])))
    rms_a = np.array(rms)
    ref = float(np.median(rms_a[bins // 2 :])) if bins > 1 else float(rms_a[0])
    k = 0
    while k < bins and rms_a[k] > 1.5 * ref:
        k += 1
    low = float(edges[k]) if k > 0 else None
    share = None
    if low is not None:
        sel = a < low
        share = float(np.sum(r[sel] ** 2) / max(float(r @ r), 1e-300))
    return {
        "edges": edges.tolist(),
        "centers": centers,
        "rms": rms,
        "low_velocity": low,
        "low_share": share,
        "low_fraction": float(np.mean(a < low)) if low else None,
    }


def _causes(r: np.ndarray, tau: np.ndarray, v: np.ndarray, t: np.ndarray) -> dict[str, Any]:
    """Signatures of effects outside the library in one channel's residual ``r`` (N,), given
    the measured torque ``tau``, the channel's input velocity ``v`` and the times ``t`` [s]
    of the fitting grid:

    - ``corr_torque_rate``, ``delay_s``: a torque delayed by δ against the angles leaves
      r ≈ −δ τ̇; the correlation with τ̇ and the least-squares δ [s];
    - ``torque_reversal_share``: the share of the residual's variance in the tenth of the
      samples nearest a torque zero (over that tenth's share, 0.1: 1 = no concentration);
      backlash or a dead zone acts where the transmitted torque changes sign;
    - ``corr_sign_trend``: the correlation with sign(v) (t − t̄): a friction that drifts over
      the run (warm-up) leaves its change times the sign of the velocity.
    """
    out: dict[str, Any] = {"corr_torque_rate": 0.0, "delay_s": None,
                           "torque_reversal_share": None, "corr_sign_trend": 0.0}
    if r.size < 8 or not np.all(np.isfinite(tau)):
        return out
    dtau = np.gradient(tau, t)
    out["corr_torque_rate"] = _corr(r, dtau)
    dd = float(dtau @ dtau)
    out["delay_s"] = float(-(r @ dtau) / dd) if dd > 0 else None
    a = np.abs(tau)
    if np.ptp(tau) > 0 and tau.min() < 0 < tau.max():  # the torque changes sign
        near = a <= np.quantile(a, 0.1)
        tot = float(r @ r)
        if tot > 0 and near.any():
            out["torque_reversal_share"] = float(np.sum(r[near] ** 2) / tot / np.mean(near))
    out["corr_sign_trend"] = _corr(r, np.sign(v) * (t - t.mean()))
    return out


def residual_diagnostics(
    run: PreparedRun,
    residual: np.ndarray,
    *,
    max_lag: int = 25,
    floor: np.ndarray | None = None,
    tolerance: float = 1.2,
    null_acf: np.ndarray | None = None,
) -> dict[str, Any]:
    """Per-channel diagnostics of a residual on the fitting grid.

    Parameters
    ----------
    run : PreparedRun
    residual : (N, m) array
        Measured minus predicted channel torques on the fitting grid [N·m].
    max_lag : int
        Lags of the auto- and cross-correlations (in samples of the whiteness grid).
    floor : (m,) array, optional
        Noise floor per channel [N·m] (:func:`pfva_dyn.diagnose.noise.noise_floor`): adds
        ``noise_floor``, ``floor_ratio`` (RMS / floor) and ``bias_z`` (mean over its standard
        error) per channel; the words then judge against the floor, and a bias is a mean
        beyond 4 standard errors (not a share of the RMS).
    tolerance : float
        RMS / floor ratio still counted as "at the floor".

    Returns
    -------
    dict
        ``channels``: {name: {rms, mean, whiteness, velocity_zone, spatial_spectrum,
        correlations (with every input's q, dq, ddq, sign(dq) at lag 0 and the peak over
        lags), corr_sign, corr_velocity, corr_accel, corr_other_velocity}}; ``white``
        (all channels), ``words`` (list of sentences).
    """
    idx = run.fit_index
    phi, dphi, ddphi = (take(run, x, idx) for x in (run.phi, run.dphi, run.ddphi))
    cm = run.cmap
    tt = np.asarray(run.t)[idx]
    tau_fit = np.asarray(run.tau_fit)
    cphi, cdphi, cddphi = (x[:, cm.index] for x in (phi, dphi, ddphi))  # channel inputs
    out: dict[str, Any] = {}
    ws = run.white_step
    scale_all = float(np.sqrt(np.mean(residual**2))) or 1.0
    for k, ch in enumerate(cm.channels):
        r = residual[:, k]
        d: dict[str, Any] = {"rms": float(np.sqrt(np.mean(r**2))), "mean": float(np.mean(r))}
        d["whiteness"] = whiteness(
            r[::ws],
            max_lag,
            null=None if null_acf is None else null_acf[k],
            family=len(cm.channels),
        )
        sig = {}
        for i, name in enumerate(cm.all_inputs):
            for lab, u in (
                ("q", phi[:, i]),
                ("dq", dphi[:, i]),
                ("ddq", ddphi[:, i]),
                ("sign_dq", np.sign(dphi[:, i])),
            ):
                xc = cross_correlation(r[::ws], u[::ws], max_lag)
                j = int(np.argmax(np.abs(xc)))
                sig[f"{name}.{lab}"] = {
                    "lag0": float(xc[max_lag]),
                    "peak": float(xc[j]),
                    "peak_lag": int(j - max_lag),
                }
        d["correlations"] = sig
        d["corr_velocity"] = _corr(r, cdphi[:, k])
        d["corr_sign"] = _corr(r, np.sign(cdphi[:, k]))
        d["corr_accel"] = _corr(r, cddphi[:, k])
        other = None
        j = cm.joints[k]
        if cm.roles[k] in ("va", "fa"):
            o = cm.channel_of(j, "fa" if cm.roles[k] == "va" else "va")
            other = _corr(r, cdphi[:, o])
        d["corr_other_velocity"] = other
        d["velocity_zone"] = _velocity_zone(r, cdphi[:, k])
        d["spatial_spectrum"] = _spatial_spectrum(r, cphi[:, k])
        d["causes"] = _causes(r, tau_fit[:, k], cdphi[:, k], tt)
        d["relevant"] = bool(d["rms"] > 0.2 * scale_all)
        if floor is not None:
            n_eff = max(r.size / ws, 1.0)
            d["noise_floor"] = float(floor[k])
            d["floor_ratio"] = float(d["rms"] / floor[k])
            d["bias_z"] = float(d["mean"] / (floor[k] / math.sqrt(n_eff)))
            d["relevant"] = bool(d["floor_ratio"] > tolerance or abs(d["bias_z"]) > 4.0)
        out[ch] = d
    res = {"channels": out, "white": all(v["whiteness"]["white"] for v in out.values())}
    res["words"] = describe(res, cm)
    return res


def describe(diag: dict[str, Any], cmap: ChannelMap) -> list[str]:
    """Sentences stating where the model fails, one per channel with a non-white residual.

    Example: ``"joint2.fa.tau: residual RMS 0.31 N·m, not white (9/25 lags outside the 95 %
    bounds, colour 0.42); concentrated below 1.5 rad/s (62 % of its variance in 18 % of the
    samples), sign-dependent (corr. with sign(dφ) 0.81)"``.
    """
    words = []
    for k, (ch, d) in enumerate(diag["channels"].items()):
        w = d["whiteness"]
        if w["white"] and not d["relevant"]:
            continue
        unit = cmap.units[k] if k < len(cmap.units) else "N·m"
        parts = [f"{ch}: residual RMS {d['rms']:.3g} {unit}"]
        if "floor_ratio" in d:
            parts[0] += f" ({d['floor_ratio']:.2g}x its noise floor {d['noise_floor']:.2g} {unit})"
        if not w["white"]:
            parts.append(
                f"not white ({w['outside']}/{w['max_lag']} lags outside the 95 % "
                f"bounds, colour {w['colour']:.2f})"
            )
        elif d.get("floor_ratio", 0.0) > 2.0:  # far above the floor: the test cannot tell
            parts.append(
                "white on the whiteness grid, which samples the filter band at its "
                "Nyquist rate: an error inside the band looks white there, its "
                "level shows it"
            )
        else:
            parts.append("white")
        det = []
        vz = d["velocity_zone"]
        if vz["low_velocity"] is not None and (vz["low_share"] or 0) > 0.3:
            det.append(
                f"concentrated below {vz['low_velocity']:.3g} rad/s "
                f"({100 * vz['low_share']:.0f} % of its variance in "
                f"{100 * vz['low_fraction']:.0f} % of the samples)"
            )
        if abs(d["corr_sign"]) > 0.3:
            det.append(f"sign-dependent (corr. with sign(dφ) {d['corr_sign']:.2f})")
        if abs(d["corr_velocity"]) > 0.3:
            det.append(f"proportional to velocity (corr. {d['corr_velocity']:.2f})")
        if d["corr_other_velocity"] is not None and abs(d["corr_other_velocity"]) > 0.3:
            other = "FA" if cmap.roles[k] == "va" else "VA"
            det.append(f"dragged by the {other} velocity (corr. {d['corr_other_velocity']:.2f})")
        if abs(d["corr_accel"]) > 0.3:
            det.append(f"correlated with acceleration (corr. {d['corr_accel']:.2f})")
        sp = d["spatial_spectrum"]
        hs = [h for h, s in zip(sp["harmonics"], sp["significant"]) if s]
        if hs:
            det.append(
                "periodic in shaft angle at " + ", ".join(str(h) for h in hs) + " cycle(s)/rev"
            )
        det += cause_words(d.get("causes"))
        if "bias_z" in d:
            if abs(d["bias_z"]) > 4.0:
                det.append(
                    f"biased (mean {d['mean']:.3g} N·m, {abs(d['bias_z']):.0f} standard errors)"
                )
        elif d["rms"] > 0 and abs(d["mean"]) > 0.5 * d["rms"]:
            det.append(f"biased (mean {d['mean']:.3g} N·m)")
        if not det:
            det.append("no single state signal explains it (look at the candidate ranking)")
        words.append("; ".join([", ".join(parts)] + det))
    if not words:
        words.append("The residual is white on every channel.")
    return words


#: A residual's correlation with the torque's rate beyond which it reads as a delay (a 5 ms
#: delay on the generated arms: 1.00; the other habits and clean runs: at most 0.6).
CAUSE_RATE = 0.7
#: Concentration near torque zeros (over the uniform share) that reads as backlash.
CAUSE_REVERSAL = 3.0
#: A residual's correlation with sign(v) (t − t̄) beyond which it reads as friction drift.
CAUSE_TREND = 0.6


def cause_signatures(causes: dict[str, Any] | None) -> list[str]:
    """Which signatures of :func:`_causes` a channel shows: ``"timing"`` (alone: a delay
    also concentrates the residual where the torque turns and drifts it with the motion),
    else ``"torque_reversal"`` and ``"drift"``."""
    if not causes:
        return []
    if abs(causes.get("corr_torque_rate", 0.0)) > CAUSE_RATE and causes.get("delay_s"):
        return ["timing"]
    out = []
    if (causes.get("torque_reversal_share") or 0.0) > CAUSE_REVERSAL:
        out.append("torque_reversal")
    if abs(causes.get("corr_sign_trend", 0.0)) > CAUSE_TREND:
        out.append("drift")
    return out


def cause_words(causes: dict[str, Any] | None) -> list[str]:
    """The likely causes outside the library, in words (:func:`cause_signatures`)."""
    out = []
    for f in cause_signatures(causes):
        if f == "timing":
            ms = 1e3 * float(causes["delay_s"])
            out.append(f"in step with the torque's rate of change (corr. "
                       f"{causes['corr_torque_rate']:.2f}), as a delay of about {abs(ms):.2g} ms "
                       f"of the torque {'behind' if ms > 0 else 'ahead of'} the angles would be")
        elif f == "torque_reversal":
            out.append(f"concentrated where the torque changes sign "
                       f"({causes['torque_reversal_share']:.1f}x its share elsewhere), as "
                       "backlash or a dead zone in the transmission would be")
        elif f == "drift":
            out.append(f"its sign-dependent part changes over the run (corr. "
                       f"{causes['corr_sign_trend']:.2f}), as friction drifting (warming up) "
                       "would")
    return out


def whiteness_all(
    run: PreparedRun, r: np.ndarray, max_lag: int = 25, *, null: np.ndarray | None = None
) -> dict[str, Any]:
    """Whiteness of every channel of a (N, m) residual on the whiteness grid, against the
    noise floor's own autocorrelation ``null`` (m, ≥ max_lag + 1) when given, the m channels
    tested as one family (:func:`whiteness`)."""
    ws = run.white_step
    m = len(run.channels)
    ch = {
        c: whiteness(r[::ws, k], max_lag, null=None if null is None else null[k], family=m)["white"]
        for k, c in enumerate(run.channels)
    }
    return {"white": all(ch.values()), "channels": ch}
