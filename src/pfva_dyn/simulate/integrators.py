"""The fixed-step integrators of :class:`~pfva_dyn.simulate.Simulation` (euler, rk4), with the
energy watchdog (:mod:`~.watchdog`); the adaptive one is in :mod:`~.adaptive`.

Fixed step. The state x = [φ; φ̇] (2m,) and the applied torques are written into
preallocated buffers at every step; the recorded quantities (accelerations, joint torques,
contacts) are computed vectorized from them after the run, and the divergence and energy
checks run on blocks of steps. Without environment, friction or efficiencies (the common
case of a control loop) each step is one ABA call and three small products: the joint
state [θ; θ̇] = GG x, the drive torque and the Γ part of φ̈ (W Γ, P_Γ Γ, once per control
sample) and φ̈ = P_θ θ̈ + P_Γ Γ. A :class:`~pfva_dyn.simulate.PID` runs as its affine form
(:meth:`~pfva_dyn.simulate.PID.linear_form`): references for all control instants at once.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pinocchio as pin

from .. import dynamics as dyn
from ..dynamics.fast import _RowSparse
from .control import PID, TorqueCommand
from .events import EventRecord
from .switching import PowerFlowModes
from .watchdog import EnergyWatch

_BLOCK = 256          # at most this many steps between divergence / energy checks
_BLOCK_TIME = 0.2     # and at most this simulated time [s]
_CHUNK = 2048         # control samples whose affine offsets are computed together


def multiple(name: str, value: float | None, dt: float) -> int:
    if value is None:
        return 1
    k = value / dt
    r = int(round(k))
    if r < 1 or abs(k - r) > 1e-6 * max(1.0, k):
        raise ValueError(f"{name} = {value!r} s must be a positive multiple of the step "
                         f"{dt!r} s")
    return r


def crossed(g0: float, g1: float, direction: int) -> bool:
    if direction >= 0 and g0 < 0.0 <= g1:
        return True
    return direction <= 0 and g0 > 0.0 >= g1


def step_events(sim: Any, ev_fns: list, ev_prev: list, t: float, h: float, x: np.ndarray,
                m: int) -> bool:
    """Evaluate the events at the end of the step [t, t + h] (state ``x``, first ``2m``
    entries ``[φ, φ̇]``), record those whose function crossed zero (time by linear
    interpolation) and return whether a terminal one did."""
    stop = False
    for k, e in enumerate(ev_fns):
        g1 = e.fn(t + h, x[:m], x[m:2 * m])
        g0 = ev_prev[k]
        ev_prev[k] = g1
        if crossed(g0, g1, e.direction):
            frac = g0 / (g0 - g1) if g0 != g1 else 1.0
            sim._events.append(EventRecord(e.name, t + frac * h, x[:m].copy(),
                                           x[m:2 * m].copy()))
            stop = stop or e.terminal
    return stop


# ------------------------------------------------------------------------------ fixed step
class FixedRun:
    """Buffers and bookkeeping of one fixed-step run."""

    def __init__(self, sim: Any, kind: str, t0: float, t_end: float, dt: float,
                 control_dt: float | None, output_dt: float | None) -> None:
        self.sim, self.kind, self.t0, self.h = sim, kind, t0, dt
        self.nsteps = int(math.ceil((t_end - t0) / dt - 1e-9))
        self.ctrl_every = multiple("control_dt", control_dt, dt)
        self.out_every = multiple("output_dt", output_dt, dt)
        m = sim.robot.m
        N = self.nsteps + 1
        self.X = np.empty((N, 2 * m))
        self.Gam = np.empty((N, m))
        self.general = sim._general()
        fast = dyn.fast_dynamics(sim._fric_robot)
        # the fused lossless kernel: no environment, efficiency, friction or limits
        self.kernel = not self.general and not fast.has_friction and (
            sim.limits is None or not sim.limits.active)
        self.Thdd = np.empty((N, sim.robot.n)) if self.kernel else None
        if self.general:
            self.Penv = np.zeros(N)       # −τ_env·θ̇
            self.Peff = np.zeros(N)       # efficiency loss power
        self.last = -1                    # last filled row

    def rows(self) -> np.ndarray:
        """Indices of the recorded rows."""
        idx = np.arange(0, self.last + 1, self.out_every)
        if idx.size == 0 or idx[-1] != self.last:
            idx = np.append(idx, self.last)
        return idx


def run_fixed(sim: Any, run: FixedRun, phi: np.ndarray, dphi: np.ndarray, max_speed: float,
              watch: EnergyWatch, bar: Any) -> None:
    """Integrate with semi-implicit Euler or RK4 into ``run``'s buffers."""
    if run.kernel:
        return _run_kernel(sim, run, phi, dphi, max_speed, watch, bar)
    robot = sim.robot
    m, n = robot.m, robot.n
    fast = dyn.fast_dynamics(sim._fric_robot)
    h, kind, t0 = run.h, run.kind, run.t0
    X, Gam = run.X, run.Gam
    x = np.concatenate([phi, dphi])
    general = run.general
    limits = sim.limits if (sim.limits is not None and sim.limits.active) else None
    fric = fast.has_friction
    # ---- the controller: affine (vectorized PID), generic, or none
    ctrl = sim.controller
    lin = None
    C = run.nsteps // run.ctrl_every + 1
    if isinstance(ctrl, PID):
        lin = ctrl.linear_form(t0 + np.arange(C) * run.ctrl_every * h)
    if lin is not None:
        Lb, LK, Lki, Lr, LS = lin["b"], lin["K"], lin["ki"], lin["r"], lin["S"]
        has_i = bool(np.any(Lki))
        zint = np.zeros(m)
        zint[ctrl._idx] = ctrl.integral
        hc = run.ctrl_every * h
    # ---- constants of the lossless kernel
    GG, WP, Pdd = fast._GG, fast._WP, fast.P_ddth
    off = fast.offset
    md, dd, cv = fast.model_fd, fast.data_fd, fast.aba_convention
    aba, dot = pin.aba, np.dot
    ev_fns = sim.events
    ev_prev = [e.fn(t0, x[:m], x[m:]) for e in ev_fns]
    gcmd = sim._zero
    z = dot(WP, gcmd)
    gam = gcmd
    block0 = 0
    w_in = w_env = diss = 0.0
    ctrl_every = run.ctrl_every
    nsteps = run.nsteps
    step_txt = f"dt = {h:g} s, {kind}"
    watch.step = step_txt
    half = 0.5 * h
    sixth = h / 6.0
    block = int(min(_BLOCK, max(1, round(_BLOCK_TIME / h))))

    Gj = robot.transmission.G

    def acc(t: float, xx: np.ndarray, gm: np.ndarray, zz: np.ndarray) -> np.ndarray:
        if fric:
            gp = gm - dyn.friction_torque(sim._fric_robot, xx[None, :m], xx[None, m:],
                                          smooth=sim.smooth)[0]
            zz = dot(WP, gp)
        y = dot(GG, xx)
        th = y[:n] if off is None else y[:n] + off
        a = dot(Pdd, aba(md, dd, th, y[n:], zz[:n], cv))
        a += zz[n:]
        return a

    def acc_g(t: float, xx: np.ndarray, gm: np.ndarray) -> tuple[np.ndarray, float, float]:
        """φ̈ and the environment and loss powers at the state's own velocity."""
        if modes is not None:
            a, te, loss = modes.accel(t, xx[:m], xx[m:], gm)
        else:
            a, te, loss = sim._accel(t, xx[:m], xx[m:], gm, friction=True)
        v = xx[m:]
        return a, -float(dot(te, dot(Gj, v))), 0.0 if loss is None else float(dot(loss, v))

    def rk4(t: float, x: np.ndarray, hh: np.ndarray | float, gm: np.ndarray
            ) -> tuple[np.ndarray, float, float]:
        """One RK4 step of length ``hh`` (the modes held): new state, mean powers."""
        hf, sx = 0.5 * hh, hh / 6.0
        v1 = x[m:].copy()
        a1, p1, d1 = acc_g(t, x, gm)
        x2 = np.concatenate([x[:m] + hf * v1, v1 + hf * a1])
        a2, p2, d2 = acc_g(t + hf, x2, gm)
        x3 = np.concatenate([x[:m] + hf * x2[m:], v1 + hf * a2])
        a3, p3, d3 = acc_g(t + hf, x3, gm)
        x4 = np.concatenate([x[:m] + hh * x3[m:], v1 + hh * a3])
        a4, p4, d4 = acc_g(t + hh, x4, gm)
        xn = np.concatenate([x[:m] + sx * (v1 + 2.0 * (x2[m:] + x3[m:]) + x4[m:]),
                             v1 + sx * (a1 + 2.0 * (a2 + a3) + a4)])
        return xn, (p1 + 2.0 * (p2 + p3) + p4) / 6.0, (d1 + 2.0 * (d2 + d3) + d4) / 6.0

    # Power-flow efficiency with a sharp switch: RK4 steps in held modes, split at located
    # switches (switching.PowerFlowModes), so that no step integrates across a discontinuity.
    modes = None
    if general and kind == "rk4" and sim.efficiency == "power_flow" and \
            sim._solver is not None and sim.transition is None and np.any(sim._solver.lossy):
        cur = {"gam": gam}
        modes = PowerFlowModes(sim, lambda t, p, v: cur["gam"])

    def events(t: float, xx: np.ndarray) -> np.ndarray:
        return np.array([modes.event(t, xx, k) for k in modes.lossy])  # type: ignore[union-attr]

    def hybrid_step(t: float, x: np.ndarray, gm: np.ndarray) -> tuple[np.ndarray, float, float]:
        """RK4 over [t, t + h] with the power-flow modes held, split at each switch: the
        earliest crossing of an event function is located by the Illinois method on the
        RK4 sub-step from the last switch (to 1e-13 h), the modes switch there."""
        lossy = modes.lossy  # type: ignore[union-attr]
        tt, xx, left = t, x, h
        pe = pd = 0.0
        for _ in range(4 * m + 8):
            late = modes.late(tt, xx)  # type: ignore[union-attr]
            if late:                               # past a switch already: it is now
                modes.set_signs(tt, xx, late)  # type: ignore[union-attr]
                continue
            xn, p_e, p_d = rk4(tt, xx, left, gm)
            e1 = events(tt + left, xn)
            cross = np.flatnonzero(e1 < 0.0)
            if cross.size == 0:
                return xn, pe + p_e * left / h, pd + p_d * left / h
            e0 = events(tt, xx)
            best = None
            for j in cross:
                a, b, fa, fb = 0.0, left, float(e0[j]), float(e1[j])
                side = 0
                for _ in range(60):
                    c = b - fb * (b - a) / (fb - fa) if fb != fa else 0.5 * (a + b)
                    if not a < c < b:
                        c = 0.5 * (a + b)
                    fc = modes.event(tt + c, rk4(tt, xx, c, gm)[0],  # type: ignore
                                     int(lossy[j]))
                    if fc < 0.0:
                        b, fb = c, fc
                        if side == -1:
                            fa *= 0.5
                        side = -1
                    else:
                        a, fa = c, fc
                        if side == 1:
                            fb *= 0.5
                        side = 1
                    if b - a <= 1e-13 * h:
                        break
                if best is None or b < best[0]:
                    best = (b, int(j))
            tau, j = best  # type: ignore[misc]
            xs, p_e, p_d = rk4(tt, xx, tau, gm)
            pe += p_e * tau / h
            pd += p_d * tau / h
            tt, left, xx = tt + tau, left - tau, xs
            modes.set_signs(tt, xx, [int(lossy[j])])  # type: ignore[union-attr]
            if left <= 1e-13 * h:
                return xx, pe, pd
        raise sim._fail(tt, xx[:m], xx[m:], "stalled",
                        "a lossy input's speed keeps reversing within one step (it sticks at "
                        "standstill: the power-flow efficiency locks it); give the switch a "
                        "width with Simulation(transition=...)")

    with np.errstate(all="ignore"):
        for i in range(nsteps + 1):
            t = t0 + i * h
            if i % ctrl_every == 0:
                c = i // ctrl_every
                if lin is not None:
                    gcmd = Lb[c] - dot(LK, x)
                    if has_i:
                        gcmd += Lki * zint
                        zint += hc * (Lr[c] - dot(LS, x))
                else:
                    gcmd = sim._safe_command(t, x[:m], x[m:])
                    sim._update_controller(t, x[:m], x[m:], ctrl_every * h)
                if limits is None:
                    gam = gcmd
                    z = dot(WP, gam)
            if limits is not None:
                gam = limits.apply(gcmd, x[m:])
                z = dot(WP, gam)
            X[i] = x
            Gam[i] = gam
            run.last = i
            if i == nsteps:
                break
            if general:
                if not (np.isfinite(x).all() and np.abs(x[m:]).max() <= max_speed):
                    w_in, w_env, diss = _check_block(sim, run, block0, i, w_in, w_env, diss,
                                                     max_speed, watch, step_txt)
                if kind == "euler":
                    a1, te, loss = sim._accel(t, x[:m], x[m:], gam, friction=True)
                    v = x[m:] + h * a1
                    run.Penv[i] = -float(dot(te, dot(Gj, v)))
                    run.Peff[i] = 0.0 if loss is None else float(dot(loss, v))
                    x[:m] += h * v
                    x[m:] = v
                elif modes is not None:
                    cur["gam"] = gam
                    if i == 0:
                        modes.set_signs(t, x)
                    x, run.Penv[i], run.Peff[i] = hybrid_step(t, x, gam)
                else:
                    x, run.Penv[i], run.Peff[i] = rk4(t, x, h, gam)
            elif kind == "euler":
                a1 = acc(t, x, gam, z)
                v = x[m:] + h * a1
                x[:m] += h * v
                x[m:] = v
            else:
                a1 = acc(t, x, gam, z)
                v1 = x[m:]
                x2 = np.concatenate([x[:m] + half * v1, v1 + half * a1])
                a2 = acc(t + half, x2, gam, z)
                x3 = np.concatenate([x[:m] + half * x2[m:], v1 + half * a2])
                a3 = acc(t + half, x3, gam, z)
                x4 = np.concatenate([x[:m] + h * x3[m:], v1 + h * a3])
                a4 = acc(t + h, x4, gam, z)
                x = np.concatenate([x[:m] + sixth * (v1 + 2.0 * (x2[m:] + x3[m:]) + x4[m:]),
                                    v1 + sixth * (a1 + 2.0 * (a2 + a3) + a4)])
            stop = bool(ev_fns) and step_events(sim, ev_fns, ev_prev, t, h, x, m)
            if stop or (i + 1) % block == 0:
                X[i + 1] = x
                Gam[i + 1] = gam
                w_in, w_env, diss = _check_block(sim, run, block0, i + 1, w_in, w_env, diss,
                                                 max_speed, watch, step_txt)
                block0 = i + 1
                bar(t + h)
            if stop:
                t = t + h
                X[i + 1] = x
                gcmd = sim._safe_command(t, x[:m], x[m:])
                Gam[i + 1] = limits.apply(gcmd, x[m:]) if limits is not None else gcmd
                run.last = i + 1
                break
    if lin is not None:
        ctrl.integral[:] = zint[ctrl._idx]
    _check_block(sim, run, block0, run.last, w_in, w_env, diss, max_speed, watch, step_txt)
    sim._watch_totals = (w_in, w_env, diss)


