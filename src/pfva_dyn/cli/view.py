"""``pfva view``: watch a robot move and share its load, in a browser (meshcat).

    pfva view --robot ROBOT [--transmissions SPEC]
              [--run FILE | --task finishing | --study DIR --design K]
              [--html OUT.html] [--port P] [--host H] [--open] [--speed S] [--start T]
              [--package-dir DIR ...] [--primitive]

``--robot`` is a URDF file, an example-robot-data name (``panda``, ``ur5``…) or ``arm3r``
(the default, except with ``--run``). Without ``--html`` the scene is served on
localhost (the URL is printed) until Ctrl-C; with ``--html`` a standalone page is written
and no server or browser is needed. A URDF's meshes are looked up next to it, in
example-robot-data and in every ``--package-dir`` (``package://NAME/...`` resolves to
``DIR/NAME/...``); a missing one is an error naming the mesh and its link, unless
``--primitive`` draws the links as cylinders instead.
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path
from typing import Any

__all__ = ["add_arguments", "run", "load_robot"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``view`` options to a parser."""
    parser.add_argument("--robot", default=None, metavar="ROBOT",
                        help="URDF file, example robot name (panda, ur5, ...) or arm3r "
                             "(default arm3r; --run needs it)")
    parser.add_argument("--transmissions", default=None, metavar="SPEC",
                        help="transmission spec (TOML), pfva (a PFVA on every joint) or "
                             "direct (joint-side direct drives); default: the robot's own "
                             "(a URDF's <transmission> elements and direct drive elsewhere, "
                             "design case 3 for arm3r), as in every command")
    src = parser.add_mutually_exclusive_group()
    src.add_argument("--run", default=None, metavar="FILE",
                     help="measured or simulated run (CSV/Parquet in the measurement format)")
    src.add_argument("--task", default=None, choices=["finishing"],
                     help="play a task (the Appendix D finishing task of the 3R arm)")
    src.add_argument("--study", default=None, metavar="DIR",
                     help="design-study folder (results.parquet)")
    parser.add_argument("--design", type=int, default=None, metavar="K",
                        help="design K of --study (its design/id column, else row K from 0)")
    parser.add_argument("--html", default=None, metavar="OUT.html",
                        help="write a standalone HTML page instead of serving")
    parser.add_argument("--port", type=int, default=None, metavar="P",
                        help="web port (default: the first free one from 7000)")
    parser.add_argument("--host", default="127.0.0.1", metavar="H", help="interface to serve on")
    parser.add_argument("--open", action="store_true", help="open the page in a browser")
    parser.add_argument("--speed", type=float, default=1.0, metavar="S",
                        help="animation time scale (1 = real time, 5 = five times faster)")
    parser.add_argument("--start", type=float, default=None, metavar="T",
                        help="--html: open paused at this animation time [s]")
    parser.add_argument("--package-dir", action="append", default=[], metavar="DIR",
                        help="folder holding the URDF's mesh packages (package://NAME/... "
                             "is DIR/NAME/...); repeatable")
    parser.add_argument("--primitive", action="store_true",
                        help="draw links as cylinders instead of the URDF's meshes")
    parser.add_argument("--lock", action="append", default=[], metavar="J[=VALUE]",
                        help="hold joint J of a URDF robot at VALUE [rad or m] (default "
                             "neutral); with --run, joints the run has no angle for are held "
                             "at neutral; repeatable")


def load_robot(name: str | None, transmissions: str | None = None, *,
               package_dirs: Any = (), locked: Any = None) -> Any:
    """The robot of ``--robot`` (default ``arm3r``) and ``--transmissions``, as every command
    reads them (:func:`pfva_dyn.model.resolve_robot`).

    ``package_dirs`` are where a URDF's ``package://`` meshes are looked up (the meshes are
    checked when the robot is drawn, see :func:`run`); ``locked`` maps joints of a URDF to
    the value they are held at (None: neutral)."""
    from ._options import robot_option

    return robot_option("arm3r" if name is None else name, transmissions,
                        package_dirs=package_dirs, locked=locked)


def _check_meshes(robot: Any) -> None:
    """Every mesh the URDF draws must be found; else one error naming the mesh, its link and
    the two ways out."""
    try:
        robot.check_meshes()
    except FileNotFoundError as e:
        raise FileNotFoundError(f"{e}; give the folder holding its package with --package-dir "
                                "DIR, or draw cylinders with --primitive") from None


def _has_angle(meas: Any, joint: str) -> bool:
    return meas.has(f"{joint}.q") or any(meas.has(f"{joint}.{r}.q")
                                         for r in ("va", "fa", "motor"))


def _source(args: argparse.Namespace, robot: Any, meas: Any = None) -> tuple[Any, Any]:
    from ..studies import run_finishing_task

    if args.design is not None and args.study is None:
        raise ValueError("--design K needs --study DIR")
    if args.run:
        from ..measure import read_measurement

        return robot, meas if meas is not None else read_measurement(args.run)
    if args.task == "finishing":
        if robot.n != 3 or "tool" not in [f.name for f in robot.model.frames]:
            raise ValueError(f"--task finishing is the planar 3R arm's (3 joints and a 'tool' "
                             f"frame); --robot {args.robot} has {robot.n} joints: give "
                             "--robot arm3r, or play a run of this robot with --run FILE")
        return robot, run_finishing_task(robot)
    if args.study:
        from ..view.study import design_robot, design_task

        if args.design is None:
            raise ValueError("--study DIR needs --design K (a row of DIR/results.parquet)")
        design = design_robot(args.study, args.design, robot)
        if design_task(args.study) != "finishing":
            from ..view.study import design_task_playback

            return design, design_task_playback(args.study, design, robot)
        return design, run_finishing_task(design)
    return robot, None


