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

import weakref
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .robot import PFVARobot

__all__ = [
    "EFFICIENCY_MODELS",
    "InputTorques",
    "as_trajectory",
    "inverse_dynamics",
    "partitioned_inverse_dynamics",
    "reflected_inertia",
    "kinetic_energy",
    "potential_energy",
    "friction_torque",
    "load_torque",
    "forward_dynamics",
    "joint_torque_from_inputs",
    "dense_inverse_dynamics",
    "dense_forward_dynamics",
    "FastDynamics",
    "fast_dynamics",
    "forward_dynamics_single",
    "Rollouts",
]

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
    a = np.asarray(x, dtype=float)
    single = a.ndim == 1
    if single:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != width:
        raise ValueError(f"{name} has shape {np.shape(x)}; expected ({width},) or (T, {width})")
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


# ---------------------------------------------------------------------- per-robot constants
class _RowSparse:
    """A constant matrix with at most two nonzeros per row (G, W, Π_M, Π⁻¹ and the
    forward-dynamics maps all have this structure), applied to rows: ``x @ A.T`` as two
    gathers and a multiply-add, O(T·rows) instead of a dense O(T·rows·cols) product (which
    also keeps multithreaded BLAS out of the hot paths). Falls back to dense otherwise."""

    def __init__(self, A: np.ndarray) -> None:
        A = np.asarray(A, dtype=float)
        self.shape = A.shape
        nz = [np.flatnonzero(row) for row in A]
        self.dense = A if any(len(z) > 2 for z in nz) else None
        r = np.arange(A.shape[0])
        i1 = np.array([z[0] if len(z) else 0 for z in nz], dtype=int)
        i2 = np.array([z[1] if len(z) > 1 else i1[k] for k, z in enumerate(nz)], dtype=int)
        self.i1, self.v1 = i1, A[r, i1] * np.array([len(z) > 0 for z in nz])
        self.i2, self.v2 = i2, np.where([len(z) > 1 for z in nz], A[r, i2], 0.0)

    def rows(self, x: np.ndarray) -> np.ndarray:
        """``x @ A.T`` for x (T, cols) → (T, rows)."""
        if self.dense is not None:
            return x @ self.dense.T
        out = x[:, self.i1] * self.v1
        out += x[:, self.i2] * self.v2
        return out


# Below this many samples a plain loop of single Pinocchio calls beats the batch entry points.
_BATCH_MIN = 4