def _controller_form(sim: Any, run: FixedRun) -> dict[str, Any] | None:
    ctrl = sim.controller
    if isinstance(ctrl, PID):
        C = run.nsteps // run.ctrl_every + 1
        return ctrl.linear_form(run.t0 + np.arange(C) * run.ctrl_every * run.h)
    return None


def _run_kernel(sim: Any, run: FixedRun, phi: np.ndarray, dphi: np.ndarray, max_speed: float,
                watch: EnergyWatch, bar: Any) -> None:
    """The fused lossless loop.

    Euler: with S = [[I, hI], [0, I]] and the affine controller γ = b_c − K x + w (w = k_i ∘
    integral, :meth:`PID.linear_form`; K = 0 for other controllers), one product of the
    augmented state [x; w] gives the next [S x; w], the joint state, the drive torque W γ
    and γ itself; then x' += [h²; h] ⊗ P_θ θ̈ (one more product).
    RK4: the stages are taken in joint space (θ_s = θ + c h θ̇_{s−1}, θ̇_s = θ̇ + c h θ̈_{s−1},
    which is RK4 on the inputs mapped by G, since G φ̈ = θ̈ exactly), and the input update is
    x' = S x + [h²/6 P_θ (θ̈₁+θ̈₂+θ̈₃); h/6 P_θ (θ̈₁+2θ̈₂+2θ̈₃+θ̈₄)] + [h²/2; h] ⊗ P_Γ γ.
    """
    robot = sim.robot
    m, n = robot.m, robot.n
    fast = dyn.fast_dynamics(sim._fric_robot)
    h, kind, t0, nsteps, ce = run.h, run.kind, run.t0, run.nsteps, run.ctrl_every
    X, Thdd = run.X, run.Thdd
    C = nsteps // ce + 1
    Gc = np.empty((C + 1, m))           # the last row: a command at a terminal event
    run.Gc = Gc
    md, dd, cv = fast.model_fd, fast.data_fd, fast.aba_convention
    aba, dot = pin.aba, np.dot
    off = fast.offset
    W, Pg, Pdd, G = fast.W, fast.P_gamma, fast.P_ddth, fast.G
    lin = _controller_form(sim, run)
    euler = kind == "euler"
    has_w = lin is not None and bool(np.any(lin["ki"]))
    mw = m if has_w else 0
    x = np.concatenate([phi, dphi, np.zeros(mw)])
    if has_w:
        x[2 * m:] = lin["ki"] * (sim.controller.integral @ _selector(sim.controller._idx, m))
    Z = np.zeros
    S = np.eye(2 * m)
    S[:m, m:] = h * np.eye(m)
    K = lin["K"] if lin is not None else Z((m, 2 * m))
    kihcS = (ce * h * lin["ki"])[:, None] * lin["S"] if has_w else Z((0, 2 * m))
    if euler:
        hh = np.concatenate([np.full(m, h * h), np.full(m, h)])
        PQ = hh[:, None] * np.vstack([Pg, Pg])                       # (2m, m)
        Q = np.vstack([hh[:, None] * np.vstack([Pdd, Pdd]), Z((mw, n))])
        GG = np.vstack([np.hstack([G, Z((n, m))]), np.hstack([Z((n, m)), G])])

        def rows(KK: np.ndarray, integ: bool) -> np.ndarray:
            # held steps (integ False): γ is held whole, w enters only at control samples
            Iw = np.eye(m)[:, :mw] if has_w and integ else Z((m, mw))
            r0 = np.hstack([S - PQ @ KK, PQ @ Iw])
            r1 = np.hstack([-kihcS if integ else Z((mw, 2 * m)), np.eye(mw)])
            r2 = np.hstack([GG, Z((2 * n, mw))])
            r4 = np.hstack([-W @ KK, W @ Iw])
            r5 = np.hstack([-KK, Iw])
            return np.ascontiguousarray(np.vstack([r0, r1, r2, r4] + ([r5] if keep_g else [])))

        R0 = 2 * m + mw
        # γ itself is needed in the loop only to hold it between control samples
        keep_g = lin is not None and ce > 1
        BIGa = rows(K, True)
        BIG0 = rows(Z((m, 2 * m)), False)
        OFFMAP = np.ascontiguousarray(np.vstack([PQ, Z((mw, m)), Z((2 * n, m)), W]
                                                + ([np.eye(m)] if keep_g else [])))
        i_th, i_dth, i_tau, i_g = R0, R0 + n, R0 + 2 * n, R0 + 3 * n
        R = i_g + (m if keep_g else 0)
        Y = [np.empty(R), np.empty(R)]
        thv = [b[i_th:i_dth] for b in Y]
        dthv = [b[i_dth:i_tau] for b in Y]
        tauv = [b[i_tau:i_g] for b in Y]
        gv = [b[i_g:] for b in Y]
        xv = [b[:R0] for b in Y]
        kb = 0
        off0 = np.zeros(R)
        if off is not None:
            off0[i_th:i_dth] = off
    else:
        BIGr = np.ascontiguousarray(np.vstack([S, fast._GG]))
        WPQr = np.ascontiguousarray(np.vstack([W, 0.5 * h * h * Pg, h * Pg]))
        Q1 = np.ascontiguousarray(np.vstack([(h * h / 6.0) * Pdd, Z((m, n))]))
        Q2 = np.ascontiguousarray(np.vstack([Z((m, n)), (h / 6.0) * Pdd]))
        if lin is not None:
            Kc = np.ascontiguousarray(K)
            KiS = np.ascontiguousarray(kihcS)
    ev_fns = sim.events
    ev_prev = [e.fn(t0, x[:m], x[m:2 * m]) for e in ev_fns]
    block = int(min(_BLOCK, max(1, round(_BLOCK_TIME / h))))
    w_in = 0.0
    block0 = 0
    half = 0.5 * h
    step_txt = f"dt = {h:g} s, {kind}"
    watch.step = step_txt
    off_vec = tz = cz = OFF = None
    # the state rows, with the loop's integral state w when there is one
    Xs = X
    if mw:
        Xs = np.empty((nsteps + 1, 2 * m + mw))
        run.X = X = Xs[:, :2 * m]
        run._Xa_w = Xs[:, 2 * m:]
    if lin is not None:
        Lb = lin["b"]
        RW = (ce * h * lin["ki"]) * lin["r"] if has_w else None
        if euler:       # one product per sample: [OFFMAP, E_w, off0] · [b_c; r_c; 1]
            Ew = np.zeros((R, mw))
            Ew[2 * m:R0] = np.eye(mw)
            OFFMAP2 = np.ascontiguousarray(np.hstack([OFFMAP, Ew, off0[:, None]]))
            LbRW = np.hstack([Lb, RW if has_w else np.zeros((Lb.shape[0], 0)),
                              np.ones((Lb.shape[0], 1))])
            sOFF = _RowSparse(OFFMAP2)     # ≤ 2 nonzeros per row: gathers, no BLAS
            c0 = -_CHUNK
            # γ is not stored per step: it is b_c − K x + w of the stored state
            run.lin_gam = (Lb, _RowSparse(K), mw)
    # a constant command (no controller, or a constant TorqueCommand): set up once
    const = None
    ctrl = sim.controller
    if ctrl is None:
        const = sim._zero
    elif isinstance(ctrl, TorqueCommand) and ctrl._const is not None:
        const = np.asarray(ctrl._const, dtype=float)
    if const is not None:
        Gc[:] = const
        gcmd = const
        if euler:
            off_vec = dot(OFFMAP, const) + off0
        else:
            gz = dot(WPQr, const)
            tz, cz = gz[:n], gz[n:]
    # the common case, euler with a constant command or an affine loop sampled every step:
    # a loop without branches but the event and block checks
    i_start = 0
    if euler and (const is not None or (lin is not None and ce == 1)) and nsteps > 0:
        cend = -1
        with np.errstate(all="ignore"):
            for i in range(nsteps):
                Xs[i] = x
                kb ^= 1
                yb = Y[kb]
                if const is None:
                    if i > cend:
                        c0 = i
                        OFFc = sOFF.rows(LbRW[i:i + _CHUNK])
                        cend = i + OFFc.shape[0] - 1
                    dot(BIGa, x, out=yb)
                    yb += OFFc[i - c0]
                else:
                    dot(BIG0, x, out=yb)
                    yb += off_vec
                ddth = aba(md, dd, thv[kb], dthv[kb], tauv[kb], cv)
                Thdd[i] = ddth
                x = xv[kb]
                x += dot(Q, ddth)
                stop = bool(ev_fns) and step_events(sim, ev_fns, ev_prev, t0 + i * h, h, x, m)
                if stop or (i + 1) % block == 0:
                    Xs[i + 1] = x
                    run.last = i + 1
                    w_in = _kernel_block(sim, run, block0, i + 1, w_in, max_speed, watch,
                                         step_txt)
                    block0 = i + 1
                    bar(t0 + (i + 1) * h)
                if stop:
                    Gc[C] = sim._safe_command(t0 + (i + 1) * h, x[:m], x[m:2 * m])
                    run.stop_row = (i + 1, C)
                    run.last = i + 1
                    break
            else:
                i_start = nsteps          # the last row, in the loop below
        if i_start == 0:                  # stopped at an event
            nsteps = -1
    with np.errstate(all="ignore"):
        for i in range(i_start, nsteps + 1):
            Xs[i] = x
            ctrl_step = i % ce == 0
            if ctrl_step:
                c = i // ce
                if lin is not None:
                    # (per sample: a matrix product over many samples would start BLAS
                    # threads that then spin against this loop on a small machine)
                    if euler:
                        if c >= c0 + _CHUNK:          # offsets for the next samples at once
                            c0 = c
                            OFFc = sOFF.rows(LbRW[c:c + _CHUNK])
                        OFF = OFFc[c - c0]
                    else:
                        gcmd = Lb[c] - dot(Kc, x[:2 * m])
                        if has_w:
                            gcmd += x[2 * m:]
                            x[2 * m:] += RW[c] - dot(KiS, x[:2 * m])
                elif const is not None:
                    pass
                else:
                    gcmd = sim._safe_command(t0 + i * h, x[:m], x[m:2 * m])
                    sim._update_controller(t0 + i * h, x[:m], x[m:2 * m], ce * h)
                    Gc[c] = gcmd
                    if euler:
                        off_vec = dot(OFFMAP, gcmd)
                        if off is not None:
                            off_vec += off0
                if not euler and const is None:
                    Gc[c] = gcmd
                    gz = dot(WPQr, gcmd)
                    tz, cz = gz[:n], gz[n:]
            if i == nsteps:
                if euler and lin is not None and ctrl_step:
                    y = dot(BIGa, x)
                    y += OFF
                    x = y[:R0]                     # the integral's last update
                run.last = i
                break
            if euler:
                kb ^= 1                      # ping-pong buffers: no allocation, no slicing
                yb = Y[kb]
                if ctrl_step and lin is not None:
                    dot(BIGa, x, out=yb)
                    yb += OFF
                    if ce > 1:
                        off_vec = dot(OFFMAP, gv[kb])
                        if off is not None:
                            off_vec += off0
                else:
                    dot(BIG0, x, out=yb)
                    yb += off_vec
                ddth = aba(md, dd, thv[kb], dthv[kb], tauv[kb], cv)
                Thdd[i] = ddth
                x = xv[kb]
                x += dot(Q, ddth)
            else:
                y = dot(BIGr, x[:2 * m])
                th = y[2 * m:2 * m + n] if off is None else y[2 * m:2 * m + n] + off
                dth = y[2 * m + n:]
                d1 = aba(md, dd, th, dth, tz, cv)
                Thdd[i] = d1
                v2 = dth + half * d1
                d2 = aba(md, dd, th + half * dth, v2, tz, cv)
                v3 = dth + half * d2
                d3 = aba(md, dd, th + half * v2, v3, tz, cv)
                d4 = aba(md, dd, th + h * v3, dth + h * d3, tz, cv)
                s1 = d1 + d2 + d3
                s2 = s1 + d2 + d3 + d4
                xn = y[:2 * m]
                xn += dot(Q1, s1)
                xn += dot(Q2, s2)
                xn += cz
                if has_w:
                    x = np.concatenate([xn, x[2 * m:]])
                else:
                    x = xn
            stop = bool(ev_fns) and step_events(sim, ev_fns, ev_prev, t0 + i * h, h, x, m)
            if stop or (i + 1) % block == 0:
                Xs[i + 1] = x
                run.last = i + 1
                w_in = _kernel_block(sim, run, block0, i + 1, w_in, max_speed, watch, step_txt)
                block0 = i + 1
                bar(t0 + (i + 1) * h)
            if stop:
                t = t0 + (i + 1) * h
                Gc[C] = sim._safe_command(t, x[:m], x[m:2 * m])
                run.stop_row = (i + 1, C)
                run.last = i + 1
                break
    if has_w:
        ki = lin["ki"][sim.controller._idx]
        sim.controller.integral[:] = np.where(ki != 0, x[2 * m:][sim.controller._idx] /
                                              np.where(ki != 0, ki, 1.0),
                                              sim.controller.integral)
    w_in = _kernel_block(sim, run, block0, run.last, w_in, max_speed, watch, step_txt)
    sim._watch_totals = (w_in, 0.0, 0.0)


