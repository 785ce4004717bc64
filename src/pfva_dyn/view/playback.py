"""What a scene plays back: joint motion plus the per-input signals the overlays draw.

:func:`playback` turns anything that moves a robot into one :class:`Playback`:

* a simulated :class:`~pfva_dyn.simulate.Result` (prime-mover torques, input speeds, the
  result's own power-flow modes, external and contact wrenches);
* a :class:`~pfva_dyn.measure.Measurement` in the measurement format (joint angles from
  ``J.q``, else ``θ = Gφ + offset`` from ``J.va.q``/``J.fa.q``/``J.motor.q``; torques and
  measured wrenches where logged);
* a finishing-task result (:func:`pfva_dyn.studies.run_finishing_task`);
* a joint trajectory ``(t, theta)``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["Playback", "playback", "from_measurement", "modes_from_powers"]

_WRENCH_AXES = ("fx", "fy", "fz", "mx", "my", "mz")


@dataclass
class Playback:
    """A robot motion with the signals drawn on it.

    Attributes
    ----------
    t : (T,) time [s], strictly increasing
    theta : (T, n) joint positions for ``robot.model`` [rad or m]
    torque : (T, m) torque each prime mover delivers [N·m], or None
    speed : (T, m) input speeds φ̇ [rad/s], or None
    modes : dict PFVA joint → (T,) power-flow mode letters ('' idle)
    wrenches : dict frame → (T, 6) wrench on the robot, world-aligned at the frame [N, N·m]
    tool_frame : frame whose path is drawn, or None
    label : a title for the page
    """

    t: np.ndarray
    theta: np.ndarray
    torque: np.ndarray | None = None
    speed: np.ndarray | None = None
    modes: dict[str, np.ndarray] = field(default_factory=dict)
    wrenches: dict[str, np.ndarray] = field(default_factory=dict)
    tool_frame: str | None = None
    label: str = ""

    def check(self, robot: Any) -> Playback:
        """Validate shapes against ``robot``; raises ValueError naming the field."""
        t = np.asarray(self.t, dtype=float)
        if t.ndim != 1 or len(t) == 0:
            raise ValueError(f"playback t has shape {np.shape(self.t)}; expected (T,), T >= 1")
        if len(t) > 1 and not np.all(np.diff(t) > 0):
            k = int(np.argmin(np.diff(t)))
            raise ValueError(f"playback t must increase strictly; t[{k}] = {t[k]} and "
                             f"t[{k + 1}] = {t[k + 1]}")
        T = len(t)
        checks = {"theta": (self.theta, robot.n), "torque": (self.torque, robot.m),
                  "speed": (self.speed, robot.m)}
        for name, (x, width) in checks.items():
            if x is None:
                continue
            a = np.asarray(x, dtype=float)
            if a.shape != (T, width):
                raise ValueError(f"playback {name} has shape {a.shape}; expected ({T}, {width})")
            if name == "theta" and not np.all(np.isfinite(a)):
                bad = np.argwhere(~np.isfinite(a))[0]
                raise ValueError(f"playback theta is not finite at sample {bad[0]} "
                                 f"(t = {t[bad[0]]} s), joint {robot.joint_names[bad[1]]}")
        for fr, w in self.wrenches.items():
            robot.frame_id(fr)
            if np.shape(w) != (T, 6):
                raise ValueError(f"playback wrench at {fr!r} has shape {np.shape(w)}; "
                                 f"expected ({T}, 6)")
        for j, m in self.modes.items():
            if j not in robot.joint_names:
                raise ValueError(f"playback mode for unknown joint {j!r}; joints are "
                                 f"{list(robot.joint_names)}")
            if np.shape(m) != (T,):
                raise ValueError(f"playback modes[{j!r}] has shape {np.shape(m)}; "
                                 f"expected ({T},)")
        if self.tool_frame is not None:
            robot.frame_id(self.tool_frame)
        return self


def modes_from_powers(robot: Any, torque: np.ndarray, speed: np.ndarray) -> dict[str, Any]:
    """Power-flow mode (Table 4.1) per PFVA joint from input torques and speeds alone.

    The machine port takes what the two inputs deliver, P_o = −(P_v + P_f) (a lossless
    differential, rotor inertia neglected): for measured runs without a joint torque.
    """
    from ..dynamics.metrics import power_flow_mode

    tr = robot.transmission
    P = np.asarray(torque, float) * np.asarray(speed, float)
    out = {}
    for col, j in enumerate(tr.pfva_joint):
        pv, pf = P[:, j], P[:, tr.n + col]
        out[tr.joint_names[j]] = power_flow_mode(pv, pf, -(pv + pf), rtol=1e-9)
    return out


def _check_inputs(meas: Any, robot: Any) -> None:
    """Raise when the run logs input channels (``J.va.*``, ``J.fa.*``, ``J.motor.*``) that
    the robot's transmission does not have: its torques and speeds would not be drawn."""
    inputs = set(robot.transmission.input_names)
    joints = set(robot.joint_names)
    foreign: dict[str, list[str]] = {}
    for name in meas.names:
        parts = name.split(".")
        if len(parts) >= 3 and parts[-2] in ("va", "fa", "motor"):
            j = ".".join(parts[:-2])
            if j in joints and f"{j}.{parts[-2]}" not in inputs:
                foreign.setdefault(j, [])
                if parts[-2] not in foreign[j]:
                    foreign[j].append(parts[-2])
    tr = robot.transmission
    for j in tr.pfva_joint:                     # a conventional arm's log on PFVA joints
        jn = tr.joint_names[j]
        if meas.has(f"{jn}.tau") and not (meas.has(f"{jn}.va.tau")
                                          or meas.has(f"{jn}.fa.tau")):
            foreign.setdefault(jn, []).append("joint-side tau")
    if foreign:
        shown = "; ".join(
            f"{j}: the run has {'/'.join(r)} channels, the robot's input(s) are "
            f"{[n for n in tr.input_names if n.rsplit('.', 1)[0] == j]}"
            for j, r in list(foreign.items())[:4]) + (
            f"; and {len(foreign) - 4} more joints" if len(foreign) > 4 else "")
        raise ValueError(f"the run does not match the robot's transmissions ({shown}); give "
                         "the transmissions the run was made with (--transmissions SPEC, "
                         "--transmissions pfva for a PFVA on every joint, or --transmissions "
                         "direct for joint-side direct drives)")


