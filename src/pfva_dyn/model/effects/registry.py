"""Effect kinds by name, reading effects from dicts, and their total torque.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import fields
from typing import Any

import numpy as np

from .base import Effect, _check_smooth, _prepare
from .coupling import CoupledViscous
from .efficiency import Efficiency
from .friction import ContinuousStribeck, Coulomb, Stribeck, Viscous
from .ripple import PositionRipple

# --------------------------------------------------------------------------------------------
# module functions
# --------------------------------------------------------------------------------------------

#: Effect classes by ``kind``.
EFFECT_KINDS: dict[str, type[Effect]] = {
    cls.kind: cls
    for cls in (
        Viscous,
        Coulomb,
        Stribeck,
        ContinuousStribeck,
        PositionRipple,
        CoupledViscous,
        Efficiency,
    )
}


def effect_from_dict(d: Mapping[str, Any]) -> Effect:
    """Rebuild an effect from :meth:`Effect.to_dict` output.

    Parameters
    ----------
    d : mapping
        Must contain ``"kind"`` (one of :data:`EFFECT_KINDS`) and the class's fields.

    Returns
    -------
    Effect

    Raises
    ------
    ValueError
        Unknown or missing kind, unknown keys, or invalid parameter values.
    """
    if not isinstance(d, Mapping):
        raise TypeError(f"effect description must be a mapping, got {type(d).__name__}")
    kw = dict(d)
    kind = kw.pop("kind", None)
    if kind not in EFFECT_KINDS:
        raise ValueError(f"unknown effect kind {kind!r}; known kinds: {sorted(EFFECT_KINDS)}")
    cls = EFFECT_KINDS[kind]
    if cls is CoupledViscous:
        inp = kw.pop("input", None)
        if inp is not None:
            raise ValueError(
                f"coupled_viscous acts on both inputs; 'input' must be absent, got {inp!r}"
            )
    allowed = {f.name for f in fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(kw) - allowed)
    if unknown:
        raise ValueError(
            f"unknown keys {unknown} for effect kind {kind!r}; allowed: {sorted(allowed)}"
        )
    for key in ("harmonics", "a", "b"):
        if isinstance(kw.get(key), list):
            kw[key] = tuple(kw[key])
    if cls is CoupledViscous and kw.get("matrix") is not None:
        return CoupledViscous.from_matrix(kw["joint"], kw["matrix"],
                                          symmetric=bool(kw.get("symmetric", True)))
    try:
        return cls(**kw)
    except TypeError as exc:
        raise ValueError(f"cannot build effect kind {kind!r} from {dict(d)!r}: {exc}") from None


def total_torque(
    effects: Iterable[Effect],
    q: Any,
    dq: Any,
    names: Sequence[str],
    smooth: float | None = None,
    series: bool = False,
) -> np.ndarray:
    """Sum of :meth:`Effect.torque` over effects.

    Parameters
    ----------
    effects : iterable of Effect
        Effects to sum. :class:`Efficiency` entries raise ``TypeError`` (apply them separately
        with :meth:`Efficiency.apply`).
    q, dq : array_like, shape (T, m) or (m,)
        Input shaft angles [rad] and velocities [rad/s].
    names : sequence of str, length m
        Input names.
    smooth : float, optional
        Velocity scale [rad/s] for ``tanh`` smoothing.
    series : bool
        The rows are consecutive samples of one run (:meth:`Effect.torque`).

    Returns
    -------
    numpy.ndarray, shape (T, m) or (m,)
        Total torque [N·m] the prime movers must add.
    """
    q2, v2, names, single = _prepare(q, dq, names)
    smooth = _check_smooth(smooth)
    out = np.zeros_like(v2)
    for e in effects:
        out += e.torque(q2, v2, names, smooth=smooth, series=series)
    return out[0] if single else out
