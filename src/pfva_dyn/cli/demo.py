"""``pfva demo``: the 3R design demo (the Appendix D design cases on the finishing task)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..measure import atomic_write, check_writable
from ..studies import design_cases_study, format_summary
from ..view import write_plots

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``demo`` options to a parser."""
    parser.add_argument("--out", default="out/demo", help="folder for plots and summary.json")
    parser.add_argument("--cases", type=int, nargs="+", default=[1, 2, 3], choices=[1, 2, 3])
    parser.add_argument("--no-plots", action="store_true")


def run(args: argparse.Namespace) -> int:
    """Run the three design cases, print the comparison, write plots and ``summary.json``."""
    check_writable(args.out, what="--out", directory=True)   # before any work
    cases = design_cases_study(tuple(args.cases))
    print(format_summary(cases))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if not args.no_plots:
        for p in write_plots(cases, out):
            print(f"wrote {p}")
    js = out / "summary.json"
    atomic_write(js, json.dumps([c.as_dict() for c in cases], indent=2))
    print(f"wrote {js}")
    return 0