def _input_signals(meas: Any, robot: Any, what: str, t: np.ndarray, theta: np.ndarray
                   ) -> np.ndarray | None:
    """(T, m) input torques (``what="tau"``) or speeds (``"dq"``) of a run, None unless every
    input has one. An input's own column (``J.va.tau``; speeds also from ``J.va.q``), else,
    for a geared joint's motor, its joint-side column reflected through the gear (torque
    g·τ_J, lossless; speed θ̇/g, θ̇ from ``J.dq`` or the joint angles)."""
    tr = robot.transmission
    out = np.empty((len(t), tr.m))
    for k, name in enumerate(tr.input_names):
        if meas.has(f"{name}.{what}"):
            out[:, k] = meas.channel(f"{name}.{what}")
            continue
        if what == "dq" and meas.has(f"{name}.q") and len(t) > 1:
            out[:, k] = np.gradient(meas.channel(f"{name}.q"), t)
            continue
        j = name.rsplit(".", 1)[0]
        i = robot.joint_names.index(j) if j in robot.joint_names else -1
        if not name.endswith(".motor") or i < 0 or tr.G[i, k] == 0.0:
            return None
        g = float(tr.G[i, k])
        if what == "tau" and meas.has(f"{j}.tau"):
            out[:, k] = g * meas.channel(f"{j}.tau")
        elif what == "dq":
            dth = (meas.channel(f"{j}.dq") if meas.has(f"{j}.dq") else
                   np.gradient(theta[:, i], t) if len(t) > 1 else np.zeros(len(t)))
            out[:, k] = dth / g
        else:
            return None
    return out


