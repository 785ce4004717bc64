"""The delay of a log's torque channels behind its angle channels, found by least squares.

A logger that stamps the torques later than the angles (a torque sensor's own filter, a
current loop, a causal low pass the lab applied before storing) shifts every torque against
the motion that causes it. A rigid-body model cannot hold that: its prediction is in step with
the angles, so the fit bends other effects to follow (a Coulomb friction comes out viscous,
inertias move). The delay is a property of the log, like the lag of its logged velocities
(:mod:`~.states.velocities`): it is found on the run, removed from the torques before the fit
(:func:`~.states.prepare` ``torque_delay``) and said, not saved in the model.

How: the textbook model (:func:`~.merit.least_squares_columns`: the joint torque regressor
plus Coulomb, viscous and offset per channel, each input's inertia, and on a PFVA joint the
viscous and inertial coupling of its two inputs; it needs no fit of the diagnosis) is fitted to
the torques advanced by d, τ(t + d), one d for every channel of the run, by Gauss-Newton on d
(the torques' rate of change is the derivative in d) with the linear parameters solved
exactly at each step (variable projection). The delay is kept when it predicts the training
part better by cross-validation (:data:`MIN_GAIN`, the blocked folds of the cutoff's choice)
and is at least :data:`MIN_DELAY_S`; the held-out part is never looked at. A run with fewer
than :data:`MIN_SAMPLES_PER_COLUMN` independent training samples per column of that model is
not searched (its cross-validated error is too loose to tell a delay from noise).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..long.chunks import segments_of

#: The shortest delay [s] kept: below it a log's channels count as in step (an unmodelled
#: friction can look like a millisecond of delay to the textbook model).
MIN_DELAY_S = 2e-3

#: The largest delay [s] searched (a causal second-order low pass at 2 Hz delays by 110 ms).
MAX_DELAY_S = 0.25

#: The fraction by which the cross-validated error of the textbook model must fall with the
#: torques realigned for the delay to be kept.
MIN_GAIN = 0.03

#: The fewest independent training samples (2 × band × training duration, per channel) per
#: column of the textbook model for the search to run: on fewer (a clean 6 s run of the
#: all-PFVA Panda, 180 columns, has 6.5) its cross-validated error moves by 5-30 % with
#: any small change, and half such clean runs looked delayed.
MIN_SAMPLES_PER_COLUMN = 10.0

#: Gauss-Newton steps on the delay.
ITERATIONS = 8


def _shifted(run: Any, x: np.ndarray, d: float) -> np.ndarray:
    """``x(t + d)`` (T, m) of a full-rate array of the run, by linear interpolation within each
    segment (a joined run's runs are not mixed), at the ends held at the end values."""
    t = np.asarray(run.t, float)
    out = np.empty_like(x)
    for a, b, _, _ in segments_of(run):
        ts = t[a:b]
        for k in range(x.shape[1]):
            out[a:b, k] = np.interp(ts + d, ts, x[a:b, k])
    return out


def _rate(run: Any, x: np.ndarray) -> np.ndarray:
    """dx/dt (T, m) of a full-rate array, segment by segment."""
    t = np.asarray(run.t, float)
    out = np.empty_like(x)
    for a, b, _, _ in segments_of(run):
        out[a:b] = np.gradient(x[a:b], t[a:b], axis=0)
    return out


def _input_columns(robot: Any, run: Any) -> np.ndarray:
    """(N, m_c, q) columns of the inputs' own dynamics, filtered like the torques: each
    channel's input acceleration (a rotor's inertia), and on a PFVA joint the other input's
    velocity and acceleration on each one's channel (the viscous coupling and the gear's
    inertia between them). The textbook model lacks them; without them a PFVA arm's inputs,
    or a clean PFVA run itself, look like a delay of milliseconds to tens of ms to it."""
    cm, tr = run.cmap, robot.transmission
    N, m = np.asarray(run.fit_index).size, len(cm.channels)
    own = [(k, cm.index[k], "dd") for k in range(m)]
    pairs = []
    for j in tr.pfva_joints:
        if j in cm.kinematic:
            continue
        kv, kf = cm.channel_of(j, "va"), cm.channel_of(j, "fa")
        for k, i in ((kv, cm.index[kf]), (kf, cm.index[kv])):
            pairs += [(k, i, "d"), (k, i, "dd")]
    cols = own + pairs
    out = np.zeros((N, m, len(cols)))
    for kind, arr in (("d", run.dphi), ("dd", run.ddphi)):
        sel = [c for c, col in enumerate(cols) if col[2] == kind]
        if not sel:
            continue
        v = run.on_grid(np.asarray(arr)[:, [cols[c][1] for c in sel]])
        for n_, c in enumerate(sel):
            k = cols[c][0]
            out[:, k, c] = v[:, n_] * cm.torque_scale[k]
    return out


def _solve(G: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The minimum-norm solution of the normal equations G x = b (G symmetric, positive
    semi-definite, of scaled columns): directions whose singular value is below
    :data:`~.merit.CV_RCOND` of the largest are left out, as in the cutoff's cross-validation
    (the link parameters the motion does not identify, and combinations the other folds
    barely excite, which would be extrapolated into the block judged)."""
    from .merit import CV_RCOND

    w, V = np.linalg.eigh(G)
    keep = w > CV_RCOND**2 * max(float(w[-1]), 1e-300)
    return V[:, keep] @ ((V[:, keep].T @ b) / w[keep])


def _scaled_rows(X: np.ndarray, train: np.ndarray) -> np.ndarray:
    """The training rows of columns ``X`` (N, m_c, p) stacked, (n_train m_c, p), each column
    scaled to unit norm (the solves' cut is relative)."""
    A = X[train].reshape(-1, X.shape[2])
    scale = np.linalg.norm(A, axis=0)
    scale[scale == 0] = 1.0
    return A / scale


def cv_folds(train: np.ndarray, t_grid: np.ndarray, m: int) -> list[tuple[np.ndarray, ...]]:
    """The blocked folds of the cutoff's choice (:func:`~.merit._folds`): each fold's
    fitting-grid samples and its rows in :func:`_scaled_rows` (``m`` channels a sample)."""
    from .merit import _folds, _pieces

    rows = {int(i): k for k, i in enumerate(train)}   # grid sample → its row block
    out = []
    for f in (np.concatenate(f) for f in _folds(train, _pieces(t_grid))):
        out.append((f, np.concatenate([np.arange(rows[int(i)] * m, rows[int(i)] * m + m)
                                       for i in f])))
    return out


def run_folds(run: Any, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[Any]]:
    """(training samples, torques (N, m_c) and times of the fitting grid, :func:`cv_folds`)
    of a prepared run with ``m`` channels: what a search by blocked cross-validation of the
    textbook model on its training part starts from."""
    train = np.flatnonzero(np.asarray(run.train, bool))
    t_grid = np.asarray(run.t, float)[np.asarray(run.fit_index)]
    return train, np.asarray(run.tau_fit, float), t_grid, cv_folds(train, t_grid, m)


def cv_parts(A: np.ndarray, folds: list[tuple[np.ndarray, ...]]) -> list[tuple[np.ndarray, ...]]:
    """Each fold of :func:`cv_folds` with its rows of ``A`` and their Gram."""
    return [(f, A[r], A[r].T @ A[r]) for f, r in folds]


#: Passes of a fold's fit with coefficients kept ≥ 0 (:func:`cv_rms` ``nonneg``).
NONNEG_PASSES = 6


def _solve_nonneg(G: np.ndarray, b: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """:func:`_solve` with the coefficients ``pos`` kept ≥ 0: those that come out negative
    are left out and the rest fitted again, at most :data:`NONNEG_PASSES` times."""
    free = np.ones(b.size, bool)
    th = np.zeros(b.size)
    for _ in range(NONNEG_PASSES):
        th[:] = 0.0
        th[free] = _solve(G[np.ix_(free, free)], b[free])
        neg = pos[th[pos] < 0]
        if not neg.size:
            break
        free[neg] = False
    th[pos] = np.maximum(th[pos], 0.0)
    return th


def cv_rms(A: np.ndarray, AtA: np.ndarray, parts: list[tuple[np.ndarray, ...]], y: np.ndarray,
           train: np.ndarray, nonneg: np.ndarray | None = None) -> float:
    """The blocked cross-validated RMS [N·m] of least squares of the rows ``A`` (Gram
    ``AtA``) on the torques ``y`` (N, m_c) of the fitting grid: each fold of ``parts``
    (:func:`cv_parts`) predicted from the others' fit (:func:`_solve`; with the
    coefficients of columns ``nonneg`` kept ≥ 0, :func:`_solve_nonneg`)."""
    Aty = A.T @ y[train].reshape(-1)
    err, cnt = 0.0, 0
    for f, Af, Gf in parts:
        yf = y[f].reshape(-1)
        G, b = AtA - Gf, Aty - Af.T @ yf
        r = yf - Af @ (_solve(G, b) if nonneg is None else _solve_nonneg(G, b, nonneg))
        err += float(r @ r)
        cnt += r.size
    return float(np.sqrt(err / max(cnt, 1)))


def torque_delay(robot: Any, run: Any, columns: np.ndarray | None = None) -> tuple[float, dict]:
    """The delay [s] of the run's torques behind its angles, or 0 when none is found.

    Parameters
    ----------
    robot : PFVARobot
        The robot the run was prepared with (kinematics and transmission; its link
        parameters are not used).
    run : PreparedRun
        A run prepared with its torques filtered (the merit run,
        :func:`~.merit.merit_run`), not yet realigned.
    columns : (N, m_c, p) array, optional
        :func:`~.merit.least_squares_columns` of the run, when already computed.

    Returns
    -------
    (delay, record)
        ``delay`` [s], > 0 when the torques trail the angles (0 when not kept); ``record``
        says what was found: ``estimate_s`` (the search's end, kept or not), ``kept``,
        ``cv_rms`` of the textbook model at 0 and at the estimate [N·m], ``why``.
    """
    from .merit import least_squares_columns

    X = least_squares_columns(robot, run)[0] if columns is None else columns
    X = np.concatenate([X, _input_columns(robot, run)], axis=2)
    tau = np.asarray(run.tau, float)
    if tau.ndim != 2 or tau.shape[1] == 0:
        return 0.0, {"kept": False, "why": "no torque channel"}
    fi = np.asarray(run.fit_index)
    train = np.flatnonzero(np.asarray(run.train, bool))
    N, m, p = X.shape
    t_grid = np.asarray(run.t, float)[fi]
    band = float((run.meta.get("torque_filter") or {}).get("cutoff_hz") or 0.0)
    dt_grid = float(np.median(np.diff(t_grid))) if t_grid.size > 1 else 0.0
    per = 2.0 * band * train.size * dt_grid * m / max(p, 1)
    if per < MIN_SAMPLES_PER_COLUMN:
        return 0.0, {"kept": False, "estimate_s": 0.0, "why": (
            f"not searched: {per:.3g} independent training samples per column of the "
            f"textbook model, fewer than {MIN_SAMPLES_PER_COLUMN:g} (a longer run)")}
    rate = _rate(run, tau)
    A = _scaled_rows(X, train)
    AtA = A.T @ A   # the normal equations, formed once: every solve below is (p + 1)²

    def targets(d: float) -> tuple[np.ndarray, np.ndarray]:
        y = _shifted(run, tau, d)[fi] if d else tau[fi]
        g = _shifted(run, rate, d)[fi] if d else rate[fi]
        return y, g

    d = 0.0
    for _ in range(ITERATIONS):
        y, g = targets(d)
        yt, gt = y[train].reshape(-1), g[train].reshape(-1)
        gs = float(np.linalg.norm(gt)) or 1.0
        gt = gt / gs   # (scaled like the columns: the solve's cut is relative)
        B = np.empty((p + 1, p + 1))
        B[:p, :p], B[:p, p] = AtA, A.T @ gt
        B[p, :p], B[p, p] = B[:p, p], gt @ gt
        sol = _solve(B, np.append(A.T @ yt, gt @ yt))
        # y(t + d) ≈ Xθ − δ ẏ: advancing the torques by d + δ (δ = −the rate's coefficient)
        step = -float(sol[-1]) / gs
        d = float(np.clip(d + step, -MAX_DELAY_S, MAX_DELAY_S))
        if abs(step) < 1e-6:
            break

    folds = cv_folds(train, t_grid, m)
    parts = cv_parts(A, folds)   # (the columns stay: each fold's rows and Gram once)

    def cv(dd: float) -> float:
        y = targets(dd)[0]
        return cv_rms(A, AtA, parts, y, train)

    rec: dict[str, Any] = {"estimate_s": d, "method": (
        "Gauss-Newton on one delay of every torque channel, least squares of the textbook "
        "model (regressor + Coulomb, viscous, offset; the inputs' inertias, a PFVA joint's "
        "couplings) on the training part; kept when it is at least "
        f"{MIN_DELAY_S * 1e3:g} ms and its blocked cross-validated error falls by "
        f"{100 * MIN_GAIN:g} % or more")}
    if abs(d) < MIN_DELAY_S or not folds:
        rec.update(kept=False, why=f"below {MIN_DELAY_S * 1e3:g} ms" if folds else "no folds")
        return 0.0, rec
    c0, c1 = cv(0.0), cv(d)
    rec["cv_rms"] = {"0": c0, "estimate": c1}
    if not c1 <= (1.0 - MIN_GAIN) * c0:
        rec.update(kept=False, why=(f"realigned, the textbook model predicts the training part "
                                    f"{100 * (1 - c1 / c0):.2g} % better, less than "
                                    f"{100 * MIN_GAIN:g} %"))
        return 0.0, rec
    rec.update(kept=True, why=(f"realigned, the textbook model predicts the training part "
                               f"{100 * (1 - c1 / c0):.2g} % better (cross-validated)"))
    return d, rec
