"""The energy watchdog: every integrator checks the energy balance of the run.

The balance ``E_k + E_p − W_input − W_env + D`` is constant for the exact solution: E_k, E_p
the kinetic and potential energy (E_p includes the energy stored in the environment's springs,
the compliant obstacles, which can only return what they stored), W_input = ∫Γ·φ̇ dt the work
of the prime movers, W_env = ∫(−τ_env)·θ̇ dt the work of the environment's sources (external
wrenches, joint loads) on the links, and
D = ∫(Γ_F·φ̇ + P_η) dt the energy friction and the transmission efficiencies take, computed
from their own torques (not as the residual of the others). The obstacles' damping is not
counted in D, so it can only make the balance err on the safe side. An integrator that *creates*
energy (a step too large for the stiffest element, typically a contact) breaks the balance.

By default (``energy_check="raise"``) a creation larger than ``energy_tol`` times the energy
scale of the run (the largest of E_k, |ΔE_p|, |W_input|, |W_env|, D so far, and at least
1e-4 of the initial |E_k| + |E_p|) raises
:class:`~pfva_dyn.simulate.SimulationError` naming the time, the energy created, the likely
cause and a stable step estimated from the stiffest element; ``"warn"`` issues a
``RuntimeWarning`` once, ``"off"`` skips the check. Energy the integrator loses (numerical
damping) is not an error; the largest imbalance either way is in ``Result.meta
["energy_error"]``.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
import pinocchio as pin

from .environment import FrameObstacle, JointObstacle, environment_load

ENERGY_CHECKS = ("raise", "warn", "off")
#: Fewer fixed steps than this in a run draw a warning (a step as long as the run).
MIN_STEPS = 10


class EnergyWatch:
    """Running energy balance of one run (see module docstring)."""

    def __init__(self, sim: Any, mode: str, tol: float, step: str) -> None:
        if mode not in ENERGY_CHECKS:
            raise ValueError(f"energy_check = {mode!r}; expected one of {ENERGY_CHECKS}")
        if not (math.isfinite(tol) and tol > 0):
            raise ValueError(f"energy_tol = {tol!r}; expected a positive fraction of the "
                             "energy scale")
        self.sim, self.mode, self.tol, self.step = sim, mode, tol, step
        self.on = mode != "off"
        self._data = sim.robot.model.createData()
        self.worst = 0.0
        self.warned = False
        self.last: dict[str, float] = {}

    def energies(self, phi: np.ndarray, dphi: np.ndarray) -> tuple[float, float]:
        """E_k and E_p + the energy in the environment's springs [J]."""
        r = self.sim.robot
        tr = r.transmission
        th = tr.G @ phi + tr.offset
        ek = pin.computeKineticEnergy(r.model, self._data, th, tr.G @ dphi) + \
            0.5 * float(dphi @ tr.Pi @ dphi)
        ep = pin.computePotentialEnergy(r.model, self._data, th)
        return float(ek), float(ep) + self.sim._stored_energy(phi)

    def start(self, phi: np.ndarray, dphi: np.ndarray) -> None:
        self.ek0, self.ep0 = self.energies(phi, dphi)
        # a floor for runs that barely move (a load held at rest): 1e-4 of the initial
        # energies, so that round-off and mode chatter at the µJ level are not "created"
        self.scale = max(abs(self.ek0), 1e-4 * (abs(self.ek0) + abs(self.ep0)), 1e-9)

    def check(self, t: float, phi: np.ndarray, dphi: np.ndarray, w_in: float, w_env: float,
              diss: float) -> None:
        """Raise/warn if energy was created between the start and this state."""
        if not self.on or not (np.isfinite(phi).all() and np.isfinite(dphi).all()):
            return
        ek, ep = self.energies(phi, dphi)
        created = (ek - self.ek0) + (ep - self.ep0) - w_in - w_env + diss
        self.scale = max(self.scale, abs(ek), abs(ep - self.ep0), abs(w_in), abs(w_env),
                         abs(diss))
        self.last = {"t": float(t), "work_input": float(w_in), "work_env": float(w_env),
                     "dissipated": float(diss), "created": float(created),
                     "scale": float(self.scale)}
        rel = created / self.scale if self.scale > 0 else 0.0
        if abs(rel) > abs(self.worst):
            self.worst = rel
        if created <= self.tol * self.scale + 1e-12:
            return
        msg = (f"energy balance violated by t = {t:.6g} s: {created:.4g} J created (energy "
               f"scale {self.scale:.4g} J, tolerance {self.tol:g} of it; kinetic {ek:.4g} J, "
               f"input work {w_in:.4g} J, environment work {w_env:.4g} J, dissipated "
               f"{diss:.4g} J)")
        cause = f"step too large ({self.step}) for the stiffest element"
        est = stable_step(self.sim, t, phi, dphi)
        if est is not None:
            what, h_eu, h_rk = est
            cause += (f": {what}; estimated stable step {h_eu:.3g} s (euler) / {h_rk:.3g} s "
                      f"(rk4), accurate energy needs about a tenth of it; or integrator="
                      "'adaptive'")
        if self.mode == "warn":
            if not self.warned:
                warnings.warn(f"{msg}. Likely cause: {cause}", RuntimeWarning, stacklevel=4)
                self.warned = True
            return
        raise self.sim._fail(t, phi, dphi, "created energy", f"{msg}; {cause}")


