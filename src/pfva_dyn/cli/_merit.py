"""``pfva diagnose``: the cutoff chosen for prediction; the figure of merit beside least squares.

One figure judges every run, cutoff and tool alike: the held-out RMS of the fitted model's
prediction in a fixed band (:mod:`pfva_dyn.diagnose.selection.merit`). The command prepares
the run once more in that band, chooses the cutoff (unless ``--cutoff`` is given) by
cross-validating the textbook model on the training part, and after the ladder judges the
fitted model and ordinary least squares on the same held-out part.
"""

from __future__ import annotations

import math
from typing import Any

#: The most samples (over all runs) judged in the merit band: the merit run is a second
#: prepared copy in memory, and least squares' columns a dense block on its fitting grid.
#: Runs beyond it are left out (the first run alone beyond it: no figure of merit, said).
MAX_MERIT_SAMPLES = 2_000_000


def merit_runs(meas: Any, others: list[Any], vals: list[Any]) -> tuple[Any, Any, str | None]:
    """The measurements the figure of merit is judged on: (fitted, validation, note).

    ``others`` and ``vals`` are readers (callables) of the other fitted runs and of the
    validation runs; runs beyond :data:`MAX_MERIT_SAMPLES` samples are left out, said in the
    note."""
    if len(meas) > MAX_MERIT_SAMPLES:
        return None, None, (f"no figure of merit and no cutoff chosen for prediction: the run "
                            f"has {len(meas):,} samples, more than the {MAX_MERIT_SAMPLES:,} "
                            "judged in memory in the merit band (give --cutoff, or --window "
                            "T0:T1 to judge a part)")
    fitted, valid = [meas], []
    total = len(meas)
    note = None
    for group, readers in ((fitted, others), (valid, vals)):
        for r in readers:
            if total >= MAX_MERIT_SAMPLES:
                note = (f"judged on the runs up to {MAX_MERIT_SAMPLES:,} samples (a second "
                        "copy in the merit band is kept in memory)")
                break
            m = r()
            total += len(m)
            group.append(m)
    if vals and not valid:   # the held-out part must exist: the validation run, or none
        return None, None, note or "the validation runs are too long to judge here"
    return (fitted if len(fitted) > 1 else fitted[0]), (valid or None), note


def prepare_merit(robot: Any, fitted: Any, valid: Any, *, held_out: float | None,
                  kinematic: Any, degrees_ok: bool, max_gap: float | None,
                  velocities: str = "auto", torque_delay: float = 0.0,
                  sensor_lowpass_hz: float = 0.0) -> Any:
    """The run(s) prepared in the merit band (:func:`~.selection.merit.merit_run`); its
    warnings are the run's, said once already by the diagnosis's own preparation."""
    import warnings

    from ..diagnose.selection.merit import merit_run

    kw: dict[str, Any] = {"kinematic": kinematic, "degrees_ok": degrees_ok, "max_gap": max_gap,
                          "velocities": velocities, "torque_delay": torque_delay,
                          "sensor_lowpass_hz": sensor_lowpass_hz}
    if valid is not None:
        kw["validation"] = valid
    else:
        kw["held_out"] = held_out
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return merit_run(fitted, robot, **kw)


