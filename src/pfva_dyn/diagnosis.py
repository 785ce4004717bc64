"""Model versus measurement: prepare a run, compare, and see where the model fails.

Workflow (see ``docs/diagnosis.md``)::

    run = prepare(measurement, robot)                  # uniform grid, derivatives, filter
    pred = predict_baseline(robot, run)                # (T, m) model torques, channel units
    rep = compare(run, pred)                           # RMS per channel, fit %, windows
    diag = residual_diagnostics(run, run.tau - pred)   # where and how it fails, in words

Channels
--------
Residuals are named as the measurement columns: ``J.va.tau`` / ``J.fa.tau`` for the two inputs
of a PFVA joint, ``J.tau`` for a single-input (Gear) joint, whose measurement is joint side
(design note *measurement-format*). :class:`ChannelMap` is the one place where robot inputs
(``robot.input_names``: ``J.va``, ``J.fa``, ``J.motor``) are mapped to measurement columns and
units: for a Gear of ratio g = 1/N, φ = (θ − offset)/g and the joint-side torque is Γ/g.

Filtering
---------
Velocities and accelerations missing from the run are estimated by
:func:`pfva_dyn.measurements.estimate_derivatives` (recorded in ``meta["derivative_filter"]``).
With ``filter_torque=True`` the measured torques get the same zero-phase low pass, and every
predicted torque column is filtered identically before comparison ("parallel filtering"), so
that discontinuous terms (Coulomb friction) are compared like for like. Fitting and diagnostics
then use a decimated grid (step ``fit_dt``); the whiteness test uses a further decimation to
the Nyquist rate of the filter band (step ``1 / (2 cutoff)``), because a low-passed residual
can never be white at the raw rate.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import measurements as _meas
from .robot import PFVARobot
from .transmission import PFVA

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
]


# --------------------------------------------------------------------------------------------
# channel mapping (the one place)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ChannelMap:
    """Map between robot inputs and measurement columns.

    Attributes
    ----------
    inputs : tuple of str, length m
        ``robot.input_names`` (``"J.va"``, ``"J.fa"``, ``"J.motor"``).
    prefixes : tuple of str, length m
        Column prefix of each input: ``"J.va"``, ``"J.fa"``, or ``"J"`` for a Gear joint.
    channels : tuple of str, length m
        Torque columns (``"J.va.tau"``, ``"J.tau"``): the residual channel names.
    joints : tuple of str, length m
        Joint name of each input.
    roles : tuple of str, length m
        ``"va"``, ``"fa"`` or ``"motor"``.
    angle_scale : (m,) array
        φ = (q_column − angle_offset) · angle_scale  (1 for PFVA inputs, 1/g = N for a Gear).
    angle_offset : (m,) array
        Joint offset subtracted from a Gear joint's column [rad].
    torque_scale : (m,) array
        Channel torque = Γ · torque_scale (1 for PFVA inputs, 1/g for a Gear: joint side).
    output_encoders : tuple of str
        ``"J.q"`` columns of PFVA joints (optional output encoders), one per joint (n).
    """

    inputs: tuple[str, ...]
    prefixes: tuple[str, ...]
    channels: tuple[str, ...]
    joints: tuple[str, ...]
    roles: tuple[str, ...]
    angle_scale: np.ndarray
    angle_offset: np.ndarray
    torque_scale: np.ndarray
    output_encoders: tuple[str, ...]

    @classmethod
    def from_robot(cls, robot: PFVARobot) -> ChannelMap:
        """Build the map for a robot (its transmission decides the column naming)."""
        tr = robot.transmission
        pre, ch, js, roles = [], [], [], []
        asc = np.ones(tr.m)
        aoff = np.zeros(tr.m)
        tsc = np.ones(tr.m)
        for k, name in enumerate(tr.input_names):
            j, role = name.rsplit(".", 1)
            js.append(j)
            roles.append(role)
            if role == "motor":
                ji = tr.input_joint[k]
                pre.append(j)
                asc[k] = 1.0 / tr.g[k]
                aoff[k] = tr.offset[ji]
                tsc[k] = 1.0 / tr.g[k]
            else:
                pre.append(name)
            ch.append(pre[-1] + ".tau")
        enc = tuple(f"{j}.q" for j in tr.joint_names)
        return cls(tuple(tr.input_names), tuple(pre), tuple(ch), tuple(js), tuple(roles),
                   asc, aoff, tsc, enc)

    def columns(self, suffix: str) -> list[str]:
        """Measurement column names ``prefix + "." + suffix`` for every input."""
        return [f"{p}.{suffix}" for p in self.prefixes]

    def channel_of(self, joint: str, role: str) -> int:
        """Index of the input (and residual channel) of ``joint`` with role ``role``."""
        key = f"{joint}.{role}"
        if key not in self.inputs:
            raise KeyError(f"no input {key!r}; inputs are {list(self.inputs)}")
        return self.inputs.index(key)

    def public_input(self, role: str | None) -> str | None:
        """Role as reported: ``va``/``fa`` for PFVA inputs, ``joint`` for a Gear joint."""
        return "joint" if role == "motor" else role


@dataclass
class PreparedRun:
    """A measured run on a uniform grid, in robot-input form.

    Attributes
    ----------
    t : (T,) array
        Uniform time [s].
    phi, dphi, ddphi : (T, m) arrays
        Input angles [rad], velocities [rad/s], accelerations [rad/s²].
    tau : (T, m) array
        Measured torques in channel units [N·m] (filtered if ``sos`` is set).
    theta_meas : (T, n) array
        Output-encoder angles of PFVA joints [rad]; NaN columns where absent.
    cmap : ChannelMap
    meta : dict
        Measurement meta plus the preparation record (``derivative_filter``,
        ``torque_filter``, ``resample``, ``fit_dt``, ``split``).
    sos : array or None
        The zero-phase low pass applied to the torques (and to be applied to predictions).
    padlen : int
        Padding of that filter [samples].
    fit_index : (N,) int array
        Samples of the decimated fitting grid (edges trimmed).
    train, held : (N,) bool arrays
        Contiguous split of the fitting grid by time (held-out at the end).
    white_step : int
        Further decimation of the fitting grid used by the whiteness test.
    """

    t: np.ndarray
    phi: np.ndarray
    dphi: np.ndarray
    ddphi: np.ndarray
    tau: np.ndarray
    theta_meas: np.ndarray
    cmap: ChannelMap
    meta: dict[str, Any]
    sos: np.ndarray | None
    padlen: int
    fit_index: np.ndarray
    train: np.ndarray
    held: np.ndarray
    white_step: int = 1
    _cache: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def channels(self) -> tuple[str, ...]:
        """Residual channel names (measurement torque columns)."""
        return self.cmap.channels

    @property
    def dt(self) -> float:
        """Grid step [s]."""
        return float(self.t[1] - self.t[0])

    def lowpass(self, x: np.ndarray) -> np.ndarray:
        """Apply the run's torque filter along axis 0 (identity without a filter)."""
        if self.sos is None:
            return np.asarray(x, dtype=float)
        from scipy.signal import sosfiltfilt

        return sosfiltfilt(self.sos, x, axis=0, padtype="odd", padlen=self.padlen)

    def on_grid(self, x: np.ndarray) -> np.ndarray:
        """Filter like the torques and sample on the fitting grid: (T, ...) → (N, ...)."""
        return self.lowpass(x)[self.fit_index]

    @property
    def tau_fit(self) -> np.ndarray:
        """Measured torques on the fitting grid, (N, m) [N·m]."""
        return self.tau[self.fit_index]


