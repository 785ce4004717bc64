"""Forward dynamics with transmission efficiencies: the power-flow modes solved exactly.

With losses, the torque input k transmits to its joint j depends on the joint torque λ_j the
differential delivers, which depends on the accelerations being solved for::

    Γ'_k − (Π_M φ̈)_k = T_k(λ_j) = c_k (λ_j − o_k),     λ = M θ̈ + c + g + τ_load,  θ̈ = G φ̈

* ``"lossless"``:    c_k = g_k, o_k = 0;
* ``"dissertation"``: c_k = g_k, o_k = (1 − η_b,k)(g + τ_load)_j (static loads × η_b);
* ``"power_flow"``:  o_k = 0, c_k = g_k/η_f,k where the input drives (g_k λ_j φ̇_k ≥ 0,
  standstill included) and c_k = g_k η_b,k where it is driven;
* :class:`~pfva_dyn.model.effects.Efficiency` effects multiply c_k the same way, on top.

Given the sign of λ_j − o_k for every input (its *mode*), the system is linear and reduces,
per joint, to θ̈_j = α_j − β_j λ_j, i.e. one ABA call with armature 1/β_j (design note §2
with Π⁻¹ replaced by Π⁻¹ S). The solver guesses the modes (warm start, else the lossless
solution's), solves, and flips the modes that disagree with the signs of the λ it found,
until every mode agrees with its sign condition: the solution is *exact*, not a
regularisation.

Uniqueness. The map λ_j ↦ β_j(λ_j) λ_j is piecewise linear and continuous. When β_j > 0 in
every mode of every joint (:attr:`ModeSolver.well_posed`; true for any efficiency when
Π_M has no gear-train cross term, and for all the robots in this repository), the solution
is the minimiser of a strictly convex function: exactly one mode assignment is consistent.
Otherwise (a large cross inertia I_vf together with a very low efficiency) two or more
assignments can be consistent, like the Painlevé paradox of Coulomb friction, or none.
``ambiguous="max_dissipation"`` (default) then takes the consistent solution that dissipates
the most power in the transmission (the principle of maximal dissipation used for friction);
``ambiguous="raise"`` raises. No consistent assignment always raises. :meth:`ModeSolver.
solutions` lists all consistent solutions.

Transition width. ``transition=v`` [rad/s] replaces the sign of the input speed in the
mode condition by tanh(φ̇_k/v): c_k = g_k (1 + (1/η_f − 1) σ⁺ + (η_b − 1) σ⁻) with
σ = tanh(φ̇_k/v)·sign(λ_j). The loss still never creates energy ((c_k/g_k − 1) has the sign of
the transmitted power), the vector field becomes Lipschitz in φ̇ and the solve stays exact in
λ. Default ``None``: the sharp switch.
"""

from __future__ import annotations

import itertools
import weakref

import numpy as np
import pinocchio as pin

from ..model import PFVARobot

_MAX_ENUM_JOINTS = 12