class FastDynamics:
    """Per-robot constants and Pinocchio buffers for the hot paths, built once.

    :class:`~pfva_dyn.robot.PFVARobot` is immutable, so everything derived from it can be
    cached; :func:`fast_dynamics` returns the cached instance. The methods here skip input
    validation: arguments must be finite float arrays of the documented shapes.

    Attributes
    ----------
    G, W : (n, m) arrays
        θ̇ = G φ̇; joint torque of the armature-equivalent drive, A⁻¹ K Γ'.
    P_gamma, P_ddth : (m, m) and (m, n) arrays
        Forward-dynamics recovery φ̈ = P_gamma Γ' + P_ddth θ̈. It folds
        φ̈ = Π⁻¹(Γ' − Gᵀ λ), λ = W Γ' − diag(A⁻¹) θ̈ into two constant maps (design note §2);
        rows of Gear inputs are φ̈ = θ̈ / g exactly.
    offset : (n,) array or None
        θ = G φ + offset; ``None`` when all offsets are zero.
    has_friction : bool
        Whether Γ_F (transmission friction or extra effects) is nonzero.
    """

    def __init__(self, robot: PFVARobot) -> None:
        tr = robot.transmission
        self.n, self.m = robot.n, robot.m
        self.G = np.ascontiguousarray(tr.G)
        self.W = np.ascontiguousarray(tr.W)
        self.armature = tr.armature.copy()
        self.offset = tr.offset.copy() if np.any(tr.offset) else None
        self.has_friction = bool(tr.has_friction or robot.effects)
        from .effects import Efficiency

        self.has_efficiency_effects = any(isinstance(e, Efficiency) for e in robot.effects)
        P_gamma = tr.Pi_inv - tr.PiinvGT @ tr.W
        P_ddth = tr.PiinvGT * tr.armature[None, :]
        for i in tr.gear_joint:
            P_gamma[i] = 0.0
            P_ddth[i] = 0.0
            P_ddth[i, i] = 1.0 / tr.g[i]
        self.P_gamma = np.ascontiguousarray(P_gamma)
        self.P_ddth = np.ascontiguousarray(P_ddth)
        # Row-sparse forms for trajectories and batches.
        self.sG, self.sW = _RowSparse(tr.G), _RowSparse(tr.W)
        self.sPi = _RowSparse(tr.Pi)
        self.sPi_off = _RowSparse(tr.Pi - np.diag(np.diag(tr.Pi)))
        self.sP_gamma, self.sP_ddth = _RowSparse(P_gamma), _RowSparse(P_ddth)
        # Stacked maps for the single-state paths: one product gives both the joint torque
        # and the Γ' part of φ̈; another both θ and θ̇ from a state x = [φ; φ̇].
        self._WP = np.vstack([self.W, self.P_gamma])
        GG = np.zeros((2 * self.n, 2 * self.m))
        GG[: self.n, : self.m] = self.G
        GG[self.n:, self.m:] = self.G
        self._GG = GG
        self.model, self.model_fd = robot.model, robot.model_fd
        self.data_fd = robot.model_fd.createData()
        self._robot = weakref.ref(robot)
        self._pools: dict[str, pin.ModelPool] = {}
        self._pool_size = 0

    # ------------------------------------------------------------ batch Pinocchio passes
    def pool(self, which: str, num_threads: int = 1) -> pin.ModelPool:
        """The :class:`pinocchio.ModelPool` of the link model (``"id"``) or of the model with
        the effective armature (``"fd"``), with at least ``num_threads`` data."""
        if num_threads > self._pool_size:
            self._pools.clear()
            self._pool_size = max(num_threads, 1)
        p = self._pools.get(which)
        if p is None:
            model = self.model if which == "id" else self.model_fd
            p = self._pools[which] = pin.ModelPool(model, self._pool_size)
        return p

    def rnea(self, q: np.ndarray, v: np.ndarray | None, a: np.ndarray | None,
             num_threads: int = 1) -> np.ndarray:
        """RNEA on T samples of rows (T, n) → (T, n); ``None`` stands for zeros."""
        T = q.shape[0]
        z = None
        if v is None or a is None:
            z = np.zeros_like(q)
        v = z if v is None else v
        a = z if a is None else a
        if T < _BATCH_MIN:
            data = self._data_id()
            return np.array([pin.rnea(self.model, data, q[k], v[k], a[k]) for k in range(T)])
        out = pin.rneaInParallel(num_threads, self.pool("id", num_threads), q.T, v.T, a.T)
        return np.asarray(out).reshape(self.n, T).T   # n = 1 comes back as a (T,) vector

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Generalized gravity g(θ) on T samples (T, n) → (T, n).

        A loop of ``computeGeneralizedGravity``, which skips the velocity and acceleration
        terms and beats a batched RNEA with zero velocity from n ≈ 10 on.
        """
        model, data = self.model, self._data_id()
        out = np.empty_like(q)
        gg = pin.computeGeneralizedGravity
        for k in range(q.shape[0]):
            out[k] = gg(model, data, q[k])
        return out

    def aba(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray,
            num_threads: int = 1) -> np.ndarray:
        """ABA with the effective armature on T samples of rows (T, n) → (T, n)."""
        T = q.shape[0]
        if T < _BATCH_MIN:
            md, dd = self.model_fd, self.data_fd
            return np.array([pin.aba(md, dd, q[k], v[k], tau[k]) for k in range(T)])
        out = pin.abaInParallel(num_threads, self.pool("fd", num_threads), q.T, v.T, tau.T)
        return np.asarray(out).reshape(self.n, T).T   # n = 1 comes back as a (T,) vector

    def _data_id(self) -> pin.Data:
        r = self._robot()
        return r.data if r is not None else self.model.createData()

    # ------------------------------------------------------------ forward dynamics
    def forward(self, phi: np.ndarray, dphi: np.ndarray, gamma: np.ndarray) -> np.ndarray:
        """φ̈ (m,) of one state, lossless, no external wrench, friction included.

        The minimal-overhead path of :func:`forward_dynamics`: no validation, one ABA call
        and four small matrix-vector products (``np.dot``, which has less call overhead than
        ``@`` on tiny arrays).
        """
        if self.has_friction:
            if self.has_efficiency_effects:
                _no_efficiency_effects(self._robot())
            r = self._robot()
            gamma = gamma - friction_torque(r, phi[None, :], dphi[None, :])[0]
        n, dot = self.n, np.dot
        z = dot(self._WP, gamma)                   # [W Γ'; P_gamma Γ']
        th = dot(self.G, phi)
        if self.offset is not None:
            th += self.offset
        ddth = pin.aba(self.model_fd, self.data_fd, th, dot(self.G, dphi), z[:n])
        out = dot(self.P_ddth, ddth)
        out += z[n:]
        return out

    def forward_state(self, x: np.ndarray, gamma: np.ndarray) -> np.ndarray:
        """φ̈ (m,) for a stacked state ``x = [φ; φ̇]`` (2m,), as :meth:`forward`.

        One product fewer than :meth:`forward`: the form an ODE integrator holds anyway.
        """
        m, n, dot = self.m, self.n, np.dot
        if self.has_friction:
            if self.has_efficiency_effects:
                _no_efficiency_effects(self._robot())
            gamma = gamma - friction_torque(self._robot(), x[None, :m], x[None, m:])[0]
        z = dot(self._WP, gamma)
        y = dot(self._GG, x)                       # [θ − offset; θ̇]
        th = y[:n]
        if self.offset is not None:
            th = th + self.offset
        ddth = pin.aba(self.model_fd, self.data_fd, th, y[n:], z[:n])
        out = dot(self.P_ddth, ddth)
        out += z[n:]
        return out

    def forward_batch(self, phi: np.ndarray, dphi: np.ndarray, gamma: np.ndarray,
                      num_threads: int = 1) -> np.ndarray:
        """φ̈ (B, m) of B states given as rows (B, m), one batched ABA (``abaInParallel``)."""
        if self.has_friction:
            if self.has_efficiency_effects:
                _no_efficiency_effects(self._robot())
            gamma = gamma - friction_torque(self._robot(), phi, dphi)
        th = self.sG.rows(phi)
        if self.offset is not None:
            th += self.offset
        ddth = self.aba(th, self.sG.rows(dphi), self.sW.rows(gamma), num_threads)
        out = self.sP_gamma.rows(gamma)
        out += self.sP_ddth.rows(ddth)
        return out


_FAST: weakref.WeakKeyDictionary[PFVARobot, FastDynamics] = weakref.WeakKeyDictionary()


def fast_dynamics(robot: PFVARobot) -> FastDynamics:
    """The cached :class:`FastDynamics` of ``robot`` (built on first use)."""
    f = _FAST.get(robot)
    if f is None:
        f = _FAST[robot] = FastDynamics(robot)
    return f


def forward_dynamics_single(robot: PFVARobot, phi: np.ndarray, dphi: np.ndarray,
                            gamma: np.ndarray) -> np.ndarray:
    """Fast path of :func:`forward_dynamics` for one state (lossless, no wrench).

    No validation: ``phi``, ``dphi``, ``gamma`` must be finite float (m,) arrays. For a tight
    loop, hold ``fd = fast_dynamics(robot)`` and call ``fd.forward`` to skip the cache lookup.

    Returns
    -------
    φ̈ : (m,) [rad/s²], equal to ``forward_dynamics(robot, phi, dphi, gamma)`` to round-off.
    """
    return fast_dynamics(robot).forward(phi, dphi, gamma)


class Rollouts:
    """B rollouts of one robot stepping together, with one batched ABA per step.

    The state is held as rows, ``phi`` and ``dphi`` (B, m), i.e. (m, B) column-major for
    Pinocchio's ``abaInParallel``. Integration is semi-implicit Euler on the inputs
    (φ̇ ← φ̇ + φ̈ dt, φ ← φ + φ̇ dt), which keeps θ = G φ exact because the joint motion is
    never integrated separately.

    Parameters
    ----------
    robot : PFVARobot
    phi, dphi : (B, m) arrays
        Initial input angles [rad] and velocities [rad/s] (copied).
    num_threads : int
        Threads for ``abaInParallel`` (1 = serial batch).
    """

    def __init__(self, robot: PFVARobot, phi: np.ndarray, dphi: np.ndarray, *,
                 num_threads: int = 1) -> None:
        m = robot.m
        phi, _ = as_trajectory(phi, m, "phi", robot.input_names)
        dphi, _ = as_trajectory(dphi, m, "dphi", robot.input_names)
        _same_T(phi, dphi)
        self.robot = robot
        self.fast = fast_dynamics(robot)
        self.phi = np.array(phi, dtype=float, order="C")
        self.dphi = np.array(dphi, dtype=float, order="C")
        self.num_threads = int(num_threads)
        self.t = 0.0

    @property
    def batch_size(self) -> int:
        """Number of rollouts B."""
        return self.phi.shape[0]

    def accelerations(self, gamma: np.ndarray) -> np.ndarray:
        """φ̈ (B, m) of the current states under input torques ``gamma`` (B, m) [N·m]."""
        return self.fast.forward_batch(self.phi, self.dphi, gamma, self.num_threads)

    def step(self, gamma: np.ndarray, dt: float) -> np.ndarray:
        """Advance every rollout by ``dt`` [s]; returns the accelerations used (B, m)."""
        ddphi = self.accelerations(gamma)
        self.dphi += ddphi * dt
        self.phi += self.dphi * dt
        self.t += dt
        return ddphi


def _joint_kinematics(robot: PFVARobot, phi: np.ndarray, dphi: np.ndarray,
                      ddphi: np.ndarray | None = None):
    tr, sG = robot.transmission, fast_dynamics(robot).sG
    th = sG.rows(phi) + tr.offset
    dth = sG.rows(dphi)
    ddth = sG.rows(ddphi) if ddphi is not None else None
    return th, dth, ddth


def load_torque(robot: PFVARobot, theta: np.ndarray, wrenches: Wrenches) -> np.ndarray:
    """Joint torque needed to support external wrenches, τ_load = −Σ Jᵀ w.

    Parameters
    ----------
    theta : (T, n) joint angles [rad]
    wrenches : mapping frame name → (6,) or (T, 6) wrench on the robot
        (fx, fy, fz, mx, my, mz) [N, N·m], world-aligned axes at the frame origin.

    Returns
    -------
    (T, n) [N·m]
    """
    T = theta.shape[0]
    out = np.zeros((T, robot.n))
    if not wrenches:
        return out
    model, data = robot.model, robot.data
    for frame, w in wrenches.items():
        fid = robot.frame_id(frame)
        w = np.asarray(w, dtype=float)
        if w.shape == (6,):
            w = np.broadcast_to(w, (T, 6))
        if w.shape != (T, 6):
            raise ValueError(f"wrench at {frame!r} has shape {np.shape(w)}; expected (6,) or "
                             f"({T}, 6)")
        if not np.isfinite(w).all():
            t = int(np.argwhere(~np.isfinite(w))[0, 0])
            raise ValueError(f"wrench at {frame!r} is not finite at sample {t}")
        rf = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        for k in range(T):
            if not w[k].any():
                continue
            J = pin.computeFrameJacobian(model, data, theta[k], fid, rf)
            out[k] -= J.T @ w[k]
    return out


def friction_torque(robot: PFVARobot, phi: np.ndarray, dphi: np.ndarray, *,
                    smooth: float | None = None) -> np.ndarray:
    """Input-side friction Γ_F (T, m) [N·m]: the transmission's viscous and Coulomb terms
    plus the robot's extra effects. ``smooth`` [rad/s] replaces sign(v) by tanh(v/smooth)."""
    tr = robot.transmission
    out = np.zeros_like(dphi)
    if tr.has_friction:
        if smooth:
            s = np.tanh(dphi / smooth)
            pos = np.clip(s, 0, None)
            neg = np.clip(s, None, 0)
        else:
            pos = (dphi > 0).astype(float)
            neg = -(dphi < 0).astype(float)
        out += tr.viscous * dphi + tr.coulomb_pos * pos + tr.coulomb_neg * neg
    if robot.effects:
        from .effects import Efficiency, total_torque

        torque_effects = [e for e in robot.effects if not isinstance(e, Efficiency)]
        if torque_effects:
            out += total_torque(torque_effects, phi, dphi, robot.input_names, smooth=smooth)
    return out


