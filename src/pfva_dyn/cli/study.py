"""``pfva study``: RSF distribution studies (grid, or continuous ranges by NSGA-II), and
what a designer does next with one design.

Usage::

    pfva study rsf --robot ROBOT [--transmissions SPEC] --task {finishing,fourier,FILE}
                   [--samples N] --values V [V ...] [--joints J ...] [--catalog FILE]
                   [--max OBJ=V ...] [--min OBJ=V ...] [--design K ...]
                   --out DIR [--scheduler ADDRESS] [--resume]
    pfva study export DIR --design K --out design.toml [--robot ROBOT]
    pfva study figures DIR [--design K ...] [--robot ROBOT]

``--robot`` is ``arm3r`` (the Appendix D arm), an example robot name (``panda``, ``ur5``) or
a URDF file. Writes ``DIR/results.parquet`` (one row per design: ``rsf.<joint>``, every
objective, ``feasible``, ``pareto``), ``DIR/summary.json`` and figures. With ``--range LO HI``
the joints' RSF ranges are explored by NSGA-II instead (``--values`` then seed its first
population; every evaluated design is kept in the table). ``export`` writes design K's
transmission spec (TOML) for ``load_urdf``, ``pfva diagnose --transmissions`` and
simulation; ``figures`` redraws a folder's figures, with the VA/FA torques of designs K.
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
    p.set_defaults(study_run=run_rsf)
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
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the fourier task and of NSGA-II (default 0; the same seed, the "
                        "same table)")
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
    p.add_argument("--max", action="extend", nargs="+", default=[], metavar="OBJ=V",
                   help="upper limit on an objective column (per joint too: "
                        "peak_torque_fa.J=30); V = rated bounds peak input torques by the "
                        "catalog's rated torque (peak_torque_fa=rated, peak_torque=rated)")
    p.add_argument("--min", action="extend", nargs="+", default=[], metavar="OBJ=V",
                   help="lower limit on an objective column (e.g. efficiency_roundtrip=0.9)")
    p.add_argument("--design", type=int, nargs="+", default=[], metavar="K",
                   help="also draw the VA/FA torques of these designs (torques_design-K.png)")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")

    e = sub.add_parser("export", help="write one design's transmission spec (TOML)")
    e.set_defaults(study_run=run_export)
    e.add_argument("folder", metavar="DIR", help="a pfva study rsf folder")
    e.add_argument("--design", type=int, required=True, metavar="K", help="design number")
    e.add_argument("--out", required=True, help="TOML file to write (e.g. design.toml)")
    _folder_robot_options(e)

    f = sub.add_parser("figures", help="redraw a study's figures; VA/FA torques of designs K")
    f.set_defaults(study_run=run_figures)
    f.add_argument("folder", metavar="DIR", help="a pfva study rsf folder")
    f.add_argument("--design", type=int, nargs="+", default=[], metavar="K",
                   help="designs whose VA/FA torques to draw (torques_design-K.png)")
    _folder_robot_options(f)


def _folder_robot_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", default=None,
                   help="the study's robot (default: the one summary.json records)")
    p.add_argument("--transmissions", default=None,
                   help="the study's --transmissions (default: as recorded)")
    p.add_argument("--tool-frame", default=None, help="the study's --tool-frame")


def load_study_robot(name: str, transmissions: str | None = None,
                     tool_frame: str | None = None):
    """The study's robot as every command reads ``--robot`` and ``--transmissions``
    (:func:`pfva_dyn.model.resolve_robot`); the study puts a PFVA on each joint it varies
    that has none (:func:`pfva_dyn.model.with_pfvas`)."""
    from ._options import robot_option

    return robot_option(name, transmissions, tool_frame=tool_frame)


def run(args: argparse.Namespace) -> int:
    """Run a ``pfva study`` sub-command; returns the exit code."""
    return args.study_run(args)


def _folder_robot(args: argparse.Namespace):
    """The robot a study folder was made with (``--robot`` overrides the record)."""
    folder = Path(args.folder)
    p = folder / "summary.json"
    if not p.is_file():
        raise FileNotFoundError(f"{str(p)!r} not found; expected a folder written by pfva "
                                "study rsf")
    src = json.loads(p.read_text()).get("source") or {}
    name = args.robot or src.get("robot")
    if name is None:
        raise ValueError(f"{str(p)!r} does not record the study's robot; give --robot ROBOT "
                         "(and --transmissions SPEC if the study had one)")
    return load_study_robot(name, args.transmissions or (None if args.robot else
                                                         src.get("transmissions")),
                            args.tool_frame or (None if args.robot else src.get("tool_frame")))


def _design_line(k: int, rsf: dict[str, float]) -> str:
    from ..studies import design_label

    return f"{design_label(k, rsf)}: " + ", ".join(f"{j} {v:g}" for j, v in rsf.items())


def run_export(args: argparse.Namespace) -> int:
    """``pfva study export DIR --design K --out design.toml``."""
    from .._atomic import check_writable
    from ..model.spec import dumps_toml, transmission_to_dict
    from ..studies import design_rsf_of, load_design

    check_writable(args.out, what="--out")
    robot = _folder_robot(args)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    rsf = design_rsf_of(args.folder, args.design)
    design = load_design(args.folder, args.design, robot)
    head = (f"# {_design_line(args.design, rsf)}\n# of the study in {args.folder} "
            f"({robot.name}); use with: load_urdf(URDF, this file), pfva diagnose "
            "--transmissions this file\n")
    atomic_write(args.out, head + dumps_toml(transmission_to_dict(design.transmission)))
    print(f"wrote {args.out}: {_design_line(args.design, rsf)}")
    if robot.urdf_path is not None:
        print(f"  its robot: {robot.urdf_path} (pfva diagnose --robot {robot.urdf_path} "
              f"--transmissions {args.out})")
    return 0


def run_figures(args: argparse.Namespace) -> int:
    """``pfva study figures DIR [--design K ...]``."""
    from ..studies import load_result, study_from_folder
    from ..view.study_plots import write_study_figures

    robot = _folder_robot(args)
    study = study_from_folder(args.folder, robot)
    res = load_result(args.folder)
    for p in write_study_figures(study, res, Path(args.folder), chosen=args.design):
        print(f"wrote {p}")
    return 0


def run_rsf(args: argparse.Namespace) -> int:
    """Run ``pfva study rsf``; returns the exit code."""
    from ..studies import DEFAULT_PARETO, DesignSpace, Study, optimize, parse_constraints
    from ..studies.runner import check_output_folder

    startup = _startup_s()
    t0 = time.perf_counter() - startup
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
                  pareto=tuple(args.pareto or DEFAULT_PARETO), chunk_size=args.chunk_size,
                  constraints=parse_constraints(max=args.max, min=args.min))
    source = {"robot": args.robot, "transmissions": args.transmissions,
              "tool_frame": args.tool_frame}

    n = space.size if space.is_grid else args.pop_size * args.generations
    bad = [k for k in args.design if not 0 <= k < n]
    if bad:
        raise ValueError(f"--design {bad[0]}: the study will have designs 0..{n - 1}")
    t_setup = time.perf_counter() - t0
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
                       seed=args.seed, initial=init, progress=not args.no_progress)
        atomic_write(out / "results.parquet", lambda p: res.table.to_parquet(p, index=False))
    s = res.summary
    s["source"] = source
    s["phases"] = {"startup": startup, "setup": t_setup - startup,
                   **s.get("phases", {"optimize": s["wall_s"]})}
    feas = (f", {s['feasible']} feasible under {', '.join(s['constraints'])}"
            if s["constraints"] else "")
    print(f"{s['designs']} designs of {robot.name} on {s['task']['name']} "
          f"({s['task']['samples']} samples){feas}, {len(s['pareto'])} on the Pareto front "
          f"of {', '.join(s['pareto_objectives'])}")
    if s["binding"]:
        print("  binding constraint (designs): " + ", ".join(f"{k} ({v})" for k, v in
                                                          s["binding"].items()))
    for o in s["pareto_objectives"]:
        b = s["best"].get(o)
        if b is None:
            print(f"  best {o}: no feasible design")
            continue
        print(f"  best {o}: {b['value']:.6g} at {_design_line(b['design'], b['rsf'])}")
    t = time.perf_counter()
    if not args.no_figures:
        from ..view.study_plots import write_study_figures

        for p in write_study_figures(study, res, out, chosen=args.design,
                                     progress=not args.no_progress):
            print(f"wrote {p}")
    s.setdefault("phases", {})["figures"] = time.perf_counter() - t
    s["wall_s"] = time.perf_counter() - t0
    atomic_write(out / "summary.json", json.dumps(s, indent=1))
    print(f"wrote {out / 'results.parquet'} ({s['designs']} rows) and "
          f"{out / 'summary.json'}; {s['wall_s']:.2f} s in all ("
          + ", ".join(f"{k} {v:.2f}" for k, v in s["phases"].items()) + ")")
    sys.stdout.flush()
    return 0


def _startup_s() -> float:
    """Seconds this process ran before the command (the interpreter and the imports), when
    it is the ``pfva`` command itself (Linux ``/proc``); else 0 (``main()`` called from
    Python)."""
    import os

    if Path(sys.argv[0]).name not in ("pfva", "__main__.py"):
        return 0.0
    try:
        stat = Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()
        up = float(Path("/proc/uptime").read_text().split()[0])
        return max(0.0, up - int(stat[19]) / os.sysconf("SC_CLK_TCK"))
    except (OSError, ValueError, IndexError):
        return 0.0