def _selector(idx: np.ndarray, m: int) -> np.ndarray:
    """(k, m) 0/1 matrix placing k controlled values at their input indices."""
    S = np.zeros((len(idx), m))
    S[np.arange(len(idx)), idx] = 1.0
    return S


def _kernel_gam(run: FixedRun, i0: int, i1: int) -> None:
    """Fill the applied torques of rows i0..i1 from the control samples (ZOH)."""
    rows = np.arange(i0, i1 + 1)
    lg = getattr(run, "lin_gam", None)
    if lg is not None:                       # affine loop: γ = b_c − K x_c + w_c
        Lb, sK, mw = lg
        ce = run.ctrl_every
        if ce == 1:
            sl = slice(i0, i1 + 1)
            g = Lb[sl] - sK.rows(run.X[sl])
            if mw:
                g += run._Xa_w[sl]
        else:
            c = rows // ce
            g = Lb[c] - sK.rows(run.X[c * ce])
            if mw:
                g += run._Xa_w[c * ce]
        run.Gam[i0:i1 + 1] = g
    else:
        run.Gam[i0:i1 + 1] = run.Gc[rows // run.ctrl_every]
    sr = getattr(run, "stop_row", None)
    if sr is not None and i0 <= sr[0] <= i1:
        run.Gam[sr[0]] = run.Gc[sr[1]]


def _kernel_block(sim: Any, run: FixedRun, i0: int, i1: int, w_in: float, max_speed: float,
                  watch: EnergyWatch, step_txt: str) -> float:
    _kernel_gam(run, i0, i1)
    return _check_block(sim, run, i0, i1, w_in, 0.0, 0.0, max_speed, watch, step_txt)[0]


def _check_block(sim: Any, run: FixedRun, i0: int, i1: int, w_in: float, w_env: float,
                 diss: float, max_speed: float, watch: EnergyWatch, step_txt: str
                 ) -> tuple[float, float, float]:
    """Divergence and energy over rows i0..i1 (inclusive); returns the running totals."""
    m = sim.robot.m
    X = run.X[i0:i1 + 1]
    bad = ~np.isfinite(X).all(axis=1) | (np.abs(X[:, m:]).max(axis=1) > max_speed)
    last_ok = i1
    if bad.any():
        last_ok = i0 + int(np.argmax(bad)) - 1
    if last_ok > i0:
        seg = slice(i0, last_ok + 1)
        Xs, Gs = run.X[seg], run.Gam[seg]
        dphi = Xs[:, m:]
        w_in += float(np.einsum("ti,ti->", Gs[:-1], np.diff(Xs[:, :m], axis=0)))
        h = run.h
        fr = sim._fric_robot
        if not run.general and dyn.fast_dynamics(fr).has_friction:
            F = dyn.friction_torque(fr, Xs[:, :m], dphi, smooth=sim.smooth)
            if run.kind == "euler":   # the semi-implicit step's own work: Γ_F,i · Δφ
                diss += float(np.einsum("ti,ti->", F[:-1], np.diff(Xs[:, :m], axis=0)))
            else:
                pf = np.einsum("ti,ti->t", F, dphi)
                diss += float(0.5 * h * (pf[1:] + pf[:-1]).sum())
        if run.general:
            w_env += float(h * run.Penv[i0:last_ok].sum())
            diss += float(h * run.Peff[i0:last_ok].sum())
        t = run.t0 + last_ok * run.h
        run.last_checked = last_ok
        watch.check(t, Xs[-1, :m], Xs[-1, m:], w_in, w_env, diss)
    if bad.any():
        k = i0 + int(np.argmax(bad))
        run.last = max(k - 1, 0)
        sim._check(run.t0 + k * run.h, run.X[k, :m], run.X[k, m:], max_speed, step_txt)
    return w_in, w_env, diss
