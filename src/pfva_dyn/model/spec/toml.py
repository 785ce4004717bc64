"""TOML transmission spec files.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

from ..._atomic import atomic_write
from ..._validate import read_text
from ..transmission import Transmission, TransmissionError
from .dicts import transmission_from_dict, transmission_to_dict

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        f = float(v)
        if not math.isfinite(f):
            raise TransmissionError(f"cannot write non-finite value {v!r} to TOML")
        return repr(f)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TransmissionError(f"cannot write {v!r} ({type(v).__name__}) to TOML")


def _toml_key(k: str) -> str:
    if k and all(c.isalnum() or c in "_-" for c in k):
        return k
    return _toml_value(k)


def dumps_toml(d: dict[str, Any]) -> str:
    """Serialise the dict form (:func:`transmission_to_dict`) as TOML text."""
    lines = ["# pfva-dyn transmission spec (SI units: kg m^2, N m, N m s/rad)"]
    for j, jd in d["joints"].items():
        lines.append("")
        lines.append(f"[joints.{_toml_key(j)}]")
        subs = {}
        for k, v in jd.items():
            if isinstance(v, dict):
                subs[k] = v
            else:
                lines.append(f"{k} = {_toml_value(v)}")
        for sk, sv in subs.items():
            lines.append(f"[joints.{_toml_key(j)}.{sk}]")
            for k, v in sv.items():
                lines.append(f"{k} = {_toml_value(v)}")
    for e in d.get("effects", []):
        lines.append("")
        lines.append("[[effects]]")
        for k, v in e.items():
            if v is None:
                continue
            lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
    return "\n".join(lines) + "\n"


def write_toml(path: str | Path, tr: Transmission, effects: list[Any] | None = None) -> Path:
    """Write a transmission layer (and effects) to a TOML file; returns the path."""
    path = Path(path)
    text = dumps_toml(transmission_to_dict(tr, effects))
    # a unique temporary name in the target folder: concurrent writers never collide
    return atomic_write(path, text)


def read_toml(path: str | Path, joint_names: list[str] | tuple[str, ...] | None = None
              ) -> tuple[Transmission, list[Any]]:
    """Read a TOML transmission spec; see the module docstring for the format."""
    path = Path(path)
    text = read_text(path, "transmission spec")
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise TransmissionError(f"{path}: not valid TOML: {e}") from None
    return transmission_from_dict(d, joint_names, source=str(path))
