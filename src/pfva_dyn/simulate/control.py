"""Controllers, reference motions and motor limits for simulation (Chapters 6–7).

A controller is a plain object with ``__call__(t, phi, dphi) -> gamma`` returning the m
input torques [N·m] from the time [s], input angles [rad] and velocities [rad/s] (all (m,)),
and optionally

* ``bind(robot)`` — called once by the simulation (resolve names, precompute constants);
* ``update(t, phi, dphi, dt)`` — called once per control tick / accepted step to advance
  internal states (integrators, reference integrals, mode switches);
* ``reset()`` — back to the initial internal state.

Operating modes of the seed, with the classes that build them:

=============================================  =============================================
torque command per input                        :class:`TorqueCommand`
position / velocity PID per input               :class:`PID`
VA velocity tracking, FA torque-limited (safe)  :class:`PID` on the VA + :class:`PID` holding
                                                the FA, wrapped in :class:`Saturate`
force control on the FA                         :class:`ForceControl`
both inputs in velocity mode, null-space speed  :class:`NullSpaceVelocity`
phases switched by conditions (Example 6.5)     :class:`Switched`
motor torque / velocity / acceleration limits   :class:`Limits` (applied by the simulation)
=============================================  =============================================

Controllers are combined per input with :class:`PerInput` (each input's torque from its own
controller) or summed with :class:`Sum`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from .._validate import real as _finite

__all__ = [
    "Controller",
    "trapezoid",
    "quintic",
    "TorqueCommand",
    "PID",
    "Saturate",
    "ForceControl",
    "NullSpaceVelocity",
    "PerInput",
    "Sum",
    "Switched",
    "Limits",
]

Controller = Callable[[float, np.ndarray, np.ndarray], np.ndarray]
Reference = Callable[[float], tuple[float, float, float]]


def _vec(owner: str, name: str, v: Any, m: int, *, nonneg: bool = False,
         allow_inf: bool = False) -> np.ndarray:
    a = np.broadcast_to(np.asarray(v, dtype=float), (m,)).copy() if np.ndim(v) == 0 \
        else np.asarray(v, dtype=float)
    if a.shape != (m,):
        raise ValueError(f"{owner}: {name} has shape {np.shape(v)}; expected a scalar or ({m},)")
    bad = np.isnan(a) if allow_inf else ~np.isfinite(a)
    if bad.any():
        raise ValueError(f"{owner}: {name}[{int(np.argmax(bad))}] = {a[bad][0]!r}; expected "
                         "finite values")
    if nonneg and (a < 0).any():
        raise ValueError(f"{owner}: {name}[{int(np.argmax(a < 0))}] = {a[a < 0][0]!r}; "
                         "expected >= 0")
    return a


def _bind(c: Any, robot: Any) -> None:
    if hasattr(c, "bind"):
        c.bind(robot)


def _update(c: Any, t: float, phi: np.ndarray, dphi: np.ndarray, dt: float) -> None:
    if hasattr(c, "update"):
        c.update(t, phi, dphi, dt)


def _reset(c: Any) -> None:
    if hasattr(c, "reset"):
        c.reset()


# ------------------------------------------------------------------------- reference motions
def trapezoid(v_max: float, a_max: float, distance: float | None = None, start: float = 0.0,
              t0: float = 0.0) -> Reference:
    """Acceleration–run–deceleration velocity profile with equal thirds (Fig. 6.9).

    Parameters
    ----------
    v_max : float
        Cruise velocity [rad/s] (signed: the direction of travel).
    a_max : float
        Acceleration magnitude [rad/s²], > 0. Each phase lasts |v_max|/a_max, so the travel
        time is t_f = 3 |v_max| / a_max.
    distance : float, optional
        Not used with equal thirds (the travel is 2 v_max² / a_max); if given, it must match
        that value to 1e-9 relative, as a consistency check.
    start : float
        Position at t0 [rad].
    t0 : float
        Start time [s].

    Returns
    -------
    callable t → (position, velocity, acceleration)
    """
    v = _finite("trapezoid", "v_max", v_max)
    a = _finite("trapezoid", "a_max", a_max)
    if a <= 0:     # a magnitude: a negative one is refused, not silently made positive
        raise ValueError(f"trapezoid: a_max = {a_max!r}; expected > 0 [rad/s^2] (the "
                         "direction of travel is the sign of v_max)")
    if v == 0:
        raise ValueError(f"trapezoid: v_max = {v_max!r}; expected nonzero (signed: the "
                         "direction of travel)")
    tp = abs(v) / a
    s = math.copysign(1.0, v)
    travel = 2.0 * v * tp
    if distance is not None and not math.isclose(distance, travel, rel_tol=1e-9):
        raise ValueError(f"trapezoid: distance = {distance!r} but equal thirds give {travel!r}")

    def ref(t: float) -> tuple[float, float, float]:
        x = t - t0
        if x <= 0:
            return start, 0.0, 0.0
        if x < tp:
            return start + 0.5 * s * a * x * x, s * a * x, s * a
        if x < 2 * tp:
            return start + 0.5 * v * tp + v * (x - tp), v, 0.0
        if x < 3 * tp:
            y = 3 * tp - x
            return start + travel - 0.5 * s * a * y * y, s * a * y, -s * a
        return start + travel, 0.0, 0.0

    ref.duration = 3 * tp  # type: ignore[attr-defined]
    return ref


def quintic(q0: float, q1: float, duration: float, t0: float = 0.0) -> Reference:
    """Rest-to-rest quintic polynomial motion program (Example 6.5's "polynomial motion").

    Returns callable t → (position [rad], velocity [rad/s], acceleration [rad/s²]); holds q0
    before t0 and q1 after t0 + duration.
    """
    T = _finite("quintic", "duration", duration)
    if T <= 0:
        raise ValueError(f"quintic: duration = {duration!r}; expected > 0 s")
    d = q1 - q0

    def ref(t: float) -> tuple[float, float, float]:
        s = min(max((t - t0) / T, 0.0), 1.0)
        p = 10 * s**3 - 15 * s**4 + 6 * s**5
        dp = (30 * s**2 - 60 * s**3 + 30 * s**4) / T
        ddp = (60 * s - 180 * s**2 + 120 * s**3) / T**2
        if t - t0 >= T or t <= t0:
            dp = ddp = 0.0
        return q0 + d * p, d * dp, d * ddp

    ref.duration = T  # type: ignore[attr-defined]
    return ref


# ------------------------------------------------------------------------- controllers
class TorqueCommand:
    """Open-loop torque command per input.

    Parameters
    ----------
    gamma : (m,) array, or callable t → (m,)
        Input torques [N·m]. Non-finite values are rejected (at construction for a constant,
        at the call for a callable).
    """

    def __init__(self, gamma: Any) -> None:
        if callable(gamma):
            self._fn = gamma
            self._const = None
        else:
            g = np.asarray(gamma, dtype=float)
            if g.ndim != 1 or not np.isfinite(g).all():
                raise ValueError(f"TorqueCommand: gamma = {gamma!r}; expected a finite (m,) "
                                 "array or a callable t -> (m,)")
            self._const = g
            self._fn = None

    def bind(self, robot: Any) -> None:
        """Check the torque vector length against the robot."""
        if self._const is not None and self._const.shape != (robot.m,):
            raise ValueError(f"TorqueCommand: gamma has {self._const.size} entries; the robot "
                             f"has m = {robot.m} inputs {list(robot.input_names)}")

    def __call__(self, t: float, phi: np.ndarray, dphi: np.ndarray) -> np.ndarray:
        if self._const is not None:
            return self._const
        g = np.asarray(self._fn(t), dtype=float)
        if g.shape != phi.shape or not np.isfinite(g).all():
            raise ValueError(f"TorqueCommand at t = {t:.6g} s returned {g!r}; expected "
                             f"{phi.shape[0]} finite torques [N·m]")
        return g


class PID:
    """Position or velocity PID on selected inputs, with optional feedforward.

    ``mode="position"``: γ = ff + Kp (φ_r − φ) + Ki ∫(φ_r − φ) + Kd (φ̇_r − φ̇).
    ``mode="velocity"``: γ = ff + Kp (φ̇_r − φ̇) + Ki ∫(φ̇_r − φ̇) (Kd unused).

    Parameters
    ----------
    inputs : sequence of str
        Input names (``"joint1.va"``) this loop drives; other inputs get 0 N·m.
    reference : callable t → (position, velocity, acceleration) or sequence of them
        One reference per input ([rad], [rad/s], [rad/s²]) or one for all.
    kp, ki, kd : float or sequence
        Gains per controlled input [N·m/rad, N·m/(rad·s), N·m·s/rad] (velocity mode: Kp in
        N·m·s/rad, Ki in N·m/rad).
    feedforward : callable (t, acceleration) → torque, or float
        Feedforward torque per controlled input [N·m]; a float is an inertia [kg·m²] times
        the reference acceleration (computed torque, as in Example 6.4: τ_v = I_vv φ̈_v).
    mode : {"position", "velocity"}
    """

    def __init__(self, inputs: Sequence[str], reference: Reference | Sequence[Reference],
                 kp: Any = 0.0, ki: Any = 0.0, kd: Any = 0.0, *, feedforward: Any = 0.0,
                 mode: str = "position") -> None:
        if mode not in ("position", "velocity"):
            raise ValueError(f"PID: mode = {mode!r}; expected 'position' or 'velocity'")
        self.inputs = tuple(inputs)
        k = len(self.inputs)
        if k == 0:
            raise ValueError("PID: no inputs given")
        self.refs = list(reference) if isinstance(reference, Sequence) else [reference] * k
        if len(self.refs) != k:
            raise ValueError(f"PID: {len(self.refs)} references for {k} inputs")
        self.kp = _vec("PID", "kp", kp, k)
        self.ki = _vec("PID", "ki", ki, k)
        self.kd = _vec("PID", "kd", kd, k)
        self.ff = feedforward if callable(feedforward) else _vec("PID", "feedforward",
                                                                 feedforward, k)
        self.mode = mode
        self._idx: np.ndarray | None = None
        self._m = 0
        self.integral = np.zeros(k)

    def bind(self, robot: Any) -> None:
        """Resolve input names."""
        self._idx = np.array([robot.transmission.index(n) for n in self.inputs], dtype=int)
        self._m = robot.m

    def reset(self) -> None:
        """Clear the integral."""
        self.integral[:] = 0.0

    def _reference(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r = np.array([f(t) for f in self.refs], dtype=float)
        return r[:, 0], r[:, 1], r[:, 2]

    def _error(self, t: float, phi: np.ndarray, dphi: np.ndarray) -> tuple[np.ndarray, ...]:
        p, v, a = self._reference(t)
        i = self._idx
        return p - phi[i], v - dphi[i], a

    def __call__(self, t: float, phi: np.ndarray, dphi: np.ndarray) -> np.ndarray:
        ep, ev, a = self._error(t, phi, dphi)
        ff = self.ff(t, a) if callable(self.ff) else self.ff * a
        if self.mode == "position":
            u = ff + self.kp * ep + self.ki * self.integral + self.kd * ev
        else:
            u = ff + self.kp * ev + self.ki * self.integral
        out = np.zeros(self._m)
        out[self._idx] = u
        return out

    def linear_form(self, ts: np.ndarray) -> dict[str, np.ndarray] | None:
        """The loop as an affine map of the state, for all control instants at once.

        γ_c = b_c − K x + k_i ∘ z_c and z_{c+1} = z_c + Δt (r_c − S x), with x = [φ; φ̇]
        (2m,), z the integral (m,). The simulation uses this to run the loop vectorized:
        the references are evaluated once for all ``ts`` (they must accept an array of
        times and return arrays; otherwise ``None`` is returned and the loop is called
        sample by sample). Requires :meth:`bind`.

        Returns
        -------
        dict with ``b`` (C, m), ``K`` (m, 2m), ``ki`` (m,), ``r`` (C, m), ``S`` (m, 2m), or
        None.
        """
        if self._idx is None:
            return None
        ts = np.asarray(ts, dtype=float)
        C, m, idx = ts.size, self._m, self._idx
        try:
            with np.errstate(all="ignore"):
                refs = [np.broadcast_to(np.asarray(f(ts), dtype=float), (3, C))
                        for f in self.refs]
            ff = (np.broadcast_to(np.asarray(self.ff(ts, np.array([r[2] for r in refs]).T),
                                             dtype=float), (C, len(idx)))
                  if callable(self.ff) else self.ff * np.array([r[2] for r in refs]).T)
        except Exception:  # noqa: BLE001 - a scalar-only reference: no vectorized form
            return None
        p = np.array([r[0] for r in refs]).T
        v = np.array([r[1] for r in refs]).T
        for c in sorted({0, C // 2, C - 1}):        # the array call must agree with scalars
            pc, vc, _ = self._reference(float(ts[c]))
            if not (np.allclose(pc, p[c], rtol=1e-12, atol=1e-12)
                    and np.allclose(vc, v[c], rtol=1e-12, atol=1e-12)):
                return None
        if not (np.isfinite(p).all() and np.isfinite(v).all() and np.isfinite(ff).all()):
            return None
        b = np.zeros((C, m))
        K = np.zeros((m, 2 * m))
        S = np.zeros((m, 2 * m))
        r = np.zeros((C, m))
        ki = np.zeros(m)
        ki[idx] = self.ki
        if self.mode == "position":
            b[:, idx] = ff + self.kp * p + self.kd * v
            K[idx, idx] = self.kp
            K[idx, m + idx] = self.kd
            S[idx, idx] = 1.0
            r[:, idx] = p
        else:
            b[:, idx] = ff + self.kp * v
            K[idx, m + idx] = self.kp
            S[idx, m + idx] = 1.0
            r[:, idx] = v
        return {"b": b, "K": K, "ki": ki, "r": r, "S": S}

    def update(self, t: float, phi: np.ndarray, dphi: np.ndarray, dt: float) -> None:
        """Advance the integral by ``dt`` [s] (rectangle rule)."""
        if np.any(self.ki):
            ep, ev, _ = self._error(t, phi, dphi)
            self.integral += dt * (ep if self.mode == "position" else ev)


class Saturate:
    """Clip a controller's torques per input: the FA "torque limiter" of Examples 6.4/6.5.

    Parameters
    ----------
    controller : controller
    limits : mapping input name → float
        Torque magnitude limit [N·m] per named input (> 0); other inputs pass unchanged.
    """

    def __init__(self, controller: Any, limits: Mapping[str, float]) -> None:
        self.controller = controller
        self.limits = {k: _finite("Saturate", f"limits[{k!r}]", v) for k, v in limits.items()}
        for k, v in self.limits.items():
            if v <= 0:
                raise ValueError(f"Saturate: limits[{k!r}] = {v!r}; expected > 0 N·m")
        self._idx = np.zeros(0, dtype=int)
        self._lim = np.zeros(0)

    def bind(self, robot: Any) -> None:
        """Resolve names and bind the wrapped controller."""
        _bind(self.controller, robot)
        self._idx = np.array([robot.transmission.index(n) for n in self.limits], dtype=int)
        self._lim = np.array(list(self.limits.values()))

    def __call__(self, t: float, phi: np.ndarray, dphi: np.ndarray) -> np.ndarray:
        g = np.array(self.controller(t, phi, dphi), dtype=float)
        g[self._idx] = np.clip(g[self._idx], -self._lim, self._lim)
        return g

    def update(self, t: float, phi: np.ndarray, dphi: np.ndarray, dt: float) -> None:
        """Advance the wrapped controller."""
        _update(self.controller, t, phi, dphi, dt)

    def reset(self) -> None:
        """Reset the wrapped controller."""
        _reset(self.controller)


class ForceControl:
    """Force control on one input (the FA): hold a contact force measured by a sensor.

    γ = ff·F_d + Kp (F_d − F) + Ki ∫(F_d − F) − Kv φ̇

    Parameters
    ----------
    input : str
        The input that controls the force (``"joint1.fa"``).
    force : float or callable t → float
        Desired contact force F_d [N] (or torque, in the sensor's unit).
    sensor : callable (t, phi, dphi) → float
        Measured contact force F [N] (e.g. ``simulation.contact_sensor(...)``).
    feedforward : float
        Input torque per unit force [N·m/N]: for a joint-level contact at lever L through an
        input of motor-side ratio g, the static value is g·L.
    kp, ki : float
        Force-error gains [N·m/N, N·m/(N·s)].
    kv : float
        Velocity damping on the input [N·m·s/rad], ≥ 0 (stabilises the contact).
    """

    def __init__(self, input: str, force: float | Callable[[float], float],
                 sensor: Callable[[float, np.ndarray, np.ndarray], float], *,
                 feedforward: float = 0.0, kp: float = 0.0, ki: float = 0.0,
                 kv: float = 0.0) -> None:
        self.input = input
        if callable(force):
            self.force = force
        else:
            fd = _finite("ForceControl", "force", force)
            self.force = lambda t: fd
        self.sensor = sensor
        self.ff = _finite("ForceControl", "feedforward", feedforward)
        self.kp = _finite("ForceControl", "kp", kp)
        self.ki = _finite("ForceControl", "ki", ki)
        self.kv = _finite("ForceControl", "kv", kv)
        if self.kv < 0:
            raise ValueError(f"ForceControl: kv = {kv!r}; expected >= 0")
        self.integral = 0.0
        self._k = 0
        self._m = 0

    def bind(self, robot: Any) -> None:
        """Resolve the input name."""
        self._k = robot.transmission.index(self.input)
        self._m = robot.m

    def reset(self) -> None:
        """Clear the integral."""
        self.integral = 0.0

    def __call__(self, t: float, phi: np.ndarray, dphi: np.ndarray) -> np.ndarray:
        fd = self.force(t)
        e = fd - self.sensor(t, phi, dphi)
        out = np.zeros(self._m)
        out[self._k] = self.ff * fd + self.kp * e + self.ki * self.integral \
            - self.kv * dphi[self._k]
        return out

    def update(self, t: float, phi: np.ndarray, dphi: np.ndarray, dt: float) -> None:
        """Advance the force-error integral."""
        if self.ki:
            self.integral += dt * (self.force(t) - self.sensor(t, phi, dphi))


class NullSpaceVelocity:
    """Both inputs of every PFVA joint in velocity mode, with chosen null-space speeds
    (Sec. 6.1.1, Eq. 7.8–7.11, Experiment III).

    Desired input velocities per PFVA joint (motor side, back-end ratios b_v, b_f)::

        φ̇_v,d = [ (1+ρ)/(1+ρ²) θ̇_d − k s ρ/(1+ρ²) ] / b_v
        φ̇_f,d = [ ρ(1+ρ)/(1+ρ²) θ̇_d + k s /(1+ρ²) ] / b_f

    i.e. the differential-side minimum-norm solution G⁺θ̇_d plus k·s along the null vector
    [−ρ; 1]/(1+ρ²), mapped through the back-end ratios (Eq. 7.11). Any k leaves θ̇ = θ̇_d.
    Each input tracks its desired velocity with a PI loop (and, optionally, integrates the
    desired velocity to a position reference for a P term on position).

    Parameters
    ----------
    joint_velocity : callable t → (n,) array
        θ̇_d(t) [rad/s].
    k : float or (p,) array
        Null-space scaling factor per PFVA joint.
    scale : float
        s, the null-space speed unit [rad/s] (Experiment III reading: ρ·(1 rpm), see
        :func:`pfva_dyn.model.prototype.experiment3_null_scale`).
    kp, ki : float or (m,)
        Velocity PI gains per input [N·m·s/rad, N·m/rad].
    kpos : float or (m,)
        Optional position gain on the integrated reference [N·m/rad].
    feedforward : bool
        Add the lossless inverse dynamics of the reference (computed torque) when True; needs
        the reference acceleration, estimated by a central difference of ``joint_velocity``.
    """

    def __init__(self, joint_velocity: Callable[[float], Any], k: Any, scale: float, *,
                 kp: Any = 1.0, ki: Any = 0.0, kpos: Any = 0.0) -> None:
        self.joint_velocity = joint_velocity
        self.k_raw = k
        self.scale = _finite("NullSpaceVelocity", "scale", scale)
        self._gains = (kp, ki, kpos)
        self.phi_ref: np.ndarray | None = None
        self.integral: np.ndarray | None = None

    def bind(self, robot: Any) -> None:
        """Precompute the per-input maps from θ̇_d and from the null speeds."""
        tr = robot.transmission
        n, m = tr.n, tr.m
        self._m = m
        P = np.zeros((m, n))            # particular (pseudo-inverse) part
        Nn = np.zeros((m, tr.p))        # null-space part per PFVA joint
        for col, j in enumerate(tr.pfva_joint):
            s = tr.specs[tr.joint_names[j]]
            r = float(s.rsf)
            bv, bf = s.va.backend_ratio, s.fa.backend_ratio
            d = 1.0 + r * r
            P[j, j] = (1.0 + r) / d / bv
            P[n + col, j] = r * (1.0 + r) / d / bf
            Nn[j, col] = -r / d / bv
            Nn[n + col, col] = 1.0 / d / bf
        for j in tr.gear_joint:
            P[j, j] = 1.0 / tr.g[j]
        self.P, self.Nn = P, Nn
        k = np.asarray(self.k_raw, dtype=float)
        self.k = _vec("NullSpaceVelocity", "k", k if k.ndim else float(k), tr.p)
        kp, ki, kpos = self._gains
        self.kp = _vec("NullSpaceVelocity", "kp", kp, m)
        self.ki = _vec("NullSpaceVelocity", "ki", ki, m)
        self.kpos = _vec("NullSpaceVelocity", "kpos", kpos, m)
        self.reset()

    def reset(self) -> None:
        """Clear the integral and the position reference (set on the first update)."""
        self.integral = None
        self.phi_ref = None

    def desired(self, t: float) -> np.ndarray:
        """Desired input velocities φ̇_d(t), (m,) [rad/s]."""
        th = np.asarray(self.joint_velocity(t), dtype=float)
        return self.P @ th + self.Nn @ (self.k * self.scale)

    def __call__(self, t: float, phi: np.ndarray, dphi: np.ndarray) -> np.ndarray:
        if self.integral is None:
            self.integral = np.zeros(self._m)
            self.phi_ref = phi.copy()
        e = self.desired(t) - dphi
        return self.kp * e + self.ki * self.integral + self.kpos * (self.phi_ref - phi)

    def update(self, t: float, phi: np.ndarray, dphi: np.ndarray, dt: float) -> None:
        """Advance the velocity-error integral and the integrated position reference."""
        if self.integral is None:
            self.integral = np.zeros(self._m)
            self.phi_ref = phi.copy()
        vd = self.desired(t)
        self.integral += dt * (vd - dphi)
        self.phi_ref = self.phi_ref + dt * vd


class PerInput:
    """Each input's torque from its own controller.

    Parameters
    ----------
    controllers : mapping input name → controller
        The named inputs take the corresponding entry of their controller's output;
        unnamed inputs get ``default`` [N·m].
    """

    def __init__(self, controllers: Mapping[str, Any], default: float = 0.0) -> None:
        self.controllers = dict(controllers)
        self.default = _finite("PerInput", "default", default)
        self._uniq = list({id(c): c for c in self.controllers.values()}.values())

    def bind(self, robot: Any) -> None:
        """Resolve names and bind every distinct controller once."""
        self._m = robot.m
        self._idx = [robot.transmission.index(n) for n in self.controllers]
        for c in self._uniq:
            _bind(c, robot)

    def __call__(self, t: float, phi: np.ndarray, dphi: np.ndarray) -> np.ndarray:
        out = np.full(self._m, self.default)
        cache: dict[int, np.ndarray] = {}
        for k, c in zip(self._idx, self.controllers.values()):
            g = cache.get(id(c))
            if g is None:
                g = cache[id(c)] = np.asarray(c(t, phi, dphi), dtype=float)
            out[k] = g[k]
        return out

    def update(self, t: float, phi: np.ndarray, dphi: np.ndarray, dt: float) -> None:
        """Advance every controller."""
        for c in self._uniq:
            _update(c, t, phi, dphi, dt)

    def reset(self) -> None:
        """Reset every controller."""
        for c in self._uniq:
            _reset(c)


class Sum:
    """Sum of controllers' torques (e.g. a feedback loop plus a compensation torque)."""

    def __init__(self, *controllers: Any) -> None:
        self.controllers = controllers

    def bind(self, robot: Any) -> None:
        """Bind all."""
        for c in self.controllers:
            _bind(c, robot)

    def __call__(self, t: float, phi: np.ndarray, dphi: np.ndarray) -> np.ndarray:
        return np.sum([np.asarray(c(t, phi, dphi), dtype=float) for c in self.controllers],
                      axis=0)

    def update(self, t: float, phi: np.ndarray, dphi: np.ndarray, dt: float) -> None:
        """Advance all."""
        for c in self.controllers:
            _update(c, t, phi, dphi, dt)

    def reset(self) -> None:
        """Reset all."""
        for c in self.controllers:
            _reset(c)


class Switched:
    """Phases: controller k runs until ``conditions[k](t, phi, dphi)`` becomes True, then
    controller k+1 takes over (checked once per control tick; latching).

    Parameters
    ----------
    phases : sequence of (name, controller)
    conditions : sequence of callables (t, phi, dphi) → bool, one fewer than phases

    Attributes
    ----------
    phase : int
        Index of the active phase.
    switches : list of (t, name)
        When each phase started.
    """

    def __init__(self, phases: Sequence[tuple[str, Any]],
                 conditions: Sequence[Callable[[float, np.ndarray, np.ndarray], bool]]) -> None:
        self.phases = list(phases)
        self.conditions = list(conditions)
        if len(self.conditions) != len(self.phases) - 1:
            raise ValueError(f"Switched: {len(self.phases)} phases need "
                             f"{len(self.phases) - 1} conditions, got {len(self.conditions)}")
        self.reset()

    def bind(self, robot: Any) -> None:
        """Bind all phase controllers."""
        for _, c in self.phases:
            _bind(c, robot)

    def reset(self) -> None:
        """Back to phase 0."""
        self.phase = 0
        self.switches: list[tuple[float, str]] = [(0.0, self.phases[0][0])]
        for _, c in self.phases:
            _reset(c)

    @property
    def phase_name(self) -> str:
        """Name of the active phase."""
        return self.phases[self.phase][0]

    def __call__(self, t: float, phi: np.ndarray, dphi: np.ndarray) -> np.ndarray:
        return self.phases[self.phase][1](t, phi, dphi)

    def update(self, t: float, phi: np.ndarray, dphi: np.ndarray, dt: float) -> None:
        """Advance the active controller, then test the switching condition."""
        _update(self.phases[self.phase][1], t, phi, dphi, dt)
        if self.phase < len(self.conditions) and self.conditions[self.phase](t, phi, dphi):
            self.phase += 1
            self.switches.append((t, self.phase_name))


class Limits:
    """Motor limits applied by the simulation to every command.

    * torque: |γ_x| ≤ torque_x;
    * velocity: at |φ̇_x| ≥ velocity_x the motor cannot push further, i.e. a torque with the
      sign of φ̇_x is cut to zero (a flat torque–speed curve ending at the speed limit);
    * acceleration: |γ_x| ≤ Π_xx · acceleration_x, the seed's definition of the acceleration
      limit as continuous torque over the inertia seen by the drive (Sec. 6.3, Table 6.3).

    Parameters
    ----------
    torque, velocity, acceleration : float, (m,) array, mapping name → float, or None
        Limits per input [N·m], [rad/s], [rad/s²]; ``inf`` or missing = unlimited.
    """

    def __init__(self, torque: Any = None, velocity: Any = None,
                 acceleration: Any = None) -> None:
        self._raw = {"torque": torque, "velocity": velocity, "acceleration": acceleration}

    def bind(self, robot: Any, inertia: np.ndarray | None = None) -> None:
        """Resolve per-input limits; ``inertia`` (m,) is the inertia seen by each drive
        (default: the diagonal of I* at φ = 0)."""
        m = robot.m
        out = {}
        for key, v in self._raw.items():
            if v is None:
                out[key] = np.full(m, np.inf)
            elif isinstance(v, Mapping):
                a = np.full(m, np.inf)
                for name, x in v.items():
                    a[robot.transmission.index(name)] = _finite("Limits", f"{key}[{name!r}]", x)
                out[key] = a
            else:
                out[key] = _vec("Limits", key, v, m, nonneg=True, allow_inf=True)
            if (out[key] <= 0).any():
                raise ValueError(f"Limits: {key} must be > 0 (use inf for unlimited); got "
                                 f"{out[key].tolist()}")
        self.torque = out["torque"]
        self.velocity = out["velocity"]
        self.acceleration = out["acceleration"]
        if inertia is None:
            from ..dynamics import reflected_inertia

            inertia = np.diag(reflected_inertia(robot, np.zeros(m)))
        self.tmax = np.minimum(self.torque, np.asarray(inertia) * self.acceleration)
        self.active = bool(np.isfinite(self.tmax).any() or np.isfinite(self.velocity).any())

    def apply(self, gamma: np.ndarray, dphi: np.ndarray) -> np.ndarray:
        """Limited torques (m,)."""
        g = np.clip(gamma, -self.tmax, self.tmax)
        over = (np.abs(dphi) >= self.velocity) & (g * dphi > 0)
        if over.any():
            g = np.where(over, 0.0, g)
        return g
