"""``pfva diagnose``: compare a model with a measurement, rank missing effects, run the ladder.

Usage::

    pfva diagnose --robot URDF [--transmissions SPEC] --data FILE [FILE ...] [--map MAP]
                  [--validate FILE [FILE ...]] [--window T0:T1] [--max-gap S]
                  [--duplicates POLICY] [--scheduler ADDRESS] [--spill WHEN] [--scratch DIR]
                  [--degrees-ok] [--lock J[=VALUE]] ...
                  [--held-out FRACTION] [--ladder N] [--report DIR] [--json FILE] [--save FILE]

``--robot`` is a URDF file or an example robot name (``panda``, ``ur5``, ``arm3r``). A URDF is
read as it comes: its ``SimpleTransmission`` elements are gears, transmission types that are
not modelled (differential, vendor reducers) are named in one warning and their joints are
modelled at the joint side, joints without a transmission are direct drive (joint-side
torque). The data decides the rest, stated in one line each: joints with no data are locked
(at neutral, at ``--lock J=VALUE``, or at the run's median angle when their angle is logged),
joints with angles but no torque are kinematic (their measured motion drives the model, they
have no residual channel). ``--map`` is a column-map file or ``panda_gaz2019``.

Several ``--data`` runs (or a folder of runs: a folder given without ``--map``, every
``.csv``/``.parquet``/``.pq`` file in it one run; with ``--map`` a folder is one measurement)
are fitted together, each run prepared and kept where it lives, the fit reducing only the
runs' sums (:mod:`pfva_dyn.diagnose.runs.shards`); ``--validate`` holds out one or several
runs whole. ``--scheduler`` (``local:N`` or a Dask address) keeps the runs on Dask workers
(a lost worker's runs are recomputed), one run too: this process then holds only the
fitting-grid residuals.

Every output is checked for writability before any work and written atomically; one failing
output does not prevent the others (the JSON records what failed and why). Ctrl-C exits with
one line and code 130. Also runs as ``python -m pfva_dyn.cli.diagnose ...``.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
import warnings
from pathlib import Path
from typing import Any

from . import _merit
from ._joints import (
    _has_angle,
    _has_torque,
    _is_joint_column,
    _joint_of,
    _lock_line,
    classify_joints,
)
from ._merit import by_unit, fmt_units
from ._options import add_spill_arguments, delay_option, lowpass_option, presliding_option

__all__ = ["add_arguments", "run", "main", "load_robot", "classify_joints"]

_DUPLICATES = {"error": "raise", "drop": "drop", "first": "first"}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``diagnose`` options to a parser."""
    parser.add_argument("--robot", required=True,
                        help="URDF file, or example robot name (panda, ur3, ur5, ur10, xarm7, z1, "
                             "arm3r)")
    parser.add_argument("--gravity", type=float, nargs=3, default=None,
                        metavar=("GX", "GY", "GZ"),
                        help="gravity in the URDF's world frame [m/s^2] (default: the robot's; "
                        "Pinocchio's is 0 0 -9.81, the arm3r arm's 0 -9.81 0)")
    parser.add_argument("--transmissions", default=None,
                        help="TOML transmission/effects spec (e.g. a model saved by --save), "
                        "'pfva' (the default PFVA on every joint) or 'direct' (joint-side "
                        "direct drives); default: the robot's own (a URDF's <transmission> "
                        "elements and direct drive elsewhere, design case 3 for arm3r), as "
                        "in every command")
    parser.add_argument("--data", required=True, nargs="+", metavar="FILE",
                        help="measurement file(s), or a folder: with --map one measurement, "
                        "without it a folder of runs (each .csv/.parquet file one run); "
                        "several runs are fitted together, each filtered on its own")
    parser.add_argument("--map", default=None,
                        help="column map (.toml/.json) or 'panda_gaz2019' (also used for "
                        "--validate)")
    parser.add_argument("--validate", default=None, nargs="+", metavar="FILE",
                        help="separate validation run(s) (files or a folder of runs, as "
                        "--data): fit on the whole --data, hold these runs out whole (each "
                        "filtered on its own)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="run the diagnosis on Dask workers, each run where it is read "
                        "(only sums come back): local:N (a local cluster of N processes) or "
                        "a scheduler address tcp://host:8786")
    add_spill_arguments(parser)
    parser.add_argument("--window", default=None, metavar="T0:T1",
                        help="use only the samples of --data with T0 <= t < T1 [s] (either "
                        "end may be empty: '5:' or ':60')")
    parser.add_argument("--max-gap", type=float, default=None, metavar="SECONDS",
                        help="longest accepted time step [s] (default: 10 x the median step; "
                        "'inf' accepts any)")
    parser.add_argument("--duplicates", choices=sorted(_DUPLICATES), default=None,
                        help="repeated time stamps: error (default), drop exact repeats, or "
                        "keep the first row")
    parser.add_argument("--degrees-ok", action="store_true",
                        help="skip the looks-like-degrees checks on angle columns")
    parser.add_argument("--lock", action="append", default=[], metavar="J[=VALUE]",
                        help="lock joint J at VALUE [rad or m] (without a value: at the run's "
                        "median angle if logged, else neutral); repeatable")
    parser.add_argument("--held-out", type=float, default=None,
                        help="fraction held out at the end of the run (of every run, with "
                        "several), in (0, 1) (default 0.3; not with --validate)")
    parser.add_argument("--ladder", type=int, default=None,
                        help="maximum rungs of the ladder (0: rank only; default 3 per input "
                        "of the model, at least 12: a 7-joint arm's Coulomb friction alone "
                        "takes 7)")
    parser.add_argument("--cutoff", type=float, default=None,
                        help="low-pass cutoff for derivatives and torques [Hz] (default: from "
                        "the excitation bandwidth of the measured angles)")
    parser.add_argument("--velocities", choices=("auto", "angles", "logged"), default="auto",
                        help="where the velocities and accelerations of joints whose run logs "
                        "a velocity (J.dq) come from: auto (default: the logged velocity, its "
                        "lag removed, where it agrees with the angles' derivative and gives "
                        "accelerations no noisier), logged (wherever it agrees) or angles")
    parser.add_argument("--torque-delay", type=delay_option, default="auto",
                        metavar="auto|SECONDS",
                        help="delay of the torque channels behind the angle channels, removed "
                        "before the fit: auto (default: found by least squares of the "
                        "textbook model on the training part, kept when it predicts 3 %% "
                        "better; needs the figure of merit) or a number of seconds (0: none)")
    parser.add_argument("--torque-lowpass", type=lowpass_option, default="auto",
                        metavar="auto|HZ",
                        help="corner of a low pass the torques were stored through, applied "
                        "to every prediction: auto (default: searched where the torques look "
                        "low-passed, by least squares of the textbook model on the training "
                        "part, kept when it predicts 3 %% better; needs the figure of merit) "
                        "or a corner in Hz (0: none)")
    parser.add_argument("--presliding", type=presliding_option, default="auto",
                        metavar="auto|RAD",
                        help="presliding displacement of the Coulomb frictions (Dahl: they "
                        "reverse over it): auto (default: found by least squares of the "
                        "textbook model on the training part, kept when it predicts 3 %% "
                        "better; needs the figure of merit) or radians on every input (0: none)")
    parser.add_argument("--no-merit", action="store_true",
                        help="skip the figure of merit (the held-out error in a fixed 10 Hz "
                        "band beside ordinary least squares) and the cutoff chosen for it by "
                        "cross-validation: the cutoff is then the data's default")
    parser.add_argument("--min-improvement", type=float, default=0.0,
                        help="also require this held-out RMS improvement per rung (default 0: "
                        "the ladder stops on statistical significance)")
    parser.add_argument("--weighting", choices=("noise", "none"), default="noise",
                        help="channel weights: 1/noise floor (default) or none")
    parser.add_argument("--kinds", default=None,
                        help="comma-separated candidate kinds (default: all)")
    parser.add_argument("--free-run", action="store_true",
                        help="also compute the windowed free-run (simulation) residual")
    parser.add_argument("--report", default=None, help="directory for report.html and "
                        "report.json")
    parser.add_argument("--json", default=None, help="JSON report file")
    parser.add_argument("--save", default=None, help="save the fitted model (TOML spec)")


