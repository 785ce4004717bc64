"""The driving/driven switch of power-flow efficiencies as a discrete state, for the
adaptive integrator (located by ``solve_ivp``) and for fixed-step RK4 (located inside the
step, which is then split at the switch).

Each lossy input k carries the sign of its speed, held between located reversals, so that the
right-hand side is smooth between switches; at a reversal (or at rest at the start) the input
*sticks* if the torque it would have to pass at standstill lies between its backdriven and
its driving torque (the self-locking band of the efficiencies, like static friction): it is
then held (φ̈_k = 0) until that torque leaves the band, and slips in the direction the band
was left. Event functions (direction −1, a switch where they cross zero downwards):
``sgn_k φ̇_k`` for a moving input, the band margin for a held one.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np


class PowerFlowModes:
    """Speed signs and held (stuck) inputs of the lossy inputs of one simulation.

    Parameters
    ----------
    sim : Simulation
        With ``efficiency="power_flow"``, a sharp transition and a mode solver.
    torque : callable (t, φ, φ̇) → Γ (m,)
        The input torque applied at a state (command, limits included).
    """

    def __init__(self, sim: Any, torque: Callable[[float, np.ndarray, np.ndarray], np.ndarray]
                 ) -> None:
        self.sim = sim
        self.torque = torque
        self.m = m = sim.robot.m
        self.solver = sim._solver
        self.lossy = np.flatnonzero(self.solver.lossy)
        self.sgn = np.ones(m)
        self.held = np.zeros(m, dtype=bool)

    def accel(self, t: float, p: np.ndarray, v: np.ndarray, gam: np.ndarray, *,
              friction: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """``Simulation._accel`` in the current modes."""
        return self.sim._accel(t, p, v, gam, speed_sign=self.sgn, friction=friction,
                               locked=self.held if self.held.any() else None)

    def band_margin(self, t: float, yy: np.ndarray, k: int) -> float:
        """How far the torque a held input passes is inside what it can pass [N·m]."""
        m, sim, solver = self.m, self.sim, self.solver
        p, v = yy[:m], yy[m:2 * m]
        sim._accel(t, p, v, self.torque(t, p, v), speed_sign=self.sgn, locked=self.held)
        lo, hi = solver.held_band(sim._lam, k)
        T = solver.held_torque[k]
        return min(T - lo, hi - T) if hi > lo else -abs(T - lo)

    def event(self, t: float, yy: np.ndarray, k: int) -> float:
        """Event function of lossy input k (a switch where it crosses zero downwards)."""
        if self.held[k]:
            return self.band_margin(t, yy, k)
        return self.sgn[k] * yy[self.m + k]

    def late(self, t: float, yy: np.ndarray) -> list[int]:
        """Lossy inputs whose event function is already negative at (t, yy): past their
        switch (an integrator restarting there sees no crossing)."""
        return [int(k) for k in self.lossy if self.event(t, yy, int(k)) < 0.0]

    def try_hold(self, t: float, yy: np.ndarray, k: int) -> bool:
        """At a speed reversal of input k: does it stick (the torque it would have to pass
        at standstill lies between its backdriven and its driving torque)? If so it is held.
        Its speed in ``yy`` is set to 0 either way (it is at a located reversal)."""
        held, m = self.held, self.m
        if held[k]:
            return False
        held[k] = True
        yy[m + k] = 0.0
        try:
            margin = self.band_margin(t, yy, k)
        except ValueError:
            margin = -1.0
        if margin > 0:
            return True
        held[k] = False
        return False

    def set_signs(self, t: float, yy: np.ndarray, fired: list[int] | None = None) -> None:
        """Switch the modes of the inputs whose events ``fired`` at ``t``; without
        ``fired``, set them from the state (the start of a run)."""
        m, sgn, held, solver, sim = self.m, self.sgn, self.held, self.solver, self.sim
        if fired is not None:
            for k in fired:
                if held[k]:
                    # a held input slips: in the driving direction if it had to pass more
                    # than it can while driving, backwards if less than it passes driven
                    self.band_margin(t, yy, k)
                    tr_k = solver.g[k] * sim._lam[solver.jk[k]]
                    t_dir = float(np.sign(tr_k)) or 1.0
                    big = abs(solver.held_torque[k]) >= abs(tr_k) * 0.5 * (
                        solver.fwd[k] + solver.bwd[k])
                    held[k] = False
                    sgn[k] = t_dir if big else -t_dir
                elif not self.try_hold(t, yy, k):   # a located reversal: the speed changes
                    sgn[k] = -sgn[k]
            return
        # at the start: the sign each lossy input's speed has just after t (its own, or at
        # standstill its acceleration's)
        p, v = yy[:m], yy[m:2 * m]
        a = sim._accel(t, p, v, self.torque(t, p, v))[0]
        for k in self.lossy:
            if abs(v[k]) <= 1e-12 * (1.0 + abs(a[k])) and self.try_hold(t, yy, k):
                continue                         # at standstill and stuck
            s = np.sign(v[k]) if abs(v[k]) > 1e-12 * (1.0 + abs(a[k])) else np.sign(a[k])
            sgn[k] = s if s != 0 else 1.0
