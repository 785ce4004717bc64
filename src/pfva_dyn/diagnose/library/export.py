"""Physically consistent link parameters: positive definite pseudo-inertias nearest in torque."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

#: The smallest pseudo-inertia eigenvalue a projected link keeps, relative to its largest.
MARGIN = 1e-6

#: Duality gap at which the export's interior-point search stops, relative to the objective
#: at its start: the saved links' objective (:func:`consistent_link_parameters`) is within
#: this of the smallest one the constraints allow.
GAP = 1e-10

#: Newton steps the export's search may take in all (it takes 90–125 on the real Panda).
MAX_NEWTON = 600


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
    p = np.asarray(p, dtype=float).reshape(-1, 10)
    lam = np.linalg.eigvalsh(_pseudo_inertia(p))
    out, moved = _raise_eigenvalues(p, margin * np.maximum(lam[:, -1], 1e-300))
    return out.reshape(-1), moved


def _raise_eigenvalues(p: np.ndarray, floor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n, 10) links with their pseudo-inertias' eigenvalues below ``floor`` (n,) raised to
    it (the nearest such pseudo-inertia in the Frobenius norm); (n,) which links moved."""
    J = _pseudo_inertia(p)
    lam, V = np.linalg.eigh(J)
    moved = np.any(lam < floor[:, None], axis=1)
    Jp = np.einsum("iab,ib,icb->iac", V, np.maximum(lam, floor[:, None]), V)
    out = np.einsum("kab,iab->ik", _PSEUDO_DUAL, Jp)
    out[~moved] = p[~moved]
    return out, moved


def _barrier(
    pi: np.ndarray, Hn: np.ndarray, ref: np.ndarray, tie: float, eps: np.ndarray,
    p0: np.ndarray,
) -> tuple[np.ndarray, dict[str, Any]]:
    """Minimize f(p) = (p − pi)ᵀ Hn (p − pi) + tie ‖p − ref‖² subject to J_i(p) ⪰ eps_i I
    for every link i, by a primal log-barrier interior-point method (Boyd and Vandenberghe,
    *Convex Optimization*, §11.3): Newton's method on t f(p) − Σ log det(J_i(p) − eps_i I)
    for t growing tenfold, from the strictly feasible ``p0``, until the duality gap 4 n / t is
    :data:`GAP` of f(p0). f is strictly convex (tie > 0) and the constraints are linear
    matrix inequalities: the minimum is unique and the search reaches it whatever the start.

    Returns (p, info): info ``newton`` (steps taken), ``gap`` (the bound on f(p) − min f),
    ``multipliers`` (n, 4, 4): the constraints' Lagrange multipliers (1/t)(J_i − eps_i I)⁻¹,
    positive semidefinite (a dual certificate, :func:`dual_bound`)."""
    n = pi.size // 10
    B = _PSEUDO_BASIS
    Q = 2.0 * (Hn + tie * np.eye(pi.size))
    c = 2.0 * (Hn @ pi + tie * ref)          # f(p) = ½ pᵀ Q p − cᵀ p + const
    E = eps[:, None, None] * np.eye(4)

    Bf = B.reshape(10, 16)

    def J(p: np.ndarray) -> np.ndarray:   # (n, 4, 4) pseudo-inertias (linear in p)
        return (p.reshape(n, 10) @ Bf).reshape(n, 4, 4)

    def f(p: np.ndarray) -> float:
        d, e = p - pi, p - ref
        return float(d @ Hn @ d) + tie * float(e @ e)

    p, m = p0.copy(), 4 * n
    f0 = max(f(p), 1e-300)
    t = m / f0
    steps = 0
    while True:
        for _ in range(60):   # centring: Newton's method with a backtracking line search
            try:   # Z = L Lᵀ, its inverse W = L⁻ᵀ L⁻¹ (L⁻¹ is the line search's too)
                Li = np.linalg.inv(np.linalg.cholesky(J(p) - E))
            except np.linalg.LinAlgError:   # (Z lost its definiteness to rounding: stop here)
                break
            W = np.swapaxes(Li, 1, 2) @ Li
            A = np.einsum("iab,kbc->ikac", W, B)              # W_i B_k
            gf = Q @ p - c
            g = t * gf - np.einsum("ikaa->ik", A).reshape(-1)
            Hb = np.einsum("ikab,ilba->ikl", A, A)           # tr(W B_k W B_l)
            Hm = t * Q
            for i in range(n):
                Hm[10 * i : 10 * i + 10, 10 * i : 10 * i + 10] += Hb[i]
            try:
                dp = -np.linalg.solve(Hm, g)
            except np.linalg.LinAlgError:
                break
            dec = float(-g @ dp)                              # Newton decrement squared
            steps += 1
            if dec / 2 <= 1e-10 or steps >= MAX_NEWTON:
                break
            # along dp: t f changes by t s (a1 + s a2) and log det Z by Σ log(1 + s μ), μ the
            # eigenvalues of L⁻¹ J(dp) L⁻ᵀ: exact where Z is nearly singular, and s stays
            # below the boundary (1 + s μ > 0)
            a1, a2 = float(gf @ dp), 0.5 * float(dp @ Q @ dp)
            mu = np.linalg.eigvalsh(Li @ J(dp) @ np.swapaxes(Li, 1, 2)).reshape(-1)
            s = min(1.0, 0.99 / float(-mu.min())) if mu.min() < 0 else 1.0
            while s > 1e-12:
                if t * s * (a1 + s * a2) - float(np.log1p(s * mu).sum()) <= -0.25 * s * dec:
                    break
                s *= 0.5
            else:
                break
            p = p + s * dp
        if m / t <= GAP * f0 or steps >= MAX_NEWTON:
            break
        t *= 10.0
    lam, V = np.linalg.eigh(J(p) - E)   # (1/t) Z⁻¹, positive semidefinite by construction
    mult = np.einsum("iab,ib,icb->iac", V, 1.0 / (t * np.maximum(lam, 1e-300)), V)
    return p, {"newton": steps, "gap": m / t, "multipliers": mult}


