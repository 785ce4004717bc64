"""Tasks of a design study, reduced once to joint-space signals (:class:`TaskData`).

Three kinds:

* ``"finishing"``: the Appendix D finishing task (planar 3R arm). The disturbance is the
  hard-spot force step at 40 s; its joint-torque response is the change of the load torque
  at that sample less the linear extrapolation of the two before (as
  :meth:`FinishingResult.load_step`), so a design's FA response is its FA load step [N·m].
* ``"fourier"``: an exciting Fourier trajectory for any robot
  (:func:`pfva_dyn.dynamics.exciting_trajectory` of the robot's own transmission, mapped to
  the joints). Disturbance: unit forces along x, y, z at the tool frame; the response of
  joint j is the RMS over the trajectory and the three directions of (Jᵀ e_d)_j [N·m/N].
* a file in the measurement format: joint angles from ``J.q`` (or the inputs' angles through
  the transmission), velocities and accelerations from the file or estimated
  (:func:`pfva_dyn.measure.estimate_derivatives`), wrenches from ``wrench.F.*`` columns.
  Disturbance as for ``"fourier"`` at the first wrench frame, else the tool frame.

Only the joint motion is kept: each design moves its inputs by the minimum-norm inverse
(zero null-space motion), as Sec. 8.6 does.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from ..dynamics import exciting_trajectory, fast_dynamics, load_torque
from ..dynamics.kinematics import frame_jacobian
from ..model import PFVARobot
from .objectives import TaskData
from .tasks import FinishingTask, run_finishing_task

__all__ = ["check_finishing_robot", "finishing_task_data", "fourier_task_data",
           "file_task_data", "joint_task_data", "mass_matrices", "default_design_torque",
           "TASK_KINDS"]

TASK_KINDS = ("finishing", "fourier")


def _weights(t: np.ndarray) -> np.ndarray:
    """Trapezoid weights: ∫ f dt ≈ f @ w."""
    if len(t) < 2:
        return np.ones_like(t)
    d = np.diff(t)
    w = np.zeros_like(t)
    w[:-1] += 0.5 * d
    w[1:] += 0.5 * d
    return w


def default_design_torque(robot: PFVARobot, tau: np.ndarray | None = None) -> np.ndarray:
    """Joint design torques τ_D [N·m]: the URDF effort limits where finite and positive,
    else the task's peak |joint torque| (Sec. 8.6.3 sizes the 3R arm from the task's torque
    requirement; its URDF carries the resulting 150, 100, 40 N·m)."""
    lim = np.asarray(robot.model.effortLimit, dtype=float)[: robot.n]
    if tau is None:
        tau = np.zeros((1, robot.n))
    peak = np.abs(tau).max(0)
    return np.where(np.isfinite(lim) & (lim > 0), lim, np.maximum(peak, 1e-9))


def mass_matrices(robot: PFVARobot, theta: np.ndarray) -> np.ndarray:
    """M(θ) (T, n, n) by CRBA (symmetric), for :func:`~.objectives.design_torques`."""
    import pinocchio as pin

    out = np.empty((theta.shape[0], robot.n, robot.n))
    for k, q in enumerate(theta):
        M = pin.crba(robot.model, robot.data, q)
        out[k] = np.triu(M) + np.triu(M, 1).T
    return out


def _check_design_torque(robot: PFVARobot, design_torque: Sequence[float] | np.ndarray | None,
                         tau: np.ndarray) -> np.ndarray:
    if design_torque is None:
        return default_design_torque(robot, tau)
    d = np.asarray(design_torque, dtype=float).ravel()
    if d.shape != (robot.n,) or not np.all(np.isfinite(d)) or np.any(d <= 0):
        raise ValueError(f"design_torque = {d.tolist()}; expected {robot.n} positive numbers "
                         f"[N m], one per joint {list(robot.joint_names)}")
    return d


def joint_task_data(robot: PFVARobot, t: np.ndarray, theta: np.ndarray, dtheta: np.ndarray,
                    ddtheta: np.ndarray, wrenches: Mapping[str, np.ndarray] | None = None, *,
                    name: str = "task", frame: str | None = None,
                    rows: Sequence[int] = (0, 1, 2), response: np.ndarray | None = None,
                    response_unit: str = "N m/N", reference: int = 0,
                    design_torque: Sequence[float] | None = None,
                    info: dict | None = None) -> TaskData:
    """Joint-space signals of a joint trajectory (any robot): the Pinocchio work of a study.

    Parameters
    ----------
    t : (T,) [s]; theta, dtheta, ddtheta : (T, n) joint motion
    wrenches : frame → (T, 6) external wrenches on the robot (world-aligned, at the frame)
    frame : disturbance / GRSF frame (default the robot's tool frame)
    rows : task rows of the frame Jacobian for the GRSF and the unit-force disturbance
    response : (n,) joint-torque response to the disturbance; default the RMS of (Jᵀ e_d)_j
        over the trajectory and unit forces e_d along the translational ``rows``
    reference : sample index of the GRSF reference pose
    design_torque : (n,) joint design torques τ_D [N·m]; default :func:`default_design_torque`
    """
    n = robot.n
    th = np.ascontiguousarray(theta, dtype=float)
    dth = np.ascontiguousarray(dtheta, dtype=float)
    ddth = np.ascontiguousarray(ddtheta, dtype=float)
    T = len(t)
    for nm, a in (("theta", th), ("dtheta", dth), ("ddtheta", ddth)):
        if a.shape != (T, n):
            raise ValueError(f"{nm} has shape {a.shape}; expected ({T}, {n})")
        if not np.isfinite(a).all():
            k = int(np.argwhere(~np.isfinite(a))[0, 0])
            raise ValueError(f"{nm} is not finite at sample {k}")
    fast = fast_dynamics(robot)
    grav = fast.gravity(th)
    cor = fast.rnea(th, dth, None) - grav
    inert = fast.rnea(th, None, ddth) - grav
    Mdth = fast.rnea(th, None, dth) - grav
    wr = {k: np.broadcast_to(np.asarray(v, float), (T, 6)).copy()
          for k, v in (wrenches or {}).items()}
    load = load_torque(robot, th, wr) if wr else np.zeros((T, n))
    frame = frame or robot.tool_frame
    if frame is None:
        last = robot.model.frames[len(robot.model.frames) - 1].name
        raise ValueError("the robot has no tool frame: give the frame where the task's "
                         "disturbance acts (frame=..., on the command line --tool-frame "
                         f"FRAME), e.g. its last frame {last!r}")
    rows = tuple(rows)
    Jref = frame_jacobian(robot, th[reference], frame, rows)
    if response is None:
        trans = [r for r in rows if r < 3]
        J = frame_jacobian(robot, th, frame, trans)            # (T, k, n)
        response = np.sqrt(np.mean(J**2, axis=(0, 1)))
    tD = _check_design_torque(robot, design_torque, inert + cor + grav + load)
    return TaskData(name=name, joint_names=tuple(robot.joint_names), t=np.asarray(t, float),
                    w=_weights(np.asarray(t, float)), theta=th, dtheta=dth, ddtheta=ddth,
                    tau_inertial=inert, tau_coriolis=cor, tau_gravity=grav, tau_load=load,
                    M_dtheta=Mdth, response=np.abs(np.asarray(response, float)),
                    response_unit=response_unit, jacobian_ref=Jref, design_torque=tD,
                    wrenches=wr, info=dict(info or {}, frame=frame, rows=list(rows),
                                           samples=T, duration=float(t[-1] - t[0])))


def check_finishing_robot(robot: PFVARobot) -> None:
    """Raise ``ValueError`` unless ``robot`` can run the finishing task (3 joints, a
    ``tool`` frame)."""
    if robot.n != 3 or "tool" not in [f.name for f in robot.model.frames]:
        raise ValueError(f"the finishing task is the planar 3R arm's (3 joints and a 'tool' "
                         f"frame); robot {robot.name!r} has {robot.n} joints: use --task fourier "
                         "or a trajectory file")


def finishing_task_data(robot: PFVARobot, task: FinishingTask | None = None, *,
                        disturbance_time: float = 40.0,
                        design_torque: Sequence[float] | None = None) -> TaskData:
    """The finishing task of Appendix D (planar 3R arm with a ``tool`` frame)."""
    check_finishing_robot(robot)
    task = task or FinishingTask()
    res = run_finishing_task(robot, task)
    w = np.zeros((len(res.t), 6))
    w[:, :2] = res.force
    th = res.theta
    load = load_torque(robot, th, {"tool": w})
    k = int(np.searchsorted(res.t, disturbance_time - 1e-9))
    if k <= 1 or k >= len(res.t):
        raise ValueError(f"disturbance_time = {disturbance_time} is outside the task "
                         f"(0, {res.t[-1]}] s")
    step = load[k] - (2 * load[k - 1] - load[k - 2])
    return joint_task_data(robot, res.t, th, res.dtheta, res.ddtheta, {"tool": w},
                           name="finishing", frame="tool", rows=(0, 1, 5), response=step,
                           response_unit="N m", design_torque=design_torque,
                           info={"kind": "finishing", "disturbance": f"hard-spot step at "
                                 f"{disturbance_time:g} s", "disturbance_sample": k})


def fourier_task_data(robot: PFVARobot, *, samples: int = 5000, duration: float = 20.0,
                      seed: int = 0, design_torque: Sequence[float] | None = None,
                      **traj_options) -> TaskData:
    """An exciting Fourier trajectory of ``duration`` s in ``samples`` samples."""
    if int(samples) < 3:
        raise ValueError(f"samples = {samples!r}; expected at least 3")
    tr = robot.transmission
    traj = exciting_trajectory(robot, seed=seed, duration=duration, **traj_options)
    t = np.linspace(0.0, duration, int(samples))
    phi, dphi, ddphi = traj(t)
    th = tr.joint_positions(phi)
    return joint_task_data(robot, t, th, dphi @ tr.G.T, ddphi @ tr.G.T, None, name="fourier",
                           design_torque=design_torque,
                           info={"kind": "fourier", "seed": seed,
                                 "disturbance": "unit forces x, y, z at the tool frame"})


def file_task_data(robot: PFVARobot, path: str | Path, *, samples: int | None = None,
                   design_torque: Sequence[float] | None = None) -> TaskData:
    """A trajectory (and wrench history) from a file in the measurement format."""
    from ..measure import estimate_derivatives, read_measurement, resample

    m = read_measurement(path)
    if samples is not None or not m.is_uniform():
        m = resample(m, dt=(m.t[-1] - m.t[0]) / ((samples or len(m.t)) - 1))
    tr = robot.transmission
    n = robot.n
    names = robot.joint_names
    have_q = [m.has(f"{j}.q") for j in names]
    if all(have_q):
        q_names = [f"{j}.q" for j in names]
    else:
        inputs = list(robot.input_names)
        miss = [f"{nm}.q" for nm in inputs if not m.has(f"{nm}.q")]
        if miss:
            raise ValueError(f"trajectory file {str(path)!r} lacks joint angles: give "
                             f"{[f'{j}.q' for j in names]} or the input angles (missing "
                             f"{miss[:4]}{' ...' if len(miss) > 4 else ''})")
        q_names = [f"{nm}.q" for nm in inputs]
    m = estimate_derivatives(m, q_names)
    q = m.stack(q_names)
    dq = m.stack([c[:-2] + ".dq" for c in q_names])
    ddq = m.stack([c[:-2] + ".ddq" for c in q_names])
    if len(q_names) == n:
        th, dth, ddth = q, dq, ddq
    else:
        th, dth, ddth = tr.joint_positions(q), dq @ tr.G.T, ddq @ tr.G.T
    wr: dict[str, np.ndarray] = {}
    for c in m.names:
        if c.startswith("wrench.") and c.endswith(".fx"):
            f = c[len("wrench."): -len(".fx")]
            wr[f] = m.stack([f"wrench.{f}.{a}" for a in ("fx", "fy", "fz", "mx", "my", "mz")])
    frame = next(iter(wr), None) or robot.tool_frame
    return joint_task_data(robot, m.t, th, dth, ddth, wr, name=Path(path).name, frame=frame,
                           design_torque=design_torque,
                           info={"kind": "file", "path": str(path),
                                 "disturbance": f"unit forces x, y, z at {frame!r}"})