def _efficiency_effect_scale(robot: PFVARobot, transmitted: np.ndarray, dphi: np.ndarray
                             ) -> np.ndarray | None:
    """Per-sample factors (T, m) of the robot's :class:`~pfva_dyn.effects.Efficiency` effects
    on the torque each input transmits: 1/η_forward where it drives (τφ̇ ≥ 0), η_backdrive
    where it is driven; ``None`` when the robot has none. They are losses on top of the
    ``efficiency=`` model."""
    from .effects import Efficiency

    effs = [e for e in robot.effects if isinstance(e, Efficiency)]
    if not effs:
        return None
    s = np.ones_like(transmitted)
    for e in effs:
        k = robot.transmission.index(f"{e.joint}.{e.input}")
        s[:, k] *= np.where(e.driving(transmitted[:, k], dphi[:, k]), 1.0 / e.eta_forward,
                            e.eta_backdrive)
    return s


def _no_efficiency_effects(robot: PFVARobot) -> None:
    from .effects import Efficiency

    effs = [f"{e.joint}.{e.input}" for e in robot.effects if isinstance(e, Efficiency)]
    if effs:
        raise ValueError(
            f"the robot carries power-flow Efficiency effects on {effs}; forward dynamics here "
            "is lossless in the transmission (the efficiency depends on the power flow, which "
            "depends on the solution): simulate with pfva_dyn.simulation.Simulation(robot, "
            "efficiency='power_flow'), which solves the modes")


