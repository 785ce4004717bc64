"""Command line: ``pfva demo``, ``pfva diagnose``, ``pfva bench``, ``pfva spec``, ``pfva view``.

One module per command, each with ``add_arguments(parser)`` and ``run(args) -> int``.
Nothing in pfva_dyn imports this stage.
"""

from __future__ import annotations

import argparse
import importlib
import re
import sys
from collections.abc import Sequence

__all__ = ["main"]

# (name, module, help); a command's module is imported only when that command runs (or a
# parser of every command is asked for), so that ``pfva --version`` and ``pfva CMD --help``
# import only what they need
COMMANDS = (
    ("demo", "demo", "the 3R design demo: Appendix D design cases on the finishing task"),
    ("diagnose", "diagnose", "compare the model with a measured run, rank the missing effects, "
                             "run the ladder"),
    ("bench", "bench", "benchmarks of the core against bare Pinocchio, dense and MuJoCo"),
    ("spec", "spec", "read a robot's transmission spec and convert it"),
    ("view", "view", "watch a robot move and share its load in a browser (meshcat)"),
    ("study", "study", "RSF distribution studies: grids, Pareto fronts, NSGA-II, Dask"),
)


def _version() -> str:
    import importlib.metadata

    try:
        return importlib.metadata.version("pfva-dyn")
    except importlib.metadata.PackageNotFoundError:   # a source tree that is not installed
        return "unknown (not installed)"


_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|nan)$", re.I)


def _numbers_are_not_options(parser: argparse.ArgumentParser) -> None:
    """Let ``-9.81e0`` and ``-1e-3`` be values (``--gravity 0 -9.81e0 0``): argparse takes
    only ``-9.81`` and ``-1`` for negative numbers, anything else starting with ``-`` for an
    option (no option of pfva looks like a number)."""
    parser._negative_number_matcher = _NEGATIVE_NUMBER   # argparse's own hook
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                _numbers_are_not_options(sub)


def _parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The parser of ``pfva``: of every command, or, given the command line ``argv``, with
    the arguments of only the command it names (the others listed, by name and help)."""
    wanted = None
    if argv is not None:
        wanted = next((a for a in argv if not a.startswith("-")), "")
    p = argparse.ArgumentParser(prog="pfva", description="Dynamics of PFVA-driven robot arms")
    p.add_argument("--version", action="version", version=f"pfva-dyn {_version()}")
    sub = p.add_subparsers(dest="command", required=True)
    for name, module_name, help_ in COMMANDS:
        s = sub.add_parser(name, help=help_)
        if wanted is None or name == wanted:
            module = importlib.import_module(f".{module_name}", __name__)
            _numbers_are_not_options(s)
            module.add_arguments(s)
            s.set_defaults(func=module.run)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``pfva`` command."""
    argv = sys.argv[1:] if argv is None else list(argv)
    args = _parser(argv).parse_args(argv)
    import warnings

    shown: set[str] = set()

    def one_line(message, category, filename, lineno, file=None, line=None) -> None:
        # a user of the command sees what happened, once, not a source line of pfva-dyn
        text = " ".join(str(message).split())
        if text not in shown:
            shown.add(text)
            print(f"pfva {args.command}: warning: {text}",
                  file=sys.stderr if file is None else file)

    try:
        with warnings.catch_warnings():
            warnings.showwarning = one_line
            return int(args.func(args) or 0)
    except (OSError, ValueError, KeyError) as e:   # a full disk, a read-only folder too
        msg = e.args[0] if isinstance(e, KeyError) and len(e.args) == 1 else e  # no repr quotes
        print(f"pfva {args.command}: error: {msg}", file=sys.stderr)
        return 2
    except ImportError as e:
        if "pip install" not in str(e):      # only a missing optional dependency we name
            raise
        print(f"pfva {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"pfva {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
