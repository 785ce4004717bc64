"""PFVA kinematics (Chapter 8, Eq. 8.6–8.36): forward map, inverse velocity and
acceleration from joint or task space, null space, single-set inverses, null-space speeds.

Forward map: θ = G φ + offset, θ̇ = G φ̇.
Minimum-norm inverse plus null space (Eq. 8.27–8.28, 8.36): φ̇ = G⁺ θ̇ + N φ̇ₙ, φ̈ = G⁺ θ̈ + N φ̈ₙ
with N's columns [−g_f b_f; g_v b_v] per PFVA joint (≡ [−ρ; 1] up to scale when b = 1).
Task space: θ̇ = J⁺ ẋ, θ̈ = J⁺ (ẍ − J̇ θ̇), with a damped inverse near singularities.

Shapes: single samples as (k,) arrays, trajectories as (T, k). Task vectors use the rows
``rows`` of the 6-D frame velocity (vx, vy, vz, wx, wy, wz) in world-aligned axes at the frame
origin, e.g. ``rows=(0, 1, 5)`` for a planar arm in the x-y plane.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..model import PFVARobot
from .base import as_trajectory

__all__ = [
    "SingularityWarning",
    "forward",
    "inverse_velocity",
    "inverse_acceleration",
    "inverse_position",
    "va_only",
    "fa_only",
    "frame_jacobian",
    "task_to_joint",
    "solve_ik",
    "NullSpaceSpeeds",
    "null_space_speeds",
]


class SingularityWarning(UserWarning):
    """The task Jacobian is near singular; a damped inverse was used."""


def forward(robot: PFVARobot, phi: np.ndarray) -> np.ndarray:
    """Joint angles θ = G φ + offset [rad]; (m,) or (T, m) → (n,) or (T, n)."""
    a, single = as_trajectory(phi, robot.m, "phi", robot.input_names)
    th = robot.transmission.joint_positions(a)
    return th[0] if single else th


def inverse_velocity(robot: PFVARobot, dtheta: np.ndarray,
                     null: np.ndarray | None = None) -> np.ndarray:
    """Input velocities φ̇ = G⁺ θ̇ + N φ̇ₙ (Eq. 8.27–8.28).

    Parameters
    ----------
    dtheta : (n,) or (T, n)
        Joint velocities [rad/s] (or accelerations: the map is linear).
    null : (p,) or (T, p), optional
        Null-space speeds φ̇ₙ, one per PFVA joint, scaling N's columns [−g_f b_f; g_v b_v].

    Returns
    -------
    (m,) or (T, m)
    """
    tr = robot.transmission
    a, single = as_trajectory(dtheta, robot.n, "dtheta", robot.joint_names)
    out = a @ tr.G_pinv.T
    if null is not None:
        k, _ = as_trajectory(null, tr.p, "null")
        if k.shape[0] not in (1, a.shape[0]):
            raise ValueError(f"null has {k.shape[0]} samples; expected 1 or {a.shape[0]}")
        out = out + k @ tr.N.T
    return out[0] if single else out


inverse_acceleration = inverse_velocity


def inverse_position(robot: PFVARobot, theta: np.ndarray,
                     null: np.ndarray | None = None) -> np.ndarray:
    """Input angles φ = G⁺ (θ − offset) + N φₙ: the minimum-norm input angles [rad]."""
    a, single = as_trajectory(theta, robot.n, "theta", robot.joint_names)
    out = inverse_velocity(robot, a - robot.transmission.offset, null)
    return out[0] if single else out


def _single_set(robot: PFVARobot, dtheta: np.ndarray, role: str) -> np.ndarray:
    tr = robot.transmission
    a, single = as_trajectory(dtheta, robot.n, "dtheta", robot.joint_names)
    out = np.zeros((a.shape[0], tr.m))
    if role == "va":
        out[:, : tr.n] = a / tr.g[: tr.n]
    else:
        gear = tr.gear_joint
        out[:, gear] = a[:, gear] / tr.g[gear]
        out[:, tr.n:] = a[:, tr.fa_joint] / tr.g[tr.n:]
    return out[0] if single else out


def va_only(robot: PFVARobot, dtheta: np.ndarray) -> np.ndarray:
    """Input velocities with the FA set held still (Eq. 8.16): φ̇_v = G_v⁻¹ θ̇, φ̇_f = 0."""
    return _single_set(robot, dtheta, "va")


def fa_only(robot: PFVARobot, dtheta: np.ndarray) -> np.ndarray:
    """Input velocities with the VA set held still (Eq. 8.17): φ̇_f = G_f⁻¹ θ̇, φ̇_v = 0
    (geared joints keep their single motor)."""
    return _single_set(robot, dtheta, "fa")


def frame_jacobian(robot: PFVARobot, theta: np.ndarray, frame: str | None = None,
                   rows: Sequence[int] | None = None) -> np.ndarray:
    """Frame Jacobian (world-aligned axes at the frame origin); (k, n) or (T, k, n)."""
    a, single = as_trajectory(theta, robot.n, "theta", robot.joint_names)
    fid = robot.frame_id(frame)
    r = list(range(6)) if rows is None else list(rows)
    out = np.empty((a.shape[0], len(r), robot.n))
    rf = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    for k, q in enumerate(a):
        out[k] = pin.computeFrameJacobian(robot.model, robot.data, q, fid, rf)[r]
    return out[0] if single else out


def _damped_pinv(J: np.ndarray, sigma_min: float, where: str) -> np.ndarray:
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    if s[-1] < sigma_min:
        warnings.warn(f"{where}: task Jacobian near singular (smallest singular value "
                      f"{s[-1]:.3g} < {sigma_min:.3g}); using a damped inverse",
                      SingularityWarning, stacklevel=3)
        lam2 = sigma_min**2
        sinv = s / (s**2 + lam2)
    else:
        sinv = 1.0 / s
    return (Vt.T * sinv) @ U.T


def task_to_joint(robot: PFVARobot, theta: np.ndarray, xdot: np.ndarray,
                  xddot: np.ndarray | None = None, dtheta: np.ndarray | None = None, *,
                  frame: str | None = None, rows: Sequence[int] | None = None,
                  sigma_min: float = 1e-3) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Joint velocities (and accelerations) from task-space ones (Eq. 8.27, 8.36).

    θ̇ = J⁺ ẋ and, when ``xddot`` is given, θ̈ = J⁺ (ẍ − J̇ θ̇) with J̇θ̇ from Pinocchio's
    classical frame acceleration at zero joint acceleration. J⁺ is the minimum-norm
    (generalized) inverse, damped with a :class:`SingularityWarning` when the smallest
    singular value drops below ``sigma_min``.

    Parameters
    ----------
    theta : (n,) or (T, n) joint angles [rad]
    xdot : (k,) or (T, k) task velocity, rows ``rows`` of (v, ω) [m/s, rad/s]
    xddot : (k,) or (T, k), optional, task acceleration [m/s², rad/s²]
    dtheta : optional joint velocities to use for J̇θ̇ (default: the computed θ̇)
    frame : task frame (default: the robot's tool frame)
    rows : selected rows of the 6-D task vector (default all six)

    Returns
    -------
    θ̇, or (θ̇, θ̈) when ``xddot`` is given; (n,) or (T, n).
    """
    a, single = as_trajectory(theta, robot.n, "theta", robot.joint_names)
    r = list(range(6)) if rows is None else list(rows)
    xd, _ = as_trajectory(xdot, len(r), "xdot")
    xdd = as_trajectory(xddot, len(r), "xddot")[0] if xddot is not None else None
    T = a.shape[0]
    if xd.shape[0] != T or (xdd is not None and xdd.shape[0] != T):
        raise ValueError("theta, xdot and xddot must have the same number of samples")
    fid = robot.frame_id(frame)
    model, data = robot.model, robot.data
    rf = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    dq = np.empty((T, robot.n))
    ddq = np.empty((T, robot.n)) if xdd is not None else None
    zero = np.zeros(robot.n)
    for k in range(T):
        J = pin.computeFrameJacobian(model, data, a[k], fid, rf)[r]
        Jp = _damped_pinv(J, sigma_min, f"sample {k}")
        dq[k] = Jp @ xd[k]
        if xdd is not None:
            v = dq[k] if dtheta is None else np.asarray(dtheta, dtype=float).reshape(T, -1)[k]
            pin.forwardKinematics(model, data, a[k], v, zero)
            acc = pin.getFrameClassicalAcceleration(model, data, fid, rf)
            jdqd = np.concatenate([acc.linear, acc.angular])[r]
            ddq[k] = Jp @ (xdd[k] - jdqd)
    if xdd is None:
        return dq[0] if single else dq
    return (dq[0], ddq[0]) if single else (dq, ddq)