def _reflect(tr, x: np.ndarray) -> np.ndarray:
    """Gᵀ x for joint-space rows x (T, n) → (T, m).

    G has one nonzero per column (input k drives joint ``input_joint[k]`` with ratio
    ``g[k]``), so this is a gather and a scale, O(T m) instead of a dense O(T n m) product.
    """
    return x[:, tr.input_joint] * tr.g


def _power_flow_scale(tr, transmitted: np.ndarray, dphi: np.ndarray) -> np.ndarray:
    drives = transmitted * dphi >= 0.0
    return np.where(drives, 1.0 / tr.eta_forward, tr.eta_backdrive)


def inverse_dynamics(robot: PFVARobot, phi: np.ndarray, dphi: np.ndarray, ddphi: np.ndarray,
                     wrenches: Wrenches = None, *, efficiency: str = "lossless",
                     friction: bool = True) -> np.ndarray:
    """Input torques Γ for given input motions: one RNEA pass per sample.

    Parameters
    ----------
    robot : PFVARobot
    phi, dphi, ddphi : (m,) or (T, m)
        Input angles [rad], velocities [rad/s], accelerations [rad/s²].
    wrenches : mapping frame → (6,) or (T, 6), optional
        External wrenches on the robot (see module docstring).
    efficiency : {"lossless", "dissertation", "power_flow"}
        Where transmission losses go; see the module docstring.
    friction : bool
        Include Γ_F.

    Returns
    -------
    Γ : (m,) or (T, m) [N·m], inputs ordered as ``robot.input_names``.
    """
    _check_efficiency(efficiency)
    m, tr = robot.m, robot.transmission
    lab = robot.input_names
    phi, single = as_trajectory(phi, m, "phi", lab)
    dphi, _ = as_trajectory(dphi, m, "dphi", lab)
    ddphi, _ = as_trajectory(ddphi, m, "ddphi", lab)
    T = _same_T(phi, dphi, ddphi)
    del T
    th, dth, ddth = _joint_kinematics(robot, phi, dphi, ddphi)
    fast = fast_dynamics(robot)
    tau = fast.rnea(th, dth, ddth)
    static = load_torque(robot, th, wrenches) if wrenches else None
    if efficiency == "dissertation":
        grav = fast.gravity(th)
        st = grav if static is None else grav + static
        out = _reflect(tr, tau - grav) + _reflect(tr, st) * tr.eta_backdrive
    else:
        if static is not None:
            tau += static
        out = _reflect(tr, tau)
        if efficiency == "power_flow":
            out *= _power_flow_scale(tr, out, dphi)
    if robot.effects:
        sc = _efficiency_effect_scale(robot, out, dphi)
        if sc is not None:
            out *= sc
    out += fast.sPi.rows(ddphi)
    if friction:
        out += friction_torque(robot, phi, dphi)
    return out[0] if single else out


