"""The noise floor per channel: what a perfect model would still leave on the fitting grid.

Two parts add in variance, per channel c (channel units, N·m):

* **sensor**: the torque sensor's white noise, estimated from the raw samples (before
  resampling) by the MAD of second differences (robust to friction jumps, see
  :func:`~.estimation.raw_noise_std`), times the gain of the torque filter
  (``‖h‖₂`` of the zero-phase impulse response: the in-band share of white noise);
* **states**: the encoders' errors (resolution / √12, after fusing output encoders) through
  the smoother's second derivative (and the torque filter) and the input-space inertia
  ``M_in(φ) = ∂Γ/∂ddφ`` of the model, averaged over the run:
  ``σ²_state,c = mean_t (M_in P_dd M_inᵀ)_cc`` with ``P_dd = g_dd² P_angle``.

The floor is a model-free statement of what "nothing left to explain" looks like: a final
residual whose RMS is at the floor on every channel and that is white and unbiased leaves
nothing systematic (:func:`verdict`). "White" means: no more correlated than the floor's own
noise. The torque filter and the smoother colour it (lag 1 of the whiteness grid is about
+0.1 for the sensor part, and strongly negative for the second-derivative part, which peaks
near the cutoff), so the floor also carries ``acf``, the autocorrelation that noise has on the
whiteness grid (each path's impulse-response autocorrelation weighted by its share), and the
whiteness test compares with it (:func:`~.residuals.whiteness`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ...model import PFVARobot
from .preparation import PreparedRun
from .sensors import torque_sos

__all__ = ["noise_floor", "rows_floor", "bias", "verdict"]


def _input_inertia(robot: PFVARobot, phi: np.ndarray) -> np.ndarray:
    """∂Γ/∂ddφ at zero velocity for a few configurations: (P, m, m) [p, torque input,
    acceleration input]."""
    from ...dynamics import inverse_dynamics

    P, m = phi.shape
    E = np.eye(m)
    ph = np.repeat(phi, m + 1, axis=0)
    dd = np.tile(np.vstack([np.zeros((1, m)), E]), (P, 1))
    g = inverse_dynamics(robot, ph, np.zeros_like(ph), dd).reshape(P, m + 1, m)
    return np.transpose(g[:, 1:, :] - g[:, :1, :], (0, 2, 1))  # [p, input, input]


def noise_floor(run: PreparedRun, robot: PFVARobot, *, points: int = 24) -> dict[str, Any]:
    """Noise floor of every channel of a prepared run.

    Parameters
    ----------
    run : PreparedRun
        From :func:`pfva_dyn.diagnose.prepare` (its ``meta["noise"]``).
    robot : PFVARobot
        The model (its input-space inertia carries the state errors into torque).
    points : int
        Configurations along the run for the inertia average.

    Returns
    -------
    dict
        ``channels`` {channel: N·m, or N for a prismatic joint} (total floor), ``sensor`` and
        ``states`` {channel: ...} (the two parts), ``total`` (RMS over channels, like
        ``rms_total``), ``values`` (m_c,) array, ``method`` (words). Kinematic joints have no
        channel, hence no floor. With a separate validation run, ``held_out`` holds the
        same dict for it (its own filter and encoders) and the top level is the
        identification run's.
    """
    nz = run.meta.get("noise")
    if not nz:
        raise ValueError(
            "noise_floor: the run has no meta['noise'] record; prepare it with "
            "pfva_dyn.diagnose.prepare"
        )
    sp = run.meta.get("split") or {}
    vz = sp.get("validation_noise")
    fits = [r for r in sp.get("runs") or [] if r.get("role") == "fit" and r.get("noise")]
    if len(fits) > 1:  # several runs fitted together: each its own floor, then pooled
        fi = np.asarray(run.fit_index)
        per = []
        for r in fits:
            s0, s1 = r["segment"]
            per.append((s0, s1, _floor(run, robot, r["noise"], fi[(fi >= s0) & (fi < s1)], points)))
        out = _pooled(per, [np.count_nonzero((fi >= s0) & (fi < s1)) for s0, s1, _ in per])
    elif not vz:  # one run: one floor
        return _floor(run, robot, nz, run.fit_index, points)
    else:
        out = _floor(run, robot, nz, run.fit_index[run.train], points)
    if not vz:
        return out
    # a separate validation run has its own filter and encoders: its own floor
    out["held_out"] = _floor(run, robot, vz, run.fit_index[run.held], points)
    out["note"] = (
        "channels/values: the identification run (training part); held_out: the "
        "validation run, estimated and filtered on its own"
    )
    return out


def rows_floor(nf: dict[str, Any], run: PreparedRun) -> np.ndarray:
    """(N, m_c) floor of every sample of the fitting grid: the identification run's floor on
    its rows (each run's own, with several), the validation run's on the held-out rows."""
    fl = np.tile(np.asarray(nf["values"], float), (run.fit_index.size, 1))
    fi = np.asarray(run.fit_index)
    for r in nf.get("runs") or []:
        s0, s1 = r["segment"]
        fl[(fi >= s0) & (fi < s1)] = r["values"]
    if "held_out" in nf:
        fl[run.held] = nf["held_out"]["values"]
    return fl


def own_floor(
    run: PreparedRun, robot: PFVARobot, *, points: int = 24
) -> tuple[str, int, int, dict[str, Any]]:
    """One run's own floor (:func:`noise_floor` of it alone; ``meta["split"]["role"]``
    ``"fit"`` or ``"validation"``) with its role and sizes: (role, fitting-grid samples, grid
    samples, floor), what :func:`pool_floors` pools."""
    role = (run.meta.get("split") or {}).get("role", "fit")
    own = _floor(run, robot, run.meta["noise"], run.fit_index, points)
    return role, int(run.fit_index.size), int(run.t.size), own


def pool_floors(recs: list[tuple[str, int, int, dict[str, Any]]]) -> dict[str, Any]:
    """The floor of several runs from each one's (:func:`own_floor`, in run order), pooled as
    :func:`noise_floor` pools several runs (the validation runs pooled into ``held_out``)."""
    offs = np.cumsum([0] + [r[2] for r in recs])
    fits = [
        (int(offs[i]), int(offs[i + 1]), f, n)
        for i, (rl, n, _, f) in enumerate(recs)
        if rl == "fit"
    ]
    vals = [
        (int(offs[i]), int(offs[i + 1]), f, n)
        for i, (rl, n, _, f) in enumerate(recs)
        if rl != "fit"
    ]
    if not fits:
        raise ValueError(
            "pool_floors: no fitted run among the runs (every run is a validation run)"
        )

    def pool(per: list[Any]) -> dict[str, Any]:
        if len(per) == 1:
            return dict(per[0][2])
        return _pooled([(s0, s1, f) for s0, s1, f, _ in per], [n for *_, n in per])

    out = pool(fits)
    if vals:
        out["held_out"] = pool(vals)
        out["note"] = (
            "channels/values: the identification runs; held_out: the validation "
            "runs, each estimated and filtered on its own"
        )
    return out


def run_rows_floor(pooled: dict[str, Any], own: tuple[str, int, int, dict[str, Any]]) -> np.ndarray:
    """(N, m_c) floor of one run's fitting-grid rows (``own``: its :func:`own_floor`) given
    the pooled floor (:func:`pool_floors`): its own for a fitted run, the validation runs'
    pooled one for a validation run."""
    role, n, _, floor = own
    mine = floor["values"] if role == "fit" else pooled["held_out"]["values"]
    return np.tile(np.asarray(mine, float), (n, 1))


def _pooled(per: list[tuple[int, int, dict[str, Any]]], counts: Any) -> dict[str, Any]:
    """One floor of several runs fitted together, from each run's ``(start, stop, floor)``:
    the RMS over their fitting-grid samples (a residual of the runs one after the other has
    that variance); the null autocorrelation of the residual whitened by each run's own floor
    (:func:`rows_floor`: the whiteness test's, so that a louder run does not narrow its
    effective sample count), the runs' nulls weighted by their samples; the runs' own floors
    under ``runs``; ``counts``: each run's fitting-grid samples."""
    n = np.asarray(counts, float)
    wts = n / max(n.sum(), 1.0)

    def pool(name: str) -> np.ndarray:
        v = np.array(
            [
                [f[name][c] for c in f["channels"]] if isinstance(f[name], dict) else f[name]
                for _, _, f in per
            ],
            float,
        )
        return np.sqrt(wts @ v**2)

    first = per[0][2]
    ch = list(first["channels"])
    tot = pool("values")
    acf = np.einsum("r,rcl->cl", wts, np.array([f["acf"] for _, _, f in per]))
    out = dict(
        first,
        values=tot,
        channels=dict(zip(ch, tot.tolist())),
        sensor=dict(zip(ch, pool("sensor").tolist())),
        states=dict(zip(ch, pool("states").tolist())),
        total=float(np.sqrt(np.mean(tot**2))),
        acf=acf,
        method=first["method"] + "; each run its own, pooled over their samples",
    )
    out["runs"] = [
        {
            "segment": [int(s0), int(s1)],
            "channels": f["channels"],
            "total": f["total"],
            "values": f["values"],
        }
        for s0, s1, f in per
    ]
    return out


