"""Input-side effects: friction, position ripple, coupled damping and transmission efficiency.

Every effect acts on the prime-mover shafts of a robot. A robot has ``m`` inputs named
``"<joint>.<role>"`` with ``role`` in ``{"va", "fa", "motor"}`` (Velocity Actuator, Force
Actuator of a PFVA, or the single motor of a conventional geared joint), ordered as in a tuple
``names``. Effects are frozen dataclasses with validated parameters.

Conventions
-----------
Sign
    :meth:`Effect.torque` returns the torque ``[N·m]`` that the prime movers must **add** to
    overcome the effect. For friction it has the sign of the shaft velocity, so the power the
    motors spend on it is non-negative, ``sum(torque * dq) >= 0`` (``dissipative = True``).
Zero velocity
    Discontinuous models (:class:`Coulomb`, :class:`Stribeck`) return exactly ``0`` at
    ``dq == 0`` (``sgn(0) = 0``): with a prescribed velocity, the static friction at rest is
    whatever the applied load is and is not modelled here.
Smoothing
    ``smooth=s`` (velocity scale ``[rad/s]``, ``s > 0``) replaces ``sgn(v)`` by ``tanh(v / s)``,
    which keeps asymmetric levels (the positive level is weighted by ``max(tanh, 0)``, the
    negative one by ``min(tanh, 0)``) and keeps the effect dissipative. Effects without a sign
    function (viscous, ripple, coupled viscous, continuous Stribeck, which is already continuous)
    ignore it.
Regressors
    For effects linear in their parameters, ``regressor(q, dq, names) @ get_params()`` equals
    ``torque(q, dq, names)``; structural parameters (Stribeck velocities and exponent, continuous
    Stribeck ``n`` and ``v_c``, ripple harmonic numbers, gear ratios ``g_kv``/``g_kf``) are held
    fixed and are not in ``param_names``.
Efficiency
    :class:`Efficiency` is not a torque on its own: it maps a lossless transmitted torque to the
    prime-mover torque with :meth:`Efficiency.apply`.

Serialisation
-------------
:meth:`Effect.to_dict` returns plain ``str``/``float``/``int``/``list`` values (JSON and TOML
safe, never ``None``); :func:`effect_from_dict` dispatches on ``"kind"``. Because TOML has no null,
the ``"input"`` key is omitted for :class:`CoupledViscous`, whose ``input`` is ``None``.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, fields, replace
from dataclasses import field as dc_field
from typing import Any, ClassVar

import numpy as np

__all__ = [
    "ROLES",
    "PROTOTYPE_FA_FRICTION",
    "Effect",
    "Viscous",
    "Coulomb",
    "Stribeck",
    "ContinuousStribeck",
    "PositionRipple",
    "CoupledViscous",
    "Efficiency",
    "column",
    "total_torque",
    "effect_from_dict",
    "EFFECT_KINDS",
    "MODEL_EFFECT_KINDS",
    "LINK_KINDS",
    "Offset",
    "Payload",
    "InertialDelta",
    "RatioError",
    "model_effect_from_dict",
]

#: Allowed input roles: PFVA Velocity Actuator, PFVA Force Actuator, single-input gear motor.
ROLES: tuple[str, ...] = ("va", "fa", "motor")

#: Friction identified on the prototype's FA shaft (dissertation Table 7.2 and Sec. 7.2.1).
#: Levels are magnitudes [N·m]; viscous [N·m·s/rad]; Stribeck (critical) velocities are
#: magnitudes [rad/s] (the table lists the negative one as -1.0472). The Coulomb levels are the
#: "after break-away" values of the text (0.4792 and 0.5804 N·m).
PROTOTYPE_FA_FRICTION: dict[str, float] = {
    "fs_pos": 1.008,
    "fs_neg": 0.9705,
    "fc_pos": 0.4792,
    "fc_neg": 0.5804,
    "b": 0.002,
    "b_neg": 0.0021,
    "vs_pos": 1.5708,
    "vs_neg": 1.0472,
}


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
        self, q: Any, dq: Any, names: Sequence[str], *, smooth: float | None = None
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

        Returns
        -------
        numpy.ndarray, shape (T, m) or (m,)
            Torques [N·m]; columns outside the effect's scope are zero.
        """
        q2, v2, names, single = _prepare(q, dq, names)
        smooth = _check_smooth(smooth)
        cols = self.columns(names)
        out = np.zeros_like(v2)
        out[:, cols] = self._local_torque(q2[:, cols], v2[:, cols], smooth)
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


