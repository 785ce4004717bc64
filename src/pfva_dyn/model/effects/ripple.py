"""Position-dependent torque ripple (cogging, gear mesh).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, ClassVar

import numpy as np

from .base import Effect, _check_input, _check_joint, _real, _set


@dataclass(frozen=True)
class PositionRipple(Effect):
    """Position-dependent torque ripple on one input shaft.

    ``tau = sum_h a_h sin(h phi) + b_h cos(h phi)`` with ``h`` integer cycles per shaft
    revolution (the prototype FA shows 1 and 2 cycles/rev, Table 7.2).

    This is a potential-like ripple, **not** dissipative (``dissipative = False``): it depends
    on the angle only, so its work over a full revolution is zero and it can return energy.

    Parameters
    ----------
    joint : str
        URDF joint name.
    input : {"va", "fa", "motor"}
        Input role.
    harmonics : tuple of int, default (1, 2)
        Distinct positive harmonic numbers [cycles/rev].
    a, b : tuple of float, optional
        Sine and cosine amplitudes [N·m], one per harmonic; default zeros.

    Notes
    -----
    Linear, ``k = 2 len(harmonics)``, ``param_names = ("a_1", "a_2", ..., "b_1", "b_2", ...)``
    (suffix = harmonic number), regressor ``[sin(h phi)..., cos(h phi)...]``.
    """

    kind: ClassVar[str] = "position_ripple"
    dissipative: ClassVar[bool] = False

    joint: str
    input: str
    harmonics: tuple[int, ...] = (1, 2)
    a: tuple[float, ...] | None = None
    b: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        o = "PositionRipple"
        _check_joint(o, self.joint)
        _check_input(o, self.input)
        try:
            hs = tuple(self.harmonics)
        except TypeError:
            raise ValueError(
                f"{o}.harmonics must be a sequence of positive integers, got {self.harmonics!r}"
            ) from None
        out: list[int] = []
        for h in hs:
            ok = not isinstance(h, bool) and isinstance(h, (int, float, np.integer, np.floating))
            if not ok or not float(h).is_integer() or h < 1:
                raise ValueError(
                    f"{o}.harmonics must be positive integers [cycles/rev], got {h!r} "
                    f"in {self.harmonics!r}"
                )
            out.append(int(h))
        if not out or len(set(out)) != len(out):
            raise ValueError(
                f"{o}.harmonics must be a non-empty sequence of distinct integers, "
                f"got {self.harmonics!r}"
            )
        _set(self, "harmonics", tuple(out))
        for name in ("a", "b"):
            val = getattr(self, name)
            if val is None:
                val = (0.0,) * len(out)
            try:
                vals = tuple(val)
            except TypeError:
                raise ValueError(
                    f"{o}.{name} must be a sequence of amplitudes, got {val!r}"
                ) from None
            if len(vals) != len(out):
                raise ValueError(
                    f"{o}.{name} must have one amplitude per harmonic ({len(out)} for "
                    f"harmonics {tuple(out)}), got {val!r}"
                )
            vals = tuple(_real(f"{o}.{name}", x, "a finite amplitude [N·m]") for x in vals)
            _set(self, name, vals)

    @property
    def param_names(self) -> tuple[str, ...]:
        """``("a_h1", ..., "b_h1", ...)``."""
        return tuple(f"a_{h}" for h in self.harmonics) + tuple(f"b_{h}" for h in self.harmonics)

    def get_params(self) -> np.ndarray:
        """Sine then cosine amplitudes [N·m], shape (2 H,)."""
        return np.array(self.a + self.b, dtype=float)  # type: ignore[operator]

    def with_params(self, p: Any) -> PositionRipple:
        """New ripple with amplitudes ``p = [a..., b...]``, shape (2 H,)."""
        p = self._check_param_vector(p)
        h = len(self.harmonics)
        return replace(self, a=tuple(float(x) for x in p[:h]), b=tuple(float(x) for x in p[h:]))

    def _local_regressor(self, q: np.ndarray, v: np.ndarray, smooth: float | None) -> np.ndarray:
        ang = q[..., None] * np.asarray(self.harmonics, dtype=float)
        return np.concatenate([np.sin(ang), np.cos(ang)], axis=-1)

    def _local_torque(self, q: np.ndarray, v: np.ndarray, smooth: float | None) -> np.ndarray:
        ang = q[..., None] * np.asarray(self.harmonics, dtype=float)
        return np.sin(ang) @ np.asarray(self.a) + np.cos(ang) @ np.asarray(self.b)