def stable_step(sim: Any, t: float, phi: np.ndarray, dphi: np.ndarray
                ) -> tuple[str, float, float] | None:
    """The stiffest element at a state and the steps that keep explicit integrators stable.

    The environment's joint stiffness K = ∂τ_env/∂θ (finite differences) against the
    joint-space inertia with the effective armature, M_fd: ω² = λ_max(M_fd⁻¹ K); euler is
    stable below 2/ω, rk4 below 2.8/ω. ``None`` without environment elements.
    """
    if not sim.environment:
        return None
    r = sim.robot
    tr = r.transmission
    th = tr.G @ phi + tr.offset
    dth = tr.G @ dphi
    n = tr.n
    try:
        base = environment_load(sim.environment, t, r, th, dth).tau
        K = np.zeros((n, n))
        for j in range(n):
            eps = 1e-7 * max(1.0, abs(th[j]))
            e = np.zeros(n)
            e[j] = eps
            K[:, j] = (environment_load(sim.environment, t, r, th + e, dth).tau - base) / eps
        # a contact may be just left (or not reached yet) at this state: count every
        # obstacle's stiffness, a plane's along its normal at the frame
        for e in sim.environment:
            if isinstance(e, JointObstacle) and e._j is not None:
                K[e._j, e._j] = max(K[e._j, e._j], e.stiffness)
            elif isinstance(e, FrameObstacle) and e._fid is not None:
                _, J = e._kin(r, th, dth)
                jn = J[:3].T @ e.normal
                K = np.maximum(K, e.stiffness * np.outer(jn, jn))
        data = r.model_fd.createData()
        M = pin.crba(r.model_fd, data, th)
        M = np.triu(M) + np.triu(M, 1).T
        w2 = float(np.max(np.abs(np.linalg.eigvals(np.linalg.solve(M, K)))))
    except Exception:  # noqa: BLE001 - an estimate only
        return None
    if not (w2 > 0 and math.isfinite(w2)):
        return None
    k_max = float(np.abs(K).max())
    w = math.sqrt(w2)
    what = (f"environment stiffness {k_max:.3g} N·m/rad against the joint inertia, "
            f"ω ≈ {w:.3g} rad/s")
    return what, 2.0 / w, 2.8 / w


def step_notes(sim: Any, integrator: str, t0: float, t_end: float, dt: float,
               phi: np.ndarray, dphi: np.ndarray) -> list[str]:
    """What is doubtful about a fixed step before a run: fewer than :data:`MIN_STEPS` steps
    in the run (a step as long as the run), a step beyond the stable step of the stiffest
    element (:func:`stable_step`), or too coarse to resolve a contact (which lasts about
    π/ω: a step of at most a tenth of it resolves it)."""
    notes = []
    span = t_end - t0
    steps = int(math.ceil(span / dt - 1e-9))
    end = t0 + steps * dt
    if steps < MIN_STEPS:
        notes.append(f"dt = {dt:g} s against a run of {span:g} s (t0 = {t0:g} to t_end = "
                     f"{t_end:g} s): only {steps} step(s), ending at t = {end:g} s; expected "
                     f"a step that divides the run into at least {MIN_STEPS}")
    est = stable_step(sim, t0, phi, dphi)
    if est is not None:
        what, h_eu, h_rk = est
        h = h_eu if integrator == "euler" else h_rk
        last = 0.5 * math.pi * h_eu   # π/ω: how long a contact lasts
        if dt > h:
            notes.append(f"dt = {dt:g} s exceeds the stable step of {integrator}, {h:.3g} s "
                         f"({what}): a contact will blow up or be missed; expected dt <= "
                         f"{0.1 * last:.3g} s, or integrator='adaptive'")
        elif dt > 0.1 * last:
            notes.append(f"dt = {dt:g} s is too coarse to resolve a contact ({what}; it "
                         f"lasts about {last:.3g} s): its force peak will be missed or "
                         f"wrong; expected dt <= {0.1 * last:.3g} s, or integrator='adaptive'")
    return notes