# --------------------------------------------------------------------------------------------
# linear single-input effects
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Viscous(Effect):
    """Viscous friction on one input, ``tau = b * dphi``.

    Parameters
    ----------
    joint : str
        URDF joint name.
    input : {"va", "fa", "motor"}
        Input role.
    b : float
        Viscous coefficient [N·m·s/rad], ``>= 0``.

    Notes
    -----
    Linear, ``param_names = ("b",)``.
    """

    kind: ClassVar[str] = "viscous"
    _param_names: ClassVar[tuple[str, ...]] = ("b",)

    joint: str
    input: str
    b: float = 0.0

    def __post_init__(self) -> None:
        _check_joint("Viscous", self.joint)
        _check_input("Viscous", self.input)
        _set(self, "b", _nonneg("Viscous", "b", self.b, "viscous coefficient [N·m·s/rad]"))

    def _local_torque(self, q: np.ndarray, v: np.ndarray, smooth: float | None) -> np.ndarray:
        return self.b * v

    def _local_regressor(self, q: np.ndarray, v: np.ndarray, smooth: float | None) -> np.ndarray:
        return v[..., None]


@dataclass(frozen=True)
class Coulomb(Effect):
    """Coulomb friction with optional asymmetric levels.

    ``tau = fc_pos`` for ``dphi > 0``, ``-fc_neg`` for ``dphi < 0`` and ``0`` at ``dphi == 0``.
    With ``smooth``: ``tau = fc_pos * max(s, 0) + fc_neg * min(s, 0)``, ``s = tanh(dphi/smooth)``.

    Parameters
    ----------
    joint : str
        URDF joint name.
    input : {"va", "fa", "motor"}
        Input role.
    fc_pos : float
        Level for positive velocity [N·m], ``>= 0``.
    fc_neg : float, optional
        Magnitude of the level for negative velocity [N·m], ``>= 0``; defaults to ``fc_pos``.

    Notes
    -----
    Linear, ``param_names = ("fc_pos", "fc_neg")``, regressor ``[max(s, 0), min(s, 0)]``.
    """

    kind: ClassVar[str] = "coulomb"
    _param_names: ClassVar[tuple[str, ...]] = ("fc_pos", "fc_neg")

    joint: str
    input: str
    fc_pos: float = 0.0
    fc_neg: float | None = None

    def __post_init__(self) -> None:
        _check_joint("Coulomb", self.joint)
        _check_input("Coulomb", self.input)
        fp = _nonneg("Coulomb", "fc_pos", self.fc_pos, "Coulomb level magnitude [N·m]")
        fn = (
            fp
            if self.fc_neg is None
            else _nonneg("Coulomb", "fc_neg", self.fc_neg, "Coulomb level magnitude [N·m]")
        )
        _set(self, "fc_pos", fp)
        _set(self, "fc_neg", fn)

    def _local_regressor(self, q: np.ndarray, v: np.ndarray, smooth: float | None) -> np.ndarray:
        s = _sgn(v, smooth)
        return np.stack([np.maximum(s, 0.0), np.minimum(s, 0.0)], axis=-1)

    def _local_torque(self, q: np.ndarray, v: np.ndarray, smooth: float | None) -> np.ndarray:
        s = _sgn(v, smooth)
        return self.fc_pos * np.maximum(s, 0.0) + self.fc_neg * np.minimum(s, 0.0)


