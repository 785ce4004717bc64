"""Partitioned inverse dynamics on RNEA, load and friction torques, efficiency placements.
"""

from __future__ import annotations

import numpy as np

from ..model import PFVARobot
from .base import InputTorques, Wrenches, _check_efficiency, _same_T, as_trajectory
from .fast import _joint_kinematics, fast_dynamics
from .loads import (
    _efficiency_effect_scale,
    _power_flow_scale,
    _reflect,
    friction_torque,
    load_torque,
)

# Up to this many joints the partition takes M θ̈_v, M θ̈_f from one CRBA per sample (its
# O(n²) cost is at or below two RNEA passes there; benchmarks/README.md has the figures).
_CRBA_MIN_N, _CRBA_MAX_N = 5, 16        # below 5 the batched RNEA's low call overhead wins


def inverse_dynamics(robot: PFVARobot, phi: np.ndarray, dphi: np.ndarray, ddphi: np.ndarray,
                     wrenches: Wrenches = None, *, efficiency: str = "lossless",
                     friction: bool = True) -> np.ndarray:
    """Input torques Γ for given input motions: one RNEA pass per sample.

    Parameters
    ----------
    robot : PFVARobot
    phi, dphi, ddphi : (m,) or (T, m)
        Input angles [rad], velocities [rad/s], accelerations [rad/s²].
    wrenches : mapping frame → (6,) or (T, 6), optional
        External wrenches on the robot (see module docstring).
    efficiency : {"lossless", "dissertation", "power_flow"}
        Where transmission losses go; see the module docstring.
    friction : bool
        Include Γ_F.

    Returns
    -------
    Γ : (m,) or (T, m) [N·m], inputs ordered as ``robot.input_names``.
    """
    _check_efficiency(efficiency)
    m, tr = robot.m, robot.transmission
    lab = robot.input_names
    phi, single = as_trajectory(phi, m, "phi", lab)
    dphi, _ = as_trajectory(dphi, m, "dphi", lab)
    ddphi, _ = as_trajectory(ddphi, m, "ddphi", lab)
    T = _same_T(phi, dphi, ddphi)
    del T
    th, dth, ddth = _joint_kinematics(robot, phi, dphi, ddphi)
    fast = fast_dynamics(robot)
    tau = fast.rnea(th, dth, ddth)
    static = load_torque(robot, th, wrenches) if wrenches else None
    if efficiency == "dissertation":
        grav = fast.gravity(th)
        st = grav if static is None else grav + static
        out = _reflect(tr, tau - grav) + _reflect(tr, st) * tr.eta_backdrive
    else:
        if static is not None:
            tau += static
        out = _reflect(tr, tau)
        if efficiency == "power_flow":
            out *= _power_flow_scale(tr, out, dphi)
    if robot.effects:
        sc = _efficiency_effect_scale(robot, out, dphi)
        if sc is not None:
            out *= sc
    out += fast.sPi.rows(ddphi)
    if friction:
        out += friction_torque(robot, phi, dphi)
    return out[0] if single else out


def partitioned_inverse_dynamics(robot: PFVARobot, phi: np.ndarray, dphi: np.ndarray,
                                 ddphi: np.ndarray, wrenches: Wrenches = None, *,
                                 efficiency: str = "lossless", friction: bool = True
                                 ) -> InputTorques:
    """Input torques split into own acceleration, coupling acceleration, Coriolis and
    centripetal, gravity, external load and friction (Eq. 8.79–8.83, Fig. 8.9).

    Parameters are those of :func:`inverse_dynamics`. Per sample: g(θ) (generalized
    gravity), c + g = RNEA(θ, θ̇, 0) (batched), and the acceleration terms M θ̈_v, M θ̈_f of
    the joint accelerations each input set contributes: from 5 to 16 joints from one CRBA and
    batched products, above as M θ̈_x = RNEA(θ, 0, θ̈_x) without gravity (two more O(n)
    passes, M never formed). The split onto the inputs is vectorized.

    Returns
    -------
    InputTorques
        Components (m,) or (T, m) that sum to :func:`inverse_dynamics`' result.
    """
    _check_efficiency(efficiency)
    m, n, tr = robot.m, robot.n, robot.transmission
    lab = robot.input_names
    phi, single = as_trajectory(phi, m, "phi", lab)
    dphi, _ = as_trajectory(dphi, m, "dphi", lab)
    ddphi, _ = as_trajectory(ddphi, m, "ddphi", lab)
    T = _same_T(phi, dphi, ddphi)
    th, dth, _ = _joint_kinematics(robot, phi, dphi)
    fast = fast_dynamics(robot)
    # θ̈ contributed by the VA (primary) set and by the FA set.
    ddth_v = ddphi[:, :n] * tr.g[:n]
    ddth_f = fast.sG.rows(ddphi) - ddth_v
    if _CRBA_MIN_N <= n <= _CRBA_MAX_N:
        # small arms: one CRBA per sample and batched products beat two more RNEA passes
        grav, M = fast.gravity_and_mass(th)
        Mv = np.einsum("tij,tj->ti", M, ddth_v)
        Mf = np.einsum("tij,tj->ti", M, ddth_f)
    else:
        grav = fast.gravity(th)
        Mv = fast.rnea(th, None, ddth_v, gravity=False)
        Mf = fast.rnea(th, None, ddth_f, gravity=False)
    cor = fast.rnea(th, dth, None, gravity=False) if T >= 4 else \
        fast.rnea(th, dth, None) - grav
    # own / coupling: the VA set sees M θ̈_v as its own term, the FA set M θ̈_f
    g, fj = tr.g, tr.input_joint[n:]
    own = np.empty((T, m))
    coup = np.empty((T, m))
    np.multiply(Mv, g[:n], out=own[:, :n])
    np.multiply(Mf[:, fj], g[n:], out=own[:, n:])
    np.multiply(Mf, g[:n], out=coup[:, :n])
    np.multiply(Mv[:, fj], g[n:], out=coup[:, n:])
    cor = _reflect(tr, cor)
    gra = _reflect(tr, grav)
    load = _reflect(tr, load_torque(robot, th, wrenches)) if wrenches else np.zeros((T, m))
    if efficiency == "dissertation":
        gra *= tr.eta_backdrive
        load *= tr.eta_backdrive
    elif efficiency == "power_flow":
        s = _power_flow_scale(tr, own + coup + cor + gra + load, dphi)
        own, coup, cor, gra, load = own * s, coup * s, cor * s, gra * s, load * s
    if robot.effects:
        s = _efficiency_effect_scale(robot, own + coup + cor + gra + load, dphi)
        if s is not None:
            own, coup, cor, gra, load = own * s, coup * s, cor * s, gra * s, load * s
    pd = np.diag(tr.Pi)
    own += ddphi * pd
    coup += fast.sPi_off.rows(ddphi)
    fr = friction_torque(robot, phi, dphi) if friction else np.zeros((T, m))
    res = InputTorques(own, coup, cor, gra, load, fr, names=lab, n=n, efficiency=efficiency)
    return res._single() if single else res


def joint_torque_from_inputs(robot: PFVARobot, gamma: np.ndarray) -> np.ndarray:
    """Joint torque the armature-equivalent drive applies, A⁻¹ K Γ' (..., m) → (..., n)."""
    return gamma @ robot.transmission.W.T
