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
units: for a Gear of ratio g = 1/N, φ = (θ − offset)/g and the joint-side torque is Γ/g
(a force in N on a prismatic joint). *Kinematic* joints (``prepare(kinematic=...)``: angles
logged, no torque) keep their inputs in φ — their measured motion drives the model — but have
no channel: channel arrays are (·, m_c), input arrays (·, m), ``ChannelMap.index`` links them.

Validation
----------
``prepare(..., validation=other_run)`` fits on the whole run and holds out the other run
whole; each run gets its own grid, derivative estimate, filter and edge trimming
(``PreparedRun.segments``), so nothing jumps from one into the other.

Several runs
------------
``prepare([run_a, run_b, ...], robot, validation=[run_v, ...])`` fits one model to several runs
of the same robot: every run is prepared on its own segment as a validation run is (one
cutoff for the fitted runs: the first run's, unless given), so no filter, derivative or
resampling crosses a join; without ``validation`` the last ``held_out`` of every run is held
out. The noise record (``meta["noise"]``, hence the noise floor) of the fitted runs is the
first run's: the runs are of one robot and its sensors. Long runs are cheap to fit: the
candidate columns are built in time chunks on the fitting grid (:mod:`~.chunks`).

Filtering
---------
States come from every sensor (:mod:`~.estimation`): PFVA output encoders ``J.q`` are fused
with the input encoders, the cutoff is chosen from the measured spectrum unless given, and
velocities and accelerations missing from the run are estimated by the chosen smoother
(recorded in ``meta["state_estimation"]`` and ``meta["derivative_filter"]``); the edges
trimmed are the filter's settling length. Each segment (a validation run) is estimated on
its own.
With ``filter_torque=True`` the measured torques get the same zero-phase low pass, and every
predicted torque column is filtered identically before comparison ("parallel filtering"), so
that discontinuous terms (Coulomb friction) are compared like for like. Fitting and diagnostics
then use a decimated grid (step ``fit_dt``); the whiteness test uses a further decimation to
the Nyquist rate of the filter band (step ``1 / (2 cutoff)``), because a low-passed residual
can never be white at the raw rate.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ... import measure as _meas
from ...model import PFVA, PFVARobot
from ..long.scratch import FIELDS, Columns, Scratch, drop, mapped, spill_record, spill_wanted
from .arguments import delay_arg, grid_args, grid_too_short, presliding_arg
from .channels import ChannelMap
from .run import PreparedRun
from .sensors import _no_encoders, _output_encoders, sensor_arg, with_sensor

#: The full-rate arrays of a prepared part (:func:`_prepare_one`'s result).
PART_ARRAYS = ("phi", "dphi", "ddphi", "tau", "theta")


def _prepare_one(
    m: _meas.Measurement,
    robot: PFVARobot,
    cm: ChannelMap,
    *,
    cutoff_hz: float | None,
    method: str,
    filter_torque: bool,
    fit_dt: float | None,
    edge: float | None,
    overwrite_derivatives: bool,
    degrees_ok: bool = False,
    max_gap: float | None = None,
    fuse: bool = True,
    smoother_options: dict[str, Any] | None = None,
    spill: Any = None,
    scratch: Any = None,
    own: bool = False,
    velocities: str = "auto",
    torque_delay: float = 0.0,
    sensor_lowpass_hz: float = 0.0,
    presliding: Any = None,
) -> dict[str, Any]:
    """One run on its own uniform grid, its states estimated and filtered on its own; its
    full-rate arrays in a scratch folder's files as they are made when ``spill`` asks for it
    (:func:`spilled`). ``own``: ``m`` is this call's alone, and its columns are dropped as
    they are used (the raw angles once stacked, the raw torques once filtered)."""
    _meas.check_length(m, 3, "a velocity and an acceleration")
    need_q = cm.columns("q")
    tr = robot.transmission
    if not degrees_ok:  # motor-side degrees: compare G φ with the output encoder J.q
        for i, j in enumerate(tr.joint_names):
            cols = [f"{j}.va.q", f"{j}.fa.q"]
            if not (
                isinstance(tr.specs[j], PFVA) and m.has(f"{j}.q") and all(m.has(c) for c in cols)
            ):
                continue
            ks = [cm.input_of(j, "va"), cm.input_of(j, "fa")]
            why = _meas.motor_side_degrees(
                m.channel(f"{j}.q"), {c: (m.channel(c), tr.G[i, k]) for c, k in zip(cols, ks)}
            )
            for c in [f"{j}.q"] + cols:  # a column in a file: its pages, once read
                drop(m.channel(c))
            if why:
                raise _meas.MeasurementError(
                    f"{why}; convert them (column map 'degrees') or pass --degrees-ok "
                    "(degrees_ok=True)"
                )
    missing_tau = [c for c in cm.channels if not m.has(c)]
    if missing_tau:
        # a joint is kinematic when none of its inputs logs a torque; one of two missing is
        # a broken PFVA log, not a kinematic joint
        by_joint: dict[str, list[int]] = {}  # the channels of each joint
        for k, j in enumerate(cm.joints):
            by_joint.setdefault(j, []).append(k)
        lost = {j: [cm.channels[k] in missing_tau for k in ks] for j, ks in by_joint.items()}
        have_q = sorted(
            j
            for j, ks in by_joint.items()
            if all(lost[j]) and all(m.has(cm.prefixes[k] + ".q") for k in ks)
        )
        partial = sorted(j for j in by_joint if any(lost[j]) and not all(lost[j]))
        hint = ""
        if have_q:
            hint += (
                f"; joints {have_q} have angles but no torque: pass kinematic={have_q} "
                "(pfva diagnose does so from the first run's columns: every run of a "
                "diagnosis must log the same columns)"
            )
        if partial:
            got = [
                c for j, c in zip(cm.joints, cm.channels) if j in partial and c not in missing_tau
            ]
            hint += (
                f"; joints {partial} log the torque of one input ({got}) but not of the "
                "other: a PFVA joint needs both input torques"
            )
        try:
            m.require(need_q + list(cm.channels))
        except _meas.MissingChannelError as e:  # name every missing channel, then the hint
            raise _meas.MissingChannelError(str(e) + hint) from None
    m.require(need_q + list(cm.channels))
    raw = m
    tr_enc = [
        i for i, j in enumerate(tr.joint_names) if isinstance(tr.specs[j], PFVA) and m.has(f"{j}.q")
    ]
    T0 = len(m)  # (about the resampled length)
    room = spill_wanted(spill, 8 * T0 * (3 * len(need_q) + len(cm.channels) + len(tr_enc)), scratch)
    # spilled: every full-rate array is made column by column into the files of sc (the
    # raw columns as measured, a few columns at a time in memory)
    sc = None if room is None else Scratch(room)
    sampling = None
    if not m.is_uniform(rtol=1e-6):
        from .estimation import Sampling

        m = _meas.resample(m, method="linear", max_gap=max_gap, store=sc)
        sampling = Sampling.linear(raw.t, m.t)
    from .estimation import estimate_states, padlen_for
    from .sensors import raw_noise_std, supported_noise_std

    def encoders(x: _meas.Measurement) -> Any:  # (T, n) in memory; columns when spilled
        if sc is None:
            return _output_encoders(x, robot)
        cols: list[Any] = [None] * robot.n
        for i in tr_enc:
            cols[i] = x.channel(f"{tr.joint_names[i]}.q")
        return cols

    # a long run's columns are used as measured, without (T, m) copies that nothing needs
    theta = encoders(m)
    raw_noise = raw_noise_std([raw.channel(c) for c in cm.channels])
    habits = (_meas.sensor_habits(raw.t, np.column_stack([raw.channel(c) for c in cm.channels]))
              if cm.channels else [])
    raw_noise, habit_words = supported_noise_std(
        raw.t, [raw.channel(c) for c in cm.channels], raw_noise, habits)
    given = all(m.has(c[:-2] + ".dq") and m.has(c[:-2] + ".ddq") for c in need_q)
    drop_raw = own or raw is not m  # the columns are ours (a resampled run is)

    def used(k: int) -> None:  # the raw angle of input k is in φ now
        if drop_raw:
            m.columns.pop(need_q[k], None)

    est = estimate_states(
        [m.channel(c) for c in need_q],
        theta,
        robot,
        m.dt,
        angle_scale=cm.angle_scale,
        angle_offset=cm.angle_offset,
        cutoff_hz=cutoff_hz,
        method=method,
        options=smoother_options,
        fuse=fuse,
        filter_torque=filter_torque,
        q_raw=None if raw is m else [raw.channel(c) for c in need_q],
        theta_raw=None if raw is m else encoders(raw),
        t_raw=None if sampling is None else raw.t,
        scratch=sc,
        used=used,
    )
    cutoff_hz = est.cutoff_hz
    dt = m.dt
    T, n_in = est.phi.shape
    phi, dphi, ddphi = est.phi, est.dphi, est.ddphi
    if given and not overwrite_derivatives:
        dphi, ddphi = Columns(T, n_in, sc, "dphi"), Columns(T, n_in, sc, "ddphi")
        for k, c in enumerate(need_q):
            dphi[k] = m.channel(c[:-2] + ".dq") * cm.angle_scale[k]
            ddphi[k] = m.channel(c[:-2] + ".ddq") * cm.angle_scale[k]
        dphi, ddphi = dphi.array(), ddphi.array()
        est.record["smoother"] = {"method": "none (velocities and accelerations given in the run)"}
    elif not given:
        dphi, ddphi = _logged_velocities(m, raw, cm, need_q, est, method, smoother_options,
                                         velocities, sc)
    est.phi = est.dphi = est.ddphi = None  # the record is kept, not the states
    sos = None
    padlen = 0
    meta = dict(m.meta)
    meta["state_estimation"] = est.record
    meta["noise"] = {
        "tau_raw_std": dict(zip(cm.channels, raw_noise.tolist())),
        "method": "MAD of second differences of the raw torque samples / sqrt(6)",
        # raised where the torques are quantized or stored low-passed (supported_noise_std)
        "supported": {c: w for c, w in zip(cm.channels, habit_words) if w},
        # {channel: Hz}: the corner of torques stored low-passed (sensor_habits), where found
        "low_passed_hz": {c: float(h.corner) for c, h in zip(cm.channels, habits)
                          if h.low_passed and h.corner is not None},
        "angle_cov": est.angle_cov.tolist(),
        "gains": est.gains.tolist(),
    }
    meta["derivative_filter"] = est.record["smoother"]
    if d := float(torque_delay):
        est.record["torque_delay"] = {
            "seconds": d, "note": "the torques advanced by it, τ(t + delay), before filtering"}

    def torque(c: str) -> np.ndarray:   # the torque column, realigned with the angles
        x = m.channel(c)
        return np.interp(m.t + d, m.t, x) if d else x

    taus = Columns(T, len(cm.channels), sc, "tau")
    if filter_torque:
        from ..long.chunks import filtfilt_columns

        sos = est.sos
        padlen = padlen_for(cutoff_hz, dt, len(m))
        # the filter of the predicted columns, column by column from the measured ones
        tau = (
            filtfilt_columns(sos, [torque(c) for c in cm.channels], padlen, out=taus)
            if cm.channels
            else taus.array()
        )
        meta["torque_filter"] = {
            "method": "butterworth",
            "order": 4,
            "zero_phase": True,
            "cutoff_hz": float(cutoff_hz),
            "parallel": True,
            "note": "predicted torque columns are filtered identically",
        }
    else:
        for k, c in enumerate(cm.channels):
            taus[k] = torque(c)
        tau = taus.array()
    del taus
    if drop_raw:  # the raw torques are filtered into tau now
        for c in cm.channels:
            m.columns.pop(c, None)
    if sc is not None:
        theta = sc.stack("theta_meas", theta) if tr_enc else _no_encoders(T, robot.n)
        meta["spilled"] = spill_record(
            {"phi": phi, "dphi": dphi, "ddphi": ddphi, "tau": tau, "theta_meas": theta}, room
        )
    fdt = max(dt, 1.0 / (10.0 * cutoff_hz)) if fit_dt is None else max(float(fit_dt), dt)
    step = max(1, int(round(fdt / dt)))
    sos, settle = with_sensor(sos, sensor_lowpass_hz, dt, est.settling_s, meta, len(m))
    if presliding:   # the Coulomb frictions' presliding: the fit's switches follow it
        meta["presliding"] = presliding_arg(presliding, cm.channels)
    e = settle if edge is None else float(edge)
    ne = int(round(e / dt))
    idx = np.arange(ne, len(m) - ne, step)
    if idx.size < 2:
        raise grid_too_short(len(m), m.duration, ne, dt, step)
    wstep = max(1, int(round(1.0 / (2.0 * cutoff_hz) / (step * dt))))
    meta["fit_grid"] = {
        "fit_dt": step * dt,
        "edge_s": ne * dt,
        "samples": int(idx.size),
        "whiteness_dt": wstep * step * dt,
        "edge_rule": "given"
        if edge is not None
        else "settling length of the filter's impulse response (1e-3 of its peak)",
    }
    return {
        "t": m.t.copy() if sc is None else sc.put("t", m.t),
        "phi": phi,
        "dphi": dphi,
        "ddphi": ddphi,
        "tau": tau,
        "theta": theta,
        "meta": meta,
        "sos": sos,
        "padlen": padlen,
        "idx": idx,
        "wstep": wstep,
        "dt": dt,
        "cutoff_hz": cutoff_hz,
        "sampling": sampling,
        "t_raw": None if sampling is None else raw.t.copy(),
    }


def _logged_velocities(
    m: _meas.Measurement,
    raw: _meas.Measurement,
    cm: ChannelMap,
    need_q: list[str],
    est: Any,
    method: str,
    options: dict[str, Any] | None,
    mode: str,
    sc: Any,
) -> tuple[Any, Any]:
    """The states with the velocities and accelerations of the inputs whose logged velocity
    (``J.dq``) is used (:func:`~.velocities.logged_velocities`), recorded in
    ``est.record["velocities"]``; their share of the noise floor's state part is the logged
    velocity's white noise through the smoother's velocity gain (``est.angle_cov`` holds the
    angle variance with that effect on the accelerations)."""
    from .sensors import raw_noise_std
    from .velocities import logged_velocities

    dphi, ddphi = est.dphi, est.ddphi
    have = {k: c[:-2] + ".dq" for k, c in enumerate(need_q) if m.has(c[:-2] + ".dq")}
    if not have or mode == "angles":
        est.record["velocities"] = {"mode": mode, "inputs": {}}
        return dphi, ddphi
    scale = cm.angle_scale
    used, rec = logged_velocities(
        {k: m.channel(c) * scale[k] for k, c in have.items()},
        dphi,
        ddphi,
        names=need_q,
        dt=m.dt,
        cutoff_hz=est.cutoff_hz,
        method=method,
        options=options,
        settle_s=est.settling_s,
        mode=mode,
    )
    est.record["velocities"] = rec
    if not used:
        return dphi, ddphi
    T, n_in = np.shape(dphi)
    d2, dd2 = Columns(T, n_in, sc, "dphi_logged"), Columns(T, n_in, sc, "ddphi_logged")
    for k in range(n_in):
        d2[k], dd2[k] = used[k] if k in used else (dphi[:, k], ddphi[:, k])
    g = np.asarray(est.gains, float)
    sig_v = raw_noise_std([raw.channel(have[k]) for k in used]) * np.abs(scale[list(used)])
    cov = np.array(est.angle_cov, float)
    for k, sv in zip(used, sig_v):  # the angle variance giving its acceleration noise
        cov[k, :] = cov[:, k] = 0.0
        cov[k, k] = (g[1] / g[2]) ** 2 * sv**2 if g[2] > 0 else 0.0
        rec["inputs"][need_q[k]]["white_std"] = float(sv)
    est.angle_cov = cov
    return d2.array(), dd2.array()


def prepare(
    measurement: _meas.Measurement | Sequence[_meas.Measurement],
    robot: PFVARobot,
    *,
    cutoff_hz: float | None = None,
    method: str = "butterworth",
    filter_torque: bool = True,
    fit_dt: float | None = None,
    held_out: float | None = 0.3,
    edge: float | None = None,
    overwrite_derivatives: bool = False,
    kinematic: Any = (),
    validation: _meas.Measurement | Sequence[_meas.Measurement] | None = None,
    degrees_ok: bool = False,
    max_gap: float | None = None,
    fuse: bool = True,
    smoother_options: dict[str, Any] | None = None,
    spill: Any = None,
    scratch: str | Path | None = None,
    velocities: str = "auto",
    torque_delay: float = 0.0,
    sensor_lowpass_hz: float = 0.0,
    presliding: Any = None,
    _map: Any = None,
) -> PreparedRun:
    """Bring a measurement into input form on a uniform grid.

    Parameters
    ----------
    measurement : Measurement or sequence of Measurement
        Columns in the project format (``J.va.q`` ..., ``J.tau``). Several runs of the same
        robot are fitted together: each is prepared on its own (grid, states, filter, edges:
        ``PreparedRun.segments``, nothing is filtered across a join) with one cutoff, the
        first run's unless ``cutoff_hz`` is given; they follow each other in ``t``
        (``meta["split"]["runs"]`` records each run's time shift and segment).
    robot : PFVARobot
        Decides the channel naming (:class:`ChannelMap`).
    cutoff_hz : float, optional
        Low-pass cutoff for derivative estimation and torque filtering [Hz]; default from the
        data (:func:`pfva_dyn.diagnose.estimation.default_cutoff`: a multiple of the
        excitation bandwidth in the measured angle spectrum; a validation run chooses its
        own, as when prepared alone).
    method : str
        Smoother (:func:`pfva_dyn.diagnose.estimation.smooth_derivatives`): ``"butterworth"``,
        ``"savgol"`` or ``"derivative:<kind>"``.
    filter_torque : bool
        Low-pass the torques with the same filter (predictions are then filtered too).
    fit_dt : float > 0, optional
        Step of the fitting grid [s]; default ``max(dt, 1 / (10 cutoff))``.
    held_out : float in (0, 1)
        Fraction of the run (by time, at the end) held out; of every run, with several.
        Not used with ``validation``.
    edge : float >= 0, optional
        Time trimmed at both ends against filter transients [s]; default the filter's
        settling length (:func:`pfva_dyn.diagnose.estimation.settling_length`).
    overwrite_derivatives : bool
        Re-estimate ``dq``/``ddq`` even where the run has them.
    kinematic : iterable of str
        Joints with measured angles but no torque: their motion drives the model, they have
        no residual channel (``meta["kinematic_joints"]``).
    validation : Measurement or sequence of Measurement, optional
        Separate validation run(s): the whole ``measurement`` is fitted, and ``validation`` is
        held out whole (several: one after the other, each prepared on its own). Each run
        gets its own derivative estimate, filter and edge trimming (no jump across the two);
        the validation run follows the identification run in ``t`` (shifted by
        ``meta["split"]["validation_time_shift"]``), each on its own uniform grid.
    degrees_ok : bool
        Skip the motor-side degrees check (PFVA joints whose output encoder ``J.q`` is
        logged: ``J.q`` must follow G φ, not π/180 · G φ).
    max_gap : float, optional
        Longest time step interpolated across when resampling [s] (default
        :func:`pfva_dyn.measure.resample`'s, 10 steps; ``math.inf``: any).
    fuse : bool
        Fuse PFVA output encoders ``J.q`` with the input encoders
        (:func:`pfva_dyn.diagnose.estimation.fuse_output_encoders`).
    smoother_options : dict, optional
        Options of the smoother.
    spill : None, bool or path
        Keep the full-rate states and torques in files of a scratch folder, mapped back
        read-only and read window by window (:mod:`~.scratch`; the same numbers): None (the
        default) when they take more than :data:`~.scratch.SPILL_BYTES` (1 GB), True
        always, False never, a folder always there.
    scratch : path, optional
        The folder of those files (default ``PFVA_SCRATCH``, else the system's temporary
        folder); on a disk, not a RAM file system.
    velocities : {"auto", "angles", "logged"}
        Where the velocities and accelerations of inputs whose run logs a velocity
        (``J.dq``, ``J.va.dq``, without ``ddq``) come from: ``"auto"`` (default) from the
        logged velocity smoothed like the angles, its lag behind them removed, where it
        agrees with the angles' derivative and gives accelerations no noisier; ``"logged"``
        wherever it agrees; ``"angles"`` always from the angles
        (:func:`~.velocities.logged_velocities`; recorded in
        ``meta["state_estimation"]["velocities"]``).
    torque_delay : float
        Delay [s] of the torque channels behind the angles, removed before filtering: each
        torque column advanced by it, τ(t + delay), linearly interpolated (every run alike;
        found by :func:`~.selection.delay.torque_delay`; ``meta["state_estimation"]``).
    sensor_lowpass_hz : float
        Corner [Hz] of the low pass the torques were stored through (0: none): the predicted
        columns get it too, the torques only the run's filter (:func:`~.sensors.with_sensor`;
        found by :func:`~.selection.sensor.sensor_lowpass`; ``meta["sensor_lowpass"]``).
    presliding : mapping {channel: float}, optional
        Presliding displacement [rad] of each channel's Coulomb friction (found by
        :func:`~.selection.presliding.friction_presliding`; ``meta["presliding"]``): the
        fit's Coulomb frictions on those channels switch with it.
    _map : callable (fn, items) -> list, optional
        How the runs are prepared (default one after the other); :func:`~.runs.prepare_runs`
        passes a Dask map. A run may then be a zero-argument callable that reads it.

    The state estimation (encoder resolutions, fusion, cutoff and how it was chosen, smoother,
    settling length, noise gains) is recorded in ``meta["state_estimation"]``; the raw torque
    noise per channel in ``meta["noise"]`` (of the identification run; a validation run's own
    records are in ``meta["split"]``).

    Returns
    -------
    PreparedRun
    """

    def one(x: Any) -> bool:  # one run: a Measurement, or a callable giving one
        return isinstance(x, _meas.Measurement) or callable(x)

    from .velocities import VELOCITY_SOURCES

    if velocities not in VELOCITY_SOURCES:
        raise ValueError(
            f"prepare: velocities = {velocities!r}; expected one of {list(VELOCITY_SOURCES)}"
        )
    runs = [measurement] if one(measurement) else list(measurement)
    vals = [] if validation is None else [validation] if one(validation) else list(validation)
    if not runs:
        raise ValueError(
            "prepare: no measurement given (expected one Measurement or a "
            "sequence of runs of the same robot)"
        )
    for what, xs in (("measurement", runs), ("validation", vals)):
        bad = [
            type(x).__name__ for x in xs if not (isinstance(x, _meas.Measurement) or callable(x))
        ]
        if bad:
            raise TypeError(f"prepare: {what} must be Measurement objects, got {bad}")
    if not vals:
        if held_out is None or not 0.0 < float(held_out) < 1.0:
            raise ValueError(
                f"held_out = {held_out!r}; expected a fraction in (0, 1) of the run "
                "held out at its end (or a separate validation run)"
            )
    cm = ChannelMap.from_robot(robot, kinematic)
    if not cm.channels:
        raise _meas.MissingChannelError(
            "prepare: no torque channel to compare: every joint is "
            "kinematic; log the torques (J.tau, or J.va.tau and "
            "J.fa.tau) of at least one joint"
        )
    for i, x in enumerate(runs + vals):  # the runs given whole (not read on a worker)
        _meas.warn_doubtful(x, robot.joint_names, f"run {i + 1}" if vals or runs[1:] else "the run")
    kw = {
        "cutoff_hz": cutoff_hz,
        "method": method,
        "filter_torque": filter_torque,
        **grid_args(fit_dt, edge),
        "overwrite_derivatives": overwrite_derivatives,
        "degrees_ok": degrees_ok,
        "max_gap": max_gap,
        "fuse": fuse,
        "smoother_options": smoother_options,
        "spill": spill,
        "scratch": scratch,
        "velocities": velocities,
        "torque_delay": delay_arg(torque_delay),
        "sensor_lowpass_hz": sensor_arg(sensor_lowpass_hz),
        "presliding": presliding_arg(presliding, cm.channels) or None,
    }
    mapper = _serial_map if _map is None else _map
    many = len(runs) + len(vals) > 1
    lab = [f"run {i + 1} of {len(runs)}" if many else "" for i in range(len(runs))] + [
        f"validation run {i + 1} of {len(vals)}" for i in range(len(vals))
    ]
    a = mapper(_prepare_source, [(runs[0], robot, cm, kw, lab[0])])[0]
    if len(runs) > 1 and cutoff_hz is None:  # the runs fitted together share one cutoff
        kw["cutoff_hz"] = a["cutoff_hz"]
    vkw = dict(kw, cutoff_hz=cutoff_hz)
    rest = mapper(
        _prepare_source,
        [(x, robot, cm, kw, lb) for x, lb in zip(runs[1:], lab[1:])]
        + [(x, robot, cm, vkw, lb) for x, lb in zip(vals, lab[len(runs) :])],
    )
    parts, vparts = [a] + rest[: len(runs) - 1], rest[len(runs) - 1 :]
    runs = [p.pop("source") for p in parts]
    vals = [p.pop("source") for p in vparts]
    meta = a["meta"]
    meta["kinematic_joints"] = list(cm.kinematic)
    if len(parts) == 1 and not vals:
        idx = a["idx"]
        tt = a["t"][idx]
        t_split = split_time(tt, held_out)  # type: ignore[arg-type]
        held = tt >= t_split
        meta["split"] = {
            "held_out": float(held_out),
            "t_split": float(t_split),
            "train_samples": int((~held).sum()),
            "held_samples": int(held.sum()),
        }
        run = PreparedRun(
            a["t"],
            a["phi"],
            a["dphi"],
            a["ddphi"],
            a["tau"],
            a["theta"],
            cm,
            meta,
            a["sos"],
            a["padlen"],
            idx,
            ~held,
            held,
            a["wstep"],
            sampling=a["sampling"],
        )
        for k in PART_ARRAYS:  # the run holds them, not a
            a.pop(k)
        return spilled(run, spill, scratch)
    # validation runs: their own grid, states, filter and edges (and their own default
    # cutoff, as when prepared alone)
    del a
    return spilled(_join(parts, vparts, runs, vals, cm, meta, held_out), spill, scratch)


def spilled(run: PreparedRun, spill: Any = None, scratch: str | Path | None = None) -> PreparedRun:
    """The run with its full-rate states and torques in a scratch folder's files when
    ``spill`` asks for it (in ``scratch``: see :func:`prepare` and
    :func:`~.scratch.spill_wanted`), mapped back read-only (the same numbers;
    :func:`~.scratch.release` gives their pages back); arrays already in files are left.
    Returns ``run``."""
    arrays = {k: getattr(run, k) for k in FIELDS}
    arrays = {
        k: v for k, v in arrays.items() if v.strides != (0,) * v.ndim and not mapped(v)
    }  # not a NaN view, not in files
    if not arrays:
        return run
    root = spill_wanted(spill, sum(v.nbytes for v in arrays.values()), scratch)
    if root is None:
        return run
    sc = Scratch(root)
    for k in list(arrays):
        setattr(run, k, sc.put(k, arrays.pop(k)))  # each freed as it is copied
    run.meta["spilled"] = {"bytes": int(sc.nbytes), "folder": str(root), "fields": sc.names}
    return run


class handover:  # noqa: N801 (used as a function: prepare(handover(m)))
    """A measurement handed over to :func:`prepare`: ``prepare(handover(m), ...)`` may drop
    the columns of ``m`` as it uses them (the raw angles once stacked, the raw torques once
    filtered), so that a long run's raw columns do not stay beside its states. Do not use
    ``m`` afterwards; keep no other reference to it (the command line does this)."""

    own = True

    def __init__(self, m: _meas.Measurement) -> None:
        self._box = [m]

    def __call__(self) -> _meas.Measurement:
        if not self._box:
            raise RuntimeError("handover: the measurement was handed over once already")
        return self._box.pop()


def split_time(tt: np.ndarray, held_out: float) -> float:
    """The time from which the last ``held_out`` of a run's fitting-grid times ``tt`` is
    held out (samples at or after it)."""
    return float(tt[0] + (1.0 - float(held_out)) * (tt[-1] - tt[0]))


def _serial_map(fn: Any, items: list[Any]) -> list[Any]:
    return [fn(x) for x in items]


def _prepare_source(item: tuple[Any, PFVARobot, ChannelMap, dict[str, Any], str]) -> dict[str, Any]:
    """One run prepared on its own: a Measurement, or a zero-argument callable that reads one
    (so that a worker reads its run itself); the result keeps the run's meta as ``source``.
    A run of several that cannot be used is named in the error (its file, if known)."""
    src, robot, cm, kw, label = item
    own = bool(getattr(src, "own", False))  # a reader's fresh run, or one handed over
    m = src() if callable(src) and not isinstance(src, _meas.Measurement) else src
    try:
        out = _prepare_one(m, robot, cm, own=own, **kw)
    except ValueError as e:  # a MeasurementError, or a bad option for this run (a cutoff)
        if not label:
            raise
        files = (m.meta or {}).get("source_files") or getattr(src, "args", None)
        if isinstance(files, dict):  # a mapped log's {role: path}
            files = list(files.values())
        where = (
            f" ({files[0] if isinstance(files, (list, tuple)) and files else files})"
            if files
            else ""
        )
        cls = type(e) if isinstance(e, _meas.MeasurementError) else ValueError
        raise cls(f"{label}{where}: {e}") from None
    out["source"] = _meas.Measurement(m.t[:2], {}, dict(m.meta))  # meta only, small
    return out


def _join(
    parts: list[dict[str, Any]],
    vparts: list[dict[str, Any]],
    runs: list[Any],
    vals: list[Any],
    cm: ChannelMap,
    meta: dict[str, Any],
    held_out: float | None,
) -> PreparedRun:
    """Several separately prepared runs one after the other: each its own segment (filter,
    grid, edges); held out the validation runs whole, or without them the last ``held_out``
    of every training run."""
    allp = parts + vparts
    shifts, idx, held, segs, tcat = [], [], [], [], []
    T = 0
    t_end = None
    for i, p in enumerate(allp):
        sh = 0.0 if t_end is None else float(t_end - p["t"][0])
        t_end = p["t"][-1] + sh + p["dt"]
        shifts.append(sh)
        tcat.append(p["t"] + sh)
        idx.append(p["idx"] + T)
        if i >= len(parts):
            h = np.ones(p["idx"].size, bool)
        elif vparts:
            h = np.zeros(p["idx"].size, bool)
        else:
            tt = p["t"][p["idx"]]
            h = tt >= split_time(tt, held_out)  # type: ignore[arg-type]
        held.append(h)
        segs.append((T, T + p["t"].size, p["padlen"], p["sos"]))
        T += p["t"].size
    hh = np.concatenate(held)
    run_rec = [
        {
            "source": (x.meta or {}).get("source_files"),
            "role": role,
            "time_shift_s": sh,
            "samples": int(p["t"].size),
            "segment": [int(s[0]), int(s[1])],
            "fit_grid": p["meta"]["fit_grid"],
            "cutoff_hz": float(p["cutoff_hz"]),
            "noise": p["meta"]["noise"],
        }
        for x, p, sh, s, role in zip(
            runs + vals, allp, shifts, segs, ["fit"] * len(parts) + ["validation"] * len(vparts)
        )
    ]
    meta["split"] = {
        "held_out": None if vparts else float(held_out),  # type: ignore[arg-type]
        "t_split": float(tcat[len(parts) - 1][-1]) if vparts else None,
        "runs": run_rec,
        "train_samples": int((~hh).sum()),
        "held_samples": int(hh.sum()),
    }
    if vparts:
        b = vparts[0]
        meta["split"].update(
            {
                "validation": True,
                "validation_time_shift": shifts[len(parts)],
                "validation_segment": len(parts),
                "validation_source": vals[0].meta.get("source_files"),
                "validation_fit_grid": b["meta"]["fit_grid"],
                "validation_state_estimation": b["meta"]["state_estimation"],
                "validation_noise": b["meta"]["noise"],
            }
        )
    # spilled parts are joined in a file, a few rows at a time (never all in memory)
    sp = next((p["meta"]["spilled"] for p in allp if p["meta"].get("spilled")), None)
    sc = None if sp is None else Scratch(sp["folder"])

    def joined(k: str) -> np.ndarray:
        xs = [p.pop(k) for p in allp]  # each part's array goes once joined
        return np.concatenate(xs, axis=0) if sc is None else sc.concat(k, xs)

    cat = {k: joined(k) for k in ("phi", "dphi", "ddphi", "tau")}
    cat["theta"] = (
        _no_encoders(T, allp[0]["theta"].shape[1])
        if all(p["theta"].strides == (0, 0) for p in allp)  # none has encoders
        else joined("theta")
    )
    if sc is not None:
        meta["spilled"] = spill_record(dict(zip(FIELDS, cat.values())), sp["folder"])
    sampling = None
    if any(p["sampling"] is not None for p in allp):
        from .estimation import SegmentedSampling

        sampling = SegmentedSampling.of(
            [
                (p["sampling"], p["t"] + sh, (p["t"] if p["t_raw"] is None else p["t_raw"]) + sh)
                for p, sh in zip(allp, shifts)
            ]
        )
    a = parts[0]
    tt = np.concatenate(tcat) if sc is None else sc.concat("t", tcat)
    return PreparedRun(
        tt,
        cat["phi"],
        cat["dphi"],
        cat["ddphi"],
        cat["tau"],
        cat["theta"],
        cm,
        meta,
        a["sos"],
        a["padlen"],
        np.concatenate(idx),
        ~hh,
        hh,
        a["wstep"],
        tuple(segs),
        sampling=sampling,
    )
