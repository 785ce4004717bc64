"""Tasks: the mechanical finishing task of Appendix D on the planar 3R arm.

The tool moves 0.5 m down a surface inclined at 30° at 10 mm/s, holding the tool
orientation of the start pose θ₀ = (75°, −20°, −50°). Contact (Eq. D.1–D.2): normal force
40 N, tangential (friction) force 0.3 × 40 = 12 N opposing the motion, and hard spots
adding F = −B v_t with B = 0.5 for 10–15 s and 1.5 for 40–45 s.

Readings chosen where the source is ambiguous (design note §4)
--------------------------------------------------------------
* v_t in B·v_t is in mm/s (a 15 N step at 40 s): the published torque changes imply it.
* The path runs down and to the left, direction (−cos 30°, −sin 30°), from the start pose's
  tool point (0.755, 0.922) m; the surface's outward normal is (−sin 30°, cos 30°) (the part
  lies below the path), so the normal force on the tool is 40 N along it.
* The contact moment is zero. The seed does not give its speed profile: the 10 mm/s is
  reached and left with 0.1 s quintic ramps (the task lasts 50.1 s). With this ramp the
  case-2 J1 acceleration torque peaks at ≈ 1.71 N·m per input at the start, against the
  seed's "approximately 1.75 N·m for J1 at initial condition" (Fig. 8.17); a 1 s ramp
  would give 0.17 N·m. The ramp changes the hard-spot steps by < 0.3 %.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..dynamics import InputTorques, partitioned_inverse_dynamics
from ..dynamics.kinematics import inverse_velocity, solve_ik, task_to_joint
from ..model import PFVARobot, arm3r

__all__ = ["FinishingTask", "FinishingResult", "run_finishing_task"]


def _quintic_ramp(t: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """s(t) of a rest-to-unit-speed ramp: position, speed, acceleration (speed 0 → 1)."""
    x = np.clip(t / T, 0.0, 1.0)
    v = 10 * x**3 - 15 * x**4 + 6 * x**5
    a = (30 * x**2 - 60 * x**3 + 30 * x**4) / T
    p = T * (2.5 * x**4 - 3 * x**5 + x**6) + np.clip(t - T, 0.0, None)
    return p, v, a


@dataclass(frozen=True)
class FinishingTask:
    """Parameters of the Appendix D finishing task (SI units unless stated).

    Attributes
    ----------
    theta0_deg : start configuration [deg]
    incline_deg : surface inclination δ [deg]
    distance : path length [m]
    speed : tool speed along the surface [m/s]
    ramp : duration of the smooth start and stop [s]
    normal_force : F_n [N]
    friction_coefficient : μ_t, tangential force μ_t F_n [N]
    hard_spots : ((t_start, t_end, B), ...) with F = B·v_t, v_t in mm/s [N/(mm/s)]
    dt : sample step [s]
    """

    theta0_deg: tuple[float, float, float] = (75.0, -20.0, -50.0)
    incline_deg: float = 30.0
    distance: float = 0.5
    speed: float = 0.010
    ramp: float = 0.1
    normal_force: float = 40.0
    friction_coefficient: float = 0.3
    hard_spots: tuple[tuple[float, float, float], ...] = ((10.0, 15.0, 0.5), (40.0, 45.0, 1.5))
    dt: float = 0.01

    @property
    def direction(self) -> np.ndarray:
        """Unit path direction in the arm plane, (−cos δ, −sin δ)."""
        d = np.deg2rad(self.incline_deg)
        return np.array([-np.cos(d), -np.sin(d)])

    @property
    def normal(self) -> np.ndarray:
        """Outward surface normal (towards the tool), (−sin δ, cos δ)."""
        d = np.deg2rad(self.incline_deg)
        return np.array([-np.sin(d), np.cos(d)])

    @property
    def duration(self) -> float:
        """Task duration [s]: distance/speed plus one ramp time."""
        return self.distance / self.speed + self.ramp

    def path(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Arc length s(t) [m], speed [m/s] and acceleration [m/s²] along the surface."""
        t = np.asarray(t, dtype=float)
        Tc = self.distance / self.speed - self.ramp       # time at full speed
        p1, v1, a1 = _quintic_ramp(t, self.ramp)
        p2, v2, a2 = _quintic_ramp(t - self.ramp - Tc, self.ramp)
        s = self.speed * (p1 - p2)
        v = self.speed * (v1 - v2)
        a = self.speed * (a1 - a2)
        return s, v, a

    def damping(self, t: np.ndarray) -> np.ndarray:
        """Hard-spot coefficient B(t) [N/(mm/s)]."""
        t = np.asarray(t, dtype=float)
        B = np.zeros_like(t)
        for t0, t1, b in self.hard_spots:
            B = np.where((t >= t0) & (t < t1), b, B)
        return B

    def contact_force(self, t: np.ndarray, v_t: np.ndarray) -> np.ndarray:
        """Force of the part on the tool (T, 2) [N]: normal + friction + hard spot.

        ``v_t`` is the tool speed along the path [m/s] (≥ 0); friction and the hard spot
        oppose the motion, the friction only while the tool moves.
        """
        t = np.asarray(t, dtype=float)
        v = np.asarray(v_t, dtype=float)
        moving = (v > 0).astype(float)
        tang = self.friction_coefficient * self.normal_force * moving + self.damping(t) * v * 1e3
        return self.normal_force * self.normal[None, :] - tang[:, None] * self.direction[None, :]


