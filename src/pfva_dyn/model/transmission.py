"""The transmission layer: how each joint of a robot is driven.

Every actuated joint is driven either by a :class:`PFVA` (two inputs, a Velocity
Actuator ``va`` and a Force Actuator ``fa``, summed by a differential) or by a
:class:`Gear` (one ``motor`` input, a conventional geared or direct-drive joint).

A :class:`Transmission` collects one spec per joint and builds, once, the constant
matrices the dynamics need (design note §2):

* ``G`` (n × m): joint velocity from input velocities, ``θ̇ = G φ̇``;
* ``Pi`` (m × m): the input dynamic coupling matrix Π_M = Π_P + Π_C;
* efficiencies per input, friction parameters per input.

Input ordering
--------------
The m inputs are ordered as ``φ = [φ_v; φ_f]``: first one *primary* input per joint in
joint order (the VA of a PFVA joint, the motor of a geared joint), then the FA inputs of
the PFVA joints in joint order. For an all-PFVA robot this is exactly the dissertation's
``φ = [φ_v; φ_f] ∈ R²ⁿ``. Inputs are named ``"<joint>.va"``, ``"<joint>.fa"`` and
``"<joint>.motor"``.

Conventions
-----------
All angles and velocities are at the prime-mover shafts, after any back-end ratio
(belt or gear) between motor and differential (Eq. 7.9–7.10). For a PFVA joint with RSF
ρ the differential ratios are g_v = 1/(1+ρ), g_f = ρ/(1+ρ); with back-end velocity ratios
b_v, b_f (differential input speed / motor speed) the motor-side ratios are g_v b_v and
g_f b_f. A :class:`Gear` of reduction N has ratio 1/N (N = 1 is direct drive).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from .._validate import real

__all__ = [
    "InputSpec",
    "PFVA",
    "Gear",
    "Transmission",
    "TransmissionError",
    "rsf_ratios",
]


class TransmissionError(ValueError):
    """A transmission spec is invalid: the message names the field, the value and
    what was expected."""


def _check_finite(owner: str, name: str, value: Any) -> float:
    return real(owner, name, value, error=TransmissionError)


def rsf_ratios(rsf: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Differential velocity ratios from the Relative Scale Factor.

    Parameters
    ----------
    rsf : float or array
        ρ = g_f / g_v (dimensionless), ρ ≠ −1.

    Returns
    -------
    g_v, g_f : arrays of the shape of ``rsf``
        g_v = 1/(1+ρ), g_f = ρ/(1+ρ); g_v + g_f = 1.
    """
    r = np.asarray(rsf, dtype=float)
    return 1.0 / (1.0 + r), r / (1.0 + r)


@dataclass(frozen=True)
class InputSpec:
    """One prime mover (motor) and what sits between it and the joint or differential.

    Parameters
    ----------
    inertia : float
        Prime-mover (rotor) inertia about its shaft [kg·m²], ≥ 0.
    backend_ratio : float
        Back-end velocity ratio b (differential input speed / motor speed) of a belt or
        gear between the motor and a PFVA differential (Eq. 7.9–7.10); 1 = none. Must be
        1 for the motor of a :class:`Gear` (its reduction carries the ratio).
    efficiency : float
        Forward efficiency η in (0, 1], used when this input drives.
    backdrive_efficiency : float or None
        Backdriving efficiency η_b in (0, 1], used when this input is driven (and by the
        dissertation's model for static loads). ``None`` means equal to ``efficiency``.
    viscous : float
        Viscous friction at the shaft [N·m·s/rad], ≥ 0.
    coulomb : float
        Coulomb friction level for positive velocity [N·m], ≥ 0.
    coulomb_neg : float or None
        Coulomb level for negative velocity [N·m]; ``None`` means equal to ``coulomb``.
    """

    inertia: float = 0.0
    backend_ratio: float = 1.0
    efficiency: float = 1.0
    backdrive_efficiency: float | None = None
    viscous: float = 0.0
    coulomb: float = 0.0
    coulomb_neg: float | None = None

    def __post_init__(self) -> None:
        self.validate("InputSpec")   # refused where it is made, not where it is used

    def validate(self, owner: str) -> None:
        """Raise :class:`TransmissionError` naming ``owner`` and the field if invalid."""
        for f in ("inertia", "viscous", "coulomb"):
            v = _check_finite(owner, f, getattr(self, f))
            if v < 0:
                raise TransmissionError(f"{owner}: {f} = {v!r} must be >= 0")
        if self.coulomb_neg is not None and _check_finite(owner, "coulomb_neg",
                                                          self.coulomb_neg) < 0:
            raise TransmissionError(f"{owner}: coulomb_neg = {self.coulomb_neg!r} must be >= 0")
        b = _check_finite(owner, "backend_ratio", self.backend_ratio)
        if b == 0:
            raise TransmissionError(f"{owner}: backend_ratio = 0 is not a transmission; "
                                    "expected a nonzero velocity ratio")
        for f in ("efficiency", "backdrive_efficiency"):
            v = getattr(self, f)
            if v is None:
                continue
            v = _check_finite(owner, f, v)
            if not 0.0 < v <= 1.0:
                raise TransmissionError(f"{owner}: {f} = {v!r} must lie in (0, 1]")

    @property
    def eta_backdrive(self) -> float:
        """Backdriving efficiency with the default applied."""
        return self.efficiency if self.backdrive_efficiency is None else self.backdrive_efficiency

    @property
    def coulomb_negative(self) -> float:
        """Coulomb level for negative velocity with the default applied [N·m]."""
        return self.coulomb if self.coulomb_neg is None else self.coulomb_neg


