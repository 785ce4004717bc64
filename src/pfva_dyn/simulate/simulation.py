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
    :func:`scipy.integrate.solve_ivp` (``method="LSODA"`` by default, ``"Radau"`` or
    ``"BDF"`` for very stiff friction), advanced in chunks of ``output_dt``; event detection
    by solve_ivp.

Every integrator checks the energy balance (:mod:`~.watchdog`, ``energy_check=``); the loops
themselves are in :mod:`~.integrators` and :mod:`~.adaptive`.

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
    :class:`~pfva_dyn.model.effects.Efficiency` effects of the robot. The mode of every input is
    solved exactly at every evaluation (:mod:`pfva_dyn.dynamics.modes`). The switch between
    driving and driven is a discontinuity where an input's speed reverses: the adaptive
    integrator locates these reversals as events and holds the modes in between, and holds
    inputs that stick at standstill (:mod:`~.integrators`);
    ``transition=v`` [rad/s] instead gives the switch a width (tanh(φ̇/v)) in every
    integrator. This model never creates energy.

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
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .. import dynamics as dyn
from .._validate import count, real
from ..model import PFVARobot
from .adaptive import run_adaptive
from .control import Limits
from .environment import EnvironmentLoad, JointObstacle, environment_load
from .events import Event, EventRecord
from .integrators import FixedRun, run_fixed
from .results import Result, SimulationError
from .watchdog import EnergyWatch, step_notes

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
    transition : float, optional
        ``efficiency="power_flow"``: width [rad/s] of the driving/driven switch in input speed
        (default: a sharp switch, located as an event by the adaptive integrator).
    """

    def __init__(self, robot: PFVARobot, controller: Any = None, *,
                 environment: Sequence[Any] = (), limits: Limits | None = None,
                 efficiency: str = "lossless", smooth: float | None = None,
                 events: Sequence[Event] = (), transition: float | None = None) -> None:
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
        if controller is not None and not callable(controller):
            raise TypeError(f"Simulation: controller = {controller!r:.60}; expected a callable "
                            "controller(t, phi, dphi) -> torques (a TorqueCommand, PID, ...) "
                            "or None")
        self.controller = controller
        if controller is not None and hasattr(controller, "bind"):
            controller.bind(robot)
        if not isinstance(environment, (list, tuple)):
            environment = [environment]   # one element given alone
        self.environment = list(environment)
        for e in self.environment:
            if not hasattr(e, "bind") or not hasattr(e, "apply"):
                raise TypeError(f"Simulation: environment element {e!r} is not one; expected "
                                "JointObstacle, FrameObstacle, ExternalWrench or JointLoad")
            e.bind(robot)
        self._env_springs = [e for e in self.environment if hasattr(e, "stored_energy")]
        self._env_sources = [e for e in self.environment if not hasattr(e, "stored_energy")]
        self.limits = limits
        if limits is not None:
            limits.bind(robot, np.diag(dyn.reflected_inertia(robot, np.zeros(robot.m))))
        self.efficiency = efficiency
        self.smooth = smooth
        self.events = list(events)
        self._zero = np.zeros(robot.m)
        self._zero_n = np.zeros(robot.n)
        self.transition = transition
        self._solver = None
        if efficiency == "power_flow":   # (lossless runs ignore Efficiency effects)
            self._solver = dyn.modes.ModeSolver(robot, "power_flow", transition,
                                                override=True)
        elif transition is not None:
            raise ValueError(f"transition = {transition!r} applies to efficiency="
                             "'power_flow' only")
        self._q: np.ndarray | None = None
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
        ddphi, lam, _ = self._forward(phi, dphi, gamma, env.tau)
        return ddphi, gamma, lam, env

    def _forward(self, phi: np.ndarray, dphi: np.ndarray, gamma: np.ndarray,
                 tau_env: np.ndarray, speed_sign: np.ndarray | None = None,
                 locked: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """φ̈, λ (joint torque incl. the loads) and the loss torque of the efficiencies
        (m,) (``None`` when lossless)."""
        if self._solver is None:
            g_eff = gamma - tau_env @ self.robot.transmission.G if tau_env.any() else gamma
            ddphi, lam = dyn.forward_dynamics(self._fric_robot, phi, dphi, g_eff,
                                              smooth=self.smooth, return_lambda=True)
            return ddphi, lam + tau_env, None
        gp = gamma - dyn.friction_torque(self._fric_robot, phi[None, :], dphi[None, :],
                                         smooth=self.smooth)[0]
        ddphi, lam, q = self._solver.solve(phi, dphi, gp, tau_env, modes=self._q,
                                           speed_sign=speed_sign, locked=locked)
        self._q = q
        self._lam = lam
        return ddphi, lam, self._solver.loss_torque(lam, dphi, q, speed_sign)

    def _general(self) -> bool:
        """Whether evaluations need the environment or the mode solver (no fast kernel)."""
        return bool(self.environment) or self._solver is not None

    def _accel(self, t: float, phi: np.ndarray, dphi: np.ndarray, gamma: np.ndarray, *,
               speed_sign: np.ndarray | None = None, friction: bool = False,
               locked: np.ndarray | None = None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """φ̈, the joint torque τ_env (n,) of the environment's sources of work (elements
        without ``stored_energy``: wrenches, loads; and the obstacles' dampers) and the loss
        torque (m,) of the
        efficiencies (plus friction Γ_F if ``friction``; ``None`` if zero), for the
        integrators and the energy watchdog."""
        self.n_evals += 1
        tr = self.robot.transmission
        if self.environment:
            th, dth = tr.G @ phi + tr.offset, tr.G @ dphi
            tau_src = environment_load(self._env_sources, t, self.robot, th, dth).tau \
                if self._env_sources else self._zero_n
            tau_env = tau_src
            if self._env_springs:
                tau_env = tau_src + environment_load(self._env_springs, t, self.robot, th,
                                                     dth).tau
                for e in self._env_springs:       # dampers: their work is dissipation
                    tau_src = tau_src + e.damper_torque(self.robot, th, dth)
        else:
            tau_env = tau_src = self._zero_n
        a, _, loss = self._forward(phi, dphi, gamma, tau_env, speed_sign, locked)
        if friction and self._has_friction():
            fr = dyn.friction_torque(self._fric_robot, phi[None, :], dphi[None, :],
                                     smooth=self.smooth)[0]
            loss = fr if loss is None else loss + fr
        return a, tau_src, loss

    def _stored_energy(self, phi: np.ndarray) -> float:
        """Energy stored in the environment's springs (obstacles) [J]."""
        if not self._env_springs:
            return 0.0
        tr = self.robot.transmission
        th = tr.G @ phi + tr.offset
        return float(sum(e.stored_energy(self.robot, th) for e in self._env_springs))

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
            progress: bool | None = None, t0: float = 0.0, energy_check: str = "raise",
            energy_tol: float = 0.05) -> Result:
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
        method, rtol, atol, max_step : solve_ivp settings ("adaptive"); any solve_ivp method
            ("LSODA", "RK45", "DOP853", "Radau", "BDF").
        max_speed : float
            Divergence guard: |φ̇| above this [rad/s] stops the run with an error.
        max_evals : int
            Stall guard ("adaptive"): dynamics evaluations allowed per output interval.
        progress : bool, optional
            Progress bar on stderr; default: on when stderr is a terminal (shown after 2 s).
        energy_check : {"raise", "warn", "off"}
            The energy watchdog (:mod:`~pfva_dyn.simulate.watchdog`): energy created beyond
            ``energy_tol`` of the run's energy scale raises :class:`SimulationError` (or
            warns, or is not checked).
        energy_tol : float
            Tolerance of the watchdog, a fraction of the energy scale.

        Returns
        -------
        Result
            ``meta["energy_error"]`` is the largest imbalance of the energy balance relative
            to the energy scale (positive: created); ``meta["energy_balance"]`` the
            watchdog's last totals (``work_input``, ``work_env``, ``dissipated``,
            ``created`` [J]).

        Raises
        ------
        SimulationError
            Divergence, energy created, a stalled adaptive integration, or a non-finite
            command; the message names the time, the state and the likely cause,
            ``.partial`` holds the samples up to the failure. Nothing is written to disk.
        """
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator = {integrator!r}; expected one of {INTEGRATORS}")
        if not (math.isfinite(t_end) and t_end > t0):
            raise ValueError(f"t_end = {t_end!r}; expected a finite time > t0 = {t0!r} s")
        if integrator == "adaptive":   # refused before any work, naming the option
            rtol = real("Simulation.run", "rtol", rtol, positive=True)
            atol = real("Simulation.run", "atol", atol, nonneg=True)
            max_evals = count("Simulation.run", "max_evals", max_evals)
        for name, v in (("max_step", max_step), ("max_speed", max_speed)):
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0):
                raise ValueError(f"Simulation.run: {name} = {v!r}; expected > 0 (inf: no "
                                 "limit)")
        phi, dphi = self.initial_state(phi0, dphi0, theta0, dtheta0)
        watch = EnergyWatch(self, energy_check, energy_tol, integrator)
        if self.controller is not None and hasattr(self.controller, "reset"):
            self.controller.reset()
        self._q = None
        self._events: list[EventRecord] = []
        self._fixed: FixedRun | None = None
        self._rec_adaptive: list[tuple] = []
        self._terminated = False
        self._meta = {"robot": self.robot.name, "integrator": integrator,
                      "efficiency": self.efficiency, "smooth": self.smooth,
                      "transition": self.transition,
                      "urdf": str(self.robot.urdf_path) if self.robot.urdf_path else None,
                      "effects": [e.to_dict() for e in self.robot.effects
                                  if hasattr(e, "to_dict")],
                      "gravity": self.robot.gravity.tolist(), "energy_check": energy_check,
                      "energy_tol": energy_tol}
        bar = _Progress(t0, t_end, progress)
        watch.start(phi, dphi)
        try:
            if integrator == "adaptive":
                self._meta.update(method=method, rtol=rtol, atol=atol)
                run_adaptive(self, t0, t_end, phi, dphi, method, rtol, atol, max_step,
                             control_dt, output_dt, max_speed, max_evals, watch, bar)
            else:
                dt = real("Simulation.run", "dt", dt, positive=True)
                self._meta.update(dt=dt)
                for note in step_notes(self, integrator, t0, t_end, dt, phi, dphi):
                    warnings.warn(note, RuntimeWarning, stacklevel=2)
                self._fixed = FixedRun(self, integrator, t0, t_end, dt, control_dt, output_dt)
                run_fixed(self, self._fixed, phi, dphi, max_speed, watch, bar)
        except SimulationError as err:
            self._meta["energy_error"] = watch.worst
            self._meta["energy_balance"] = watch.last
            err.partial = self._result(complete=False)
            raise
        finally:
            bar.close()
        self._meta["energy_error"] = watch.worst
        self._meta["energy_balance"] = watch.last
        return self._result(complete=True)

    def _result(self, complete: bool) -> Result:
        m, n = self.robot.m, self.robot.n
        if self._fixed is not None:
            fr = self._fixed
            if fr.last < 0:
                idx = np.zeros(0, dtype=int)
            else:
                idx = fr.rows()
            t = fr.t0 + idx * fr.h
            phi, dphi, gam = fr.X[idx, :m].copy(), fr.X[idx, m:].copy(), fr.Gam[idx].copy()
        else:
            rec = self._rec_adaptive
            t = np.array([r[0] for r in rec])
            phi = np.array([r[1] for r in rec]).reshape(-1, m)
            dphi = np.array([r[2] for r in rec]).reshape(-1, m)
            gam = np.array([r[3] for r in rec]).reshape(-1, m)
            if self.limits is not None:
                gam = np.array([self.limits.apply(g, v) for g, v in zip(gam, dphi)]
                               ).reshape(-1, m)
        T = t.size
        ok = np.isfinite(phi).all(axis=1) & np.isfinite(dphi).all(axis=1)
        ddphi = np.full((T, m), np.nan)
        lam = np.full((T, n), np.nan)
        tau_env = np.zeros((T, n))
        contact: dict[str, list] = {}
        wrench: dict[str, list] = {}
        if T and self._fixed is not None and self._fixed.kernel:
            # the loop kept θ̈ of every step: φ̈ = P_θ θ̈ + P_Γ Γ, λ = W Γ − diag(A⁻¹) θ̈
            fast = dyn.fast_dynamics(self._fric_robot)
            fr = self._fixed
            have = ok & (idx < fr.last)
            k = np.flatnonzero(have)
            thdd = fr.Thdd[idx[k]]
            ddphi[k] = fast.sP_ddth.rows(thdd) + fast.sP_gamma.rows(gam[k])
            lam[k] = fast.sW.rows(gam[k]) - thdd * fast.armature
            k = np.flatnonzero(ok & ~have)
            if k.size:
                with np.errstate(all="ignore"):
                    ddphi[k], lam[k] = dyn.forward_dynamics(self._fric_robot, phi[k], dphi[k],
                                                            gam[k], return_lambda=True)
        elif T and not self._general():
            k = np.flatnonzero(ok)
            if k.size:
                with np.errstate(all="ignore"):
                    ddphi[k], lam[k] = dyn.forward_dynamics(self._fric_robot, phi[k], dphi[k],
                                                            gam[k], smooth=self.smooth,
                                                            return_lambda=True)
        elif T:
            self._q = None
            envs = []
            for i in range(T):
                if not ok[i]:
                    envs.append(None)
                    continue
                with np.errstate(all="ignore"):
                    try:
                        dd, _, lm, env = self.evaluate(float(t[i]), phi[i], dphi[i], gam[i])
                    except (ValueError, FloatingPointError):
                        envs.append(None)
                        continue
                ddphi[i], lam[i], tau_env[i] = dd, lm, env.tau
                envs.append(env)
            keys_c = {k: None for e in envs if e is not None for k in e.contact}
            keys_w = {k: None for e in envs if e is not None for k in e.wrenches}
            contact = {k: np.array([e.contact.get(k, 0.0) if e is not None else np.nan
                                    for e in envs]) for k in keys_c}
            wrench = {k: np.array([e.wrenches.get(k, np.zeros(6)) if e is not None else
                                   np.full(6, np.nan) for e in envs]).reshape(T, 6)
                      for k in keys_w}
        meta = dict(self._meta)
        if contact:   # the unit of each contact value, from the element that records it
            units: dict[str, str] = {}
            for e in self.environment:
                if hasattr(e, "contact_units"):
                    units.update(e.contact_units(self.robot))
            meta["contact_units"] = {k: units.get(k, "") for k in contact}
        return Result(self.robot, t, phi, dphi, ddphi, gam, lam, tau_env, contact, wrench,
                      list(self._events), complete, meta)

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

    def _update_controller(self, t: float, phi: np.ndarray, dphi: np.ndarray, dt: float
                           ) -> None:
        c = self.controller
        if c is not None and hasattr(c, "update"):
            c.update(t, phi, dphi, dt)


def simulate(robot: PFVARobot, controller: Any = None, t_end: float = 1.0, **kwargs: Any
             ) -> Result:
    """One-call form: ``Simulation(robot, controller, **sim_kwargs).run(t_end, **run_kwargs)``.

    Keyword arguments of :class:`Simulation` (environment, limits, efficiency, smooth, events)
    and of :meth:`Simulation.run` are accepted together.
    """
    sim_keys = {"environment", "limits", "efficiency", "smooth", "events"}
    sk = {k: kwargs.pop(k) for k in list(kwargs) if k in sim_keys}
    return Simulation(robot, controller, **sk).run(t_end, **kwargs)
