"""Model versus measurement: prepare a run, compare, and see where the model fails.

Workflow (see ``docs/diagnosis.md``)::

    run = prepare(measurement, robot)                  # uniform grid, derivatives, filter
    pred = predict_baseline(robot, run)                # (T, m) model torques, channel units
    rep = compare(run, pred)                           # RMS per channel, fit %, windows
    diag = residual_diagnostics(run, run.tau - pred)   # where and how it fails, in words

Channels
--------
Residuals are named as the measurement columns: ``J.va.tau`` / ``J.fa.tau`` for the two inputs
of a PFVA joint, ``J.tau`` for a single-input (Gear) joint, whose measurement is joint side
(design note *measurement-format*). :class:`ChannelMap` is the one place where robot inputs
(``robot.input_names``: ``J.va``, ``J.fa``, ``J.motor``) are mapped to measurement columns and
units: for a Gear of ratio g = 1/N, φ = (θ − offset)/g and the joint-side torque is Γ/g.

Filtering
---------
Velocities and accelerations missing from the run are estimated by
:func:`pfva_dyn.measure.estimate_derivatives` (recorded in ``meta["derivative_filter"]``).
With ``filter_torque=True`` the measured torques get the same zero-phase low pass, and every
predicted torque column is filtered identically before comparison ("parallel filtering"), so
that discontinuous terms (Coulomb friction) are compared like for like. Fitting and diagnostics
then use a decimated grid (step ``fit_dt``); the whiteness test uses a further decimation to
the Nyquist rate of the filter band (step ``1 / (2 cutoff)``), because a low-passed residual
can never be white at the raw rate.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import measure as _meas
from ..model import PFVA, PFVARobot

# --------------------------------------------------------------------------------------------
# channel mapping (the one place)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ChannelMap:
    """Map between robot inputs and measurement columns.

    Attributes
    ----------
    inputs : tuple of str, length m
        ``robot.input_names`` (``"J.va"``, ``"J.fa"``, ``"J.motor"``).
    prefixes : tuple of str, length m
        Column prefix of each input: ``"J.va"``, ``"J.fa"``, or ``"J"`` for a Gear joint.
    channels : tuple of str, length m
        Torque columns (``"J.va.tau"``, ``"J.tau"``): the residual channel names.
    joints : tuple of str, length m
        Joint name of each input.
    roles : tuple of str, length m
        ``"va"``, ``"fa"`` or ``"motor"``.
    angle_scale : (m,) array
        φ = (q_column − angle_offset) · angle_scale  (1 for PFVA inputs, 1/g = N for a Gear).
    angle_offset : (m,) array
        Joint offset subtracted from a Gear joint's column [rad].
    torque_scale : (m,) array
        Channel torque = Γ · torque_scale (1 for PFVA inputs, 1/g for a Gear: joint side).
    output_encoders : tuple of str
        ``"J.q"`` columns of PFVA joints (optional output encoders), one per joint (n).
    """

    inputs: tuple[str, ...]
    prefixes: tuple[str, ...]
    channels: tuple[str, ...]
    joints: tuple[str, ...]
    roles: tuple[str, ...]
    angle_scale: np.ndarray
    angle_offset: np.ndarray
    torque_scale: np.ndarray
    output_encoders: tuple[str, ...]

    @classmethod
    def from_robot(cls, robot: PFVARobot) -> ChannelMap:
        """Build the map for a robot (its transmission decides the column naming)."""
        tr = robot.transmission
        pre, ch, js, roles = [], [], [], []
        asc = np.ones(tr.m)
        aoff = np.zeros(tr.m)
        tsc = np.ones(tr.m)
        for k, name in enumerate(tr.input_names):
            j, role = name.rsplit(".", 1)
            js.append(j)
            roles.append(role)
            if role == "motor":
                ji = tr.input_joint[k]
                pre.append(j)
                asc[k] = 1.0 / tr.g[k]
                aoff[k] = tr.offset[ji]
                tsc[k] = 1.0 / tr.g[k]
            else:
                pre.append(name)
            ch.append(pre[-1] + ".tau")
        enc = tuple(f"{j}.q" for j in tr.joint_names)
        return cls(tuple(tr.input_names), tuple(pre), tuple(ch), tuple(js), tuple(roles),
                   asc, aoff, tsc, enc)

    def columns(self, suffix: str) -> list[str]:
        """Measurement column names ``prefix + "." + suffix`` for every input."""
        return [f"{p}.{suffix}" for p in self.prefixes]

    def channel_of(self, joint: str, role: str) -> int:
        """Index of the input (and residual channel) of ``joint`` with role ``role``."""
        key = f"{joint}.{role}"
        if key not in self.inputs:
            raise KeyError(f"no input {key!r}; inputs are {list(self.inputs)}")
        return self.inputs.index(key)

    def public_input(self, role: str | None) -> str | None:
        """Role as reported: ``va``/``fa`` for PFVA inputs, ``joint`` for a Gear joint."""
        return "joint" if role == "motor" else role


@dataclass
class PreparedRun:
    """A measured run on a uniform grid, in robot-input form.

    Attributes
    ----------
    t : (T,) array
        Uniform time [s].
    phi, dphi, ddphi : (T, m) arrays
        Input angles [rad], velocities [rad/s], accelerations [rad/s²].
    tau : (T, m) array
        Measured torques in channel units [N·m] (filtered if ``sos`` is set).
    theta_meas : (T, n) array
        Output-encoder angles of PFVA joints [rad]; NaN columns where absent.
    cmap : ChannelMap
    meta : dict
        Measurement meta plus the preparation record (``derivative_filter``,
        ``torque_filter``, ``resample``, ``fit_dt``, ``split``).
    sos : array or None
        The zero-phase low pass applied to the torques (and to be applied to predictions).
    padlen : int
        Padding of that filter [samples].
    fit_index : (N,) int array
        Samples of the decimated fitting grid (edges trimmed).
    train, held : (N,) bool arrays
        Contiguous split of the fitting grid by time (held-out at the end).
    white_step : int
        Further decimation of the fitting grid used by the whiteness test.
    """

    t: np.ndarray
    phi: np.ndarray
    dphi: np.ndarray
    ddphi: np.ndarray
    tau: np.ndarray
    theta_meas: np.ndarray
    cmap: ChannelMap
    meta: dict[str, Any]
    sos: np.ndarray | None
    padlen: int
    fit_index: np.ndarray
    train: np.ndarray
    held: np.ndarray
    white_step: int = 1
    _cache: dict[str, Any] = field(default_factory=dict, repr=False)
    sampling: Any = None  # estimation.Sampling of an irregular run (parallel resampling)

    @property
    def channels(self) -> tuple[str, ...]:
        """Residual channel names (measurement torque columns)."""
        return self.cmap.channels

    @property
    def dt(self) -> float:
        """Grid step [s]."""
        return float(self.t[1] - self.t[0])

    def lowpass(self, x: np.ndarray) -> np.ndarray:
        """Apply the run's torque filter along axis 0 (identity without a filter)."""
        if self.sos is None:
            return np.asarray(x, dtype=float)
        from scipy.signal import sosfiltfilt

        return sosfiltfilt(self.sos, x, axis=0, padtype="odd", padlen=self.padlen)

    def on_grid(self, x: np.ndarray) -> np.ndarray:
        """Filter like the torques and sample on the fitting grid: (T, ...) → (N, ...)."""
        return self.lowpass(x)[self.fit_index]

    @property
    def tau_fit(self) -> np.ndarray:
        """Measured torques on the fitting grid, (N, m) [N·m]."""
        return self.tau[self.fit_index]


