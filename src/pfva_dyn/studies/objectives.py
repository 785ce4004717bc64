"""Design objectives, evaluated for many RSF designs at once by O(n·T) array arithmetic.

Speed by structure
------------------
A task fixes the *joint* motion θ(t) and the external wrenches. With the minimum-norm
inverse onto the inputs (zero null-space motion, Eq. 8.36, as in Sec. 8.6) every input
quantity of a design is a per-joint scaling of joint-space signals computed once
(:class:`TaskData`). For input x of joint j with motor-side ratio g_x and s_j = g_v² + g_f²:

* φ̇_x = g_x θ̇_j / s_j and φ̈_x = g_x θ̈_j / s_j;
* the torque it transmits is g_x times the joint torque τ_j = (Mθ̈ + c + g + τ_load)_j, and
  whether it drives (τ_tr φ̇_x ≥ 0) is the sign of τ_j θ̇_j, the same for every design;
* so its total torque (Fig. 8.9 components summed, each efficiency model, Π_M φ̈ and
  friction included) is Γ_x(t) = Σ_k c_xk S_jk(t), a fixed basis S_j of at most six joint
  signals with per-design coefficients c_x: one small matrix product per joint.

Hence the per-input objectives of joint j depend on joint j's design only, and a grid is
evaluated once per distinct (joint, design) pair; only the kinetic-energy partition (PVKE),
which mixes joints, costs one (designs × 2n) @ (2n × T) product. No Pinocchio call is made
per design. :func:`design_torques` gives the full partitioned torques (with the own/coupling
split, from M(θ)) of chosen designs, equal to
:func:`pfva_dyn.dynamics.partitioned_inverse_dynamics` to round-off (tested).

Objectives (name, unit, sense) are listed in :data:`OBJECTIVES`; ``<joint>`` columns are per
joint, the others aggregate over the arm.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..dynamics import EFFICIENCY_MODELS, InputTorques
from ..model import PFVA, Gear, Transmission
from .catalog import Catalog

__all__ = [
    "OBJECTIVES",
    "PER_JOINT",
    "TaskData",
    "DesignModel",
    "DesignParams",
    "evaluate",
    "design_torques",
    "objective_names",
    "objective_info",
]

# name → (unit, sense, description). "{resp}" is the task's disturbance-response unit.
OBJECTIVES: dict[str, tuple[str, str, str]] = {
    "fa_share": ("-", "max", "FA share of the input-torque response to the end-effector "
                 "disturbance, summed over joints (backdriveability, contact sensitivity)"),
    "grsf_min": ("-", "max", "generalized RSF at the task's reference pose, at the low "
                 "extreme (Eq. 8.88-8.96)"),
    "grsf_max": ("-", "max", "generalized RSF at the reference pose, at the high extreme"),
    "coupling_max": ("-", "min", "largest dynamic coupling factor mu = g_v g_f over the "
                     "joints (Eq. 5.28)"),
    "efficiency_mean": ("-", "max", "mean overall efficiency over the task (Eq. 4.12), "
                        "weighted by each joint's output energy"),
    "peak_torque_va": ("N m", "min", "sum over joints of the peak |VA torque|"),
    "peak_torque_fa": ("N m", "min", "sum over joints of the peak |FA torque|"),
    "peak_power_va": ("W", "min", "sum over joints of the peak |VA power|"),
    "peak_power_fa": ("W", "min", "sum over joints of the peak |FA power|"),
    "pvke_fa": ("-", "max", "mean partition of kinetic energy in the FA set over the moving "
                "samples, 1 - PVKE_v (Eq. 8.84-8.87)"),
    "futile_power": ("-", "min", "futile energy over output energy of the task (Sec. 4.2)"),
    "motor_inertia": ("kg m^2", "min", "sum of the prime-mover inertias (mass content)"),
    "energy_supplied": ("J", "min", "energy the prime movers supply over the task, summed "
                        "over the inputs (both directions of power counted apart)"),
    "energy_absorbed": ("J", "max", "energy the prime movers absorb over the task (the "
                        "inputs backdriven by the load), summed over the inputs"),
    "efficiency_roundtrip": ("-", "max", "round-trip efficiency over the task: (driving "
                             "output energy + energy absorbed by the inputs) / (energy "
                             "supplied by the inputs + energy the load puts into the joints)"),
}
# per-joint columns "<name>.<joint>"
PER_JOINT: dict[str, tuple[str, str, str]] = {
    "fa_share": ("-", "max", "FA share of joint <joint> in the disturbance response"),
    "fa_response": ("{resp}", "max", "FA torque change for the end-effector disturbance"),
    "va_response": ("{resp}", "min", "VA torque change for the end-effector disturbance"),
    "sensitivity": ("-", "max", "FA/VA torque-change ratio for an output disturbance "
                    "(rho eta_bf/eta_bv with the backdriving placement)"),
    "coupling": ("-", "min", "dynamic coupling factor g_v g_f"),
    "efficiency": ("-", "max", "overall efficiency, Eq. 4.12"),
    "peak_torque_va": ("N m", "min", "peak |VA torque|"),
    "peak_torque_fa": ("N m", "min", "peak |FA torque|"),
    "peak_power_va": ("W", "min", "peak |VA power|"),
    "peak_power_fa": ("W", "min", "peak |FA power|"),
    "design_torque_va": ("N m", "min", "VA design torque g_v tau_D"),
    "design_torque_fa": ("N m", "min", "FA design torque g_f tau_D"),
    "energy_supplied_va": ("J", "min", "energy the VA (or motor) supplies over the task"),
    "energy_supplied_fa": ("J", "min", "energy the FA supplies over the task"),
    "energy_absorbed_va": ("J", "max", "energy the VA (or motor) absorbs over the task, "
                           "backdriven"),
    "energy_absorbed_fa": ("J", "max", "energy the FA absorbs over the task, backdriven"),
    "efficiency_roundtrip": ("-", "max", "round-trip efficiency of joint <joint> over the "
                             "task (both directions of power)"),
    "efficiency_roundtrip_va": ("-", "max", "round-trip efficiency of the VA (or motor) "
                                "path: its share g_v^2/s of the joint's energies with what "
                                "the VA supplies and absorbs (shows the VA's backdriving "
                                "efficiency)"),
    "efficiency_roundtrip_fa": ("-", "max", "round-trip efficiency of the FA path"),
}


def objective_names(joints: Sequence[str]) -> list[str]:
    """All objective column names of a study, aggregates first."""
    return list(OBJECTIVES) + [f"{k}.{j}" for k in PER_JOINT for j in joints]


def objective_info(name: str, response_unit: str = "N m") -> dict[str, str]:
    """``{"name", "unit", "sense", "description"}`` of an objective column."""
    if name in OBJECTIVES:
        u, s, d = OBJECTIVES[name]
    else:
        base = name.split(".", 1)[0]
        if base not in PER_JOINT or "." not in name:
            raise KeyError(f"unknown objective {name!r}; objectives are {list(OBJECTIVES)} and "
                           f"per joint {[k + '.<joint>' for k in PER_JOINT]}")
        u, s, d = PER_JOINT[base]
        d = d.replace("<joint>", name.split(".", 1)[1])
    return {"name": name, "unit": u.replace("{resp}", response_unit), "sense": s,
            "description": d}


# ----------------------------------------------------------------------------- task data
@dataclass
class TaskData:
    """Joint-space signals of one task, computed once (Pinocchio) and shared by all designs.

    Attributes
    ----------
    name : task label
    joint_names : the n joints
    t : (T,) [s]; w : (T,) integration weights [s] (trapezoid)
    theta, dtheta, ddtheta : (T, n) joint motion
    tau_inertial : (T, n) M(θ) θ̈ [N·m]
    tau_coriolis : (T, n) c(θ, θ̇) [N·m]
    tau_gravity : (T, n) g(θ) [N·m]
    tau_load : (T, n) −Jᵀ w, support of the external wrenches [N·m]
    M_dtheta : (T, n) M(θ) θ̇ [kg·m²/s] (kinetic-energy partition)
    response : (n,) joint-torque response to the end-effector disturbance (≥ 0)
    response_unit : unit of ``response`` ("N m" for a force step, "N m/N" per unit force)
    jacobian_ref : (k, n) task Jacobian rows at the reference pose (GRSF)
    design_torque : (n,) joint design torques τ_D [N·m]
    wrenches : frame → (T, 6), the external wrenches (for cross-checks)
    info : JSON-friendly description
    """

    name: str
    joint_names: tuple[str, ...]
    t: np.ndarray
    w: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    ddtheta: np.ndarray
    tau_inertial: np.ndarray
    tau_coriolis: np.ndarray
    tau_gravity: np.ndarray
    tau_load: np.ndarray
    M_dtheta: np.ndarray
    response: np.ndarray
    response_unit: str
    jacobian_ref: np.ndarray
    design_torque: np.ndarray
    wrenches: dict[str, np.ndarray] = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        return len(self.joint_names)

    @property
    def tau(self) -> np.ndarray:
        """(T, n) total joint torque the drives deliver [N·m]."""
        return self.tau_inertial + self.tau_coriolis + self.tau_gravity + self.tau_load

    def basis(self, efficiency: str) -> tuple[np.ndarray, tuple[str, ...]]:
        """(n, K, T) joint signals the input torques are combinations of, and their names."""
        tau = self.tau
        if efficiency == "dissertation":
            u1 = self.tau_inertial + self.tau_coriolis
            u2 = self.tau_gravity + self.tau_load
        elif efficiency == "power_flow":
            drive = tau * self.dtheta >= 0.0
            u1 = np.where(drive, tau, 0.0)
            u2 = np.where(drive, 0.0, tau)
        else:
            u1, u2 = tau, np.zeros_like(tau)
        pos = (self.dtheta > 0).astype(float)
        neg = (self.dtheta < 0).astype(float)
        S = np.stack([u1, u2, self.ddtheta, self.dtheta, pos, neg], axis=1)  # (T, K, n)
        return np.ascontiguousarray(S.transpose(2, 1, 0)), ("u1", "u2", "ddtheta", "dtheta",
                                                            "pos", "neg")


# ----------------------------------------------------------------------------- designs
@dataclass
class DesignParams:
    """Per-design, per-joint drive parameters, each (D, n) (NaN/0 for absent FA inputs).

    ``gv``, ``gf``: motor-side ratios; ``bv``, ``bf``: back-end ratios; ``Pvv``, ``Pvf``,
    ``Pff``: the Π_M block; ``ev``, ``evb``, ``ef``, ``efb``: forward/backdriving
    efficiencies; ``vv``, ``vf`` viscous, ``cvp``, ``cvn``, ``cfp``, ``cfn`` Coulomb
    levels; ``rsf`` (NaN for a Gear joint); ``Iv``, ``If`` prime-mover inertias;
    ``tv``, ``tf`` input design torques; ``pfva`` (n,) bool.
    """

    rsf: np.ndarray
    gv: np.ndarray
    gf: np.ndarray
    bv: np.ndarray
    bf: np.ndarray
    Pvv: np.ndarray
    Pvf: np.ndarray
    Pff: np.ndarray
    ev: np.ndarray
    evb: np.ndarray
    ef: np.ndarray
    efb: np.ndarray
    vv: np.ndarray
    vf: np.ndarray
    cvp: np.ndarray
    cvn: np.ndarray
    cfp: np.ndarray
    cfn: np.ndarray
    Iv: np.ndarray
    If: np.ndarray
    tv: np.ndarray
    tf: np.ndarray
    pfva: np.ndarray

    @property
    def D(self) -> int:
        return self.gv.shape[0]

    def row(self, d: int) -> DesignParams:
        """The parameters of design ``d`` alone (D = 1)."""
        kw = {k: (v if k == "pfva" else v[d: d + 1]) for k, v in self.__dict__.items()}
        return DesignParams(**kw)


_FIELDS = ("rsf", "gv", "gf", "bv", "bf", "Pvv", "Pvf", "Pff", "ev", "evb", "ef", "efb",
           "vv", "vf", "cvp", "cvn", "cfp", "cfn", "Iv", "If", "tv", "tf")


def _spec_params(spec: PFVA | Gear, tau_D: float) -> dict[str, float]:
    if isinstance(spec, Gear):
        g = spec.ratio
        m = spec.motor
        return dict(rsf=np.nan, gv=g, gf=0.0, bv=1.0, bf=1.0,
                    Pvv=m.inertia + spec.gear_inertia, Pvf=0.0, Pff=0.0,
                    ev=m.efficiency, evb=m.eta_backdrive, ef=1.0, efb=1.0, vv=m.viscous, vf=0.0,
                    cvp=m.coulomb, cvn=m.coulomb_negative, cfp=0.0, cfn=0.0,
                    Iv=m.inertia, If=0.0, tv=abs(g) * tau_D, tf=0.0)
    a, c = spec.ratios
    blk = spec.coupling_block()
    return dict(rsf=spec.rsf, gv=a, gf=c, bv=spec.va.backend_ratio, bf=spec.fa.backend_ratio,
                Pvv=blk[0, 0], Pvf=blk[0, 1], Pff=blk[1, 1],
                ev=spec.va.efficiency, evb=spec.va.eta_backdrive, ef=spec.fa.efficiency,
                efb=spec.fa.eta_backdrive, vv=spec.va.viscous, vf=spec.fa.viscous,
                cvp=spec.va.coulomb, cvn=spec.va.coulomb_negative, cfp=spec.fa.coulomb,
                cfn=spec.fa.coulomb_negative, Iv=spec.va.inertia, If=spec.fa.inertia,
                tv=abs(spec.g_v) * tau_D, tf=abs(spec.g_f) * tau_D)


@dataclass
class DesignModel:
    """How an RSF vector becomes drive parameters: the base transmission for fixed joints,
    the catalog (or the base actuators, ``catalog=None``) for the varied ones.

    Parameters
    ----------
    base : Transmission
        The robot's transmission; fixed joints keep their spec (PFVA or Gear).
    varied : sequence of joint names
        Joints whose ρ the design sets (in this order).
    design_torque : (n,) joint design torques τ_D [N·m]
    catalog : Catalog or None
        Catalog actuators on the varied joints; ``None`` keeps each varied joint's own
        prime movers, efficiencies, friction and back-end ratios and changes only ρ (the
        gear-train inertia is re-reflected), as :meth:`Transmission.with_rsf` does.
    extrapolate : bool
        Allow catalog queries outside its ranges.
    """

    base: Transmission
    varied: tuple[str, ...]
    design_torque: np.ndarray
    catalog: Catalog | None = None
    extrapolate: bool = False

    def __post_init__(self) -> None:
        names = self.base.joint_names
        self.varied = tuple(self.varied)
        self.idx = np.array([names.index(j) for j in self.varied], dtype=int)
        fixed = {k: np.array([_spec_params(self.base.specs[j], float(self.design_torque[i]))[k]
                              for i, j in enumerate(names)], dtype=float) for k in _FIELDS}
        self._fixed = fixed
        pf = np.array([isinstance(self.base.specs[j], PFVA) for j in names])
        pf[self.idx] = True
        self.pfva = pf
        if self.catalog is None:
            bad = [j for j in self.varied if not isinstance(self.base.specs[j], PFVA)]
            if bad:
                raise ValueError(f"joint(s) {bad} are Gear joints in the robot's transmission; "
                                 "varying their rsf needs a catalog (the default one, or "
                                 "--catalog FILE) to size their PFVA")
            self._keep = [self.base.specs[j] for j in self.varied]

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.base.joint_names

    def params(self, rsf: np.ndarray) -> DesignParams:
        """Drive parameters of D designs, ``rsf`` (D, k) over the varied joints."""
        r = np.atleast_2d(np.asarray(rsf, dtype=float))
        D = r.shape[0]
        out = {k: np.repeat(v[None, :], D, axis=0) for k, v in self._fixed.items()}
        ix = self.idx
        if self.catalog is not None:
            tD = self.design_torque[ix][None, :]
            self.catalog.check(r, tD, joints=self.varied, extrapolate=self.extrapolate)
            a = self.catalog.actuators(r, tD, extrapolate=self.extrapolate)
            gv, gf = 1.0 / (1.0 + r), r / (1.0 + r)
            Ig = a.gear_inertia
            vals = dict(rsf=r, gv=gv, gf=gf, bv=1.0, bf=1.0, Pvv=a.inertia_va + Ig * gv * gv,
                        Pvf=Ig * gv * gf, Pff=a.inertia_fa + Ig * gf * gf, ev=a.eta_va,
                        evb=a.eta_va_back, ef=a.eta_fa, efb=a.eta_fa_back, vv=0.0, vf=0.0,
                        cvp=0.0, cvn=0.0, cfp=0.0, cfn=0.0, Iv=a.inertia_va, If=a.inertia_fa,
                        tv=a.torque_va, tf=a.torque_fa)
        else:
            vals = {}
            sp = self._keep
            bv = np.array([s.va.backend_ratio for s in sp])
            bf = np.array([s.fa.backend_ratio for s in sp])
            gv, gf = bv / (1.0 + r), bf * r / (1.0 + r)
            Ig = np.array([s.gear_inertia or 0.0 for s in sp])
            gt = np.array([s.gear_train if s.gear_train is not None else (0.0, 0.0, 0.0)
                           for s in sp], dtype=float).reshape(-1, 3)
            Iv = np.array([s.va.inertia for s in sp])
            If = np.array([s.fa.inertia for s in sp])
            tD = self.design_torque[ix]
            vals = dict(rsf=r, gv=gv, gf=gf, bv=bv, bf=bf,
                        Pvv=Iv + Ig * gv * gv + gt[:, 0], Pvf=Ig * gv * gf + gt[:, 1],
                        Pff=If + Ig * gf * gf + gt[:, 2],
                        ev=np.array([s.va.efficiency for s in sp]),
                        evb=np.array([s.va.eta_backdrive for s in sp]),
                        ef=np.array([s.fa.efficiency for s in sp]),
                        efb=np.array([s.fa.eta_backdrive for s in sp]),
                        vv=np.array([s.va.viscous for s in sp]),
                        vf=np.array([s.fa.viscous for s in sp]),
                        cvp=np.array([s.va.coulomb for s in sp]),
                        cvn=np.array([s.va.coulomb_negative for s in sp]),
                        cfp=np.array([s.fa.coulomb for s in sp]),
                        cfn=np.array([s.fa.coulomb_negative for s in sp]),
                        Iv=Iv, If=If, tv=np.abs(1.0 / (1.0 + r)) * tD,
                        tf=np.abs(r / (1.0 + r)) * tD)
        for k, v in vals.items():
            out[k][:, ix] = v
        return DesignParams(**out, pfva=self.pfva.copy())

    def transmission(self, rsf: np.ndarray) -> Transmission:
        """The :class:`Transmission` of one design (for cross-checks and export)."""
        r = np.asarray(rsf, dtype=float).ravel()
        specs = dict(self.base.specs)
        for j, i, v in zip(self.varied, self.idx, r):
            if self.catalog is not None:
                specs[j] = self.catalog.pfva(float(v), float(self.design_torque[i]),
                                             extrapolate=self.extrapolate)
            else:
                from dataclasses import replace

                specs[j] = replace(self.base.specs[j], rsf=float(v))
        return Transmission(self.base.joint_names, specs,
                            dict(zip(self.base.joint_names, self.base.offset)))


# ----------------------------------------------------------------------------- evaluation
def _input_coefs(P: DesignParams, role: str, efficiency: str) -> np.ndarray:
    """(D, n, 6) coefficients of the basis for the VA (``"va"``) or FA inputs."""
    s = P.gv**2 + P.gf**2
    if role == "va":
        g, eta, etab, Pc = P.gv, P.ev, P.evb, (P.Pvv * P.gv + P.Pvf * P.gf) / s
        visc, cp, cn = P.vv, P.cvp, P.cvn
    else:
        g, eta, etab, Pc = P.gf, P.ef, P.efb, (P.Pvf * P.gv + P.Pff * P.gf) / s
        visc, cp, cn = P.vf, P.cfp, P.cfn
    if efficiency == "dissertation":
        A, B = g, g * etab
    elif efficiency == "power_flow":
        A, B = g / eta, g * etab
    else:
        A, B = g, np.zeros_like(g)
    pos_c = np.where(g >= 0, cp, -cn)       # coefficient of [θ̇ > 0]
    neg_c = np.where(g >= 0, -cn, cp)       # coefficient of [θ̇ < 0]
    return np.stack([A, B, Pc, visc * g / s, pos_c, neg_c], axis=-1)


def _unique_rows(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique rows of a (D, k) array and the inverse index (D,)."""
    if x.shape[0] == 1:
        return x, np.zeros(1, dtype=int)
    u, inv = np.unique(x, axis=0, return_inverse=True)
    return u, inv.ravel()


