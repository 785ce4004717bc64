"""Physically consistent link parameters: log-Cholesky pseudo-inertias nearest in torque."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

#: The smallest pseudo-inertia eigenvalue a projected link keeps, relative to its largest.
MARGIN = 1e-6

#: Iterations of the export's L-BFGS (:func:`consistent_link_parameters`). It creeps on
#: past them: on the real Panda 20,000 iterations (3 s) moved the saved model's held-out
#: error by 0.07 % against 3,000 (0.5 s).
MAX_ITERATIONS = 3000

#: Iterations from a given start (a previous rung's solution).
WARM_ITERATIONS = 400


def _pseudo_inertia(p: np.ndarray) -> np.ndarray:
    """4×4 pseudo-inertia of dynamic parameters p (..., 10) in Pinocchio's order
    [m, mc_x, mc_y, mc_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz] (inertia at the frame origin).
    A link is physically consistent iff it is positive definite (Wensing et al., 2017)."""
    p = np.asarray(p, dtype=float)
    I = np.stack(
        [
            np.stack([p[..., 4], p[..., 5], p[..., 7]], -1),
            np.stack([p[..., 5], p[..., 6], p[..., 8]], -1),
            np.stack([p[..., 7], p[..., 8], p[..., 9]], -1),
        ],
        -2,
    )
    tr = np.trace(I, axis1=-2, axis2=-1)
    J = np.zeros(p.shape[:-1] + (4, 4))
    J[..., :3, :3] = 0.5 * tr[..., None, None] * np.eye(3) - I
    J[..., :3, 3] = p[..., 1:4]
    J[..., 3, :3] = p[..., 1:4]
    J[..., 3, 3] = p[..., 0]
    return J


_PSEUDO_BASIS = _pseudo_inertia(np.eye(10))  # (10, 4, 4): dJ/dp_k


# dual basis of _PSEUDO_BASIS: p_k = <D_k, J> (Frobenius) for J = Σ p_k B_k
_PSEUDO_DUAL = np.linalg.pinv(_PSEUDO_BASIS.reshape(10, 16).T).reshape(10, 4, 4)
_TRIL = np.tril_indices(4)


_TRIL_DIAG = np.flatnonzero(_TRIL[0] == _TRIL[1])  # positions of L's diagonal in x
_D4 = np.arange(4)


def _lc_unpack(x: np.ndarray) -> np.ndarray:
    """(10 n,) log-Cholesky parameters → (n, 4, 4) lower-triangular L, positive diagonal."""
    L = np.zeros((x.size // 10, 4, 4))
    L[:, _TRIL[0], _TRIL[1]] = x.reshape(-1, 10)
    L[:, _D4, _D4] = np.exp(L[:, _D4, _D4])
    return L


def _lc_params(L: np.ndarray) -> np.ndarray:
    """(n, 4, 4) L → (10 n,) dynamic parameters of the pseudo-inertias L Lᵀ."""
    J = L @ np.swapaxes(L, 1, 2)
    return np.einsum("kab,iab->ik", _PSEUDO_DUAL, J).reshape(-1)


def nearest_consistent(p: np.ndarray, margin: float = MARGIN) -> tuple[np.ndarray, np.ndarray]:
    """The physically consistent link parameters nearest to ``p``.

    Each link's pseudo-inertia J (4×4, symmetric) is replaced by the nearest one (Frobenius
    norm) whose eigenvalues are at least ``margin`` times its largest: the eigenvalues below
    are raised to that, the eigenvectors kept. A consistent link is returned unchanged.

    Parameters
    ----------
    p : (10 n,) link parameters, Pinocchio's order per link [kg, kg·m, kg·m²]
    margin : smallest eigenvalue kept, relative to the link's largest (dimensionless)

    Returns
    -------
    (p', moved): (10 n,) consistent parameters, and (n,) bool, the links that moved.
    """
    p = np.asarray(p, dtype=float)
    J = _pseudo_inertia(p.reshape(-1, 10))
    lam, V = np.linalg.eigh(J)
    floor = margin * np.maximum(lam[:, -1:], 1e-300)
    moved = np.any(lam < floor, axis=1)
    Jp = np.einsum("iab,ib,icb->iac", V, np.maximum(lam, floor), V)
    out = np.einsum("kab,iab->ik", _PSEUDO_DUAL, Jp)
    out[~moved] = p.reshape(-1, 10)[~moved]
    return out.reshape(-1), moved


def _log_cholesky_objective(
    x: np.ndarray, pi: np.ndarray, ref: np.ndarray, Hn: np.ndarray, tie: float
) -> tuple[float, np.ndarray]:
    """(π − pi)ᵀ Hn (π − pi) + tie ‖π − ref‖² and its gradient in the log-Cholesky x."""
    n = x.size // 10
    L = _lc_unpack(x)
    p = _lc_params(L)
    d, e = p - pi, p - ref
    Hd = Hn @ d
    val = float(d @ Hd) + tie * float(e @ e)
    gp = (2.0 * Hd + 2.0 * tie * e).reshape(n, 10)
    GJ = np.einsum("ik,kab->iab", gp, _PSEUDO_DUAL)
    GL = (GJ + np.swapaxes(GJ, 1, 2)) @ L  # d<G, L Lᵀ>/dL
    gx = GL[:, _TRIL[0], _TRIL[1]]
    gx[:, _TRIL_DIAG] *= L[:, _D4, _D4]  # chain rule of the exponential diagonal
    return val, gx.reshape(-1)


def consistent_link_parameters(
    pi: np.ndarray,
    H: np.ndarray,
    *,
    reference: np.ndarray | None = None,
    tie: float = 1e-3,
    names: Any = None,
    start: np.ndarray | None = None,
) -> tuple[np.ndarray, dict[str, Any]]:
    """Nearest physically consistent link parameters, nearest in predicted torque.

    Identified base parameters fix only some combinations of the full link parameters; the
    rest is free, and the least-squares choice is often not physically consistent (negative
    masses or inertias, an indefinite mass matrix that cannot be simulated). Each link's
    pseudo-inertia is written J = L Lᵀ with L lower triangular and a positive (exponential)
    diagonal (the log-Cholesky parametrization of Rucker and Wensing, 2022), which is
    consistent by construction, and L is fitted to minimize (π − pi)ᵀ H (π − pi) — the mean
    squared change of the predicted joint torques, zero along the directions the data cannot
    see — plus ``tie`` times the squared distance to ``reference`` (the URDF's values), which
    picks the unidentifiable part (in the spirit of Gaz et al., 2019).

    Parameters
    ----------
    pi : (10 n,) fitted full link parameters (Pinocchio order per link)
    H : (10 n, 10 n) Gram matrix of the joint torque regressor, YᵀY/T [(N·m)²]
    reference : (10 n,) parameters to start from and tie to (default ``pi``); links that
        are not physically consistent are projected first (:func:`nearest_consistent`)
    names : n joint names of the links, for messages (optional)
    start : (10 n,) log-Cholesky coordinates to start from (``info["x"]`` of an earlier call
        on a nearby fit, e.g. the previous rung's), optional; from there the search runs
        :data:`WARM_ITERATIONS` (the ladder's rungs continue one search instead of starting
        each from the reference)
    tie : weight of the tie to ``reference``, relative to the mean diagonal of H. It
        picks what the data barely see; a large tie also pulls what they do see towards
        the URDF, so the saved model predicts worse than the fit. The figure of merit of
        the saved model on the real Panda run (held-out, 10 Hz band; least squares
        0.124 N·m): tie 0.1 0.136, 0.01 0.132, 1e-3 0.130, 1e-4 0.129 N·m; on a generated
        100 Hz UR5 with a 6 % current-gain error (least squares 0.0590): 0.0644, 0.0620,
        0.0598, 0.0627 N·m (1e-4 stops at the iteration cap). The links' smallest
        pseudo-inertia eigenvalues are of the same order at 0.1 and 1e-3 (1e-6 of their
        largest, :data:`MARGIN`), and the saved Panda still simulates better than the URDF
        (``tests/test_panda_real.py``).

    Returns
    -------
    (π, info) with info ``consistent`` (bool), ``moved`` (bool), ``torque_change_rms`` [N·m]
    (sqrt of (π − pi)ᵀ H (π − pi)), ``min_eigenvalue`` per link (of the pseudo-inertia),
    ``reference_projected``: the links of ``reference`` that were not consistent (a URDF's
    point masses, slightly indefinite inertias) and were replaced by the nearest consistent
    ones (:func:`nearest_consistent`), with a warning naming them.
    """
    from scipy.optimize import minimize

    pi = np.asarray(pi, dtype=float)
    n = pi.size // 10
    ref = pi if reference is None else np.asarray(reference, dtype=float)
    lam0 = np.linalg.eigvalsh(_pseudo_inertia(pi.reshape(n, 10)))
    if np.all(lam0 > 0):
        return pi.copy(), {
            "consistent": True,
            "moved": False,
            "torque_change_rms": 0.0,
            "reference_projected": [],
            "min_eigenvalue": lam0.min(axis=1).tolist(),
        }
    lam_r = np.linalg.eigvalsh(_pseudo_inertia(ref.reshape(n, 10))).min(axis=1)
    projected: list[str] = []
    proj, bad = nearest_consistent(ref)
    if bad.any():  # e.g. the URDF's own links (a point mass): start from the nearest consistent
        ref = proj
        projected = [names[i] if names is not None else "#" + str(i) for i in np.flatnonzero(bad)]
        warnings.warn(
            "the reference (URDF) link parameters of joint "
            + ", ".join(
                f"{j} (smallest pseudo-inertia eigenvalue {lam:.3g})"
                for j, lam in zip(projected, lam_r[bad], strict=True)
            )
            + " are degenerate or not physically consistent: the export starts from "
            f"the nearest consistent ones (pseudo-inertia eigenvalues raised to "
            f"{MARGIN:g} of the link's largest)",
            stacklevel=2,
        )
    Jr = _pseudo_inertia(ref.reshape(n, 10))
    hs = max(float(np.trace(H)) / H.shape[0], 1e-300)
    args = (pi, ref, H / hs, tie)
    L0 = np.linalg.cholesky(Jr)
    x0 = L0[:, _TRIL[0], _TRIL[1]].copy()
    x0[:, _TRIL_DIAG] = np.log(L0[:, _D4, _D4])
    iters = MAX_ITERATIONS
    if start is not None and np.shape(start) == (x0.size,) and np.all(np.isfinite(start)):
        x0, iters = np.asarray(start, float).reshape(x0.shape), WARM_ITERATIONS
    res = minimize(
        _log_cholesky_objective,
        x0.reshape(-1),
        args=args,
        jac=True,
        method="L-BFGS-B",
        options={"maxiter": iters, "maxfun": 2 * iters, "gtol": 1e-14, "ftol": 1e-16},
    )
    out = _lc_params(_lc_unpack(res.x))
    lam = np.linalg.eigvalsh(_pseudo_inertia(out.reshape(n, 10)))
    d = out - pi
    return out, {
        "consistent": bool(np.all(lam > 0)),
        "moved": True,
        "reference_projected": projected,
        "torque_change_rms": float(np.sqrt(max(d @ H @ d, 0.0))),
        "min_eigenvalue": lam.min(axis=1).tolist(),
        "iterations": int(res.nit),
        "x": np.asarray(res.x, float),
    }