def prepare(measurement: _meas.Measurement, robot: PFVARobot, *,
            cutoff_hz: float | None = None, method: str = "butterworth",
            filter_torque: bool = True, fit_dt: float | None = None, held_out: float = 0.3,
            edge: float | None = None, overwrite_derivatives: bool = False, fuse: bool = True,
            smoother_options: dict[str, Any] | None = None) -> PreparedRun:
    """Bring a measurement into input form on a uniform grid.

    Parameters
    ----------
    measurement : Measurement
        Columns in the project format (``J.va.q`` ..., ``J.tau``).
    robot : PFVARobot
        Decides the channel naming (:class:`ChannelMap`).
    cutoff_hz : float, optional
        Low-pass cutoff for derivative estimation and torque filtering [Hz]; default from the
        data (:func:`pfva_dyn.diagnose.estimation.default_cutoff`: a multiple of the
        excitation bandwidth in the measured angle spectrum).
    method : str
        Smoother (:func:`pfva_dyn.diagnose.estimation.smooth_derivatives`): ``"butterworth"``,
        ``"savgol"`` or ``"derivative:<kind>"``.
    filter_torque : bool
        Low-pass the torques with the same filter (predictions are then filtered too).
    fit_dt : float, optional
        Step of the fitting grid [s]; default ``max(dt, 1 / (10 cutoff))``.
    held_out : float in (0, 1)
        Fraction of the run (by time, at the end) held out.
    edge : float, optional
        Time trimmed at both ends against filter transients [s]; default the filter's
        settling length (:func:`pfva_dyn.diagnose.estimation.settling_length`).
    overwrite_derivatives : bool
        Re-estimate ``dq``/``ddq`` even where the run has them.
    fuse : bool
        Fuse PFVA output encoders ``J.q`` with the input encoders
        (:func:`pfva_dyn.diagnose.estimation.fuse_output_encoders`).
    smoother_options : dict, optional
        Options of the smoother.

    The state estimation (encoder resolutions, fusion, cutoff and how it was chosen, smoother,
    settling length, noise gains) is recorded in ``meta["state_estimation"]``; the raw torque
    noise per channel in ``meta["noise"]``.

    Returns
    -------
    PreparedRun
    """
    cm = ChannelMap.from_robot(robot)
    m = measurement
    need_q = cm.columns("q")
    m.require(need_q + list(cm.channels))
    sampling = None
    if not m.is_uniform(rtol=1e-6):
        from .estimation import Sampling

        m = _meas.resample(m, method="linear")
        sampling = Sampling.linear(measurement.t, m.t)
    theta = _output_encoders(m, robot)
    raw_noise = _raw_torque_noise(measurement, list(cm.channels))
    from .estimation import estimate_states

    given = all(m.has(c[:-2] + ".dq") and m.has(c[:-2] + ".ddq") for c in need_q)
    est = estimate_states(m.stack(need_q), theta, robot, m.dt, angle_scale=cm.angle_scale,
                          angle_offset=cm.angle_offset, cutoff_hz=cutoff_hz, method=method,
                          options=smoother_options, fuse=fuse, filter_torque=filter_torque,
                          q_raw=measurement.stack(need_q),
                          theta_raw=_output_encoders(measurement, robot))
    cutoff_hz = est.cutoff_hz
    dt = m.dt
    phi, dphi, ddphi = est.phi, est.dphi, est.ddphi
    if given and not overwrite_derivatives:
        dphi = m.stack(cm.columns("dq")) * cm.angle_scale
        ddphi = m.stack(cm.columns("ddq")) * cm.angle_scale
        est.record["smoother"] = {"method": "none (velocities and accelerations given in the "
                                            "run)"}
    tau = m.stack(list(cm.channels))
    sos = None
    padlen = 0
    meta = dict(m.meta)
    meta["state_estimation"] = est.record
    meta["noise"] = {"tau_raw_std": dict(zip(cm.channels, raw_noise.tolist())),
                     "method": "MAD of second differences of the raw torque samples / sqrt(6)",
                     "angle_cov": est.angle_cov.tolist(), "gains": est.gains.tolist()}
    meta["derivative_filter"] = est.record["smoother"]
    if filter_torque:
        from scipy.signal import sosfiltfilt

        from .estimation import padlen_for

        sos = est.sos
        padlen = padlen_for(cutoff_hz, dt, len(m))
        tau = sosfiltfilt(sos, tau, axis=0, padtype="odd", padlen=padlen)
        meta["torque_filter"] = {"method": "butterworth", "order": 4, "zero_phase": True,
                                 "cutoff_hz": float(cutoff_hz), "parallel": True,
                                 "note": "predicted torque columns are filtered identically"}
    fdt = max(dt, 1.0 / (10.0 * cutoff_hz)) if fit_dt is None else max(float(fit_dt), dt)
    step = max(1, int(round(fdt / dt)))
    e = est.settling_s if edge is None else float(edge)
    ne = int(round(e / dt))
    idx = np.arange(ne, len(m) - ne, step)
    tt = m.t[idx]
    t_split = tt[0] + (1.0 - held_out) * (tt[-1] - tt[0])
    held = tt >= t_split
    wstep = max(1, int(round(1.0 / (2.0 * cutoff_hz) / (step * dt))))
    meta["fit_grid"] = {"fit_dt": step * dt, "edge_s": ne * dt, "samples": int(idx.size),
                        "whiteness_dt": wstep * step * dt,
                        "edge_rule": "given" if edge is not None else
                        "settling length of the filter's impulse response (1e-3 of its peak)"}
    meta["split"] = {"held_out": float(held_out), "t_split": float(t_split),
                     "train_samples": int((~held).sum()), "held_samples": int(held.sum())}
    return PreparedRun(m.t.copy(), phi, dphi, ddphi, tau, theta, cm, meta, sos, padlen, idx,
                       ~held, held, wstep, sampling=sampling)


def _output_encoders(m: _meas.Measurement, robot: PFVARobot) -> np.ndarray:
    """(T, n) output-encoder angles of PFVA joints, NaN where absent."""
    theta = np.full((len(m), robot.n), np.nan)
    tr = robot.transmission
    for i, j in enumerate(tr.joint_names):
        if isinstance(tr.specs[j], PFVA) and m.has(f"{j}.q"):
            theta[:, i] = m.channel(f"{j}.q")
    return theta


def _raw_torque_noise(m: _meas.Measurement, channels: list[str]) -> np.ndarray:
    """White torque-sensor noise per channel from the raw samples (before resampling)."""
    from .estimation import raw_noise_std

    return raw_noise_std(m.stack(channels))