def log_properties(robot: Any, fitted: Any, valid: Any, mkw: dict[str, Any], args: Any,
                   delay: float, lowpass: float, setup: dict[str, Any], prog: Any
                   ) -> tuple[Any, float, float, Any, dict[str, float] | None]:
    """The merit run with the log's properties: the torques' delay behind the angles
    (``args.torque_delay`` auto: :func:`~.selection.delay.torque_delay`, else ``delay``), the
    low pass they were stored through (``args.torque_lowpass`` auto:
    :func:`~.selection.sensor.sensor_lowpass`, else ``lowpass``) and the presliding of the
    Coulomb frictions (``args.presliding`` auto:
    :func:`~.selection.presliding.friction_presliding`), each found on the merit run and
    recorded in ``setup``. Where a low pass is kept the delay is looked for again with it
    (a zero-phase one hides a delay of milliseconds). Where a delay was kept on torques that
    do not look low-passed, the presliding is looked for on the run without it and the delay
    again with that presliding (a friction that reverses over a few milliradians also trails
    the angles: a UR5 with a hidden 4 mrad showed a 17 ms delay), and the presliding again
    if the delay changed; a low-passed log's delay is its filter's lag (a causal 3 Hz low
    pass: about 75 ms), which the presliding must not take.
    Returns (merit run, delay [s], corner [Hz], the textbook columns of the merit run,
    presliding {channel: x_s} or None for none given or found)."""
    from ..diagnose.selection.delay import torque_delay
    from ..diagnose.selection.merit import least_squares_columns
    from ..diagnose.selection.presliding import presliding_columns

    mr = prepare_merit(robot, fitted, valid, **mkw)
    X = None
    if args.torque_delay == "auto":
        prog("looking for a delay of the torques behind the angles")
        X = least_squares_columns(robot, mr)[0]   # (the states', whatever the delay)
        delay, setup["torque_delay"] = torque_delay(robot, mr, X)
    if delay:   # the merit run's torques realigned like the fitted run's
        mr = prepare_merit(robot, fitted, valid, torque_delay=delay, **mkw)
    if args.torque_lowpass == "auto":
        from ..diagnose.selection.sensor import sensor_lowpass

        prog("looking for a low pass the torques were stored through")
        lowpass, setup["torque_lowpass"] = sensor_lowpass(robot, mr, X)
    if lowpass:
        # every prediction filtered as the torques were stored (the columns made anew)
        mr = prepare_merit(robot, fitted, valid, torque_delay=delay, sensor_lowpass_hz=lowpass,
                           **mkw)
        X = least_squares_columns(robot, mr)[0]
        if args.torque_delay == "auto":   # a delay the low pass hid: looked for again
            got, rec = torque_delay(robot, prepare_merit(robot, fitted, valid,
                                                         sensor_lowpass_hz=lowpass, **mkw), X)
            if got != delay:
                delay, setup["torque_delay"] = got, dict(rec, after_lowpass=True)
                mr = prepare_merit(robot, fitted, valid, torque_delay=delay,
                                   sensor_lowpass_hz=lowpass, **mkw)
    if X is None:
        X = least_squares_columns(robot, mr)[0]
    slide = presliding(robot, mr, X, args, setup, prog)
    if args.torque_delay != "auto" or not (delay or args.presliding != "auto") or lowpass \
            or torque_corner(mr) is not None:   # (a low-passed log's delay is its filter's lag)
        return mr, delay, lowpass, X, slide
    # the delay looked for again with the presliding: found on the run without the delay
    # (what the delay took of the friction's lag is then the friction's)
    base = prepare_merit(robot, fitted, valid, sensor_lowpass_hz=lowpass, **mkw)
    kept = dict(setup.get("presliding") or {})
    first = presliding(robot, base, X, args, setup, prog) if delay else slide
    if not first:
        setup["presliding"] = kept
        return mr, delay, lowpass, X, slide
    got, rec = torque_delay(robot, base, presliding_columns(base, X, first))
    if got == delay:   # the delay stands with the presliding: as found with it
        setup["presliding"] = kept
        return mr, delay, lowpass, X, slide
    delay, setup["torque_delay"] = got, dict(rec, with_presliding=True)
    if not got:
        return base, delay, lowpass, X, first
    mr = prepare_merit(robot, fitted, valid, torque_delay=delay, sensor_lowpass_hz=lowpass,
                       **mkw)
    return mr, delay, lowpass, X, presliding(robot, mr, X, args, setup, prog)


def torque_corner(mr: Any) -> float | None:
    """The lowest corner [Hz] at which a torque channel of the fitted run looks low-passed
    before it was stored (``meta["noise"]["low_passed_hz"]`` of the merit run ``mr``, from
    :func:`~pfva_dyn.measure.sensor_habits` in its preparation), or None."""
    corners = list(((mr.meta.get("noise") or {}).get("low_passed_hz") or {}).values())
    return min(corners) if corners else None