def _combine(C: np.ndarray, S: np.ndarray) -> np.ndarray:
    """Σ_k C[:, k] S[k] for C (u, K), S (K, T): elementwise, so every row's value depends on
    its own coefficients only (a BLAS product's rounding changes with the number of rows,
    and a study's table must not depend on how it was chunked)."""
    out = C[:, :1] * S[0]
    for k in range(1, C.shape[1]):
        out += C[:, k: k + 1] * S[k]
    return out


def _input_stats(S: np.ndarray, dth: np.ndarray, w: np.ndarray, C: np.ndarray,
                 block: int = 256) -> tuple[np.ndarray, ...]:
    """Peak |Γ|, peak |Γ θ̇|, ∫|Γ θ̇| dt, ∫max(Γ θ̇, 0) dt and ∫max(−Γ θ̇, 0) dt of U
    coefficient rows C (U, K) on basis S (K, T)."""
    keep = np.flatnonzero(np.any(C != 0, axis=0))
    if keep.size == 0:
        return tuple(np.zeros(C.shape[0]) for _ in range(5))
    S, C = S[keep], C[:, keep]
    U = C.shape[0]
    pk, pp, ia, ip, im = (np.empty(U) for _ in range(5))
    for a in range(0, U, block):
        G = _combine(C[a: a + block], S)                   # (u, T) torques
        pk[a: a + block] = np.maximum(G.max(1), -G.min(1))
        G *= dth
        pp[a: a + block] = np.maximum(G.max(1), -G.min(1))
        ip[a: a + block] = (np.maximum(G, 0.0) * w).sum(1)   # not BLAS: row-independent
        im[a: a + block] = (np.maximum(-G, 0.0) * w).sum(1)
        np.abs(G, out=G)
        G *= w
        ia[a: a + block] = G.sum(1)
    return pk, pp, ia, ip, im


