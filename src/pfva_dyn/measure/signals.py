"""Signals: resampling onto a uniform grid, zero-phase filters, derivative estimates.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterable
from typing import Any

import numpy as np

from .._scratch import drop
from .format import Measurement, MeasurementError, _check_gaps, _expand_names, uniform_dt, validate

# --------------------------------------------------------------------------------------------
# Resampling, filtering, derivatives
# --------------------------------------------------------------------------------------------


def resample(
    m: Measurement,
    dt: float | None = None,
    *,
    method: str = "linear",
    max_gap: float | None = None,
    store: Any = None,
) -> Measurement:
    """Interpolate an irregularly sampled run onto a uniform grid.

    Parameters
    ----------
    m : Measurement
    dt : float, optional
        Grid step [s]; default the median step of ``m``.
    method : {"linear", "cubic", "pchip"}
        ``np.interp``, a not-a-knot cubic spline or a shape-preserving PCHIP (scipy).
    max_gap : float, optional
        Longest source step interpolated across [s]; default ``10 * dt``; ``math.inf``
        disables the check. Longer steps raise, naming the rows and times.
    store : pfva_dyn._scratch.Scratch, optional
        Linear resampling only: each resampled column goes to a file of this scratch folder
        as it is made, mapped back read-only (a long run is not held twice in memory).

    Returns
    -------
    Measurement
        Grid ``t[0] + k * dt`` for ``k = 0 .. floor(duration / dt)``; every channel
        interpolated; ``meta["resample"]`` records method, dt, max_gap and the source steps.
    """
    validate(m, degrees_ok=True)
    if len(m) < 2:
        raise MeasurementError(f"resample needs at least 2 samples, got {len(m)}")
    steps = np.diff(m.t)
    src_dt = float(np.median(steps))
    dt = src_dt if dt is None else float(dt)
    if not dt > 0:
        raise MeasurementError(f"resample: dt must be > 0 s, got {dt!r}")
    gap = 10.0 * dt if max_gap is None else float(max_gap)
    if math.isfinite(gap):
        _check_gaps(m.t, gap, str)
    n = int(math.floor(m.duration / dt * (1.0 + 1e-12) + 1e-9)) + 1
    grid = m.t[0] + np.arange(n) * dt
    grid[-1] = min(grid[-1], m.t[-1])  # no extrapolation from rounding
    if not m.columns:
        cols: dict[str, np.ndarray] = {}
    elif method == "linear":
        cols = {}
        for k, v in m.columns.items():   # one column at a time
            c = np.interp(grid, m.t, v)
            drop(v)
            cols[k] = c if store is None else store.put(k, c)
            del c
    elif method in ("cubic", "pchip"):
        from scipy.interpolate import CubicSpline, PchipInterpolator

        if len(m) < 4 and method == "cubic":
            raise MeasurementError("cubic resampling needs at least 4 samples")
        y = m.stack(m.names)
        f = CubicSpline(m.t, y, axis=0) if method == "cubic" else PchipInterpolator(m.t, y, axis=0)
        yy = f(grid)
        cols = {k: yy[:, i] for i, k in enumerate(m.names)}
    else:
        raise MeasurementError(f"resample: method must be 'linear', 'cubic' or 'pchip', "
                               f"got {method!r}")
    meta = copy.deepcopy(m.meta)
    meta["resample"] = {
        "method": method,
        "dt": dt,
        "t0": float(grid[0]),
        "samples": int(n),
        "max_gap": gap,
        "source_samples": len(m),
        "source_median_dt": src_dt,
        "source_min_dt": float(steps.min()),
        "source_max_dt": float(steps.max()),
    }
    return Measurement(grid, cols, meta, copy_arrays=False)   # made here: not copied again


def _butter_sos(cutoff_hz: float, order: int, dt: float, what: str) -> Any:
    from scipy.signal import butter

    fs = 1.0 / dt
    if not (cutoff_hz is not None and 0 < cutoff_hz < fs / 2):
        raise MeasurementError(
            f"{what}: cutoff_hz must be in (0, {fs / 2:.6g}) Hz (Nyquist at dt = {dt:.6g} s), "
            f"got {cutoff_hz!r}"
        )
    if int(order) < 1:
        raise MeasurementError(f"{what}: order must be >= 1, got {order!r}")
    return butter(int(order), cutoff_hz, btype="low", fs=fs, output="sos")


def _zero_phase(sos: Any, y: np.ndarray, what: str, cutoff_hz: float, dt: float
                ) -> tuple[np.ndarray, int]:
    """Forward-backward filter with odd padding of ~3 cutoff periods -> (filtered, padlen)."""
    from scipy.signal import sosfiltfilt

    n = y.shape[0]
    minimum = 3 * (2 * len(sos) + 1)  # scipy's default padlen
    if n <= minimum:
        raise MeasurementError(f"{what}: {n} samples are too few for the filter "
                               f"(need > {minimum})")
    padlen = min(n - 1, max(minimum, int(math.ceil(3.0 / (cutoff_hz * dt)))))
    return sosfiltfilt(sos, y, axis=0, padtype="odd", padlen=padlen), padlen


def filter_columns(
    m: Measurement,
    names: Iterable[str] | str,
    cutoff_hz: float,
    *,
    order: int = 4,
) -> Measurement:
    """Zero-phase Butterworth low pass of channels (e.g. torques) on a uniform grid.

    ``scipy.signal.butter(output="sos")`` + ``sosfiltfilt`` with odd padding over about three
    periods of the cutoff (``3 / cutoff_hz`` s) to keep the ends free of start-up transients.

    Parameters
    ----------
    m : Measurement
        Uniformly sampled (see :func:`resample`).
    names : iterable of str or str
        Channel names or shell-style patterns (``"*.tau"``).
    cutoff_hz : float
        -3 dB frequency of each pass [Hz] (forward-backward, so the magnitude is squared).
    order : int
        Butterworth order of each pass.

    Returns
    -------
    Measurement
        Copy with the channels replaced; ``meta["column_filter"]`` records what was done.
    """
    dt = uniform_dt(m, what="filter_columns")
    cols = _expand_names(m, names)
    if not cols:
        return m.copy()
    sos = _butter_sos(cutoff_hz, order, dt, "filter_columns")
    y, padlen = _zero_phase(sos, m.stack(cols), "filter_columns", cutoff_hz, dt)
    rec = {"method": "butterworth", "zero_phase": True, "cutoff_hz": float(cutoff_hz),
           "order": int(order), "dt": dt, "columns": cols, "padtype": "odd", "padlen": padlen,
           "implementation": "scipy.signal.butter(output='sos') + sosfiltfilt"}
    meta: dict[str, Any] = {"column_filter": rec}
    if "column_filter" in m.meta:
        meta["column_filter_history"] = [
            *copy.deepcopy(m.meta.get("column_filter_history", [])), m.meta["column_filter"]
        ]
    return m.with_columns({n: y[:, i] for i, n in enumerate(cols)}, meta=meta)


def estimate_derivatives(
    m: Measurement,
    names: Iterable[str] | str | None = None,
    *,
    method: str = "butterworth",
    cutoff_hz: float = 10.0,
    order: int = 4,
    window: int | None = None,
    polyorder: int = 3,
    overwrite: bool = False,
    filter_q: bool = False,
) -> Measurement:
    """Fill ``X.dq`` [rad/s] and ``X.ddq`` [rad/s²] for ``X.q`` channels lacking them.

    Parameters
    ----------
    m : Measurement
        Uniformly sampled (call :func:`resample` first otherwise; the error says so).
    names : iterable of str, optional
        ``.q`` channels (or patterns) to differentiate; default every ``*.q`` lacking its
        ``.dq`` or ``.ddq``.
    method : {"butterworth", "savgol"}
        ``"butterworth"``: zero-phase low pass of q (``butter`` + ``sosfiltfilt``, magnitude
        squared, odd padding over ``3 / cutoff_hz`` s) then central differences
        (``np.gradient``, 2nd-order edges) for dq and again for ddq.
        ``"savgol"``: ``scipy.signal.savgol_filter`` with ``deriv=1`` / ``2``.
    cutoff_hz : float
        Butterworth -3 dB frequency per pass [Hz]; for savgol, sets the default window.
    order : int
        Butterworth order per pass.
    window : int, optional
        Savitzky–Golay window [samples, odd]; default the odd number nearest to one period of
        ``cutoff_hz`` (``fs / cutoff_hz``), at least ``polyorder + 2``.
    polyorder : int
        Savitzky–Golay polynomial order (>= 2 for ddq).
    overwrite : bool
        Recompute ``.dq`` / ``.ddq`` even when present.
    filter_q : bool
        Also replace each ``X.q`` by its filtered version (savgol: ``deriv=0``).

    Returns
    -------
    Measurement
        Copy with the filled channels; ``meta["derivative_filter"]`` records the method, its
        parameters and the channels filled (a previous record moves to
        ``meta["derivative_filter_history"]``).
    """
    if names is None:
        qs = [n for n in m.names if n.endswith(".q")
              and (overwrite or not (m.has(n[:-2] + ".dq") and m.has(n[:-2] + ".ddq")))]
    else:
        qs = _expand_names(m, names)
        bad = [n for n in qs if not n.endswith(".q")]
        if bad:
            raise MeasurementError(f"estimate_derivatives: not angle channels (*.q): {bad}")
    if not qs:
        return m.copy()
    dt = uniform_dt(m, what="estimate_derivatives")
    q = m.stack(qs)
    rec: dict[str, Any] = {"method": method, "dt": dt}
    if method == "butterworth":
        sos = _butter_sos(cutoff_hz, order, dt, "estimate_derivatives")
        qf, padlen = _zero_phase(sos, q, "estimate_derivatives", cutoff_hz, dt)
        dq = np.gradient(qf, dt, axis=0, edge_order=2)
        ddq = np.gradient(dq, dt, axis=0, edge_order=2)
        rec.update(cutoff_hz=float(cutoff_hz), order=int(order), zero_phase=True,
                   padtype="odd", padlen=padlen,
                   differentiation="central differences (np.gradient, edge_order=2)",
                   implementation="scipy.signal.butter(output='sos') + sosfiltfilt on q")
    elif method == "savgol":
        from scipy.signal import savgol_filter

        if window is None:
            w = int(round(1.0 / (dt * cutoff_hz)))
            window = max(w + (w % 2 == 0), polyorder + 2 + (polyorder % 2 == 1))
        window = int(window)
        if window % 2 == 0 or window <= polyorder or window > len(m):
            raise MeasurementError(
                f"estimate_derivatives: savgol window must be odd, > polyorder ({polyorder}) "
                f"and <= {len(m)} samples, got {window}"
            )
        if polyorder < 2:
            raise MeasurementError("estimate_derivatives: savgol polyorder must be >= 2 for ddq")
        kw = {"window_length": window, "polyorder": int(polyorder), "delta": dt, "axis": 0,
              "mode": "interp"}
        qf = savgol_filter(q, deriv=0, **kw)
        dq = savgol_filter(q, deriv=1, **kw)
        ddq = savgol_filter(q, deriv=2, **kw)
        rec.update(window=window, polyorder=int(polyorder), mode="interp",
                   implementation="scipy.signal.savgol_filter(deriv=1, 2)")
    else:
        raise MeasurementError(f"estimate_derivatives: method must be 'butterworth' or 'savgol',"
                               f" got {method!r}")
    new: dict[str, np.ndarray] = {}
    for i, n in enumerate(qs):
        base = n[:-2]
        if overwrite or not m.has(base + ".dq"):
            new[base + ".dq"] = dq[:, i]
        if overwrite or not m.has(base + ".ddq"):
            new[base + ".ddq"] = ddq[:, i]
        if filter_q:
            new[n] = qf[:, i]
    rec["filter_q"] = bool(filter_q)
    rec["sources"] = qs
    rec["columns"] = list(new)
    meta: dict[str, Any] = {"derivative_filter": rec}
    if "derivative_filter" in m.meta:
        meta["derivative_filter_history"] = [
            *copy.deepcopy(m.meta.get("derivative_filter_history", [])),
            m.meta["derivative_filter"],
        ]
    return m.with_columns(new, meta=meta)
