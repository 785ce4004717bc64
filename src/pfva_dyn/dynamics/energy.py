"""The reflected inertia I* and the kinetic and potential energies.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..model import PFVARobot
from .base import _same_T, as_trajectory
from .fast import _joint_kinematics, fast_dynamics


def reflected_inertia(robot: PFVARobot, phi: np.ndarray) -> np.ndarray:
    """Reflected input inertia I*(θ) = Gᵀ M(θ) G + Π_M (Eq. 8.53) [kg·m²].

    ``phi`` (m,) or (T, m) → (m, m) or (T, m, m); symmetric positive definite.
    """
    m, n, tr = robot.m, robot.n, robot.transmission
    phi, single = as_trajectory(phi, m, "phi", robot.input_names)
    th = fast_dynamics(robot).sG.rows(phi) + tr.offset
    T = th.shape[0]
    M = np.empty((T, n, n))
    model, data = robot.model, robot.data
    crba = pin.crba
    for k in range(T):
        M[k] = crba(model, data, th[k])        # upper triangle filled
    # G has one nonzero per column (input x drives joint j_x with ratio g_x), so
    # (Gᵀ M G)_xy = g_x g_y M_{j_x j_y}: a gather instead of two dense products.
    j, g = tr.input_joint, tr.g
    lo, hi = np.minimum.outer(j, j), np.maximum.outer(j, j)
    out = M[:, lo, hi]
    out *= np.multiply.outer(g, g)
    out += tr.Pi
    return out[0] if single else out


def kinetic_energy(robot: PFVARobot, phi: np.ndarray, dphi: np.ndarray) -> np.ndarray:
    """E_k = ½ φ̇ᵀ I* φ̇ [J] (Eq. 8.54): scalar or (T,)."""
    m, tr = robot.m, robot.transmission
    phi, single = as_trajectory(phi, m, "phi", robot.input_names)
    dphi, _ = as_trajectory(dphi, m, "dphi", robot.input_names)
    th, dth, _ = _joint_kinematics(robot, phi, dphi)
    T = _same_T(phi, dphi)
    ek = np.empty(T)
    model, data = robot.model, robot.data
    for k in range(T):
        ek[k] = pin.computeKineticEnergy(model, data, th[k], dth[k])
    ek += 0.5 * np.einsum("ti,ij,tj->t", dphi, tr.Pi, dphi)
    return ek[0] if single else ek


def potential_energy(robot: PFVARobot, phi: np.ndarray) -> np.ndarray:
    """Gravitational potential energy of the links [J]: scalar or (T,)."""
    phi, single = as_trajectory(phi, robot.m, "phi", robot.input_names)
    th = robot.transmission.joint_positions(phi)
    model, data = robot.model, robot.data
    ep = np.array([pin.computePotentialEnergy(model, data, q) for q in th])
    return ep[0] if single else ep
