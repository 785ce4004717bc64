"""Allocation-light fast paths: per-robot constants for single-state and batched forward
dynamics."""

from __future__ import annotations

import weakref

import numpy as np
import pinocchio as pin

from ..model import PFVARobot
from .base import _same_T, as_trajectory
from .loads import _no_efficiency_effects, friction_torque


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

    :class:`~pfva_dyn.model.PFVARobot` is immutable, so everything derived from it can be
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
        from ..model.effects import Efficiency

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
        self._z = np.empty(self.n + self.m)
        self._zn, self._zm = self._z[: self.n], self._z[self.n:]
        self._th, self._dth = np.empty(self.n), np.empty(self.n)
        self.model, self.model_fd = robot.model, robot.model_fd
        self.data_fd = robot.model_fd.createData()
        self._robot = weakref.ref(robot)
        self._pools: dict[str, pin.ModelPool] = {}
        self._pool_size = 0
        self._crba_sym: bool | None = None
        if not self.has_friction:
            self.forward = self._compiled_forward()     # type: ignore[method-assign]

    # ------------------------------------------------------------ batch Pinocchio passes
    def pool(self, which: str, num_threads: int = 1) -> pin.ModelPool:
        """The :class:`pinocchio.ModelPool` of the link model (``"id"``) or of the model with
        the effective armature (``"fd"``), with at least ``num_threads`` data."""
        if num_threads > self._pool_size:
            self._pools.clear()
            self._pool_size = max(num_threads, 1)
        p = self._pools.get(which)
        if p is None:
            if which == "id":
                model = self.model
            elif which == "id0":                 # the link model without gravity
                model = pin.Model(self.model)
                model.gravity = pin.Motion.Zero()
            else:
                model = self.model_fd
            p = self._pools[which] = pin.ModelPool(model, self._pool_size)
        return p

    def rnea(self, q: np.ndarray, v: np.ndarray | None, a: np.ndarray | None,
             num_threads: int = 1, *, gravity: bool = True) -> np.ndarray:
        """RNEA on T samples of rows (T, n) → (T, n); ``None`` stands for zeros.
        ``gravity=False``: without gravity (M a + c), batched only (T ≥ 4)."""
        T = q.shape[0]
        z = None
        if v is None or a is None:
            z = np.zeros_like(q)
        v = z if v is None else v
        a = z if a is None else a
        if T < _BATCH_MIN and gravity:
            data = self._data_id()
            return np.array([pin.rnea(self.model, data, q[k], v[k], a[k]) for k in range(T)])
        out = pin.rneaInParallel(num_threads, self.pool("id" if gravity else "id0",
                                                        num_threads), q.T, v.T, a.T)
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

    def gravity_and_mass(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """g(θ) (T, n) and the joint-space mass matrices M(θ) (T, n, n), in one loop of
        ``computeGeneralizedGravity`` and ``crba`` (upper triangle mirrored)."""
        model, data = self.model, self._data_id()
        T, n = q.shape
        g = np.empty((T, n))
        M = np.empty((T, n, n))
        gg, crba = pin.computeGeneralizedGravity, pin.crba
        for k in range(T):
            g[k] = gg(model, data, q[k])
            M[k] = crba(model, data, q[k])
        if T and not self._crba_symmetric(M[0]):        # Pinocchio 3 fills the upper part
            iu = np.tril_indices(n, -1)
            M[:, iu[0], iu[1]] = M[:, iu[1], iu[0]]
        return g, M

    def _crba_symmetric(self, M0: np.ndarray) -> bool:
        if self._crba_sym is None:
            self._crba_sym = bool(np.array_equal(M0, M0.T) and
                                  (M0.shape[0] < 2 or np.any(np.tril(M0, -1))))
        return self._crba_sym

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
        dot = np.dot
        # products into preallocated buffers with fixed views (no allocation, no slicing)
        dot(self._WP, gamma, out=self._z)            # [W Γ'; P_gamma Γ']
        dot(self.G, phi, out=self._th)
        if self.offset is not None:
            self._th += self.offset
        dot(self.G, dphi, out=self._dth)
        out = dot(self.P_ddth, pin.aba(self.model_fd, self.data_fd, self._th, self._dth,
                                       self._zn))
        out += self._zm
        return out

    def _compiled_forward(self):
        """:meth:`forward` without friction as a closure over its constants and buffers
        (local names instead of attribute lookups: a third of the overhead at n = 7)."""
        WP, G, Pdd, z, zn, zm = self._WP, self.G, self.P_ddth, self._z, self._zn, self._zm
        th, dthb, off, md, dd = self._th, self._dth, self.offset, self.model_fd, self.data_fd
        aba, dot = pin.aba, np.dot

        def forward(phi: np.ndarray, dphi: np.ndarray, gamma: np.ndarray) -> np.ndarray:
            dot(WP, gamma, out=z)
            dot(G, phi, out=th)
            if off is not None:
                np.add(th, off, out=th)
            dot(G, dphi, out=dthb)
            out = dot(Pdd, aba(md, dd, th, dthb, zn))
            out += zm
            return out

        forward.__doc__ = FastDynamics.forward.__doc__
        return forward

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
