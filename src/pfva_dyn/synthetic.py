"""Measurement files with hidden effects: the data generator behind the diagnosis tests.

:func:`generate` drives a robot along an exciting trajectory (a Fourier series per input,
scaled into joint and motor limits), computes the input torques of a *true* model (the robot
plus hidden effects, :func:`pfva_dyn.identification.apply_effects`) by inverse dynamics, and
records them as a measurement would be: encoder quantization and noise on the angles, sensor
noise on the torques, jittered sample times. Velocities and accelerations are not recorded
(the diagnosis estimates them), unless asked.

Hidden effects are the objects the diagnosis identifies: :mod:`pfva_dyn.effects` effects
(``Viscous``, ``Coulomb``, ``Stribeck``, ``PositionRipple``, ``CoupledViscous``,
``Efficiency``) and :class:`~pfva_dyn.identification.Offset`,
:class:`~pfva_dyn.identification.Payload`, :class:`~pfva_dyn.identification.InertialDelta`,
:class:`~pfva_dyn.identification.RatioError`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .diagnosis import ChannelMap
from .identification import ModelSpec, apply_effects
from .measurements import Measurement
from .robot import PFVARobot
from .transmission import PFVA

__all__ = ["Trajectory", "exciting_trajectory", "Truth", "generate"]


@dataclass
class Trajectory:
    """A Fourier-series input trajectory φ_k(t) = c_k + Σ_l (a_kl sin(ω_l t) − b_kl cos(ω_l t))/ω_l.

    Attributes
    ----------
    omega : (L,) array
        Harmonic angular frequencies [rad/s].
    a, b : (m, L) arrays
        Velocity amplitudes [rad/s].
    c : (m,) array
        Angle offsets [rad].
    """

    omega: np.ndarray
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray

    def __call__(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(φ, φ̇, φ̈), each (T, m), at times ``t`` (T,) [s]."""
        wt = np.asarray(t, float)[:, None] * self.omega[None, :]
        s, co = np.sin(wt), np.cos(wt)
        w = self.omega
        phi = self.c + (s / w) @ self.a.T - (co / w) @ self.b.T
        dphi = co @ self.a.T + s @ self.b.T
        ddphi = (-s * w) @ self.a.T + (co * w) @ self.b.T
        return phi, dphi, ddphi


def exciting_trajectory(robot: PFVARobot, *, base_frequency: float = 0.1, harmonics: int = 5,
                        joint_speed: float = 1.0, motor_speed_limit: float = 300.0,
                        range_fraction: float = 0.7, seed: int = 0, duration: float = 20.0
                        ) -> Trajectory:
    """A random Fourier-series trajectory within joint and motor limits.

    Each input gets an independent series (so PFVA joints also move in their null space).
    The FA (or motor) of a joint gets about 60 % of ``joint_speed`` [rad/s] at the joint, the
    VA about 40 %, capped at ``motor_speed_limit`` [rad/s] at the shaft and at 80 % of the
    URDF velocity limit at the joint. The joint excursion is then scaled to at most
    ``range_fraction`` of the joint range, centred in it.

    Returns
    -------
    Trajectory
    """
    rng = np.random.default_rng(seed)
    tr = robot.transmission
    m, n = tr.m, tr.n
    L = int(harmonics)
    omega = 2 * math.pi * base_frequency * np.arange(1, L + 1)
    a = rng.normal(size=(m, L)) / np.arange(1, L + 1) ** 0.5
    b = rng.normal(size=(m, L)) / np.arange(1, L + 1) ** 0.5
    vlim = np.asarray(robot.model.velocityLimit, float)
    vj = np.minimum(joint_speed, np.where(vlim > 0, 0.8 * vlim, joint_speed))
    share = np.array([0.4 if r == "va" else 0.6 for r in
                      (nm.rsplit(".", 1)[1] for nm in tr.input_names)])
    share[[k for k in range(n) if not isinstance(tr.specs[tr.joint_names[k]], PFVA)]] = 1.0
    t = np.linspace(0, duration, 4001)
    traj = Trajectory(omega, a, b, np.zeros(m))
    _, dphi, _ = traj(t)
    for k in range(m):
        target = min(share[k] * vj[tr.input_joint[k]] / abs(tr.g[k]), motor_speed_limit)
        s = target / max(float(np.max(np.abs(dphi[:, k]))), 1e-12)
        a[k] *= s
        b[k] *= s
    traj = Trajectory(omega, a, b, np.zeros(m))
    phi, dphi, _ = traj(t)
    th = phi @ tr.G.T
    lo = np.asarray(robot.model.lowerPositionLimit, float)
    hi = np.asarray(robot.model.upperPositionLimit, float)
    c = np.zeros(m)
    for i in range(n):
        span = hi[i] - lo[i]
        if not np.isfinite(span) or span > 4 * math.pi:
            lo_i, hi_i = -math.pi, math.pi
        else:
            lo_i, hi_i = lo[i], hi[i]
        ex = float(np.ptp(th[:, i]))
        cols = np.flatnonzero(tr.input_joint == i)
        if ex > range_fraction * (hi_i - lo_i):
            f = range_fraction * (hi_i - lo_i) / ex
            a[cols] *= f
            b[cols] *= f
            th[:, i] *= f
        mid = 0.5 * (lo_i + hi_i) - float(0.5 * (th[:, i].max() + th[:, i].min())) \
            - tr.offset[i]
        k = cols[-1]  # the FA (or the motor) carries the offset
        c[k] = mid / tr.g[k]
    return Trajectory(omega, a, b, c)