def choose_cutoff(robot: Any, mr: Any, columns: Any = None
                  ) -> tuple[float, dict[str, Any], Any]:
    """(cutoff [Hz], record, the textbook columns of ``mr``) by cross-validation;
    ``columns``: those columns, when already computed (they depend on the run's states
    only)."""
    from ..diagnose.selection.merit import choose_cutoff as choose
    from ..diagnose.selection.merit import least_squares_columns

    X = least_squares_columns(robot, mr)[0] if columns is None else columns
    fit = float(mr.meta["state_estimation"]["cutoff"]["default_hz"])
    val = (((mr.meta.get("split") or {}).get("validation_state_estimation") or {})
           .get("cutoff") or {}).get("default_hz")
    # the cutoff covers the motion of the runs the model is judged on: a validation run that
    # moves faster than the fitted run asks for a higher one
    default = max(fit, float(val)) if val is not None else fit
    corner = torque_corner(mr)
    band = float(mr.meta["torque_filter"]["cutoff_hz"])
    fc, rec = choose(robot, mr, default, columns=X,
                     low_passed=corner is not None and corner < band)
    rec["torque_corner_hz"] = corner
    if val is not None:
        rec["default_of_runs_hz"] = {"fitted": fit, "validation": float(val)}
    return fc, rec, X


def judge(fitted: Any, given: Any, mr: Any, X: Any = None) -> dict[str, Any]:
    """The figure of merit of the fitted model, of the model as given and of ordinary least
    squares, on the merit run ``mr``.

    ``fitted`` is the fitted :class:`~pfva_dyn.diagnose.ModelSpec` (``Identifier.model_``) or
    the reason (str) it could not be made; ``given`` the model as given."""
    from ..diagnose.selection.merit import figure_of_merit, least_squares

    out: dict[str, Any] = {"band_hz": float(mr.meta["torque_filter"]["cutoff_hz"]),
                           "held_out_samples": int(mr.held.sum())}
    out["given"] = figure_of_merit(given, mr)
    if isinstance(fitted, str):
        out["fitted_error"] = fitted
    elif fitted.ratios:
        out["fitted_error"] = ("the fitted model changes a transmission ratio, so its channels "
                               "differ from the run's: judge the saved model with "
                               "--transmissions SAVED.toml --ladder 0 --cutoff "
                               f"{out['band_hz']:g}")
    else:
        out["fitted"] = figure_of_merit(fitted, mr)
    out["least_squares"] = least_squares(given.robot, mr, columns=X)
    if "fitted" in out and out["least_squares"]["rms_total"] > 0:
        out["ratio_to_least_squares"] = (out["fitted"]["rms_total"]
                                         / out["least_squares"]["rms_total"])
    return out


def by_unit(rms: dict[str, float], units: dict[str, str]) -> dict[str, float]:
    """The RMS over the channels of each unit, from their RMS ``rms`` {channel: value}."""
    groups: dict[str, list[float]] = {}
    for ch, v in rms.items():
        groups.setdefault(units.get(ch, "N·m"), []).append(v)
    return {u: math.sqrt(sum(x * x for x in vs) / len(vs)) for u, vs in groups.items()}


def fmt_units(d: dict[str, float]) -> str:
    """``by_unit``'s values in words ("0.057 N·m, 0.3 N")."""
    return ", ".join(f"{v:.4g} {u}" for u, v in d.items())


def given_presliding(args: Any, robot: Any, setup: dict[str, Any], kinematic: Any = ()
                     ) -> dict[str, float] | None:
    """``--presliding RAD``: that displacement on every torque channel's input (recorded in
    ``setup``; ``kinematic``: the joints without one), ``{}`` for 0; None for auto (found by
    :func:`presliding`)."""
    if args.presliding == "auto":
        return None
    from ..diagnose.states import ChannelMap

    x = float(args.presliding)
    chans = ChannelMap.from_robot(robot, kinematic).channels if x > 0 else []
    setup["presliding"] = {"kept": x > 0, "why": "given", "displacement_rad": dict.fromkeys(
        chans, x)}
    return dict.fromkeys(chans, x)


def presliding(robot: Any, mr: Any, X: Any, args: Any, setup: dict[str, Any], prog: Any
               ) -> dict[str, float] | None:
    """The presliding of the run's Coulomb frictions (``--presliding`` auto:
    :func:`~.diagnose.selection.presliding.friction_presliding` on the merit run ``mr``,
    recorded in ``setup``), or what ``--presliding`` gave."""
    if args.presliding != "auto":
        return given_presliding(args, robot, setup, mr.meta.get("kinematic_joints", ()))
    from ..diagnose.selection.presliding import friction_presliding

    prog("looking for the Coulomb frictions' presliding")
    xs, setup["presliding"] = friction_presliding(robot, mr, X)
    return xs