def partitioned_inverse_dynamics(robot: PFVARobot, phi: np.ndarray, dphi: np.ndarray,
                                 ddphi: np.ndarray, wrenches: Wrenches = None, *,
                                 efficiency: str = "lossless", friction: bool = True
                                 ) -> InputTorques:
    """Input torques split into own acceleration, coupling acceleration, Coriolis and
    centripetal, gravity, external load and friction (Eq. 8.79–8.83, Fig. 8.9).

    Parameters are those of :func:`inverse_dynamics`. Four batched RNEA passes over the
    trajectory, all O(n) per sample: g(θ) (generalized gravity), c + g = RNEA(θ, θ̇, 0) and
    M θ̈_x + g = RNEA(θ, 0, θ̈_x) for the joint accelerations θ̈_v, θ̈_f that each input set
    contributes; M is never formed. The split onto the inputs is vectorized.

    Returns
    -------
    InputTorques
        Components (m,) or (T, m) that sum to :func:`inverse_dynamics`' result.
    """
    _check_efficiency(efficiency)
    m, n, tr = robot.m, robot.n, robot.transmission
    lab = robot.input_names
    phi, single = as_trajectory(phi, m, "phi", lab)
    dphi, _ = as_trajectory(dphi, m, "dphi", lab)
    ddphi, _ = as_trajectory(ddphi, m, "ddphi", lab)
    T = _same_T(phi, dphi, ddphi)
    th, dth, _ = _joint_kinematics(robot, phi, dphi)
    fast = fast_dynamics(robot)
    # θ̈ contributed by the VA (primary) set and by the FA set.
    ddth_v = ddphi[:, :n] * tr.g[:n]
    ddth_f = fast.sG.rows(ddphi) - ddth_v
    grav = fast.gravity(th)
    cor = fast.rnea(th, dth, None) - grav
    Mv = fast.rnea(th, None, ddth_v) - grav
    Mf = fast.rnea(th, None, ddth_f) - grav
    rv, rf = _reflect(tr, Mv), _reflect(tr, Mf)
    own = np.concatenate([rv[:, :n], rf[:, n:]], axis=1)
    coup = np.concatenate([rf[:, :n], rv[:, n:]], axis=1)
    cor = _reflect(tr, cor)
    gra = _reflect(tr, grav)
    load = _reflect(tr, load_torque(robot, th, wrenches)) if wrenches else np.zeros((T, m))
    if efficiency == "dissertation":
        gra *= tr.eta_backdrive
        load *= tr.eta_backdrive
    elif efficiency == "power_flow":
        s = _power_flow_scale(tr, own + coup + cor + gra + load, dphi)
        own, coup, cor, gra, load = own * s, coup * s, cor * s, gra * s, load * s
    if robot.effects:
        s = _efficiency_effect_scale(robot, own + coup + cor + gra + load, dphi)
        if s is not None:
            own, coup, cor, gra, load = own * s, coup * s, cor * s, gra * s, load * s
    pd = np.diag(tr.Pi)
    own += ddphi * pd
    coup += fast.sPi_off.rows(ddphi)
    fr = friction_torque(robot, phi, dphi) if friction else np.zeros((T, m))
    res = InputTorques(own, coup, cor, gra, load, fr, names=lab, n=n, efficiency=efficiency)
    return res._single() if single else res


