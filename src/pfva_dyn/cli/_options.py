"""Options shared by several commands (private to the command line)."""

from __future__ import annotations

import math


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