def _floor(
    run: PreparedRun, robot: PFVARobot, nz: dict[str, Any], rows: np.ndarray, points: int
) -> dict[str, Any]:
    """The floor of one segment (its noise record ``nz``, its fitting-grid samples ``rows``)."""
    ch = run.channels
    m = len(ch)
    raw = np.array([nz["tau_raw_std"][c] for c in ch])
    gains = np.asarray(nz["gains"], float)
    sensor = raw * gains[0] if run.sos is not None else raw
    P = np.asarray(nz["angle_cov"], float)
    idx = rows[np.linspace(0, rows.size - 1, points).astype(int)]
    cm = run.cmap
    # channels are a subset of the inputs (kinematic joints have none), but the state errors
    # of every input (kinematic ones included) reach the channels through the inertia
    Min = _input_inertia(robot, run.phi[idx])[:, cm.index, :] * cm.torque_scale[None, :, None]
    Pdd = gains[2] ** 2 * P
    Pd = gains[1] ** 2 * P
    var_state = np.einsum("pci,ij,pcj->pc", Min, Pdd, Min).mean(axis=0)
    # viscous-like terms of the model (damping of the transmission) on velocity errors
    from ...dynamics import inverse_dynamics

    v = run.dphi[idx]
    a = run.ddphi[idx]
    ph = run.phi[idx]
    h = 1e-4 * max(1.0, float(np.abs(v).max()))
    base = inverse_dynamics(robot, ph, v, a)
    var_v = np.zeros(m)
    for k in range(run.phi.shape[1]):
        dv = v.copy()
        dv[:, k] += h
        col = cm.to_channels((inverse_dynamics(robot, ph, dv, a) - base) / h)
        var_v += np.mean(col**2, axis=0) * Pd[k, k]
    state = np.sqrt(var_state + var_v)
    tot = np.sqrt(sensor**2 + state**2)
    tot = np.where(tot > 0, tot, np.finfo(float).tiny)
    acf = _null_acf(run, rows, np.column_stack([sensor**2, var_v, var_state]))
    return {
        "channels": dict(zip(ch, tot.tolist())),
        "sensor": dict(zip(ch, sensor.tolist())),
        "states": dict(zip(ch, state.tolist())),
        "total": float(np.sqrt(np.mean(tot**2))),
        "values": tot,
        "acf": acf,
        "acf_lags_s": _whiteness_dt(run, rows),
        # {channel: words} where the sensor part was raised to what quantized or pre-filtered
        # torques support (:func:`~.sensors.supported_noise_std`)
        "supported": dict(nz.get("supported") or {}),
        "method": "sensor: MAD of second differences of the raw torques x the torque "
        "filter's gain; states: encoder resolution (after fusion) through the "
        "smoother's derivatives and the model's input inertia and damping",
    }


