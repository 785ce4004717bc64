"""PFVA metrics: coupling, torque distribution, efficiency, inertia, accuracy, energy
partition (PVKE), generalized RSF, power-flow modes, futile power.

Scalar single-PFVA metrics (Chapters 4–5) take numbers or arrays and broadcast. Robot
metrics (Chapter 8) take a :class:`~pfva_dyn.model.PFVARobot` and (m,) or (T, m) states.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..model import PFVARobot, rsf_ratios
from .base import as_trajectory
from .energy import reflected_inertia
from .kinematics import frame_jacobian

__all__ = [
    "coupling_factor",
    "stdr",
    "static_split",
    "fa_va_sensitivity",
    "overall_efficiency",
    "effective_inertia_ratio",
    "output_position_uncertainty",
    "itdr",
    "pvke",
    "grsf",
    "POWER_FLOW_MODES",
    "power_flow_mode",
    "power_flow_modes",
    "power_flow_modes_of_motion",
    "futile_power_ratio",
]


def coupling_factor(rsf: float | np.ndarray) -> np.ndarray:
    """Dynamic coupling factor μ = g_v g_f = ρ/(1+ρ)² (Eq. 5.28): 0.25 at ρ = 1."""
    gv, gf = rsf_ratios(rsf)
    return gv * gf


def stdr(rsf: float | np.ndarray, eta_v: float | np.ndarray = 1.0,
         eta_f: float | np.ndarray = 1.0) -> np.ndarray:
    """Static Torque Distribution Ratio τ_f/τ_v = ρ η_v/η_f (Eq. 5.22), normal mode."""
    return np.asarray(rsf, dtype=float) * np.asarray(eta_v) / np.asarray(eta_f)


def static_split(tau: float | np.ndarray, rsf: float | np.ndarray, eta_v: float = 1.0,
                 eta_f: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Static sharing of a joint torque τ [N·m] in the normal mode (Eq. 3.9, 5.10–5.12):
    τ_v = g_v τ/η_v, τ_f = g_f τ/η_f."""
    gv, gf = rsf_ratios(rsf)
    t = np.asarray(tau, dtype=float)
    return gv * t / eta_v, gf * t / eta_f


def fa_va_sensitivity(rsf: float | np.ndarray, eta_bv: float | np.ndarray,
                      eta_bf: float | np.ndarray) -> np.ndarray:
    """Ratio of the FA's to the VA's change in static load torque for an output disturbance,
    with the dissertation's backdriving placement: ρ η_bf/η_bv (≈ 1131 at ρ = 255.4,
    η_bf = 0.997, η_bv = 0.225)."""
    return np.asarray(rsf, dtype=float) * np.asarray(eta_bf) / np.asarray(eta_bv)


