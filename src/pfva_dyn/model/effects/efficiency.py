"""Power-flow-dependent transmission efficiency of one input.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from .base import Effect, _check_input, _check_joint, _nonneg, _real, _set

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
    transition : float, default 0
        Velocity scale σ of the power-flow switch [rad/s], ``>= 0``: with σ > 0 the input
        drives with the weight Φ(sgn(tau_tr) dphi / σ) (the expectation given a velocity
        estimate with that error std, as a diagnosis fits it), so that a velocity estimated
        at ±1e-8 rad/s at rest does not flip the loss between its two values. A prediction's
        device, not a loss model: within σ of a reversal it is not strictly dissipative.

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
    transition: float = 0.0

    def __post_init__(self) -> None:
        o = "Efficiency"
        _set(self, "transition", _nonneg(o, "transition", self.transition,
                                         "velocity scale of the power-flow switch [rad/s]"))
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

    def driving_weight(self, tau_tr: Any, dq_input: Any) -> np.ndarray:
        """The weight (T,) in [0, 1] with which the input drives: the :meth:`driving` mask, or
        with a :attr:`transition` σ > 0, Φ(sgn(tau_tr) dq / σ)."""
        tau, dq = self._arrays(tau_tr, dq_input)
        if self.transition > 0:
            from scipy.special import ndtr

            return ndtr(np.sign(tau) * dq / self.transition)
        return (tau * dq >= 0.0).astype(float)

    def scale(self, tau_tr: Any, dq_input: Any) -> np.ndarray:
        """The factor (T,) from the transmitted torque to the prime mover's: 1/η_forward
        where the input drives, η_backdrive where it is driven, mixed by
        :meth:`driving_weight`."""
        w = self.driving_weight(tau_tr, dq_input)
        return w / self.eta_forward + (1.0 - w) * self.eta_backdrive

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
            ``tau_tr / eta_forward`` where ``tau_tr * dq >= 0``, else ``tau_tr * eta_backdrive``
            (weighted by :meth:`driving_weight` with a :attr:`transition`).
        """
        tau, dq = self._arrays(tau_tr, dq_input)
        if self.transition > 0:
            return tau * self.scale(tau, dq)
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
        self, q: Any, dq: Any, names: Sequence[str], *, smooth: float | None = None,
        series: bool = False,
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