def _lag_samples(run: PreparedRun, rows: np.ndarray) -> int:
    """Samples of the run's grid between two samples of the whiteness grid."""
    step = int(np.median(np.diff(rows))) if rows.size > 1 else 1
    return max(1, step) * max(1, int(run.white_step))


def _whiteness_dt(run: PreparedRun, rows: np.ndarray) -> float:
    return float(_lag_samples(run, rows) * run.dt) if run.t.size > 1 else 0.0


def _null_acf(
    run: PreparedRun, rows: np.ndarray, shares: np.ndarray, max_lag: int = 25
) -> np.ndarray:
    """Autocorrelation on the whiteness grid of a residual that is the floor's noise alone,
    (m_c, max_lag + 1): each path's (:func:`~.estimation.noise_autocorrelations`) weighted by
    its variance share ``shares`` (m_c, 3): sensor, velocity and acceleration noise."""
    from .estimation import noise_autocorrelations

    m = shares.shape[0]
    sm = (run.meta.get("state_estimation") or {}).get("smoother") or {}
    cutoff = sm.get("cutoff_hz")
    if cutoff is None or run.t.size < 2:
        out = np.zeros((m, max_lag + 1))
        out[:, 0] = 1.0
        return out
    method = sm.get("method", "butterworth")
    if method == "butterworth":
        opts: dict[str, Any] | None = {"order": int(sm.get("order", 4))}
    elif method == "savgol":
        opts = {"window": int(sm["window"]), "polyorder": int(sm["polyorder"])}
    else:
        opts = sm.get("options")
    # the sensor's noise went through the low pass the torques were stored through, where
    # one is modelled (run.sos then ends with it): a right model leaves noise coloured by it
    paths = noise_autocorrelations(
        run.dt,
        method=method,
        cutoff_hz=float(cutoff),
        torque_sos=run.sos if run.meta.get("sensor_lowpass") else torque_sos(run),
        lag=_lag_samples(run, rows),
        max_lag=max_lag,
        options=opts,
    )
    tot = shares.sum(axis=1, keepdims=True)
    w = np.where(tot > 0, shares / np.where(tot > 0, tot, 1.0), [1.0, 0.0, 0.0])
    return w @ paths


