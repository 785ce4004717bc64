"""Measurement files with hidden effects: the data generator behind the diagnosis tests.

:func:`generate` drives a robot along an exciting trajectory (a Fourier series per input,
scaled into joint and motor limits), computes the input torques of a *true* model (the robot
plus hidden effects, :func:`pfva_dyn.diagnose.apply_effects`) by inverse dynamics, and
records them as a measurement would be: encoder quantization and noise on the angles, sensor
noise on the torques, jittered sample times. Velocities and accelerations are not recorded
(the diagnosis estimates them), unless asked.

:class:`Habits` adds what real logs do and clean generated runs do not (design note
*measurement-format*, "Logs from real robots"): torques low-passed by the lab before storing,
torques computed from quantized motor currents with a wrong torque constant, irregular steps
and repeated first samples, a delay between the torque and the angle channels, friction that
drifts as the joints warm up (:class:`Drift`), and backlash between motor and joint. What was
applied is recorded in :attr:`Truth.habits` and :attr:`Truth.applied`, never in the
measurement's ``meta`` (which the diagnosis reads).

Hidden effects are the objects the diagnosis identifies: :mod:`pfva_dyn.model.effects` effects
(``Viscous``, ``Coulomb``, ``Stribeck``, ``PositionRipple``, ``CoupledViscous``,
``Efficiency``) and the model-level ones of the same module:
:class:`~pfva_dyn.model.effects.Offset`, :class:`~pfva_dyn.model.effects.Payload`,
:class:`~pfva_dyn.model.effects.InertialDelta`, :class:`~pfva_dyn.model.effects.RatioError`,
:class:`~pfva_dyn.model.effects.InputInertia` (an input's inertia: the truth's transmission).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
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

PerChannel = float | Mapping[str, float]
"""A number for every channel, or ``{input name: number}`` (``"joint2.fa"``, ``"slide.motor"``:
the robot's ``input_names``; inputs left out get 0)."""

_PROFILES = ("exponential", "linear")


@dataclass(frozen=True)
class Drift:
    """Friction drift over a run (warm-up): a symmetric Coulomb level on one input that changes.

    The channel torque gets ``level(t) · sign(velocity)`` with
    ``level(t) = level · (1 + change · p(t))``, ``p(0) = 0`` and ``p(duration) = 1``:
    ``p = t / duration`` (``"linear"``) or ``p = (1 − exp(−t/τ)) / (1 − exp(−duration/τ))``
    (``"exponential"``, a warm-up that slows down). The effect is not among the hidden effects
    of the true model (:attr:`Truth.model`): it is a habit of the log.

    Parameters
    ----------
    joint : str
        URDF joint name.
    input : {"va", "fa", "motor"}
        Input role.
    level : float >= 0
        Coulomb level at the start of the run, in channel units [N·m] (joint side for a Gear
        joint; N on a prismatic joint).
    change : float > -1
        Relative change of the level over the run (``-0.4``: falls by 40 %).
    profile : {"exponential", "linear"}
    time_constant : float > 0, optional
        τ of the exponential profile [s]; default ``duration / 3``.
    """

    joint: str
    input: str
    level: float
    change: float = -0.4
    profile: str = "exponential"
    time_constant: float | None = None

    def __post_init__(self) -> None:
        for name in ("joint", "input"):
            v = getattr(self, name)
            if not isinstance(v, str) or not v:
                raise TypeError(f"Drift: {name} = {v!r}; expected a non-empty string")
        real("Drift", "level", self.level, nonneg=True)
        real("Drift", "change", self.change, low=-1.0)
        if self.profile not in _PROFILES:
            raise ValueError(f"Drift: profile = {self.profile!r}; expected one of {_PROFILES}")
        if self.time_constant is not None:
            real("Drift", "time_constant", self.time_constant, positive=True)

    def levels(self, t: np.ndarray, duration: float) -> np.ndarray:
        """The Coulomb level [channel units] at times ``t`` (T,) [s] of a run of ``duration`` s."""
        if self.profile == "linear":
            p = t / duration
        else:
            tau = self.time_constant or duration / 3
            p = -np.expm1(-t / tau) / -math.expm1(-duration / tau)
        return self.level * (1.0 + self.change * p)


@dataclass(frozen=True)
class Habits:
    """What real logs do that clean generated runs do not, for :func:`generate` (``habits=``).

    Every field's default leaves the run as it is. Torque columns go through, in order:
    delay, drift, gain error (current × nominal constant), sensor noise, current quantization,
    the lab's low pass; angle columns get the backlash before the encoder quantization; then
    the first row is repeated.

    Parameters
    ----------
    prefilter : float > 0, optional
        Cutoff [Hz] of the Butterworth low pass the lab applied to every torque column before
        storing it (at the log's mean sample rate, started at rest on the first sample, as a
        logger would), so the file carries almost no sample-to-sample noise.
    prefilter_order : int >= 1
        Order of that filter.
    prefilter_zero_phase : bool
        Filter forwards and backwards (no lag, twice the order's attenuation) instead of
        causally.
    gain_error : float > -1 or mapping
        Torques computed from motor currents: logged torque = current × nominal torque
        constant, the true constant being nominal × (1 + gain_error), so the logged torque is
        the true one / (1 + gain_error) (before noise and quantization).
    torque_quantum : float > 0 or mapping, optional
        The current's quantization step times the nominal torque constant, in channel units
        [N·m] (× the reduction for a Gear joint's joint-side column): logged torques are
        multiples of it.
    rate : (float, float), optional
        Irregular sampling between ``rate[0]`` and ``rate[1]`` [Hz] (e.g. ``(100, 200)``):
        every step is drawn uniformly in ``[1/rate[1], 1/rate[0]]`` s, replacing ``dt`` and
        ``jitter`` (the meta then records ``dt_nominal`` and ``jitter`` as ``None``).
    repeated_first : int >= 0
        Copies of the first row written before it (same time stamp and values, as some
        loggers write; read such a file with ``duplicates="drop"``).
    delay : float >= 0 or mapping
        Delay [s] of the torque channels behind the angle channels: torque columns hold the
        true torques at ``t − delay`` (sampled there, not shifted by whole samples).
    drift : sequence of Drift
        Friction drift over the run (:class:`Drift`).
    backlash : float >= 0 or mapping
        Width b [rad, column units: joint side for a Gear joint] of a dead zone between motor
        and joint. Quasi-static model: the load follows the trajectory and the motor side
        leads it by b/2 in the direction of the transmitted (true, undelayed) channel torque,
        so an input's encoder column reads the true angle + (b/2)·sign(torque) and jumps by b
        when the torque changes sign. Output encoders (``J.q``) and ``record_velocity``
        columns stay load side.
    stamp_jitter : float in [0, 1)
        The logger stamps each row at its own time, not when the robot took the sample: a
        row's time stamp is the true sample time moved by up to ±stamp_jitter/2 of the
        shortest step (uniform), its values those of the true time (so the angles read at
        the stamps carry a timing error).
    stale : float in [0, 1)
        Fraction of the rows (never the first) that repeat the previous row's values under
        their own time stamp, as a logger polling faster than the robot publishes writes.
    velocity_lag : float >= 0
        The ``record_velocity`` columns trail the true velocity by this [s] (the robot's own
        causal estimate), sampled there.
    velocity_noise : float >= 0
        White noise std of the ``record_velocity`` columns [column units per s].
    """

    prefilter: float | None = None
    prefilter_order: int = 2
    prefilter_zero_phase: bool = False
    gain_error: PerChannel = 0.0
    torque_quantum: PerChannel | None = None
    rate: tuple[float, float] | None = None
    repeated_first: int = 0
    delay: PerChannel = 0.0
    drift: tuple[Drift, ...] = ()
    backlash: PerChannel = 0.0
    stamp_jitter: float = 0.0
    stale: float = 0.0
    velocity_lag: float = 0.0
    velocity_noise: float = 0.0

    def __post_init__(self) -> None:
        if self.prefilter is not None:
            real("Habits", "prefilter", self.prefilter, positive=True)
        count("Habits", "prefilter_order", self.prefilter_order)
        if not isinstance(self.prefilter_zero_phase, bool):
            raise TypeError(
                f"Habits: prefilter_zero_phase = {self.prefilter_zero_phase!r}; "
                "expected True or False"
            )
        _per_channel("gain_error", self.gain_error, low=-1.0)
        if self.torque_quantum is not None:
            _per_channel("torque_quantum", self.torque_quantum, positive=True)
        if self.rate is not None:
            r = self.rate
            if isinstance(r, (str, bytes)) or not isinstance(r, Sequence) or len(r) != 2:
                raise TypeError(
                    f"Habits: rate = {r!r}; expected (lowest, highest) sample rate "
                    "[Hz], e.g. (100.0, 200.0)"
                )
            lo = real("Habits", "rate[0]", r[0], positive=True)
            if real("Habits", "rate[1]", r[1], positive=True) < lo:
                raise ValueError(
                    f"Habits: rate = {r!r}; expected (lowest, highest) with lowest <= highest [Hz]"
                )
            object.__setattr__(self, "rate", (lo, float(r[1])))
        count("Habits", "repeated_first", self.repeated_first, minimum=0)
        _per_channel("delay", self.delay, nonneg=True)
        if isinstance(self.drift, Drift) or not isinstance(self.drift, Iterable):
            raise TypeError(
                f"Habits: drift = {self.drift!r}; expected a sequence of Drift, "
                "e.g. (Drift('joint2', 'fa', 0.5, -0.4),)"
            )
        drift = tuple(self.drift)
        bad = [d for d in drift if not isinstance(d, Drift)]
        if bad:
            raise TypeError(f"Habits: drift holds {bad[0]!r}; expected Drift objects")
        object.__setattr__(self, "drift", drift)
        _per_channel("backlash", self.backlash, nonneg=True)
        for name in ("stamp_jitter", "stale"):
            if not real("Habits", name, getattr(self, name), nonneg=True) < 1.0:
                raise ValueError(
                    f"Habits: {name} = {getattr(self, name)!r}; expected a fraction in [0, 1)"
                )
        real("Habits", "velocity_lag", self.velocity_lag, nonneg=True)
        real("Habits", "velocity_noise", self.velocity_noise, nonneg=True)


def _per_channel(name: str, v: Any, **bounds: Any) -> None:
    """Refuse ``v`` unless it is a number (in ``bounds``) or a mapping of names to such."""
    if isinstance(v, Mapping):
        for k, x in v.items():
            if not isinstance(k, str):
                raise TypeError(
                    f"Habits: {name} has key {k!r}; expected input names such as 'joint2.fa'"
                )
            real("Habits", f"{name}[{k!r}]", x, **bounds)
    else:
        real("Habits", name, v, **bounds)


@dataclass
class Truth:
    """What :func:`generate` hid, for tests and demonstrations.

    Attributes
    ----------
    model : ModelSpec
        The true model (robot with the hidden effects; not the habits).
    hidden : list
        The hidden effect objects.
    trajectory : Trajectory
    noise : dict
        ``tau_std`` {channel: N·m}, ``encoder_resolution`` [rad], ``angle_noise`` [rad],
        ``jitter`` (fraction of dt).
    habits : Habits or None
        The habits asked for.
    applied : dict
        The habits as applied, per column (empty without habits): ``delay`` [s],
        ``gain_error``, ``torque_quantum`` [N·m] {torque column: value}; ``backlash`` [rad]
        {angle column: value}; ``drift`` {torque column: Drift}; ``prefilter`` (cutoff [Hz],
        order, zero_phase, fs [Hz] the filter ran at); ``steps`` (min, max) [s];
        ``repeated_first``.
    """

    model: ModelSpec
    hidden: list[Any]
    trajectory: Trajectory
    noise: dict[str, Any] = field(default_factory=dict)
    habits: Habits | None = None
    applied: dict[str, Any] = field(default_factory=dict)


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
    habits: Habits | None = None,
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
    habits : Habits, optional
        What real logs do (pre-filtered or current-based torques, irregular steps, delays,
        drift, backlash); recorded in ``Truth.habits`` and ``Truth.applied``, not in ``meta``.
        ``None`` (default) gives exactly the run without it.

    Returns
    -------
    (Measurement, Truth)
        Columns ``J.va.q``, ``J.fa.q``, ``J.va.tau``, ``J.fa.tau`` (PFVA joints) and ``J.q``,
        ``J.tau`` (Gear joints, joint side); ``meta`` records the generator settings (not the
        hidden effects, nor the habits).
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
    if habits is not None and not isinstance(habits, Habits):
        raise TypeError(
            f"generate: habits = {habits!r}; expected a Habits object "
            "(pfva_dyn.diagnose.synthetic.Habits) or None"
        )
    hidden = _hidden_effects(hidden)
    rng = np.random.default_rng(seed + 1)
    truth_model = apply_effects(robot, hidden)
    traj = trajectory or exciting_trajectory(
        robot, seed=seed, duration=duration, **dict(trajectory_options or {})
    )
    cm = ChannelMap.from_robot(robot)
    hb = _Applied(habits or Habits(), cm, duration)
    if hb.habits.rate is None:
        T = int(round(duration / dt)) + 1
        t = np.arange(T) * dt + rng.uniform(-0.5, 0.5, T) * jitter * dt
        t[0] = 0.0
        t = np.sort(t)
    else:
        t = _irregular_times(hb.habits.rate, duration, np.random.default_rng((seed, 29)))
    phi, dphi, ddphi = traj(t)
    gamma = truth_model.predict_inputs(phi, dphi, ddphi)
    tau = hb.torques(t, gamma * cm.torque_scale, dphi, traj, truth_model)  # (the habits'
    sd = np.std(tau, axis=0) * torque_noise + torque_noise_abs  # defaults: no-ops)
    tau = tau / (1.0 + hb.gain_error) + rng.normal(size=tau.shape) * sd
    tau = hb.sensor(t, tau)
    # what the input encoders see: the motor side
    phi_enc = phi + hb.backlash / 2 * np.sign(hb.tau_physical) * cm.angle_scale[cm.index]
    res = 2 * math.pi / encoder_counts

    def quant(x: np.ndarray, res: float = res) -> np.ndarray:
        x = x + (rng.normal(size=x.shape) * angle_noise if angle_noise else 0.0)
        return np.round(x / res) * res

    res_out = 2 * math.pi / (output_encoder_counts or encoder_counts)
    hh = hb.habits
    dphi_log = traj(t - hh.velocity_lag)[1] if hh.velocity_lag else dphi
    if hh.velocity_noise:
        dphi_log = dphi_log + rng.normal(size=dphi_log.shape) * hh.velocity_noise * np.abs(
            cm.angle_scale)

    cols: dict[str, np.ndarray] = {}
    tr_true = truth_model.robot.transmission
    q_enc = phi_enc / cm.angle_scale + cm.angle_offset  # column units (joint side for gears)
    for k, pre in enumerate(cm.prefixes):
        # encoders sit on the motor shafts: a Gear joint's joint-side column is the quantized
        # motor angle divided by the reduction
        cols[f"{pre}.q"] = (
            quant(phi_enc[:, k]) / cm.angle_scale[k] + cm.angle_offset[k]
            if cm.roles[k] == "motor"
            else quant(q_enc[:, k])
        )
        if record_velocity:
            cols[f"{pre}.dq"] = dphi_log[:, k] / cm.angle_scale[k]
        cols[f"{pre}.tau"] = tau[:, k]
    if output_encoder:
        th = tr_true.joint_positions(phi)
        for i, j in enumerate(tr_true.joint_names):
            if isinstance(tr_true.specs[j], PFVA):
                cols[f"{j}.q"] = quant(th[:, i], res_out)
    if hh.stale or hh.stamp_jitter:
        t, cols = _logger(t, cols, hh, np.random.default_rng((seed, 31)))
    if hb.habits.rate is not None:
        dt = jitter = None  # not what sampled this run
    n = hb.habits.repeated_first
    if n:
        t = np.concatenate([np.full(n, t[0]), t])
        cols = {k: np.concatenate([np.full(n, v[0]), v]) for k, v in cols.items()}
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
    return m, Truth(truth_model, hidden, traj, noise, habits, hb.record() if habits else {})


def _logger(
    t: np.ndarray, cols: dict[str, np.ndarray], habits: Habits, rng: np.random.Generator
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The rows as a logger writes them: stale repeats of the previous row's values, and
    time stamps of the logger's own clock (:class:`Habits` ``stale``, ``stamp_jitter``)."""
    T = t.size
    if habits.stale:
        rep = rng.random(T) < habits.stale
        rep[0] = False
        idx = np.arange(T)
        idx[rep] = 0
        idx = np.maximum.accumulate(idx)  # a repeat holds the last fresh row's values
        cols = {k: v[idx] for k, v in cols.items()}
    if habits.stamp_jitter and T > 1:
        step = float(np.min(np.diff(t)))
        t = t + rng.uniform(-0.5, 0.5, T) * habits.stamp_jitter * step
        t[0] = max(t[0], 0.0)
        t = np.maximum.accumulate(t)
    return t, cols


def _irregular_times(
    rate: tuple[float, float], duration: float, rng: np.random.Generator
) -> np.ndarray:
    """Sample times [s] from 0 to at most ``duration``, steps uniform in
    [1/rate[1], 1/rate[0]]."""
    lo, hi = 1.0 / rate[1], 1.0 / rate[0]
    steps = rng.uniform(lo, hi, int(math.ceil(duration / lo)) + 1)
    t = np.concatenate([[0.0], np.cumsum(steps)])
    return t[t <= duration]


class _Applied:
    """The habits of one :func:`generate` call, resolved per channel (arrays (m_c,)) and
    applied to its torque columns."""

    def __init__(self, habits: Habits, cm: ChannelMap, duration: float) -> None:
        self.habits, self.cm, self.duration = habits, cm, duration
        self.gain_error = self._values("gain_error", habits.gain_error)
        self.quantum = self._values("torque_quantum", habits.torque_quantum or 0.0)
        self.delay = self._values("delay", habits.delay)
        self.backlash = self._values("backlash", habits.backlash)
        self.drift: list[tuple[int, Drift]] = []
        for d in habits.drift:
            name = f"{d.joint}.{d.input}"
            if name not in cm.inputs:
                raise ValueError(
                    f"generate: habits.drift holds {d!r}, whose input {name!r} is "
                    f"not an input of the robot; inputs are {list(cm.inputs)}"
                )
            self.drift.append((cm.inputs.index(name), d))
        self.fs: float | None = None
        self.steps: tuple[float, float] | None = None
        self.tau_physical = np.zeros(0)

    def _values(self, name: str, v: Any) -> np.ndarray:
        if not isinstance(v, Mapping):
            return np.full(len(self.cm.inputs), float(v))
        bad = [k for k in v if k not in self.cm.inputs]
        if bad:
            raise ValueError(
                f"generate: habits.{name} has key {bad[0]!r}, not an input of the "
                f"robot; expected input names {list(self.cm.inputs)}"
            )
        return np.array([float(v.get(k, 0.0)) for k in self.cm.inputs])

    def _physical(self, t: np.ndarray, tau: np.ndarray, dphi: np.ndarray) -> np.ndarray:
        """Channel torques ``tau`` (T, m_c) at ``t`` plus the drifting friction (``tau``
        itself without drift: a copy could change the later reductions' last bits)."""
        if self.drift:
            tau = tau.copy()
        for k, d in self.drift:
            tau[:, k] += d.levels(np.clip(t, 0.0, self.duration), self.duration) * np.sign(
                dphi[:, k] * self.cm.torque_scale[k]
            )
        return tau

    def torques(
        self, t: np.ndarray, tau: np.ndarray, dphi: np.ndarray, traj: Any, model: ModelSpec
    ) -> np.ndarray:
        """The true channel torques at ``t`` (kept for the backlash) and as the torque
        columns see them: with drift, each channel at ``t − delay``."""
        steps = np.diff(t)
        self.steps = (float(steps.min()), float(steps.max()))
        self.tau_physical = out = self._physical(t, tau, dphi)
        if (self.delay > 0).any():
            out = out.copy()
        for d in np.unique(self.delay[self.delay > 0]):
            ph, dph, ddph = traj(t - d)
            late = self._physical(
                t - d, model.predict_inputs(ph, dph, ddph) * self.cm.torque_scale, dph
            )
            k = self.delay == d
            out[:, k] = late[:, k]
        return out

    def sensor(self, t: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Current quantization, then the lab's low pass, on noisy torques (T, m_c)."""
        q = self.quantum
        tau = np.where(q > 0, np.round(tau / np.where(q > 0, q, 1.0)) * q, tau)
        h = self.habits
        if h.prefilter is None:
            return tau
        from scipy import signal

        self.fs = 1.0 / float(np.mean(np.diff(t)))
        if not h.prefilter < self.fs / 2:
            raise ValueError(
                f"generate: habits.prefilter = {h.prefilter!r} Hz; expected a "
                f"cutoff below the Nyquist frequency {self.fs / 2:.6g} Hz of the "
                "run's mean sample rate"
            )
        sos = signal.butter(h.prefilter_order, h.prefilter, fs=self.fs, output="sos")
        if h.prefilter_zero_phase:
            return signal.sosfiltfilt(sos, tau, axis=0)
        zi = signal.sosfilt_zi(sos)[:, :, None] * tau[0][None, None, :]
        return signal.sosfilt(sos, tau, axis=0, zi=zi)[0]

    def record(self) -> dict[str, Any]:
        """What was applied, per column (:attr:`Truth.applied`)."""
        ch, h = self.cm.channels, self.habits
        return {
            "delay": dict(zip(ch, self.delay.tolist())),
            "gain_error": dict(zip(ch, self.gain_error.tolist())),
            "torque_quantum": dict(zip(ch, self.quantum.tolist())),
            "backlash": {f"{p}.q": b for p, b in zip(self.cm.prefixes, self.backlash.tolist())},
            "drift": {ch[k]: d for k, d in self.drift},
            "prefilter": None
            if h.prefilter is None
            else {
                "cutoff": h.prefilter,
                "order": h.prefilter_order,
                "zero_phase": h.prefilter_zero_phase,
                "fs": self.fs,
            },
            "steps": self.steps,
            "repeated_first": h.repeated_first,
        }


def _hidden_effects(hidden: Any) -> list[Any]:
    """``hidden`` as a list of effect objects, refused (``TypeError`` saying what it must be
    and listing the kinds) when it is a string, a mapping, not iterable or holds other
    objects."""
    expected = (
        "expected a list of effect objects (pfva_dyn.model.effects: Viscous, Coulomb, "
        "Stribeck, PositionRipple, CoupledViscous, Efficiency, Offset, Payload, "
        "InertialDelta, GravityTilt, TorqueGain, InputInertia, RatioError) of the kinds "
        f"{', '.join(KINDS)}; e.g. "
        "[Coulomb('elbow', 'motor', 0.3, 0.3)]"
    )
    if isinstance(hidden, (str, bytes, Mapping)) or not isinstance(hidden, Iterable):
        raise TypeError(f"generate: hidden = {hidden!r}; {expected}")
    out = list(hidden)
    bad = [e for e in out if not isinstance(getattr(e, "kind", None), str)]
    if bad:
        raise TypeError(f"generate: hidden holds {bad[0]!r}, not an effect; {expected}")
    return out
