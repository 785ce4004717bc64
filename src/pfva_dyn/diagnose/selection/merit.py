"""One figure of merit for every run, cutoff and tool, and the textbook answer beside it.

The error a diagnosis reports in its own band depends on the cutoff it chose: the same model
judged at 1.5 Hz and at 10 Hz gives two numbers a user cannot compare. The *figure of merit*
judges a model in one stated band instead, the same for every run and cutoff:

1. the run is prepared again with the zero-phase Butterworth low pass at
   :data:`MERIT_BAND_HZ` (:func:`merit_band`: lower only where the sampling rate cannot carry
   it), derivatives and torques alike, with the same held-out part or validation run;
2. the model's torques, predicted from those states (:meth:`~.library.ModelSpec.predict`, the
   saved model's prediction) and filtered like the torques, are compared with the measured
   torques on the held-out part: the RMS over all channels and samples [N·m] is the figure.

This is what ``pfva diagnose --transmissions saved.toml --ladder 0 --cutoff 10`` reports for
a saved model on the held-out part, so a saved model is judged by the number the fit showed.

Beside it, :func:`least_squares` gives the classic answer: ordinary least squares on the same
training part of the same prepared run, with Pinocchio's joint torque regressor (reflected
onto the channels by the transmission) plus Coulomb, viscous and offset terms per channel,
judged on the same held-out part. A user sees what the ladder adds over the textbook method.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from ...model import PFVARobot
from ..library.modelspec import ModelSpec
from ..states.preparation import PreparedRun, prepare
from .residuals import metrics

#: The band of the figure of merit [Hz]: low-pass cutoff of the states and torques it is
#: judged on (a robot arm's rigid-body dynamics lives well below it; sensor noise and
#: structural resonances mostly above).
MERIT_BAND_HZ = 10.0

#: The highest merit band as a fraction of the sampling rate (below Nyquist, with room for
#: the filter's roll-off).
MAX_BAND_FRACTION = 0.2


def merit_band(dt: float) -> float:
    """The band [Hz] of the figure of merit for a run sampled every ``dt`` [s]:
    :data:`MERIT_BAND_HZ`, or :data:`MAX_BAND_FRACTION` of the sampling rate when that is
    lower (a 20 Hz log: 4 Hz)."""
    return float(min(MERIT_BAND_HZ, MAX_BAND_FRACTION / float(dt)))


def _median_step(measurement: Any) -> float:
    m = measurement[0] if isinstance(measurement, (list, tuple)) else measurement
    t = np.asarray(m.t, float)
    d = np.diff(t)
    d = d[d > 0]
    return float(np.median(d)) if d.size else 1.0


def merit_run(measurement: Any, robot: PFVARobot, **prepare_args: Any) -> PreparedRun:
    """The run prepared in the band of the figure of merit.

    Parameters
    ----------
    measurement : Measurement or sequence of Measurement
        The run(s), as given to :func:`~.states.prepare`.
    robot : PFVARobot
        The robot whose channels are judged (the model's, for a saved model).
    **prepare_args
        Passed to :func:`~.states.prepare` (``held_out``, ``validation``, ``kinematic``,
        ``degrees_ok``, ...), all but ``cutoff_hz`` and ``method`` (the merit band's
        Butterworth filter).

    Returns
    -------
    PreparedRun
        ``meta["torque_filter"]`` records the band.
    """
    for k in ("cutoff_hz", "method", "filter_torque", "fit_dt", "edge"):
        if k in prepare_args:
            raise TypeError(f"merit_run: {k} is fixed by the figure of merit")
    band = merit_band(_median_step(measurement))
    return prepare(measurement, robot, cutoff_hz=band, **prepare_args)


def _judged(run: PreparedRun, pred: np.ndarray) -> dict[str, Any]:
    """Metrics of predictions ``pred`` (N, m_c) on the fitting grid, filtered like the
    torques."""
    y = np.asarray(run.tau_fit, float)
    c = {part: metrics(y[sel], pred[sel], run.channels)
         for part, sel in (("train", run.train), ("held_out", run.held))}
    out = {
        "band_hz": float(run.meta["torque_filter"]["cutoff_hz"]),
        "rms_total": c["held_out"]["rms_total"],
        "rms": c["held_out"]["rms"],
        "train_rms_total": c["train"]["rms_total"],
        "samples": int(np.count_nonzero(run.held)),
    }
    return out


def figure_of_merit(model: ModelSpec | PFVARobot, run: PreparedRun) -> dict[str, Any]:
    """The held-out error of a model in the merit band.

    Parameters
    ----------
    model : ModelSpec or PFVARobot
        The model judged (a fitted model: ``Identifier.model_``).
    run : PreparedRun
        The run prepared by :func:`merit_run` with ``model``'s robot.

    Returns
    -------
    dict
        ``band_hz`` [Hz], ``rms_total`` [N·m] (held-out RMS over all channels and samples: the
        figure of merit), ``rms`` {channel: N·m}, ``train_rms_total`` [N·m] and ``samples``
        (held-out samples of the fitting grid).
    """
    spec = model if isinstance(model, ModelSpec) else ModelSpec(model)
    return _judged(run, run.on_grid(spec.predict(run)))


def held_out_merit(model: ModelSpec | PFVARobot, run: PreparedRun) -> float:
    """``figure_of_merit(model, run)["rms_total"]`` [N·m], the model predicted only where the
    held-out samples need it.

    The prediction is computed in windows around the held-out part
    (:func:`~.long.chunks.grid_columns` with ``select`` and ``around``): each window reaches
    :func:`~.long.chunks.overlap_samples` past the samples it gives, where the filter's
    impulse response has fallen below 1e-14 of its peak, so the figure is that of the
    whole run's prediction to rounding, at the cost of the held-out part (a third of the run
    for a 30 % held-out part) — what the ladder's every rung asks (:mod:`~.earned`).
    """
    from ..long.chunks import grid_columns
    from ..states.sampling import sample_states

    spec = model if isinstance(model, ModelSpec) else ModelSpec(model)
    held = np.flatnonzero(run.held)
    if held.size == 0:
        raise ValueError("held_out_merit: the run has no held-out samples")
    rob = spec.prediction_robot()
    phi, dphi, ddphi = sample_states(run)

    def fn(a: int, b: int) -> np.ndarray:
        from ...dynamics import inverse_dynamics

        return run.cmap.to_channels(inverse_dynamics(rob, phi[a:b], dphi[a:b], ddphi[a:b],
                                                     series=True))

    pred = grid_columns(run, fn, select=held, width=len(run.channels), around=True)
    y = np.asarray(run.tau_fit, float)[held]
    return float(np.sqrt(np.mean((y - pred) ** 2)))


def least_squares_columns(robot: PFVARobot, run: PreparedRun) -> tuple[np.ndarray, list[str]]:
    """The columns of the textbook fit, filtered like the torques, on the run's fitting grid.

    Pinocchio's joint torque regressor at the run's joint states (θ = G φ + offset, θ̇ = G φ̇,
    θ̈ = G φ̈), reflected onto the channels by the transmission (Gᵀ, in channel units), and
    per channel the Coulomb sign(φ̇), viscous φ̇ and constant offset terms of its input; in
    time chunks (:func:`~.long.chunks.grid_columns`), so a long run's regressor is never
    whole in memory.

    Returns
    -------
    X : (N, m_c, p) array
        Column ``k`` of channel ``c`` at fitting-grid sample ``i`` [channel units per
        parameter unit].
    names : list of p str
        ``"links:<joint>.<parameter index>"``, ``"<channel>.coulomb"``, ``".viscous"``,
        ``".offset"``.
    """
    from ..long.chunks import grid_columns
    from ..states.sampling import sample_states

    cm, tr = run.cmap, robot.transmission
    phi, dphi, ddphi = sample_states(run)
    Gt = tr.G.T
    G = tr.G[:, cm.index] * cm.torque_scale  # (n, m_c): joint torque → channel torque
    model, data = robot.model, robot.data
    n, m = robot.n, len(cm.channels)
    reg = pin.computeJointTorqueRegressor
    # the regressor's structurally non-zero entries (joint row, parameter), from random states:
    # only those are filtered; the channels are their constant map Gᵀ, applied on the grid
    rng = np.random.default_rng(0)
    nz = np.zeros((n, 10 * n), bool)
    for _ in range(8):
        nz |= reg(model, data, rng.uniform(-3, 3, n), rng.normal(size=n), rng.normal(size=n)) != 0
    rows, cols = np.nonzero(nz)
    flat = rows * (10 * n) + cols
    k = flat.size

    def columns(a: int, b: int) -> np.ndarray:
        th = np.asarray(phi[a:b]) @ Gt + tr.offset
        dth, ddth = np.asarray(dphi[a:b]) @ Gt, np.asarray(ddphi[a:b]) @ Gt
        out = np.empty((b - a, k + 2 * m))
        for i in range(b - a):
            out[i, :k] = reg(model, data, th[i], dth[i], ddth[i]).reshape(-1)[flat]
        v = np.asarray(dphi[a:b])[:, cm.index]
        out[:, k : k + m] = np.sign(v)
        out[:, k + m :] = v
        return out

    F = np.asarray(grid_columns(run, columns, width=k + 2 * m))
    N = F.shape[0]
    Y = np.zeros((N, n, 10 * n))
    Y[:, rows, cols] = F[:, :k]
    X = np.zeros((N, m, 10 * n + 3 * m))
    X[:, :, : 10 * n] = np.einsum("tip,ic->tcp", Y, G)
    for c in range(m):
        X[:, c, 10 * n + 3 * c] = F[:, k + c]
        X[:, c, 10 * n + 3 * c + 1] = F[:, k + m + c]
        X[:, c, 10 * n + 3 * c + 2] = 1.0
    names = [f"links:{robot.joint_names[j // 10]}.{j % 10}" for j in range(10 * n)]
    for ch in cm.channels:
        names += [f"{ch}.coulomb", f"{ch}.viscous", f"{ch}.offset"]
    return X, names


def least_squares(
    robot: PFVARobot, run: PreparedRun, *, columns: np.ndarray | None = None
) -> dict[str, Any]:
    """Ordinary least squares on the run's training part, judged like :func:`figure_of_merit`.

    The columns are :func:`least_squares_columns`; all channels and samples of the training
    part are stacked unweighted and solved by :func:`numpy.linalg.lstsq` (minimum norm over
    the unidentifiable combinations of link parameters).

    Parameters
    ----------
    robot : PFVARobot
        The robot the run was prepared with (its kinematics and transmission; its link
        parameters are not used).
    run : PreparedRun
        Prepared by :func:`merit_run`.
    columns : (N, m_c, p) array, optional
        :func:`least_squares_columns` of the run, when already computed.

    Returns
    -------
    dict
        As :func:`figure_of_merit`, plus ``parameters`` (the number of independent columns
        fitted) and ``method``.
    """
    X = least_squares_columns(robot, run)[0] if columns is None else columns
    y = np.asarray(run.tau_fit, float)
    tr = np.asarray(run.train, bool)
    A = X[tr].reshape(-1, X.shape[2])
    scale = np.linalg.norm(A, axis=0)
    scale[scale == 0] = 1.0
    theta, _, rank, _ = np.linalg.lstsq(A / scale, y[tr].reshape(-1), rcond=None)
    pred = np.einsum("ncp,p->nc", X, theta / scale)
    out = _judged(run, pred)
    out["parameters"] = int(rank)
    out["method"] = ("ordinary least squares: joint torque regressor + Coulomb, viscous and "
                     "offset per channel, on the training part")
    return out


# --------------------------------------------------------------------------------------------
# the cutoff chosen for prediction
# --------------------------------------------------------------------------------------------

#: Folds of the blocked cross-validation over the training part (contiguous in time).
CV_FOLDS = 5

#: Singular values of the (column-scaled) fold fits below this fraction of the largest are
#: cut: a combination the other folds barely excite must not be extrapolated into the
#: block judged.
CV_RCOND = 1e-3

#: Cutoffs within this fraction of the best cross-validated error count as equal; the
#: lowest of them is taken (fewer fitting samples, the same prediction), the highest where
#: the torques look low-passed before they were stored (:func:`choose_cutoff`).
CV_TIE = 0.02

#: The fewest independent training samples (about 2 × cutoff × duration per channel) per
#: fitted column of the textbook model for a cutoff to be a candidate.
MIN_SAMPLES_PER_PARAMETER = 2.0


def _pieces(t: np.ndarray) -> list[slice]:
    """Contiguous pieces of the fitting grid, from its times ``t`` [s]: cut where the step
    changes by more than half (a join of two runs, a run at another rate)."""
    t = np.asarray(t, float)
    if t.size < 3:
        return [slice(0, t.size)]
    d = np.diff(t)
    r = d[1:] / np.where(d[:-1] > 0, d[:-1], np.inf)
    cuts = np.flatnonzero((r > 1.5) | (r < 1 / 1.5)) + 2   # a new piece after the odd step
    edges = [0, *sorted(set(cuts.tolist())), t.size]
    return [slice(a, b) for a, b in zip(edges[:-1], edges[1:]) if b > a]


def _folds(train: np.ndarray, pieces: list[slice]) -> list[list[np.ndarray]]:
    """The cross-validation folds: each piece's training samples in 2 × :data:`CV_FOLDS`
    contiguous blocks, fold k the blocks k and k + CV_FOLDS of every piece (every fold has
    samples of every run and of both halves, so no fit extrapolates a whole run)."""
    folds: list[list[np.ndarray]] = [[] for _ in range(CV_FOLDS)]
    for s in pieces:
        idx = train[(train >= s.start) & (train < s.stop)]
        if idx.size < 2 * CV_FOLDS:
            continue
        for k, b in enumerate(np.array_split(idx, 2 * CV_FOLDS)):
            folds[k % CV_FOLDS].append(b)
    return [f for f in folds if f]


def _lowpass_grid(x: np.ndarray, pieces: list[slice], fc: float, t: np.ndarray,
                  order: int = 4) -> np.ndarray:
    """Zero-phase Butterworth of ``order`` (default 4th) at ``fc`` [Hz] along the fitting grid
    (times ``t`` [s]), piece by piece, each with its own step (nothing filtered across a
    join)."""
    from ..long.chunks import zero_phase
    from ..states.estimation import butter_sos

    out = np.array(x, float, copy=True)
    for s in pieces:
        n = s.stop - s.start
        if n <= 12:
            continue
        step = float(np.median(np.diff(t[s])))
        if fc >= 0.45 / step:
            continue  # at or above the piece's Nyquist rate: nothing to take away
        sos = butter_sos(fc, step, order)   # the diagnosis's own filter design
        pad = min(3 * int(round(1.0 / (fc * step))), n - 1)
        out[s] = zero_phase(sos, x[s], max(pad, 0))   # (sosfiltfilt's numbers)
    return out


def _truncated_solve(A: np.ndarray, b: np.ndarray, *, rank: bool = False) -> Any:
    """Least squares ``A θ ≈ b`` by the normal equations of the column-scaled ``A``, its
    singular values below :data:`CV_RCOND` of the largest cut (eigenvalues of the Gram
    below CV_RCOND²); ``rank=True``: the number kept instead. (p ≤ a few hundred columns:
    the Gram is small, one product and one eigendecomposition per fit.)"""
    sc = np.sqrt(np.einsum("ij,ij->j", A, A))
    sc[sc == 0] = 1.0
    As = A / sc
    w, V = np.linalg.eigh(As.T @ As)
    keep = w > CV_RCOND**2 * max(float(w[-1]), 0.0)
    if rank:
        return int(np.count_nonzero(keep))
    Vk = V[:, keep]
    return (Vk @ ((Vk.T @ (As.T @ b)) / w[keep])) / sc


def choose_cutoff(
    robot: PFVARobot,
    run: PreparedRun,
    default_hz: float,
    *,
    candidates: Any = None,
    columns: np.ndarray | None = None,
    low_passed: bool = False,
) -> tuple[float, dict[str, Any]]:
    """The low-pass cutoff that predicts best, by cross-validation on the training part.

    For each candidate cutoff ``fc`` (default: ``default_hz`` and the doublings of it up to
    the merit band, with the merit band itself), the textbook model
    (:func:`least_squares_columns`: rigid body plus Coulomb, viscous and offset per channel)
    is fitted on the columns and torques low-passed at ``fc`` (the merit run's, filtered
    again, which is a low pass at ``fc`` for ``fc`` below the band) and judged on the
    figure of merit (the columns and torques in the merit band) by blocked
    cross-validation: :data:`CV_FOLDS` folds of contiguous blocks of the training part of
    every run (:func:`_folds`), each judged by the fit on the others (a filter's settling
    time beside each block left out, singular values below :data:`CV_RCOND` of the largest
    cut). Cutoffs too low for the training
    part's length (fewer than :data:`MIN_SAMPLES_PER_PARAMETER` independent samples,
    2 fc × duration per channel, per fitted column) are not candidates. Of the cutoffs
    within :data:`CV_TIE` of the best, the lowest is taken (``low_passed``: the highest).
    The held-out part is not used.

    A cutoff above the corner of torques stored low-passed is a candidate like any other:
    the merit band judges the model on those same torques.

    Parameters
    ----------
    robot : PFVARobot
    run : PreparedRun
        Prepared by :func:`merit_run`.
    default_hz : float
        The cutoff the data suggests (:func:`~.states.estimation.default_cutoff`) [Hz].
    candidates : sequence of float, optional
        The cutoffs to try [Hz].
    columns : (N, m_c, p) array, optional
        :func:`least_squares_columns` of the run, when already computed.
    low_passed : bool
        The torques look low-passed before they were stored, below the merit band
        (:func:`pfva_dyn.measure.sensor_habits`): of the cutoffs within :data:`CV_TIE` of
        the best, the highest is taken. The merit band compares the predictions with those
        torques; where the textbook fit cannot tell the cutoffs apart, a fit in the band it
        is judged in learns what the lab's filter smoothed (a generated Z1 with Stribeck
        friction and torques low-passed causally at 3 Hz: its ladder at 2 Hz predicted the
        band 1.37 × worse than least squares, at 10 Hz 1.01 ×; the cross-validated errors
        of the cutoffs within 1 %).

    Returns
    -------
    (cutoff_hz, record)
        The record has ``chosen`` ("by cross-validation"), ``default_hz``, ``band_hz``,
        ``scores`` ([[cutoff, cross-validated figure of merit [N·m]], ...], by cutoff),
        ``rule`` (in words) and ``skipped`` ([[cutoff, why], ...]).
    """
    band = float(run.meta["torque_filter"]["cutoff_hz"])
    default_hz = float(default_hz)
    if candidates is None:
        cands = [default_hz]
        while cands[-1] * 2.0 < band * 0.95:
            cands.append(cands[-1] * 2.0)
        if default_hz < band:
            cands.append(band)
    else:
        cands = sorted({float(c) for c in candidates})
    X = least_squares_columns(robot, run)[0] if columns is None else columns
    y = np.asarray(run.tau_fit, float)
    N, m, p = X.shape
    fi = np.asarray(run.fit_index)
    t = np.asarray(run.t)[fi]
    pieces = _pieces(t)
    steps = [float(np.median(np.diff(t[s]))) for s in pieces if s.stop - s.start > 2]
    step = min(steps) if steps else run.dt   # the finest fitting-grid step [s]
    train = np.flatnonzero(np.asarray(run.train, bool))
    duration = float(np.sum(np.diff(t[train])[np.diff(train) == 1])) if train.size > 1 else 0.0
    rank = _truncated_solve(X[train].reshape(-1, p), y[train].reshape(-1), rank=True)
    folds = _folds(train, pieces)
    Xf = X.reshape(N, m * p)
    scores: dict[float, float] = {}
    skipped: dict[float, str] = {}
    for fc in cands:
        if fc > band * 1.0001:
            skipped[fc] = f"above the merit band ({band:g} Hz)"
            continue
        indep = 2.0 * fc * duration * m
        if indep < MIN_SAMPLES_PER_PARAMETER * rank:
            skipped[fc] = (f"about {indep:.0f} independent training samples for {rank} "
                           f"parameters (fewer than {MIN_SAMPLES_PER_PARAMETER:g} each)")
            continue
        low = fc < band * 0.95
        Xc = _lowpass_grid(Xf, pieces, fc, t).reshape(N, m, p) if low else X
        yc = _lowpass_grid(y, pieces, fc, t) if low else y
        sse, cnt = 0.0, 0
        # a quarter period of the cutoff beside each block left out (the filtered samples'
        # correlation length), in samples of the finest step (more on the others)
        guard = int(np.ceil(0.25 / (fc * step)))
        for blocks in folds:
            near = np.zeros(N, bool)
            for b in blocks:
                near[max(b[0] - guard, 0) : b[-1] + guard + 1] = True
            fit = train[~near[train]]
            val = np.concatenate(blocks)
            th = _truncated_solve(Xc[fit].reshape(-1, p), yc[fit].reshape(-1))
            r = y[val] - np.einsum("ncp,p->nc", X[val], th)
            sse += float(np.sum(r**2))
            cnt += r.size
        scores[fc] = float(np.sqrt(sse / max(cnt, 1)))
    listed = {"scores": [[c, scores[c]] for c in sorted(scores)],
              "skipped": [[c, skipped[c]] for c in sorted(skipped)]}
    if not scores:
        return default_hz, {"chosen": "from the data (no cutoff could be cross-validated)",
                          "default_hz": default_hz, "band_hz": band, **listed}
    low = min(scores.values())
    tied = [c for c, v in scores.items() if v <= (1.0 + CV_TIE) * low]
    best = max(tied) if low_passed else min(tied)
    return best, {
        "chosen": "by cross-validation",
        "low_passed": bool(low_passed),
        "default_hz": default_hz,
        "band_hz": band,
        **listed,
        "rule": (f"the cutoff among {', '.join(f'{c:.3g}' for c in cands)} Hz whose textbook "
                 f"fit (rigid body, Coulomb, viscous, offset) predicts best in the {band:g} Hz "
                 f"band, by {CV_FOLDS}-fold blocked cross-validation on the training part; "
                 f"the {'highest' if low_passed else 'lowest'} within {100 * CV_TIE:g} % "
                 "of the best" + (" (the torques look low-passed before they were stored)"
                                  if low_passed else "")),
    }