@dataclass
class Truth:
    """What :func:`generate` hid, for tests and demonstrations.

    Attributes
    ----------
    model : ModelSpec
        The true model (robot with the hidden effects).
    hidden : list
        The hidden effect objects.
    trajectory : Trajectory
    noise : dict
        ``tau_std`` {channel: N·m}, ``encoder_resolution`` [rad], ``angle_noise`` [rad],
        ``jitter`` (fraction of dt).
    """

    model: ModelSpec
    hidden: list[Any]
    trajectory: Trajectory
    noise: dict[str, Any] = field(default_factory=dict)


def generate(robot: PFVARobot, hidden: Iterable[Any] = (), *, duration: float = 20.0,
             dt: float = 1e-3, seed: int = 0, torque_noise: float = 0.005,
             torque_noise_abs: float = 1e-3, encoder_counts: int = 2**16,
             angle_noise: float = 0.0, jitter: float = 0.2, output_encoder: bool = False,
             record_velocity: bool = False, trajectory: Trajectory | None = None,
             trajectory_options: Mapping[str, Any] | None = None) -> tuple[Measurement, Truth]:
    """Make a measurement of ``robot`` with hidden extra effects.

    Parameters
    ----------
    robot : PFVARobot
        The nominal model (what the user has).
    hidden : iterable of effects
        The effects the true system has in addition (see the module docstring).
    duration, dt : float
        Run length and nominal sample step [s].
    seed : int
        Random seed (trajectory and noise).
    torque_noise : float
        Torque sensor noise as a fraction of each channel's standard deviation.
    torque_noise_abs : float
        Added absolute torque noise [N·m].
    encoder_counts : int
        Encoder counts per shaft revolution (angles are quantized to 2π/counts).
    angle_noise : float
        White angle noise before quantization [rad].
    jitter : float
        Sampling jitter: each sample time moves by up to ±jitter/2 · dt (uniform).
    output_encoder : bool
        Also record ``J.q`` of every PFVA joint (needed to see a ratio error).
    record_velocity : bool
        Also record exact ``dq`` columns.
    trajectory : Trajectory, optional
        Default :func:`exciting_trajectory` with ``trajectory_options``.

    Returns
    -------
    (Measurement, Truth)
        Columns ``J.va.q``, ``J.fa.q``, ``J.va.tau``, ``J.fa.tau`` (PFVA joints) and ``J.q``,
        ``J.tau`` (Gear joints, joint side); ``meta`` records the generator settings (not the
        hidden effects).
    """
    rng = np.random.default_rng(seed + 1)
    hidden = list(hidden)
    truth_model = apply_effects(robot, hidden)
    traj = trajectory or exciting_trajectory(robot, seed=seed, duration=duration,
                                             **dict(trajectory_options or {}))
    T = int(round(duration / dt)) + 1
    t = np.arange(T) * dt + rng.uniform(-0.5, 0.5, T) * jitter * dt
    t[0] = 0.0
    t = np.sort(t)
    phi, dphi, ddphi = traj(t)
    gamma = truth_model.predict_inputs(phi, dphi, ddphi)
    cm = ChannelMap.from_robot(robot)
    tau = gamma * cm.torque_scale
    sd = np.std(tau, axis=0) * torque_noise + torque_noise_abs
    tau = tau + rng.normal(size=tau.shape) * sd
    res = 2 * math.pi / encoder_counts

    def quant(x: np.ndarray) -> np.ndarray:
        x = x + (rng.normal(size=x.shape) * angle_noise if angle_noise else 0.0)
        return np.round(x / res) * res

    cols: dict[str, np.ndarray] = {}
    tr_true = truth_model.robot.transmission
    q_true = phi / cm.angle_scale + cm.angle_offset  # column units (joint side for gears)
    for k, pre in enumerate(cm.prefixes):
        cols[f"{pre}.q"] = quant(q_true[:, k])
        if record_velocity:
            cols[f"{pre}.dq"] = dphi[:, k] / cm.angle_scale[k]
        cols[f"{pre}.tau"] = tau[:, k]
    if output_encoder:
        th = tr_true.joint_positions(phi)
        for i, j in enumerate(tr_true.joint_names):
            if isinstance(tr_true.specs[j], PFVA):
                cols[f"{j}.q"] = quant(th[:, i])
    meta = {"generator": "pfva_dyn.synthetic.generate", "robot": robot.name, "seed": seed,
            "dt_nominal": dt, "jitter": jitter, "torque_noise_rel": torque_noise,
            "torque_noise_abs": torque_noise_abs, "encoder_counts": encoder_counts,
            "angle_noise": angle_noise}
    m = Measurement(t, cols, meta)
    noise = {"tau_std": dict(zip(cm.channels, sd.tolist())), "encoder_resolution": res,
             "angle_noise": angle_noise, "jitter": jitter}
    return m, Truth(truth_model, hidden, traj, noise)
