"""The robot's environment in simulation: obstacles and external loads.

Every element maps the time and the joint state to a *load* on the links, returned as the
joint torque the drives must supply to support it (``τ_load``, the static load of Eq. 6.32:
the inputs see ``Gᵀ τ_load``), plus the contact quantities to record. Elements are plain
objects with validated parameters:

* :class:`JointObstacle` — a unilateral spring–damper stop at a joint angle (Eq. 6.33,
  Example 6.4/6.5), ``τ_o = K (θ − θ_ob) + B θ̇`` while in contact;
* :class:`FrameObstacle` — a unilateral spring–damper plane touched by a frame origin;
* :class:`ExternalWrench` — a time-varying wrench on a frame;
* :class:`JointLoad` — a time-varying torque on a joint (e.g. a load motor).

Each element that records contact values names their units (``contact_units(robot)``:
N·m, or N for a force or a prismatic joint's torque); :class:`~.results.Result` keeps them
in ``meta["contact_units"]`` and plots one panel per unit.

Sign conventions: wrenches are (fx, fy, fz, mx, my, mz) [N, N·m], world-aligned axes at the
frame origin, applied *on* the robot (as in :mod:`pfva_dyn.dynamics`); ``τ_load = −Jᵀ w``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from .._validate import real as _num

__all__ = ["EnvironmentLoad", "JointObstacle", "FrameObstacle", "ExternalWrench", "JointLoad",
           "environment_load", "joint_unit"]


@dataclass
class EnvironmentLoad:
    """What the environment does at one instant.

    Attributes
    ----------
    tau : (n,) array
        Joint torque the drives must supply to support the loads, τ_load [N·m].
    wrenches : dict frame → (6,) array
        Wrenches on the robot (for export), [N, N·m].
    contact : dict name → float
        Contact force [N] or torque [N·m] of each obstacle (≥ 0, 0 when not touching).
    """

    tau: np.ndarray
    wrenches: dict[str, np.ndarray]
    contact: dict[str, float]


def joint_unit(robot: Any, joint: str) -> str:
    """Unit of a torque at ``joint``: ``"N"`` on a prismatic joint, else ``"N·m"``."""
    from ..model import is_prismatic

    return "N" if is_prismatic(robot.model, joint) else "N·m"


class JointObstacle:
    """A compliant stop at a joint (Eq. 6.33): ``τ_o = K (θ − θ_ob) + B (θ̇ − θ̇_ob)``.

    The stop is unilateral: it acts only while the joint is past ``position`` on the side
    ``side`` and never pulls (τ_o is clipped to push the joint back). θ̇_ob = 0 (stationary
    obstacle, as in the seed).

    Parameters
    ----------
    joint : str
        URDF joint name.
    position : float
        Contact angle θ_ob [rad].
    stiffness : float
        K_ob [N·m/rad], > 0 (Example 6.4: 94,000, an ATI Gamma F/T sensor).
    damping : float
        B_ob [N·m·s/rad], ≥ 0.
    side : {+1, −1}
        +1: contact for θ > θ_ob (approached with θ̇ > 0); −1: for θ < θ_ob.
    lever : float
        Moment arm [m] to express the contact torque as a force at the link tip (the seed
        uses the link length 0.5 m); only for the recorded ``<name>.force``.
    name : str
        Key in the results' contact records.
    """

    def __init__(self, joint: str, position: float, stiffness: float, damping: float = 0.0,
                 side: int = 1, lever: float = 1.0, name: str | None = None) -> None:
        o = f"JointObstacle({joint!r})"
        if side not in (1, -1):
            raise ValueError(f"{o}: side = {side!r}; expected +1 or -1")
        self.joint = joint
        self.position = _num(o, "position", position)
        self.stiffness = _num(o, "stiffness", stiffness, positive=True)
        self.damping = _num(o, "damping", damping, nonneg=True)
        self.side = side
        self.lever = _num(o, "lever", lever, positive=True)
        self.name = name or f"obstacle.{joint}"
        self._j: int | None = None

    def bind(self, robot: Any) -> None:
        """Resolve the joint index on ``robot`` (clear error for an unknown joint)."""
        if self.joint not in robot.joint_names:
            raise KeyError(f"JointObstacle: unknown joint {self.joint!r}; joints are "
                           f"{list(robot.joint_names)}")
        self._j = robot.joint_names.index(self.joint)

    def contact_units(self, robot: Any) -> dict[str, str]:
        """Units of the recorded contact values: the joint's torque (N·m, N on a prismatic
        joint) and ``<name>.force`` [N]."""
        return {self.name: joint_unit(robot, self.joint), self.name + ".force": "N"}

    def gap(self, theta: np.ndarray) -> float:
        """Signed distance to contact [rad]: > 0 free, ≤ 0 in contact."""
        assert self._j is not None, "call bind(robot) first"
        return float(self.side * (self.position - theta[self._j]))

    def torque(self, theta: np.ndarray, dtheta: np.ndarray) -> float:
        """Contact torque magnitude [N·m] (≥ 0)."""
        assert self._j is not None, "call bind(robot) first"
        pen = self.side * (theta[self._j] - self.position)
        if pen <= 0.0:
            return 0.0
        return max(0.0, self.stiffness * pen + self.damping * self.side * dtheta[self._j])

    def stored_energy(self, robot: Any, theta: np.ndarray) -> float:
        """Energy in the compressed spring, ½ K (θ − θ_ob)² in contact [J] (the energy
        watchdog counts the stop as a spring, not as a source of work)."""
        pen = self.side * (theta[self._j] - self.position)
        return 0.5 * self.stiffness * pen * pen if pen > 0.0 else 0.0

    def damper_torque(self, robot: Any, theta: np.ndarray, dtheta: np.ndarray) -> np.ndarray:
        """The part (n,) of this stop's τ_load that is not its spring's (the damper, and the
        clipping that keeps it from pulling): its work is what the stop dissipates."""
        out = np.zeros(len(theta))
        pen = self.side * (theta[self._j] - self.position)
        if pen > 0.0:
            out[self._j] = self.side * (self.torque(theta, dtheta) - self.stiffness * pen)
        return out

    def apply(self, t: float, robot: Any, theta: np.ndarray, dtheta: np.ndarray,
              out: EnvironmentLoad) -> None:
        """Add this obstacle's load to ``out``."""
        f = self.torque(theta, dtheta)
        out.tau[self._j] += self.side * f
        out.contact[self.name] = f
        out.contact[self.name + ".force"] = f / self.lever