def reflected_inertia(robot: PFVARobot, phi: np.ndarray) -> np.ndarray:
    """Reflected input inertia I*(θ) = Gᵀ M(θ) G + Π_M (Eq. 8.53) [kg·m²].

    ``phi`` (m,) or (T, m) → (m, m) or (T, m, m); symmetric positive definite.
    """
    m, n, tr = robot.m, robot.n, robot.transmission
    phi, single = as_trajectory(phi, m, "phi", robot.input_names)
    th = fast_dynamics(robot).sG.rows(phi) + tr.offset
    T = th.shape[0]
    M = np.empty((T, n, n))
    model, data = robot.model, robot.data
    crba = pin.crba
    for k in range(T):
        M[k] = crba(model, data, th[k])        # upper triangle filled
    # G has one nonzero per column (input x drives joint j_x with ratio g_x), so
    # (Gᵀ M G)_xy = g_x g_y M_{j_x j_y}: a gather instead of two dense products.
    j, g = tr.input_joint, tr.g
    lo, hi = np.minimum.outer(j, j), np.maximum.outer(j, j)
    out = M[:, lo, hi]
    out *= np.multiply.outer(g, g)
    out += tr.Pi
    return out[0] if single else out


def kinetic_energy(robot: PFVARobot, phi: np.ndarray, dphi: np.ndarray) -> np.ndarray:
    """E_k = ½ φ̇ᵀ I* φ̇ [J] (Eq. 8.54): scalar or (T,)."""
    m, tr = robot.m, robot.transmission
    phi, single = as_trajectory(phi, m, "phi", robot.input_names)
    dphi, _ = as_trajectory(dphi, m, "dphi", robot.input_names)
    th, dth, _ = _joint_kinematics(robot, phi, dphi)
    T = _same_T(phi, dphi)
    ek = np.empty(T)
    model, data = robot.model, robot.data
    for k in range(T):
        ek[k] = pin.computeKineticEnergy(model, data, th[k], dth[k])
    ek += 0.5 * np.einsum("ti,ij,tj->t", dphi, tr.Pi, dphi)
    return ek[0] if single else ek