def overall_efficiency(lam: float | np.ndarray, rsf: float | np.ndarray, eta_v: float,
                       eta_f: float) -> np.ndarray:
    """Overall efficiency in the normal mode (Eq. 4.12), λ = φ̇_v/φ̇_f the velocity mixing
    ratio: η = (λ + ρ)/(λ/η_v + ρ/η_f); → η_v as λ → ∞, = η_f at λ = 0."""
    lam = np.asarray(lam, dtype=float)
    r = np.asarray(rsf, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = (lam + r) / (lam / eta_v + r / eta_f)
    return np.where(np.isinf(lam), eta_v, out)


def effective_inertia_ratio(lam: float | np.ndarray, rsf: float | np.ndarray,
                            inertia_ratio: float, coupling_ratio: float = 0.0) -> np.ndarray:
    """Effective Inertia Ratio (Eq. 4.31), normalised by the VA prime-mover inertia.

    Ĩ_eff = (λ² + 2 Ĩ_vf λ + Ĩ_M)(1+ρ)²/(λ+ρ)² with Ĩ_M = I_Mf/I_Mv (``inertia_ratio``) and
    Ĩ_vf = I_vf/I_Mv (``coupling_ratio``); → (1+ρ)² as λ → ∞, = Ĩ_M(1+ρ)²/ρ² at λ = 0,
    unbounded (inf) at λ = −ρ.
    """
    lam = np.asarray(lam, dtype=float)
    r = np.asarray(rsf, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        num = (lam**2 + 2 * coupling_ratio * lam + inertia_ratio) * (1 + r) ** 2
        out = num / (lam + r) ** 2
    out = np.where(np.isinf(lam), (1 + r) ** 2, out)
    return np.where(lam + r == 0, np.inf, out)


def output_position_uncertainty(rsf: float | np.ndarray, dphi_v: float | np.ndarray,
                                dphi_f: float | np.ndarray) -> np.ndarray:
    """Output position uncertainty (Eq. 5.2): Δθ = sqrt((g_v Δφ_v)² + (g_f Δφ_f)²), in the
    units of the input uncertainties (e.g. arc minutes)."""
    gv, gf = rsf_ratios(rsf)
    return np.hypot(gv * np.asarray(dphi_v, dtype=float), gf * np.asarray(dphi_f, dtype=float))


def itdr(rsf: float, pi_block: np.ndarray, output_inertia: float, ddphi_v: float | np.ndarray,
         ddphi_f: float | np.ndarray) -> np.ndarray:
    """Inertia Torque Distribution Ratio τ_f^I/τ_v^I (Eq. 5.35–5.38) of one PFVA.

    The inertia torques are (Π + I_j g gᵀ) φ̈ with g = (g_v, g_f) and ``pi_block`` the 2×2
    prime-mover plus gear-train inertia [kg·m²]; ``output_inertia`` I_j [kg·m²].
    """
    gv, gf = rsf_ratios(rsf)
    g = np.array([gv, gf])
    Ib = np.asarray(pi_block, dtype=float) + output_inertia * np.outer(g, g)
    av, af = np.asarray(ddphi_v, dtype=float), np.asarray(ddphi_f, dtype=float)
    tv = Ib[0, 0] * av + Ib[0, 1] * af
    tf = Ib[1, 0] * av + Ib[1, 1] * af
    return tf / tv


def pvke(robot: PFVARobot, phi: np.ndarray, dphi: np.ndarray
         ) -> tuple[np.ndarray, np.ndarray]:
    """Partition Value of Kinetic Energy (Eq. 8.84–8.87).

    ε_v = φ̇_vᵀ (I*_vv φ̇_v + I*_vf φ̇_f) / (φ̇ᵀ I* φ̇), ε_f = 1 − ε_v, with the VA set the
    first n inputs. Each lies in [0, 1] only if the cross term is not dominant; both are
    returned as computed. At zero velocity both are NaN.

    Returns
    -------
    (ε_v, ε_f): scalars or (T,) arrays
    """
    phi2, single = as_trajectory(phi, robot.m, "phi", robot.input_names)
    dphi2, _ = as_trajectory(dphi, robot.m, "dphi", robot.input_names)
    I = reflected_inertia(robot, phi2).reshape(-1, robot.m, robot.m)
    n = robot.n
    Id = np.einsum("tij,tj->ti", I, dphi2)
    tot = np.einsum("ti,ti->t", dphi2, Id)
    with np.errstate(invalid="ignore", divide="ignore"):
        ev = np.einsum("ti,ti->t", dphi2[:, :n], Id[:, :n]) / tot
    ef = 1.0 - ev
    return (ev[0], ef[0]) if single else (ev, ef)


def grsf(robot: PFVARobot, phi: np.ndarray, *, frame: str | None = None,
         rows: Sequence[int] | None = None, W_x: np.ndarray | None = None,
         W_phi: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Generalized RSF (Eq. 8.88–8.96) of an all-PFVA robot at configurations φ.

    For each input set i ∈ {v, f} solve (G_iᵀ Jᵀ W_x J G_i) u = λ W_φ u; the generalized
    velocity ratio κ_i lies in [√λ_min, √λ_max] (for a redundant arm, n > k task rows, λ_min is
    the smallest of the k nonzero eigenvalues). Eq. 8.96 is illegible, so the GRSF is
    reported at both extremes: κ_f,min/κ_v,min and κ_f,max/κ_v,max. With ρ = r·I (and no
    back-end ratios) both equal r exactly.

    Parameters
    ----------
    phi : (m,) or (T, m)
    frame, rows : task frame and rows of J (default: the tool frame, all six rows)
    W_x : (k, k) task weighting (default identity); W_phi : (n, n) input weighting

    Returns
    -------
    dict with ``kappa_v``, ``kappa_f`` ((T, 2): min, max) and ``grsf_min``, ``grsf_max`` (T,)
    """
    tr = robot.transmission
    if tr.p != tr.n:
        raise ValueError("grsf needs an all-PFVA robot (every joint a PFVA)")
    phi2, single = as_trajectory(phi, robot.m, "phi", robot.input_names)
    th = tr.joint_positions(phi2)
    J = frame_jacobian(robot, th, frame, rows).reshape(th.shape[0], -1, robot.n)
    k = J.shape[1]
    Wx = np.eye(k) if W_x is None else np.asarray(W_x, dtype=float)
    Wp = np.eye(robot.n) if W_phi is None else np.asarray(W_phi, dtype=float)
    if Wx.shape != (k, k) or Wp.shape != (robot.n, robot.n):
        raise ValueError(f"W_x must be ({k}, {k}) and W_phi ({robot.n}, {robot.n})")
    from scipy.linalg import eigh

    kap = {}
    for name, Gi in (("v", tr.G_v), ("f", tr.G_f)):
        out = np.empty((th.shape[0], 2))
        for t in range(th.shape[0]):
            JG = J[t] @ Gi
            lam = eigh(JG.T @ Wx @ JG, Wp, eigvals_only=True)
            lam = np.clip(lam, 0.0, None)
            # a redundant arm (n > k) has n - k zero eigenvalues: use the k nonzero ones
            out[t] = np.sqrt(lam[-min(k, robot.n)]), np.sqrt(lam[-1])
        kap[name] = out
    with np.errstate(invalid="ignore", divide="ignore"):
        gmin = kap["f"][:, 0] / kap["v"][:, 0]
        gmax = kap["f"][:, 1] / kap["v"][:, 1]
    res = {"kappa_v": kap["v"], "kappa_f": kap["f"], "grsf_min": gmin, "grsf_max": gmax}
    if single:
        res = {k: v[0] for k, v in res.items()}
    return res


POWER_FLOW_MODES = {
    "a": "division: VA in, FA and machine out",
    "b": "division: FA in, VA and machine out",
    "c": "division: machine in, VA and FA out",
    "d": "summation: VA and FA in, machine out (normal)",
    "e": "summation: VA and machine in, FA backdriven (collision detection)",
    "f": "summation: FA and machine in, VA backdriven",
    "": "no power flow (a port idle)",
}


def power_flow_mode(P_v: np.ndarray, P_f: np.ndarray, P_o: np.ndarray, *,
                    tol: float = 1e-12, rtol: float = 0.0) -> np.ndarray:
    """Table 4.1 power-flow mode from the three port powers (power into the differential
    positive).

    Parameters
    ----------
    P_v, P_f, P_o : arrays of one shape
        Power into the differential from the VA, the FA and the machine (output) [W].
    tol, rtol : float
        A port is idle where |P| ≤ max(tol, rtol·max(|P_v|, |P_f|, |P_o|)) [W].

    Returns
    -------
    array of str, the shape of the inputs
        'a'–'f', or '' where a port is idle or all three share a sign (impossible for a
        lossless drive).
    """
    Ps = [np.asarray(P, float) for P in (P_v, P_f, P_o)]
    thr = np.maximum(tol, rtol * np.maximum.reduce([np.abs(P) for P in Ps]))
    sv, sf, so = (np.sign(np.where(np.abs(P) <= thr, 0.0, P)) for P in Ps)
    key = (sv + 1) * 9 + (sf + 1) * 3 + (so + 1)
    table = np.full(27, "", dtype="<U1")
    code = {(1, -1, -1): "a", (-1, 1, -1): "b", (-1, -1, 1): "c", (1, 1, -1): "d",
            (1, -1, 1): "e", (-1, 1, 1): "f"}
    for (a, b, c), letter in code.items():
        table[(a + 1) * 9 + (b + 1) * 3 + (c + 1)] = letter
    return table[key.astype(int)]


def power_flow_modes(robot: PFVARobot, dphi: np.ndarray, gamma_transmitted: np.ndarray,
                     tau_joint: np.ndarray, *, tol: float = 1e-9) -> np.ndarray:
    """Power-flow mode (Table 4.1) per PFVA joint and sample.

    Parameters
    ----------
    dphi : (T, m) input velocities [rad/s]
    gamma_transmitted : (T, m) torque each input delivers into its differential [N·m]
        (prime-mover torque less its own inertia and friction)
    tau_joint : (T, n) torque the differential delivers to the link [N·m]; the machine port
        power is P_o = −τ θ̇.

    Returns
    -------
    (T, p) array of mode letters, columns in the order of the PFVA joints.
    """
    tr = robot.transmission
    dphi2, _ = as_trajectory(dphi, robot.m, "dphi")
    gam, _ = as_trajectory(gamma_transmitted, robot.m, "gamma_transmitted")
    tj, _ = as_trajectory(tau_joint, robot.n, "tau_joint")
    dth = dphi2 @ tr.G.T
    j = tr.fa_joint
    Pv = gam[:, j] * dphi2[:, j]
    Pf = gam[:, tr.n:] * dphi2[:, tr.n:]
    Po = -tj[:, j] * dth[:, j]
    return power_flow_mode(Pv, Pf, Po, tol=tol)


def power_flow_modes_of_motion(robot: PFVARobot, phi: np.ndarray, dphi: np.ndarray,
                               ddphi: np.ndarray, wrenches=None, *, tol: float = 1e-9
                               ) -> np.ndarray:
    """Power-flow mode (Table 4.1) per PFVA joint and sample of a motion, lossless.

    The joint torque the differentials deliver is λ = M θ̈ + c + g + τ_load (RNEA), each input
    transmits its share Gᵀλ, and the machine port takes P_o = −λ θ̇.

    Returns
    -------
    (T, p) array of mode letters ('' where a port is idle).
    """
    import pinocchio as pin

    from .loads import load_torque

    tr = robot.transmission
    phi2, _ = as_trajectory(phi, robot.m, "phi", robot.input_names)
    dphi2, _ = as_trajectory(dphi, robot.m, "dphi", robot.input_names)
    ddphi2, _ = as_trajectory(ddphi, robot.m, "ddphi", robot.input_names)
    th = tr.joint_positions(phi2)
    dth, ddth = dphi2 @ tr.G.T, ddphi2 @ tr.G.T
    lam = np.array([pin.rnea(robot.model, robot.data, q, v, a) for q, v, a in zip(th, dth, ddth)])
    if wrenches:
        lam = lam + load_torque(robot, th, wrenches)
    return power_flow_modes(robot, dphi2, lam @ tr.G, lam, tol=tol)


def futile_power_ratio(tau_v: np.ndarray, dphi_v: np.ndarray, dphi_f: np.ndarray,
                       P_o: np.ndarray) -> np.ndarray:
    """Futile Power Ratio between the VA and the output (Sec. 4.2, Eq. 4.24–4.25).

    Coupling power P_C = τ_v φ̇_f, rolling power P_R = τ_v (φ̇_v − φ̇_f), total P_v = τ_v φ̇_v.
    There is no futile power when P_R, P_C and P_v share a sign; otherwise
    P_futile = min(|P_R|, |P_C|). FPR = P_futile/|P_o|.
    """
    tv = np.asarray(tau_v, dtype=float)
    PC = tv * np.asarray(dphi_f, dtype=float)
    PR = tv * (np.asarray(dphi_v, dtype=float) - np.asarray(dphi_f, dtype=float))
    Pv = PC + PR
    futile = (PR * Pv < 0) | (PC * Pv < 0)
    pf = np.where(futile, np.minimum(np.abs(PR), np.abs(PC)), 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return pf / np.abs(np.asarray(P_o, dtype=float))