class FrameObstacle:
    """A compliant plane touched by the origin of a frame.

    Contact when the frame origin p is behind the plane through ``point`` with outward unit
    normal ``normal``: penetration δ = (point − p)·n > 0. The force on the robot is
    ``F = max(0, K δ − B v·n) n`` at the frame origin (never pulls).

    Parameters
    ----------
    frame : str
        Frame name of the model.
    point : 3 floats
        A point of the plane, world frame [m].
    normal : 3 floats
        Outward normal (towards the free side), normalised internally.
    stiffness : float
        K [N/m], > 0.
    damping : float
        B [N·s/m], ≥ 0.
    name : str
        Key in the contact records.
    """

    def __init__(self, frame: str, point: Sequence[float], normal: Sequence[float],
                 stiffness: float, damping: float = 0.0, name: str | None = None) -> None:
        o = f"FrameObstacle({frame!r})"
        p = np.asarray(point, dtype=float)
        nv = np.asarray(normal, dtype=float)
        if p.shape != (3,) or not np.isfinite(p).all():
            raise ValueError(f"{o}: point = {point!r}; expected 3 finite numbers [m]")
        if nv.shape != (3,) or not np.isfinite(nv).all() or np.linalg.norm(nv) == 0:
            raise ValueError(f"{o}: normal = {normal!r}; expected a nonzero 3-vector")
        self.frame = frame
        self.point = p
        self.normal = nv / np.linalg.norm(nv)
        self.stiffness = _num(o, "stiffness", stiffness, positive=True)
        self.damping = _num(o, "damping", damping, nonneg=True)
        self.name = name or f"obstacle.{frame}"
        self._fid: int | None = None

    def bind(self, robot: Any) -> None:
        """Resolve the frame id on ``robot``."""
        self._fid = robot.frame_id(self.frame)

    def contact_units(self, robot: Any) -> dict[str, str]:
        """Unit of the recorded contact value: the normal force [N]."""
        return {self.name: "N"}

    def _kin(self, robot: Any, theta: np.ndarray, dtheta: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
        model, data = robot.model, robot.data
        J = np.asarray(pin.computeFrameJacobian(model, data, theta, self._fid,
                                                pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
                       ).reshape(6, model.nv)   # Pinocchio squeezes (6, 1) to (6,)
        p = data.oMf[self._fid].translation.copy()
        return p, J

    def gap(self, robot: Any, theta: np.ndarray) -> float:
        """Signed distance of the frame origin to the plane [m]: > 0 free."""
        p, _ = self._kin(robot, theta, np.zeros_like(theta))
        return float((p - self.point) @ self.normal)

    def stored_energy(self, robot: Any, theta: np.ndarray) -> float:
        """Energy in the compressed plane, ½ K δ² in contact [J]."""
        pen = -self.gap(robot, theta)
        return 0.5 * self.stiffness * pen * pen if pen > 0.0 else 0.0

    def damper_torque(self, robot: Any, theta: np.ndarray, dtheta: np.ndarray) -> np.ndarray:
        """The part (n,) of this plane's τ_load that is not its spring's (see
        :meth:`JointObstacle.damper_torque`)."""
        p, J = self._kin(robot, theta, dtheta)
        pen = float((self.point - p) @ self.normal)
        if pen <= 0.0:
            return np.zeros(len(theta))
        vn = float((J[:3] @ dtheta) @ self.normal)
        f = max(0.0, self.stiffness * pen - self.damping * vn)
        return -(J[:3].T @ self.normal) * (f - self.stiffness * pen)

    def apply(self, t: float, robot: Any, theta: np.ndarray, dtheta: np.ndarray,
              out: EnvironmentLoad) -> None:
        """Add this obstacle's load to ``out``."""
        p, J = self._kin(robot, theta, dtheta)
        pen = float((self.point - p) @ self.normal)
        f = 0.0
        if pen > 0.0:
            vn = float((J[:3] @ dtheta) @ self.normal)
            f = max(0.0, self.stiffness * pen - self.damping * vn)
        w = np.zeros(6)
        w[:3] = f * self.normal
        if f:
            out.tau -= J.T @ w
        out.wrenches[self.frame] = out.wrenches.get(self.frame, np.zeros(6)) + w
        out.contact[self.name] = f


class ExternalWrench:
    """A time-varying wrench on a frame.

    Parameters
    ----------
    frame : str
        Frame name.
    wrench : callable t → (6,) or a constant (6,) array
        (fx, fy, fz, mx, my, mz) [N, N·m] on the robot, world-aligned at the frame origin.
    """

    def __init__(self, frame: str, wrench: Callable[[float], Any] | Sequence[float]) -> None:
        self.frame = frame
        if callable(wrench):
            self._fn = wrench
        else:
            w = np.asarray(wrench, dtype=float)
            if w.shape != (6,) or not np.isfinite(w).all():
                raise ValueError(f"ExternalWrench({frame!r}): wrench = {wrench!r}; expected 6 "
                                 "finite numbers or a callable t -> (6,)")
            self._fn = lambda t, w=w: w
        self._fid: int | None = None

    def bind(self, robot: Any) -> None:
        """Resolve the frame id on ``robot``."""
        self._fid = robot.frame_id(self.frame)

    def apply(self, t: float, robot: Any, theta: np.ndarray, dtheta: np.ndarray,
              out: EnvironmentLoad) -> None:
        """Add this wrench's load to ``out``; raises on a non-finite wrench."""
        w = np.asarray(self._fn(t), dtype=float)
        if w.shape != (6,) or not np.isfinite(w).all():
            raise ValueError(f"ExternalWrench({self.frame!r}) at t = {t:.6g} s returned {w!r}; "
                             "expected 6 finite numbers")
        if w.any():
            J = np.asarray(pin.computeFrameJacobian(robot.model, robot.data, theta, self._fid,
                                                    pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
                           ).reshape(6, robot.model.nv)
            out.tau -= J.T @ w
        out.wrenches[self.frame] = out.wrenches.get(self.frame, np.zeros(6)) + w


class JointLoad:
    """A time-varying torque applied *on* a joint by its environment (e.g. a load motor).

    Parameters
    ----------
    joint : str
        URDF joint name.
    torque : callable (t, θ, θ̇) → float, or a constant
        Torque on the joint [N·m]; the drives must supply its negative.
    name : str
        Key in the contact records.
    """

    def __init__(self, joint: str, torque: Callable[..., float] | float,
                 name: str | None = None) -> None:
        self.joint = joint
        self._fn = torque if callable(torque) else (lambda t, th, dth, c=float(torque): c)
        self.name = name or f"load.{joint}"
        self._j: int | None = None

    def bind(self, robot: Any) -> None:
        """Resolve the joint index."""
        if self.joint not in robot.joint_names:
            raise KeyError(f"JointLoad: unknown joint {self.joint!r}; joints are "
                           f"{list(robot.joint_names)}")
        self._j = robot.joint_names.index(self.joint)

    def contact_units(self, robot: Any) -> dict[str, str]:
        """Unit of the recorded value: the joint's torque (N·m, N on a prismatic joint)."""
        return {self.name: joint_unit(robot, self.joint)}

    def apply(self, t: float, robot: Any, theta: np.ndarray, dtheta: np.ndarray,
              out: EnvironmentLoad) -> None:
        """Add this load to ``out``."""
        f = float(self._fn(t, theta, dtheta))
        if not math.isfinite(f):
            raise ValueError(f"JointLoad({self.joint!r}) at t = {t:.6g} s returned {f!r}")
        out.tau[self._j] -= f
        out.contact[self.name] = f


def environment_load(elements: Sequence[Any], t: float, robot: Any, theta: np.ndarray,
                     dtheta: np.ndarray) -> EnvironmentLoad:
    """Sum the loads of all environment elements at one instant (elements must be bound)."""
    out = EnvironmentLoad(np.zeros(robot.n), {}, {})
    for e in elements:
        e.apply(t, robot, theta, dtheta, out)
    return out
