"""Column maps: how a user's files map onto the measurement channels (with unit expressions).
"""

from __future__ import annotations

import ast
import copy
import json
import math
import operator
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._validate import count, read_text
from .format import _DUPLICATE_POLICIES, MeasurementError

# --------------------------------------------------------------------------------------------
# Column maps
# --------------------------------------------------------------------------------------------

_BINOPS = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
    ast.Pow: operator.pow,
}
_UNOPS = {ast.UAdd: operator.pos, ast.USub: operator.neg}
_NAMES = {"pi": math.pi, "e": math.e, "deg": math.pi / 180.0}


def _eval_number(expr: str, where: str) -> float:
    """Safely evaluate an arithmetic string (``"0.05*100"``, ``"pi/180"``)."""

    def ev(node: ast.AST) -> float:
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)):
            return float(node.value)
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
            return _BINOPS[type(node.op)](ev(node.left), ev(node.right))
        if isinstance(node, ast.UnaryOp) and type(node.op) in _UNOPS:
            return _UNOPS[type(node.op)](ev(node.operand))
        if isinstance(node, ast.Name) and node.id in _NAMES:
            return _NAMES[node.id]
        raise ValueError(f"unsupported element {ast.dump(node)}")

    try:
        return float(ev(ast.parse(expr.strip(), mode="eval")))
    except (SyntaxError, ValueError, ZeroDivisionError, TypeError) as exc:
        raise MeasurementError(f"{where}: cannot evaluate scale/offset {expr!r} ({exc})") from None


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool):
        raise MeasurementError(f"{where}: expected a number, got {value!r}")
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, str):
        return _eval_number(value, where)
    if isinstance(value, (list, tuple)):
        return float(np.prod([_number(v, where) for v in value]))
    raise MeasurementError(f"{where}: expected a number, list of factors or expression, "
                           f"got {value!r}")


@dataclass
class ColumnSpec:
    """Where one target channel comes from.

    Parameters
    ----------
    source : str or int or None
        Source column name (header) or 0-based index (headerless / multi-file ``index``).
    file : str, optional
        Key into :attr:`ColumnMap.files` (multi-file form); ``None`` = the main file.
    scale : float
        Factor applied to the raw value (e.g. current [A] × torque constant × gear ratio).
    offset : float
        Added after scaling (target units).
    """

    source: str | int | None
    file: str | None = None
    scale: float = 1.0
    offset: float = 0.0

    @classmethod
    def from_value(cls, value: Any, where: str) -> ColumnSpec:
        """From ``"name"``, ``3`` or ``{"source"|"index": ..., "file", "scale", "offset"}``."""
        if isinstance(value, ColumnSpec):
            return value
        if isinstance(value, (str, int)) and not isinstance(value, bool):
            return cls(value)
        if not isinstance(value, Mapping):
            raise MeasurementError(f"{where}: expected a source name, index or table, "
                                   f"got {value!r}")
        unknown = set(value) - {"source", "index", "file", "scale", "offset"}
        if unknown:
            raise MeasurementError(f"{where}: unknown key(s) {sorted(unknown)}")
        if "source" in value and "index" in value:
            raise MeasurementError(f"{where}: give 'source' or 'index', not both")
        src = value.get("source", value.get("index"))
        if isinstance(src, bool) or not (src is None or isinstance(src, (str, int))):
            raise MeasurementError(f"{where}: source must be a column name or index, got {src!r}")
        if isinstance(src, int) and src < 0:
            raise MeasurementError(f"{where}: column index must be >= 0, got {src}")
        file = value.get("file")
        if src is None and file is not None:
            src = 0
        scale = _number(value.get("scale", 1.0), where + ".scale")
        offset = _number(value.get("offset", 0.0), where + ".offset")
        if not math.isfinite(scale) or scale == 0:
            raise MeasurementError(f"{where}.scale = {scale!r}; expected a finite, nonzero "
                                   "factor (it multiplies every value of the column)")
        if not math.isfinite(offset):
            raise MeasurementError(f"{where}.offset = {offset!r}; expected a finite number")
        return cls(src, None if file is None else str(file), scale, offset)

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form (inverse of :meth:`from_value`)."""
        d: dict[str, Any] = {}
        if self.file is not None:
            d["file"] = self.file
            d["index"] = self.source
        else:
            d["source"] = self.source
        if self.scale != 1.0:
            d["scale"] = self.scale
        if self.offset != 0.0:
            d["offset"] = self.offset
        return d


@dataclass
class FileSpec:
    """One text file of a multi-file map.

    Parameters
    ----------
    path : str
        Relative to the directory passed to :func:`read_measurement` or the map's ``base_dir``.
    shape : tuple of int, optional
        Reshape of all numbers read (row-major), e.g. ``(-1, 7)`` for one number per line,
        7 joints per sample; ``None`` = the file's own rows and columns.
    delimiter : str, optional
        ``None`` = whitespace.
    skip_rows : int
        Leading lines to skip.
    """

    path: str
    shape: tuple[int, ...] | None = None
    delimiter: str | None = None
    skip_rows: int = 0

    @classmethod
    def from_value(cls, value: Any, where: str) -> FileSpec:
        """From ``"file.txt"`` or ``{"path", "shape", "delimiter", "skip_rows"}``."""
        if isinstance(value, FileSpec):
            return value
        if isinstance(value, (str, Path)):
            return cls(str(value))
        if not isinstance(value, Mapping) or "path" not in value:
            raise MeasurementError(f"{where}: expected a path or a table with 'path'")
        unknown = set(value) - {"path", "shape", "delimiter", "skip_rows"}
        if unknown:
            raise MeasurementError(f"{where}: unknown key(s) {sorted(unknown)}")
        shape = value.get("shape")
        return cls(
            str(value["path"]),
            None if shape is None else tuple(int(s) for s in shape),
            _delimiter(value.get("delimiter")),
            int(value.get("skip_rows", 0)),
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form."""
        d: dict[str, Any] = {"path": self.path}
        if self.shape is not None:
            d["shape"] = list(self.shape)
        if self.delimiter is not None:
            d["delimiter"] = self.delimiter
        if self.skip_rows:
            d["skip_rows"] = self.skip_rows
        return d


