"""Checks of user input shared by every stage: one message form for a bad value.

Every refusal names the owner (a joint, a file, an option), the field, the value given and
what was expected: ``"joint 'j1' (PFVA): rsf = nan; expected a finite real number"``. The
private module below the stages (it imports nothing from pfva_dyn).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["real", "count", "is_real", "read_text"]


def is_real(v: Any) -> bool:
    """``v`` is a finite real number (not a bool, not None, not a string)."""
    return (not isinstance(v, bool) and isinstance(v, (int, float, np.integer, np.floating))
            and math.isfinite(float(v)))


def _where(owner: str, name: str) -> str:
    return f"{owner}: {name}" if owner else name


def real(owner: str, name: str, v: Any, *, positive: bool = False, nonneg: bool = False,
         low: float | None = None, high: float | None = None,
         error: type[Exception] = ValueError) -> float:
    """``v`` as a float, refused unless it is a finite real number (and in range).

    Parameters
    ----------
    owner, name : str
        Named in the error: ``"<owner>: <name> = <v>; expected ..."`` (``owner`` may be "").
    v : number
        The value.
    positive, nonneg : bool
        Require ``v > 0`` / ``v >= 0``.
    low, high : float, optional
        Require ``low < v <= high`` (either bound alone as well).
    error : exception class
        Raised (a subclass of ValueError: a stage's own error type).

    Returns
    -------
    float
    """
    where = _where(owner, name)
    if isinstance(v, np.ndarray) and v.ndim == 0:
        v = v.item()   # a 0-d array is a number
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise error(f"{where} = {v!r}; expected a real number")
    x = float(v)
    if not math.isfinite(x):
        raise error(f"{where} = {v!r}; expected a finite real number")
    if positive and x <= 0:
        raise error(f"{where} = {v!r}; expected > 0")
    if nonneg and x < 0:
        raise error(f"{where} = {v!r}; expected >= 0")
    if (low is not None and x <= low) or (high is not None and x > high):
        lo = "(-inf" if low is None else f"({low:g}"
        hi = "inf)" if high is None else f"{high:g}]"
        raise error(f"{where} = {v!r}; expected a value in {lo}, {hi}")
    return x


def count(owner: str, name: str, v: Any, *, minimum: int = 1,
          error: type[Exception] = ValueError) -> int:
    """``v`` as an int, refused unless it is a whole number ``>= minimum``."""
    where = _where(owner, name)
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
        if isinstance(v, (float, np.floating)) and math.isfinite(v) and float(v).is_integer():
            v = int(v)
        else:
            raise error(f"{where} = {v!r}; expected a whole number >= {minimum}")
    if v < minimum:
        raise error(f"{where} = {v!r}; expected a whole number >= {minimum}")
    return int(v)


def read_text(path: Any, what: str = "file", *, allow_empty: bool = False) -> str:
    """The text of ``path``, refused (``ValueError`` naming ``what`` and the file) when it is
    not UTF-8 text (a binary file) or, unless ``allow_empty``, empty.

    Raises
    ------
    FileNotFoundError
        Naming ``what`` and the path, if it is not a file.
    ValueError
        For binary or empty content.
    """
    from pathlib import Path

    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{what} {str(p)!r} not found"
                                + (" (it is a folder)" if p.is_dir() else ""))
    data = p.read_bytes()
    if b"\x00" in data[:8192]:
        raise ValueError(f"{what} {str(p)!r} is a binary file, not text")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise ValueError(f"{what} {str(p)!r} is not UTF-8 text (byte {e.start}: "
                         f"{data[e.start:e.start + 1]!r}); is it a binary file?") from None
    if not allow_empty and not text.strip():
        raise ValueError(f"{what} {str(p)!r} is empty")
    return text
