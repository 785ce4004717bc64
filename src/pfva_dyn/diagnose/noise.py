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
nothing systematic (:func:`verdict`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..model import PFVARobot
from .states import PreparedRun

__all__ = ["noise_floor", "rows_floor", "bias", "verdict"]


def _input_inertia(robot: PFVARobot, phi: np.ndarray) -> np.ndarray:
    """∂Γ/∂ddφ at zero velocity for a few configurations: (P, m, m) [p, torque input,
    acceleration input]."""
    from ..dynamics import inverse_dynamics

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
        raise ValueError("noise_floor: the run has no meta['noise'] record; prepare it with "
                         "pfva_dyn.diagnose.prepare")
    sp = run.meta.get("split") or {}
    vz = sp.get("validation_noise")
    if not vz:   # one run: one floor
        return _floor(run, robot, nz, run.fit_index, points)
    # a separate validation run has its own filter and encoders: its own floor
    out = _floor(run, robot, nz, run.fit_index[run.train], points)
    out["held_out"] = _floor(run, robot, vz, run.fit_index[run.held], points)
    out["note"] = ("channels/values: the identification run (training part); held_out: the "
                   "validation run, estimated and filtered on its own")
    return out


def rows_floor(nf: dict[str, Any], run: PreparedRun) -> np.ndarray:
    """(N, m_c) floor of every sample of the fitting grid: the identification run's floor on
    its rows, the validation run's on the held-out rows."""
    fl = np.tile(np.asarray(nf["values"], float), (run.fit_index.size, 1))
    if "held_out" in nf:
        fl[run.held] = nf["held_out"]["values"]
    return fl


def _floor(run: PreparedRun, robot: PFVARobot, nz: dict[str, Any], rows: np.ndarray,
           points: int) -> dict[str, Any]:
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
    from ..dynamics import inverse_dynamics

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
    return {"channels": dict(zip(ch, tot.tolist())), "sensor": dict(zip(ch, sensor.tolist())),
            "states": dict(zip(ch, state.tolist())),
            "total": float(np.sqrt(np.mean(tot**2))), "values": tot,
            "method": "sensor: MAD of second differences of the raw torques x the torque "
                      "filter's gain; states: encoder resolution (after fusion) through the "
                      "smoother's derivatives and the model's input inertia and damping"}


def bias(r: np.ndarray, floor: np.ndarray, n_eff: float, *, z: float = 4.0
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

    Returns
    -------
    dict
        ``mean`` (m,), ``z`` (m,) (mean / standard error), ``biased`` (m,) bool.
    """
    mu = r.mean(axis=0)
    se = floor / math.sqrt(max(n_eff, 1.0))
    zz = mu / se
    return {"mean": mu, "z": zz, "biased": np.abs(zz) > z}


def verdict(rms: np.ndarray, floor: np.ndarray, white: dict[str, bool], biased: np.ndarray,
            channels: tuple[str, ...], *, tolerance: float = 1.2) -> dict[str, Any]:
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
            parts.append("above the noise floor on " + listing(
                worst, lambda c: f"{c} ({ratio[channels.index(c)]:.2g}x)"))
        if nw:
            parts.append("not white on " + listing(nw))
        if bi:
            parts.append("biased on " + listing(bi))
        text = "something systematic is left: " + "; ".join(parts)
    return {"done": done, "text": text, "ratio": dict(zip(channels, ratio.tolist())),
            "above_floor": above, "not_white": nw, "biased": bi, "tolerance": tolerance}
