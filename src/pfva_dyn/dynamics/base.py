"""Partitioned VA/FA equations of motion (Chapter 8) on top of Pinocchio.

Lossless form (design note §2, Eq. 8.81–8.83), inputs stacked as φ = [φ_v; φ_f]::

    Γ = I* φ̈ + Gᵀ (c + g + τ_load) + Γ_F,     I* = Gᵀ M G + Π_M,    τ_load = −Jᵀ w

Joint-space parts come from Pinocchio: RNEA for totals, CRBA for I*, the generalized
gravity and the nonlinear effects for the partition. The split onto the inputs is O(n)
because each joint couples only its own inputs.

Efficiency placements (``efficiency=``):

``"lossless"``
    No transmission loss.
``"dissertation"``
    The seed's form (Eq. 8.45, 8.82): static loads (gravity and external load) are
    multiplied by the backdriving efficiency of each input; inertial and velocity terms are
    lossless.
``"power_flow"``
    The physical model: the torque an input transmits to the links, τ_tr = [Gᵀ(Mθ̈ + c + g
    + τ_load)]_x, is divided by the forward efficiency when the input drives (τ_tr φ̇_x ≥ 0,
    including standstill) and multiplied by the backdriving efficiency when it is driven
    (τ_tr φ̇_x < 0). Prime-mover and gear-train inertia (Π_M φ̈) and friction are not
    scaled. This model never creates energy.

Forward dynamics reduces the 2n coupled equations exactly to one joint-space ABA call with
the effective armature diag(A⁻¹), A = G Π_M⁻¹ Gᵀ (design note §2).

Shapes: a single state is given as (m,) arrays and returns (m,); a trajectory as (T, m)
and returns (T, m). Angles [rad], velocities [rad/s], accelerations [rad/s²], torques
[N·m], wrenches [N, N·m] as (fx, fy, fz, mx, my, mz) in world-aligned axes at the frame
origin, applied *on* the robot by its environment.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

EFFICIENCY_MODELS = ("lossless", "dissertation", "power_flow")

Wrenches = Mapping[str, np.ndarray] | None


def as_trajectory(x: np.ndarray, width: int, name: str, labels: tuple[str, ...] | None = None
                  ) -> tuple[np.ndarray, bool]:
    """Validate a state array and view it as (T, width).

    Raises ``ValueError`` naming ``name``, the shape and what was expected, or the first
    non-finite sample and column.

    Returns
    -------
    (array (T, width), single) where ``single`` is True if a (width,) vector was given.
    """
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {x!r:.60}; expected an array of real numbers of shape "
                         f"({width},) or (T, {width})") from None
    single = a.ndim == 1
    if single:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != width:
        raise ValueError(f"{name} has shape {np.shape(x)}; expected ({width},) or (T, {width})")
    if a.shape[0] == 0:
        raise ValueError(f"{name} has no samples (shape {np.shape(x)}); expected ({width},) or "
                         f"(T, {width}) with T >= 1")
    if not np.isfinite(a).all():
        t, c = np.argwhere(~np.isfinite(a))[0]
        col = labels[c] if labels is not None and c < len(labels) else f"column {c}"
        raise ValueError(f"{name} is not finite at sample {t}, {col}: {float(a[t, c])}")
    return a, single


def _same_T(*arrays: np.ndarray) -> int:
    T = arrays[0].shape[0]
    for a in arrays[1:]:
        if a.shape[0] != T:
            raise ValueError(f"state arrays have different numbers of samples: "
                             f"{[b.shape[0] for b in arrays]}")
    return T


def _check_efficiency(efficiency: str) -> None:
    if efficiency not in EFFICIENCY_MODELS:
        raise ValueError(f"efficiency = {efficiency!r}; expected one of {EFFICIENCY_MODELS}")


@dataclass
class InputTorques:
    """Input torques split term by term (Fig. 8.9), each (T, m) [N·m] (or (m,)).

    Attributes
    ----------
    own : own-acceleration torque, I*_vv φ̈_v for the VA set and I*_ff φ̈_f for the FA set
    coupling : dynamic coupling from the other input set, I*_vf φ̈_f and I*_fv φ̈_v
    coriolis : Coriolis and centripetal, Gᵀ c
    gravity : Gᵀ g
    load : external load, Gᵀ τ_load
    friction : Γ_F, input-side friction and effects
    names : the m input names
    n : number of joints (inputs ``[:n]`` are the VA/motor set, ``[n:]`` the FA set)
    efficiency : the efficiency model used
    """

    own: np.ndarray
    coupling: np.ndarray
    coriolis: np.ndarray
    gravity: np.ndarray
    load: np.ndarray
    friction: np.ndarray
    names: tuple[str, ...]
    n: int
    efficiency: str = "lossless"
    components: tuple[str, ...] = field(
        default=("own", "coupling", "coriolis", "gravity", "load", "friction"), repr=False)

    @property
    def acceleration(self) -> np.ndarray:
        """own + coupling: all acceleration torques."""
        return self.own + self.coupling

    @property
    def total(self) -> np.ndarray:
        """Sum of all components: the torque each prime mover delivers."""
        return self.own + self.coupling + self.coriolis + self.gravity + self.load + self.friction

    def input(self, name: str) -> dict[str, np.ndarray]:
        """All components of one input (``"joint1.fa"``) as a dict of (T,) arrays."""
        if name not in self.names:
            raise KeyError(f"unknown input {name!r}; inputs are {list(self.names)}")
        k = self.names.index(name)
        d = {c: getattr(self, c)[..., k] for c in self.components}
        d["total"] = self.total[..., k]
        return d

    def _single(self) -> InputTorques:
        kw = {c: getattr(self, c)[0] for c in self.components}
        return InputTorques(**kw, names=self.names, n=self.n, efficiency=self.efficiency)