class _Usage(ValueError):
    """A bad command-line argument (exit code 2, one line)."""


class _Progress:
    """Stage lines on stderr, once the run has taken longer than ``after`` seconds
    (default 2 s; the environment variable ``PFVA_PROGRESS_AFTER`` sets it, 0 for every
    stage)."""

    def __init__(self, after: float | None = None) -> None:
        self.t0 = time.perf_counter()
        if after is None:
            env = os.environ.get("PFVA_PROGRESS_AFTER", "2")
            try:
                after = float(env)
            except ValueError:
                raise _Usage(f"PFVA_PROGRESS_AFTER={env!r}: expected a number of seconds") from None
        self.after = after

    def __call__(self, msg: str) -> None:
        el = time.perf_counter() - self.t0
        if el >= self.after:
            print(f"pfva diagnose: [{el:6.1f} s] {msg}", file=sys.stderr, flush=True)


# --------------------------------------------------------------------------------------------
# arguments
# --------------------------------------------------------------------------------------------


def _check_args(args: argparse.Namespace) -> dict[str, Any]:
    """Every argument checked before any work; returns parsed values."""
    from ..measure import check_writable

    out: dict[str, Any] = {}
    if args.held_out is not None:
        if args.validate:
            raise _Usage(f"--held-out {args.held_out:g} and --validate exclude each other: "
                         "with --validate the whole --data is fitted and the validation run "
                         "is held out")
        if not (math.isfinite(args.held_out) and 0.0 < args.held_out < 1.0):
            raise _Usage(f"--held-out {args.held_out:g}: expected a fraction in (0, 1) of the "
                         "run held out at its end, e.g. 0.3 (to validate on a separate run, "
                         "use --validate FILE)")
    out["held_out"] = None if args.validate else (args.held_out if args.held_out is not None
                                                  else 0.3)
    if args.ladder is not None and args.ladder < 0:
        raise _Usage(f"--ladder {args.ladder}: expected a number of rungs >= 0 (0: rank the "
                     "candidates only)")
    if args.cutoff is not None and not (math.isfinite(args.cutoff) and args.cutoff > 0):
        raise _Usage(f"--cutoff {args.cutoff:g}: expected a frequency > 0 [Hz]")
    if not (math.isfinite(args.min_improvement) and 0.0 <= args.min_improvement < 1.0):
        raise _Usage(f"--min-improvement {args.min_improvement:g}: expected a fraction in "
                     "[0, 1)")
    if args.max_gap is not None and not args.max_gap > 0:
        raise _Usage(f"--max-gap {args.max_gap:g}: expected a time step > 0 [s] ('inf' "
                     "accepts any)")
    from ._options import lock_options, spill_options

    try:
        out["spill"], out["scratch"] = spill_options(args)
    except ValueError as e:
        raise _Usage(str(e)) from None
    out["window"] = None
    if args.window is not None:
        w = args.window
        if w.count(":") != 1:
            raise _Usage(f"--window {w!r}: expected T0:T1 in seconds, e.g. 5:60, 5: or :60")
        a, b = (x.strip() for x in w.split(":"))
        try:
            t0 = float(a) if a else None
            t1 = float(b) if b else None
        except ValueError:
            raise _Usage(f"--window {w!r}: expected numbers T0:T1 in seconds") from None
        if t0 is not None and t1 is not None and not t0 < t1:
            raise _Usage(f"--window {w!r}: T0 = {t0:g} must be less than T1 = {t1:g}")
        out["window"] = (t0, t1)
    try:
        locks = lock_options(args.lock)
    except ValueError as e:
        raise _Usage(str(e)) from None
    out["lock"] = locks
    from ..diagnose.runs import RUN_SUFFIXES, fit_and_validation_files

    skipped: list[Path] = []
    notes: list[str] = []
    for opt, key in (("--data", "data"), ("--validate", "validate")):
        v = getattr(args, key)
        out[key] = [v] if isinstance(v, str) else list(v or [])   # one path, as run(args) may get
        for path in out[key]:
            if not Path(path).exists():
                raise FileNotFoundError(f"{opt} {path!r}: no such file or folder")
    try:   # a run is fitted or held out, once
        out["data"], out["validate"] = fit_and_validation_files(
            out["data"], out["validate"], column_map=True if args.map is not None else None,
            skipped=skipped, notes=notes)
    except ValueError as e:
        raise _Usage(str(e)) from None
    out["skipped"] = [f"{', '.join(str(f) for f in skipped[:6])}"
                      f"{' ...' if len(skipped) > 6 else ''}: not run files (a folder of runs "
                      f"takes its {'/'.join(RUN_SUFFIXES)} files), skipped"] if skipped else []
    out["skipped"] += notes
    if args.scheduler is not None:   # checked before any work; connected later
        from .._dask import check_scheduler

        check_scheduler(args.scheduler, _Usage)
    if args.transmissions and args.transmissions not in ("pfva", "direct") \
            and not Path(args.transmissions).is_file():
        raise FileNotFoundError(f"--transmissions {args.transmissions!r}: no such file "
                                "(expected a TOML spec file, 'pfva' or 'direct')")
    if args.kinds is not None:
        from ..diagnose import KINDS

        if not any(k.strip() for k in args.kinds.split(",")):
            raise _Usage(f"--kinds {args.kinds!r} names no kind; expected comma-separated "
                         f"kinds from {list(KINDS)} (or no --kinds: all)")
        bad = [k.strip() for k in args.kinds.split(",") if k.strip() not in KINDS]
        if bad:
            raise _Usage(f"--kinds: unknown kind(s) {bad}; kinds are {list(KINDS)}")
    for opt, path in (("--json", args.json), ("--save", args.save)):
        if path:
            check_writable(path, what=opt)
    if args.report:
        check_writable(args.report, what="--report", directory=True)
        for name in ("report.html", "report.json"):
            if (Path(args.report) / name).exists():
                check_writable(Path(args.report) / name, what="--report")
    return out