def solve_ik(robot: PFVARobot, positions: np.ndarray, rotations: np.ndarray | None = None, *,
             q0: np.ndarray, frame: str | None = None, rows: Sequence[int] | None = None,
             tol: float = 1e-12, max_iter: int = 50) -> np.ndarray:
    """Joint angles reaching frame poses, by damped Newton iterations warm-started sample
    to sample.

    Parameters
    ----------
    positions : (3,) or (T, 3) target frame origins [m], world frame
    rotations : (3, 3) or (T, 3, 3), optional, target orientations
    q0 : (n,) initial guess for the first sample [rad]
    rows : task rows that must be met (default: 0-2, plus 3-5 when rotations are given)

    Returns
    -------
    (n,) or (T, n) [rad]; raises ``RuntimeError`` naming the sample when not converged.
    """
    P, single = as_trajectory(positions, 3, "positions")
    T = P.shape[0]
    R = None
    if rotations is not None:
        R = np.asarray(rotations, dtype=float).reshape(-1, 3, 3)
        if R.shape[0] == 1:
            R = np.broadcast_to(R, (T, 3, 3))
        if R.shape[0] != T:
            raise ValueError(f"rotations has {R.shape[0]} samples; expected {T}")
    r = list(rows) if rows is not None else (list(range(6)) if R is not None else [0, 1, 2])
    fid = robot.frame_id(frame)
    model, data = robot.model, robot.data
    rf = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    q = np.asarray(q0, dtype=float).copy()
    if q.shape != (robot.n,):
        raise ValueError(f"q0 has shape {q.shape}; expected ({robot.n},)")
    out = np.empty((T, robot.n))
    for k in range(T):
        for _ in range(max_iter):
            pin.framesForwardKinematics(model, data, q)
            M = data.oMf[fid]
            e = np.zeros(6)
            e[:3] = P[k] - M.translation
            if R is not None:
                e[3:] = pin.log3(R[k] @ M.rotation.T)
            err = e[r]
            if np.linalg.norm(err) < tol:
                break
            J = pin.computeFrameJacobian(model, data, q, fid, rf)[r]
            q = q + np.linalg.lstsq(J, err, rcond=None)[0]
        else:
            raise RuntimeError(f"solve_ik: no convergence at sample {k} (target "
                               f"{P[k].tolist()}, residual {np.linalg.norm(err):.3g}); "
                               "the target may be out of reach")
        out[k] = q
    return out[0] if single else out


