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


def inverse_dynamics(robot: PFVARobot, phi: np.ndarray, dphi: np.ndarray, ddphi: np.ndarray,
                     wrenches: Wrenches = None, *, efficiency: str = "lossless",
                     friction: bool = True, series: bool = False) -> np.ndarray:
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
    series : bool
        The samples are consecutive samples of one run, in time order (a run's prediction):
        a Coulomb friction's presliding follows them (:func:`friction_torque`).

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
        out += friction_torque(robot, phi, dphi, series=series)
    return out[0] if single else out


def partitioned_inverse_dynamics(robot: PFVARobot, phi: np.ndarray, dphi: np.ndarray,
                                 ddphi: np.ndarray, wrenches: Wrenches = None, *,
                                 efficiency: str = "lossless", friction: bool = True
                                 ) -> InputTorques:
    """Input torques split into own acceleration, coupling acceleration, Coriolis and
    centripetal, gravity, external load and friction (Eq. 8.79–8.83, Fig. 8.9).

    Parameters are those of :func:`inverse_dynamics`. Per sample four joint-space vectors,
    M θ̈_v and M θ̈_f (θ̈_v, θ̈_f: the joint accelerations each input set contributes), g
    and c (:meth:`~pfva_dyn.dynamics.FastDynamics.partition_terms`: one CRBA of the model
    below a virtual translation joint, whose base-coupling block is the gravity torque, and
    one batched RNEA for c; batched RNEA passes above 64 joints). The split onto the inputs
    is one gather and one scale of all four (each input sees its joint's row times its
    ratio).

    Returns
    -------
    InputTorques
        Components (m,) or (T, m) that sum to :func:`inverse_dynamics`' result.
    """
    _check_efficiency(efficiency)
    m, tr = robot.m, robot.transmission
    lab = robot.input_names
    phi, single = as_trajectory(phi, m, "phi", lab)
    dphi, _ = as_trajectory(dphi, m, "dphi", lab)
    ddphi, _ = as_trajectory(ddphi, m, "ddphi", lab)
    T = _same_T(phi, dphi, ddphi)
    fast = fast_dynamics(robot)
    th, dth, ddth_v, ddth_f = fast.split_kinematics(phi, dphi, ddphi)
    idx, scale, pidx, pscale = fast.partition_maps()
    # [own | coupling | coriolis | gravity] joint parts, (T, 4m): one gather, one scale
    R = np.take(fast.partition_terms(th, dth, ddth_v, ddth_f), idx, axis=1)
    R *= scale
    own, coup, cor, gra = R[:, :m], R[:, m:2 * m], R[:, 2 * m:3 * m], R[:, 3 * m:]
    load = _reflect(tr, load_torque(robot, th, wrenches)) if wrenches else np.zeros((T, m))
    if efficiency == "dissertation":
        gra *= tr.eta_backdrive
        load *= tr.eta_backdrive
    elif efficiency == "power_flow":
        s = _power_flow_scale(tr, own + coup + cor + gra + load, dphi)
        R.reshape(T, 4, m)[...] *= s[:, None, :]
        load *= s
    if robot.effects:
        s = _efficiency_effect_scale(robot, own + coup + cor + gra + load, dphi)
        if s is not None:
            R.reshape(T, 4, m)[...] *= s[:, None, :]
            load *= s
    # Π_M φ̈: the diagonal is the own term, the gear-train cross term I_vf the coupling
    if pidx is not None:
        pi = ddphi[:, pidx]
        pi *= pscale
        R[:, :2 * m] += pi
    else:
        own += ddphi * np.diag(tr.Pi)
        coup += fast.sPi_off.rows(ddphi)
    fr = friction_torque(robot, phi, dphi) if friction else np.zeros((T, m))
    res = InputTorques(own, coup, cor, gra, load, fr, names=lab, n=robot.n,
                       efficiency=efficiency)
    return res._single() if single else res


def joint_torque_from_inputs(robot: PFVARobot, gamma: np.ndarray) -> np.ndarray:
    """Joint torque the armature-equivalent drive applies, A⁻¹ K Γ' (..., m) → (..., n)."""
    return gamma @ robot.transmission.W.T