def potential_energy(robot: PFVARobot, phi: np.ndarray) -> np.ndarray:
    """Gravitational potential energy of the links [J]: scalar or (T,)."""
    phi, single = as_trajectory(phi, robot.m, "phi", robot.input_names)
    th = robot.transmission.joint_positions(phi)
    model, data = robot.model, robot.data
    ep = np.array([pin.computePotentialEnergy(model, data, q) for q in th])
    return ep[0] if single else ep


def joint_torque_from_inputs(robot: PFVARobot, gamma: np.ndarray) -> np.ndarray:
    """Joint torque the armature-equivalent drive applies, A⁻¹ K Γ' (..., m) → (..., n)."""
    return gamma @ robot.transmission.W.T


def forward_dynamics(robot: PFVARobot, phi: np.ndarray, dphi: np.ndarray, gamma: np.ndarray,
                     wrenches: Wrenches = None, *, friction: bool = True,
                     smooth: float | None = None, return_lambda: bool = False):
    """Input accelerations φ̈ from input torques: the exact reduction to one ABA call.

    With Γ' = Γ − Γ_F, K = G Π⁻¹ and A = G Π⁻¹ Gᵀ (diagonal)::

        (M + A⁻¹) θ̈ = A⁻¹ K Γ' − h + Jᵀ w       (ABA with armature diag(A⁻¹))
        λ = A⁻¹ (K Γ' − θ̈),    φ̈ = Π⁻¹ (Γ' − Gᵀ λ)

    Parameters
    ----------
    robot : PFVARobot
    phi, dphi : (m,) or (T, m)
        Input angles [rad] and velocities [rad/s].
    gamma : (m,) or (T, m)
        Torques the prime movers deliver [N·m].
    wrenches : mapping frame → (6,) or (T, 6), optional
        External wrenches on the robot.
    friction : bool
        Subtract Γ_F (transmission friction and the robot's effects).
    smooth : float, optional
        Velocity scale [rad/s] for smoothed Coulomb terms (for integration).
    return_lambda : bool
        Also return the joint torque λ (n,) or (T, n) transmitted by the differentials.

    Returns
    -------
    φ̈ : (m,) or (T, m) [rad/s²]  (and λ if asked)
    """
    m, tr = robot.m, robot.transmission
    lab = robot.input_names
    phi, single = as_trajectory(phi, m, "phi", lab)
    dphi, _ = as_trajectory(dphi, m, "dphi", lab)
    gamma, _ = as_trajectory(gamma, m, "gamma", lab)
    T = _same_T(phi, dphi, gamma)
    if robot.effects:
        _no_efficiency_effects(robot)
    fast = fast_dynamics(robot)
    if single and not wrenches and not return_lambda and (
            not fast.has_friction or (friction and smooth is None)):
        return fast.forward(phi[0], dphi[0], gamma[0])
    if friction:
        gamma = gamma - friction_torque(robot, phi, dphi, smooth=smooth)
    del T
    th, dth, _ = _joint_kinematics(robot, phi, dphi)
    tj = fast.sW.rows(gamma)
    drive = tj
    if wrenches:
        drive = tj - load_torque(robot, th, wrenches)
    ddth = fast.aba(th, dth, drive)
    # φ̈ = Π⁻¹(Γ' − Gᵀλ) with λ = tj − diag(A⁻¹) θ̈, folded into two constant maps;
    # single-input (Gear) joints get φ̈ = θ̈ / g exactly (massless motors too).
    ddphi = fast.sP_gamma.rows(gamma)
    ddphi += fast.sP_ddth.rows(ddth)
    if not return_lambda:
        return ddphi[0] if single else ddphi
    lam = tj - ddth * tr.armature
    if single:
        return ddphi[0], lam[0]
    return ddphi, lam


