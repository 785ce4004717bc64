"""Exciting trajectories: Fourier series per input within joint and motor limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._validate import count, real
from ..model import PFVA, PFVARobot


@dataclass
class Trajectory:
    """A Fourier-series input trajectory φ_k(t) = c_k + Σ_l (a_kl sin(ω_l t) − b_kl cos(ω_l t))/ω_l.

    Attributes
    ----------
    omega : (L,) array
        Harmonic angular frequencies [rad/s].
    a, b : (m, L) arrays
        Velocity amplitudes [rad/s].
    c : (m,) array
        Angle offsets [rad].
    """

    omega: np.ndarray
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray

    def __call__(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(φ, φ̇, φ̈), each (T, m), at times ``t`` (T,) [s]."""
        wt = np.asarray(t, float)[:, None] * self.omega[None, :]
        s, co = np.sin(wt), np.cos(wt)
        w = self.omega
        phi = self.c + (s / w) @ self.a.T - (co / w) @ self.b.T
        dphi = co @ self.a.T + s @ self.b.T
        ddphi = (-s * w) @ self.a.T + (co * w) @ self.b.T
        return phi, dphi, ddphi


def exciting_trajectory(robot: PFVARobot, *, base_frequency: float = 0.1, harmonics: int = 5,
                        joint_speed: float = 1.0, motor_speed_limit: float = 300.0,
                        range_fraction: float = 0.7, seed: int = 0, duration: float = 20.0
                        ) -> Trajectory:
    """A random Fourier-series trajectory within joint and motor limits.

    Each input gets an independent series (so PFVA joints also move in their null space).
    The FA (or motor) of a joint gets about 60 % of ``joint_speed`` [rad/s] at the joint, the
    VA about 40 %, capped at ``motor_speed_limit`` [rad/s] at the shaft and at 80 % of the
    URDF velocity limit at the joint. The joint excursion is then scaled to at most
    ``range_fraction`` of the joint range, centred in it.

    Returns
    -------
    Trajectory
    """
    for name, v in (("base_frequency", base_frequency), ("joint_speed", joint_speed),
                    ("motor_speed_limit", motor_speed_limit), ("duration", duration)):
        real("exciting_trajectory", name, v, positive=True)
    real("exciting_trajectory", "range_fraction", range_fraction, low=0.0, high=1.0)
    L = count("exciting_trajectory", "harmonics", harmonics)
    rng = np.random.default_rng(seed)
    tr = robot.transmission
    m, n = tr.m, tr.n
    omega = 2 * math.pi * base_frequency * np.arange(1, L + 1)
    a = rng.normal(size=(m, L)) / np.arange(1, L + 1) ** 0.5
    b = rng.normal(size=(m, L)) / np.arange(1, L + 1) ** 0.5
    vlim = np.asarray(robot.model.velocityLimit, float)
    vj = np.minimum(joint_speed, np.where(vlim > 0, 0.8 * vlim, joint_speed))
    share = np.array([0.4 if r == "va" else 0.6 for r in
                      (nm.rsplit(".", 1)[1] for nm in tr.input_names)])
    share[[k for k in range(n) if not isinstance(tr.specs[tr.joint_names[k]], PFVA)]] = 1.0
    t = np.linspace(0, duration, 4001)
    traj = Trajectory(omega, a, b, np.zeros(m))
    _, dphi, _ = traj(t)
    for k in range(m):
        target = min(share[k] * vj[tr.input_joint[k]] / abs(tr.g[k]), motor_speed_limit)
        s = target / max(float(np.max(np.abs(dphi[:, k]))), 1e-12)
        a[k] *= s
        b[k] *= s
    traj = Trajectory(omega, a, b, np.zeros(m))
    phi, dphi, _ = traj(t)
    th = phi @ tr.G.T
    lo = np.asarray(robot.model.lowerPositionLimit, float)
    hi = np.asarray(robot.model.upperPositionLimit, float)
    c = np.zeros(m)
    for i in range(n):
        span = hi[i] - lo[i]
        if not np.isfinite(span) or span > 4 * math.pi:
            lo_i, hi_i = -math.pi, math.pi
        else:
            lo_i, hi_i = lo[i], hi[i]
        ex = float(np.ptp(th[:, i]))
        cols = np.flatnonzero(tr.input_joint == i)
        if ex > range_fraction * (hi_i - lo_i):
            f = range_fraction * (hi_i - lo_i) / ex
            a[cols] *= f
            b[cols] *= f
            th[:, i] *= f
        mid = 0.5 * (lo_i + hi_i) - float(0.5 * (th[:, i].max() + th[:, i].min())) \
            - tr.offset[i]
        k = cols[-1]  # the FA (or the motor) carries the offset
        c[k] = mid / tr.g[k]
    return Trajectory(omega, a, b, c)
