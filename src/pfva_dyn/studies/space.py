"""Design spaces: which joints get which RSF values.

A :class:`DesignSpace` is either a **grid** (discrete values per varied joint, the full
factorial, designs numbered in ``itertools.product`` order: the last joint varies fastest)
or **ranges** (a continuous interval of ρ per varied joint, explored by the optimizer in
:mod:`.optimize`). Joints not varied keep the robot's own transmission spec.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from pfva_dyn._validate import is_real

__all__ = ["DesignSpace", "DesignSpaceError"]


class DesignSpaceError(ValueError):
    """A design space that cannot be evaluated (names the joint, the value, the rule)."""


@dataclass(frozen=True)
class DesignSpace:
    """RSF values (grid) or ranges per varied joint.

    Attributes
    ----------
    joints : the varied joints, in column order
    values : per joint the grid values (grid spaces), else ``None``
    bounds : per joint (low, high) (continuous spaces), else ``None``
    """

    joints: tuple[str, ...]
    values: tuple[tuple[float, ...], ...] | None = None
    bounds: tuple[tuple[float, float], ...] | None = None

    def __post_init__(self) -> None:
        self._check_values()     # refused where made (also DesignSpace(...) directly)

    # ---------------------------------------------------------------- construction
    @classmethod
    def grid(cls, values: Sequence[float] | Mapping[str, Sequence[float]],
             joints: Sequence[str] | None = None, *,
             robot_joints: Sequence[str] | None = None) -> DesignSpace:
        """The full factorial of ``values`` over ``joints`` (the same values for each), or
        a mapping joint → values."""
        if isinstance(values, Mapping):
            joints = list(values)
            vals = [tuple(values[j]) for j in joints]
        else:
            if joints is None:
                if robot_joints is None:
                    raise DesignSpaceError("DesignSpace.grid: give joints (or robot_joints)")
                joints = list(robot_joints)
            vals = [tuple(values)] * len(joints)
        space = cls(tuple(joints), values=tuple(tuple(_num(j, x) for x in v)
                                                for j, v in zip(joints, vals)))
        if robot_joints is not None:
            space.validate(robot_joints)
        return space

    @classmethod
    def ranges(cls, bounds: Mapping[str, tuple[float, float]] | Sequence[tuple[float, float]],
               joints: Sequence[str] | None = None, *,
               robot_joints: Sequence[str] | None = None) -> DesignSpace:
        """Continuous ρ ranges, a mapping joint → (low, high) or one range per joint."""
        if isinstance(bounds, Mapping):
            joints = list(bounds)
            b = [tuple(bounds[j]) for j in joints]
        else:
            b = [tuple(x) for x in bounds]
            if joints is None:
                joints = list(robot_joints or [])
            if len(b) == 1 and len(joints) > 1:
                b = b * len(joints)
        for j, x in zip(joints, b):
            if len(x) != 2:
                raise DesignSpaceError(f"joint {j!r}: range {list(x)!r}; expected "
                                       "(low, high)")
        space = cls(tuple(joints), bounds=tuple((_num(j, lo), _num(j, hi)) for j, (lo, hi)
                                                in zip(joints, b)))
        if robot_joints is not None:
            space.validate(robot_joints)
        return space

    # ---------------------------------------------------------------- checks
    @property
    def is_grid(self) -> bool:
        return self.values is not None

    def _check_values(self) -> None:
        if not self.joints:
            raise DesignSpaceError("the design space is empty: no joints to vary; expected at "
                                   "least one joint (--joints) with at least one value")
        if len(set(self.joints)) != len(self.joints):
            dup = sorted({j for j in self.joints if self.joints.count(j) > 1})
            raise DesignSpaceError(f"joint(s) {dup} appear twice in the design space; "
                                   "expected each joint once")
        if (self.values is None) == (self.bounds is None):
            raise DesignSpaceError("a design space has "
                                   + ("both grid values and bounds" if self.values is not None
                                      else "neither grid values nor bounds")
                                   + "; expected one of them (values= for a grid, bounds= "
                                   "for ranges)")
        items = self.values if self.values is not None else self.bounds
        what = "values" if self.values is not None else "bounds"
        if len(items) != len(self.joints):
            raise DesignSpaceError(f"{what}: {len(items)} lists for {len(self.joints)} joints "
                                   f"{list(self.joints)}; expected one per joint")
        for j, v in zip(self.joints, items):
            if len(v) == 0:
                raise DesignSpaceError(f"joint {j!r} has no rsf values: the design space is "
                                       "empty; expected at least one value (--values)")
            if self.bounds is not None and len(v) != 2:
                raise DesignSpaceError(f"joint {j!r}: range {list(v)!r}; expected (low, high)")
            for x in v:
                if not is_real(x):
                    raise DesignSpaceError(f"joint {j!r}: rsf = {x!r}; expected a finite real "
                                           "number")
                if abs(x + 1.0) < 1e-12:
                    raise DesignSpaceError(f"joint {j!r}: rsf = {x!r} is singular (g_v "
                                           "infinite); expected rsf != -1")
                if abs(x) < 1.0:
                    raise DesignSpaceError(f"joint {j!r}: rsf = {x!r} has |rsf| < 1; expected "
                                           "|rsf| >= 1 (the VA is the high-reduction input)")
            if self.values is not None and len(set(v)) != len(v):
                raise DesignSpaceError(f"joint {j!r}: rsf values {list(v)} repeat a value")
        if self.bounds is not None:
            for j, (lo, hi) in zip(self.joints, self.bounds):
                if not lo < hi:
                    raise DesignSpaceError(f"joint {j!r}: range ({lo!r}, {hi!r}) is empty; "
                                           "expected low < high")
                if lo < 0 < hi or (lo < -1 < hi):
                    raise DesignSpaceError(f"joint {j!r}: range ({lo!r}, {hi!r}) crosses "
                                           "the forbidden |rsf| < 1 band or rsf = -1")

    def validate(self, robot_joints: Sequence[str]) -> None:
        """Raise :class:`DesignSpaceError` for unknown joints, empty or invalid values."""
        unknown = [j for j in self.joints if j not in robot_joints]
        if unknown:
            raise DesignSpaceError(f"unknown joint(s) {unknown} in the design space; the "
                                   f"robot's joints are {list(robot_joints)}")
        self._check_values()

    # ---------------------------------------------------------------- designs
    @property
    def size(self) -> int:
        """Number of designs of a grid (``0`` for a continuous space)."""
        if self.values is None:
            return 0
        return int(np.prod([len(v) for v in self.values]))

    def designs(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        """Grid designs ``start`` … ``stop − 1`` as a (D, k) array of ρ."""
        if self.values is None:
            raise DesignSpaceError("a continuous design space has no enumerated designs; "
                                   "explore it with pfva_dyn.studies.optimize")
        stop = self.size if stop is None else min(stop, self.size)
        idx = np.arange(start, stop)
        out = np.empty((len(idx), len(self.joints)))
        rem = idx.copy()
        for c in range(len(self.joints) - 1, -1, -1):
            v = np.asarray(self.values[c])
            out[:, c] = v[rem % len(v)]
            rem //= len(v)
        return out

    def as_dict(self) -> dict:
        """JSON-friendly description."""
        return {"joints": list(self.joints),
                "values": None if self.values is None else [list(v) for v in self.values],
                "bounds": None if self.bounds is None else [list(b) for b in self.bounds]}


def _num(joint: str, x) -> float:
    """``x`` as a float, refused (naming the joint) unless it is a finite real number."""
    if not is_real(x):
        raise DesignSpaceError(f"joint {joint!r}: rsf = {x!r}; expected a finite real number")
    return float(x)
