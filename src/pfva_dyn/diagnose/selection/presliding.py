"""The presliding of a log's Coulomb frictions: found on the merit run, before the ladder.

A real gear's friction does not reverse the instant its velocity does. Its contacts deflect
elastically first, and the friction moves from one level to the other over the first few
*presliding displacements* x_s of travel after a reversal (Dahl's model,
:func:`~pfva_dyn.model.effects.presliding_switch`; harmonic drives: milliradians). A model
whose Coulomb friction switches with the velocity's sign then predicts a step where the
torque ramps, at every reversal, on every joint.

What it does: the textbook model (:func:`~.merit.least_squares_columns` and the inputs' own
columns of :func:`~.delay.torque_delay`) is fitted on the training part with each channel's
Coulomb column switching with presliding instead of the sign, x_s = v₉₉ τ with v₉₉ the
input's 99 % speed and τ a time of :data:`TIMES` (one τ for every channel), by blocked
cross-validation on the run's fitting grid; the best is refined between its neighbours and
kept when :data:`MIN_GAIN` below the error with the sign. Then each channel in turn takes the
sign or the shared x_s times 1/2, 1 or 2, whichever cross-validates best. The held-out part
is never looked at. Where kept, the run's Coulomb frictions switch with it in the fit and in
the saved model (``Coulomb.presliding``); the classic least squares beside the figure of
merit keeps the sign.

On the real Panda log (Gaz et al. 2019) x_s came out 1.2–5.1 mrad on every joint and the
textbook model's figure of merit fell from 0.124 to 0.112 N·m (joint 7: 0.053 to 0.024).
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: The times τ [s] tried: x_s = v₉₉ τ of each input (v₉₉ its 99 % speed), so that the grid
#: is in the input's own units (a motor-side angle moves the reduction times faster). A
#: friction turns over within milliseconds of travel at speed (the real Panda: 1.5 ms);
#: longer turns stand in for other things (on clean UR5 runs stored through a causal 3 Hz
#: or a zero-phase 2 Hz low pass, τ of 15–30 ms cross-validated 3 % better).
TIMES = (0.5e-3, 1e-3, 2e-3, 4e-3, 8e-3)

#: The fraction by which the cross-validated error of the textbook model must fall with
#: presliding for it to be kept.
MIN_GAIN = 0.03

#: Tolerance of the shared time's refinement, in log time.
REFINE_TOL = 0.05

#: Factors of the shared displacement each channel may take instead (or the sign).
CHANNEL_FACTORS = (0.5, 1.0, 2.0)


def _switch_columns(run: Any, xs: np.ndarray) -> np.ndarray:
    """(N, m_c) the channels' presliding Coulomb columns 2u − 1 (x_s ``xs`` (m_c,) [rad] of
    their inputs) filtered like the torques on the run's fitting grid."""
    from ...model.effects import presliding_switch
    from ..long.chunks import grid_columns
    from ..states.sampling import sample_states

    cm = run.cmap
    phi = np.asarray(sample_states(run)[0])[:, cm.index]
    W = np.column_stack([2.0 * presliding_switch(phi[:, k], float(xs[k])) - 1.0
                         for k in range(phi.shape[1])])
    return np.asarray(grid_columns(run, lambda a, b: W[a:b], width=W.shape[1]))


def resolved_displacements(run: Any, dphi: np.ndarray, ddphi: np.ndarray) -> np.ndarray:
    """(m_c,) the smallest presliding displacement [rad] the run's torques resolve on each
    channel's input: after a reversal at the acceleration a the friction turns over
    x_s in about √(2 x_s / |a|); shorter than 1 / (2π f) the turn is smeared by the band f
    the torques carry (the merit band, or the corner they look low-passed at: a lab's causal
    3 Hz low pass made a switch at the sign look like one over 0.25–0.7 mrad on a UR5), so
    x_s ≥ |a| / (2 (2π f)²), ``a`` the median |acceleration| at the input's reversals
    (``dphi``, ``ddphi`` (T, m_c) at the sample times)."""
    f = float((run.meta.get("torque_filter") or {}).get("cutoff_hz") or np.inf)
    corners = [float((run.meta.get("sensor_lowpass") or {}).get("corner_hz") or np.inf)]
    corners += [float(c) for c in ((run.meta.get("noise") or {}).get("low_passed_hz")
                                   or {}).values()]
    f = min([f] + corners)
    if not np.isfinite(f) or f <= 0:
        return np.zeros(dphi.shape[1])
    from ..library.parts import reversal_accels

    a = np.array([np.median(reversal_accels(dphi[:, k], ddphi[:, k]))
                  for k in range(dphi.shape[1])])
    return a / (2.0 * (2.0 * np.pi * f) ** 2)