def prepare(measurement: _meas.Measurement, robot: PFVARobot, *, cutoff_hz: float = 10.0,
            method: str = "butterworth", filter_torque: bool = True,
            fit_dt: float | None = None, held_out: float = 0.3, edge: float | None = None,
            overwrite_derivatives: bool = False) -> PreparedRun:
    """Bring a measurement into input form on a uniform grid.

    Parameters
    ----------
    measurement : Measurement
        Columns in the project format (``J.va.q`` ..., ``J.tau``).
    robot : PFVARobot
        Decides the channel naming (:class:`ChannelMap`).
    cutoff_hz : float
        Low-pass cutoff for derivative estimation and torque filtering [Hz].
    method : {"butterworth", "savgol"}
        Derivative estimator (:func:`pfva_dyn.measurements.estimate_derivatives`).
    filter_torque : bool
        Low-pass the torques with the same filter (predictions are then filtered too).
    fit_dt : float, optional
        Step of the fitting grid [s]; default ``max(dt, 1 / (10 cutoff))``.
    held_out : float in (0, 1)
        Fraction of the run (by time, at the end) held out.
    edge : float, optional
        Time trimmed at both ends against filter transients [s]; default ``1 / cutoff``.
    overwrite_derivatives : bool
        Re-estimate ``dq``/``ddq`` even where the run has them.

    Returns
    -------
    PreparedRun
    """
    cm = ChannelMap.from_robot(robot)
    m = measurement
    need_q = cm.columns("q")
    m.require(need_q + list(cm.channels))
    if not m.is_uniform(rtol=1e-6):
        m = _meas.resample(m, method="linear")
    todo = [c for c in need_q if overwrite_derivatives
            or not (m.has(c[:-2] + ".dq") and m.has(c[:-2] + ".ddq"))]
    if todo:
        m = _meas.estimate_derivatives(m, todo, method=method, cutoff_hz=cutoff_hz,
                                       overwrite=overwrite_derivatives)
    dt = m.dt
    q = m.stack(need_q)
    dq = m.stack(cm.columns("dq"))
    ddq = m.stack(cm.columns("ddq"))
    phi = (q - cm.angle_offset) * cm.angle_scale
    dphi = dq * cm.angle_scale
    ddphi = ddq * cm.angle_scale
    tau = m.stack(list(cm.channels))
    sos = None
    padlen = 0
    meta = dict(m.meta)
    if filter_torque:
        from scipy.signal import butter, sosfiltfilt

        sos = butter(4, cutoff_hz, btype="low", fs=1.0 / dt, output="sos")
        padlen = min(len(m) - 1, max(27, int(math.ceil(3.0 / (cutoff_hz * dt)))))
        tau = sosfiltfilt(sos, tau, axis=0, padtype="odd", padlen=padlen)
        meta["torque_filter"] = {"method": "butterworth", "order": 4, "zero_phase": True,
                                 "cutoff_hz": float(cutoff_hz), "parallel": True,
                                 "note": "predicted torque columns are filtered identically"}
    theta = np.full((len(m), robot.n), np.nan)
    tr = robot.transmission
    for i, j in enumerate(tr.joint_names):
        if isinstance(tr.specs[j], PFVA) and m.has(f"{j}.q"):
            theta[:, i] = m.channel(f"{j}.q")
    fdt = max(dt, 1.0 / (10.0 * cutoff_hz)) if fit_dt is None else max(float(fit_dt), dt)
    step = max(1, int(round(fdt / dt)))
    e = (1.0 / cutoff_hz) if edge is None else float(edge)
    ne = int(round(e / dt))
    idx = np.arange(ne, len(m) - ne, step)
    tt = m.t[idx]
    t_split = tt[0] + (1.0 - held_out) * (tt[-1] - tt[0])
    held = tt >= t_split
    wstep = max(1, int(round(1.0 / (2.0 * cutoff_hz) / (step * dt))))
    meta["derivative_filter"] = m.meta.get("derivative_filter",
                                           {"method": "none (velocities and accelerations "
                                                      "given in the run)"})
    meta["fit_grid"] = {"fit_dt": step * dt, "edge_s": ne * dt, "samples": int(idx.size),
                        "whiteness_dt": wstep * step * dt}
    meta["split"] = {"held_out": float(held_out), "t_split": float(t_split),
                     "train_samples": int((~held).sum()), "held_samples": int(held.sum())}
    return PreparedRun(m.t.copy(), phi, dphi, ddphi, tau, theta, cm, meta, sos, padlen, idx,
                       ~held, held, wstep)


