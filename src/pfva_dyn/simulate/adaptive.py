"""The adaptive integrator of :class:`~pfva_dyn.simulate.Simulation` (``solve_ivp``).

``solve_ivp`` on [φ, φ̇, W_input, W_env, D] (the energy terms are integrated
with the state, to the integrator's accuracy). With ``efficiency="power_flow"`` and a sharp
transition the sign of each lossy input's speed is a discrete state
(:class:`~.switching.PowerFlowModes`): it is held between located zero crossings of φ̇_k
(terminal events), so that the right-hand side is smooth on every segment; the joint-torque
signs are solved exactly at every evaluation (the vector field is continuous across
λ_j = 0). At a reversal (or at rest at the start) an input *sticks* if the torque it would
have to pass at standstill lies between its backdriven and its driving torque (the
self-locking band of the efficiencies, like static friction): it is then held (φ̈ = 0; both
inputs held lock the joint) until that torque leaves the band, located as an event, and it
slips in the direction the band was left.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .events import EventRecord
from .integrators import multiple
from .switching import PowerFlowModes
from .watchdog import EnergyWatch


class _Stall(Exception):
    pass


def run_adaptive(sim: Any, t0: float, t_end: float, phi: np.ndarray, dphi: np.ndarray,
                 method: str, rtol: float, atol: float, max_step: float,
                 control_dt: float | None, output_dt: float | None, max_speed: float,
                 max_evals: int, watch: EnergyWatch, bar: Any) -> None:
    from scipy.integrate import solve_ivp

    m = sim.robot.m
    Gj = sim.robot.transmission.G
    span = t_end - t0
    chunk = control_dt if control_dt is not None else (output_dt or span / 1000.0)
    if not (chunk > 0 and math.isfinite(chunk)):
        raise ValueError(f"control_dt/output_dt = {chunk!r}; expected a positive time [s]")
    nchunks = int(math.ceil(span / chunk - 1e-9))
    rec_every = multiple("output_dt", output_dt, chunk) if control_dt is not None and \
        output_dt is not None else 1
    y = np.concatenate([phi, dphi, np.zeros(3)])
    held_cmd = control_dt is not None
    counter = [0]
    state: dict[str, Any] = {"g": sim._zero}
    pf = sim.efficiency == "power_flow" and sim._solver is not None and \
        sim.transition is None

    def torque(t: float, p: np.ndarray, v: np.ndarray) -> np.ndarray:
        g = state["g"] if held_cmd else sim._safe_command(t, p, v)
        return sim.limits.apply(g, v) if sim.limits is not None else g

    modes = PowerFlowModes(sim, torque) if pf else None
    lossy = modes.lossy if modes is not None else np.zeros(0, dtype=int)
    sgn = modes.sgn if modes is not None else np.ones(m)
    held = modes.held if modes is not None else np.zeros(m, dtype=bool)

    def rhs(t: float, yy: np.ndarray) -> np.ndarray:
        counter[0] += 1
        if counter[0] > max_evals:
            raise _Stall
        p, v = yy[:m], yy[m:2 * m]
        gam = torque(t, p, v)
        a, te, loss = sim._accel(t, p, v, gam, speed_sign=sgn if pf else None,
                                 friction=True, locked=held if pf and held.any() else None)
        out = np.empty(2 * m + 3)
        out[:m] = v
        out[m:2 * m] = a
        out[2 * m] = float(np.dot(gam, v))
        out[2 * m + 1] = -float(np.dot(te, Gj @ v))
        out[2 * m + 2] = 0.0 if loss is None else float(np.dot(loss, v))
        return out

    evs = []
    for e in sim.events:
        def f(t: float, yy: np.ndarray, e: Any = e) -> float:
            return e.fn(t, yy[:m], yy[m:2 * m])
        f.terminal = e.terminal  # type: ignore[attr-defined]
        f.direction = e.direction  # type: ignore[attr-defined]
        evs.append(f)
    n_user = len(evs)
    for k in lossy:
        def fk(t: float, yy: np.ndarray, k: int = int(k)) -> float:
            return modes.event(t, yy, k)  # type: ignore[union-attr]
        fk.terminal = True  # type: ignore[attr-defined]
        fk.direction = -1  # type: ignore[attr-defined]
        evs.append(fk)

    first = None
    t = t0
    watch.step = f"adaptive {method}, rtol = {rtol:g}"
    switches_at_t: list[float] = []
    for i in range(nchunks + 1):
        p, v = y[:m], y[m:2 * m]
        state["g"] = sim._safe_command(t, p, v)
        sim._update_controller(t, p, v, chunk)
        if i % rec_every == 0 or i == nchunks:
            sim._rec_adaptive.append((t, p.copy(), v.copy(), state["g"].copy()))
        watch.check(t, p, v, y[2 * m], y[2 * m + 1], y[2 * m + 2])
        if i == nchunks:
            break
        t1 = min(t0 + (i + 1) * chunk, t_end)
        counter[0] = 0
        if modes is not None and i == 0:
            modes.set_signs(t, y)
        while True:
            span_left = t1 - t
            if span_left <= 0:
                break
            if modes is not None:
                # an event function already negative at a (re)start (a held command that
                # jumped at a control instant, or two switches at one instant): solve_ivp
                # sees no sign change there, so switch those modes now
                late = modes.late(t, y)
                if late:
                    switches_at_t.append(t)
                    if len(switches_at_t) > 4 * m + 8:
                        raise sim._fail(t, y[:m], y[m:2 * m], "stalled",
                                        "a lossy input's speed keeps reversing at the same "
                                        "instant (it sticks at standstill: the power-flow "
                                        "efficiency locks it); give the switch a width with "
                                        "Simulation(transition=...)")
                    modes.set_signs(t, y, late)
                    continue
            fs = None if first is None else min(first, span_left)
            try:
                sol = solve_ivp(rhs, (t, t1), y, method=method, rtol=rtol, atol=atol,
                                max_step=max_step, events=evs or None, first_step=fs)
            except _Stall:
                raise sim._fail(t, y[:m], y[m:2 * m], "stalled",
                                f"more than max_evals = {max_evals} dynamics evaluations "
                                f"between t = {t:.6g} and {t1:.6g} s: stiff friction "
                                "(Coulomb/Stribeck near zero speed) or a very stiff contact; "
                                "set smooth=, use method='Radau', or raise max_evals") from None
            if sol.status == -1:
                raise sim._fail(t, y[:m], y[m:2 * m], "stalled",
                                f"solve_ivp failed ({sol.message}): stiff friction or a very "
                                "stiff contact; set smooth= or use method='Radau'")
            y = sol.y[:, -1].copy()
            if len(sol.t) > 1:
                first = max(float(sol.t[-1] - sol.t[-2]), 1e-12)
            t_new = float(sol.t[-1])
            sim._check(t_new, y[:m], y[m:2 * m], max_speed, watch.step)
            for e, te, ye in zip(sim.events, (sol.t_events or [])[:n_user],
                                 (sol.y_events or [])[:n_user]):
                for tk, yk in zip(te, ye):
                    sim._events.append(EventRecord(e.name, float(tk), yk[:m].copy(),
                                                   yk[m:2 * m].copy()))
            if sol.status != 1:
                t = t1
                break
            user_stop = any(len(te) and e.terminal for e, te in
                            zip(sim.events, (sol.t_events or [])[:n_user]))
            if user_stop:
                t = t_new
                p, v = y[:m], y[m:2 * m]
                sim._rec_adaptive.append((t, p.copy(), v.copy(),
                                          sim._safe_command(t, p, v).copy()))
                sim._terminated = True
                return
            # a speed reversal of a lossy input: switch its mode, go on
            switches_at_t = [s for s in switches_at_t if t_new - s < 1e-12 * (1 + abs(t_new))]
            switches_at_t.append(t_new)
            if len(switches_at_t) > 4 * m + 8:
                raise sim._fail(t_new, y[:m], y[m:2 * m], "stalled",
                                "a lossy input's speed keeps reversing at the same instant "
                                "(it sticks at standstill: the power-flow efficiency locks "
                                "it); give the switch a width with Simulation(transition=...)")
            t = t_new
            fired = [int(k) for k, te in zip(lossy, (sol.t_events or [])[n_user:]) if len(te)]
            modes.set_signs(t, y, fired)  # type: ignore[union-attr]
            first = None
        bar(t)