class ModeSolver:
    """Exact forward dynamics of one robot under one efficiency placement.

    Parameters
    ----------
    robot : PFVARobot
        Its :class:`~pfva_dyn.model.effects.Efficiency` effects are applied on top of the
        placement (as :func:`~pfva_dyn.dynamics.inverse_dynamics` does).
    efficiency : {"lossless", "dissertation", "power_flow"}
    transition : float, optional
        Width [rad/s] of the driving/driven transition in input speed (see module docstring).
    override : bool
        Efficiency effects replace the transmission's efficiencies for their input instead of
        acting on top (the convention of :class:`~pfva_dyn.simulate.Simulation`).
    """

    def __init__(self, robot: PFVARobot, efficiency: str = "power_flow",
                 transition: float | None = None, override: bool = False) -> None:
        from ..model.effects import Efficiency

        tr = robot.transmission
        self.n, self.m = tr.n, tr.m
        self.efficiency = efficiency
        if transition is not None and not (np.isfinite(transition) and transition > 0):
            raise ValueError(f"transition = {transition!r}; expected a positive input speed "
                             "[rad/s] or None")
        self.transition = transition
        m = tr.m
        fwd, bwd = np.ones(m), np.ones(m)
        if efficiency == "power_flow":
            fwd, bwd = 1.0 / tr.eta_forward, tr.eta_backdrive.copy()
        for e in robot.effects:
            if isinstance(e, Efficiency):
                k = tr.index(f"{e.joint}.{e.input}")
                if override:
                    fwd[k], bwd[k] = 1.0 / e.eta_forward, e.eta_backdrive
                else:
                    fwd[k] /= e.eta_forward
                    bwd[k] *= e.eta_backdrive
        self.fwd, self.bwd = fwd, bwd
        self.lossy = (fwd != 1.0) | (bwd != 1.0)
        self.ob = (1.0 - tr.eta_backdrive) if efficiency == "dissertation" else None
        self.g = tr.g.copy()
        self.jk = tr.input_joint.copy()
        self.pf = tr.pfva_joint.copy()                   # PFVA joints
        self.gj = tr.gear_joint.copy()                   # gear joints (= their input index)
        self.k1 = self.pf.copy()                         # VA input of each PFVA joint
        self.k2 = tr.n + np.arange(self.pf.size)         # FA input
        P = tr.Pi
        if self.pf.size:
            a, b, d = P[self.k1, self.k1], P[self.k1, self.k2], P[self.k2, self.k2]
            det = a * d - b * b
            self.i11, self.i12, self.i22 = d / det, -b / det, a / det   # Π_J⁻¹ entries
            g1, g2 = self.g[self.k1], self.g[self.k2]
            self.w1 = self.i11 * g1 + self.i12 * g2
            self.w2 = self.i12 * g1 + self.i22 * g2
        self.pg = P[self.gj, self.gj] if self.gj.size else np.zeros(0)
        self._P = P
        self.held_torque = np.zeros(m)
        self.model = pin.Model(robot.model)
        self.data = self.model.createData()
        self.arm0 = np.asarray(robot.model.armature, dtype=float).copy()
        self.offset = tr.offset.copy()
        self.G = tr.G
        self._robot = weakref.ref(robot)
        # β_j > 0 in every mode ⇒ unique solution
        ok = True
        if self.pf.size:
            g1, g2 = self.g[self.k1], self.g[self.k2]
            for f1 in (fwd[self.k1], bwd[self.k1]):
                for f2 in (fwd[self.k2], bwd[self.k2]):
                    ok &= bool(np.all(self.w1 * g1 * f1 + self.w2 * g2 * f2 > 0))
        self.well_posed = ok
        # all joints PFVA, no static offsets: the vectorized fast path of `solve`
        self._allpf = self.ob is None and self.pf.size == self.n and \
            np.array_equal(self.pf, np.arange(self.n)) and ok
        if self._allpf:
            n = self.n
            self._g1, self._g2 = self.g[:n].copy(), self.g[n:].copy()
            self._f1, self._f2 = fwd[:n].copy(), fwd[n:].copy()
            self._b1, self._b2 = bwd[:n].copy(), bwd[n:].copy()

    # ------------------------------------------------------------------ pieces
    def _factors(self, q: np.ndarray, dphi: np.ndarray) -> np.ndarray:
        """c_k/g_k (m,) for the signs q (m,) of λ_j − o_k."""
        if self.transition is None or self._sgn is not None:
            drive = q * self.g * (dphi if self._sgn is None else self._sgn) >= 0.0
            return np.where(drive, self.fwd, self.bwd)
        sig = np.tanh(dphi / self.transition) * q * np.sign(self.g)
        return 1.0 + (self.fwd - 1.0) * np.maximum(sig, 0.0) + \
            (self.bwd - 1.0) * np.maximum(-sig, 0.0)

    def _linear(self, q: np.ndarray, dphi: np.ndarray, gp: np.ndarray, o: np.ndarray):
        """Per joint, for the modes q: ``a λ + b θ̈ = r`` (n,) each, and c (m,)."""
        n = self.n
        c = self.g * self._factors(q, dphi)
        a, b, r = np.empty(n), np.empty(n), np.empty(n)
        if self.pf.size:
            k1, k2 = self.k1, self.k2
            wc1, wc2 = self.w1 * c[k1], self.w2 * c[k2]
            a[self.pf] = wc1 + wc2
            b[self.pf] = 1.0
            r[self.pf] = (self.i11 * gp[k1] + self.i12 * gp[k2]) * self.g[k1] + \
                (self.i12 * gp[k1] + self.i22 * gp[k2]) * self.g[k2] + wc1 * o[k1] + wc2 * o[k2]
        if self.gj.size:
            k = self.gj
            a[k] = 1.0
            b[k] = self.pg / (self.g[k] * c[k])
            r[k] = o[k] + gp[k] / c[k]
        L = self._locked
        if L is not None:
            # a PFVA joint with one input held at standstill is geared by the other one
            for col, j in enumerate(self.pf):
                k1, k2 = self.k1[col], self.k2[col]
                if L[k1] and L[k2]:          # both held: the joint is locked, θ̈_j = 0
                    a[j], b[j], r[j] = 0.0, 1.0, 0.0
                    continue
                if not (L[k1] or L[k2]):
                    continue
                kf = k2 if L[k1] else k1
                a[j] = 1.0
                b[j] = self._P[kf, kf] / (self.g[kf] * c[kf])
                r[j] = o[kf] + gp[kf] / c[kf]
        return a, b, r, c

    def _accelerations(self, lam: np.ndarray, ddth: np.ndarray, gp: np.ndarray,
                       o: np.ndarray, c: np.ndarray) -> np.ndarray:
        T = c * (lam[self.jk] - o)
        out = np.empty(self.m)
        if self.pf.size:
            k1, k2 = self.k1, self.k2
            u1, u2 = gp[k1] - T[k1], gp[k2] - T[k2]
            out[k1] = self.i11 * u1 + self.i12 * u2
            out[k2] = self.i12 * u1 + self.i22 * u2
        if self.gj.size:
            out[self.gj] = ddth[self.gj] / self.g[self.gj]
        L = self._locked
        if L is not None:
            for col, j in enumerate(self.pf):
                k1, k2 = self.k1[col], self.k2[col]
                if L[k1] and L[k2]:
                    out[k1] = out[k2] = 0.0
                    self.held_torque[k1], self.held_torque[k2] = gp[k1], gp[k2]
                    continue
                if not (L[k1] or L[k2]):
                    continue
                kl, kf = (k1, k2) if L[k1] else (k2, k1)
                out[kf] = ddth[j] / self.g[kf]
                out[kl] = 0.0
                # the torque the held input passes to the differential
                self.held_torque[kl] = gp[kl] - self._P[kl, kf] * out[kf]
        return out

    def _solve_aba(self, a, b, r, th, dth, tau_ext):
        # λ = r/a − (b/a) θ̈  →  (M + diag(b/a)) θ̈ = r/a − h
        arm = b / a
        drive = r / a
        self.model.armature = self.arm0 + arm
        ddth = pin.aba(self.model, self.data, th, dth, drive - tau_ext)
        return drive - arm * ddth, ddth

    def _solve_dense(self, a, b, r, th, dth, tau_ext):
        # a∘(M θ̈ + h) + b∘θ̈ = r
        self.model.armature = self.arm0
        M = pin.crba(self.model, self.data, th)
        M = np.triu(M) + np.triu(M, 1).T
        h = pin.nonLinearEffects(self.model, self.data, th, dth) + tau_ext
        A = a[:, None] * M + np.diag(b)
        ddth = np.linalg.solve(A, r - a * h)
        return M @ ddth + h, ddth

    def _solve(self, q, dphi, gp, o, th, dth, tau_ext, dense=False):
        a, b, r, c = self._linear(q, dphi, gp, o)
        if not dense and np.all(a > 0):
            lam, ddth = self._solve_aba(a, b, r, th, dth, tau_ext)
        else:
            lam, ddth = self._solve_dense(a, b, r, th, dth, tau_ext)
        return lam, ddth, c

    def _offsets(self, th: np.ndarray, tau_ext: np.ndarray) -> np.ndarray:
        if self.ob is None:
            return np.zeros(self.m)
        self.model.armature = self.arm0
        st = pin.computeGeneralizedGravity(self.model, self.data, th) + tau_ext
        return self.ob * st[self.jk]

    def _signs(self, lam: np.ndarray, o: np.ndarray) -> np.ndarray:
        return np.where(lam[self.jk] - o >= 0.0, 1.0, -1.0)

    # ------------------------------------------------------------------ public
    _sgn: np.ndarray | None = None
    _locked: np.ndarray | None = None

    def solve(self, phi: np.ndarray, dphi: np.ndarray, gamma_p: np.ndarray,
              tau_ext: np.ndarray | None = None, *, modes: np.ndarray | None = None,
              ambiguous: str = "max_dissipation", speed_sign: np.ndarray | None = None,
              locked: np.ndarray | None = None):
        """φ̈ (m,), λ (n,) and the consistent modes q (m,) of one state.

        Parameters
        ----------
        phi, dphi : (m,)
            Input angles [rad] and speeds [rad/s].
        gamma_p : (m,)
            Input torques less friction, Γ' [N·m].
        tau_ext : (n,), optional
            Joint torque supporting external loads, τ_load [N·m].
        modes : (m,) of ±1, optional
            Warm start: the signs of λ_j − o_k of a previous solve.
        ambiguous : {"max_dissipation", "raise"}
            What to do when several mode assignments are consistent.
        speed_sign : (m,) of ±1, optional
            Use these signs of φ̇ in the mode condition instead of φ̇'s own (an integrator
            holding the modes between located speed reversals).
        locked : (m,) bool, optional
            Inputs held at standstill (stuck: φ̈ = 0; both inputs of a joint held lock
            it); the torque each passes to its differential is left in
            :attr:`held_torque`.

        Returns
        -------
        ddphi (m,) [rad/s²], lam (n,) [N·m], modes (m,) ±1.
        """
        if locked is not None and locked.any():
            if not self.well_posed:
                raise ValueError("held inputs need a well-posed power-flow robot")
            self._locked, self._sgn = locked, speed_sign
            self.held_torque = np.zeros(self.m)
            try:
                return self._solve_state(phi, dphi, gamma_p, tau_ext, modes, ambiguous)
            finally:
                self._locked = self._sgn = None
        if self._allpf and (self.transition is None or speed_sign is not None):
            out = self._solve_fast(phi, dphi, gamma_p, tau_ext, modes, speed_sign)
            if out is not None:
                return out
        self._sgn = speed_sign
        try:
            return self._solve_state(phi, dphi, gamma_p, tau_ext, modes, ambiguous)
        finally:
            self._sgn = None

    def _solve_fast(self, phi, dphi, gp, tau_ext, modes, speed_sign):
        """All-PFVA robots, sharp switch: the same solve on slices (no gathers)."""
        n = self.n
        G = self.G
        th = G @ phi + self.offset
        dth = G @ dphi
        sv = dphi if speed_sign is None else speed_sign
        s1, s2 = self._g1 * sv[:n], self._g2 * sv[n:]
        gp1, gp2 = gp[:n], gp[n:]
        r = self.w1 * gp1 + self.w2 * gp2
        q = np.ones(n) if modes is None else modes[:n].copy()
        text = 0.0 if tau_ext is None else tau_ext
        model, data, arm0 = self.model, self.data, self.arm0
        for _ in range(2 * n + 4):
            c1 = self._g1 * np.where(q * s1 >= 0.0, self._f1, self._b1)
            c2 = self._g2 * np.where(q * s2 >= 0.0, self._f2, self._b2)
            a = self.w1 * c1 + self.w2 * c2
            arm = 1.0 / a
            drive = r * arm
            model.armature = arm0 + arm
            ddth = pin.aba(model, data, th, dth, drive - text)
            lam = drive - arm * ddth
            bad = (lam * q < 0.0) & (np.abs(lam) > 1e-12 * (1.0 + np.abs(lam).max()))
            if not bad.any():
                u1, u2 = gp1 - c1 * lam, gp2 - c2 * lam
                out = np.empty(self.m)
                out[:n] = self.i11 * u1 + self.i12 * u2
                out[n:] = self.i12 * u1 + self.i22 * u2
                return out, lam, np.concatenate([q, q])
            q = np.where(bad, -q, q)
        return None                      # did not settle: the general solver

    def held_band(self, lam: np.ndarray, k: int) -> tuple[float, float]:
        """The torques [N·m] a held input k can pass at joint torque λ: between the
        backdriven and the driving one, (lo, hi) with lo ≤ hi."""
        t = self.g[k] * lam[self.jk[k]]
        a, b = t * self.bwd[k], t * self.fwd[k]
        return (a, b) if a <= b else (b, a)

    def loss_torque(self, lam: np.ndarray, dphi: np.ndarray, modes: np.ndarray,
                    speed_sign: np.ndarray | None = None) -> np.ndarray:
        """Torque (m,) [N·m] the losses add at each input, T_k − g_k λ_j (power-flow and
        lossless placements): its power ``loss · φ̇`` is what they dissipate, ≥ 0."""
        self._sgn = speed_sign
        try:
            c = self.g * self._factors(modes, dphi)
        finally:
            self._sgn = None
        return (c - self.g) * lam[self.jk]

    def _solve_state(self, phi, dphi, gamma_p, tau_ext, modes, ambiguous):
        n = self.n
        tau_ext = np.zeros(n) if tau_ext is None else tau_ext
        th = self.G @ phi + self.offset
        dth = self.G @ dphi
        o = self._offsets(th, tau_ext)
        if not self.lossy.any():
            q = np.ones(self.m)
            lam, ddth, c = self._solve(q, dphi, gamma_p, o, th, dth, tau_ext)
            return self._accelerations(lam, ddth, gamma_p, o, c), lam, q
        if modes is None:
            # the lossless solution's signs are a good first guess
            lam0, _, _ = self._solve(np.ones(self.m), dphi, gamma_p, o, th, dth, tau_ext) \
                if self.ob is None else (None, None, None)
            q = self._signs(lam0, o) if lam0 is not None else np.ones(self.m)
        else:
            q = np.asarray(modes, dtype=float).copy()
        tol = 1e-12
        if self.well_posed:
            seen = set()
            for it in range(4 * n + 8):
                lam, ddth, c = self._solve(q, dphi, gamma_p, o, th, dth, tau_ext)
                d = lam[self.jk] - o
                scale = tol * max(1.0, float(np.abs(lam).max()))
                bad = (d * q < 0) & (np.abs(d) > scale)
                if not bad.any():
                    return self._accelerations(lam, ddth, gamma_p, o, c), lam, q
                key = q.tobytes()
                if key in seen or it > 2 * n:
                    # cycling: least-index single flips (Murty), finite for this problem
                    k = int(np.flatnonzero(bad)[0])
                    q[k] = -q[k]
                    q = self._tie_joint(q, k)
                else:
                    seen.add(key)
                    q = np.where(bad, -q, q)
        sols = self.solutions(phi, dphi, gamma_p, tau_ext, _pre=(th, dth, o))
        if not sols:
            raise ValueError("power-flow forward dynamics: no assignment of driving/driven "
                             "modes is consistent at this state (a lossy coupling with a large "
                             "gear-train cross inertia I_vf; see pfva_dyn.dynamics.modes)")
        if len(sols) > 1 and ambiguous == "raise":
            raise ValueError(f"power-flow forward dynamics: {len(sols)} mode assignments are "
                             "consistent at this state (see pfva_dyn.dynamics.modes); pass "
                             "ambiguous='max_dissipation' to take the most dissipative")
        best = max(sols, key=lambda s: s[3])
        return best[0], best[1], best[2]

    def _tie_joint(self, q: np.ndarray, k: int) -> np.ndarray:
        if self.ob is None:       # all inputs of a joint share the sign of λ_j
            q[self.jk == self.jk[k]] = q[k]
        return q

    def solutions(self, phi: np.ndarray, dphi: np.ndarray, gamma_p: np.ndarray,
                  tau_ext: np.ndarray | None = None, *, _pre=None
                  ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, float]]:
        """Every consistent solution by enumeration of the modes (n ≤ 12 joints).

        Returns
        -------
        list of (ddphi (m,), lam (n,), modes (m,), dissipated power [W]).
        """
        n = self.n
        tau_ext = np.zeros(n) if tau_ext is None else tau_ext
        if _pre is None:
            th = self.G @ phi + self.offset
            dth = self.G @ dphi
            o = self._offsets(th, tau_ext)
        else:
            th, dth, o = _pre
        if n > _MAX_ENUM_JOINTS:
            raise ValueError(f"power-flow forward dynamics: the modes did not settle and "
                             f"enumerating them is limited to {_MAX_ENUM_JOINTS} joints "
                             f"(n = {n})")
        # candidate sign patterns per joint: breakpoints o_k split the λ_j axis
        per_joint = []
        for j in range(n):
            ks = np.flatnonzero(self.jk == j)
            bps = np.unique(o[ks])
            probes = [bps[0] - 1.0, *((bps[:-1] + bps[1:]) / 2), bps[-1] + 1.0]
            pats = [tuple(1.0 if pr - o[k] >= 0 else -1.0 for k in ks) for pr in probes]
            per_joint.append((ks, sorted(set(pats))))
        out = []
        for combo in itertools.product(*[p for _, p in per_joint]):
            q = np.ones(self.m)
            for (ks, _), pat in zip(per_joint, combo):
                q[ks] = pat
            try:
                lam, ddth, c = self._solve(q, dphi, gamma_p, o, th, dth, tau_ext, dense=True)
            except np.linalg.LinAlgError:
                continue
            d = lam[self.jk] - o
            scale = 1e-9 * max(1.0, float(np.abs(lam).max()))
            if np.any((d * q < 0) & (np.abs(d) > scale)):
                continue
            dd = self._accelerations(lam, ddth, gamma_p, o, c)
            T = c * d
            diss = float(np.sum((T - self.g * lam[self.jk]) * dphi))
            if not any(np.allclose(dd, s[0], rtol=1e-9, atol=1e-12) for s in out):
                out.append((dd, lam, q, diss))
        return out


_SOLVERS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def mode_solver(robot: PFVARobot, efficiency: str = "power_flow",
                transition: float | None = None) -> ModeSolver:
    """The cached :class:`ModeSolver` of ``robot`` for a placement and transition width."""
    d = _SOLVERS.setdefault(robot, {})
    key = (efficiency, transition)
    s = d.get(key)
    if s is None:
        s = d[key] = ModeSolver(robot, efficiency, transition)
    return s