@dataclass(frozen=True)
class Stribeck(Effect):
    """Static Stribeck friction (Eq. 6.34 style), asymmetric.

    For ``v = dphi``::

        v > 0:  tau =  fc_pos + (fs_pos - fc_pos) exp(-|v / vs_pos|**delta) + b * v
        v < 0:  tau = -fc_neg - (fs_neg - fc_neg) exp(-|v / vs_neg|**delta) + b_neg * v
        v = 0:  tau = 0

    so ``tau(0+) = fs_pos`` (stiction), ``tau(0-) = -fs_neg`` and ``tau -> ±fc + b v`` at high
    speed. With ``smooth`` the ``v > 0`` and ``v < 0`` branches are weighted by ``max(s, 0)`` and
    ``min(s, 0)``, ``s = tanh(v / smooth)``.

    Parameters
    ----------
    joint : str
        URDF joint name.
    input : {"va", "fa", "motor"}
        Input role.
    fs_pos : float
        Stiction level, positive direction [N·m], ``>= 0``.
    fc_pos : float
        Coulomb level, positive direction [N·m], ``>= 0``.
    vs_pos : float
        Stribeck velocity, positive direction [rad/s], ``> 0``.
    b : float, default 0
        Viscous coefficient [N·m·s/rad] for ``v > 0`` (and for ``v < 0`` unless ``b_neg``).
    fs_neg, fc_neg, vs_neg : float, optional
        Magnitudes for the negative direction; default to the positive ones.
    delta : float, default 2
        Shape exponent, ``> 0`` (2 = Gaussian, 1 = exponential).
    b_neg : float, optional
        Viscous coefficient for ``v < 0`` [N·m·s/rad]; defaults to ``b``. (Extension of the
        brief's signature so that Table 7.2's 0.002/0.0021 can be represented.)

    Notes
    -----
    Linear in ``param_names = ("fc_pos", "fc_neg", "fs_pos", "fs_neg", "b", "b_neg")`` for
    fixed ``vs_pos``, ``vs_neg`` and ``delta``, with regressor columns
    ``[p (1 - e_p), n (1 - e_n), p e_p, n e_n, max(v, 0), min(v, 0)]`` where
    ``p = max(s, 0)``, ``n = min(s, 0)``, ``e_x = exp(-|v / vs_x|**delta)``. The Stribeck
    velocities are fitted elsewhere (nonlinear identification).
    """

    kind: ClassVar[str] = "stribeck"
    _param_names: ClassVar[tuple[str, ...]] = ("fc_pos", "fc_neg", "fs_pos", "fs_neg", "b", "b_neg")

    joint: str
    input: str
    fs_pos: float = 0.0
    fc_pos: float = 0.0
    vs_pos: float = 1.0
    b: float = 0.0
    fs_neg: float | None = None
    fc_neg: float | None = None
    vs_neg: float | None = None
    delta: float = 2.0
    b_neg: float | None = None

    def __post_init__(self) -> None:
        o = "Stribeck"
        _check_joint(o, self.joint)
        _check_input(o, self.input)
        lvl = "friction level magnitude [N·m]"
        vel = "Stribeck velocity magnitude [rad/s]"
        visc = "viscous coefficient [N·m·s/rad]"
        fs_pos = _nonneg(o, "fs_pos", self.fs_pos, lvl)
        fc_pos = _nonneg(o, "fc_pos", self.fc_pos, lvl)
        vs_pos = _positive(o, "vs_pos", self.vs_pos, vel)
        b = _nonneg(o, "b", self.b, visc)
        _set(self, "fs_pos", fs_pos)
        _set(self, "fc_pos", fc_pos)
        _set(self, "vs_pos", vs_pos)
        _set(self, "b", b)
        _set(
            self,
            "fs_neg",
            fs_pos if self.fs_neg is None else _nonneg(o, "fs_neg", self.fs_neg, lvl),
        )
        _set(
            self,
            "fc_neg",
            fc_pos if self.fc_neg is None else _nonneg(o, "fc_neg", self.fc_neg, lvl),
        )
        _set(
            self,
            "vs_neg",
            vs_pos if self.vs_neg is None else _positive(o, "vs_neg", self.vs_neg, vel),
        )
        _set(self, "b_neg", b if self.b_neg is None else _nonneg(o, "b_neg", self.b_neg, visc))
        _set(self, "delta", _positive(o, "delta", self.delta, "Stribeck shape exponent"))

    @classmethod
    def prototype_fa(cls, joint: str, input: str = "fa", *, delta: float = 2.0) -> Stribeck:
        """Stribeck friction identified on the prototype's FA (Table 7.2).

        Stiction +1.008 / -0.9705 N·m, Coulomb 0.4792 / 0.5804 N·m, viscous 0.002 / 0.0021
        N·m·s/rad, Stribeck velocity 1.5708 / 1.0472 rad/s (see :data:`PROTOTYPE_FA_FRICTION`).

        Parameters
        ----------
        joint : str
            URDF joint name.
        input : {"va", "fa", "motor"}, default "fa"
            Input role.
        delta : float, default 2
            Shape exponent (not identified in the source).

        Returns
        -------
        Stribeck
        """
        return cls(joint=joint, input=input, delta=delta, **PROTOTYPE_FA_FRICTION)

    def _parts(self, v: np.ndarray, smooth: float | None) -> tuple[np.ndarray, ...]:
        s = _sgn(v, smooth)
        a = np.abs(v)
        e_p = np.exp(-((a / self.vs_pos) ** self.delta))
        e_n = np.exp(-((a / self.vs_neg) ** self.delta))
        return np.maximum(s, 0.0), np.minimum(s, 0.0), e_p, e_n

    def _local_torque(self, q: np.ndarray, v: np.ndarray, smooth: float | None) -> np.ndarray:
        p, n, e_p, e_n = self._parts(v, smooth)
        pos = self.fc_pos + (self.fs_pos - self.fc_pos) * e_p
        neg = self.fc_neg + (self.fs_neg - self.fc_neg) * e_n
        return p * pos + n * neg + self.b * np.maximum(v, 0.0) + self.b_neg * np.minimum(v, 0.0)

    def _local_regressor(self, q: np.ndarray, v: np.ndarray, smooth: float | None) -> np.ndarray:
        p, n, e_p, e_n = self._parts(v, smooth)
        cols = [p * (1.0 - e_p), n * (1.0 - e_n), p * e_p, n * e_n]
        cols += [np.maximum(v, 0.0), np.minimum(v, 0.0)]
        return np.stack(cols, axis=-1)


