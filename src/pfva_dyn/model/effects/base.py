"""The effect base class and the shared checks of input-side effects.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import fields, replace
from typing import Any, ClassVar

import numpy as np

#: Allowed input roles: PFVA Velocity Actuator, PFVA Force Actuator, single-input gear motor.
ROLES: tuple[str, ...] = ("va", "fa", "motor")


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------


def column(names: Sequence[str], joint: str, input: str) -> int:
    """Index of input ``"<joint>.<input>"`` in ``names``.

    Parameters
    ----------
    names : sequence of str, length m
        Input names of the robot, ``"<joint>.<role>"``.
    joint : str
        URDF joint name.
    input : {"va", "fa", "motor"}
        Input role.

    Returns
    -------
    int
        Column index in ``[0, m)``.

    Raises
    ------
    ValueError
        If ``input`` is not a known role.
    KeyError
        If the input is not in ``names``; the message lists the available names.
    """
    if input not in ROLES:
        raise ValueError(f"input role must be one of {ROLES}, got {input!r}")
    key = f"{joint}.{input}"
    names = tuple(names)
    try:
        return names.index(key)
    except ValueError:
        raise KeyError(
            f"input {key!r} (joint {joint!r}, role {input!r}) not found; "
            f"available inputs: {list(names)}"
        ) from None


def _prepare(
    q: Any, dq: Any, names: Sequence[str]
) -> tuple[np.ndarray, np.ndarray, tuple[str, ...], bool]:
    """Validate and promote ``q``, ``dq`` to ``(T, m)`` float arrays.

    Returns ``(q2, dq2, names, single)`` with ``single`` True when the inputs were ``(m,)``.
    """
    q = np.asarray(q, dtype=float)
    dq = np.asarray(dq, dtype=float)
    if q.shape != dq.shape:
        raise ValueError(f"q and dq must have the same shape, got {q.shape} and {dq.shape}")
    if q.ndim not in (1, 2):
        raise ValueError(f"q and dq must have shape (m,) or (T, m), got {q.shape}")
    if isinstance(names, str):
        raise TypeError(f"names must be a sequence of input names, got the string {names!r}")
    names = tuple(names)
    if not all(isinstance(n, str) for n in names):
        raise TypeError(f"names must all be strings, got {names!r}")
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise ValueError(f"names contains duplicates: {dup}")
    if q.shape[-1] != len(names):
        raise ValueError(
            f"q and dq have m={q.shape[-1]} columns (shape {q.shape}) but names has "
            f"{len(names)} entries: {list(names)}"
        )
    single = q.ndim == 1
    return np.atleast_2d(q), np.atleast_2d(dq), names, single


def _check_smooth(smooth: float | None) -> float | None:
    if smooth is None:
        return None
    s = _real("smooth", smooth, "a positive velocity scale [rad/s] or None")
    if not s > 0.0:
        raise ValueError(
            f"smooth must be a positive velocity scale [rad/s] or None, got {smooth!r}"
        )
    return s


def _sgn(v: np.ndarray, smooth: float | None) -> np.ndarray:
    """``sgn(v)`` (0 at 0) or its ``tanh(v / smooth)`` blend."""
    if smooth is None:
        return np.sign(v)
    return np.tanh(v / smooth)


def _halves(v: np.ndarray, smooth: float | None, transition: float) -> tuple[np.ndarray, ...]:
    """(p, n), the switch of a friction at velocity ``v`` split by direction: ``max(s, 0)``
    and ``min(s, 0)`` of ``s = sgn(v)`` (0 at 0) or of its ``tanh(v / smooth)`` blend; with a
    ``transition`` > 0 [rad/s] (and no ``smooth``), Φ(v / transition) and Φ(v / transition) −
    1: the expectations of those of the sign of a velocity whose estimate ``v`` has that error
    std (what a diagnosis fits, :mod:`pfva_dyn.diagnose.library.switching`)."""
    if smooth is None and transition > 0:
        from scipy.special import ndtr

        p = ndtr(np.asarray(v, float) / transition)
        return p, p - 1.0
    s = _sgn(v, smooth)
    return np.maximum(s, 0.0), np.minimum(s, 0.0)


#: The largest travel [in presliding displacements] one block of :func:`presliding_switch`
#: accumulates: exp of it stays within double precision.
_PRESLIDE_BLOCK = 600.0


def presliding_switch(q: Any, displacement: float) -> np.ndarray:
    """The switch u ∈ [0, 1] of a friction with presliding (Dahl's model) along a run.

    After a reversal the friction does not jump: it moves from one level to the other over
    the first few ``displacement`` x_s of travel, du/dq = (1 − u)/x_s moving forwards and
    −u/x_s backwards (Dahl, 1968; the bristles' elastic deflection before they slide). The
    friction is ``fc_pos u + fc_neg (u − 1)``: ``fc_pos`` after a forward slide, ``−fc_neg``
    after a backward one. Exact on the samples (q piecewise linear between them).

    Parameters
    ----------
    q : array_like, shape (T,) or (T, c)
        Angles [rad] at consecutive samples of one run (rows in time order).
    displacement : float > 0
        The presliding displacement x_s [rad].

    Returns
    -------
    numpy.ndarray, shape of ``q``
        u at every sample; the first sample's is saturated in the direction of the run's
        first motion (0.5 where a column never moves).
    """
    xs = float(displacement)
    if not xs > 0:
        raise ValueError(f"presliding_switch: displacement = {displacement!r}; expected > 0")
    q = np.asarray(q, dtype=float)
    if not np.all(np.isfinite(q)):
        raise ValueError("presliding_switch: the angles are not all finite; expected a run's "
                         "angles [rad] at consecutive samples")
    flat = q.ndim == 1
    Q = q[:, None] if flat else q
    T, c = Q.shape
    out = np.empty((T, c))
    for j in range(c):
        d = np.diff(Q[:, j]) / xs
        nz = np.flatnonzero(d)
        u0 = 0.5 if nz.size == 0 else float(d[nz[0]] > 0)
        out[0, j] = u0
        a = np.minimum(np.abs(d), 50.0)   # (a longer step saturates u to double precision)
        # u_i = e^{-a_i} u_{i-1} + b_i, b_i = (1 - e^{-a_i}) [d_i > 0]: in blocks of travel
        # at most _PRESLIDE_BLOCK, u_i = e^{-C_i} (u_start + Σ b_k e^{C_k}), C the travel since
        # the block's start (b ≥ 0: the sum does not cancel)
        b = np.where(d > 0, -np.expm1(-a), 0.0)
        C = np.cumsum(a)
        start = 0
        while start < T - 1:
            base = C[start - 1] if start else 0.0
            stop = int(np.searchsorted(C, base + _PRESLIDE_BLOCK, side="right"))
            stop = min(max(stop, start + 1), T - 1)
            Cb = np.cumsum(a[start:stop])   # (the block's own travel: no rounding of C)
            acc = np.cumsum(b[start:stop] * np.exp(Cb))
            out[start + 1 : stop + 1, j] = np.exp(-Cb) * (out[start, j] + acc)
            start = stop
    np.clip(out, 0.0, 1.0, out=out)
    return out[:, 0] if flat else out


def _real(name: str, value: Any, expected: str) -> float:
    """Convert to a finite float or raise ValueError naming the field and the value."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be {expected}, got {value!r} ({type(value).__name__})")
    x = float(value)
    if not math.isfinite(x):
        raise ValueError(f"{name} must be {expected}, got {value!r}")
    return x


def _nonneg(owner: str, name: str, value: Any, what: str) -> float:
    full = f"{owner}.{name}"
    expected = f"a finite value >= 0 ({what})"
    x = _real(full, value, expected)
    if x < 0.0:
        raise ValueError(f"{full} must be {expected}, got {value!r}")
    return x


def _positive(owner: str, name: str, value: Any, what: str) -> float:
    full = f"{owner}.{name}"
    expected = f"a finite value > 0 ({what})"
    x = _real(full, value, expected)
    if not x > 0.0:
        raise ValueError(f"{full} must be {expected}, got {value!r}")
    return x


def _check_joint(owner: str, joint: Any) -> None:
    if not isinstance(joint, str) or not joint:
        raise ValueError(f"{owner}.joint must be a non-empty joint name, got {joint!r}")


def _check_input(owner: str, input: Any) -> None:
    if input not in ROLES:
        raise ValueError(f"{owner}.input must be one of {ROLES}, got {input!r}")


def _set(obj: Any, name: str, value: Any) -> None:
    object.__setattr__(obj, name, value)


# --------------------------------------------------------------------------------------------
# base class
# --------------------------------------------------------------------------------------------


class Effect(ABC):
    """Base class of input-side effects.

    Attributes
    ----------
    kind : str
        Class attribute naming the effect type (key of :data:`EFFECT_KINDS`).
    joint : str
        URDF joint name the effect is scoped to.
    input : {"va", "fa", "motor"} or None
        Input role; ``None`` when the effect acts on both inputs of a PFVA joint.
    dissipative : bool
        True if the effect can never create energy (``sum(torque * dq) >= 0``).
    param_names : tuple of str
        Names of the ``k`` parameters in :meth:`get_params` order (regressor columns).
    """

    kind: ClassVar[str]
    dissipative: ClassVar[bool] = True
    joint: str
    input: str | None

    # ---- scope ---------------------------------------------------------------------------
    def columns(self, names: Sequence[str]) -> list[int]:
        """Column indices of the inputs the effect acts on.

        Parameters
        ----------
        names : sequence of str, length m

        Returns
        -------
        list of int
            One index (single-input effects) or ``[va, fa]`` (:class:`CoupledViscous`).
        """
        assert self.input is not None
        return [column(names, self.joint, self.input)]

    # ---- evaluation ----------------------------------------------------------------------
    def torque(
        self, q: Any, dq: Any, names: Sequence[str], *, smooth: float | None = None,
        series: bool = False,
    ) -> np.ndarray:
        """Torque the prime movers must add to overcome the effect.

        Parameters
        ----------
        q, dq : array_like, shape (T, m) or (m,)
            Input shaft angles [rad] and velocities [rad/s].
        names : sequence of str, length m
            Input names ``"<joint>.<role>"``.
        smooth : float, optional
            Velocity scale [rad/s] replacing ``sgn(v)`` by ``tanh(v / smooth)``.
        series : bool
            The rows are consecutive samples of one run, in time order: an effect that
            depends on the motion's history (a Coulomb friction's presliding) follows it.
            Otherwise (default) every row is a state of its own.

        Returns
        -------
        numpy.ndarray, shape (T, m) or (m,)
            Torques [N·m]; columns outside the effect's scope are zero.
        """
        q2, v2, names, single = _prepare(q, dq, names)
        smooth = _check_smooth(smooth)
        cols = self.columns(names)
        out = np.zeros_like(v2)
        local = self._series_torque if series else self._local_torque
        out[:, cols] = local(q2[:, cols], v2[:, cols], smooth)
        return out[0] if single else out

    def regressor(
        self, q: Any, dq: Any, names: Sequence[str], *, smooth: float | None = None
    ) -> np.ndarray:
        """Regressor ``Y`` with ``torque = Y @ get_params()``.

        Parameters
        ----------
        q, dq : array_like, shape (T, m) or (m,)
            Input shaft angles [rad] and velocities [rad/s].
        names : sequence of str, length m
            Input names.
        smooth : float, optional
            Same smoothing as in :meth:`torque`.

        Returns
        -------
        numpy.ndarray, shape (T, m, k) or (m, k)
            Rows outside the effect's scope are zero.

        Raises
        ------
        NotImplementedError
            For effects that are not linear in their parameters.
        """
        q2, v2, names, single = _prepare(q, dq, names)
        smooth = _check_smooth(smooth)
        cols = self.columns(names)
        k = len(self.param_names)
        out = np.zeros(v2.shape + (k,))
        out[:, cols, :] = self._local_regressor(q2[:, cols], v2[:, cols], smooth)
        return out[0] if single else out

    @abstractmethod
    def _local_torque(self, q: np.ndarray, v: np.ndarray, smooth: float | None) -> np.ndarray:
        """(T, c) torques on the c scoped columns."""

    def _series_torque(self, q: np.ndarray, v: np.ndarray, smooth: float | None) -> np.ndarray:
        """(T, c) torques on the c scoped columns along a run (rows in time order); the
        same as :meth:`_local_torque` for an effect without history."""
        return self._local_torque(q, v, smooth)

    @abstractmethod
    def _local_regressor(self, q: np.ndarray, v: np.ndarray, smooth: float | None) -> np.ndarray:
        """(T, c, k) regressor on the c scoped columns."""

    # ---- parameters ----------------------------------------------------------------------
    @property
    def param_names(self) -> tuple[str, ...]:
        """Names of the linear parameters, in :meth:`get_params` order."""
        return self._param_names

    _param_names: ClassVar[tuple[str, ...]] = ()

    def get_params(self) -> np.ndarray:
        """Linear parameters, shape (k,), in ``param_names`` order."""
        return np.array([float(getattr(self, n)) for n in self.param_names], dtype=float)

    def _check_param_vector(self, p: Any) -> np.ndarray:
        p = np.asarray(p, dtype=float)
        k = len(self.param_names)
        if p.shape != (k,):
            raise ValueError(
                f"{type(self).__name__}.with_params expects shape ({k},) for "
                f"{self.param_names}, got {p.shape}"
            )
        return p

    def with_params(self, p: Any) -> Effect:
        """New effect with the linear parameters replaced (validated again).

        Parameters
        ----------
        p : array_like, shape (k,)
            Values in ``param_names`` order.

        Returns
        -------
        Effect
            A new object of the same class; ``self`` is unchanged.
        """
        p = self._check_param_vector(p)
        return replace(self, **{n: float(x) for n, x in zip(self.param_names, p, strict=True)})

    # ---- serialisation -------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """JSON/TOML-serialisable description: ``"kind"``, ``"joint"``, ``"input"``, parameters."""
        d: dict[str, Any] = {"kind": self.kind}
        for f in fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            if value is None:
                continue
            if isinstance(value, tuple):
                value = [list(v) if isinstance(v, tuple) else v for v in value]
            d[f.name] = value
        return d