@dataclass(frozen=True)
class PFVA:
    """A Parallel Force/Velocity Actuator driving one joint.

    Parameters
    ----------
    rsf : float
        Relative Scale Factor ρ = g_f/g_v. ρ > 0 positive-ratio drive, ρ < 0 negative-ratio
        drive. |ρ| ≥ 1 by definition (the VA is the input with the higher reduction);
        ρ = −1 is singular. Values with |ρ| < 1 need ``allow_low_rsf=True``.
    va, fa : InputSpec
        The Velocity Actuator and Force Actuator prime movers.
    gear_inertia : float or None
        A differential gear-train inertia I_g [kg·m²] moving at the joint speed, reflected
        onto the inputs as I_g·[[a², a c], [a c, c²]] with the motor-side ratios a = g_v b_v,
        c = g_f b_f (Appendix D: 0.0146 kg·m²). Recomputed when ρ changes.
    gear_train : tuple of 3 floats or None
        Explicit gear-train inertias at the motor shafts (I_vv, I_vf, I_ff) [kg·m²]; added to
        the ``gear_inertia`` term. They do not change with ρ.
    allow_low_rsf : bool
        Opt in to |ρ| < 1 (the "VA" then has the lower reduction).
    """

    rsf: float
    va: InputSpec = field(default_factory=InputSpec)
    fa: InputSpec = field(default_factory=InputSpec)
    gear_inertia: float | None = None
    gear_train: tuple[float, float, float] | None = None
    allow_low_rsf: bool = False

    def __post_init__(self) -> None:
        self.validate()   # refused where it is made, not where it is used

    def validate(self, joint: str | None = None) -> None:
        """Raise :class:`TransmissionError` naming the joint (if given) and field if invalid."""
        owner = "PFVA" if joint is None else f"joint {joint!r} (PFVA)"
        r = _check_finite(owner, "rsf", self.rsf)
        if abs(r + 1.0) < 1e-12:
            raise TransmissionError(f"{owner}: rsf = {self.rsf!r} is singular "
                                    "(g_v = 1/(1+rsf) is infinite); expected rsf != -1")
        if r == 0.0:
            raise TransmissionError(f"{owner}: rsf = 0 leaves the FA disconnected; "
                                    "expected |rsf| >= 1")
        if abs(r) < 1.0 and not self.allow_low_rsf:
            raise TransmissionError(
                f"{owner}: rsf = {self.rsf!r} has |rsf| < 1, i.e. the VA has the lower "
                "reduction; expected |rsf| >= 1, or pass allow_low_rsf=True to opt in")
        for role, spec in (("va", self.va), ("fa", self.fa)):
            if not isinstance(spec, InputSpec):
                raise TransmissionError(f"{owner}: {role} = {spec!r}; expected an InputSpec")
            spec.validate(f"{owner} {role}")
        if self.gear_inertia is not None:
            v = _check_finite(owner, "gear_inertia", self.gear_inertia)
            if v < 0:
                raise TransmissionError(f"{owner}: gear_inertia = {v!r} must be >= 0")
        if self.gear_train is not None:
            gt = tuple(self.gear_train)
            if len(gt) != 3:
                raise TransmissionError(f"{owner}: gear_train = {self.gear_train!r} must be "
                                        "(I_vv, I_vf, I_ff)")
            ivv, ivf, iff = (_check_finite(owner, f"gear_train[{k}]", x) for k, x in enumerate(gt))
            if ivv < 0 or iff < 0 or ivv * iff - ivf**2 < -1e-15:
                gtf = tuple(float(x) for x in gt)
                raise TransmissionError(f"{owner}: gear_train = {gtf!r} is not positive "
                                        "semidefinite; expected I_vv >= 0, I_ff >= 0, "
                                        "I_vv*I_ff >= I_vf**2")

    @property
    def g_v(self) -> float:
        """Differential VA ratio g_v = 1/(1+ρ)."""
        return 1.0 / (1.0 + self.rsf)

    @property
    def g_f(self) -> float:
        """Differential FA ratio g_f = ρ/(1+ρ)."""
        return self.rsf / (1.0 + self.rsf)

    @property
    def ratios(self) -> tuple[float, float]:
        """Motor-side velocity ratios (g_v b_v, g_f b_f)."""
        return self.g_v * self.va.backend_ratio, self.g_f * self.fa.backend_ratio

    def coupling_block(self) -> np.ndarray:
        """The 2×2 block of Π_M for this joint [kg·m²]: prime movers plus gear train."""
        a, c = self.ratios
        blk = np.diag([self.va.inertia, self.fa.inertia]).astype(float)
        if self.gear_inertia:
            blk += self.gear_inertia * np.array([[a * a, a * c], [a * c, c * c]])
        if self.gear_train is not None:
            ivv, ivf, iff = self.gear_train
            blk += np.array([[ivv, ivf], [ivf, iff]], dtype=float)
        return blk


