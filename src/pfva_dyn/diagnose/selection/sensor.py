"""The low pass a log's torques were stored through, found by least squares.

A lab that stores its torques low-passed (a torque sensor's own filter, a logger's
anti-aliasing, a filter applied before the file was written) takes from them what the
model's prediction still has: judged in a band above the filter's corner, even the true model
then predicts worse than the filter it does not know, and a fit in that band bends other
effects to mimic the filter (friction rounded off, inertias shrunk; on generated runs without
any effect the ladder added Stribeck friction, ripples and gains). The filter is a property of
the log, like its delay (:mod:`~.delay`): found on the run where its torques look low-passed
(:func:`~pfva_dyn.measure.sensor_habits`, ``meta["noise"]["low_passed_hz"]``), applied to
every prediction and column (:func:`~.states.prepare` ``sensor_lowpass_hz``: a Butterworth
of order :data:`~.states.sensors.SENSOR_ORDER` forwards and backwards, after the run's own
filter; the torques get the run's filter only) and said, not saved in the model.

How: the textbook model (:func:`~.merit.least_squares_columns` and the inputs' own columns of
:func:`~.delay.torque_delay`) is fitted on the training part with its columns low-passed at
each candidate corner (:data:`FACTORS` times the corner the torques' spectrum shows, below
the band), on the run's fitting grid; a low pass is kept when its blocked cross-validated
error is :data:`MIN_GAIN` below the error without one, at the corner where that error is
lowest with Stribeck shapes added (:data:`STRIBECK_SHAPES`), refined between its neighbours
(:data:`REFINE_TOL`). The held-out part is never looked at.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: The corners tried, as multiples of the one the torques' spectrum shows (the median over the
#: channels that look low-passed): the spectrum's corner is where the filter's roll-off meets
#: what is left of the signal, not the filter's own corner.
FACTORS = (0.3, 0.42, 0.6, 0.85, 1.2, 1.7, 2.4)

#: Tolerance of the corner's refinement between the grid's neighbours of the best, in log
#: frequency (2 % of the corner).
REFINE_TOL = 0.02

#: The fraction by which the cross-validated error of the textbook model must fall with its
#: columns low-passed for the low pass to be kept.
MIN_GAIN = 0.03

#: The highest corner tried, as a fraction of the run's band (above it the low pass hardly
#: changes what the band holds).
MAX_BAND_FRACTION = 0.9

#: Stribeck shapes added to the textbook model for the corner's search, per channel:
#: sign(φ̇) exp(−(φ̇ / v)²) with v these fractions of its input's 99 % speed, their
#: coefficients kept ≥ 0 in every fold's fit (:func:`~.delay.cv_rms` ``nonneg``: a breakaway
#: is above the Coulomb level). Without them a breakaway the textbook model lacks is
#: explained by a higher corner (it sharpens the prediction at reversals):
#: Stribeck friction hidden under a zero-phase 2 Hz low pass gave corners of 2.18–2.54 Hz,
#: and the ladder's breakaway came out 21 % low with a figure of merit 16 times the one at
#: 2 Hz; with them 1.99–2.0 Hz on 3 of 4 such runs, 2.22 on the fourth. Free in sign they
#: also rounded a Coulomb friction's switch off, as the low pass does (a Coulomb friction
#: named a Stribeck friction without a drop, a corner of 8 Hz for 4).
STRIBECK_SHAPES = (0.03, 0.06, 0.12, 0.25)


def _stribeck_shapes(run: Any) -> np.ndarray:
    """(N, m_c, m_c · len(STRIBECK_SHAPES)) columns of :data:`STRIBECK_SHAPES`, each on its
    channel, filtered like the torques on the fitting grid."""
    from ..long.chunks import grid_columns
    from ..states.sampling import sample_states

    cm = run.cmap
    m, k = len(cm.channels), len(STRIBECK_SHAPES)
    dphi = sample_states(run)[1]
    v99 = np.quantile(np.abs(np.asarray(dphi)[:, cm.index]), 0.99, axis=0)
    v99 = np.where(v99 > 0, v99, 1.0)

    def columns(a: int, b: int) -> np.ndarray:
        v = np.asarray(dphi[a:b])[:, cm.index]
        return np.concatenate([np.sign(v) * np.exp(-((v / (f * v99)) ** 2))
                               for f in STRIBECK_SHAPES], axis=1)

    F = np.asarray(grid_columns(run, columns, width=m * k))
    out = np.zeros((F.shape[0], m, m * k))
    for j in range(k):
        out[:, np.arange(m), j * m + np.arange(m)] = F[:, j * m : (j + 1) * m]
    return out


def sensor_lowpass(robot: Any, run: Any, columns: np.ndarray | None = None
                   ) -> tuple[float, dict[str, Any]]:
    """The corner [Hz] of the low pass the run's torques were stored through, or 0.

    Parameters
    ----------
    robot : PFVARobot
        The robot the run was prepared with.
    run : PreparedRun
        The merit run (:func:`~.merit.merit_run`), its torques realigned for their delay.
    columns : (N, m_c, p) array, optional
        :func:`~.merit.least_squares_columns` of the run, when already computed.

    Returns
    -------
    (corner, record)
        ``corner`` [Hz] (0: none kept); ``record``: ``spectrum_corner_hz``, ``tried``
        {corner: cross-validated RMS [N·m]} (``"0"`` without a low pass), ``kept``,
        ``why``, ``method``.
    """
    from ..states.sensors import SENSOR_ORDER
    from .delay import _input_columns, _scaled_rows, cv_parts, cv_rms, run_folds
    from .merit import _lowpass_grid, _pieces, least_squares_columns

    rec: dict[str, Any] = {"method": (
        "least squares of the textbook model (regressor + Coulomb, viscous, offset; the "
        "inputs' inertias, a PFVA joint's couplings) on the training part, its columns "
        f"low-passed at {', '.join(f'{f:g}' for f in FACTORS)} times the corner the torques' "
        "spectrum shows, kept when its blocked cross-validated error is "
        f"{100 * MIN_GAIN:g} % below the error without one; the corner where that error is "
        "lowest with Stribeck shapes (breakaway ≥ 0) added")}
    corners = list(((run.meta.get("noise") or {}).get("low_passed_hz") or {}).values())
    band = float((run.meta.get("torque_filter") or {}).get("cutoff_hz") or 0.0)
    if not corners or not band:
        rec.update(kept=False, why="not searched: the torques do not look low-passed")
        return 0.0, rec
    f0 = float(np.median(corners))
    rec["spectrum_corner_hz"] = f0
    cands = [f0 * k for k in FACTORS if f0 * k < MAX_BAND_FRACTION * band]
    if not cands:
        rec.update(kept=False, why=f"not searched: the torques look low-passed at {f0:.3g} Hz, "
                                   f"not below the band's {band:g} Hz")
        return 0.0, rec
    X = least_squares_columns(robot, run)[0] if columns is None else columns
    X = np.concatenate([X, _input_columns(robot, run)], axis=2)
    p0 = X.shape[2]   # the textbook model's columns, then the Stribeck shapes
    X = np.concatenate([X, _stribeck_shapes(run)], axis=2)
    N, m, p = X.shape
    train, y, t_grid, folds = run_folds(run, m)
    if not folds:
        rec.update(kept=False, why="not searched: no folds to cross-validate on")
        return 0.0, rec
    pieces = _pieces(t_grid)

    def cv(Xc: np.ndarray) -> float:
        A = _scaled_rows(Xc, train)
        return cv_rms(A, A.T @ A, cv_parts(A, folds), y, train)

    def cv_shaped(Xc: np.ndarray) -> float:   # the shapes' coefficients kept ≥ 0
        A = _scaled_rows(Xc, train)
        return cv_rms(A, A.T @ A, cv_parts(A, folds), y, train,
                      nonneg=np.arange(p0, Xc.shape[2]))

    def low(f: float) -> np.ndarray:   # the columns low-passed at f [Hz] along the grid
        return _lowpass_grid(X.reshape(N, m * p), pieces, f, t_grid,
                             order=SENSOR_ORDER).reshape(N, m, p)

    # whether there is a low pass: the textbook model's error with and without one; where
    # its corner is: with the Stribeck shapes too (:data:`STRIBECK_SHAPES`: they would also
    # take some of what a low pass does to a Coulomb friction's switch, so they do not judge
    # whether there is one)
    tried, shaped = {"0": cv(X[:, :, :p0])}, {}
    for f in cands:
        Xf = low(f)
        tried[f"{f:.4g}"], shaped[f"{f:.4g}"] = cv(Xf[:, :, :p0]), cv_shaped(Xf)
    c0, c1 = tried["0"], min(tried[f"{f:.4g}"] for f in cands)
    rec["tried"], rec["tried_with_stribeck_shapes"] = tried, shaped
    if not c1 <= (1.0 - MIN_GAIN) * c0:
        f = min(cands, key=lambda f: tried[f"{f:.4g}"])
        rec.update(kept=False, why=(f"low-passed at {f:.3g} Hz the textbook model predicts "
                                    f"the training part {100 * (1 - c1 / c0):.2g} % better, "
                                    f"less than {100 * MIN_GAIN:g} %"))
        return 0.0, rec
    best = min(cands, key=lambda f: shaped[f"{f:.4g}"])
    # the corner refined between the grid's neighbours of the best (in log frequency)
    i = cands.index(best)
    lo, hi = cands[max(i - 1, 0)], cands[min(i + 1, len(cands) - 1)]
    if i == 0:   # (the grid's lowest: the bracket reaches one step below it)
        lo = best * FACTORS[0] / FACTORS[1]
    if hi > lo:
        from scipy.optimize import minimize_scalar

        got = minimize_scalar(lambda lf: cv_shaped(low(float(np.exp(lf)))),
                              bounds=(np.log(lo), np.log(hi)), method="bounded",
                              options={"xatol": REFINE_TOL})
        f = float(np.exp(got.x))
        shaped[f"{f:.4g}"] = float(got.fun)
        if got.fun < shaped[f"{best:.4g}"]:
            best = f
    rec.update(kept=True, corner_hz=float(best), why=(
        f"low-passed the textbook model predicts the training part {100 * (1 - c1 / c0):.2g} "
        f"% better (cross-validated); the corner, {best:.3g} Hz, is where it predicts best "
        "with Stribeck shapes added"))
    return float(best), rec