def predict_baseline(robot: PFVARobot, run: PreparedRun, *, efficiency: str = "lossless"
                     ) -> np.ndarray:
    """The robot model's torques for the run, in channel units on the full grid (T, m).

    Uses :func:`pfva_dyn.dynamics.inverse_dynamics` (one RNEA pass per sample).
    """
    from .dynamics import inverse_dynamics

    g = inverse_dynamics(robot, run.phi, run.dphi, run.ddphi, efficiency=efficiency)
    return g * run.cmap.torque_scale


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
        "fit_percent": {c: (None if not np.isfinite(v) else float(v))
                        for c, v in zip(channels, fit)},
        "fit_percent_total": float(100.0 * (1.0 - np.linalg.norm(r) / dev_all)) if dev_all
        else None,
    }


def compare(run: PreparedRun, pred: np.ndarray, *, window: float | None = None
            ) -> dict[str, Any]:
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
            win.append({"t0": float(a), "rms_total": float(np.sqrt(np.mean(r[sel] ** 2))),
                        "rms": [float(v) for v in np.sqrt(np.mean(r[sel] ** 2, axis=0))]})
    return {"all": metrics(y, p, ch), "train": metrics(y[run.train], p[run.train], ch),
            "held_out": metrics(y[run.held], p[run.held], ch), "windows": win, "residual": r}


