"""``pfva study rsf``: an RSF distribution study (grid, or continuous ranges by NSGA-II).

Usage::

    pfva study rsf --robot ROBOT [--transmissions SPEC] --task {finishing,fourier,FILE}
                   [--samples N] --values V [V ...] [--joints J ...] [--catalog FILE]
                   --out DIR [--scheduler ADDRESS] [--resume]

``--robot`` is ``arm3r`` (the Appendix D arm), an example robot name (``panda``, ``ur5``) or
a URDF file. Writes ``DIR/results.parquet`` (one row per design: ``rsf.<joint>``, every
objective, ``pareto``), ``DIR/summary.json`` and figures. With ``--range LO HI`` the joints'
RSF ranges are explored by NSGA-II instead (``--values`` then seed its first population).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from .._atomic import atomic_write, check_writable
from .._validate import count, real

__all__ = ["add_arguments", "run", "load_study_robot"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``study`` sub-commands to a parser."""
    sub = parser.add_subparsers(dest="study_command", required=True)
    p = sub.add_parser("rsf", help="RSF distribution study: which RSF for which joint")
    p.add_argument("--robot", required=True,
                   help="arm3r, an example robot name (panda, ur3, ur5, ur10, xarm7, z1) or a "
                        "URDF file")
    p.add_argument("--transmissions", default=None,
                   help="TOML spec, pfva or direct, as in every command (default: the "
                        "robot's own); the joints not varied keep it, the varied ones get "
                        "a PFVA where it has none")
    p.add_argument("--tool-frame", default=None, help="end-effector frame of a URDF robot")
    p.add_argument("--task", required=True,
                   help="finishing (the 3R arm's Appendix D task), fourier (an exciting "
                        "trajectory for any robot) or a measurement-format file")
    p.add_argument("--samples", type=int, default=None,
                   help="samples of the task (fourier: default 5000)")
    p.add_argument("--duration", type=float, default=None,
                   help="fourier task duration [s] (default 20)")
    p.add_argument("--seed", type=int, default=0, help="fourier task / optimizer seed")
    p.add_argument("--values", type=float, nargs="+", default=None, metavar="V",
                   help="RSF values of the grid, for every varied joint")
    p.add_argument("--range", type=float, nargs=2, default=None, metavar=("LO", "HI"),
                   help="continuous RSF range for every varied joint: NSGA-II explores it")
    p.add_argument("--joints", nargs="+", default=None, metavar="J",
                   help="joints to vary (default: all); the others keep their spec")
    p.add_argument("--catalog", default="default",
                   help="actuator catalog: default, keep (the robot's own actuators, only "
                        "rsf changes) or a CSV/TOML table")
    p.add_argument("--extrapolate", action="store_true",
                   help="allow rsf and design torques outside the catalog's ranges")
    p.add_argument("--design-torque", type=float, nargs="+", default=None, metavar="T",
                   help="joint design torques [N m] (default: the URDF effort limits)")
    p.add_argument("--efficiency", default="dissertation",
                   choices=["dissertation", "power_flow", "lossless"],
                   help="efficiency placement (default: the dissertation's)")
    p.add_argument("--pareto", nargs="+", default=None, metavar="OBJ",
                   help="objectives of the Pareto front (default: fa_share peak_torque_fa "
                        "coupling_max efficiency_mean)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--scheduler", default=None,
                   help="Dask scheduler address (tcp://host:8786) or local:N for a "
                        "LocalCluster; default: a local process pool")
    p.add_argument("--workers", type=int, default=None,
                   help="processes of the local pool (default: the CPU count)")
    p.add_argument("--timeout", type=float, default=10.0,
                   help="seconds to wait for the Dask scheduler (default 10)")
    p.add_argument("--chunk-size", type=int, default=None, help="designs per chunk")
    p.add_argument("--resume", action="store_true",
                   help="continue the study already in --out (finished chunks are kept)")
    p.add_argument("--generations", type=int, default=60, help="NSGA-II generations")
    p.add_argument("--pop-size", type=int, default=40, help="NSGA-II population")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def load_study_robot(name: str, transmissions: str | None = None,
                     tool_frame: str | None = None):
    """The study's robot as every command reads ``--robot`` and ``--transmissions``
    (:func:`pfva_dyn.model.resolve_robot`); the study puts a PFVA on each joint it varies
    that has none (:func:`pfva_dyn.model.with_pfvas`)."""
    from ._options import robot_option

    return robot_option(name, transmissions, tool_frame=tool_frame)


