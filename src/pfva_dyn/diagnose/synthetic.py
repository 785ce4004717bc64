"""Measurement files with hidden effects: the data generator behind the diagnosis tests.

:func:`generate` drives a robot along an exciting trajectory (a Fourier series per input,
scaled into joint and motor limits), computes the input torques of a *true* model (the robot
plus hidden effects, :func:`pfva_dyn.diagnose.apply_effects`) by inverse dynamics, and
records them as a measurement would be: encoder quantization and noise on the angles, sensor
noise on the torques, jittered sample times. Velocities and accelerations are not recorded
(the diagnosis estimates them), unless asked.

Hidden effects are the objects the diagnosis identifies: :mod:`pfva_dyn.model.effects` effects
(``Viscous``, ``Coulomb``, ``Stribeck``, ``PositionRipple``, ``CoupledViscous``,
``Efficiency``) and the model-level ones of the same module:
:class:`~pfva_dyn.model.effects.Offset`, :class:`~pfva_dyn.model.effects.Payload`,
:class:`~pfva_dyn.model.effects.InertialDelta`, :class:`~pfva_dyn.model.effects.RatioError`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._validate import count, real
from ..dynamics import Trajectory, exciting_trajectory
from ..measure import Measurement
from ..model import PFVA, PFVARobot
from .library.kinds import KINDS
from .library.modelspec import ModelSpec, apply_effects
from .states.preparation import ChannelMap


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


def generate(
    robot: PFVARobot,
    hidden: Iterable[Any] = (),
    *,
    duration: float = 20.0,
    dt: float = 1e-3,
    seed: int = 0,
    torque_noise: float = 0.005,
    torque_noise_abs: float = 1e-3,
    encoder_counts: int = 2**16,
    angle_noise: float = 0.0,
    jitter: float = 0.2,
    output_encoder: bool = False,
    output_encoder_counts: int | None = None,
    record_velocity: bool = False,
    trajectory: Trajectory | None = None,
    trajectory_options: Mapping[str, Any] | None = None,
) -> tuple[Measurement, Truth]:
    """Make a measurement of ``robot`` with hidden extra effects.

    Parameters
    ----------
    robot : PFVARobot
        The nominal model (what the user has).
    hidden : iterable of effects
        The effects the true system has in addition (see the module docstring).
    duration, dt : float
        Run length and nominal sample step [s].
    seed : int >= 0
        Random seed (trajectory and noise).
    torque_noise : float
        Torque sensor noise as a fraction of each channel's standard deviation.
    torque_noise_abs : float
        Added absolute torque noise [N·m].
    encoder_counts : int >= 1
        Encoder counts per motor-shaft revolution (angles are quantized to 2π/counts; a Gear
        joint's joint-side column carries its motor encoder's resolution 2π/(counts N)).
    angle_noise : float
        White angle noise before quantization [rad].
    jitter : float in [0, 1)
        Sampling jitter: each sample time moves by up to ±jitter/2 · dt (uniform).
    output_encoder : bool
        Also record ``J.q`` of every PFVA joint (needed to see a ratio error; fused with the
        input encoders by the state estimation).
    output_encoder_counts : int, optional
        Counts per revolution of the output encoders (default ``encoder_counts``).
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
    duration = real("generate", "duration", duration, positive=True)
    dt = real("generate", "dt", dt, positive=True)
    if dt >= duration:
        raise ValueError(
            f"generate: dt = {dt!r} s is not smaller than duration = {duration!r} "
            "s; expected a step that divides the run into samples"
        )
    seed = count("generate", "seed", seed, minimum=0)
    for name, v in (
        ("torque_noise", torque_noise),
        ("torque_noise_abs", torque_noise_abs),
        ("angle_noise", angle_noise),
    ):
        real("generate", name, v, nonneg=True)
    encoder_counts = count("generate", "encoder_counts", encoder_counts)
    if output_encoder_counts is not None:
        output_encoder_counts = count("generate", "output_encoder_counts", output_encoder_counts)
    if not real("generate", "jitter", jitter, nonneg=True) < 1.0:  # samples stay in order
        raise ValueError(f"generate: jitter = {jitter!r}; expected a fraction of dt in [0, 1)")
    hidden = _hidden_effects(hidden)
    rng = np.random.default_rng(seed + 1)
    truth_model = apply_effects(robot, hidden)
    traj = trajectory or exciting_trajectory(
        robot, seed=seed, duration=duration, **dict(trajectory_options or {})
    )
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

    def quant(x: np.ndarray, res: float = res) -> np.ndarray:
        x = x + (rng.normal(size=x.shape) * angle_noise if angle_noise else 0.0)
        return np.round(x / res) * res

    res_out = 2 * math.pi / (output_encoder_counts or encoder_counts)

    cols: dict[str, np.ndarray] = {}
    tr_true = truth_model.robot.transmission
    q_true = phi / cm.angle_scale + cm.angle_offset  # column units (joint side for gears)
    for k, pre in enumerate(cm.prefixes):
        # encoders sit on the motor shafts: a Gear joint's joint-side column is the quantized
        # motor angle divided by the reduction
        cols[f"{pre}.q"] = (
            quant(phi[:, k]) / cm.angle_scale[k] + cm.angle_offset[k]
            if cm.roles[k] == "motor"
            else quant(q_true[:, k])
        )
        if record_velocity:
            cols[f"{pre}.dq"] = dphi[:, k] / cm.angle_scale[k]
        cols[f"{pre}.tau"] = tau[:, k]
    if output_encoder:
        th = tr_true.joint_positions(phi)
        for i, j in enumerate(tr_true.joint_names):
            if isinstance(tr_true.specs[j], PFVA):
                cols[f"{j}.q"] = quant(th[:, i], res_out)
    meta = {
        "generator": "pfva_dyn.diagnose.synthetic.generate",
        "robot": robot.name,
        "seed": seed,
        "dt_nominal": dt,
        "jitter": jitter,
        "torque_noise_rel": torque_noise,
        "torque_noise_abs": torque_noise_abs,
        "encoder_counts": encoder_counts,
        "angle_noise": angle_noise,
        "output_encoder_counts": output_encoder_counts,
    }
    m = Measurement(t, cols, meta)
    noise = {
        "tau_std": dict(zip(cm.channels, sd.tolist())),
        "encoder_resolution": res,
        "output_encoder_resolution": res_out if output_encoder else None,
        "angle_noise": angle_noise,
        "jitter": jitter,
    }
    return m, Truth(truth_model, hidden, traj, noise)


def _hidden_effects(hidden: Any) -> list[Any]:
    """``hidden`` as a list of effect objects, refused (``TypeError`` saying what it must be
    and listing the kinds) when it is a string, a mapping, not iterable or holds other
    objects."""
    expected = (
        "expected a list of effect objects (pfva_dyn.model.effects: Viscous, Coulomb, "
        "Stribeck, PositionRipple, CoupledViscous, Efficiency, Offset, Payload, "
        f"InertialDelta, RatioError) of the kinds {', '.join(KINDS)}; e.g. "
        "[Coulomb('elbow', 'motor', 0.3, 0.3)]"
    )
    if isinstance(hidden, (str, bytes, Mapping)) or not isinstance(hidden, Iterable):
        raise TypeError(f"generate: hidden = {hidden!r}; {expected}")
    out = list(hidden)
    bad = [e for e in out if not isinstance(getattr(e, "kind", None), str)]
    if bad:
        raise TypeError(f"generate: hidden holds {bad[0]!r}, not an effect; {expected}")
    return out
