"""Command line: ``pfva demo``, ``pfva diagnose``, ``pfva bench``, ``pfva spec``."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

__all__ = ["main"]


def _demo(args: argparse.Namespace) -> int:
    from .studies import design_cases_study, format_summary, write_plots

    cases = design_cases_study(tuple(args.cases))
    print(format_summary(cases))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if not args.no_plots:
        for p in write_plots(cases, out):
            print(f"wrote {p}")
    js = out / "summary.json"
    js.write_text(json.dumps([c.as_dict() for c in cases], indent=2))
    print(f"wrote {js}")
    return 0


def _spec(args: argparse.Namespace) -> int:
    """Convert a transmission spec between TOML and URDF <transmission> form."""
    from .robot import load_urdf
    from .spec import urdf_with_transmissions, write_toml

    rob = load_urdf(args.urdf, args.transmissions, check_meshes=False)
    if args.to_toml:
        write_toml(args.to_toml, rob.transmission, list(rob.effects))
        print(f"wrote {args.to_toml}")
    if args.to_urdf:
        text = urdf_with_transmissions(Path(args.urdf).read_text(), rob.transmission)
        Path(args.to_urdf).write_text(text)
        print(f"wrote {args.to_urdf}")
    if not (args.to_toml or args.to_urdf):
        print(rob)
    return 0


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="pfva", description="Dynamics of PFVA-driven robot arms")
    sub = p.add_subparsers(dest="command", required=True)
    d = sub.add_parser("demo", help="the 3R design demo: Appendix D design cases on the "
                                    "finishing task")
    d.add_argument("--out", default="out/demo", help="folder for plots and summary.json")
    d.add_argument("--cases", type=int, nargs="+", default=[1, 2, 3], choices=[1, 2, 3])
    d.add_argument("--no-plots", action="store_true")
    d.set_defaults(func=_demo)
    s = sub.add_parser("spec", help="read a robot's transmission spec and convert it")
    s.add_argument("--urdf", required=True)
    s.add_argument("--transmissions", default=None, help="TOML spec (default: the URDF's own)")
    s.add_argument("--to-toml", default=None)
    s.add_argument("--to-urdf", default=None)
    s.set_defaults(func=_spec)
    try:
        from . import cli_diagnose
    except ImportError:  # pragma: no cover - optional module missing
        cli_diagnose = None
    if cli_diagnose is not None:
        g = sub.add_parser("diagnose", help="compare the model with a measured run, rank the "
                                            "missing effects, run the ladder")
        cli_diagnose.add_arguments(g)
        g.set_defaults(func=cli_diagnose.run)
    try:
        from . import benchmark
    except ImportError:  # pragma: no cover
        benchmark = None
    if benchmark is not None:
        b = sub.add_parser("bench", help="benchmarks of the core against bare Pinocchio")
        benchmark.add_arguments(b)
        b.set_defaults(func=benchmark.run)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``pfva`` command."""
    args = _parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (FileNotFoundError, ValueError, KeyError) as e:
        print(f"pfva {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