def _delimiter(value: Any) -> str | None:
    if value is None or value == "whitespace":
        return None
    if value == "\\t" or value == "tab":
        return "\t"
    if not isinstance(value, str) or len(value) != 1 or value in "\r\n\"":
        raise MeasurementError(f"column map: delimiter = {value!r}; expected one character "
                               "(',', ';', 'tab', '|'), or 'whitespace'")
    return value


def _flag(value: Any, name: str) -> bool:
    if not isinstance(value, bool):
        raise MeasurementError(f"column map: {name} = {value!r}; expected true or false")
    return value


_MAP_KEYS = {
    "columns", "time", "header", "delimiter", "skip_rows", "comment", "degrees", "files",
    "duplicates", "keep_unmapped", "meta", "base_dir",
}


@dataclass
class ColumnMap:
    """How to read a user's own log into the format's channels.

    Parameters
    ----------
    columns : dict[str, ColumnSpec]
        Target channel name -> source.
    time : ColumnSpec or None
        Source of ``t`` (scale e.g. 1e-3 for ms); ``None`` = a column named ``t`` (or
        ``dt`` if given).
    dt : float, optional
        Synthesize ``t = start + arange(T) * dt`` [s] when the log has no time column.
    start : float
        First time of the synthesized grid [s].
    header : bool
        Whether the (single) CSV file has a header row (sources by name) or not (by index).
    delimiter : str or None
        Field separator; ``None`` = any whitespace.
    skip_rows : int
        Leading lines to skip (before the header).
    comment : str, optional
        Lines starting with this are ignored.
    degrees : list of str
        Targets whose source is in degrees (multiplied by π/180 after scale and offset).
    files : dict[str, FileSpec]
        Multi-file form: named text files reshaped to (samples, k).
    duplicates : {"raise", "drop", "first"}, optional
        Default duplicate-time policy for this log (``read_measurement(duplicates=...)`` wins).
    keep_unmapped : bool
        Keep other named source columns as they are.
    meta : dict
        Extra run metadata (robot file, sensor notes, ...).
    base_dir : Path, optional
        Where relative file paths are resolved (set by :meth:`from_file` to the map's folder).
    """

    columns: dict[str, ColumnSpec] = field(default_factory=dict)
    time: ColumnSpec | None = None
    dt: float | None = None
    start: float = 0.0
    header: bool = True
    delimiter: str | None = ","
    skip_rows: int = 0
    comment: str | None = None
    degrees: list[str] = field(default_factory=list)
    files: dict[str, FileSpec] = field(default_factory=dict)
    duplicates: str | None = None
    keep_unmapped: bool = False
    meta: dict[str, Any] = field(default_factory=dict)
    base_dir: Path | None = None

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], base_dir: str | Path | None = None) -> ColumnMap:
        """Build from the dict / TOML / JSON form (see the module docstring).

        Parameters
        ----------
        d : mapping
            Keys: ``columns`` (required), ``time`` (a source, or ``{"dt": ..., "start": ...}``),
            ``header``, ``delimiter``, ``skip_rows``, ``comment``, ``degrees``, ``files``,
            ``duplicates``, ``keep_unmapped``, ``meta``, ``base_dir``.
        base_dir : path, optional
            Directory for relative file paths (overrides ``d["base_dir"]``).
        """
        if isinstance(d, ColumnMap):
            return d
        if not isinstance(d, Mapping):
            raise MeasurementError(f"column map must be a mapping, got {type(d).__name__}")
        unknown = set(d) - _MAP_KEYS
        if unknown:
            raise MeasurementError(f"column map: unknown key(s) {sorted(unknown)}")
        raw_cols = d.get("columns", {})
        if not isinstance(raw_cols, Mapping):
            raise MeasurementError("column map: 'columns' must be a table of target -> source")
        cols = {}
        for k, v in raw_cols.items():
            if k == "t":
                raise MeasurementError("column map: give the time source under 'time', "
                                       "not columns.t")
            cols[str(k)] = ColumnSpec.from_value(v, f"columns.{k}")
        time_spec, dt, start = None, None, 0.0
        tv = d.get("time")
        if isinstance(tv, Mapping) and "dt" in tv:
            dt = _number(tv["dt"], "time.dt")
            start = _number(tv.get("start", 0.0), "time.start")
            if not dt > 0:
                raise MeasurementError(f"column map: time.dt must be > 0 s, got {dt!r}")
        elif tv is not None:
            time_spec = ColumnSpec.from_value(tv, "time")
        degrees = d.get("degrees", [])
        if isinstance(degrees, str):
            degrees = [degrees]
        degrees = [str(x) for x in degrees]
        bad = [x for x in degrees if x not in cols]
        if bad:
            raise MeasurementError(f"column map: 'degrees' names unmapped target(s) {bad}")
        files = {str(k): FileSpec.from_value(v, f"files.{k}")
                 for k, v in dict(d.get("files", {})).items()}
        for name, spec in [("t", time_spec), *cols.items()]:
            if spec is not None and spec.file is not None and spec.file not in files:
                raise MeasurementError(
                    f"column map: {name!r} refers to file {spec.file!r}, not in 'files' "
                    f"({sorted(files)})"
                )
        dup = d.get("duplicates")
        if dup is not None and dup not in _DUPLICATE_POLICIES:
            raise MeasurementError(
                f"column map: duplicates must be one of {_DUPLICATE_POLICIES}, got {dup!r}"
            )
        keep = d.get("keep_unmapped", False)
        if not isinstance(keep, bool):
            raise MeasurementError(f"column map: keep_unmapped must be true or false, got "
                                   f"{keep!r}")
        if not cols and not keep:
            raise MeasurementError(
                "column map: 'columns' maps no channel, so nothing but the time would be "
                "read; give 'columns' (target = source, e.g. \"joint1.q\" = \"pos1\"), or "
                "keep_unmapped = true to keep the file's own columns (named in the project "
                "format) next to the mapped ones")
        bd = base_dir if base_dir is not None else d.get("base_dir")
        return cls(
            columns=cols,
            time=time_spec,
            dt=dt,
            start=start,
            header=_flag(d.get("header", True), "header"),
            delimiter=_delimiter(d.get("delimiter", ",")),
            skip_rows=count("column map", "skip_rows", d.get("skip_rows", 0), minimum=0,
                            error=MeasurementError),
            comment=d.get("comment"),
            degrees=degrees,
            files=files,
            duplicates=dup,
            keep_unmapped=keep,
            meta=dict(d.get("meta", {})),
            base_dir=None if bd is None else Path(bd),
        )

    @classmethod
    def from_file(cls, path: str | Path) -> ColumnMap:
        """Read a ``.toml`` or ``.json`` map; relative file paths resolve to its folder."""
        p = Path(path)
        if p.suffix.lower() not in (".toml", ".json"):
            raise MeasurementError(f"column map {p}: expected a .toml or .json file")
        text = read_text(p, "column map")
        if p.suffix.lower() == ".toml":
            if sys.version_info >= (3, 11):
                import tomllib
            else:  # pragma: no cover
                import tomli as tomllib
            try:
                d = tomllib.loads(text)
            except tomllib.TOMLDecodeError as e:
                raise MeasurementError(f"column map {str(p)!r}: not valid TOML: {e}") from None
        else:
            try:
                d = json.loads(text)
            except json.JSONDecodeError as e:
                raise MeasurementError(f"column map {str(p)!r}: not valid JSON: {e}") from None
        if not isinstance(d, dict):
            raise MeasurementError(f"column map {str(p)!r}: expected a table (a JSON object)")
        bd = d.pop("base_dir", None)
        base = p.parent if bd is None else (p.parent / bd)
        return cls.from_dict(d, base_dir=base)

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dict form (``base_dir`` as a string)."""
        d: dict[str, Any] = {"columns": {k: v.to_dict() for k, v in self.columns.items()}}
        if self.time is not None:
            d["time"] = self.time.to_dict()
        elif self.dt is not None:
            d["time"] = {"dt": self.dt, "start": self.start}
        d.update(header=self.header, delimiter=self.delimiter, skip_rows=self.skip_rows)
        if self.comment is not None:
            d["comment"] = self.comment
        if self.degrees:
            d["degrees"] = list(self.degrees)
        if self.files:
            d["files"] = {k: v.to_dict() for k, v in self.files.items()}
        if self.duplicates is not None:
            d["duplicates"] = self.duplicates
        if self.keep_unmapped:
            d["keep_unmapped"] = True
        if self.meta:
            d["meta"] = copy.deepcopy(self.meta)
        if self.base_dir is not None:
            d["base_dir"] = str(self.base_dir)
        return d


def load_column_map(spec: ColumnMap | Mapping[str, Any] | str | Path) -> ColumnMap:
    """A :class:`ColumnMap` from a map, a dict or a ``.toml`` / ``.json`` file path."""
    if isinstance(spec, ColumnMap):
        return spec
    if isinstance(spec, (str, Path)):
        return ColumnMap.from_file(spec)
    return ColumnMap.from_dict(spec)


def _panda_dict(joint_names: Sequence[str]) -> dict[str, Any]:
    if len(joint_names) != 7:
        raise MeasurementError(f"the Panda log has 7 joints, got {len(joint_names)} names")
    cols: dict[str, Any] = {}
    for i, j in enumerate(joint_names):
        cols[f"{j}.q"] = {"file": "positions", "index": i}
        cols[f"{j}.dq"] = {"file": "velocity", "index": i}
        cols[f"{j}.tau"] = {"file": "torques", "index": i}
    return {
        "files": {
            "time": {"path": "exciting_traj_time.txt"},
            "positions": {"path": "exciting_traj_positions.txt", "shape": [-1, 7]},
            "velocity": {"path": "exciting_traj_velocity.txt", "shape": [-1, 7]},
            "torques": {"path": "exciting_traj_torques.txt", "shape": [-1, 7]},
        },
        "time": {"file": "time", "index": 0},
        "columns": cols,
        "duplicates": "drop",
        "meta": {
            "robot": "panda (example-robot-data); finger joints not logged, hold at zero",
            "source": "marcocognetti/FrankaEmikaPandaDynModel @ 24d85ce, "
            "matlab/data/Exciting_Traj/Trajectory_1/rbt_log",
            "sensor_notes": "tau from the link-side joint torque sensors; dq is the robot's "
            "own velocity estimate; no accelerations recorded",
        },
    }


#: Column map for the real Franka Emika Panda excitation run (Gaz et al., RA-L 2019):
#: ``panda_joint{i}.q``, ``.dq``, ``.tau`` for i = 1..7 from the four one-number-per-line
#: files. Use ``read_measurement(folder, column_map=PANDA_GAZ2019_MAP)``.
PANDA_GAZ2019_MAP: dict[str, Any] = _panda_dict([f"panda_joint{i}" for i in range(1, 8)])


def panda_gaz2019_map(joint_names: Sequence[str] | None = None) -> ColumnMap:
    """Column map for the real Panda run (see :data:`PANDA_GAZ2019_MAP`).

    Parameters
    ----------
    joint_names : sequence of 7 str, optional
        Target joint names; default ``panda_joint1`` .. ``panda_joint7``.

    Returns
    -------
    ColumnMap
        Targets ``J.q`` [rad], ``J.dq`` [rad/s], ``J.tau`` [N·m]; ``duplicates="drop"``.
    """
    names = list(joint_names) if joint_names is not None else [f"panda_joint{i}"
                                                              for i in range(1, 8)]
    return ColumnMap.from_dict(_panda_dict(names))
