"""Checks of :func:`~pfva_dyn.diagnose.prepare`'s grid arguments and the too-short-run message
(apart from :mod:`.preparation`, which is at the module size limit); its torque_delay too."""

from __future__ import annotations

from typing import Any

import numpy as np

from ... import measure as _meas
from ..._validate import real


def grid_args(fit_dt: Any, edge: Any) -> dict[str, Any]:
    """``{"fit_dt": fit_dt, "edge": edge}``, refused (``ValueError`` naming the argument, its
    value and the range) unless each is None or a finite number: ``fit_dt > 0`` [s],
    ``edge >= 0`` [s]."""
    if fit_dt is not None:
        real("prepare", "fit_dt", fit_dt, positive=True)
    if edge is not None:
        real("prepare", "edge", edge, nonneg=True)
    return {"fit_dt": fit_dt, "edge": edge}


def grid_too_short(
    T: int, duration: float, ne: int, dt: float, step: int
) -> _meas.MeasurementError:
    """The refusal of a run with fewer than 2 samples left on the fitting grid: how long a run
    is needed, in samples and seconds (``T >= 2 ne + step + 1`` at the run's step ``dt``)."""
    need = 2 * ne + step + 1
    return _meas.MeasurementError(
        f"the run has {T} samples ({duration:.4g} s): nothing is left on the fitting grid "
        f"after trimming {ne * dt:.4g} s of filter edges at both ends; expected a run of at "
        f"least {need} samples ({(need - 1) * dt:.4g} s at its step of {dt:.4g} s) with these "
        "filter edges"
    )


def delay_arg(d: Any) -> float:
    """``torque_delay`` checked: a finite number of seconds, at most a second."""
    if isinstance(d, bool) or not isinstance(d, (int, float, np.floating, np.integer)):
        raise TypeError(f"prepare: torque_delay = {d!r}; expected a number of seconds")
    if not np.isfinite(d) or abs(float(d)) > 1.0:
        raise ValueError(f"prepare: torque_delay = {d!r}; expected a finite delay of at most "
                         "1 s (the torques' lag behind the angles, in seconds)")
    return float(d)


def presliding_arg(p: Any, channels: Any) -> dict[str, float]:
    """``presliding`` checked: None, or a mapping {channel: presliding displacement [rad]}
    whose channels are the run's and whose values are finite and ≥ 0 (0: none, dropped)."""
    if p is None:
        return {}
    if not hasattr(p, "items"):
        raise TypeError(f"prepare: presliding = {p!r}; expected a mapping {{channel: "
                        "displacement [rad]}} or None")
    out: dict[str, float] = {}
    for ch, x in p.items():
        if ch not in channels:
            raise ValueError(f"prepare: presliding names {ch!r}, not a torque channel of the "
                             f"run; expected one of {list(channels)}")
        v = real("prepare", f"presliding[{ch!r}]", x, nonneg=True)
        if v > 0:
            out[str(ch)] = float(v)
    return out