def coulomb_cv(X: np.ndarray, cc: np.ndarray, train: np.ndarray, y: np.ndarray,
               folds: list[Any]) -> Any:
    """``cv(Z)``: the blocked cross-validated RMS [N·m] of the textbook columns ``X``
    (N, m_c, p) with channel k's column ``cc[k]`` (non-zero on channel k only: its Coulomb
    column) replaced by ``Z[:, k]`` — :func:`~.delay.cv_rms` of those columns
    (:func:`~.delay._scaled_rows`, the folds ``folds`` of :func:`~.delay.cv_folds`), the
    Gram of the other columns formed once: per ``Z`` only its m columns' products are new
    (each on one channel's rows), not the whole normal matrix of every fold."""
    from .delay import _solve

    N, m, p = X.shape
    fixed = np.setdiff1d(np.arange(p), cc)
    F = X[train][:, :, fixed]                      # (n, m, p_F)
    sF = np.linalg.norm(F.reshape(-1, fixed.size), axis=0)
    sF[sF == 0] = 1.0
    F = F / sF
    yt = np.asarray(y, float)[train]               # (n, m)
    FF, Fy = np.einsum("icp,icq->pq", F, F), np.einsum("icp,ic->p", F, yt)
    # each fold: its training positions, and its part of the fixed Gram
    parts = []
    for _, rows in folds:
        pos = np.unique(np.asarray(rows) // m)
        Ff = F[pos]
        parts.append((pos, Ff, np.einsum("icp,icq->pq", Ff, Ff),
                      np.einsum("icp,ic->p", Ff, yt[pos])))
    order = np.concatenate([fixed, cc])
    back = np.argsort(order)                       # the columns' original order
    kF = fixed.size

    def cv(Z: np.ndarray) -> float:
        zt = np.asarray(Z, float)[train]           # (n, m): column k on channel k
        sz = np.linalg.norm(zt, axis=0)
        sz[sz == 0] = 1.0
        zt = zt / sz
        FZ = np.einsum("ikp,ik->pk", F, zt)
        ZZ, Zy = np.sum(zt * zt, axis=0), np.sum(zt * yt, axis=0)
        err, cnt = 0.0, 0
        for pos, Ff, FFf, Fyf in parts:
            zf = zt[pos]
            FZf = np.einsum("ikp,ik->pk", Ff, zf)
            G = np.zeros((p, p))
            G[:kF, :kF] = FF - FFf
            G[:kF, kF:] = FZ - FZf
            G[kF:, :kF] = G[:kF, kF:].T
            G[kF:, kF:] = np.diag(ZZ - np.sum(zf * zf, axis=0))
            b = np.concatenate([Fy - Fyf, Zy - np.sum(zf * yt[pos], axis=0)])
            th = _solve(G[np.ix_(back, back)], b[back])[order]
            r = yt[pos] - np.einsum("icp,p->ic", Ff, th[:kF]) - zf * th[kF:]
            err += float(np.sum(r * r))
            cnt += r.size
        return float(np.sqrt(err / max(cnt, 1)))

    return cv


def presliding_columns(run: Any, columns: np.ndarray, presliding: dict[str, float]
                       ) -> np.ndarray:
    """The textbook columns ``columns`` (:func:`~.merit.least_squares_columns` of ``run``)
    with the Coulomb column of each channel in ``presliding`` {channel: x_s [rad]}
    switching with its presliding (a copy; ``columns`` itself where there is none): what
    the log's other properties (the torques' delay, a low pass) are looked for with."""
    if not presliding:
        return columns
    cm = run.cmap
    m = len(cm.channels)
    n10 = columns.shape[2] - 3 * m
    xs = np.array([float(presliding.get(ch, 0.0)) for ch in cm.channels])
    on = np.flatnonzero(xs > 0)
    Z = _switch_columns(run, np.where(xs > 0, xs, 1.0))
    out = columns.copy()
    out[:, on, n10 + 3 * on] = Z[:, on]
    return out


def friction_presliding(robot: Any, run: Any, columns: np.ndarray | None = None
                        ) -> tuple[dict[str, float], dict[str, Any]]:
    """The presliding displacement [rad] of each channel's Coulomb friction, or none.

    Parameters
    ----------
    robot : PFVARobot
        The robot the run was prepared with.
    run : PreparedRun
        The merit run (:func:`~.merit.merit_run`), with the log's delay and low pass.
    columns : (N, m_c, p) array, optional
        :func:`~.merit.least_squares_columns` of the run, when already computed.

    Returns
    -------
    (presliding, record)
        ``presliding`` {channel: x_s [rad]} (empty: none kept), for
        :func:`~.states.prepare` (``presliding=``); ``record``: ``tried`` {τ [s]:
        cross-validated RMS [N·m]} (``"0"``: the sign), ``time_s`` (τ kept), ``kept``,
        ``why``, ``method``, ``displacement_rad`` (the channels').
    """
    from ..states.sampling import sample_states
    from .delay import _input_columns, run_folds
    from .merit import least_squares_columns

    rec: dict[str, Any] = {"method": (
        "least squares of the textbook model (regressor + Coulomb, viscous, offset; the "
        "inputs' inertias, a PFVA joint's couplings) on the training part, each Coulomb "
        "friction reversing over a presliding displacement (Dahl) of its input's 99 % speed "
        f"times {', '.join(f'{1e3 * t:g}' for t in TIMES)} ms, kept when its blocked "
        f"cross-validated error is {100 * MIN_GAIN:g} % below the error with the sign; then "
        "per channel the sign or 1/2, 1 or 2 times it, whichever predicts best")}
    cm = run.cmap
    m = len(cm.channels)
    X = least_squares_columns(robot, run)[0] if columns is None else columns
    n10 = X.shape[2] - 3 * m   # (the regressor's columns, then Coulomb, viscous, offset)
    X = np.concatenate([X, _input_columns(robot, run)], axis=2)
    train, y, _, folds = run_folds(run, m)
    if not folds:
        rec.update(kept=False, why="not searched: no folds to cross-validate on")
        return {}, rec
    _, dphi, ddphi = (np.asarray(x)[:, cm.index] for x in sample_states(run))
    v99 = np.quantile(np.abs(dphi), 0.99, axis=0)
    lowest = resolved_displacements(run, dphi, ddphi)
    rec["resolved_rad"] = dict(zip(cm.channels, lowest.tolist()))
    moving = v99 > 0
    if not moving.any():
        rec.update(kept=False, why="not searched: no input moves")
        return {}, rec

    def usable(xs: np.ndarray) -> np.ndarray:   # moving, and resolved by the torques' band
        return moving & (xs >= lowest)
    hard = X[:, np.arange(m), n10 + 3 * np.arange(m)].copy()   # (N, m) the signs' columns

    cv = coulomb_cv(X, n10 + 3 * np.arange(m), train, y, folds)

    cache: dict[float, np.ndarray] = {}

    def cols(tau: float) -> np.ndarray:   # every usable channel at x_s = v99 tau
        key = round(float(np.log(tau)), 6)
        if key not in cache:
            on = usable(v99 * tau)
            Z = _switch_columns(run, np.where(on, v99 * tau, 1.0)) if on.any() else hard
            cache[key] = np.where(on, Z, hard)
        return cache[key]

    c0 = cv(hard)
    tried = {"0": c0}
    if not (np.isfinite(c0) and c0 > 0):
        rec.update(kept=False, tried=tried, why="not searched: the textbook model leaves no "
                   "cross-validated error (constant torques)")
        return {}, rec
    for tau in TIMES:
        tried[f"{tau:.4g}"] = cv(cols(tau))
    best = min(TIMES, key=lambda t: tried[f"{t:.4g}"])
    i = TIMES.index(best)
    lo, hi = TIMES[max(i - 1, 0)], TIMES[min(i + 1, len(TIMES) - 1)]
    from scipy.optimize import minimize_scalar

    got = minimize_scalar(lambda lt: cv(cols(float(np.exp(lt)))),
                          bounds=(np.log(lo), np.log(hi)), method="bounded",
                          options={"xatol": REFINE_TOL})
    if got.fun < tried[f"{best:.4g}"]:
        best = float(np.exp(got.x))
        tried[f"{best:.4g}"] = float(got.fun)
    rec["tried"] = tried
    c1 = tried[f"{best:.4g}"]
    if not c1 <= (1.0 - MIN_GAIN) * c0:
        rec.update(kept=False, why=(
            f"with presliding over {1e3 * best:.3g} ms of each input's 99 % speed the textbook "
            f"model predicts the training part {100 * (1 - c1 / c0):.2g} % better, less than "
            f"{100 * MIN_GAIN:g} %"))
        return {}, rec
    # each channel: the sign, or the shared time halved, kept or doubled
    Z = cols(best).copy()
    factor = np.ones(m)
    cur = c1
    factor[~usable(v99 * best)] = 0.0
    for k in np.flatnonzero(moving):
        for f in (0.0,) + tuple(x for x in CHANNEL_FACTORS if x != 1.0):
            if f and not usable(v99 * best * f)[k]:
                continue
            Zk = Z.copy()
            Zk[:, k] = hard[:, k] if f == 0.0 else cols(best * f)[:, k]
            e = cv(Zk)
            if e < cur:
                cur, factor[k], Z = e, f, Zk
    xs = {ch: float(v99[k] * best * factor[k]) for k, ch in enumerate(cm.channels)
          if moving[k] and factor[k] > 0}
    rec.update(kept=bool(xs), time_s=float(best), displacement_rad=xs,
               channel_factors=dict(zip(cm.channels, factor.tolist())),
               why=(f"with presliding the textbook model predicts the training part "
                    f"{100 * (1 - cur / c0):.2g} % better (cross-validated)"))
    return xs, rec
