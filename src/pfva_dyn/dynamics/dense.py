"""Dense 2n x 2n references, independent of the fast paths (for tests and benchmarks).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..model import PFVARobot
from .base import Wrenches, as_trajectory
from .loads import friction_torque, load_torque


# ---------------------------------------------------------------------- dense references
def _dense_reflected_inertia(robot: PFVARobot, phi: np.ndarray) -> np.ndarray:
    """I* = Gᵀ M G + Π_M with the full symmetric M and two dense products: the reference
    shares no code with :func:`reflected_inertia`. (T, m) → (T, m, m)."""
    tr = robot.transmission
    th = phi @ tr.G.T + tr.offset
    out = np.empty((phi.shape[0], robot.m, robot.m))
    for k, q in enumerate(th):
        M = pin.crba(robot.model, robot.data, q)
        M = np.triu(M) + np.triu(M, 1).T
        out[k] = tr.G.T @ M @ tr.G + tr.Pi
    return out


def dense_inverse_dynamics(robot: PFVARobot, phi: np.ndarray, dphi: np.ndarray,
                           ddphi: np.ndarray, wrenches: Wrenches = None) -> np.ndarray:
    """Independent dense reference: Γ = I* φ̈ + Gᵀ (c + g + τ_load) + Γ_F, assembling the
    full 2n×2n I* with CRBA. Slow; for tests and benchmarks."""
    m, tr = robot.m, robot.transmission
    phi, single = as_trajectory(phi, m, "phi")
    dphi, _ = as_trajectory(dphi, m, "dphi")
    ddphi, _ = as_trajectory(ddphi, m, "ddphi")
    Istar = _dense_reflected_inertia(robot, phi)
    th = phi @ tr.G.T + tr.offset
    dth = dphi @ tr.G.T
    out = np.empty_like(phi)
    tl = load_torque(robot, th, wrenches)
    for k in range(phi.shape[0]):
        h = pin.nonLinearEffects(robot.model, robot.data, th[k], dth[k])
        out[k] = Istar[k] @ ddphi[k] + tr.G.T @ (h + tl[k])
    out += friction_torque(robot, phi, dphi)
    return out[0] if single else out


def dense_forward_dynamics(robot: PFVARobot, phi: np.ndarray, dphi: np.ndarray,
                           gamma: np.ndarray, wrenches: Wrenches = None) -> np.ndarray:
    """Independent dense reference: solve I* φ̈ = Γ − Γ_F − Gᵀ(h + τ_load) (2n×2n)."""
    m, tr = robot.m, robot.transmission
    phi, single = as_trajectory(phi, m, "phi")
    dphi, _ = as_trajectory(dphi, m, "dphi")
    gamma, _ = as_trajectory(gamma, m, "gamma")
    Istar = _dense_reflected_inertia(robot, phi)
    th = phi @ tr.G.T + tr.offset
    dth = dphi @ tr.G.T
    tl = load_torque(robot, th, wrenches)
    rhs = gamma - friction_torque(robot, phi, dphi)
    out = np.empty_like(phi)
    for k in range(phi.shape[0]):
        h = pin.nonLinearEffects(robot.model, robot.data, th[k], dth[k])
        out[k] = np.linalg.solve(Istar[k], rhs[k] - tr.G.T @ (h + tl[k]))
    return out[0] if single else out
