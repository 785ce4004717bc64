"""Unit checks that need more than one column: motor-side angles against the output encoder.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

__all__ = ["motor_side_degrees"]


def motor_side_degrees(theta: np.ndarray, motors: Mapping[str, tuple[np.ndarray, float]]
                       ) -> str | None:
    """Does the output-encoder angle ``J.q`` say that the motor-side angles are in degrees?

    Fits θ ≈ a · Σ g_k φ_k + c (least squares) over the run. With both in rad, a ≈ 1; motor
    angles logged in degrees give a ≈ π/180, a joint angle in degrees a ≈ 180/π. The
    joint-side rule of :func:`looks_like_degrees` misses these because motor shafts may turn
    many times.

    Parameters
    ----------
    theta : (T,) array
        Output-encoder angle [rad].
    motors : mapping column name → ((T,) angles, gain g_k)
        The motor-side columns of that joint and their ratios (θ = Σ g_k φ_k + offset).

    Returns
    -------
    str or None
        The reason (naming the columns and the fitted factor), or ``None``.
    """
    th = np.asarray(theta, float)
    gphi = np.zeros_like(th)
    for v, g in motors.values():
        gphi = gphi + float(g) * np.asarray(v, float)
    ok = np.isfinite(th) & np.isfinite(gphi)
    if ok.sum() < 3 or np.ptp(gphi[ok]) == 0 or np.ptp(th[ok]) == 0:
        return None
    A = np.column_stack([gphi[ok], np.ones(int(ok.sum()))])
    (a, _), *_ = np.linalg.lstsq(A, th[ok], rcond=None)
    d2r = math.pi / 180.0
    names = ", ".join(repr(n) for n in motors)
    if abs(a / d2r - 1.0) < 0.1:
        return (f"columns {names} look like degrees: the output encoder follows "
                f"{a:.5g} × G·φ (π/180 = {d2r:.5g}), not 1 × G·φ")
    if abs(a * d2r - 1.0) < 0.1:
        return (f"the output encoder looks like degrees: it follows {a:.5g} × G·φ of "
                f"{names} (180/π = {1 / d2r:.5g}), not 1 × G·φ")
    return None
