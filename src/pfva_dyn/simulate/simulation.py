"""Simulation of PFVA robots: integration of the full 2n input state (issue #3).

The state is the input angles and velocities ``y = [φ, φ̇]`` (m inputs each), null-space
motion included; joint angles are always ``θ = G φ + offset``, never integrated separately.
Accelerations come from the exact reduction of the coupled 2n system to one ABA
(:func:`pfva_dyn.dynamics.forward_dynamics`, design note §2).

Integrators
-----------
``"euler"``
    Semi-implicit (symplectic) Euler, fixed step: φ̇ ← φ̇ + h φ̈, φ ← φ + h φ̇. One dynamics
    evaluation per step: for control-rate loops.
``"rk4"``
    Classical Runge–Kutta, fixed step, four evaluations per step.
``"adaptive"``
    :func:`scipy.integrate.solve_ivp` (``method="LSODA"`` by default, ``"Radau"`` for very
    stiff friction), advanced in chunks of ``output_dt``; event detection by solve_ivp.

The controller is sampled with a zero-order hold every ``control_dt`` (fixed-step default: every
step). With ``integrator="adaptive"`` and ``control_dt=None`` it is evaluated continuously, and
its internal states advance once per output sample.

Efficiency models
-----------------
``"lossless"``
    No transmission loss.
``"power_flow"``
    The torque an input transmits, τ_tr = [Gᵀλ]_x, costs τ_tr/η_f at the prime mover when the
    input drives (τ_tr φ̇_x ≥ 0) and τ_tr·η_b when it is driven. Efficiencies come from the
    transmission's :class:`~pfva_dyn.model.InputSpec` and are overridden by
    :class:`~pfva_dyn.model.effects.Efficiency` effects of the robot. The forward problem is solved
    per joint by fixed-point iteration on the modes; where the modes do not settle, the joint
    is taken lossless for that evaluation. This model never creates energy.

Results
-------
:class:`Result` holds states, input torques, joint torques, contact forces, energies and the
power-flow modes (Table 4.1); it exports to the measurement format (CSV/Parquet,
:func:`pfva_dyn.measure.write_measurement`) and plots to a PNG.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from .. import dynamics as dyn
from ..model import PFVARobot
from .control import Limits
from .environment import EnvironmentLoad, JointObstacle, environment_load
from .events import Event, EventRecord
from .results import Result, SimulationError, _Recorder

INTEGRATORS = ("euler", "rk4", "adaptive")
_EFFICIENCY = ("lossless", "power_flow")


def contact_sensor(sim: Simulation, name: str) -> Callable[[float, np.ndarray, np.ndarray],
                                                               float]:
    """A sensor for :class:`~pfva_dyn.simulate.ForceControl`: the contact value ``name`` of the
    simulation's environment (e.g. ``"obstacle.joint1.force"``) at the current state."""
    tr = sim.robot.transmission

    def read(t: float, phi: np.ndarray, dphi: np.ndarray) -> float:
        env = environment_load(sim.environment, t, sim.robot, phi @ tr.G.T + tr.offset,
                               dphi @ tr.G.T)
        if name not in env.contact:
            raise KeyError(f"contact sensor {name!r} not in the environment; available: "
                           f"{sorted(env.contact)}")
        return env.contact[name]

    return read


# ------------------------------------------------------------------------------ progress
class _Progress:
    """A minimal progress bar on stderr: only on a terminal, only after ``delay`` seconds."""

    def __init__(self, t0: float, t1: float, enabled: bool | None, delay: float = 2.0) -> None:
        tty = bool(getattr(sys.stderr, "isatty", lambda: False)())
        self.on = tty if enabled is None else bool(enabled)
        self.t0, self.t1, self.delay = t0, t1, delay
        self.start = time.monotonic()
        self.last = -math.inf
        self.shown = False

    def __call__(self, t: float) -> None:
        if not self.on:
            return
        now = time.monotonic() - self.start
        if now < self.delay or now - self.last < 0.2:
            return
        self.last, self.shown = now, True
        f = min(max((t - self.t0) / (self.t1 - self.t0), 0.0), 1.0)
        bar = "#" * int(30 * f)
        eta = now * (1 - f) / f if f > 0 else float("nan")
        sys.stderr.write(f"\rsimulating [{bar:<30}] {100 * f:5.1f}%  t = {t:.3f}/{self.t1:g} s"
                         f"  elapsed {now:.1f} s  eta {eta:.1f} s ")
        sys.stderr.flush()

    def close(self) -> None:
        if self.shown:
            sys.stderr.write("\n")
            sys.stderr.flush()