def _serve(scene_kwargs: dict[str, Any], robot: Any, source: Any, args: argparse.Namespace
           ) -> int:
    from ..view.html import import_meshcat, live_page
    from ..view.overlays import LEGEND_CSS
    from ..view.scene import SceneRecorder
    from ..view.server import PortInUseError, SceneServer
    from ..view.viewer import build_scene

    meshcat = import_meshcat()
    rec = SceneRecorder()
    try:
        server = SceneServer(rec, host=args.host, port=args.port)
    except PortInUseError as e:
        print(f"pfva view: error: {e.strerror}", file=sys.stderr)
        return 2
    try:
        scene = build_scene(meshcat.Visualizer(window=rec), robot, source, **scene_kwargs)
        server.page = live_page(title=scene.playback.label or "pfva-dyn",
                                overlay=scene.legend, style=LEGEND_CSS)
        print(f"pfva view: meshcat viewer at {server.url} (Ctrl-C to stop)", flush=True)
        if args.open:
            import webbrowser

            webbrowser.open(server.url, new=2)
        server.serve_forever()
    except KeyboardInterrupt:
        print("pfva view: stopped", file=sys.stderr, flush=True)
    finally:
        server.close()
    return 0


def _check_view_options(args: argparse.Namespace) -> None:
    """``--html`` writable, ``--start`` and ``--speed`` numbers in range (the end of the run
    is checked once it is known, by :func:`~pfva_dyn.view.export_html`)."""
    from .._atomic import check_writable
    from .._validate import real

    if args.html:
        check_writable(args.html, what="--html")
    if args.study and not (Path(args.study) / "results.parquet").is_file():
        raise FileNotFoundError(f"--study {args.study!r}: no results.parquet there; expected a "
                                "folder written by `pfva study rsf`")
    if args.start is not None:
        if not args.html:
            raise ValueError("--start applies to --html pages; in the live viewer use the "
                             "Animations panel's time slider")
        real("", "--start", args.start, nonneg=True)
    real("", "--speed", args.speed, positive=True)


def run(args: argparse.Namespace) -> int:
    """Serve or export the scene; returns the exit code."""
    def stop(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    # Ctrl-C and SIGTERM end the command cleanly, even when started with SIGINT ignored
    # (a background job of a non-interactive shell)
    old = signal.signal(signal.SIGTERM, stop)
    old_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        if args.run and args.robot is None:
            raise ValueError("--run FILE needs the robot that made it: --robot ROBOT")
        _check_view_options(args)   # before any work
        for d in args.package_dir:
            if not Path(d).is_dir():
                raise FileNotFoundError(f"--package-dir {d}: not a folder")
        from ._options import lock_options

        locks = lock_options(getattr(args, "lock", []))
        robot = load_robot(args.robot, args.transmissions, package_dirs=args.package_dir,
                           locked=locks)
        meas = None
        if args.run:
            from ..measure import read_measurement

            meas = read_measurement(args.run)
            idle = [j for j in robot.joint_names if not _has_angle(meas, j)]
            if len(idle) == robot.n:
                raise ValueError(f"--run {args.run}: no angle of any joint of {robot.name} "
                                 f"({', '.join(robot.joint_names[:8])}); its columns are "
                                 f"{meas.names[:8]}; expected J.q (or J.va.q and J.fa.q) "
                                 "columns of the robot's joints: is it a run of another robot?")
            if idle and robot.urdf_path is not None and args.robot is not None and \
                    Path(args.robot).is_file():   # a one-arm run of a two-arm robot ...
                robot = load_robot(args.robot, args.transmissions,
                                   package_dirs=args.package_dir,
                                   locked={**dict.fromkeys(idle), **locks})
                shown = ", ".join(idle[:12]) + (f" and {len(idle) - 12} more"
                                                if len(idle) > 12 else "")
                print(f"held {len(idle)} joint(s) the run has no angle for at neutral "
                      f"(--lock J=VALUE for another value): {shown}")
        if not args.primitive:
            _check_meshes(robot)
        robot, source = _source(args, robot, meas)
        kwargs: dict[str, Any] = {"speed": args.speed}
        if args.primitive:
            kwargs["primitive"] = True
        if args.html:
            from ..view.viewer import export_html

            out = export_html(robot, source, args.html, start=args.start, **kwargs)
            print(f"wrote {out}")
            return 0
        return _serve(kwargs, robot, source, args)
    except KeyboardInterrupt:
        print("pfva view: interrupted", file=sys.stderr, flush=True)
        return 130
    finally:
        signal.signal(signal.SIGTERM, old)
        signal.signal(signal.SIGINT, old_int)