@dataclass
class FinishingResult:
    """Trajectory and partitioned input torques of the finishing task for one design.

    Attributes
    ----------
    t : (T,) [s]
    theta, dtheta, ddtheta : (T, 3) joint motion
    phi, dphi, ddphi : (T, 6) input motion (pseudo-inverse, zero null-space motion)
    tool : (T, 2) tool-point path [m]
    force : (T, 2) contact force on the tool [N]
    torques : InputTorques (T, 6) by component
    robot : the PFVARobot used
    """

    t: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    ddtheta: np.ndarray
    phi: np.ndarray
    dphi: np.ndarray
    ddphi: np.ndarray
    tool: np.ndarray
    force: np.ndarray
    torques: InputTorques
    robot: PFVARobot

    def component(self, name: str, role: str) -> np.ndarray:
        """(T, 3) component ``name`` (own, coupling, acceleration, coriolis, gravity, load,
        friction, total) of the ``role`` ∈ {"va", "fa"} input of each joint."""
        n = self.robot.n
        x = getattr(self.torques, name)
        return x[:, :n] if role == "va" else x[:, n:]

    def load_step(self, t_step: float = 40.0) -> np.ndarray:
        """Change of the load torque at ``t_step`` on (VA, FA) of each joint, (2, 3) [N·m]:
        the sample at ``t_step`` minus the linear extrapolation of the two before (which
        removes the slow drift of the load torque as the arm moves)."""
        k = int(np.searchsorted(self.t, t_step - 1e-9))
        if k <= 1 or k >= len(self.t):
            raise ValueError(f"t_step = {t_step} is outside the task (0, {self.t[-1]}]")
        L = self.torques.load
        d = L[k] - (2 * L[k - 1] - L[k - 2])
        n = self.robot.n
        return np.stack([d[:n], d[n:]])


def run_finishing_task(robot: PFVARobot | int = 3, task: FinishingTask | None = None, *,
                       efficiency: str = "dissertation") -> FinishingResult:
    """Inverse kinematics onto the VA and FA inputs and partitioned inverse dynamics of the
    finishing task.

    Parameters
    ----------
    robot : PFVARobot or int
        The 3R arm, or a design case number (1, 2, 3) of :func:`pfva_dyn.model.arm3r.robot`.
    task : FinishingTask, optional
    efficiency : efficiency placement (default the dissertation's, to reproduce its figures)
    """
    if not isinstance(robot, PFVARobot):
        robot = arm3r.robot(int(robot))
    task = task or FinishingTask()
    t = np.arange(0.0, task.duration + 0.5 * task.dt, task.dt)
    s, v, a = task.path(t)
    th0 = np.deg2rad(np.asarray(task.theta0_deg))
    tool_frame = robot.tool_frame or "tool"
    fid = robot.frame_id(tool_frame)
    import pinocchio as pin

    pin.framesForwardKinematics(robot.model, robot.data, th0)
    p0 = robot.data.oMf[fid].translation.copy()
    R0 = robot.data.oMf[fid].rotation.copy()
    d = task.direction
    pos = np.tile(p0, (len(t), 1))
    pos[:, :2] += s[:, None] * d[None, :]
    theta = solve_ik(robot, pos, R0, q0=th0, frame=tool_frame, rows=(0, 1, 5))
    xd = np.zeros((len(t), 3))
    xdd = np.zeros((len(t), 3))
    xd[:, :2] = v[:, None] * d
    xdd[:, :2] = a[:, None] * d
    dth, ddth = task_to_joint(robot, theta, xd, xdd, frame=tool_frame, rows=(0, 1, 5))
    phi = inverse_velocity(robot, theta - robot.transmission.offset)
    dphi = inverse_velocity(robot, dth)
    ddphi = inverse_velocity(robot, ddth)
    F = task.contact_force(t, v)
    w = np.zeros((len(t), 6))
    w[:, :2] = F
    torques = partitioned_inverse_dynamics(robot, phi, dphi, ddphi, {tool_frame: w},
                                           efficiency=efficiency)
    return FinishingResult(t, theta, dth, ddth, phi, dphi, ddphi, pos[:, :2], F, torques, robot)