class _Stall(Exception):
    pass


# ------------------------------------------------------------------------------ simulation
class Simulation:
    """A robot, a controller, an environment and limits, ready to :meth:`run`.

    Parameters
    ----------
    robot : PFVARobot
        With its effects (friction etc.); :class:`~pfva_dyn.model.effects.Efficiency` effects are
        used by ``efficiency="power_flow"``. Gravity as set on the robot
        (``robot.with_gravity(None)`` switches it off).
    controller : controller, optional
        ``controller(t, phi, dphi) -> (m,)`` torques [N·m] (see :mod:`pfva_dyn.simulate.control`);
        default: zero torque.
    environment : sequence of environment elements
        :mod:`pfva_dyn.simulate.environment` obstacles and loads.
    limits : Limits, optional
        Motor torque, velocity and acceleration limits.
    efficiency : {"lossless", "power_flow"}
    smooth : float, optional
        Velocity scale [rad/s] replacing sgn(v) by tanh(v/smooth) in Coulomb-type friction.
    events : sequence of Event
    """

    def __init__(self, robot: PFVARobot, controller: Any = None, *,
                 environment: Sequence[Any] = (), limits: Limits | None = None,
                 efficiency: str = "lossless", smooth: float | None = None,
                 events: Sequence[Event] = ()) -> None:
        if efficiency not in _EFFICIENCY:
            raise ValueError(f"efficiency = {efficiency!r}; expected one of {_EFFICIENCY}")
        if smooth is not None and not (math.isfinite(smooth) and smooth > 0):
            raise ValueError(f"smooth = {smooth!r}; expected a positive velocity scale [rad/s]")
        from ..model.effects import Efficiency

        self.robot = robot
        tr = robot.transmission
        eff = [e for e in robot.effects if isinstance(e, Efficiency)]
        rest = [e for e in robot.effects if not isinstance(e, Efficiency)]
        self._fric_robot = robot.with_effects(rest, replace=True) if eff else robot
        self.eta_f = tr.eta_forward.copy()
        self.eta_b = tr.eta_backdrive.copy()
        for e in eff:
            k = tr.index(f"{e.joint}.{e.input}")
            self.eta_f[k], self.eta_b[k] = e.eta_forward, e.eta_backdrive
        self.controller = controller
        if controller is not None and hasattr(controller, "bind"):
            controller.bind(robot)
        self.environment = list(environment)
        for e in self.environment:
            e.bind(robot)
        self.limits = limits
        if limits is not None:
            limits.bind(robot, np.diag(dyn.reflected_inertia(robot, np.zeros(robot.m))))
        self.efficiency = efficiency
        self.smooth = smooth
        self.events = list(events)
        self._zero = np.zeros(robot.m)
        # constants for the power-flow forward dynamics
        self._md = pin.Model(robot.model)
        self._dd = self._md.createData()
        self._arm0 = np.asarray(robot.model.armature, dtype=float).copy()
        self._s = np.ones(robot.m)
        self.n_evals = 0

    def set_controller(self, controller: Any) -> None:
        """Replace the controller (e.g. one that needs :func:`contact_sensor` of this
        simulation) and bind it to the robot."""
        self.controller = controller
        if controller is not None and hasattr(controller, "bind"):
            controller.bind(self.robot)

    # ------------------------------------------------------------------ one evaluation
    def command(self, t: float, phi: np.ndarray, dphi: np.ndarray) -> np.ndarray:
        """The controller's torque, validated (finite, (m,)) [N·m]."""
        if self.controller is None:
            return self._zero
        g = np.asarray(self.controller(t, phi, dphi), dtype=float)
        if g.shape != (self.robot.m,):
            raise ValueError(f"controller returned shape {g.shape} at t = {t:.6g} s; expected "
                             f"({self.robot.m},) torques for inputs {list(self.robot.input_names)}")
        if not np.isfinite(g).all():
            k = int(np.argmax(~np.isfinite(g)))
            raise ValueError(f"controller returned a non-finite torque at t = {t:.6g} s for "
                             f"input {self.robot.input_names[k]!r}: {g[k]!r}; commands must "
                             "be finite")
        return g

    def evaluate(self, t: float, phi: np.ndarray, dphi: np.ndarray, gamma_cmd: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, EnvironmentLoad]:
        """Dynamics at one state.

        Returns
        -------
        ddphi (m,) [rad/s²], gamma (m,) after limits [N·m], lam (n,) joint torque the
        differentials deliver [N·m], env (the environment's loads).
        """
        self.n_evals += 1
        tr = self.robot.transmission
        gamma = self.limits.apply(gamma_cmd, dphi) if self.limits is not None else gamma_cmd
        th = phi @ tr.G.T + tr.offset
        dth = dphi @ tr.G.T
        if self.environment:
            env = environment_load(self.environment, t, self.robot, th, dth)
        else:
            env = EnvironmentLoad(np.zeros(tr.n), {}, {})
        if self.efficiency == "lossless":
            g_eff = gamma - env.tau @ tr.G if self.environment else gamma
            ddphi, lam = dyn.forward_dynamics(self._fric_robot, phi, dphi, g_eff,
                                              smooth=self.smooth, return_lambda=True)
            lam = lam + env.tau
        else:
            ddphi, lam = self._forward_power_flow(phi, dphi, th, dth, gamma, env.tau)
        return ddphi, gamma, lam, env

    def _solve_modes(self, gp: np.ndarray, th: np.ndarray, dth: np.ndarray, tau_env: np.ndarray,
                     s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        tr = self.robot.transmission
        Pi = tr.Pi
        K = tr.K
        arm = np.empty(tr.n)
        drive = np.empty(tr.n)
        pf, gj = tr.pfva_joint, tr.gear_joint
        if pf.size:
            As = np.einsum("ij,j,ij->i", K[pf], s, tr.G[pf])
            if (As <= 0).any():
                raise FloatingPointError("power-flow reduction lost positivity")
            arm[pf] = 1.0 / As
            drive[pf] = (K[pf] @ gp) / As
        for j in gj:
            g, sj = tr.g[j], s[j]
            arm[j] = Pi[j, j] / (sj * g * g)
            drive[j] = gp[j] / (sj * g)
        self._md.armature = self._arm0 + arm
        ddth = pin.aba(self._md, self._dd, th, dth, drive - tau_env)
        lam = drive - arm * ddth                       # joint torque incl. the loads
        return ddth, lam

    def _forward_power_flow(self, phi: np.ndarray, dphi: np.ndarray, th: np.ndarray,
                            dth: np.ndarray, gamma: np.ndarray, tau_env: np.ndarray
                            ) -> tuple[np.ndarray, np.ndarray]:
        tr = self.robot.transmission
        gp = gamma - dyn.friction_torque(self._fric_robot, phi, dphi, smooth=self.smooth)
        s = self._s.copy()
        tried = set()
        for _ in range(5):
            ddth, lam = self._solve_modes(gp, th, dth, tau_env, s)
            ttr = tr.g * lam[tr.input_joint]
            s_new = np.where(ttr * dphi >= 0.0, 1.0 / self.eta_f, self.eta_b)
            if np.array_equal(s_new, s):
                break
            key = s_new.tobytes()
            if key in tried:          # cycling: take the inconsistent joints lossless
                bad = np.unique(tr.input_joint[s_new != s])
                s = np.where(np.isin(tr.input_joint, bad), 1.0, s_new)
                ddth, lam = self._solve_modes(gp, th, dth, tau_env, s)
                break
            tried.add(s.tobytes())
            s = s_new
        else:
            bad = np.unique(tr.input_joint[s_new != s])
            s = np.where(np.isin(tr.input_joint, bad), 1.0, s)
            ddth, lam = self._solve_modes(gp, th, dth, tau_env, s)
        self._s = s
        ddphi = tr.Pi_inv @ (gp - s * (tr.G.T @ lam))
        if tr.gear_joint.size:
            ddphi[tr.gear_joint] = ddth[tr.gear_joint] / tr.g[tr.gear_joint]
        return ddphi, lam

    # ------------------------------------------------------------------ running
    def initial_state(self, phi0: Any = None, dphi0: Any = None, theta0: Any = None,
                      dtheta0: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """Initial inputs (m,), from φ₀/φ̇₀ or from joint values via the minimum-norm G⁺."""
        tr, m = self.robot.transmission, self.robot.m
        lab = self.robot.input_names
        if phi0 is not None and theta0 is not None:
            raise ValueError("give phi0 or theta0, not both")
        if theta0 is not None:
            th, _ = dyn.as_trajectory(theta0, tr.n, "theta0", self.robot.joint_names)
            phi = (th[0] - tr.offset) @ tr.G_pinv.T
        else:
            phi = dyn.as_trajectory(np.zeros(m) if phi0 is None else phi0, m, "phi0",
                                    lab)[0][0]
        if dphi0 is not None and dtheta0 is not None:
            raise ValueError("give dphi0 or dtheta0, not both")
        if dtheta0 is not None:
            dth, _ = dyn.as_trajectory(dtheta0, tr.n, "dtheta0", self.robot.joint_names)
            dphi = dth[0] @ tr.G_pinv.T
        else:
            dphi = dyn.as_trajectory(np.zeros(m) if dphi0 is None else dphi0, m, "dphi0",
                                     lab)[0][0]
        return phi.copy(), dphi.copy()

    def run(self, t_end: float, *, phi0: Any = None, dphi0: Any = None, theta0: Any = None,
            dtheta0: Any = None, integrator: str = "rk4", dt: float = 1e-3,
            control_dt: float | None = None, output_dt: float | None = None,
            method: str = "LSODA", rtol: float = 1e-8, atol: float = 1e-10,
            max_step: float = np.inf, max_speed: float = 1e5, max_evals: int = 200_000,
            progress: bool | None = None, t0: float = 0.0) -> Result:
        """Integrate from ``t0`` to ``t_end``.

        Parameters
        ----------
        t_end : float
            End time [s], > t0.
        phi0, dphi0 : (m,), optional
            Initial input angles [rad] / velocities [rad/s] (default 0).
        theta0, dtheta0 : (n,), optional
            Initial joint values instead, mapped with the minimum-norm G⁺ (no null motion).
        integrator : {"euler", "rk4", "adaptive"}
        dt : float
            Fixed step [s] ("euler", "rk4").
        control_dt : float, optional
            Controller sample period [s] (fixed-step: a multiple of ``dt``, default ``dt``;
            adaptive: default continuous).
        output_dt : float, optional
            Recording period [s] (fixed-step: a multiple of ``dt``, default ``dt``; adaptive:
            default ``(t_end − t0)/1000``).
        method, rtol, atol, max_step : solve_ivp settings ("adaptive").
        max_speed : float
            Divergence guard: |φ̇| above this [rad/s] stops the run with an error.
        max_evals : int
            Stall guard ("adaptive"): dynamics evaluations allowed per output interval.
        progress : bool, optional
            Progress bar on stderr; default: on when stderr is a terminal (shown after 2 s).

        Returns
        -------
        Result

        Raises
        ------
        SimulationError
            Divergence, a stalled adaptive integration, or a non-finite command; the message
            names the time, the state and the likely cause, ``.partial`` holds the samples up
            to the failure. Nothing is written to disk.
        """
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator = {integrator!r}; expected one of {INTEGRATORS}")
        if not (math.isfinite(t_end) and t_end > t0):
            raise ValueError(f"t_end = {t_end!r}; expected a finite time > t0 = {t0!r} s")
        phi, dphi = self.initial_state(phi0, dphi0, theta0, dtheta0)
        if self.controller is not None and hasattr(self.controller, "reset"):
            self.controller.reset()
        self._s = np.ones(self.robot.m)
        self._rec = _Recorder()
        self._events: list[EventRecord] = []
        self._meta = {"robot": self.robot.name, "integrator": integrator,
                      "efficiency": self.efficiency, "smooth": self.smooth,
                      "urdf": str(self.robot.urdf_path) if self.robot.urdf_path else None,
                      "effects": [e.to_dict() for e in self.robot.effects
                                  if hasattr(e, "to_dict")],
                      "gravity": self.robot.gravity.tolist()}
        bar = _Progress(t0, t_end, progress)
        try:
            if integrator == "adaptive":
                self._meta.update(method=method, rtol=rtol, atol=atol)
                self._run_adaptive(t0, t_end, phi, dphi, method, rtol, atol, max_step,
                                   control_dt, output_dt, max_speed, max_evals, bar)
            else:
                if not (math.isfinite(dt) and dt > 0):
                    raise ValueError(f"dt = {dt!r}; expected a positive step [s]")
                self._meta.update(dt=dt)
                self._run_fixed(integrator, t0, t_end, phi, dphi, dt, control_dt, output_dt,
                                max_speed, bar)
        except SimulationError as err:
            err.partial = self._result(complete=False)
            raise
        finally:
            bar.close()
        return self._result(complete=True)

    def _result(self, complete: bool) -> Result:
        r = self._rec
        m, n = self.robot.m, self.robot.n
        T = len(r.t)
        def arr(xs: list, w: int) -> np.ndarray:
            return np.array(xs).reshape(T, w)

        contact = {k: np.array([c.get(k, 0.0) for c in r.contact]) for k in r.contact_keys}
        wr = {k: np.array([w.get(k, np.zeros(6)) for w in r.wrench]).reshape(T, 6)
              for k in r.wrench_keys}
        return Result(self.robot, np.array(r.t), arr(r.phi, m), arr(r.dphi, m),
                      arr(r.ddphi, m), arr(r.gamma, m), arr(r.lam, n), arr(r.tau_env, n),
                      contact, wr, list(self._events), complete, dict(self._meta))

    def _fail(self, t: float, phi: np.ndarray, dphi: np.ndarray, what: str, cause: str
              ) -> SimulationError:
        tr = self.robot.transmission
        with np.errstate(all="ignore"):
            th = phi @ tr.G.T + tr.offset
        def fmt(a: np.ndarray) -> str:
            return np.array2string(np.asarray(a), precision=4, max_line_width=200,
                                   threshold=12)

        msg = (f"simulation {what} at t = {t:.6g} s; joint angles θ = {fmt(th)} rad, input "
               f"speeds φ̇ = {fmt(dphi)} rad/s ({list(self.robot.input_names)}). Likely cause: "
               f"{cause}. Nothing was written; the samples up to here are in .partial.")
        return SimulationError(msg, t=t, phi=phi.copy(), dphi=dphi.copy(), cause=cause)

    def _check(self, t: float, phi: np.ndarray, dphi: np.ndarray, max_speed: float,
               step: str) -> None:
        if np.isfinite(phi).all() and np.isfinite(dphi).all() and \
                np.abs(dphi).max(initial=0.0) <= max_speed:
            return
        contact = any(isinstance(e, JointObstacle) for e in self.environment)
        cause = (f"step too large ({step}) for the stiffest dynamics"
                 + (" (obstacle stiffness)" if contact else "")
                 + (" or stiff friction (Coulomb/Stribeck; try smooth= or integrator="
                    "'adaptive' with method='Radau')" if self._has_friction() else "")
                 + f"; |φ̇| exceeded max_speed = {max_speed:g} rad/s or became non-finite")
        raise self._fail(t, phi, dphi, "diverged", cause)

    def _has_friction(self) -> bool:
        return bool(self.robot.transmission.has_friction or self._fric_robot.effects)

    def _safe_command(self, t: float, phi: np.ndarray, dphi: np.ndarray) -> np.ndarray:
        try:
            return self.command(t, phi, dphi)
        except ValueError as exc:
            raise self._fail(t, phi, dphi, "stopped", f"bad command: {exc}") from None

    def _record(self, t: float, phi: np.ndarray, dphi: np.ndarray, info: tuple) -> None:
        ddphi, gamma, lam, env = info
        self._rec.add(t, phi, dphi, ddphi, gamma, lam, env)

    def _update_controller(self, t: float, phi: np.ndarray, dphi: np.ndarray, dt: float
                           ) -> None:
        c = self.controller
        if c is not None and hasattr(c, "update"):
            c.update(t, phi, dphi, dt)

    def _run_fixed(self, kind: str, t0: float, t_end: float, phi: np.ndarray,
                   dphi: np.ndarray, dt: float, control_dt: float | None,
                   output_dt: float | None, max_speed: float, bar: _Progress) -> None:
        nsteps = int(math.ceil((t_end - t0) / dt - 1e-9))
        ctrl_every = _multiple("control_dt", control_dt, dt)
        out_every = _multiple("output_dt", output_dt, dt)
        ev_fns = self.events
        ev_prev = [e.fn(t0, phi, dphi) for e in ev_fns]
        ev = self.evaluate
        h = dt
        gcmd = self._zero
        step_txt = f"dt = {dt:g} s, {kind}"
        for i in range(nsteps + 1):
            t = t0 + i * h
            if i % ctrl_every == 0:
                gcmd = self._safe_command(t, phi, dphi)
                self._update_controller(t, phi, dphi, ctrl_every * h)
            info = ev(t, phi, dphi, gcmd)
            if i % out_every == 0 or i == nsteps:
                self._record(t, phi, dphi, info)
            if i == nsteps:
                break
            a1 = info[0]
            if kind == "euler":
                dphi = dphi + h * a1
                phi = phi + h * dphi
            else:
                v1 = dphi
                v2 = dphi + 0.5 * h * a1
                a2 = ev(t + 0.5 * h, phi + 0.5 * h * v1, v2, gcmd)[0]
                v3 = dphi + 0.5 * h * a2
                a3 = ev(t + 0.5 * h, phi + 0.5 * h * v2, v3, gcmd)[0]
                v4 = dphi + h * a3
                a4 = ev(t + h, phi + h * v3, v4, gcmd)[0]
                phi = phi + (h / 6.0) * (v1 + 2 * v2 + 2 * v3 + v4)
                dphi = dphi + (h / 6.0) * (a1 + 2 * a2 + 2 * a3 + a4)
            self._check(t + h, phi, dphi, max_speed, step_txt)
            if ev_fns:
                stop = False
                for k, e in enumerate(ev_fns):
                    g1 = e.fn(t + h, phi, dphi)
                    g0 = ev_prev[k]
                    ev_prev[k] = g1
                    if _crossed(g0, g1, e.direction):
                        frac = g0 / (g0 - g1) if g0 != g1 else 1.0
                        self._events.append(EventRecord(e.name, t + frac * h, phi.copy(),
                                                        dphi.copy()))
                        stop = stop or e.terminal
                if stop:
                    t = t + h
                    gcmd = self._safe_command(t, phi, dphi)
                    self._record(t, phi, dphi, ev(t, phi, dphi, gcmd))
                    return
            bar(t + h)

    def _run_adaptive(self, t0: float, t_end: float, phi: np.ndarray, dphi: np.ndarray,
                      method: str, rtol: float, atol: float, max_step: float,
                      control_dt: float | None, output_dt: float | None, max_speed: float,
                      max_evals: int, bar: _Progress) -> None:
        from scipy.integrate import solve_ivp

        m = self.robot.m
        span = t_end - t0
        chunk = control_dt if control_dt is not None else (output_dt or span / 1000.0)
        if not (chunk > 0 and math.isfinite(chunk)):
            raise ValueError(f"control_dt/output_dt = {chunk!r}; expected a positive time [s]")
        nchunks = int(math.ceil(span / chunk - 1e-9))
        rec_every = _multiple("output_dt", output_dt, chunk) if control_dt is not None and \
            output_dt is not None else 1
        y = np.concatenate([phi, dphi])
        held = control_dt is not None
        counter = [0]

        def rhs(t: float, yy: np.ndarray) -> np.ndarray:
            counter[0] += 1
            if counter[0] > max_evals:
                raise _Stall
            p, v = yy[:m], yy[m:]
            g = gcmd if held else self._safe_command(t, p, v)
            a = self.evaluate(t, p, v, g)[0]
            return np.concatenate([v, a])

        evs = []
        for e in self.events:
            def f(t: float, yy: np.ndarray, e: Event = e) -> float:
                return e.fn(t, yy[:m], yy[m:])
            f.terminal = e.terminal  # type: ignore[attr-defined]
            f.direction = e.direction  # type: ignore[attr-defined]
            evs.append(f)
        first = None
        t = t0
        for i in range(nchunks + 1):
            p, v = y[:m], y[m:]
            gcmd = self._safe_command(t, p, v)
            self._update_controller(t, p, v, chunk)
            if i % rec_every == 0 or i == nchunks:
                self._record(t, p, v, self.evaluate(t, p, v, gcmd))
            if i == nchunks:
                break
            t1 = min(t0 + (i + 1) * chunk, t_end)
            counter[0] = 0
            try:
                sol = solve_ivp(rhs, (t, t1), y, method=method, rtol=rtol, atol=atol,
                                max_step=max_step, events=evs or None, first_step=first)
            except _Stall:
                raise self._fail(t, p, v, "stalled",
                                 f"more than max_evals = {max_evals} dynamics evaluations "
                                 f"between t = {t:.6g} and {t1:.6g} s: stiff friction "
                                 "(Coulomb/Stribeck near zero speed) or a very stiff contact; "
                                 "set smooth=, use method='Radau', or raise max_evals") from None
            if sol.status == -1:
                raise self._fail(t, p, v, "stalled",
                                 f"solve_ivp failed ({sol.message}): stiff friction or a very "
                                 "stiff contact; set smooth= or use method='Radau'")
            y = sol.y[:, -1]
            if len(sol.t) > 1:
                first = min(max(float(sol.t[-1] - sol.t[-2]), 1e-12), chunk)
            self._check(float(sol.t[-1]), y[:m], y[m:], max_speed,
                        f"adaptive {method}, rtol = {rtol:g}")
            for e, te, ye in zip(self.events, sol.t_events or [], sol.y_events or []):
                for tk, yk in zip(te, ye):
                    self._events.append(EventRecord(e.name, float(tk), yk[:m].copy(),
                                                    yk[m:].copy()))
            if sol.status == 1:   # terminal event
                t = float(sol.t[-1])
                p, v = y[:m], y[m:]
                self._record(t, p, v, self.evaluate(t, p, v, self._safe_command(t, p, v)))
                return
            t = t1
            bar(t)


def _multiple(name: str, value: float | None, dt: float) -> int:
    if value is None:
        return 1
    k = value / dt
    r = int(round(k))
    if r < 1 or abs(k - r) > 1e-6 * max(1.0, k):
        raise ValueError(f"{name} = {value!r} s must be a positive multiple of the step "
                         f"{dt!r} s")
    return r


def _crossed(g0: float, g1: float, direction: int) -> bool:
    if direction >= 0 and g0 < 0.0 <= g1:
        return True
    return direction <= 0 and g0 > 0.0 >= g1


def simulate(robot: PFVARobot, controller: Any = None, t_end: float = 1.0, **kwargs: Any
             ) -> Result:
    """One-call form: ``Simulation(robot, controller, **sim_kwargs).run(t_end, **run_kwargs)``.

    Keyword arguments of :class:`Simulation` (environment, limits, efficiency, smooth, events)
    and of :meth:`Simulation.run` are accepted together.
    """
    sim_keys = {"environment", "limits", "efficiency", "smooth", "events"}
    sk = {k: kwargs.pop(k) for k in list(kwargs) if k in sim_keys}
    return Simulation(robot, controller, **sk).run(t_end, **kwargs)
