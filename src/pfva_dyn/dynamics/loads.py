"""Joint-space loads: external wrenches, friction and effects, efficiency scales.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..model import PFVARobot
from .base import Wrenches


def load_torque(robot: PFVARobot, theta: np.ndarray, wrenches: Wrenches) -> np.ndarray:
    """Joint torque needed to support external wrenches, τ_load = −Σ Jᵀ w.

    Parameters
    ----------
    theta : (T, n) joint angles [rad]
    wrenches : mapping frame name → (6,) or (T, 6) wrench on the robot
        (fx, fy, fz, mx, my, mz) [N, N·m], world-aligned axes at the frame origin.

    Returns
    -------
    (T, n) [N·m]
    """
    T = theta.shape[0]
    out = np.zeros((T, robot.n))
    if not wrenches:
        return out
    model, data = robot.model, robot.data
    for frame, w in wrenches.items():
        fid = robot.frame_id(frame)
        w = np.asarray(w, dtype=float)
        if w.shape == (6,):
            w = np.broadcast_to(w, (T, 6))
        if w.shape != (T, 6):
            raise ValueError(f"wrench at {frame!r} has shape {np.shape(w)}; expected (6,) or "
                             f"({T}, 6)")
        if not np.isfinite(w).all():
            t = int(np.argwhere(~np.isfinite(w))[0, 0])
            raise ValueError(f"wrench at {frame!r} is not finite at sample {t}")
        rf = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        for k in range(T):
            if not w[k].any():
                continue
            J = pin.computeFrameJacobian(model, data, theta[k], fid, rf)
            out[k] -= J.T @ w[k]
    return out


def friction_torque(robot: PFVARobot, phi: np.ndarray, dphi: np.ndarray, *,
                    smooth: float | None = None, series: bool = False) -> np.ndarray:
    """Input-side friction Γ_F (T, m) [N·m]: the transmission's viscous and Coulomb terms
    plus the robot's extra effects. ``smooth`` [rad/s] replaces sign(v) by tanh(v/smooth);
    ``series``: the rows are consecutive samples of a run (a Coulomb friction's presliding
    follows them, :meth:`~pfva_dyn.model.effects.Effect.torque`)."""
    tr = robot.transmission
    out = np.zeros_like(dphi)
    if tr.has_friction:
        if smooth:
            s = np.tanh(dphi / smooth)
            pos = np.clip(s, 0, None)
            neg = np.clip(s, None, 0)
        else:
            pos = (dphi > 0).astype(float)
            neg = -(dphi < 0).astype(float)
        out += tr.viscous * dphi + tr.coulomb_pos * pos + tr.coulomb_neg * neg
    if robot.effects:
        from ..model.effects import Efficiency, total_torque

        torque_effects = [e for e in robot.effects if not isinstance(e, Efficiency)]
        if torque_effects:
            out += total_torque(torque_effects, phi, dphi, robot.input_names, smooth=smooth,
                                series=series)
    return out


def _efficiency_effect_scale(robot: PFVARobot, transmitted: np.ndarray, dphi: np.ndarray
                             ) -> np.ndarray | None:
    """Per-sample factors (T, m) of the robot's :class:`~pfva_dyn.model.effects.Efficiency` effects
    on the torque each input transmits: 1/η_forward where it drives (τφ̇ ≥ 0), η_backdrive
    where it is driven; ``None`` when the robot has none. They are losses on top of the
    ``efficiency=`` model."""
    from ..model.effects import Efficiency

    effs = [e for e in robot.effects if isinstance(e, Efficiency)]
    if not effs:
        return None
    s = np.ones_like(transmitted)
    for e in effs:
        k = robot.transmission.index(f"{e.joint}.{e.input}")
        s[:, k] *= e.scale(transmitted[:, k], dphi[:, k])   # (the switch: 0/1, or soft)
    return s


def _no_efficiency_effects(robot: PFVARobot) -> None:
    from ..model.effects import Efficiency

    effs = [f"{e.joint}.{e.input}" for e in robot.effects if isinstance(e, Efficiency)]
    if effs:
        raise ValueError(
            f"the robot carries power-flow Efficiency effects on {effs}; forward dynamics here "
            "is lossless in the transmission (the efficiency depends on the power flow, which "
            "depends on the solution): simulate with pfva_dyn.simulate.Simulation(robot, "
            "efficiency='power_flow'), which solves the modes")


def _reflect(tr, x: np.ndarray) -> np.ndarray:
    """Gᵀ x for joint-space rows x (T, n) → (T, m).

    G has one nonzero per column (input k drives joint ``input_joint[k]`` with ratio
    ``g[k]``), so this is a gather and a scale, O(T m) instead of a dense O(T n m) product.
    """
    return x[:, tr.input_joint] * tr.g


def _power_flow_scale(tr, transmitted: np.ndarray, dphi: np.ndarray) -> np.ndarray:
    drives = transmitted * dphi >= 0.0
    return np.where(drives, 1.0 / tr.eta_forward, tr.eta_backdrive)
