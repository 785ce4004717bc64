"""Exact forward dynamics of the coupled 2n-input system.
"""

from __future__ import annotations

import numpy as np

from .._validate import real
from ..model import PFVARobot
from .base import Wrenches, _check_efficiency, _same_T, as_trajectory
from .fast import _joint_kinematics, fast_dynamics
from .loads import friction_torque, load_torque
from .modes import mode_solver


def forward_dynamics(robot: PFVARobot, phi: np.ndarray, dphi: np.ndarray, gamma: np.ndarray,
                     wrenches: Wrenches = None, *, efficiency: str = "lossless",
                     friction: bool = True, smooth: float | None = None,
                     return_lambda: bool = False, ambiguous: str = "max_dissipation"):
    """Input accelerations φ̈ from input torques: the exact reduction to one ABA call, the
    inverse of :func:`~pfva_dyn.dynamics.inverse_dynamics` for every efficiency placement.

    With Γ' = Γ − Γ_F, K = G Π⁻¹ and A = G Π⁻¹ Gᵀ (diagonal)::

        (M + A⁻¹) θ̈ = A⁻¹ K Γ' − h + Jᵀ w       (ABA with armature diag(A⁻¹))
        λ = A⁻¹ (K Γ' − θ̈),    φ̈ = Π⁻¹ (Γ' − Gᵀ λ)

    Parameters
    ----------
    robot : PFVARobot
    phi, dphi : (m,) or (T, m)
        Input angles [rad] and velocities [rad/s].
    gamma : (m,) or (T, m)
        Torques the prime movers deliver [N·m].
    wrenches : mapping frame → (6,) or (T, 6), optional
        External wrenches on the robot.
    friction : bool
        Subtract Γ_F (transmission friction and the robot's effects).
    efficiency : {"lossless", "dissertation", "power_flow"}
        The placement of the transmission losses, as in ``inverse_dynamics``; the robot's
        :class:`~pfva_dyn.model.effects.Efficiency` effects act on top. With losses the
        torque an input transmits depends on the solution; the driving/driven mode of each
        input is solved exactly (:mod:`pfva_dyn.dynamics.modes`): one ABA per mode guess,
        usually one or two.
    friction : bool
        Subtract Γ_F (transmission friction and the robot's effects).
    smooth : float, optional
        Velocity scale [rad/s] for smoothed Coulomb terms (for integration).
    return_lambda : bool
        Also return the joint torque λ (n,) or (T, n) transmitted by the differentials.
    ambiguous : {"max_dissipation", "raise"}
        With losses, when several mode assignments are consistent (possible only for a robot
        whose :attr:`~pfva_dyn.dynamics.modes.ModeSolver.well_posed` is False): take the
        most dissipative one, or raise ``ValueError``. No consistent assignment raises.

    Returns
    -------
    φ̈ : (m,) or (T, m) [rad/s²]  (and λ if asked)
    """
    m = robot.m
    lab = robot.input_names
    phi, single = as_trajectory(phi, m, "phi", lab)
    dphi, _ = as_trajectory(dphi, m, "dphi", lab)
    gamma, _ = as_trajectory(gamma, m, "gamma", lab)
    T = _same_T(phi, dphi, gamma)
    _check_efficiency(efficiency)
    if ambiguous not in ("max_dissipation", "raise"):
        raise ValueError(f"ambiguous = {ambiguous!r}; expected 'max_dissipation' or 'raise'")
    if smooth is not None:
        smooth = real("forward_dynamics", "smooth", smooth, positive=True)
    out = _forward(robot, phi, dphi, gamma, wrenches, efficiency, friction, smooth,
                   return_lambda, ambiguous, single, T)
    dd = out[0] if return_lambda else out
    if not np.all(np.isfinite(dd)):
        bad = [lab[k] for k in np.flatnonzero(~np.isfinite(np.reshape(dd, (-1, m))).any(0))]
        raise ValueError(f"forward_dynamics: the accelerations of {robot.name} ({', '.join(bad)}) "
                         "are not finite for finite states and torques: its mass matrix is "
                         "singular (a joint "
                         "that moves no inertia: massless links and a drive without rotor or "
                         "gear inertia); expected a mass on the links or an inertia on the "
                         "drive")
    return out


def _forward(robot, phi, dphi, gamma, wrenches, efficiency, friction, smooth, return_lambda,
             ambiguous, single, T):
    tr = robot.transmission
    fast = fast_dynamics(robot)
    if efficiency != "lossless" or fast.has_efficiency_effects:
        return _lossy(robot, phi, dphi, gamma, wrenches, efficiency, friction, smooth,
                      return_lambda, ambiguous, single)
    if single and not wrenches and not return_lambda and (
            not fast.has_friction or (friction and smooth is None)):
        return fast.forward(phi[0], dphi[0], gamma[0])
    if friction:
        gamma = gamma - friction_torque(robot, phi, dphi, smooth=smooth)
    del T
    th, dth, _ = _joint_kinematics(robot, phi, dphi)
    tj = fast.sW.rows(gamma)
    drive = tj
    if wrenches:
        drive = tj - load_torque(robot, th, wrenches)
    ddth = fast.aba(th, dth, drive)
    # φ̈ = Π⁻¹(Γ' − Gᵀλ) with λ = tj − diag(A⁻¹) θ̈, folded into two constant maps;
    # single-input (Gear) joints get φ̈ = θ̈ / g exactly (massless motors too).
    ddphi = fast.sP_gamma.rows(gamma)
    ddphi += fast.sP_ddth.rows(ddth)
    if not return_lambda:
        return ddphi[0] if single else ddphi
    lam = tj - ddth * tr.armature
    if single:
        return ddphi[0], lam[0]
    return ddphi, lam


def _lossy(robot, phi, dphi, gamma, wrenches, efficiency, friction, smooth, return_lambda,
           ambiguous, single):
    tr = robot.transmission
    solver = mode_solver(robot, efficiency)
    if friction:
        gamma = gamma - friction_torque(robot, phi, dphi, smooth=smooth)
    T = phi.shape[0]
    text = np.zeros((T, tr.n))
    if wrenches:
        text = load_torque(robot, phi @ tr.G.T + tr.offset, wrenches)
    dd = np.empty_like(phi)
    lam = np.empty((T, tr.n))
    q = None
    for k in range(T):
        dd[k], lam[k], q = solver.solve(phi[k], dphi[k], gamma[k], text[k], modes=q,
                                        ambiguous=ambiguous)
    if single:
        return (dd[0], lam[0]) if return_lambda else dd[0]
    return (dd, lam) if return_lambda else dd