# --------------------------------------------------------------------------------------------
# correlation tools
# --------------------------------------------------------------------------------------------


def autocorrelation(r: np.ndarray, max_lag: int = 25) -> np.ndarray:
    """Normalised autocorrelation ρ(0..max_lag) of a (N,) residual (ρ(0) = 1)."""
    x = np.asarray(r, float) - np.mean(r)
    d = float(x @ x)
    if d == 0:
        return np.zeros(max_lag + 1)
    n = x.size
    return np.array([float(x[: n - k] @ x[k:]) / d for k in range(max_lag + 1)])


def cross_correlation(r: np.ndarray, u: np.ndarray, max_lag: int = 25) -> np.ndarray:
    """Normalised cross-correlation of residual r with a signal u at lags −L..L, (2L+1,)."""
    x = np.asarray(r, float) - np.mean(r)
    y = np.asarray(u, float) - np.mean(u)
    d = math.sqrt(float(x @ x) * float(y @ y))
    if d == 0:
        return np.zeros(2 * max_lag + 1)
    n = x.size
    out = []
    for k in range(-max_lag, max_lag + 1):
        out.append(float(x[max(0, k):n + min(0, k)] @ y[max(0, -k):n - max(0, k)]) / d)
    return np.array(out)


def whiteness(r: np.ndarray, max_lag: int = 25, confidence: float = 0.95) -> dict[str, Any]:
    """Residual whiteness test (MATLAB ``resid`` convention).

    The autocorrelation at lags 1..``max_lag`` is compared with ±z/√N (z = 1.96 at 95 %).
    The residual is called white when the number of lags outside the bounds does not exceed
    the 99th percentile of its binomial distribution under whiteness (4 of 25 at 95 %).

    Returns
    -------
    dict
        ``acf`` (lags 0..L), ``bound``, ``outside`` (count), ``white`` (bool), ``n``.
    """
    from scipy.stats import binom, norm

    r = np.asarray(r, float)
    acf = autocorrelation(r, max_lag)
    z = float(norm.ppf(0.5 + confidence / 2.0))
    bound = z / math.sqrt(max(r.size, 1))
    out = int(np.sum(np.abs(acf[1:]) > bound))
    allowed = int(binom.ppf(0.99, max_lag, 1.0 - confidence))
    return {"acf": acf.tolist(), "bound": bound, "outside": out, "allowed": allowed,
            "white": bool(out <= allowed), "n": int(r.size), "max_lag": int(max_lag)}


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
    return {"revolutions": span, "harmonics": hs.tolist(), "amplitude": amp,
            "significant": sig}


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
    ref = float(np.median(rms_a[bins // 2:])) if bins > 1 else float(rms_a[0])
    k = 0
    while k < bins and rms_a[k] > 1.5 * ref:
        k += 1
    low = float(edges[k]) if k > 0 else None
    share = None
    if low is not None:
        sel = a < low
        share = float(np.sum(r[sel] ** 2) / max(float(r @ r), 1e-300))
    return {"edges": edges.tolist(), "centers": centers, "rms": rms, "low_velocity": low,
            "low_share": share, "low_fraction": float(np.mean(a < low)) if low else None}


def residual_diagnostics(run: PreparedRun, residual: np.ndarray, *, max_lag: int = 25
                         ) -> dict[str, Any]:
    """Per-channel diagnostics of a residual on the fitting grid.

    Parameters
    ----------
    run : PreparedRun
    residual : (N, m) array
        Measured minus predicted channel torques on the fitting grid [N·m].
    max_lag : int
        Lags of the auto- and cross-correlations (in samples of the whiteness grid).

    Returns
    -------
    dict
        ``channels``: {name: {rms, mean, whiteness, velocity_zone, spatial_spectrum,
        correlations (with every input's q, dq, ddq, sign(dq) at lag 0 and the peak over
        lags), corr_sign, corr_velocity, corr_accel, corr_other_velocity}}; ``white``
        (all channels), ``words`` (list of sentences).
    """
    idx = run.fit_index
    phi, dphi, ddphi = run.phi[idx], run.dphi[idx], run.ddphi[idx]
    cm = run.cmap
    out: dict[str, Any] = {}
    ws = run.white_step
    scale_all = float(np.sqrt(np.mean(residual**2))) or 1.0
    for k, ch in enumerate(cm.channels):
        r = residual[:, k]
        d: dict[str, Any] = {"rms": float(np.sqrt(np.mean(r**2))), "mean": float(np.mean(r))}
        d["whiteness"] = whiteness(r[::ws], max_lag)
        sig = {}
        for i, name in enumerate(cm.inputs):
            for lab, u in (("q", phi[:, i]), ("dq", dphi[:, i]), ("ddq", ddphi[:, i]),
                           ("sign_dq", np.sign(dphi[:, i]))):
                xc = cross_correlation(r[::ws], u[::ws], max_lag)
                j = int(np.argmax(np.abs(xc)))
                sig[f"{name}.{lab}"] = {"lag0": float(xc[max_lag]), "peak": float(xc[j]),
                                        "peak_lag": int(j - max_lag)}
        d["correlations"] = sig
        d["corr_velocity"] = _corr(r, dphi[:, k])
        d["corr_sign"] = _corr(r, np.sign(dphi[:, k]))
        d["corr_accel"] = _corr(r, ddphi[:, k])
        other = None
        j = cm.joints[k]
        if cm.roles[k] in ("va", "fa"):
            o = cm.channel_of(j, "fa" if cm.roles[k] == "va" else "va")
            other = _corr(r, dphi[:, o])
        d["corr_other_velocity"] = other
        d["velocity_zone"] = _velocity_zone(r, dphi[:, k])
        d["spatial_spectrum"] = _spatial_spectrum(r, phi[:, k])
        d["relevant"] = bool(d["rms"] > 0.2 * scale_all)
        out[ch] = d
    res = {"channels": out, "white": all(v["whiteness"]["white"] for v in out.values())}
    res["words"] = describe(res, cm)
    return res


def describe(diag: dict[str, Any], cmap: ChannelMap) -> list[str]:
    """Sentences stating where the model fails, one per channel with a non-white residual.

    Example: ``"joint2.fa.tau: residual RMS 0.31 N·m, not white (9/25 lags outside the 95 %
    bounds); concentrated below 1.5 rad/s (62 % of its variance in 18 % of the samples),
    sign-dependent (corr. with sign(dφ) 0.81)"``.
    """
    words = []
    for k, (ch, d) in enumerate(diag["channels"].items()):
        w = d["whiteness"]
        if w["white"] and not d["relevant"]:
            continue
        parts = [f"{ch}: residual RMS {d['rms']:.3g} N·m"]
        parts.append("white" if w["white"] else
                     f"not white ({w['outside']}/{w['max_lag']} lags outside the 95 % bounds)")
        det = []
        vz = d["velocity_zone"]
        if vz["low_velocity"] is not None and (vz["low_share"] or 0) > 0.3:
            det.append(f"concentrated below {vz['low_velocity']:.3g} rad/s "
                       f"({100 * vz['low_share']:.0f} % of its variance in "
                       f"{100 * vz['low_fraction']:.0f} % of the samples)")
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
            det.append("periodic in shaft angle at " + ", ".join(str(h) for h in hs)
                       + " cycle(s)/rev")
        if d["rms"] > 0 and abs(d["mean"]) > 0.5 * d["rms"]:
            det.append(f"biased (mean {d['mean']:.3g} N·m)")
        if not det:
            det.append("no single state signal explains it (look at the candidate ranking)")
        words.append("; ".join([", ".join(parts)] + det))
    if not words:
        words.append("The residual is white on every channel: nothing systematic is left.")
    return words


# --------------------------------------------------------------------------------------------
# free run
# --------------------------------------------------------------------------------------------


def free_run(robot: PFVARobot, run: PreparedRun, *, window: float = 0.2, substeps: int = 1,
             max_windows: int | None = 20, smooth: float = 1e-2,
             efficiency: str = "lossless", diverge_rad: float = 1.0) -> dict[str, Any]:
    """Free-run (simulation) residual: integrate the model from the measured torques.

    An open-loop robot drifts away within seconds, so the run is cut into windows of
    ``window`` seconds; each window starts from the measured state and is integrated by
    semi-implicit Euler on the run's grid (``substeps`` per sample) driven by the measured
    input torques. The joint-angle error at the end of each window and its RMS over the window
    are reported.

    Parameters
    ----------
    robot : PFVARobot
        The model (its effects are included, Coulomb terms smoothed by ``smooth`` [rad/s]).
    run : PreparedRun
    window : float
        Window length [s].
    substeps : int
        Integration substeps per grid step.
    max_windows : int, optional
        At most this many windows, evenly spread (cost control).
    diverge_rad : float
        A window stops where a joint angle error exceeds this [rad] or the state is not
        finite; it is listed under ``diverged`` with the time, and its RMS covers the samples
        before.

    Returns
    -------
    dict
        ``window_s``, ``t0`` (start of each window [s]), ``rms_joint`` ((windows, n) joint
        angle RMS error [rad]), ``rms_total`` [rad], ``final_error`` ((windows, n) [rad]),
        ``diverged`` (list of {``t0``, ``t``}: windows whose simulation ran away, and when).
    """
    from .dynamics import forward_dynamics

    tr = robot.transmission
    dt = run.dt / substeps
    nw = int(window / run.dt)
    starts = np.arange(0, run.t.size - nw - 1, nw)
    if max_windows is not None and starts.size > max_windows:
        starts = starts[np.linspace(0, starts.size - 1, max_windows).astype(int)]
    gamma = run.tau / run.cmap.torque_scale
    rms, fin, t0, diverged = [], [], [], []
    for s in starts:
        phi = run.phi[s].copy()
        dphi = run.dphi[s].copy()
        err = []
        t_div = None
        for k in range(nw):
            for _ in range(substeps):
                dd = forward_dynamics(robot, phi, dphi, gamma[s + k], smooth=smooth)
                dphi = dphi + dt * dd
                phi = phi + dt * dphi
            e = tr.joint_positions(phi) - tr.joint_positions(run.phi[s + k + 1])
            if not (np.all(np.isfinite(phi)) and np.all(np.isfinite(dphi))
                    and np.abs(e).max() < diverge_rad):
                t_div = float(run.t[s + k + 1])   # the open-loop model ran away: stop here
                break
            err.append(e)
        if t_div is not None:
            diverged.append({"t0": float(run.t[s]), "t": t_div})
        if not err:
            continue
        err = np.array(err)
        rms.append(np.sqrt(np.mean(err**2, axis=0)))
        fin.append(err[-1])
        t0.append(float(run.t[s]))
    rms_a = np.array(rms)
    return {"window_s": float(nw * run.dt), "t0": t0, "rms_joint": rms_a.tolist(),
            "final_error": np.array(fin).tolist(),
            "rms_total": float(np.sqrt(np.mean(rms_a**2))) if rms_a.size else None,
            "diverged": diverged, "diverge_rad": diverge_rad,
            "joints": list(tr.joint_names), "efficiency": efficiency}