@dataclass
class NullSpaceSpeeds:
    """Result of :func:`null_space_speeds`.

    Attributes
    ----------
    k : (p,) constant null-space scaling per PFVA joint
    dphi : (T, m) input velocities G⁺θ̇ + N k [rad/s]
    ddphi : (T, m) input accelerations G⁺θ̈ [rad/s²] (k constant: no null acceleration)
    margin : (p,) smallest distance of a motor speed from its bounds [rad/s]
    signs : (p, 2) the chosen constant signs of (VA, FA) speed per joint
    """

    k: np.ndarray
    dphi: np.ndarray
    ddphi: np.ndarray
    margin: np.ndarray
    signs: np.ndarray


def null_space_speeds(robot: PFVARobot, dtheta: np.ndarray, ddtheta: np.ndarray | None = None,
                      *, v_min: float | Sequence[float] = 0.0,
                      v_max: float | Sequence[float] = np.inf,
                      a_max: float | Sequence[float] = np.inf,
                      prefer: str = "max") -> NullSpaceSpeeds:
    """Choose constant null-space speeds so that both motors of every PFVA joint stay above a
    minimum speed and never reverse, within speed and acceleration limits (Table 6.1,
    Experiment III).

    For each PFVA joint the input speeds are linear in the scaling k:
    φ̇_v = a⁺θ̇ − c k, φ̇_f = c⁺θ̇ + a k (a, c the motor-side ratios). Every sign pattern of
    (φ̇_v, φ̇_f) gives an interval of k meeting v_min ≤ |φ̇| ≤ v_max at every sample; the
    widest feasible interval is taken and k is its largest-|k| end (``prefer="max"``, the
    seed's objective: maximal null-space speed) or its centre (``prefer="center"``).

    Parameters
    ----------
    dtheta : (T, n) joint velocity trajectory [rad/s]
    ddtheta : (T, n), optional, joint accelerations [rad/s²], checked against ``a_max``
    v_min, v_max : float or (2,) per (VA, FA) [rad/s]
    a_max : float or (2,) [rad/s²]

    Raises
    ------
    ValueError
        Naming the joint when no constant k satisfies the limits, or when the acceleration
        limit is violated by the pseudo-inverse part alone.
    """
    tr = robot.transmission
    dq, _ = as_trajectory(dtheta, robot.n, "dtheta", robot.joint_names)
    vmin = np.broadcast_to(np.asarray(v_min, dtype=float), (2,))
    vmax = np.broadcast_to(np.asarray(v_max, dtype=float), (2,))
    amax = np.broadcast_to(np.asarray(a_max, dtype=float), (2,))
    if prefer not in ("max", "center"):
        raise ValueError(f"prefer = {prefer!r}; expected 'max' or 'center'")
    base = dq @ tr.G_pinv.T
    ks, margins, signs = np.zeros(tr.p), np.zeros(tr.p), np.zeros((tr.p, 2))
    for col, j in enumerate(tr.fa_joint):
        iv, jf = j, tr.n + col
        a, c = tr.g[iv], tr.g[jf]
        best = None
        # speed_x(k) = base_x + slope_x * k
        lines = ((base[:, iv], -c, 0), (base[:, jf], a, 1))
        for sv in (1.0, -1.0):
            for sf in (1.0, -1.0):
                lo, hi = -np.inf, np.inf
                for (b0, slope, w), s in zip(lines, (sv, sf)):
                    # vmin <= s*(b0 + slope*k) <= vmax  for all samples
                    ss = s * slope
                    lo_k = (vmin[w] - s * b0) / ss
                    hi_k = (vmax[w] - s * b0) / ss
                    if ss < 0:
                        lo_k, hi_k = hi_k, lo_k
                    lo, hi = max(lo, lo_k.max()), min(hi, hi_k.min())
                if lo <= hi and (best is None or hi - lo > best[1] - best[0]):
                    best = (lo, hi, sv, sf)
        if best is None:
            raise ValueError(f"joint {robot.joint_names[j]!r}: no constant null-space speed keeps "
                             f"both motors within {vmin.tolist()}..{vmax.tolist()} rad/s without "
                             "reversing; relax v_min/v_max or use a time-varying null space")
        lo, hi, sv, sf = best
        if prefer == "center" or not np.isfinite(lo) or not np.isfinite(hi):
            k = 0.5 * (lo + hi) if np.isfinite(lo) and np.isfinite(hi) else (
                lo if np.isfinite(lo) else hi)
        else:
            k = hi if abs(hi) >= abs(lo) else lo
        ks[col] = k
        sp = np.stack([sv * (base[:, iv] - c * k), sf * (base[:, jf] + a * k)])
        margins[col] = min((sp[0] - vmin[0]).min(), (vmax[0] - sp[0]).min(),
                           (sp[1] - vmin[1]).min(), (vmax[1] - sp[1]).min())
        signs[col] = (sv, sf)
    dphi = base + ks @ tr.N.T
    ddphi = np.zeros_like(dphi)
    if ddtheta is not None:
        ddq, _ = as_trajectory(ddtheta, robot.n, "ddtheta", robot.joint_names)
        ddphi = ddq @ tr.G_pinv.T
        for col, j in enumerate(tr.fa_joint):
            for w, idx in ((0, j), (1, tr.n + col)):
                pk = np.abs(ddphi[:, idx]).max()
                if pk > amax[w]:
                    raise ValueError(f"joint {robot.joint_names[j]!r}: "
                                     f"{'VA' if w == 0 else 'FA'} acceleration {pk:.4g} rad/s^2 "
                                     f"exceeds a_max = {amax[w]:g}")
    return NullSpaceSpeeds(ks, dphi, ddphi, margins, signs)