# --------------------------------------------------------------------------------------------
# robot
# --------------------------------------------------------------------------------------------


def load_robot(name: str, transmissions: str | None = None,
               gravity: Any = None, *, locked: dict[str, float | None] | None = None) -> Any:
    """A model from a URDF path or an example name, with an optional spec (see module doc).

    Parameters
    ----------
    name : str
        URDF path or example robot name.
    transmissions : str, optional
        TOML spec (e.g. a saved model), ``"pfva"`` (the default PFVA,
        :func:`pfva_dyn.model.default_pfva`, on every joint) or ``"direct"``; default the
        robot's own, as in every command (:func:`pfva_dyn.model.resolve_robot`).
    gravity : 3 floats, optional
    locked : dict joint → value (None: neutral), optional
        Joints to lock (URDF files only).

    Returns
    -------
    pfva_dyn.diagnose.ModelSpec
        The robot plus, from a saved model, its efficiencies and link changes.
    """
    from ..diagnose import load_model
    from ._options import robot_option

    spec = transmissions not in (None, "pfva", "direct")
    # a TOML spec replaces every joint's transmission (load_model): the links are the name's,
    # and the robot is not called by the design case it no longer has ("planar3r")
    rob = robot_option(name, "direct" if spec else transmissions, locked=locked)
    if gravity is not None:
        rob = rob.with_gravity(gravity)
    if spec:
        from ..model.transmission import TransmissionError

        try:
            return load_model(transmissions, rob)
        except TransmissionError as e:   # in the spec's words, not Python's
            raise TransmissionError(f"--transmissions {transmissions}: " + str(e).replace(
                "(use Gear() for direct drive)", "(a TOML spec names every joint: [joints.J] "
                "with type = \"gear\" and reduction = 1 for direct drive)")) from None
    from ..diagnose import ModelSpec

    return ModelSpec(rob)