@dataclass(frozen=True)
class Gear:
    """A conventional single-input joint drive: motor, gear of reduction N, joint.

    Parameters
    ----------
    reduction : float
        N = motor speed / joint speed (nonzero; 1 = direct drive, negative reverses).
    motor : InputSpec
        The prime mover; its ``backend_ratio`` must be 1.
    gear_inertia : float
        Gear inertia at the motor shaft [kg·m²], ≥ 0 (added to the rotor inertia).
    """

    reduction: float = 1.0
    motor: InputSpec = field(default_factory=InputSpec)
    gear_inertia: float = 0.0

    def __post_init__(self) -> None:
        self.validate()   # refused where it is made, not where it is used

    def validate(self, joint: str | None = None) -> None:
        """Raise :class:`TransmissionError` naming the joint (if given) and field if invalid."""
        owner = "Gear" if joint is None else f"joint {joint!r} (Gear)"
        n = _check_finite(owner, "reduction", self.reduction)
        if n == 0:
            raise TransmissionError(f"{owner}: reduction = 0 is not a transmission; "
                                    "expected a nonzero ratio (1 = direct drive)")
        if not isinstance(self.motor, InputSpec):
            raise TransmissionError(f"{owner}: motor = {self.motor!r}; expected an InputSpec")
        self.motor.validate(f"{owner} motor")
        if self.motor.backend_ratio != 1.0:
            raise TransmissionError(f"{owner} motor: backend_ratio = "
                                    f"{self.motor.backend_ratio!r}; a Gear carries its ratio in "
                                    "`reduction`, expected backend_ratio = 1")
        gi = _check_finite(owner, "gear_inertia", self.gear_inertia)
        if gi < 0:
            raise TransmissionError(f"{owner}: gear_inertia = {gi!r} must be >= 0")

    @property
    def ratio(self) -> float:
        """Velocity ratio joint/motor = 1/N."""
        return 1.0 / self.reduction


JointSpec = PFVA | Gear


@contextmanager
def naming(where: str) -> Iterator[None]:
    """A :class:`TransmissionError` raised inside is raised again prefixed ``"<where>: "``
    (the file and table, or the joint, a spec was made for)."""
    try:
        yield
    except TransmissionError as e:
        raise TransmissionError(f"{where}: {e}") from None


def _replaced(joint: str, spec: Any, **changes: Any) -> Any:
    """``dataclasses.replace(spec, **changes)``, a refusal naming the joint."""
    with naming(f"joint {joint!r}"):
        return replace(spec, **changes)