def evaluate(task: TaskData, P: DesignParams, *, efficiency: str = "dissertation",
             basis: tuple[np.ndarray, tuple[str, ...]] | None = None) -> dict[str, np.ndarray]:
    """Every objective of :data:`OBJECTIVES` and :data:`PER_JOINT` for D designs.

    Parameters
    ----------
    task : TaskData
    P : DesignParams of D designs
    efficiency : {"lossless", "dissertation", "power_flow"}
    basis : ``task.basis(efficiency)``, precomputed by callers that evaluate many chunks

    Returns
    -------
    dict column name → (D,) array
    """
    if efficiency not in EFFICIENCY_MODELS:
        raise ValueError(f"efficiency = {efficiency!r}; expected one of {EFFICIENCY_MODELS}")
    S, _ = basis if basis is not None else task.basis(efficiency)
    names = task.joint_names
    n, D = task.n, P.D
    dth, w = task.dtheta, task.w
    out: dict[str, np.ndarray] = {}
    s = P.gv**2 + P.gf**2
    pf = P.pfva[None, :] & np.ones((D, 1), dtype=bool)
    # ---- per-input peaks, powers and futile energy: once per distinct (joint, design)
    stats = {k: np.zeros((D, n)) for k in ("pk_va", "pk_fa", "pp_va", "pp_fa", "fut", "es_va",
                                            "es_fa", "ea_va", "ea_fa")}
    Cv = _input_coefs(P, "va", efficiency)
    Cf = _input_coefs(P, "fa", efficiency)
    cC, cR, cV = P.gf / s, (P.gv - P.gf) / s, P.gv / s
    fut_coef = np.where((cR * cV < 0) | (cC * cV < 0), np.minimum(np.abs(cR), np.abs(cC)), 0.0)
    for j in range(n):
        for role, C in (("va", Cv), ("fa", Cf)):
            if role == "fa" and not P.pfva[j]:
                for k in ("pk_fa", "pp_fa", "es_fa", "ea_fa"):
                    stats[k][:, j] = np.nan
                continue
            U, inv = _unique_rows(C[:, j, :])
            pk, pp, ia, ip, im = _input_stats(S[j], dth[:, j], w, U)
            g = P.gv[:, j] if role == "va" else P.gf[:, j]
            c = g / s[:, j]                                 # input power = c Γ θ̇
            stats[f"pk_{role}"][:, j] = pk[inv]
            stats[f"pp_{role}"][:, j] = pp[inv] * np.abs(c)
            stats[f"es_{role}"][:, j] = np.abs(c) * np.where(c >= 0, ip[inv], im[inv])
            stats[f"ea_{role}"][:, j] = np.abs(c) * np.where(c >= 0, im[inv], ip[inv])
            if role == "va":
                stats["fut"][:, j] = ia[inv] * fut_coef[:, j] * P.pfva[j]
    tau = task.tau
    Pout = w @ np.abs(tau * dth)                               # (n,) output energy [J]
    out["peak_torque_va"] = stats["pk_va"].sum(1)
    out["peak_torque_fa"] = np.nansum(stats["pk_fa"], 1)
    out["peak_power_va"] = stats["pp_va"].sum(1)
    out["peak_power_fa"] = np.nansum(stats["pp_fa"], 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        out["futile_power"] = stats["fut"].sum(1) / Pout.sum() if Pout.sum() > 0 else \
            np.zeros(D)
    # ---- disturbance response, sensitivity, coupling, efficiency: O(n) per design
    if efficiency == "lossless":
        bv, bf = np.ones_like(P.evb), np.ones_like(P.efb)
    else:
        bv, bf = P.evb, P.efb
    va_r = np.abs(P.gv) * bv * task.response
    fa_r = np.where(pf, np.abs(P.gf) * bf * task.response, 0.0)
    tot = (va_r + fa_r).sum(1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        share = np.where(tot > 0, fa_r / tot, 0.0)
        sens = np.where(pf, np.abs(P.gf) * bf / (np.abs(P.gv) * bv), np.nan)
    out["fa_share"] = share.sum(1)
    # differential-side ratios: coupling mu = g_v g_f and Eq. 4.12 with lambda = φ̇_v/φ̇_f
    dgv, dgf = P.gv / P.bv, np.where(pf, P.gf / P.bf, 0.0)
    mu = np.where(pf, dgv * dgf, 0.0)
    out["coupling_max"] = mu.max(1)
    with np.errstate(invalid="ignore", divide="ignore"):
        lam = (P.gv * P.bv) / (P.gf * P.bf)
        rho = dgf / dgv
        eta_j = np.where(pf, (lam + rho) / (lam / P.ev + rho / P.ef), P.ev)
    Edrive = w @ np.clip(tau * dth, 0.0, None)                 # (n,) driving output energy
    if Edrive.sum() > 0:
        out["efficiency_mean"] = Edrive.sum() / (Edrive[None, :] / eta_j).sum(1)
    else:
        out["efficiency_mean"] = eta_j.mean(1)
    out["motor_inertia"] = (P.Iv + np.where(pf, P.If, 0.0)).sum(1)
    # ---- energy both ways: supplied and absorbed by the inputs, round trip over the task
    Eload = w @ np.clip(-tau * dth, 0.0, None)                 # (n,) energy the load puts in
    es = stats["es_va"] + np.nan_to_num(stats["es_fa"])
    ea = stats["ea_va"] + np.nan_to_num(stats["ea_fa"])
    out["energy_supplied"] = es.sum(1)
    out["energy_absorbed"] = ea.sum(1)
    with np.errstate(invalid="ignore", divide="ignore"):
        rt_j = (Edrive[None, :] + ea) / (es + Eload[None, :])
        rt_in = {r: (a * Edrive + stats[f"ea_{r}"]) / (stats[f"es_{r}"] + a * Eload)
                 for r, a in (("va", P.gv**2 / s), ("fa", P.gf**2 / s))}
        out["efficiency_roundtrip"] = (Edrive.sum() + ea.sum(1)) / (es.sum(1) + Eload.sum())
    # ---- GRSF at the reference pose: (D, n, n) symmetric eigenproblems
    Jr = task.jacobian_ref
    if np.all(P.pfva) and Jr.size:
        JtJ = Jr.T @ Jr
        rank = int(np.linalg.matrix_rank(Jr))
        kv = np.linalg.eigvalsh(JtJ[None] * (P.gv[:, :, None] * P.gv[:, None, :]))
        kf = np.linalg.eigvalsh(JtJ[None] * (P.gf[:, :, None] * P.gf[:, None, :]))
        kv, kf = np.sqrt(np.clip(kv, 0, None)), np.sqrt(np.clip(kf, 0, None))
        lo = n - rank
        with np.errstate(invalid="ignore", divide="ignore"):
            out["grsf_min"] = kf[:, lo] / kv[:, lo]
            out["grsf_max"] = kf[:, -1] / kv[:, -1]
    else:
        out["grsf_min"] = np.full(D, np.nan)
        out["grsf_max"] = np.full(D, np.nan)
    # ---- PVKE: ε_f = 1 − ε_v over the moving samples, one product over the designs
    moving = np.linalg.norm(dth, axis=1) > 1e-9
    if moving.any():
        dm = dth[moving]
        q = (dm * task.M_dtheta[moving]).T                      # (n, Tm)
        d2 = (dm * dm).T
        av = P.gv**2 / s
        beta = (P.gv**2 * P.Pvv + 2 * P.gv * P.gf * P.Pvf + P.gf**2 * P.Pff) / s**2
        gam = P.gv * (P.Pvv * P.gv + P.Pvf * P.gf) / s**2
        A, Sq, qs = np.hstack([av, gam]), np.vstack([q, d2]), q.sum(0)
        ev = np.empty(D)
        for a in range(0, D, 64):     # rows in blocks that stay in cache
            num = _combine(A[a: a + 64], Sq)
            den = _combine(beta[a: a + 64], d2)
            den += qs
            ev[a: a + 64] = (num / den).mean(1)
        out["pvke_fa"] = 1.0 - ev
    else:
        out["pvke_fa"] = np.full(D, np.nan)
    # ---- per joint columns
    for j, nm in enumerate(names):
        out[f"fa_share.{nm}"] = share[:, j]
        out[f"fa_response.{nm}"] = np.where(pf[:, j], fa_r[:, j], np.nan)
        out[f"va_response.{nm}"] = va_r[:, j]
        out[f"sensitivity.{nm}"] = sens[:, j]
        out[f"coupling.{nm}"] = mu[:, j]
        out[f"efficiency.{nm}"] = eta_j[:, j]
        out[f"peak_torque_va.{nm}"] = stats["pk_va"][:, j]
        out[f"peak_torque_fa.{nm}"] = stats["pk_fa"][:, j]
        out[f"peak_power_va.{nm}"] = stats["pp_va"][:, j]
        out[f"peak_power_fa.{nm}"] = stats["pp_fa"][:, j]
        out[f"design_torque_va.{nm}"] = P.tv[:, j]
        out[f"design_torque_fa.{nm}"] = np.where(pf[:, j], P.tf[:, j], np.nan)
        out[f"energy_supplied_va.{nm}"] = stats["es_va"][:, j]
        out[f"energy_supplied_fa.{nm}"] = stats["es_fa"][:, j]
        out[f"energy_absorbed_va.{nm}"] = stats["ea_va"][:, j]
        out[f"energy_absorbed_fa.{nm}"] = stats["ea_fa"][:, j]
        out[f"efficiency_roundtrip.{nm}"] = rt_j[:, j]
        out[f"efficiency_roundtrip_va.{nm}"] = rt_in["va"][:, j]
        out[f"efficiency_roundtrip_fa.{nm}"] = rt_in["fa"][:, j]
    return out


def design_torques(task: TaskData, P: DesignParams, M: np.ndarray, *,
                   efficiency: str = "dissertation") -> InputTorques:
    """Partitioned input torques (Fig. 8.9) of one design (``P.D == 1``), from the task's
    joint-space signals and the mass matrices ``M`` (T, n, n) (own/coupling split).

    Inputs are ordered as the design's transmission orders them: the primary input of every
    joint, then the FA of every PFVA joint. Equal to
    :func:`~pfva_dyn.dynamics.partitioned_inverse_dynamics` of the design's robot on the
    minimum-norm input motion, to round-off.
    """
    if P.D != 1:
        raise ValueError(f"design_torques takes one design, got {P.D}")
    n = task.n
    p0 = {k: getattr(P, k)[0] for k in _FIELDS}
    pf = P.pfva
    fj = np.flatnonzero(pf)
    s = p0["gv"] ** 2 + p0["gf"] ** 2
    ddth, dth = task.ddtheta, task.dtheta
    av = p0["gv"] ** 2 / s
    Mv = np.einsum("tij,tj->ti", M, ddth * av)
    Mf = task.tau_inertial - Mv
    gv, gf = p0["gv"], p0["gf"][fj]
    own = np.concatenate([gv * Mv, gf * Mf[:, fj]], axis=1)
    coup = np.concatenate([gv * Mf, gf * Mv[:, fj]], axis=1)
    cor = np.concatenate([gv * task.tau_coriolis, gf * task.tau_coriolis[:, fj]], axis=1)
    gra = np.concatenate([gv * task.tau_gravity, gf * task.tau_gravity[:, fj]], axis=1)
    load = np.concatenate([gv * task.tau_load, gf * task.tau_load[:, fj]], axis=1)
    ev = np.concatenate([p0["ev"], p0["ef"][fj]])
    eb = np.concatenate([p0["evb"], p0["efb"][fj]])
    g_in = np.concatenate([gv, gf])
    s_in = np.concatenate([s, s[fj]])
    jin = np.concatenate([np.arange(n), fj])
    dphi = dth[:, jin] * (g_in / s_in)
    ddphi = ddth[:, jin] * (g_in / s_in)
    if efficiency == "dissertation":
        gra, load = gra * eb, load * eb
    elif efficiency == "power_flow":
        tr = own + coup + cor + gra + load
        sc = np.where(tr * dphi >= 0.0, 1.0 / ev, eb)
        own, coup, cor, gra, load = own * sc, coup * sc, cor * sc, gra * sc, load * sc
    m = n + len(fj)
    Pi = np.zeros((m, m))
    Pi[np.arange(n), np.arange(n)] = p0["Pvv"]
    for c, j in enumerate(fj):
        Pi[n + c, n + c] = p0["Pff"][j]
        Pi[j, n + c] = Pi[n + c, j] = p0["Pvf"][j]
    own = own + ddphi * np.diag(Pi)
    coup = coup + ddphi @ (Pi - np.diag(np.diag(Pi))).T
    visc = np.concatenate([p0["vv"], p0["vf"][fj]])
    cp = np.concatenate([p0["cvp"], p0["cfp"][fj]])
    cn = np.concatenate([p0["cvn"], p0["cfn"][fj]])
    fr = visc * dphi + cp * (dphi > 0) - cn * (dphi < 0)
    names = tuple(f"{task.joint_names[j]}.{'va' if pf[j] else 'motor'}" for j in range(n)) + \
        tuple(f"{task.joint_names[j]}.fa" for j in fj)
    return InputTorques(own, coup, cor, gra, load, fr, names=names, n=n, efficiency=efficiency)
