"""``pfva diagnose``: the cutoff chosen for prediction; the figure of merit beside least squares.

One figure judges every run, cutoff and tool alike: the held-out RMS of the fitted model's
prediction in a fixed band (:mod:`pfva_dyn.diagnose.selection.merit`). The command prepares
the run once more in that band, chooses the cutoff (unless ``--cutoff`` is given) by
cross-validating the textbook model on the training part, and after the ladder judges the
fitted model and ordinary least squares on the same held-out part.
"""

from __future__ import annotations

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
                   ) -> tuple[Any, float, float, Any]:
    """The merit run with the log's properties: the torques' delay behind the angles
    (``args.torque_delay`` auto: :func:`~.selection.delay.torque_delay`, else ``delay``) and
    the low pass they were stored through (``args.torque_lowpass`` auto:
    :func:`~.selection.sensor.sensor_lowpass`, else ``lowpass``), each found on the merit run
    and recorded in ``setup``; where a low pass is kept the delay is looked for again with
    it (a zero-phase one hides a delay of milliseconds). Returns (merit run, delay [s], corner
    [Hz], the textbook columns of the merit run or None)."""
    from ..diagnose.selection.delay import torque_delay
    from ..diagnose.selection.merit import least_squares_columns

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
    if not lowpass:
        return mr, delay, lowpass, X
    # every prediction filtered as the torques were stored (the columns made anew)
    mr = prepare_merit(robot, fitted, valid, torque_delay=delay, sensor_lowpass_hz=lowpass,
                       **mkw)
    X = None
    if args.torque_delay == "auto":   # a delay the low pass hid: looked for again
        X = least_squares_columns(robot, mr)[0]
        got, rec = torque_delay(robot, prepare_merit(robot, fitted, valid,
                                                     sensor_lowpass_hz=lowpass, **mkw), X)
        if got != delay:
            delay, setup["torque_delay"] = got, dict(rec, after_lowpass=True)
            mr = prepare_merit(robot, fitted, valid, torque_delay=delay,
                               sensor_lowpass_hz=lowpass, **mkw)
    return mr, delay, lowpass, X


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
