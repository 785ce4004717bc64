"""Options shared by several commands (private to the command line)."""

from __future__ import annotations

import math
from argparse import ArgumentTypeError
from typing import Any


def lock_options(specs: list[str]) -> dict[str, float | None]:
    """``--lock J[=VALUE]`` options as joint → value [rad or m] (None: the command's default).

    Raises
    ------
    ValueError
        Naming the option, for an empty joint name or a VALUE that is not a finite number.
    """
    out: dict[str, float | None] = {}
    for spec in specs:
        name, eq, val = spec.partition("=")
        if not name.strip():
            raise ValueError(f"--lock {spec!r}: expected J or J=VALUE")
        v = None
        if eq:
            try:
                v = float(val)
            except ValueError:
                raise ValueError(f"--lock {spec!r}: VALUE {val!r} is not a number [rad or m]"
                                 ) from None
            if not math.isfinite(v):
                raise ValueError(f"--lock {spec!r}: VALUE must be finite")
        out[name.strip()] = v
    return out


def add_spill_arguments(parser: Any) -> None:
    """``--spill WHEN`` and ``--scratch DIR`` (:func:`pfva_dyn.diagnose.prepare`'s ``spill``
    and ``scratch``)."""
    parser.add_argument("--spill", choices=("auto", "always", "never"), default="auto",
                        help="keep a run's full-rate states and torques in files, read back "
                        "window by window (the same numbers): auto (default) when they take "
                        "more than 1 GB (about 40 min of an all-PFVA Panda at 1 kHz)")
    parser.add_argument("--scratch", default=None, metavar="DIR",
                        help="the folder of those files, on a disk (default: $PFVA_SCRATCH, "
                        "else the system's temporary folder; on the workers with --scheduler)")


def spill_options(args: Any) -> tuple[bool | None, str | None]:
    """(``spill``, ``scratch``) of ``--spill`` and ``--scratch`` (defaults when absent).

    Raises
    ------
    ValueError
        Naming ``--scratch`` when its folder does not exist.
    OSError
        Naming ``--scratch`` when its folder cannot be written (read-only, full).
    """
    from pathlib import Path

    scratch = getattr(args, "scratch", None)
    when = getattr(args, "spill", "auto")
    if scratch is not None:
        if not Path(scratch).is_dir():
            raise ValueError(f"--scratch {scratch!r}: no such folder (expected an existing "
                             "folder on a disk for a long run's full-rate arrays)")
        if when != "never":   # a read-only or full disk: said before any work
            from .._atomic import check_writable

            check_writable(scratch, what="--scratch", directory=True)
    from ..diagnose.long import SPILL_WORDS

    return SPILL_WORDS[when], scratch


def robot_option(name: str, transmissions: str | None = None, **kw: Any) -> Any:
    """The robot of ``--robot NAME [--transmissions SPEC]``: one meaning in every command
    (:func:`pfva_dyn.model.resolve_robot`), its errors in the options' words."""
    from ..model import resolve_robot

    try:
        return resolve_robot(name, transmissions, **kw)
    except (ValueError, FileNotFoundError) as e:
        msg = (str(e).replace(f"robot {str(name)!r}", f"--robot {name}", 1)
               .replace(f"transmissions {str(transmissions)!r}", f"--transmissions "
                        f"{transmissions}", 1)
               .replace("locking joints applies", "--lock applies", 1)
               .replace("give its URDF file to lock", "give its URDF file as --robot to lock",
                        1))
        raise type(e)(msg) from None


def _auto_or(text: str, what: str, example: str, ok: Any, bound: str) -> str | float:
    """``auto`` or a number that ``ok`` accepts (its message: ``bound``)."""
    if text == "auto":
        return text
    try:
        x = float(text)
    except ValueError:
        raise ArgumentTypeError(f"{text!r}: expected auto or {what} (e.g. {example}; "
                                "0: none)") from None
    if not (math.isfinite(x) and ok(x)):
        raise ArgumentTypeError(f"{text!r}: expected {bound}")
    return x


def delay_option(text: str) -> str | float:
    """``--torque-delay``: ``auto`` or a finite number of seconds of at most 1."""
    return _auto_or(text, "a delay in seconds", "0.005", lambda d: abs(d) <= 1.0,
                    "a finite delay of at most 1 s")


def lowpass_option(text: str) -> str | float:
    """``--torque-lowpass``: ``auto`` or a corner in Hz (0: none)."""
    return _auto_or(text, "a corner in Hz", "2", lambda f: f >= 0.0,
                    "a finite corner >= 0 Hz (0: none)")


def presliding_option(text: str) -> str | float:
    """``--presliding``: ``auto`` or a displacement in radians (0: none)."""
    return _auto_or(text, "a displacement in radians", "0.002", lambda x: x >= 0.0,
                    "a finite displacement >= 0 rad (0: none)")