def from_measurement(meas: Any, robot: Any) -> Playback:
    """A playback of a measured run (see the module docstring for the channels used)."""
    tr = robot.transmission
    t = np.asarray(meas.t, dtype=float)
    _check_inputs(meas, robot)
    cols = []
    for i, j in enumerate(robot.joint_names):
        if meas.has(f"{j}.q"):
            cols.append(meas.channel(f"{j}.q"))
            continue
        own = [k for k in range(tr.m) if tr.G[i, k] != 0.0]    # θ_j = Σ_k G_jk φ_k
        names = [f"{tr.input_names[k]}.q" for k in own]
        missing = [n for n in names if not meas.has(n)]
        if missing:
            raise ValueError(f"measurement has no joint angle for {j!r}: neither {j}.q nor "
                             f"its input angles ({', '.join(missing)} missing); channels are "
                             f"{meas.names[:12]}; hold joints without data fixed (pfva view "
                             "--robot URDF holds them at neutral, --lock J=VALUE)")
        phi = meas.stack(names)
        cols.append(phi @ tr.G[i, own] + tr.offset[i])
    theta = np.stack(cols, axis=1)
    torque = _input_signals(meas, robot, "tau", t, theta)
    speed = _input_signals(meas, robot, "dq", t, theta)
    modes = modes_from_powers(robot, torque, speed) if (torque is not None
                                                        and speed is not None) else {}
    wrenches = {}
    for name in meas.names:
        if name.startswith("wrench.") and name.endswith(".fx"):
            fr = name[len("wrench."):-len(".fx")]
            if robot.model.existFrame(fr):
                wrenches[fr] = np.stack([meas.channel(f"wrench.{fr}.{a}") if
                                         meas.has(f"wrench.{fr}.{a}") else np.zeros(len(t))
                                         for a in _WRENCH_AXES], axis=1)
    return Playback(t, theta, torque, speed, modes, wrenches, robot.tool_frame,
                    label=str(meas.meta.get("name", "measured run")) if isinstance(
                        getattr(meas, "meta", None), Mapping) else "measured run")


def playback(source: Any, robot: Any | None = None) -> tuple[Any, Playback]:
    """The robot and the :class:`Playback` of ``source``.

    Parameters
    ----------
    source : Result, FinishingResult, Measurement, Playback, or (t, theta)
    robot : PFVARobot, optional
        Needed for a measurement or a trajectory; a result carries its own.

    Returns
    -------
    (robot, Playback)
    """
    if isinstance(source, Playback):
        if robot is None:
            raise ValueError("a Playback needs the robot it moves: playback(pb, robot)")
        return robot, source.check(robot)
    res_robot = getattr(source, "robot", None)
    if robot is None:
        robot = res_robot
    if robot is None and not (isinstance(source, tuple) and len(source) == 2):
        raise ValueError(f"{type(source).__name__} carries no robot; pass robot=")
    if hasattr(source, "torques") and hasattr(source, "tool"):       # finishing task
        from ..dynamics.metrics import power_flow_modes_of_motion

        frame = robot.tool_frame or "tool"
        w = np.zeros((len(source.t), 6))
        w[:, : source.force.shape[1]] = source.force
        modes_arr = power_flow_modes_of_motion(robot, source.phi, source.dphi, source.ddphi,
                                               {frame: w})
        tr = robot.transmission
        modes = {tr.joint_names[j]: modes_arr[:, c] for c, j in enumerate(tr.pfva_joint)}
        pb = Playback(source.t, source.theta, source.torques.total, source.dphi, modes,
                      {frame: w}, frame, label=f"finishing task, {robot.name}")
    elif hasattr(source, "gamma") and hasattr(source, "tau_joint"):  # simulated Result
        T = len(source.t)
        wr = {k: np.broadcast_to(np.asarray(v, float), (T, 6)).copy()
              for k, v in source.wrenches.items()}
        pb = Playback(source.t, source.theta, source.gamma, source.dphi,
                      dict(source.modes), wr, robot.tool_frame,
                      label=f"simulated run, {robot.name}")
    elif hasattr(source, "channel") and hasattr(source, "t"):      # Measurement
        if robot is None:
            raise ValueError("a measurement needs the robot: playback(meas, robot)")
        pb = from_measurement(source, robot)
    elif isinstance(source, tuple) and len(source) == 2:
        if robot is None:
            raise ValueError("a (t, theta) trajectory needs the robot: playback((t, th), robot)")
        t, th = source
        pb = Playback(np.asarray(t, float), np.atleast_2d(np.asarray(th, float)),
                      tool_frame=robot.tool_frame, label=robot.name)
    else:
        raise TypeError(f"cannot play back a {type(source).__name__}; expected a simulation "
                        "Result, a finishing-task result, a Measurement, a Playback or "
                        "(t, theta)")
    return robot, pb.check(robot)