@dataclass(frozen=True)
class ContinuousStribeck(Effect):
    """Continuous Stribeck friction (Eq. 6.35, after Majd and Simaan 1995; design note §3).

    ``tau(v) = b v + [tau_c + sigma exp(-|v|/v_c) - (sigma + tau_c) exp(-n |v|/v_c)] sgn(v)``.
    The bracket vanishes at ``v = 0``, so the model is continuous (and Lipschitz) at zero;
    ``smooth`` is ignored. Its peak is below ``sigma + tau_c``: for the defaults it is
    about 0.9498 N·m at ``|v| ≈ 0.0019`` rad/s; for ``b = 0`` the peak is at
    ``|v|/v_c = ln(n (sigma + tau_c) / sigma) / (n - 1)``.

    Parameters
    ----------
    joint : str
        URDF joint name.
    input : {"va", "fa", "motor"}
        Input role.
    b : float, default 0.05
        Viscous coefficient [N·m·s/rad], ``>= 0``.
    tau_c : float, default 0.5
        Coulomb level [N·m], ``>= 0``.
    sigma : float, default 0.6858
        Stribeck hump amplitude [N·m], ``>= 0``.
    n : float, default 10
        Sharpness, ``>= 1`` (the bracket is then non-negative, hence dissipative).
    v_c : float, default 0.006
        Critical velocity [rad/s], ``> 0``.

    Notes
    -----
    Linear in ``param_names = ("b", "tau_c", "sigma")`` for fixed ``n`` and ``v_c``; regressor
    ``[v, sgn(v)(1 - e^(-n x)), sgn(v)(e^(-x) - e^(-n x))]`` with ``x = |v|/v_c``.
    """

    kind: ClassVar[str] = "continuous_stribeck"
    _param_names: ClassVar[tuple[str, ...]] = ("b", "tau_c", "sigma")

    joint: str
    input: str
    b: float = 0.05
    tau_c: float = 0.5
    sigma: float = 0.6858
    n: float = 10.0
    v_c: float = 0.006

    def __post_init__(self) -> None:
        o = "ContinuousStribeck"
        _check_joint(o, self.joint)
        _check_input(o, self.input)
        _set(self, "b", _nonneg(o, "b", self.b, "viscous coefficient [N·m·s/rad]"))
        _set(self, "tau_c", _nonneg(o, "tau_c", self.tau_c, "Coulomb level [N·m]"))
        _set(self, "sigma", _nonneg(o, "sigma", self.sigma, "Stribeck amplitude [N·m]"))
        _set(self, "v_c", _positive(o, "v_c", self.v_c, "critical velocity [rad/s]"))
        n = _real(f"{o}.n", self.n, "a finite value >= 1 (sharpness)")
        if n < 1.0:
            raise ValueError(f"{o}.n must be a finite value >= 1 (sharpness), got {self.n!r}")
        _set(self, "n", n)

    def _basis(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s = np.sign(v)
        x = np.abs(v) / self.v_c
        e1 = np.exp(-x)
        en = np.exp(-self.n * x)
        return s, e1, en

    def _local_torque(self, q: np.ndarray, v: np.ndarray, smooth: float | None) -> np.ndarray:
        s, e1, en = self._basis(v)
        return self.b * v + (self.tau_c + self.sigma * e1 - (self.sigma + self.tau_c) * en) * s

    def _local_regressor(self, q: np.ndarray, v: np.ndarray, smooth: float | None) -> np.ndarray:
        s, e1, en = self._basis(v)
        return np.stack([v, s * (1.0 - en), s * (e1 - en)], axis=-1)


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


# --------------------------------------------------------------------------------------------
# two-input effect
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CoupledViscous(Effect):
    """Viscous damper on a PFVA gear-train component (Eq. 6.16-6.22), acting on both inputs.

    The component turns at ``w = g_kv dphi_v + g_kf dphi_f``; a damper ``b_k`` on it reflects to
    the inputs as ``[tau_v, tau_f] = B [dphi_v, dphi_f]`` with
    ``B = b_k [[g_kv², g_kv g_kf], [g_kv g_kf, g_kf²]]`` (rank one, PSD). This is how the VA's
    velocity drags the FA. A general symmetric PSD matrix can be given with :meth:`from_matrix`.

    Parameters
    ----------
    joint : str
        URDF joint name of the PFVA; acts on inputs ``"<joint>.va"`` and ``"<joint>.fa"``.
    b_k : float, default 0
        Damping of the component [N·m·s/rad], ``>= 0``.
    g_kv, g_kf : float, default 0
        Velocity ratios of the component to the VA and FA shafts [-].
    matrix : tuple of tuple of float, optional
        General 2×2 damping matrix [N·m·s/rad] (``[[B_vv, B_vf], [B_fv, B_ff]]``); use
        :meth:`from_matrix`. Exclusive with non-zero ``b_k``, ``g_kv``, ``g_kf``.

    Notes
    -----
    ``input`` is ``None``. Rank-one form: linear in ``param_names = ("b_k",)``. Matrix form:
    linear in ``("B_vv", "B_vf", "B_ff")``.
    """

    kind: ClassVar[str] = "coupled_viscous"
    input: ClassVar[None] = None  # type: ignore[misc]

    joint: str
    b_k: float = 0.0
    g_kv: float = 0.0
    g_kf: float = 0.0
    matrix: tuple[tuple[float, float], tuple[float, float]] | None = None

    def __post_init__(self) -> None:
        o = "CoupledViscous"
        _check_joint(o, self.joint)
        _set(self, "b_k", _nonneg(o, "b_k", self.b_k, "damping coefficient [N·m·s/rad]"))
        _set(self, "g_kv", _real(f"{o}.g_kv", self.g_kv, "a finite velocity ratio"))
        _set(self, "g_kf", _real(f"{o}.g_kf", self.g_kf, "a finite velocity ratio"))
        if self.matrix is None:
            return
        if self.b_k != 0.0 or self.g_kv != 0.0 or self.g_kf != 0.0:
            raise ValueError(
                f"{o}: give either (b_k, g_kv, g_kf) or matrix, not both; got b_k={self.b_k!r}, "
                f"g_kv={self.g_kv!r}, g_kf={self.g_kf!r} and matrix={self.matrix!r}"
            )
        try:
            B = np.asarray(self.matrix, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(
                f"{o}.matrix must be a 2x2 numeric matrix, got {self.matrix!r}"
            ) from None
        if B.shape != (2, 2) or not np.all(np.isfinite(B)):
            raise ValueError(f"{o}.matrix must be a finite 2x2 matrix, got {self.matrix!r}")
        scale = max(1.0, float(np.max(np.abs(B))))
        if abs(B[0, 1] - B[1, 0]) > 1e-12 * scale:
            raise ValueError(
                f"{o}.matrix must be symmetric, got B_vf={float(B[0, 1])!r} != "
                f"B_fv={float(B[1, 0])!r}"
            )
        B = 0.5 * (B + B.T)
        eig = np.linalg.eigvalsh(B)
        if eig[0] < -1e-12 * scale:
            raise ValueError(
                f"{o}.matrix must be positive semidefinite (dissipative), got eigenvalue "
                f"{float(eig[0])!r} < 0 (eigenvalues {eig.tolist()})"
            )
        _set(self, "matrix", ((float(B[0, 0]), float(B[0, 1])), (float(B[1, 0]), float(B[1, 1]))))

    @classmethod
    def from_matrix(cls, joint: str, B: Any) -> CoupledViscous:
        """General symmetric PSD damping matrix on the joint's (VA, FA) inputs.

        Parameters
        ----------
        joint : str
            URDF joint name.
        B : array_like, shape (2, 2)
            Damping matrix [N·m·s/rad], symmetric positive semidefinite.

        Returns
        -------
        CoupledViscous

        Raises
        ------
        ValueError
            If ``B`` is not 2×2, not symmetric, or has a negative eigenvalue (named).
        """
        try:
            arr = np.asarray(B, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(
                f"CoupledViscous.matrix must be a 2x2 numeric matrix, got {B!r}"
            ) from None
        if arr.shape != (2, 2):
            raise ValueError(f"CoupledViscous.matrix must have shape (2, 2), got {arr.shape}")
        return cls(joint=joint, matrix=(tuple(arr[0].tolist()), tuple(arr[1].tolist())))  # type: ignore[arg-type]

    @property
    def damping_matrix(self) -> np.ndarray:
        """The 2×2 damping matrix ``B`` [N·m·s/rad] on ``(dphi_v, dphi_f)``."""
        if self.matrix is not None:
            return np.array(self.matrix, dtype=float)
        g = np.array([self.g_kv, self.g_kf])
        return self.b_k * np.outer(g, g)

    def columns(self, names: Sequence[str]) -> list[int]:
        """``[index of "<joint>.va", index of "<joint>.fa"]``."""
        return [column(names, self.joint, "va"), column(names, self.joint, "fa")]

    @property
    def param_names(self) -> tuple[str, ...]:
        """``("b_k",)`` (rank-one form) or ``("B_vv", "B_vf", "B_ff")`` (matrix form)."""
        return ("b_k",) if self.matrix is None else ("B_vv", "B_vf", "B_ff")

    def get_params(self) -> np.ndarray:
        """``[b_k]`` or ``[B_vv, B_vf, B_ff]`` [N·m·s/rad]."""
        if self.matrix is None:
            return np.array([self.b_k])
        B = self.matrix
        return np.array([B[0][0], B[0][1], B[1][1]], dtype=float)

    def with_params(self, p: Any) -> CoupledViscous:
        """New damper with ``b_k`` (rank one) or the matrix entries replaced."""
        p = self._check_param_vector(p)
        if self.matrix is None:
            return replace(self, b_k=float(p[0]))
        return type(self).from_matrix(self.joint, [[p[0], p[1]], [p[1], p[2]]])

    def _local_torque(self, q: np.ndarray, v: np.ndarray, smooth: float | None) -> np.ndarray:
        return v @ self.damping_matrix  # B symmetric

    def _local_regressor(self, q: np.ndarray, v: np.ndarray, smooth: float | None) -> np.ndarray:
        if self.matrix is None:
            w = self.g_kv * v[:, 0] + self.g_kf * v[:, 1]
            return np.stack([self.g_kv * w, self.g_kf * w], axis=-1)[..., None]
        zero = np.zeros_like(v[:, 0])
        row_v = np.stack([v[:, 0], v[:, 1], zero], axis=-1)
        row_f = np.stack([zero, v[:, 0], v[:, 1]], axis=-1)
        return np.stack([row_v, row_f], axis=1)

    def to_dict(self) -> dict[str, Any]:
        """``{"kind", "joint", "b_k", "g_kv", "g_kf"}`` or ``{"kind", "joint", "matrix"}``.

        ``"input"`` is omitted (it is ``None``, which TOML cannot store).
        """
        d: dict[str, Any] = {"kind": self.kind, "joint": self.joint}
        if self.matrix is None:
            d.update(b_k=self.b_k, g_kv=self.g_kv, g_kf=self.g_kf)
        else:
            d["matrix"] = [list(r) for r in self.matrix]
        return d


# --------------------------------------------------------------------------------------------
# efficiency
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Efficiency(Effect):
    """Power-flow-dependent transmission efficiency on one input.

    Maps the lossless transmitted torque ``tau_tr`` of an input to its prime-mover torque:
    ``tau_tr / eta_forward`` where the input drives (``tau_tr * dphi > 0``) and
    ``tau_tr * eta_backdrive`` where it is driven (``tau_tr * dphi < 0``). Convention: when
    ``tau_tr * dphi == 0`` (in particular at ``dphi == 0``, holding a load) the forward
    efficiency is used, which is the conservative choice for motor sizing. (The dissertation's
    simplified form instead multiplies static loads by the backdriving efficiency; that is not
    this class.)

    Parameters
    ----------
    joint : str
        URDF joint name.
    input : {"va", "fa", "motor"}
        Input role.
    eta_forward : float
        Forward (driving) efficiency, ``0 < eta <= 1``.
    eta_backdrive : float
        Backdriving (driven) efficiency, ``0 < eta <= 1``.

    Notes
    -----
    Use :meth:`apply`; :meth:`torque` raises ``TypeError`` and :meth:`regressor` raises
    ``NotImplementedError``. Never creates energy: ``apply(tau, dq) * dq >= tau * dq``.
    """

    kind: ClassVar[str] = "efficiency"
    _param_names: ClassVar[tuple[str, ...]] = ("eta_forward", "eta_backdrive")

    joint: str
    input: str
    eta_forward: float = 1.0
    eta_backdrive: float = 1.0

    def __post_init__(self) -> None:
        o = "Efficiency"
        _check_joint(o, self.joint)
        _check_input(o, self.input)
        for name in ("eta_forward", "eta_backdrive"):
            val = getattr(self, name)
            expected = "an efficiency in (0, 1]"
            x = _real(f"{o}.{name}", val, expected)
            if not 0.0 < x <= 1.0:
                raise ValueError(f"{o}.{name} must be {expected}, got {val!r}")
            _set(self, name, x)

    @staticmethod
    def _arrays(tau_tr: Any, dq_input: Any) -> tuple[np.ndarray, np.ndarray]:
        tau = np.asarray(tau_tr, dtype=float)
        dq = np.asarray(dq_input, dtype=float)
        if tau.shape != dq.shape:
            raise ValueError(
                f"tau_tr and dq_input must have the same shape, got {tau.shape} and {dq.shape}"
            )
        return tau, dq

    def driving(self, tau_tr: Any, dq_input: Any) -> np.ndarray:
        """Mask of samples where the input drives (``tau_tr * dq >= 0``), shape (T,)."""
        tau, dq = self._arrays(tau_tr, dq_input)
        return tau * dq >= 0.0

    def apply(self, tau_tr: Any, dq_input: Any) -> np.ndarray:
        """Prime-mover torque for a lossless transmitted torque.

        Parameters
        ----------
        tau_tr : array_like, shape (T,)
            Lossless torque the input transmits [N·m].
        dq_input : array_like, shape (T,)
            Input shaft velocity [rad/s].

        Returns
        -------
        numpy.ndarray, shape (T,)
            ``tau_tr / eta_forward`` where ``tau_tr * dq >= 0``, else ``tau_tr * eta_backdrive``.
        """
        tau, dq = self._arrays(tau_tr, dq_input)
        return np.where(tau * dq < 0.0, tau * self.eta_backdrive, tau / self.eta_forward)

    def loss(self, tau_tr: Any, dq_input: Any) -> np.ndarray:
        """Torque lost in the transmission, ``apply(tau_tr, dq) - tau_tr`` [N·m], shape (T,)."""
        tau, _ = self._arrays(tau_tr, dq_input)
        return self.apply(tau_tr, dq_input) - tau

    def _needs_tau(self) -> str:
        return (
            f"Efficiency on {self.joint}.{self.input} needs the transmitted torque: use "
            f"apply(tau_tr, dq_input) instead of torque()/regressor()"
        )

    def torque(
        self, q: Any, dq: Any, names: Sequence[str], *, smooth: float | None = None
    ) -> np.ndarray:
        """Not available: raises ``TypeError`` (use :meth:`apply`)."""
        raise TypeError(self._needs_tau())

    def regressor(
        self, q: Any, dq: Any, names: Sequence[str], *, smooth: float | None = None
    ) -> np.ndarray:
        """Not available: raises ``NotImplementedError`` (use :meth:`apply`)."""
        raise NotImplementedError(self._needs_tau())

    def _local_torque(self, q: np.ndarray, v: np.ndarray, smooth: float | None) -> np.ndarray:
        raise TypeError(self._needs_tau())  # pragma: no cover

    def _local_regressor(self, q: np.ndarray, v: np.ndarray, smooth: float | None) -> np.ndarray:
        raise NotImplementedError(self._needs_tau())  # pragma: no cover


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


# --------------------------------------------------------------------------------------------
# model-level effects: a sensor offset, link-model changes, a ratio error (the kinds that
# pfva_dyn.identification adds besides the input-side effects above)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Offset:
    """Constant torque bias on one input (sensor offset), ``tau = c`` [N·m].

    Acts like an effect of :mod:`pfva_dyn.effects` (``torque``/``regressor``/``to_dict``), so it
    can sit in ``robot.effects``. Not dissipative.
    """

    joint: str
    input: str
    c: float = 0.0
    kind: str = dc_field(default="offset", init=False)
    dissipative = False

    @property
    def param_names(self) -> tuple[str, ...]:
        """``("c",)``."""
        return ("c",)

    def get_params(self) -> np.ndarray:
        """``[c]``."""
        return np.array([self.c])

    def with_params(self, p: Any) -> Offset:
        """New offset with ``c = p[0]``."""
        return replace(self, c=float(np.asarray(p, float).ravel()[0]))

    def torque(self, q: Any, dq: Any, names: Sequence[str], *, smooth: float | None = None
               ) -> np.ndarray:
        """(T, m) or (m,): ``c`` on the scoped input, 0 elsewhere."""
        q = np.asarray(q, float)
        out = np.zeros_like(q)
        out[..., column(names, self.joint, self.input)] = self.c
        return out

    def regressor(self, q: Any, dq: Any, names: Sequence[str], *, smooth: float | None = None
                  ) -> np.ndarray:
        """(T, m, 1) or (m, 1)."""
        q = np.asarray(q, float)
        out = np.zeros(q.shape + (1,))
        out[..., column(names, self.joint, self.input), 0] = 1.0
        return out

    def to_dict(self) -> dict[str, Any]:
        """``{"kind": "offset", "joint", "input", "c"}``."""
        return {"kind": "offset", "joint": self.joint, "input": self.input, "c": float(self.c)}


@dataclass(frozen=True)
class Payload:
    """An unmodelled point mass at a frame's origin (changes the link model).

    Parameters
    ----------
    frame : str
        Frame of the model; the mass is added to its parent joint's link.
    mass : float
        [kg] (may be negative for a mass the model has too much of).
    joint : str
        Parent joint (filled by :func:`apply_effects` if empty).
    """

    frame: str
    mass: float
    joint: str = ""
    input: str = "joint"
    kind: str = dc_field(default="payload", init=False)

    def to_dict(self) -> dict[str, Any]:
        """``{"kind": "payload", "frame", "mass", "joint"}``."""
        return {"kind": "payload", "frame": self.frame, "mass": float(self.mass),
                "joint": self.joint}


@dataclass(frozen=True)
class InertialDelta:
    """Change of one link's dynamic parameters (Pinocchio order: m, m c (3), I at the joint
    origin: Ixx, Ixy, Iyy, Ixz, Iyz, Izz) [kg, kg·m, kg·m²]."""

    joint: str
    delta: tuple[float, ...]
    input: str = "joint"
    kind: str = dc_field(default="inertial", init=False)

    def to_dict(self) -> dict[str, Any]:
        """``{"kind": "inertial", "joint", "delta": [10 floats]}``."""
        return {"kind": "inertial", "joint": self.joint, "delta": [float(x) for x in self.delta]}


@dataclass(frozen=True)
class RatioError:
    """A transmission ratio differing from the model: the input's velocity ratio is
    ``factor`` times the nominal one (back-end ratio of a PFVA input; 1/reduction of a Gear)."""

    joint: str
    input: str
    factor: float
    kind: str = dc_field(default="ratio", init=False)

    def to_dict(self) -> dict[str, Any]:
        """``{"kind": "ratio", "joint", "input", "factor"}``."""
        return {"kind": "ratio", "joint": self.joint, "input": self.input,
                "factor": float(self.factor)}




LINK_KINDS = ("payload", "inertial")
MODEL_EFFECT_KINDS: dict[str, type] = {"offset": Offset, "payload": Payload,
                                       "inertial": InertialDelta, "ratio": RatioError}


def model_effect_from_dict(d: Mapping[str, Any]) -> Any:
    """Rebuild any effect of a saved model: the input-side kinds of :data:`EFFECT_KINDS`
    (via :func:`effect_from_dict`) and the model-level kinds of :data:`MODEL_EFFECT_KINDS`
    (``offset``, ``payload``, ``inertial``, ``ratio``).

    Raises
    ------
    ValueError
        Unknown kind or keys, naming the kind and the allowed keys.
    """
    kind = d.get("kind") if isinstance(d, Mapping) else None
    if kind not in MODEL_EFFECT_KINDS:
        if kind not in EFFECT_KINDS:
            raise ValueError(f"unknown effect kind {kind!r}; known kinds: "
                             f"{sorted(EFFECT_KINDS) + sorted(MODEL_EFFECT_KINDS)}")
        return effect_from_dict(d)
    cls = MODEL_EFFECT_KINDS[kind]
    kw = {k: v for k, v in d.items() if k != "kind"}
    allowed = {f.name for f in fields(cls) if f.init}
    unknown = sorted(set(kw) - allowed)
    if unknown:
        raise ValueError(f"unknown keys {unknown} for effect kind {kind!r}; "
                         f"allowed: {sorted(allowed)}")
    if "delta" in kw:
        kw["delta"] = tuple(float(x) for x in kw["delta"])
        if len(kw["delta"]) != 10:
            raise ValueError(f"inertial effect of {kw.get('joint')!r}: delta has "
                             f"{len(kw['delta'])} values; expected 10 (Pinocchio order)")
    try:
        return cls(**kw)
    except TypeError as exc:
        raise ValueError(f"cannot build effect kind {kind!r} from {dict(d)!r}: {exc}") from None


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
        return CoupledViscous.from_matrix(kw["joint"], kw["matrix"])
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

    Returns
    -------
    numpy.ndarray, shape (T, m) or (m,)
        Total torque [N·m] the prime movers must add.
    """
    q2, v2, names, single = _prepare(q, dq, names)
    smooth = _check_smooth(smooth)
    out = np.zeros_like(v2)
    for e in effects:
        out += e.torque(q2, v2, names, smooth=smooth)
    return out[0] if single else out