def bias(
    r: np.ndarray | None,
    floor: np.ndarray,
    n_eff: float,
    *,
    z: float = 4.0,
    mean: np.ndarray | None = None,
) -> dict[str, Any]:
    """Mean offset per channel against its standard error ``floor / √n_eff``.

    Parameters
    ----------
    r : (N, m) array
        Residual [N·m].
    floor : (m,) array
        Noise floor per channel [N·m].
    n_eff : float
        Independent samples in ``r`` (the filter band: 2 cutoff x duration).
    z : float
        A mean beyond ``z`` standard errors is a bias.
    mean : (m,) array, optional
        The mean of the residual per channel, when ``r`` is not given (the mean of several
        ranks' runs).

    Returns
    -------
    dict
        ``mean`` (m,), ``z`` (m,) (mean / standard error), ``biased`` (m,) bool.
    """
    mu = r.mean(axis=0) if mean is None else np.asarray(mean, float)
    se = floor / math.sqrt(max(n_eff, 1.0))
    zz = mu / se
    return {"mean": mu, "z": zz, "biased": np.abs(zz) > z}


def verdict(
    rms: np.ndarray,
    floor: np.ndarray,
    white: dict[str, bool],
    biased: np.ndarray,
    channels: tuple[str, ...],
    *,
    tolerance: float = 1.2,
) -> dict[str, Any]:
    """Is anything systematic left? At the floor (RMS ≤ ``tolerance`` x floor), white and
    unbiased on every channel.

    Returns
    -------
    dict
        ``done`` (bool), ``text`` (``"nothing systematic is left"`` or what is left),
        ``ratio`` {channel: RMS / floor}, ``above_floor``, ``not_white``, ``biased`` (lists
        of channels).
    """
    ratio = rms / floor
    above = [c for c, q in zip(channels, ratio) if q > tolerance]
    nw = [c for c in channels if not white.get(c, True)]
    bi = [c for c, b in zip(channels, biased) if b]
    done = not (above or nw or bi)
    if done:
        text = "nothing systematic is left"
    else:

        def listing(names: list[str], fmt: Any = str) -> str:
            shown = ", ".join(fmt(c) for c in names[:4])
            return shown + (f" and {len(names) - 4} more" if len(names) > 4 else "")

        parts = []
        if above:
            worst = sorted(above, key=lambda c: -ratio[channels.index(c)])
            parts.append(
                "above the noise floor on "
                + listing(worst, lambda c: f"{c} ({ratio[channels.index(c)]:.2g}x)")
            )
        if nw:
            parts.append("not white on " + listing(nw))
        if bi:
            parts.append("biased on " + listing(bi))
        text = "something systematic is left: " + "; ".join(parts)
    return {
        "done": done,
        "text": text,
        "ratio": dict(zip(channels, ratio.tolist())),
        "above_floor": above,
        "not_white": nw,
        "biased": bi,
        "tolerance": tolerance,
    }
