"""Logged velocities: accelerations from a run's ``J.dq`` columns where they are no noisier.

A robot's own velocity (``J.dq``, ``J.va.dq``: what its controller estimated at its own clock)
is often a better start for the acceleration than the logged angles twice differentiated:
a logger that stamps the samples at its own jittery times, repeats stale samples or drops
some, puts a timing error into the angles that the second derivative amplifies by ω²; the
velocity's error from the same timing goes into its derivative only once.

:func:`logged_velocities` compares, input by input, the velocity smoothed like the angles
(the same smoother and cutoff) with the angles' own derivative:

- its **lag** behind the angles (a velocity estimated causally by the robot trails them):
  the shift that best aligns the two, removed;
- its **gain**, **offset** and **misfit** against the angles' derivative once aligned, by
  regressing the latter on it: the logged velocity is calibrated to the angles' derivative
  (the definition of the velocity: a gain within :data:`GAIN_TOLERANCE` of 1 and any offset
  removed); one in other units, of another joint, or wrong, disagrees with the angles and is
  not used;
- the **error of the accelerations** each gives, in the top half of the filter band
  ``[fc/2, fc]`` where the noise of an acceleration estimate is largest: both carry the same
  motion and independent errors, so each one's error power is its power less the power the
  two share (:func:`_noises`); a logged velocity that shares less than its own power with
  the angles there was low-passed before it was stored, and is not used.

With ``velocities="auto"`` the logged velocity of an input is used where it agrees with the
angles and its accelerations are not noisier (:data:`NOISIER`); ``"logged"`` uses it wherever
it agrees; ``"angles"`` never. The angles themselves are always the logged angles.

A logged velocity whose error is correlated with the angles' (the same timing error in
both) makes each error look smaller; the comparison then errs towards the angles.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: The sources of the velocities and accelerations ``prepare(velocities=...)`` accepts.
VELOCITY_SOURCES = ("auto", "angles", "logged")

#: The longest lag of a logged velocity behind the angles that is searched and removed [s].
MAX_LAG_S = 0.05

#: Largest relative gain error of an aligned logged velocity against the angles' derivative.
GAIN_TOLERANCE = 0.05

#: Largest RMS misfit of an aligned logged velocity against the angles' derivative, as a
#: fraction of the latter's RMS.
MISFIT_TOLERANCE = 0.1

#: ``"auto"`` keeps the angles where the error power of the logged velocity's accelerations
#: is at least this multiple of the angles' (top half of the band). Comparable errors favour
#: the logged velocity: its error is the robot's own estimate's, while the angles carry the
#: logger's timing error into the second derivative (on the real Panda log the accelerations
#: from its velocities predict the torques 20 % better, though the top-band errors of two
#: joints compare at 0.9 and 1.1).
NOISIER = 1.25

#: A logged velocity whose top-band power is below this fraction of what it shares with the
#: angles there (the shared power's lower bound, three standard errors down) looks
#: low-passed before it was stored (its motion there attenuated), and is not used.
LOW_PASSED = 0.8


def _interior(T: int, settle: int) -> slice:
    e = min(max(settle, 0), max(T // 4, 0))
    return slice(e, T - e) if T - 2 * e > 2 else slice(0, T)


def _lag(v_log: np.ndarray, v_ang: np.ndarray, max_shift: int, s: slice) -> float:
    """The lag [samples] of ``v_log`` behind ``v_ang``: the integer shift of least squared
    misfit over the interior ``s`` (its sums by one correlation and running sums), refined by
    a parabola through its neighbours."""
    K = max(0, min(max_shift, s.start, v_log.size - s.stop))
    a = v_ang[s]
    b = v_log[s.start - K : s.stop + K]
    L = a.size
    cross = np.correlate(b, a, mode="valid")                 # Σ_j b[j + m] a[j], m = 0..2K
    c2 = np.concatenate([[0.0], np.cumsum(b * b)])
    energy = c2[L : L + 2 * K + 1] - c2[: 2 * K + 1]          # Σ_j b[j + m]²
    err = energy - 2.0 * cross                                # + Σ a², the same for every m
    m = int(np.argmin(err))
    lag = float(m - K)                                        # v_log[i − lag] ≈ v_ang[i]
    if 0 < m < 2 * K:
        den = err[m - 1] - 2.0 * err[m] + err[m + 1]
        if den > 0:
            lag += float(0.5 * (err[m - 1] - err[m + 1]) / den)
    return lag


def _advance(x: np.ndarray, lag: float) -> np.ndarray:
    """``x`` advanced by ``lag`` samples (x(t + lag·dt)), linearly interpolated, ends held."""
    if lag == 0.0:
        return x
    i = np.arange(x.size, dtype=float)
    return np.interp(i + lag, i, x)


def _top_band(a: np.ndarray, dt: float, cutoff_hz: float) -> np.ndarray:
    """``a`` high-passed at half the cutoff (zero phase): its top half of the filter band."""
    from scipy.signal import butter, sosfiltfilt

    wn = 0.5 * cutoff_hz * 2.0 * dt
    if not 0.0 < wn < 1.0 or a.size < 60:
        return a
    sos = butter(4, wn, btype="highpass", output="sos")
    return sosfiltfilt(sos, a, padtype="odd", padlen=min(3 * int(1.0 / wn), a.size - 1))


def _noises(a_ang: np.ndarray, a_log: np.ndarray, dt: float, cutoff_hz: float, s: slice
            ) -> tuple[float, float, float, float]:
    """Top-band powers of the two accelerations' errors and the logged one's gain there.

    Both carry the same motion ``x`` and independent errors: ``P_ang = S + n_ang``,
    ``P_log = g² S + n_log`` and their product ``C = g S``, so ``n_ang = P_ang − C`` and, with
    ``g = 1``, ``n_log = P_log − C``; a logged velocity low-passed before it was stored has
    ``g < 1`` and ``P_log / C`` below 1. ``C`` is an average over about ``fc`` independent
    samples per second of the band: its standard error is ``√(P_ang P_log / n)``. Returns
    ``(n_ang, n_log, P_log / C, P_log / (C − 3 standard errors))``, the last ``inf`` when the
    shared power is not above three of its standard errors (no motion to judge a gain by)."""
    ha, hl = _top_band(a_ang, dt, cutoff_hz)[s], _top_band(a_log, dt, cutoff_hz)[s]
    p_a, p_l, c = float(np.mean(ha * ha)), float(np.mean(hl * hl)), float(np.mean(ha * hl))
    n_ind = max(ha.size * dt * cutoff_hz, 1.0)
    low = c - 3.0 * np.sqrt(p_a * p_l / n_ind)
    c = max(c, 0.0)
    return (p_a - c, p_l - c, (p_l / c if c > 0 else float("inf")),
            (p_l / low if low > 0 else float("inf")))


def logged_velocities(
    v_cols: dict[int, np.ndarray],
    dphi: np.ndarray,
    ddphi: np.ndarray,
    *,
    names: list[str],
    dt: float,
    cutoff_hz: float,
    method: str,
    options: dict[str, Any] | None,
    settle_s: float,
    mode: str = "auto",
) -> tuple[dict[int, tuple[np.ndarray, np.ndarray]], dict[str, Any]]:
    """The inputs whose velocity and acceleration come from their logged velocity.

    Parameters
    ----------
    v_cols : {input index: (T,) array}
        The logged velocities of these inputs on the run's uniform grid, in input units
        (rad/s: the column map's angle scale applied).
    dphi, ddphi : (T, m) arrays
        The velocities [rad/s] and accelerations [rad/s²] estimated from the angles.
    names : list of m str
        The inputs' angle columns (``J.q``, ``J.va.q``), for the record.
    dt : float
        Step of the grid [s].
    cutoff_hz : float
        The smoother's cutoff [Hz].
    method, options
        The smoother (:func:`~.estimation.smooth_derivatives`), applied to the velocity as to
        the angles.
    settle_s : float
        The filter's settling time [s]: the ends left out of the comparisons.
    mode : {"auto", "angles", "logged"}
        See the module's text.

    Returns
    -------
    used : {input index: ((T,) velocity [rad/s], (T,) acceleration [rad/s²])}
        The inputs whose states come from their logged velocity, aligned with the angles and
        calibrated to their derivative.
    record : dict
        ``mode`` and, per logged input (its angle column's name): ``lag_s`` [s] (how far
        the logged velocity trails the angles; removed), ``gain`` and ``offset`` [rad/s]
        against the angles' derivative (removed), ``misfit`` (after both),
        ``top_band_gain``, ``acceleration_noise_ratio`` (the error power of its acceleration
        over the angles', top half of the band),
        ``used`` and ``why``.
    """
    from .estimation import smooth_derivatives

    if mode not in VELOCITY_SOURCES:
        raise ValueError(f"velocities must be one of {list(VELOCITY_SOURCES)}, got {mode!r}")
    rec: dict[str, Any] = {"mode": mode, "inputs": {}}
    used: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    if mode == "angles" or not v_cols:
        return used, rec
    T = dphi.shape[0]
    s = _interior(T, int(round(settle_s / dt)))
    max_shift = max(1, min(int(round(MAX_LAG_S / dt)), T // 10))
    for k, v in sorted(v_cols.items()):
        v = np.asarray(v, float)
        if not np.all(np.isfinite(v)):
            rec["inputs"][names[k]] = {"used": False, "why": "the logged velocity has gaps"}
            continue
        vs, a = smooth_derivatives(
            v[:, None], dt, method=method, cutoff_hz=cutoff_hz, options=options, angles=True
        )[:2]
        vs, a = vs[:, 0], a[:, 0]
        va = np.asarray(dphi[:, k], float)
        lag = _lag(vs, va, max_shift, s)
        vs, a = _advance(vs, lag), _advance(a, lag)
        # calibrated against the angles' derivative (the definition of the velocity):
        # va ≈ α vs + β, regressed on the quieter vs; its gain is 1/α, its offset −β/α
        xs, xa = vs[s], va[s]
        mx, ma = float(np.mean(xs)), float(np.mean(xa))
        var = float(np.mean((xs - mx) ** 2))
        alpha = float(np.mean((xs - mx) * (xa - ma)) / var) if var > 0 else float("nan")
        beta = ma - alpha * mx
        gain = 1.0 / alpha if alpha != 0 and np.isfinite(alpha) else float("nan")
        den = float(np.mean(xa**2))
        if np.isfinite(alpha):
            vs, a = alpha * vs + beta, alpha * a
        misfit = (float(np.sqrt(np.mean((vs[s] - xa) ** 2) / den))
                  if den > 0 and np.isfinite(alpha) else float("nan"))
        n_ang, n_log, top_gain, top_bound = _noises(np.asarray(ddphi[:, k], float), a, dt,
                                                    cutoff_hz, s)
        ratio = n_log / n_ang if n_ang > 0 else float("inf")
        r = {
            "lag_s": lag * dt,
            "gain": gain,
            "offset": -beta / alpha if np.isfinite(alpha) and alpha != 0 else float("nan"),
            "misfit": misfit,
            "top_band_gain": top_gain,
            "acceleration_noise_ratio": ratio,
        }
        if not (np.isfinite(gain) and abs(gain - 1.0) <= GAIN_TOLERANCE):
            why = (f"disagrees with the angles' derivative: gain {gain:.3g} (expected 1 ± "
                   f"{GAIN_TOLERANCE:g}; other units or another joint?)")
        elif not misfit <= MISFIT_TOLERANCE:
            why = (f"disagrees with the angles' derivative: misfit {misfit:.3g} of its RMS "
                   f"(at most {MISFIT_TOLERANCE:g})")
        elif top_bound < LOW_PASSED:  # (significantly: its shared power's lower bound)
            why = (f"looks low-passed before it was stored: its power is {top_gain:.3g} of "
                   "the power the angles share with it in the top half of the filter band "
                   f"(at most {top_bound:.3g}, three standard errors of the shared power)")
        elif mode == "auto" and not ratio < NOISIER:
            why = (f"gives accelerations noisier than the angles' (their error {ratio:.2f} "
                   f"of the angles' in the top half of the filter band; below {NOISIER:g} "
                   "needed)")
        else:
            why = ""
        r["used"] = not why
        r["why"] = why or (
            f"its accelerations' error is {ratio:.2f} of the angles' in the top half of the "
            f"filter band; its lag of {lag * dt * 1e3:.3g} ms behind the angles removed")
        rec["inputs"][names[k]] = r
        if not why:
            used[k] = (vs, a)
    return used, rec