# ---------------------------------------------------------------------- dense references
def _dense_reflected_inertia(robot: PFVARobot, phi: np.ndarray) -> np.ndarray:
    """I* = Gᵀ M G + Π_M with the full symmetric M and two dense products: the reference
    shares no code with :func:`reflected_inertia`. (T, m) → (T, m, m)."""
    tr = robot.transmission
    th = phi @ tr.G.T + tr.offset
    out = np.empty((phi.shape[0], robot.m, robot.m))
    for k, q in enumerate(th):
        M = pin.crba(robot.model, robot.data, q)
        M = np.triu(M) + np.triu(M, 1).T
        out[k] = tr.G.T @ M @ tr.G + tr.Pi
    return out


def dense_inverse_dynamics(robot: PFVARobot, phi: np.ndarray, dphi: np.ndarray,
                           ddphi: np.ndarray, wrenches: Wrenches = None) -> np.ndarray:
    """Independent dense reference: Γ = I* φ̈ + Gᵀ (c + g + τ_load) + Γ_F, assembling the
    full 2n×2n I* with CRBA. Slow; for tests and benchmarks."""
    m, tr = robot.m, robot.transmission
    phi, single = as_trajectory(phi, m, "phi")
    dphi, _ = as_trajectory(dphi, m, "dphi")
    ddphi, _ = as_trajectory(ddphi, m, "ddphi")
    Istar = _dense_reflected_inertia(robot, phi)
    th = phi @ tr.G.T + tr.offset
    dth = dphi @ tr.G.T
    out = np.empty_like(phi)
    tl = load_torque(robot, th, wrenches)
    for k in range(phi.shape[0]):
        h = pin.nonLinearEffects(robot.model, robot.data, th[k], dth[k])
        out[k] = Istar[k] @ ddphi[k] + tr.G.T @ (h + tl[k])
    out += friction_torque(robot, phi, dphi)
    return out[0] if single else out


def dense_forward_dynamics(robot: PFVARobot, phi: np.ndarray, dphi: np.ndarray,
                           gamma: np.ndarray, wrenches: Wrenches = None) -> np.ndarray:
    """Independent dense reference: solve I* φ̈ = Γ − Γ_F − Gᵀ(h + τ_load) (2n×2n)."""
    m, tr = robot.m, robot.transmission
    phi, single = as_trajectory(phi, m, "phi")
    dphi, _ = as_trajectory(dphi, m, "dphi")
    gamma, _ = as_trajectory(gamma, m, "gamma")
    Istar = _dense_reflected_inertia(robot, phi)
    th = phi @ tr.G.T + tr.offset
    dth = dphi @ tr.G.T
    tl = load_torque(robot, th, wrenches)
    rhs = gamma - friction_torque(robot, phi, dphi)
    out = np.empty_like(phi)
    for k in range(phi.shape[0]):
        h = pin.nonLinearEffects(robot.model, robot.data, th[k], dth[k])
        out[k] = np.linalg.solve(Istar[k], rhs[k] - tr.G.T @ (h + tl[k]))
    return out[0] if single else out