def dual_bound(
    pi: np.ndarray, Hn: np.ndarray, ref: np.ndarray, tie: float, eps: np.ndarray,
    multipliers: np.ndarray,
) -> float:
    """Lagrange dual value of the export's problem (:func:`_barrier`) at ``multipliers``
    (n, 4, 4), positive semidefinite: a lower bound on the smallest objective any consistent
    link parameters reach (weak duality), whatever solver produced them."""
    B = _PSEUDO_BASIS
    Q = 2.0 * (Hn + tie * np.eye(pi.size))
    c = 2.0 * (Hn @ pi + tie * ref)
    # L(p, Λ) = f(p) − Σ <Λ_i, J_i(p) − eps_i I> = ½ pᵀQp − (c + b)ᵀp + const + Σ eps_i tr Λ_i
    b = np.einsum("iab,kab->ik", multipliers, B).reshape(-1)
    p = np.linalg.solve(Q, c + b)
    d, e = p - pi, p - ref
    return (float(d @ Hn @ d) + tie * float(e @ e) - float(b @ p)
            + float(eps @ np.trace(multipliers, axis1=1, axis2=2)))


def consistent_link_parameters(
    pi: np.ndarray,
    H: np.ndarray,
    *,
    reference: np.ndarray | None = None,
    tie: float = 1e-3,
    names: Any = None,
) -> tuple[np.ndarray, dict[str, Any]]:
    """Nearest physically consistent link parameters, nearest in predicted torque.

    Identified base parameters fix only some combinations of the full link parameters; the
    rest is free, and the least-squares choice is often not physically consistent (negative
    masses or inertias, an indefinite mass matrix that cannot be simulated). The link
    parameters π minimize (π − pi)ᵀ H (π − pi) — the mean squared change of the predicted
    joint torques, zero along the directions the data cannot see — plus ``tie`` times the
    squared distance to ``reference`` (the URDF's values), which picks the unidentifiable part
    (in the spirit of Gaz et al., 2019), subject to every link's pseudo-inertia being
    positive definite (its smallest eigenvalue at least :data:`MARGIN` of the reference
    link's largest; Wensing et al., 2017). That is a convex problem with linear matrix
    inequalities, solved to a duality gap of :data:`GAP` by an interior-point method
    (:func:`_barrier`): the minimum is unique, so the saved links depend continuously on the
    fit and not on the search (a log-Cholesky L-BFGS used before stopped at its iteration
    cap up to 9 × further from the fit in torque, and moved with the start).

    Parameters
    ----------
    pi : (10 n,) fitted full link parameters (Pinocchio order per link)
    H : (10 n, 10 n) Gram matrix of the joint torque regressor, YᵀY/T [(N·m)²]
    reference : (10 n,) parameters to tie to (default ``pi``); links that are not
        physically consistent are projected first (:func:`nearest_consistent`)
    names : n joint names of the links, for messages (optional)
    tie : weight of the tie to ``reference``, relative to the mean diagonal of H. It
        picks what the data barely see; a large tie also pulls what they do see towards
        the URDF, so the saved model predicts worse than the fit. The figure of merit of
        the saved model (held-out, 10 Hz band): real Panda 0.119 N·m at 1e-3 and 1e-4
        (least squares 0.124); the Panda log with real-log habits 0.00915 and 0.00914
        (least squares 0.00928). The saved Panda still simulates better than the URDF
        (``tests/test_panda_real.py``).

    Returns
    -------
    (π, info) with info ``consistent`` (bool), ``moved`` (bool), ``torque_change_rms`` [N·m]
    (sqrt of (π − pi)ᵀ H (π − pi)), ``min_eigenvalue`` per link (of the pseudo-inertia),
    ``reference_projected``: the links of ``reference`` that were not consistent (a URDF's
    point masses, slightly indefinite inertias) and were replaced by the nearest consistent
    ones (:func:`nearest_consistent`), with a warning naming them; ``newton`` (the search's
    Newton steps), ``gap`` (its bound on the objective above the minimum), ``objective``
    and ``dual_bound`` (the objective reached and the Lagrange dual value at the search's
    multipliers, :func:`dual_bound`: no consistent links reach below it), all with H
    divided by its mean diagonal.
    """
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
    if bad.any():  # e.g. the URDF's own links (a point mass): tie to the nearest consistent
        ref = proj
        projected = [names[i] if names is not None else "#" + str(i) for i in np.flatnonzero(bad)]
        warnings.warn(
            "the reference (URDF) link parameters of joint "
            + ", ".join(
                f"{j} (smallest pseudo-inertia eigenvalue {lam:.3g})"
                for j, lam in zip(projected, lam_r[bad], strict=True)
            )
            + " are degenerate or not physically consistent: the export ties to "
            f"the nearest consistent ones (pseudo-inertia eigenvalues raised to "
            f"{MARGIN:g} of the link's largest)",
            stacklevel=2,
        )
    # each link keeps its smallest eigenvalue at least MARGIN of the reference link's largest
    # (of a thousandth of the largest link's, for a massless reference link: within what
    # double precision resolves beside it); the search starts from the reference with its
    # eigenvalues raised to 10 times that, strictly inside
    top = np.linalg.eigvalsh(_pseudo_inertia(ref.reshape(n, 10)))[:, -1]
    eps = MARGIN * np.maximum(top, 1e-3 * max(float(top.max()), 1e-300))
    p0 = _raise_eigenvalues(ref.reshape(n, 10), 10.0 * eps)[0].reshape(-1)
    hs = max(float(np.trace(H)) / H.shape[0], 1e-300)
    Hn = 0.5 * (H + H.T) / hs
    out, sol = _barrier(pi, Hn, ref, tie, eps, p0)
    lam = np.linalg.eigvalsh(_pseudo_inertia(out.reshape(n, 10)))
    d = out - pi
    e = out - ref
    return out, {
        "consistent": bool(np.all(lam > 0)),
        "moved": True,
        "reference_projected": projected,
        "torque_change_rms": float(np.sqrt(max(d @ H @ d, 0.0))),
        "min_eigenvalue": lam.min(axis=1).tolist(),
        "newton": sol["newton"],
        "gap": sol["gap"],
        "objective": float(d @ Hn @ d) + tie * float(e @ e),
        "dual_bound": dual_bound(pi, Hn, ref, tie, eps, sol["multipliers"]),
    }