class Transmission:
    """The transmission layer of a whole robot, with its constant matrices built once.

    Parameters
    ----------
    joint_names : sequence of str
        The robot's actuated joints in model (velocity) order, n of them.
    specs : mapping joint name → PFVA or Gear
        One spec per joint. Unknown joint names and missing joints raise.
    offsets : mapping joint name → float, optional
        Joint angle at zero input angles [rad]: θ = G φ + offset.

    Attributes
    ----------
    n, m, p : int
        Joints, inputs, PFVA joints (m = n + p).
    input_names : tuple of str
        ``"<joint>.va"``/``"<joint>.motor"`` for the n primary inputs, then ``"<joint>.fa"``.
    G : (n, m) array
        θ̇ = G φ̇.
    Pi, Pi_inv : (m, m) arrays
        Π_M [kg·m²] and its inverse.
    g : (m,) array
        Motor-side ratio of each input (its single nonzero entry in G).
    input_joint : (m,) int array
        Joint index of each input.
    fa_joint : (p,) int array
        Joint index of each FA input (inputs n..m-1).
    eta_forward, eta_backdrive : (m,) arrays
        Efficiencies per input.
    viscous, coulomb_pos, coulomb_neg : (m,) arrays
        Friction per input.
    """

    def __init__(self, joint_names: Sequence[str], specs: Mapping[str, JointSpec],
                 offsets: Mapping[str, float] | None = None) -> None:
        names = tuple(joint_names)
        if len(set(names)) != len(names):
            raise TransmissionError(f"joint_names {names!r} contain duplicates")
        unknown = [k for k in specs if k not in names]
        if unknown:
            raise TransmissionError(f"transmission spec names unknown joint(s) {unknown}; "
                                    f"the robot's joints are {list(names)}")
        missing = [j for j in names if j not in specs]
        if missing:
            raise TransmissionError(f"no transmission spec for joint(s) {missing}; every joint "
                                    "needs a PFVA or a Gear (use Gear() for direct drive)")
        for j in names:
            s = specs[j]
            if not isinstance(s, (PFVA, Gear)):
                raise TransmissionError(f"joint {j!r}: spec {s!r} is not a PFVA or a Gear")
            s.validate(j)
        offs = dict(offsets or {})
        bad = [k for k in offs if k not in names]
        if bad:
            raise TransmissionError(f"offsets name unknown joint(s) {bad}; the robot's joints "
                                    f"are {list(names)}")
        self.joint_names: tuple[str, ...] = names
        self.specs: dict[str, JointSpec] = {j: specs[j] for j in names}
        self.offset = np.array([_check_finite(f"offset of {j!r}", "offset", offs.get(j, 0.0))
                                for j in names])
        self._build()

    # ------------------------------------------------------------------ building
    def _build(self) -> None:
        names = self.joint_names
        n = len(names)
        pf = [i for i, j in enumerate(names) if isinstance(self.specs[j], PFVA)]
        p = len(pf)
        m = n + p
        self.n, self.p, self.m = n, p, m
        self.pfva_joint = np.array(pf, dtype=int)
        self.fa_joint = self.pfva_joint.copy()
        self.input_joint = np.concatenate([np.arange(n), self.fa_joint]).astype(int)
        roles = []
        g = np.zeros(m)
        Pi = np.zeros((m, m))
        ins = [InputSpec()] * m
        for i, j in enumerate(names):
            s = self.specs[j]
            if isinstance(s, PFVA):
                roles.append("va")
                k = n + pf.index(i)
                a, c = s.ratios
                g[i], g[k] = a, c
                blk = s.coupling_block()
                Pi[i, i], Pi[i, k], Pi[k, i], Pi[k, k] = blk[0, 0], blk[0, 1], blk[1, 0], blk[1, 1]
                ins[i], ins[k] = s.va, s.fa
            else:
                roles.append("motor")
                g[i] = s.ratio
                Pi[i, i] = s.motor.inertia + s.gear_inertia
                ins[i] = s.motor
        roles += ["fa"] * p
        self.input_role: tuple[str, ...] = tuple(roles)
        self.input_names: tuple[str, ...] = tuple(
            f"{names[self.input_joint[k]]}.{roles[k]}" for k in range(m))
        self.g = g
        G = np.zeros((n, m))
        G[self.input_joint, np.arange(m)] = g
        self.G = G
        # Π_M must be SPD (design note §2, Eq. 8.46-8.48) on every PFVA joint; a Gear's motor
        # may be massless (a joint-side torque model of a conventional arm).
        for col, i in enumerate(pf):
            k = n + col
            blk = Pi[np.ix_([i, k], [i, k])]
            w = np.linalg.eigvalsh(blk)
            if w.min() <= 0.0:
                raise TransmissionError(
                    f"joint {names[i]!r} (PFVA): Pi_M block {blk.tolist()} is not positive "
                    f"definite (smallest eigenvalue {w.min():.3g} kg*m^2); expected positive "
                    "prime-mover inertias on both inputs and a gear train with "
                    "I_vf**2 < I_vv*I_ff")
        gear = np.array([i for i in range(n) if i not in pf], dtype=int)
        self.gear_joint = gear                      # joints (= input indices) of Gear joints
        self.Pi = Pi
        Pinv = np.zeros_like(Pi)
        for col, i in enumerate(pf):
            idx = np.ix_([i, n + col], [i, n + col])
            Pinv[idx] = np.linalg.inv(Pi[idx])
        for i in gear:
            if Pi[i, i] > 0:
                Pinv[i, i] = 1.0 / Pi[i, i]
        self.Pi_inv = Pinv
        self.eta_forward = np.array([s.efficiency for s in ins], dtype=float)
        self.eta_backdrive = np.array([s.eta_backdrive for s in ins], dtype=float)
        self.viscous = np.array([s.viscous for s in ins], dtype=float)
        self.coulomb_pos = np.array([s.coulomb for s in ins], dtype=float)
        self.coulomb_neg = np.array([s.coulomb_negative for s in ins], dtype=float)
        self.has_friction = bool(np.any(self.viscous) or np.any(self.coulomb_pos)
                                 or np.any(self.coulomb_neg))
        # Exact reduction of the 2n system (design note §2): K = G Π⁻¹, A = G Π⁻¹ Gᵀ (diagonal).
        # Per joint: A⁻¹ is the effective armature, W = A⁻¹ K maps input torques to the joint
        # torque. For a Gear joint A⁻¹ = I/g² and W = 1/g, also when the motor is massless.
        K = G @ Pinv
        A = np.einsum("ij,ij->i", K, G)
        arm = np.zeros(n)
        W = np.zeros((n, m))
        for i in pf:
            arm[i] = 1.0 / A[i]
            W[i] = K[i] * arm[i]
        for i in gear:
            arm[i] = Pi[i, i] / g[i] ** 2
            W[i, i] = 1.0 / g[i]
        self.K = K
        self.armature = arm                        # effective armature diag(A⁻¹) [kg·m²]
        self.W = W                                 # A⁻¹ K: joint torque from input torques
        self.PiinvGT = Pinv @ G.T                  # Π⁻¹ Gᵀ (zero rows for Gear inputs)
        # Minimum-norm inverse and null space (Eq. 8.27-8.28, 8.36).
        self.G_pinv = G.T / np.einsum("ij,ij->i", G, G)[None, :]
        N = np.zeros((m, p))
        for col, i in enumerate(pf):
            k = n + col
            N[i, col], N[k, col] = -g[k], g[i]
        self.N = N

    # ------------------------------------------------------------------ views
    @property
    def G_v(self) -> np.ndarray:
        """(n, n) VA (primary-input) block of G."""
        return self.G[:, : self.n]

    @property
    def G_f(self) -> np.ndarray:
        """(n, p) FA block of G."""
        return self.G[:, self.n:]

    @property
    def rsf(self) -> np.ndarray:
        """(n,) RSF per joint; NaN for a Gear joint."""
        return np.array([s.rsf if isinstance(s, PFVA) else np.nan for s in self.specs.values()])

    @property
    def is_pfva(self) -> np.ndarray:
        """(n,) bool, True where the joint is a PFVA."""
        return np.array([isinstance(s, PFVA) for s in self.specs.values()])

    @property
    def pfva_joints(self) -> tuple[str, ...]:
        """The names of the PFVA joints, in joint order."""
        return tuple(j for j in self.joint_names if isinstance(self.specs[j], PFVA))

    def index(self, name: str) -> int:
        """Index of input ``name`` (``"<joint>.va"`` etc.) in φ; clear error if unknown."""
        try:
            return self.input_names.index(name)
        except ValueError:
            raise KeyError(f"unknown input {name!r}; inputs are {list(self.input_names)}") \
                from None

    def __repr__(self) -> str:
        kinds = ", ".join(
            f"{j}: PFVA(rsf={s.rsf:g})" if isinstance(s, PFVA) else f"{j}: Gear(N={s.reduction:g})"
            for j, s in self.specs.items())
        return f"Transmission({kinds})"

    # ------------------------------------------------------------------ variants
    def with_rsf(self, rsf: float | Sequence[float] | Mapping[str, float] | np.ndarray
                 ) -> Transmission:
        """A copy with other RSF values (design scripts change ρ all the time).

        Parameters
        ----------
        rsf : float, sequence of n or p floats, or mapping joint → float
            A scalar applies to every PFVA joint; a sequence of length n is per joint (entries
            of Gear joints must be NaN or None), of length p per PFVA joint in order.

        Returns
        -------
        Transmission
            The new layer; ``gear_inertia`` terms are re-reflected with the new ratios,
            prime-mover inertias and efficiencies are kept.
        """
        pf_names = [j for j in self.joint_names if isinstance(self.specs[j], PFVA)]
        if isinstance(rsf, Mapping):
            new = dict(rsf)
            bad = [k for k in new if k not in pf_names]
            if bad:
                raise TransmissionError(f"with_rsf names joint(s) {bad} that are not PFVA "
                                        f"joints; PFVA joints are {pf_names}")
        elif np.ndim(rsf) == 0:
            new = dict.fromkeys(pf_names, real("with_rsf", "rsf", rsf, error=TransmissionError))
        else:
            try:
                vals = list(np.asarray(rsf, dtype=float).ravel())
            except (TypeError, ValueError):
                raise TransmissionError(f"with_rsf: rsf = {rsf!r}; expected numbers") from None
            if len(vals) == self.n:
                for j, v in zip(self.joint_names, vals):
                    if j not in pf_names and not np.isnan(v):
                        raise TransmissionError(f"with_rsf: joint {j!r} is a Gear, its entry "
                                                f"must be NaN, got {v!r}")
                new = {j: v for j, v in zip(self.joint_names, vals) if j in pf_names}
            elif len(vals) == self.p:
                new = dict(zip(pf_names, vals))
            else:
                raise TransmissionError(f"with_rsf: got {len(vals)} values; expected 1, "
                                        f"n = {self.n} or p = {self.p} (PFVA joints)")
        specs = {j: (_replaced(j, s, rsf=float(new[j])) if j in new else s)
                 for j, s in self.specs.items()}
        return Transmission(self.joint_names, specs, dict(zip(self.joint_names, self.offset)))

    def replace(self, joint: str, spec: JointSpec | None = None, **changes: Any) -> Transmission:
        """A copy with one joint's spec replaced, or fields of it changed.

        ``tr.replace("joint2", rsf=24.3)`` or ``tr.replace("joint2", Gear(100.0))``.
        """
        if joint not in self.specs:
            raise TransmissionError(f"unknown joint {joint!r}; joints are {list(self.joint_names)}")
        s = spec if spec is not None else self.specs[joint]
        if changes:
            allowed = {f.name for f in fields(s)}
            bad = [k for k in changes if k not in allowed]
            if bad:
                raise TransmissionError(f"{type(s).__name__} of {joint!r} has no field(s) {bad}; "
                                        f"fields are {sorted(allowed)}")
            s = _replaced(joint, s, **changes)
        specs = dict(self.specs)
        specs[joint] = s
        return Transmission(self.joint_names, specs, dict(zip(self.joint_names, self.offset)))

    @classmethod
    def uniform(cls, joint_names: Sequence[str], spec: JointSpec) -> Transmission:
        """The same spec on every joint."""
        return cls(joint_names, dict.fromkeys(joint_names, spec))

    # ------------------------------------------------------------------ kinematics
    def joint_positions(self, phi: np.ndarray) -> np.ndarray:
        """θ = G φ + offset. ``phi`` (..., m) → (..., n) [rad]."""
        return phi @ self.G.T + self.offset

    def joint_velocities(self, dphi: np.ndarray) -> np.ndarray:
        """θ̇ = G φ̇ (also θ̈ = G φ̈). (..., m) → (..., n)."""
        return dphi @ self.G.T

    def to_inputs(self, tau_joint: np.ndarray) -> np.ndarray:
        """Lossless reflection Gᵀ τ of joint torques (..., n) onto the inputs (..., m)."""
        return tau_joint @ self.G


def input_specs(tr: Transmission) -> Iterable[tuple[str, InputSpec]]:
    """(input name, InputSpec) pairs in input order."""
    out: list[tuple[str, InputSpec]] = []
    for name in tr.input_names:
        j, role = name.rsplit(".", 1)
        s = tr.specs[j]
        out.append((name, s.motor if isinstance(s, Gear) else getattr(s, role)))
    return out