# --------------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------------


def _read(path: str, cmap: Any, args: argparse.Namespace, window: Any, what: str,
          prog: Any = None) -> Any:
    last = [time.perf_counter()]

    def rows(done: int, total: int | None) -> None:   # a stage line every 5 s of reading
        if prog is not None and time.perf_counter() - last[0] >= 5.0:
            last[0] = time.perf_counter()
            prog(f"reading {path}: {done} " + (f"of {total} rows" if total else "rows"))

    return _read_run(str(path), cmap, args.duplicates, args.degrees_ok, window, args.window,
                     args.max_gap, what, True, rows, args.spill, args.scratch)


def _read_run(path: str, cmap: Any, duplicates: str | None, degrees_ok: bool, window: Any,
              window_arg: str | None, max_gap: float | None, what: str,
              with_gap: bool = False, progress: Any = None, spill: str = "auto",
              scratch: str | None = None) -> Any:
    """Read and check one run (Dask workers call it); into scratch files if it is spilled."""
    from .. import measure as M
    from ..diagnose.long import read_store

    policy = _DUPLICATES[duplicates] if duplicates else None
    store = None if cmap is not None else read_store(path, spill, scratch)
    try:
        m = M.read_measurement(path, column_map=cmap, degrees_ok=degrees_ok, store=store,
                               duplicates=policy, columns=_is_joint_column, progress=progress)
        if not m.meta.get("source_files"):   # the reports name each run's file
            m.meta["source_files"] = {"main": str(path)}
        if window is not None:
            n0, span = len(m), f"{m.t[0]:.6g}..{m.t[-1]:.6g} s"
            m = m.time_slice(*window)
            if len(m) < 3:
                raise M.MeasurementError(f"--window {window_arg}: {len(m)} of {n0} samples "
                                         f"left (the run spans {span}); choose T0:T1 inside "
                                         "the run")
        gap = max_gap if max_gap is not None else 10.0 * m.dt
        if math.isfinite(gap):
            M.validate(m, max_gap=gap, degrees_ok=True)
    except M.MeasurementError as e:
        msg = str(e).replace("duplicates='drop' or 'first' to read_measurement",
                            "--duplicates drop or first")
        msg = msg.replace("pass degrees_ok=True", "pass --degrees-ok")
        if "max_gap" in msg:
            msg += ("; split the run at its gaps into run files (several runs are fitted "
                    "together, each filtered on its own), pass --max-gap SECONDS (or 'inf': "
                    "interpolated across), or --window T0:T1 to cut every --data run")
        raise M.MeasurementError(f"{what} {path}: {msg}") from None
    return (m, gap) if with_gap else m


# --------------------------------------------------------------------------------------------
# outputs
# --------------------------------------------------------------------------------------------


def _write(outputs: dict[str, Any], key: str, path: Path, writer: Any) -> None:
    """Write one output atomically; record success or the reason it failed."""
    from ..measure import atomic_write

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(path, writer)
        outputs[key] = {"path": str(path), "written": True}
    except (OSError, ValueError, KeyError, TypeError) as e:
        outputs[key] = {"path": str(path), "written": False, "error": str(e)}
        print(f"pfva diagnose: error: {key} {path} not written: {e}", file=sys.stderr)


# --------------------------------------------------------------------------------------------
# run
# --------------------------------------------------------------------------------------------


