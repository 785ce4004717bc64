"""Viscous coupling between the two inputs of a PFVA.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any, ClassVar

import numpy as np

from .base import Effect, _check_joint, _nonneg, _real, _set, column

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
    symmetric: bool = True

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
        if not self.symmetric:
            S = 0.5 * (B + B.T)
            if np.linalg.eigvalsh(S)[0] < -1e-12 * scale:
                raise ValueError(
                    f"{o}.matrix must be dissipative (symmetric part positive semidefinite), "
                    f"got eigenvalues {np.linalg.eigvalsh(S).tolist()} of its symmetric part")
            _set(self, "matrix", ((float(B[0, 0]), float(B[0, 1])),
                                  (float(B[1, 0]), float(B[1, 1]))))
            return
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
    def from_matrix(cls, joint: str, B: Any, *, symmetric: bool = True) -> CoupledViscous:
        """General PSD damping matrix on the joint's (VA, FA) inputs.

        With ``symmetric=False`` the matrix may be asymmetric (a one-sided drag:
        Γ_v = B_vv dφ_v + B_vf dφ_f, Γ_f = B_fv dφ_v + B_ff dφ_f, B_vf ≠ B_fv), dissipative
        when its symmetric part is positive semidefinite.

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
        return cls(joint=joint, matrix=(tuple(arr[0].tolist()), tuple(arr[1].tolist())),  # type: ignore[arg-type]
                   symmetric=bool(symmetric))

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
        if self.matrix is None:
            return ("b_k",)
        return ("B_vv", "B_vf", "B_ff") if self.symmetric else ("B_vv", "B_vf", "B_fv", "B_ff")

    def get_params(self) -> np.ndarray:
        """``[b_k]`` or ``[B_vv, B_vf, B_ff]`` [N·m·s/rad]."""
        if self.matrix is None:
            return np.array([self.b_k])
        B = self.matrix
        if not self.symmetric:
            return np.array([B[0][0], B[0][1], B[1][0], B[1][1]], dtype=float)
        return np.array([B[0][0], B[0][1], B[1][1]], dtype=float)

    def with_params(self, p: Any) -> CoupledViscous:
        """New damper with ``b_k`` (rank one) or the matrix entries replaced."""
        p = self._check_param_vector(p)
        if self.matrix is None:
            return replace(self, b_k=float(p[0]))
        if not self.symmetric:
            return type(self).from_matrix(self.joint, [[p[0], p[1]], [p[2], p[3]]],
                                          symmetric=False)
        return type(self).from_matrix(self.joint, [[p[0], p[1]], [p[1], p[2]]])

    def _local_torque(self, q: np.ndarray, v: np.ndarray, smooth: float | None) -> np.ndarray:
        return v @ self.damping_matrix.T  # Γ = B dφ

    def _local_regressor(self, q: np.ndarray, v: np.ndarray, smooth: float | None) -> np.ndarray:
        if self.matrix is None:
            w = self.g_kv * v[:, 0] + self.g_kf * v[:, 1]
            return np.stack([self.g_kv * w, self.g_kf * w], axis=-1)[..., None]
        zero = np.zeros_like(v[:, 0])
        if not self.symmetric:
            row_v = np.stack([v[:, 0], v[:, 1], zero, zero], axis=-1)
            row_f = np.stack([zero, zero, v[:, 0], v[:, 1]], axis=-1)
            return np.stack([row_v, row_f], axis=1)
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
            if not self.symmetric:
                d["symmetric"] = False
        return d
