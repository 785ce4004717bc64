"""Friction effects: viscous, Coulomb, Stribeck (discontinuous and continuous).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .base import (
    Effect,
    _check_input,
    _check_joint,
    _halves,
    _nonneg,
    _positive,
    _real,
    _set,
    presliding_switch,
)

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
    With a ``transition`` σ > 0: ``tau = fc_pos Φ(dphi/σ) + fc_neg (Φ(dphi/σ) − 1)``, the
    expected friction given a velocity estimate with error std σ (a diagnosis saves its run's;
    a velocity at rest estimated as ±1e-8 rad/s is then no full reversal of the friction).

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
    transition : float, default 0
        Velocity scale σ of the switch [rad/s], ``>= 0`` (0: the hard sign).
    presliding : float, default 0
        Presliding displacement x_s [rad], ``>= 0``: after a reversal the friction moves
        from one level to the other over the first few x_s of travel (Dahl's model,
        :func:`~.base.presliding_switch`) instead of switching with the velocity's sign; it
        replaces the ``transition``. It depends on the angle's history: evaluated on a run
        (rows in time order), the switch starts saturated in the direction of the first
        motion. Only torques along a run (``series=True``: a run's prediction) follow it;
        states of their own (a single sample, a simulation step, a batch of configurations)
        get the switch of the velocity, the limit x_s → 0, which is what a simulation of the
        model uses.

    Notes
    -----
    Linear, ``param_names = ("fc_pos", "fc_neg")``, regressor ``[max(s, 0), min(s, 0)]``
    (``[Φ, Φ − 1]`` with a transition, ``[u, u − 1]`` with presliding). With presliding the
    friction is not dissipative at every instant: just after a reversal the bristles give
    back what their deflection stored.
    """

    kind: ClassVar[str] = "coulomb"
    _param_names: ClassVar[tuple[str, ...]] = ("fc_pos", "fc_neg")

    joint: str
    input: str
    fc_pos: float = 0.0
    fc_neg: float | None = None
    transition: float = 0.0
    presliding: float = 0.0

    def __post_init__(self) -> None:
        _check_joint("Coulomb", self.joint)
        _set(self, "transition", _nonneg("Coulomb", "transition", self.transition,
                                         "velocity scale of the switch [rad/s]"))
        _set(self, "presliding", _nonneg("Coulomb", "presliding", self.presliding,
                                         "presliding displacement [rad]"))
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
        return np.stack(_halves(v, smooth, self.transition), axis=-1)

    def _local_torque(self, q: np.ndarray, v: np.ndarray, smooth: float | None) -> np.ndarray:
        p, n = _halves(v, smooth, self.transition)
        return self.fc_pos * p + self.fc_neg * n

    def _series_torque(self, q: np.ndarray, v: np.ndarray, smooth: float | None) -> np.ndarray:
        if not (self.presliding > 0 and smooth is None and q.shape[0] > 1):
            return self._local_torque(q, v, smooth)
        u = presliding_switch(q, self.presliding)
        return self.fc_pos * u + self.fc_neg * (u - 1.0)

    def to_dict(self) -> dict[str, object]:
        d = super().to_dict()
        if not self.presliding:   # (files without presliding read as before)
            d.pop("presliding", None)
        return d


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
    transition : float, default 0
        Velocity scale σ of the switch between the branches [rad/s], ``>= 0``: with σ > 0
        they are weighted by Φ(v/σ) and Φ(v/σ) − 1 (as :class:`Coulomb`'s).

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
    transition: float = 0.0

    def __post_init__(self) -> None:
        o = "Stribeck"
        _set(self, "transition", _nonneg(o, "transition", self.transition,
                                         "velocity scale of the switch [rad/s]"))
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
        p, n = _halves(v, smooth, self.transition)
        a = np.abs(v)
        e_p = np.exp(-((a / self.vs_pos) ** self.delta))
        e_n = np.exp(-((a / self.vs_neg) ** self.delta))
        return p, n, e_p, e_n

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