def run(args: argparse.Namespace) -> int:
    """Run ``pfva study rsf``; returns the exit code."""
    from ..studies import DEFAULT_PARETO, DesignSpace, Study, optimize
    from ..studies.runner import check_output_folder

    t0 = time.perf_counter()
    for opt, v, check, kw in (   # numbers checked before any work
            ("--duration", args.duration, real, {"positive": True}),
            ("--timeout", args.timeout, real, {"positive": True}),
            ("--workers", args.workers, count, {}), ("--chunk-size", args.chunk_size, count, {}),
            ("--samples", args.samples, count, {"minimum": 2}),
            ("--generations", args.generations, count, {}),
            ("--pop-size", args.pop_size, count, {"minimum": 2}),
            ("--seed", args.seed, count, {"minimum": 0})):
        if v is not None:
            check("", opt, v, **kw)
    check_writable(args.out, what="--out", directory=True)
    if args.values is None and args.range is None:
        raise ValueError("give --values V [V ...] (a grid) or --range LO HI (continuous)")
    if args.duration is not None and args.task != "fourier":
        raise ValueError(f"--duration sets the length of a fourier task; --task {args.task!r} "
                         "has its own")
    if args.workers is not None and args.scheduler is not None:
        raise ValueError("--workers sizes the local process pool; with --scheduler the "
                         "cluster's workers run the chunks (local:N sets their number)")
    if args.range is not None:
        for opt, given in (("--resume", args.resume), ("--scheduler", args.scheduler),
                           ("--chunk-size", args.chunk_size), ("--workers", args.workers)):
            if given:
                raise ValueError(f"{opt} applies to grid studies (--values alone); the "
                                 "optimizer (--range) runs in this process")
    robot = load_study_robot(args.robot, args.transmissions, args.tool_frame)
    joints = args.joints or list(robot.joint_names)
    from ..model import with_pfvas

    robot = with_pfvas(robot, [j for j in joints if j in robot.joint_names])
    if args.range is not None:
        space = DesignSpace.ranges([tuple(args.range)], joints, robot_joints=robot.joint_names)
    else:
        space = DesignSpace.grid(args.values, joints, robot_joints=robot.joint_names)
    duration = 20.0 if args.duration is None else args.duration
    study = Study(robot, args.task, space, catalog=args.catalog, efficiency=args.efficiency,
                  samples=args.samples, duration=duration, seed=args.seed,
                  design_torque=args.design_torque, extrapolate=args.extrapolate,
                  pareto=tuple(args.pareto or DEFAULT_PARETO), chunk_size=args.chunk_size)

    if args.range is None:
        from ..studies.runner import MANIFEST

        if args.resume and not (Path(args.out) / MANIFEST).is_file():
            print(f"pfva study: warning: --resume: {str(args.out)!r} holds no study yet "
                  f"(no {MANIFEST}); starting a new one", file=sys.stderr)
        res = study.run(args.out, scheduler=args.scheduler, workers=args.workers,
                        resume=args.resume, progress=not args.no_progress,
                        timeout=args.timeout)
        out = res.out
    else:
        out = check_output_folder(args.out)
        init = None
        if args.values is not None:
            init = DesignSpace.grid(args.values, joints, robot_joints=robot.joint_names)
            study.space.validate(robot.joint_names)
            init = init.designs()
        res = optimize(study, pop_size=args.pop_size, generations=args.generations,
                             seed=args.seed, initial=init)
        res.summary["wall_s"] = time.perf_counter() - t0
        atomic_write(out / "results.parquet", lambda p: res.table.to_parquet(p, index=False))
        atomic_write(out / "summary.json", json.dumps(res.summary, indent=1))
    s = res.summary
    print(f"{s['designs']} designs of {robot.name} on {s['task']['name']} "
          f"({s['task']['samples']} samples), {len(s['pareto'])} on the Pareto front of "
          f"{', '.join(s['pareto_objectives'])}; {s['wall_s']:.2f} s")
    rsf_cols = [c for c in res.table.columns if c.startswith("rsf.")]
    for o in s["pareto_objectives"]:
        b = s["best"][o]
        print(f"  best {o}: {b['value']:.6g} at rsf = "
              + ", ".join(f"{k} {v:g}" for k, v in b["rsf"].items()))
    if not args.no_figures:
        from ..view.study_plots import write_study_figures

        for p in write_study_figures(study, res, out):
            print(f"wrote {p}")
    print(f"wrote {out / 'results.parquet'} ({len(res.table)} rows, {len(rsf_cols)} rsf "
          f"columns) and {out / 'summary.json'}")
    sys.stdout.flush()
    return 0
