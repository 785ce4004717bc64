"""``pfva spec``: read a robot's transmission spec and convert it (TOML ⇄ URDF).

``--urdf FILE`` reads a URDF (its ``<transmission>`` elements, or ``--transmissions``);
``--robot NAME`` reads a robot as every command does (:func:`pfva_dyn.model.resolve_robot`),
e.g. ``pfva spec --robot panda --to-toml panda.toml`` writes the spec ``--robot panda``
means, to edit and give back as ``--transmissions panda.toml``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..measure import atomic_write, check_writable
from ..model import Gear, InputSpec, TransmissionError, default_pfva, load_urdf
from ..model.spec import urdf_with_transmissions, write_toml

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``spec`` options to a parser."""
    which = parser.add_mutually_exclusive_group(required=True)
    which.add_argument("--urdf", default=None, help="URDF file")
    which.add_argument("--robot", default=None, metavar="ROBOT",
                       help="robot name (panda, ur5, ..., arm3r) or URDF file, read as every "
                            "command reads --robot")
    parser.add_argument("--transmissions", default=None,
                        help="TOML spec (default: the URDF's own); with --robot also pfva or "
                             "direct, as in every command")
    parser.add_argument("--default", choices=("direct", "pfva"), default=None,
                        help="spec of the joints the URDF/TOML gives none: direct (joint-side "
                             "direct drive, as pfva diagnose) or pfva (the default PFVA)")
    parser.add_argument("--to-toml", default=None)
    parser.add_argument("--to-urdf", default=None)


def run(args: argparse.Namespace) -> int:
    """Convert a transmission spec between TOML and URDF <transmission> form."""
    for opt, path in (("--to-toml", args.to_toml), ("--to-urdf", args.to_urdf)):
        if path:
            check_writable(path, what=opt)   # before any work
    default = {None: None, "direct": Gear(1.0, InputSpec(inertia=0.0)),
               "pfva": default_pfva()}[getattr(args, "default", None)]
    if getattr(args, "robot", None) is not None:
        if default is not None:
            raise ValueError("--default applies to --urdf; --robot gives every joint a spec "
                             "(--transmissions pfva or direct for another one)")
        from ._options import robot_option

        rob = robot_option(args.robot, args.transmissions)
    else:
        try:
            rob = load_urdf(args.urdf, args.transmissions, check_meshes=False,
                            default=default)
        except TransmissionError as e:
            if "no transmission for joint" not in str(e):
                raise
            raise TransmissionError(f"{e}; on the command line: --default direct (joint-side "
                                    "direct drive) or --default pfva") from None
    for path in (args.to_toml, args.to_urdf):   # their folders made, as every command does
        if path:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
    if args.to_toml:   # atomic, through a unique temporary name (concurrent writers)
        atomic_write(args.to_toml, lambda tmp: write_toml(tmp, rob.transmission,
                                                          list(rob.effects)))
        print(f"wrote {args.to_toml}")
    if args.to_urdf:
        text = urdf_with_transmissions(Path(rob.urdf_path).read_text(), rob.transmission)
        atomic_write(args.to_urdf, text)
        print(f"wrote {args.to_urdf}")
    if not (args.to_toml or args.to_urdf):
        print(rob)
    return 0
