"""The per-run parts of building a candidate library over several runs.

Each is ``fn(state, *small_args)``: computed on a run's state (its prepared run, its fitting
grid, its candidate columns) where the run lives, and combined over the runs by the caller's
reduction (:class:`~.selection.stats.Runs`): the statistics the library needs of all the runs
(angle spans, speed quantiles, the regressor's moments and support, the encoders' fits) and
the steps of its nonlinear searches (the Stribeck velocity, the payload's centre of mass).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from ...model import PFVARobot
from ..long.scratch import read
from .switching import fit_token, switch_residual


def _angle_extremes(host: Any) -> np.ndarray:
    """A run's (m, 2) [max, −min] of each channel's input angle (at the sample times)."""
    from ..._scratch import pieces

    phi = host._states()[0]
    out = np.full((len(host.run_.cmap.channels), 2), -np.inf)
    for k, i in enumerate(host.run_.cmap.index):
        q = phi[:, i]
        for r in pieces(q) if q.size else []:
            out[k] = np.maximum(out[k], [np.max(q[r]), -np.min(q[r])])
    return out


def _speeds(host: Any) -> Any:
    """A run's |velocity| (T,) of each channel's input, one channel at a time (a spilled
    run's a copy read in pieces, made absolute in place)."""
    dphi = host._states()[1]
    for i in host.run_.cmap.index:
        v = dphi[:, i]
        a = read(v)
        yield np.abs(a, out=a) if a is not v else np.abs(v)


def reversal_accels(v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """|a| (one per velocity reversal) at the samples where the velocity ``v`` changes sign
    ([0] when it never does); ``v``, ``a`` (T,) an input's velocity and acceleration."""
    at = np.flatnonzero(np.signbit(v[1:]) != np.signbit(v[:-1]))
    return np.abs(a[at]) if at.size else np.zeros(1)


def _reversal_accels(host: Any) -> Any:
    """A run's |acceleration| at each channel's input's velocity reversals
    (:func:`reversal_accels`)."""
    dphi, ddphi = host._states()[1:]
    for i in host.run_.cmap.index:
        yield reversal_accels(read(dphi[:, i]), read(ddphi[:, i]))


def _payload_normals(host: Any, key: str, keys: Sequence[str]) -> list[np.ndarray]:
    """A run's parts of the weighted normal equations of [``keys``, the payload ``key``] that
    involve the payload's columns (at its current centre of mass): Xᵀ Z, Zᵀ W² Z, Zᵀ W² r₀
    over the training rows."""
    tr = host.run_.train
    W2 = host.w_**2
    Z = host.candidates_[key].X
    Zt = Z[tr]
    return [
        host._cross_part(keys, Z, tr),
        np.einsum("tkq,k,tkr->qr", Zt, W2, Zt),
        np.einsum("tkq,k,tk->q", Zt, W2, host._r0[tr]),
    ]


def _stribeck_gradient(host: Any, key: str, keys: Sequence[str], th: np.ndarray) -> list[Any]:
    """A run's w_k² X_kᵀ g and gᵀg over its training rows, g = ∂prediction/∂ log vs of the
    Stribeck candidate ``key`` (its last 6 parameters θ) on its channel k."""
    c = host.candidates_[key]
    run = host.run_
    k = int(c.extra["channel"])
    vs, dl = float(c.extra["vs"]), float(c.extra["delta"])
    cached = c.extra.get("D_grid")  # the derivative columns at this vs (rung after rung)
    if cached is not None and cached[0] == (vs, dl):
        D = cached[1]
    else:
        v = host._states()[1][:, run.cmap.index[k]]
        sc = run.cmap.torque_scale[k]

        def deriv(rows: Any) -> np.ndarray:
            a, s = np.abs(v[rows]), np.sign(v[rows])
            z = (a / vs) ** dl
            de = np.exp(-z) * dl * z  # d e / d ln vs
            return np.column_stack([np.maximum(s, 0) * de, np.minimum(s, 0) * de]) * sc

        D = host._grid_of(deriv, v.size)
        c.extra["D_grid"] = ((vs, dl), D)
    g = (th[2] - th[0]) * D[:, 0] + (th[3] - th[1]) * D[:, 1]
    tr = run.train
    Z = np.zeros((g.size, len(host.w_), 1))
    Z[:, k, 0] = g
    return [host._cross_part(keys, Z, tr, channels=[k]), float(g[tr] @ g[tr])]


def _stribeck_setup(host: Any, k: int, rfit: tuple[Any, ...]) -> Any:
    """A run's velocity of channel k's input, its sign parts, the training rows of the
    Stribeck candidate's fixed columns (p, n, v+, v−) and of the residual of ``rfit`` it is
    fitted to (made once per search, :meth:`~.selection.gram.GramSolver._memo`)."""
    from types import SimpleNamespace

    def make() -> Any:
        run = host.run_
        v, svk = host._switch_inputs(k)
        sc = run.cmap.torque_scale[k]

        def pn(rows: Any) -> tuple[np.ndarray, np.ndarray]:  # the sign parts at the rows
            return host._sign_parts(v[rows], svk(rows))

        def fixed_at(rows: Any) -> np.ndarray:
            p, n = pn(rows)
            return np.column_stack([p, n, np.maximum(v[rows], 0), np.minimum(v[rows], 0)]) * sc

        tr = run.train
        fixed = host._grid_of(fixed_at, v.size)
        return SimpleNamespace(
            v=v, pn=pn, sc=sc, tr=tr, fixed_t=fixed[tr], r_t=switch_residual(host, k, rfit)[tr]
        )

    return host._memo(f"stribeck{k}", fit_token(rfit), make)


def _stribeck_grid(
    host: Any, k: int, rfit: tuple[Any, ...], grid: np.ndarray, delta: float
) -> tuple[list[np.ndarray], np.ndarray]:
    """A run's training rows of the Stribeck columns at each log velocity of ``grid`` (the
    grid's columns filtered in one call: the same numbers, fewer passes) and its residual."""
    w = _stribeck_setup(host, k, rfit)
    v, pn, sc = w.v, w.pn, w.sc
    vg = np.exp(grid)[None, :]

    def grid_cols(i: int, j: int) -> np.ndarray:
        eg = np.exp(-((np.abs(v[i:j])[:, None] / vg) ** delta))
        p, n = pn(slice(i, j))
        return np.concatenate([p[:, None] * eg, n[:, None] * eg], axis=1) * sc

    Eg = host._grid_chunks(grid_cols, v.size, w.tr, progress=False)
    G = grid.size
    return [np.column_stack([w.fixed_t, Eg[:, [i, G + i]]]) for i in range(G)], w.r_t


def _stribeck_at(
    host: Any, k: int, rfit: tuple[Any, ...], lv: float, delta: float
) -> tuple[list[np.ndarray], np.ndarray]:
    """A run's training rows of the Stribeck columns at the log velocity ``lv``, and its
    residual."""
    w = _stribeck_setup(host, k, rfit)
    v, pn, sc = w.v, w.pn, w.sc

    def at(rows: Any) -> np.ndarray:
        e = np.exp(-((np.abs(v[rows]) / math.exp(lv)) ** delta))
        p, n = pn(rows)
        return np.column_stack([p * e, n * e]) * sc

    return [np.column_stack([w.fixed_t, host._grid_of(at, v.size, w.tr)])], w.r_t


def _stribeck_residual(host: Any, arg: tuple[Any, ...]) -> list[np.ndarray]:
    """A run's training residual a Stribeck candidate is fitted to (``arg`` = (k, rfit))."""
    return [_stribeck_setup(host, *arg).r_t]


def _forget(host: Any, slot: str) -> None:
    """Let go of a run's working arrays of ``slot``."""
    host._forget(slot)


def _samples(host: Any) -> int:
    """A run's samples (at the sample times of its states)."""
    return int(host._states()[0].shape[0])


def _regressor_moments(host: Any, robot: PFVARobot, Ts: Sequence[int]) -> list[Any]:
    """A run's YᵀY of the joint torque regressor (10 n, 10 n) at every ``step``-th sample of
    all the runs' ``Ts`` samples counted from the first run's start, and their number."""
    model, data, n = robot.model, robot.data, robot.n
    T = int(Ts[host._index])
    o = int(sum(Ts[: host._index]))
    step = max(1, int(sum(Ts)) // 4000)
    rows = np.arange((-o) % step, T, step)
    sub = np.zeros((rows.size, n, 10 * n))
    th, dth, ddth = host._joint_states(robot)(rows)
    for i in range(rows.size):
        sub[i] = pin.computeJointTorqueRegressor(model, data, th[i], dth[i], ddth[i])
    Yf = sub.reshape(-1, 10 * n)
    return [Yf.T @ Yf, int(sub.shape[0])]


def _regressor_support(host: Any) -> np.ndarray:
    """A run's (n, 10 n) entries of its joint torque regressor that are not zero."""
    return host._regressor.support()


def _encoder_gaps(host: Any, i: int) -> int:
    """1 when the run's output encoder ``i`` has a sample that is not finite, else 0."""
    return int(not np.all(np.isfinite(host.run_.theta_meas[:, i])))


def _ratio_xy(host: Any, i: int, kv: int, kf: int) -> tuple[list[np.ndarray], np.ndarray]:
    """A run's kinematic fit of encoder ``i`` on its inputs' angles ``kv``, ``kf`` and 1."""
    run = host.run_
    thm = run.theta_meas[:, i]
    return [np.column_stack([run.phi[:, kv], run.phi[:, kf], np.ones_like(thm)])], thm


def _ratio_sums(host: Any, i: int, kv: int, kf: int, g: np.ndarray, offset: float) -> list[Any]:
    """A run's samples, AᵀA of :func:`_ratio_xy` and (sum of squares, samples) of its encoder
    against the model's kinematics ``φ g + offset``."""
    (A,), thm = _ratio_xy(host, i, kv, kf)
    e = thm - host.run_.phi @ g - offset
    return [int(thm.size), A.T @ A, np.array([float(np.sum(e**2)), e.size])]


def _with_com(part: Any, key: str, com: np.ndarray) -> Any:
    """A run's state with the payload ``key``'s columns linearised at the centre of mass
    ``com``."""
    import copy

    p = copy.copy(part)
    c = copy.copy(part.candidates_[key])
    c.extra = {**c.extra, "com": np.asarray(com, float)}
    p._payload_columns(c)
    p.candidates_ = {**part.candidates_, key: c}
    return p