def run(args: argparse.Namespace) -> int:
    """Run the diagnosis; returns the exit code (130 on Ctrl-C)."""
    import signal
    import threading

    import numpy  # noqa: F401  (the BLAS libraries loaded, for threadpool_limits to find)
    import scipy.linalg  # noqa: F401
    from threadpoolctl import threadpool_limits

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.default_int_handler)   # even if inherited ignored
    try:
        # one BLAS thread: the diagnosis solves many small systems (tens of parameters), on
        # which BLAS threads only spin: on the Panda run 40 % of the CPU time on a quiet
        # 2-core machine for the same wall time, and several times the wall time on a busy one
        with threadpool_limits(limits=1, user_api="blas"):
            return _run(args)
    except KeyboardInterrupt:
        print("pfva diagnose: interrupted; no partial output files were left", file=sys.stderr)
        return 130
    except _Usage as e:
        print(f"pfva diagnose: error: {e}", file=sys.stderr)
        return 2


def _run(args: argparse.Namespace) -> int:
    from .. import measure as M
    from ..diagnose import KINDS, Identifier, build_report, free_run, summary_text
    from ..diagnose.runs import run_columns, runs_logging
    from ..model import urdf_joints

    prog = _Progress()
    t0 = time.perf_counter()
    parsed = _check_args(args)
    if getattr(args, "free_run", False) and (args.validate or len(parsed["data"]) > 1):
        raise _Usage("--free-run with --validate or several --data runs: the free run needs "
                     "one continuous run; leave one out")
    if getattr(args, "free_run", False) and args.scheduler is not None:
        raise _Usage("--free-run with --scheduler: the free run needs the run in this "
                     "process, and with --scheduler it stays on a worker; drop one of them")
    is_urdf = Path(args.robot).is_file()
    joints = urdf_joints(args.robot) if is_urdf else None
    cmap: Any = args.map
    if cmap == "panda_gaz2019":
        names = ([j[0] for j in joints if j[2] == 1] if joints else
                 [f"panda_joint{i}" for i in range(1, 8)])
        cmap = M.panda_gaz2019_map(names[:7])
    from functools import partial

    files, vfiles = parsed["data"], parsed["validate"]
    client = None
    if args.scheduler is not None:
        from ..diagnose.runs import dask_client

        try:
            client = dask_client(args.scheduler)
        except (ImportError, ValueError) as e:   # dask missing, or no such scheduler
            raise _Usage(str(e)) from None
    nrun = len(files) + len(vfiles)
    prog(f"reading the run{'s' if nrun > 1 else ''}" + (f" ({nrun} runs)" if nrun > 1 else ""))
    meas, gap = _read(files[0], cmap, args, parsed["window"], "--data", prog)

    def reader(path: Path, window: Any, what: str) -> Any:
        return partial(_read_run, str(path), cmap, args.duplicates, args.degrees_ok, window,
                       args.window, args.max_gap, what, spill=args.spill, scratch=args.scratch)

    others = [reader(f, parsed["window"], "--data") for f in files[1:]]
    vals = [reader(f, None, "--validate") for f in vfiles]
    # several runs: each run is read where it lives (and freed once prepared), here or on a
    # worker
    t_read = time.perf_counter()

    setup: dict[str, Any] = {"warnings": []}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        if joints is not None:
            cls = classify_joints(joints, meas, parsed["lock"])
            if not cls["actuated"]:
                have = [n for n in meas.names if n.endswith(".tau")][:8]
                names = {j[0] for j in joints}
                odd = [n for n in (run_columns(files[0]) if cmap is None else [])
                       if n.split(".", 1)[0] in names and not _is_joint_column(n)][:8]
                hint = (f"; columns of its joints with a quantity it does not read: {odd} "
                        "(torques are J.tau, J.va.tau, J.fa.tau)" if odd else "")
                ran = list(dict.fromkeys(j for j in map(_joint_of, meas.names) if j))
                if ran and not names.intersection(ran):
                    hint += (f"; the run's columns name joints {ran[:6]}, none of which "
                             f"{Path(args.robot).name} has (its joints are "
                             f"{[j[0] for j in joints][:6]}): is --robot the run's robot?")
                raise M.MissingChannelError(
                    f"--data {files[0]}: no joint of {Path(args.robot).name} has both an "
                    f"angle and a torque column (J.q and J.tau, or J.va.*/J.fa.*); torque "
                    f"columns present: {have}{hint}; check the column map (--map)")
            model = load_robot(args.robot, args.transmissions, args.gravity,
                               locked=cls["locked"])
        else:
            if parsed["lock"]:
                raise _Usage("--lock needs a URDF file as --robot (example robots are "
                             "loaded with their default locks)")
            model = load_robot(args.robot, args.transmissions, args.gravity)
            cls = {"locked": {}, "lock_reason": {}, "actuated": [],
                   "kinematic": [j for j in model.robot.joint_names
                                 if _has_angle(meas, j) and not _has_torque(meas, j)]}
    known = set(j[0] for j in joints) if joints is not None else set(model.robot.joint_names)
    lines = parsed["skipped"] + [" ".join(str(w.message).split()) for w in caught]
    tr = model.robot.transmission   # every column dropped is named, half a PFVA refused
    cols = [(f, run_columns(f)) for f in files + vfiles] if cmap is None else [
        (files[0], list(M.load_column_map(cmap).columns))]
    lines += M.check_run_columns([(f"{'--data' if f in files else '--validate'} {f}", c)
                                  for f, c in cols], known, tr.pfva_joints)
    lines += M.magnitude_notes(meas.names, [meas.channel(n) for n in meas.names],
                               f"--data {files[0]}", meas.t)
    if meas.dt > 0.05:          # a time column in ms reads as a 2000 s run at 0.5 Hz
        lines.append(f"the median time step of --data {files[0]} is {meas.dt:.4g} s "
                     f"({1.0 / meas.dt:.3g} Hz), slow for a robot log: if its time column "
                     "is not in seconds, scale it (--map with time = {source = \"t\", scale = "
                     "0.001} for milliseconds, and its [columns])")
    moving, torque, _ = runs_logging(   # what the first run decides, later runs may log
        files[1:] + vfiles if cmap is None else [], torques=cls["kinematic"],
        angles=[j for j, why in cls["lock_reason"].items()
                if why.startswith("neutral") and j not in parsed["lock"]])
    every = [str(f) for f in files + vfiles] if cmap is None and nrun > 1 else []
    lacking: dict[tuple[str, ...], list[str]] = {}   # a ratio: every run's output encoder
    for j, ps in runs_logging(every, outputs=list(tr.pfva_joints))[2].items():
        if len(ps) < len(every):
            lacking.setdefault(tuple(f for f in every if f not in ps), []).append(j)
    lines += [f"the output encoders (J.q) of PFVA joint(s) {', '.join(js)} are not in "
              f"{', '.join(miss[:3])}{' ...' if len(miss) > 3 else ''}: no ratio candidate "
              "for them (a ratio needs the encoder in every run)"
              for miss, js in lacking.items()]
    for j, ps in moving.items():
        raise _Usage(f"--data {files[0]} has no angle of {j}, so it is locked at neutral for "
                     f"every run, but {', '.join(ps[:3])} log{'s' if len(ps) == 1 else ''} it: "
                     "every run must log the angle of a joint that moves; leave out the runs "
                     f"without it, or --lock {j}=VALUE to lock it on purpose")
    lines += [f"--data {files[0]} has no torque of {j}, so it is kinematic in every run, but "
              f"{', '.join(ps[:3])} log{'s' if len(ps) == 1 else ''} it: ignored there (a "
              "residual channel for it needs its torque in every run)"
              for j, ps in torque.items()]
    for line in lines:
        setup["warnings"].append(line)
        print(f"pfva diagnose: warning: {line}", file=sys.stderr)
    robot = model.robot
    direct_pfva = [j for j in robot.joint_names if f"{j}.va" not in robot.input_names
                   and any(f"{j}.{r}.{k}" in meas.names for r in ("va", "fa")
                           for k in ("q", "tau"))]
    if direct_pfva:
        raise M.MissingChannelError(
            f"--data {files[0]}: the run has VA/FA columns (J.va.*, J.fa.*) of "
            f"{', '.join(direct_pfva[:4])}{' ...' if len(direct_pfva) > 4 else ''}, which the "
            "model drives with one input; give --transmissions pfva (the default PFVA on every "
            "joint) or a TOML spec with their PFVA values")
    kin = [j for j in cls["kinematic"] if j in robot.joint_names]
    if cls["locked"]:
        print(_lock_line(cls))
    if kin:
        print(f"kinematic joints (angles logged, no torque: their motion drives the model, no "
              f"residual channel): {', '.join(kin)}")
    if kin and args.free_run:
        raise _Usage(f"--free-run needs the torque of every joint; {kin} have none")
    setup.update(locked=cls["locked"], lock_reason=cls["lock_reason"], kinematic=kin,
                 max_gap_s=gap if math.isfinite(gap) else None, window=parsed["window"],
                 validate=[str(f) for f in vfiles] or None,
                 data=[str(f) for f in files], scheduler=args.scheduler)

    mr = X = cutoff_rec = None   # the run in the merit band; the cutoff chosen for it
    cutoff, slide = args.cutoff, _merit.given_presliding(args, robot, setup, kin)
    # the torques' delay behind the angles: found on the merit run (auto), given, or none
    delay = 0.0 if args.torque_delay == "auto" else float(args.torque_delay)
    if delay:
        setup["torque_delay"] = {"estimate_s": delay, "kept": True, "why": "given"}
    # the low pass the torques were stored through: found on the merit run (auto), given, none
    lowpass = 0.0 if args.torque_lowpass == "auto" else float(args.torque_lowpass)
    if lowpass:
        setup["torque_lowpass"] = {"corner_hz": lowpass, "kept": True, "why": "given"}
    if not args.no_merit:
        prog("preparing the run in the band of the figure of merit")
        fitted, valid, mnote = _merit.merit_runs(meas, others, vals)
        if mnote:
            setup["merit_note"] = mnote
            print(f"pfva diagnose: note: {mnote}", file=sys.stderr)
        if fitted is not None:
            mkw = {"held_out": parsed["held_out"], "kinematic": kin,
                   "degrees_ok": args.degrees_ok, "max_gap": args.max_gap,
                   "velocities": args.velocities}
            mr, delay, lowpass, X, found = _merit.log_properties(
                robot, fitted, valid, mkw, args, delay, lowpass, setup, prog)
            slide = found if slide is None else slide
            del fitted, valid
            if args.cutoff is None:
                prog("choosing the cutoff by cross-validation")
                fc, cutoff_rec, X = _merit.choose_cutoff(robot, mr, columns=X)
                cutoff_rec["cutoff_hz"] = fc
                if fc != mr.meta["state_estimation"]["cutoff"]["default_hz"]:
                    cutoff = fc     # (the fitted run's own default is what prepare takes)
    if args.ladder is None:   # the default: room for a few effects on every input
        args.ladder = max(12, 3 * len(robot.input_names))
    kinds = tuple(k.strip() for k in args.kinds.split(",")) if args.kinds else KINDS
    options = {"kinds": kinds, "min_improvement": args.min_improvement,
               "max_rungs": max(args.ladder, 0), "weighting": args.weighting}
    if nrun > 1 or client is not None:   # several runs, or one kept on a Dask worker
        from ..diagnose.runs import fit_shards

        prog(f"preparing and fitting {nrun} run" + ("s, each where it lives" if nrun > 1 else
             "") + (f", on {args.scheduler}" if client is not None else " (in this process)")
             + (", then the ladder" if args.ladder > 0 else ""))
        first = reader(files[0], parsed["window"], "--data")   # read again where it lives
        del meas
        try:
            ident = fit_shards([first] + others, model, validation=vals, client=client,
                               ladder=args.ladder > 0, held_out=parsed["held_out"],
                               kinematic=kin, options=options, progress=prog,
                               cutoff_hz=cutoff, degrees_ok=args.degrees_ok,
                               max_gap=args.max_gap,   # default: 10 of each run's own steps
                               velocities=args.velocities, merit=mr,
                               torque_delay=delay, sensor_lowpass_hz=lowpass,
                               presliding=slide,
                               spill=parsed["spill"], scratch=parsed["scratch"])
        finally:
            if client is not None:
                from ..diagnose.runs import close_client

                close_client(client)
        del first, others, vals
        prun = ident.run_
        t_fit = time.perf_counter()
    else:
        prog("preparing (derivatives, filters)")
        from ..diagnose import prepare
        from ..diagnose.long import spill_words
        from ..diagnose.states import handover

        prun = prepare(handover(meas), robot, cutoff_hz=cutoff,  # its columns dropped
                       held_out=parsed["held_out"], kinematic=kin, degrees_ok=args.degrees_ok,
                       max_gap=gap, spill=parsed["spill"], scratch=parsed["scratch"],
                       velocities=args.velocities, torque_delay=delay,
                       sensor_lowpass_hz=lowpass, presliding=slide)
        del meas, others, vals   # the prepared run holds what is needed: free the raw run
        if where := spill_words(prun.meta):
            prog("prepared; " + where)
        prog(f"fitting and ranking the candidates ({len(prun.channels)} channels)")
        from ..diagnose.runs import watched

        ident = Identifier(model, **options)
        with watched(ident, prog):
            ident.fit(prun)
        t_fit = time.perf_counter()
        if args.ladder > 0:
            with watched(ident, prog, rungs=True):
                ident.ladder(merit=mr)
    t_lad = time.perf_counter()
    fr = None
    if args.free_run:   # the nominal model and the final fitted one
        prog("free run")
        fr = free_run(robot, prun, max_windows=10)
        if ident.added_ or getattr(ident, "ratio_added_", None):
            fr["fitted"] = free_run(ident.model_.robot, prun, max_windows=10)
    timing = {"read": t_read - t0, "prepare_fit_rank": t_fit - t_read,
              "ladder": t_lad - t_fit}
    rep = build_report(ident, free_run=fr, timing=timing)
    units = dict(zip(prun.channels, prun.cmap.units))
    rep["channel_units"] = units
    rep["setup"] = setup
    b = rep["baseline"]
    hints = []
    bu = by_unit(b["rms"], units)
    rep["baseline"]["rms_by_unit"] = bu
    fit_total = b["fit_percent_total"]
    print(f"baseline held-out RMS {fmt_units(bu)} (fit {fit_total:.1f} %)"
          if fit_total is not None else f"baseline held-out RMS {fmt_units(bu)}")
    if fit_total is not None and fit_total < -100:
        h = (f"the baseline fit is {fit_total:.0f} %: the model is far from the data; check "
             "units (degrees vs rad: --degrees-ok is off only when the angles are rad; torque "
             "scale factors in the column map), the column map (a column mapped to the "
             "wrong joint, a sign), that --robot is the robot of the run, and --gravity for "
             "a robot not mounted upright")
        hints.append(h)
        print("hint: " + h)
    rep["hints"] = hints
    for w in rep["words"]:
        print("  " + w)
    # "explained" is the share of the held-out *weighted* residual variance a candidate
    # removes: with --weighting noise each channel counts in units of its noise floor, so a
    # small effect on a quiet channel can rank above a larger one (N·m) on a noisy channel
    per = ("held-out variance removed, each channel in units of its noise floor"
           if args.weighting == "noise" else "held-out variance removed, unweighted")
    print(f"candidates (best first by {per}):")
    for c in rep["candidates"][:8]:
        kind = c["key"].split("@")[0]   # with its variant: coupled_viscous[full]
        print(f"  {kind:22s} {str(c['joint'] or 'all'):16s} {str(c['input'] or '-'):6s} "
              f"explained {c['explained']:.3f}  held-out RMS after "
              f"{c['rms_total_heldout_after']:.4g}")
    if args.ladder > 0:
        print("ladder:")
        for i, g in enumerate(rep["ladder"]):
            rep_ = (f"  (replaces {g['replaces']}: {g['replaces_why']})"   # (simplify._replay)
                    if g.get("replaces") else "")
            mer = ("" if g.get("merit_rms") is None
                   else f"  merit {g['merit_rms']:.4g}")   # (the figure of merit, N·m)
            print(f"  {i:2d} {str(g['added'] or 'baseline'):34s} train {g['rms_total']:.4g}  "
                  f"held-out {g['rms_total_heldout']:.4g}{mer}  white {g['white']}{rep_}")
        for what in ("refused", "removed"):
            for key, why in (rep.get(what) or {}).items():
                print(f"  {what} {key}: {why}")
        # (the summary's words: a realigned run's says the torques' delay first)
        print(f"  stopped: {(rep.get('summary') or {}).get('stop_reason', rep['stop_reason'])}")
        fu = by_unit(rep["final"]["rms"], units)
        rep["final"]["rms_by_unit"] = fu
        print(f"final held-out RMS {fmt_units(fu)}")
    fitted: Any = None   # the fitted model, made once (its export projects the links)
    if mr is not None or args.save:
        try:
            fitted = ident.model_      # may refuse (e.g. inconsistent reference links)
        except (ValueError, KeyError) as e:
            fitted = str(e)
    rep["cutoff_choice"] = cutoff_rec
    rep["merit"] = None
    if mr is not None:
        rep["merit"] = mer = _merit.judge(fitted, model, mr, X)
        del mr, X
        rep["summary"]["merit"] = {   # the one figure to compare runs, cutoffs and tools
            "band_hz": mer["band_hz"], "fitted_rms": mer.get("fitted", {}).get("rms_total"),
            "least_squares_rms": mer["least_squares"]["rms_total"],
            "ratio_to_least_squares": mer.get("ratio_to_least_squares")}

    outputs: dict[str, Any] = {}
    rep["outputs"] = outputs
    failed = False
    if args.save:
        from ..diagnose import save_model

        if isinstance(fitted, str):
            outputs["save"] = {"path": args.save, "written": False, "error": fitted}
            print(f"pfva diagnose: error: --save {args.save} not written: {fitted}",
                  file=sys.stderr)
        else:
            _write(outputs, "save", Path(args.save), lambda tmp: save_model(tmp, fitted))
        if outputs["save"]["written"]:
            print(f"model saved to {args.save}")
    _write_reports(ident, rep, args, outputs)
    failed = any(not o["written"] for o in outputs.values())
    total = time.perf_counter() - t0
    rep.setdefault("timing_s", {})["total"] = total
    if args.json:
        from ..diagnose import write_json

        outputs["json"] = {"path": args.json, "written": True}   # as recorded in the file
        _write(outputs, "json", Path(args.json), lambda tmp: write_json(rep, tmp))
        failed = failed or not outputs["json"]["written"]
    print(summary_text(rep))
    print(f"done in {total:.1f} s")
    return 1 if failed else 0


def _write_reports(ident: Any, rep: dict[str, Any], args: argparse.Namespace,
                   outputs: dict[str, Any]) -> None:
    from ..diagnose import write_html, write_json

    if not args.report:
        return
    d = Path(args.report)
    _write(outputs, "report_html", d / "report.html",
           lambda tmp: write_html(ident, tmp, rep))
    outputs["report_json"] = {"path": str(d / "report.json"), "written": True}
    _write(outputs, "report_json", d / "report.json", lambda tmp: write_json(rep, tmp))
    if outputs["report_html"]["written"]:
        print(f"report: {d / 'report.html'}")


def main(argv: list[str] | None = None) -> int:
    """Entry point for ``python -m pfva_dyn.cli.diagnose``."""
    parser = argparse.ArgumentParser(prog="pfva diagnose", description=__doc__.split("\n")[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
