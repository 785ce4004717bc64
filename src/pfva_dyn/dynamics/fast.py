"""Allocation-light fast paths: per-robot constants for single-state and batched forward
dynamics."""

from __future__ import annotations

import weakref
from typing import Any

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
# Partitioned inverse dynamics (FastDynamics.partition_terms): up to _CRBA_MAX_N joints
# M θ̈_v, M θ̈_f and g come from one CRBA per sample of the gravity-extended model and one
# batched product (below three batched RNEA-type passes there, measured in benchmarks/).
_CRBA_MAX_N = 64
_CRBA_WORLD_MIN_N = 12      # CRBA in the WORLD convention from here (LOCAL is faster below)
_ABA_WORLD_MIN_N = 5        # single-state ABA in the WORLD convention from here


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
        # single-state ABA calls: Pinocchio's WORLD-convention ABA is 6-13 % faster than the
        # default (LOCAL) from 5 joints on (the same result to round-off; benchmarks/)
        self.aba_convention = pin.Convention.WORLD if self.n >= _ABA_WORLD_MIN_N else \
            pin.Convention.LOCAL
        self.data_fd = robot.model_fd.createData()
        self._robot = weakref.ref(robot)
        self._pools: dict[str, pin.ModelPool] = {}
        self._pool_size = 0
        self._m0: tuple[pin.Model, pin.Data] | None = None
        self._ext: Any = None
        self._cbuf: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._pmaps: tuple | None = None
        self._ij, self._g = tr.input_joint.copy(), tr.g.copy()
        self._gv, self._gf, self._fj = tr.g[: self.n].copy(), tr.g[self.n:].copy(), \
            tr.input_joint[self.n:].copy()
        self._fa_all = bool(np.array_equal(self._fj, np.arange(self.n)))
        self._pi_diag = np.diag(tr.Pi).copy()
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

    def partition_terms(self, th: np.ndarray, dth: np.ndarray, ddth_v: np.ndarray,
                        ddth_f: np.ndarray) -> np.ndarray:
        """The four joint-space vectors of the partitioned inverse dynamics on T samples,
        side by side: ``[M θ̈_v, M θ̈_f, g, c]`` (T, 4n).

        A black-box RNEA gives one vector per pass, so the four vectors would take four
        passes. Up to ``_CRBA_MAX_N`` joints three of them come from one CRBA per sample
        instead: CRBA on the link model below a virtual 3-DOF translation joint (massless,
        at the root) gives M(θ) and, in its off-diagonal block, the joint torques of a base
        acceleration; gravity *is* the base acceleration −g_vec (which is how RNEA applies
        it), so g(θ) = M_ext[θ, base] (−g_vec) exactly, and M θ̈_v, M θ̈_f, g are one
        batched product. c = RNEA(θ, θ̇, 0) on the gravity-free model (batched). Above
        ``_CRBA_MAX_N`` (CRBA is O(n²)): M θ̈_x = RNEA(θ, 0, θ̈_x) without gravity (two more
        batched passes) and ``computeGeneralizedGravity``. No subtractions either way.
        """
        T, n = th.shape
        if T < _BATCH_MIN:
            md, dd = self._model0()
            data = self._data_id()
            z = np.zeros(n)
            rn, gg = pin.rnea, pin.computeGeneralizedGravity
            return np.array([np.concatenate([rn(md, dd, q, z, av), rn(md, dd, q, z, af),
                                             gg(self.model, data, q), rn(md, dd, q, v, z)])
                             for q, v, av, af in zip(th, dth, ddth_v, ddth_f)])
        p0 = self.pool("id0")
        rip = pin.rneaInParallel
        Z = np.zeros((n, T), order="F")
        thT = th.T
        out = np.empty((T, 4, n))
        out[:, 3] = rip(1, p0, thT, dth.T, Z).reshape(n, T).T
        ext = self._gravity_ext() if n <= _CRBA_MAX_N else None
        if ext is not None:
            mx, dx, ag, conv = ext
            crba = pin.crba
            Qx, Mx, Y = self._crba_buffers(ag)
            for a in range(0, T, Qx.shape[0]):      # blocks: bounded memory, warm buffers
                b = min(T, a + Qx.shape[0])
                nb = b - a
                Qx[:nb, 3:] = th[a:b]
                for k in range(nb):
                    Mx[k] = crba(mx, dx, Qx[k], conv)
                # rows [θ̈_v; θ̈_f; base acceleration] times M_ext (symmetric): the rows of
                # M θ̈_v, M θ̈_f, g, straight into the output
                Y[:nb, 0, 3:] = ddth_v[a:b]
                Y[:nb, 1, 3:] = ddth_f[a:b]
                np.matmul(Y[:nb], Mx[:nb, :, 3:], out=out[a:b, :3])
            return out.reshape(T, 4 * n)
        out[:, 0] = rip(1, p0, thT, Z, ddth_v.T).reshape(n, T).T
        out[:, 1] = rip(1, p0, thT, Z, ddth_f.T).reshape(n, T).T
        model, data, gg = self.model, self._data_id(), pin.computeGeneralizedGravity
        g = out[:, 2]
        for k in range(T):
            g[k] = gg(model, data, th[k])
        return out.reshape(T, 4 * n)

    def _crba_buffers(self, ag: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reused block buffers of :meth:`partition_terms`: configurations of the extended
        model (B, n+3), its mass matrices (B, n+3, n+3) and the right-hand rows
        (B, 3, n+3), with B·(n+3)² ≤ 2¹⁸ (2 MB) and B ≥ 16."""
        if self._cbuf is None:
            nx = self.n + 3
            B = max(16, (1 << 18) // (nx * nx))
            Y = np.zeros((B, 3, nx))
            Y[:, 2, :3] = ag
            self._cbuf = (np.zeros((B, nx)), np.empty((B, nx, nx)), Y)
        return self._cbuf

    def _gravity_ext(self) -> tuple[pin.Model, pin.Data, np.ndarray, Any] | None:
        """The link model below a massless 3-DOF translation joint, a data of it, the base
        acceleration −g_vec that stands for gravity, and the CRBA convention; ``None`` if
        the model cannot be extended or the extension does not reproduce M and g (checked
        once at a random configuration)."""
        if self._ext is None:
            self._ext = False
            try:
                A = pin.Model()
                jid = A.addJoint(0, pin.JointModelTranslation(), pin.SE3.Identity(),
                                 "pfva_gravity_base")
                fid = A.addFrame(pin.Frame("pfva_gravity_base", jid, pin.SE3.Identity(),
                                           pin.FrameType.OP_FRAME))
                mx = pin.appendModel(A, self.model, fid, pin.SE3.Identity())
                n = self.n
                if mx.nv != n + 3 or mx.nq != n + 3 or self.model.nq != n:
                    return None
                conv = pin.Convention.WORLD if n >= _CRBA_WORLD_MIN_N else \
                    pin.Convention.LOCAL
                dx = mx.createData()
                ag = -np.array(self.model.gravity.linear, dtype=float)
                q = np.random.default_rng(0).uniform(-np.pi, np.pi, n)
                Mx = pin.crba(mx, dx, np.concatenate([np.zeros(3), q]), conv).copy()
                d0 = self.model.createData()
                M = pin.crba(self.model, d0, q).copy()
                g = pin.computeGeneralizedGravity(self.model, d0, q).copy()
                tol = 1e-10 * (1.0 + np.abs(M).max() + np.abs(g).max())
                if (np.abs(Mx[3:, 3:] - M).max() <= tol and
                        np.abs(Mx[3:, :3] @ ag - g).max() <= tol and
                        np.array_equal(Mx, Mx.T)):
                    self._ext = (mx, dx, ag, conv)
            except (RuntimeError, ValueError, TypeError, AttributeError):
                self._ext = False
        return self._ext or None

    def split_kinematics(self, phi: np.ndarray, dphi: np.ndarray, ddphi: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """θ, θ̇, θ̈_v, θ̈_f (T, n each) of T input samples (T, m): the joint motion and the
        joint accelerations the primary (VA/motor) set and the FA set contribute,
        θ̈ = θ̈_v + θ̈_f."""
        n, gv, gf = self.n, self._gv, self._gf
        ddth_v = ddphi[:, :n] * gv
        if self._fa_all:                       # every joint has an FA, in joint order
            ddth_f = ddphi[:, n:] * gf
            th = phi[:, :n] * gv
            th += phi[:, n:] * gf
            dth = dphi[:, :n] * gv
            dth += dphi[:, n:] * gf
        else:
            fj = self._fj
            ddth_f = np.zeros_like(ddth_v)
            ddth_f[:, fj] = ddphi[:, n:] * gf
            th = phi[:, :n] * gv
            th[:, fj] += phi[:, n:] * gf
            dth = dphi[:, :n] * gv
            dth[:, fj] += dphi[:, n:] * gf
        if self.offset is not None:
            th += self.offset
        return th, dth, ddth_v, ddth_f

    def partition_maps(self) -> tuple[np.ndarray, np.ndarray, np.ndarray | None,
                                      np.ndarray | None]:
        """Index and scale maps of the partition split (cached).

        ``partition_terms(...)[:, idx] * scale`` is [own | coupling | Coriolis | gravity]
        (T, 4m) without Π_M: input k of joint j with ratio g_k takes row j of M θ̈_v (own
        for the primary set, coupling for the FA set) or of M θ̈_f, c, g, times g_k.
        ``ddphi[:, pidx] * pscale`` is Π_M φ̈ split into own (diagonal) and coupling (the
        gear-train cross term) (T, 2m); ``pidx`` is ``None`` if Π_M has more than one
        off-diagonal entry in a row.
        """
        if self._pmaps is None:
            n, m = self.n, self.m
            ij, g = self._ij, self._g
            va = np.arange(m) < n
            idx = np.concatenate([np.where(va, 0, n) + ij, np.where(va, n, 0) + ij,
                                  3 * n + ij, 2 * n + ij])
            scale = np.tile(g, 4)
            off = self.sPi_off
            if off.dense is None and not np.any(off.v2):
                pidx = np.concatenate([np.arange(m), off.i1])
                pscale = np.concatenate([self._pi_diag, off.v1])
            else:
                pidx = pscale = None
            self._pmaps = (idx, scale, pidx, pscale)
        return self._pmaps

    def _model0(self) -> tuple[pin.Model, pin.Data]:
        """The link model without gravity and a data of it (single-sample passes)."""
        if self._m0 is None:
            m0 = pin.Model(self.model)
            m0.gravity = pin.Motion.Zero()
            self._m0 = (m0, m0.createData())
        return self._m0

    def aba(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray,
            num_threads: int = 1) -> np.ndarray:
        """ABA with the effective armature on T samples of rows (T, n) → (T, n)."""
        T = q.shape[0]
        if T < _BATCH_MIN:
            md, dd = self.model_fd, self.data_fd
            cv = self.aba_convention
            return np.array([pin.aba(md, dd, q[k], v[k], tau[k], cv) for k in range(T)])
        out = pin.abaInParallel(num_threads, self.pool("fd", num_threads), q.T, v.T, tau.T)
        return np.asarray(out).reshape(self.n, T).T   # n = 1 comes back as a (T,) vector

    def _data_id(self) -> pin.Data:
        r = self._robot()
        return r.data if r is not None else self.model.createData()

    # ------------------------------------------------------------ forward dynamics
    def forward(self, phi: np.ndarray, dphi: np.ndarray, gamma: np.ndarray) -> np.ndarray:
        """φ̈ (m,) of one state, lossless, no external wrench, friction included.

        The minimal-overhead path of :func:`forward_dynamics`: no validation, one ABA call
        and four small matrix-vector products (``ndarray.dot``, which has less call overhead
        than ``np.dot`` or ``@`` on tiny arrays); without friction a closure over fixed
        buffers (:meth:`_compiled_forward`). The result is a new array.
        """
        if self.has_friction:
            if self.has_efficiency_effects:
                _no_efficiency_effects(self._robot())
            r = self._robot()
            gamma = gamma - friction_torque(r, phi[None, :], dphi[None, :])[0]
        # products into preallocated buffers with fixed views (no allocation, no slicing)
        self._WP.dot(gamma, self._z)                 # [W Γ'; P_gamma Γ']
        self.G.dot(phi, self._th)
        if self.offset is not None:
            self._th += self.offset
        self.G.dot(dphi, self._dth)
        out = self.P_ddth.dot(pin.aba(self.model_fd, self.data_fd, self._th, self._dth,
                                      self._zn, self.aba_convention))
        out += self._zm
        return out

    def _compiled_forward(self):
        """:meth:`forward` without friction as a closure over its constants and buffers:
        local names instead of attribute lookups, and the bound ``ndarray.dot`` methods of
        the constant maps (≈ 0.15 µs less per product than ``np.dot``, which dispatches
        through ``__array_function__``): three products into fixed buffers, the ABA call
        (in :attr:`aba_convention`), one product and one in-place add."""
        z, zn, zm = self._z, self._zn, self._zm
        th, dthb, off, md, dd = self._th, self._dth, self.offset, self.model_fd, self.data_fd
        cv = self.aba_convention
        WPdot, Gdot, Pdot = self._WP.dot, self.G.dot, self.P_ddth.dot
        aba, add = pin.aba, np.add

        world = cv != pin.Convention.LOCAL         # LOCAL is the default: no argument

        if off is None:
            def forward(phi: np.ndarray, dphi: np.ndarray, gamma: np.ndarray) -> np.ndarray:
                WPdot(gamma, z)
                Gdot(phi, th)
                Gdot(dphi, dthb)
                out = Pdot(aba(md, dd, th, dthb, zn, cv) if world else
                           aba(md, dd, th, dthb, zn))
                out += zm
                return out
        else:
            def forward(phi: np.ndarray, dphi: np.ndarray, gamma: np.ndarray) -> np.ndarray:
                WPdot(gamma, z)
                Gdot(phi, th)
                add(th, off, th)
                Gdot(dphi, dthb)
                out = Pdot(aba(md, dd, th, dthb, zn, cv) if world else
                           aba(md, dd, th, dthb, zn))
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
        ddth = pin.aba(self.model_fd, self.data_fd, th, y[n:], z[:n], self.aba_convention)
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
