"""``pfva diagnose``: compare a model with a measurement, rank missing effects, run the ladder.

Usage::

    pfva diagnose --robot URDF [--transmissions SPEC] --data FILE [--map MAP]
                  [--held-out FRACTION] [--ladder N] [--report DIR] [--json FILE]

``--robot`` is a URDF file or an example robot name (``panda``, ``ur5``, ``arm3r``); a robot
without transmission elements gets direct-drive joints with massless motors (joint-side torque,
as for the Panda). ``--map`` is a column-map file or ``panda_gaz2019``. Also runs as
``python -m pfva_dyn.cli.diagnose ...``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

__all__ = ["add_arguments", "run", "main", "load_robot"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``diagnose`` options to a parser."""
    parser.add_argument("--robot", required=True,
                        help="URDF file, or example robot name (panda, ur5, arm3r)")
    parser.add_argument("--gravity", type=float, nargs=3, default=None,
                        metavar=("GX", "GY", "GZ"),
                        help="gravity in the URDF's world frame [m/s^2] (default: the robot's; "
                        "Pinocchio's is 0 0 -9.81, the arm3r arm's 0 -9.81 0)")
    parser.add_argument("--transmissions", default=None,
                        help="TOML transmission/effects spec (e.g. a model saved by --save)")
    parser.add_argument("--data", required=True, help="measurement file or folder")
    parser.add_argument("--map", default=None,
                        help="column map (.toml/.json) or 'panda_gaz2019'")
    parser.add_argument("--held-out", type=float, default=0.3,
                        help="fraction held out at the end of the run (default 0.3)")
    parser.add_argument("--ladder", type=int, default=12,
                        help="maximum rungs of the ladder (0: rank only; default 12)")
    parser.add_argument("--cutoff", type=float, default=None,
                        help="low-pass cutoff for derivatives and torques [Hz] (default: from "
                        "the excitation bandwidth of the measured angles)")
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


def load_robot(name: str, transmissions: str | None = None,
               gravity: Any = None) -> Any:
    """A model from a URDF path or an example name, with an optional spec (see module doc).

    Returns
    -------
    pfva_dyn.diagnose.ModelSpec
        The robot plus, from a saved model, its efficiencies and link changes.
    """
    from ..diagnose import load_model
    from ..model import EXAMPLE_ROBOTS, Gear, InputSpec, example_robot, load_urdf

    direct = Gear(1.0, InputSpec(inertia=0.0))
    p = Path(name)
    if p.is_file():
        # the URDF's own <transmission> elements; joints without one are direct drive
        rob = load_urdf(p, None, default=direct, check_meshes=False)
    elif name in ("arm3r", "planar3r"):
        from ..model import arm3r

        rob = arm3r.robot(case=3)
    elif name in EXAMPLE_ROBOTS:
        import pinocchio  # noqa: F401

        probe = example_robot(name, default=direct)
        rob = example_robot(name, transmissions=dict.fromkeys(probe.joint_names, direct))
    else:
        raise SystemExit(f"pfva diagnose: robot {name!r} is neither a file nor one of "
                         f"{sorted(EXAMPLE_ROBOTS) + ['arm3r']}")
    if gravity is not None:
        rob = rob.with_gravity(gravity)
    if transmissions:
        return load_model(transmissions, rob)
    from ..diagnose import ModelSpec

    return ModelSpec(rob)


def run(args: argparse.Namespace) -> int:
    """Run the diagnosis; returns the exit code."""
    from .. import measure as M
    from ..diagnose import (
        KINDS,
        Identifier,
        build_report,
        free_run,
        prepare,
        write_html,
        write_json,
    )

    t0 = time.perf_counter()
    model = load_robot(args.robot, args.transmissions, getattr(args, "gravity", None))
    robot = model.robot
    cmap: Any = args.map
    if cmap == "panda_gaz2019":
        cmap = M.panda_gaz2019_map(list(robot.joint_names))
    meas = M.read_measurement(args.data, column_map=cmap)
    t_read = time.perf_counter()
    prun = prepare(meas, robot, cutoff_hz=args.cutoff, held_out=args.held_out)
    kinds = tuple(k.strip() for k in args.kinds.split(",")) if args.kinds else KINDS
    ident = Identifier(model, kinds=kinds, min_improvement=args.min_improvement,
                       max_rungs=max(args.ladder, 0),
                       weighting=getattr(args, "weighting", "noise")).fit(prun)
    t_fit = time.perf_counter()
    if args.ladder > 0:
        ident.ladder()
    t_lad = time.perf_counter()
    fr = None
    if args.free_run:   # the nominal model and the final fitted one
        fr = free_run(robot, prun, max_windows=10)
        if ident.added_ or getattr(ident, "ratio_added_", None):
            fr["fitted"] = free_run(ident.model_.robot, prun, max_windows=10)
    timing = {"read": t_read - t0, "prepare_fit_rank": t_fit - t_read,
              "ladder": t_lad - t_fit}
    rep = build_report(ident, free_run=fr, timing=timing)
    b = rep["baseline"]
    print(f"baseline held-out RMS {b['rms_total']:.4g} N·m (fit {b['fit_percent_total']:.1f} %)")
    for w in rep["words"]:
        print("  " + w)
    print("candidates (best first):")
    for c in rep["candidates"][:8]:
        print(f"  {c['kind']:16s} {str(c['joint']):16s} {str(c['input']):6s} "
              f"explained {c['explained']:.3f}  held-out RMS after "
              f"{c['rms_total_heldout_after']:.4g}")
    if args.ladder > 0:
        print("ladder:")
        for i, g in enumerate(rep["ladder"]):
            print(f"  {i:2d} {str(g['added'] or 'baseline'):34s} train {g['rms_total']:.4g}  "
                  f"held-out {g['rms_total_heldout']:.4g}  white {g['white']}")
        print(f"  stopped: {rep['stop_reason']}")
    if args.save:
        ident.save(args.save)
        print(f"model saved to {args.save}")
    if args.report:
        d = Path(args.report)
        d.mkdir(parents=True, exist_ok=True)
        write_html(ident, d / "report.html", rep)
        write_json(rep, d / "report.json")
        print(f"report: {d / 'report.html'}")
    total = time.perf_counter() - t0
    rep.setdefault("timing_s", {})["total"] = total
    if args.json:
        write_json(rep, args.json)
    print(f"done in {total:.1f} s")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point for ``python -m pfva_dyn.cli.diagnose``."""
    parser = argparse.ArgumentParser(prog="pfva diagnose", description=__doc__.split("\n")[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
