"""Simulation results, their export, and the simulation error.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from .. import dynamics as dyn
from ..dynamics.metrics import power_flow_mode
from ..model import PFVARobot
from ..model.spec import transmission_to_dict
from .events import EventRecord


class SimulationError(RuntimeError):
    """An integration failed. Attributes ``t`` [s], ``phi``, ``dphi`` (m,), ``cause`` and
    ``partial`` (a :class:`Result` up to the failure, ``complete=False``; nothing was
    written to disk)."""

    def __init__(self, message: str, *, t: float, phi: np.ndarray, dphi: np.ndarray,
                 cause: str, partial: Result | None = None) -> None:
        super().__init__(message)
        self.t, self.phi, self.dphi, self.cause, self.partial = t, phi, dphi, cause, partial


# ------------------------------------------------------------------------------- results
@dataclass
class Result:
    """A simulated run.

    Attributes
    ----------
    t : (T,) [s]
    phi, dphi, ddphi : (T, m)
        Input angles [rad], velocities [rad/s], accelerations [rad/s²].
    gamma : (T, m)
        Torque each prime mover delivers (after limits) [N·m].
    theta, dtheta : (T, n)
        Joint angles G φ + offset [rad] and velocities [rad/s].
    tau_joint : (T, n)
        Joint torque λ the differentials deliver to the links [N·m] (includes the loads).
    tau_env : (T, n)
        Joint torque needed to support the environment's loads [N·m].
    contact : dict name → (T,)
        Contact forces [N] / torques [N·m] of the environment elements.
    wrenches : dict frame → (T, 6)
        External wrenches on the robot [N, N·m].
    kinetic, potential : (T,)
        E_k = ½ φ̇ᵀ I* φ̇ and the links' gravitational energy [J].
    work_input, work_env : (T,)
        Cumulative work of the prime movers ∫Γ·φ̇ dt and of the environment on the links
        ∫(−τ_env)·θ̇ dt [J] (trapezoidal rule).
    modes : dict PFVA joint → (T,) str
        Power-flow mode (Table 4.1) per PFVA joint ('' where a port is idle), see
        :func:`pfva_dyn.metrics.power_flow_mode`; input powers are those the prime movers
        deliver past their own rotor inertia and friction, the machine's is −λ θ̇.
    events : list of EventRecord
    complete : bool
        False for the partial result of a failed run.
    meta : dict
        Robot, integrator, step sizes, efficiency model, effects.
    """

    robot: PFVARobot
    t: np.ndarray
    phi: np.ndarray
    dphi: np.ndarray
    ddphi: np.ndarray
    gamma: np.ndarray
    tau_joint: np.ndarray
    tau_env: np.ndarray
    contact: dict[str, np.ndarray]
    wrenches: dict[str, np.ndarray]
    events: list[EventRecord] = field(default_factory=list)
    complete: bool = True
    meta: dict[str, Any] = field(default_factory=dict)

    # Derived quantities are computed on first use (a run pays only for what it reads).
    @cached_property
    def theta(self) -> np.ndarray:
        tr = self.robot.transmission
        return self.phi @ tr.G.T + tr.offset

    @cached_property
    def dtheta(self) -> np.ndarray:
        return self.dphi @ self.robot.transmission.G.T

    @cached_property
    def kinetic(self) -> np.ndarray:
        if not len(self.t):
            return np.zeros(0)
        return dyn.kinetic_energy(self.robot, self.phi, self.dphi)

    @cached_property
    def potential(self) -> np.ndarray:
        if not len(self.t):
            return np.zeros(0)
        return dyn.potential_energy(self.robot, self.phi)

    @cached_property
    def work_input(self) -> np.ndarray:
        return _cumtrapz(np.einsum("ti,ti->t", self.gamma, self.dphi), self.t)

    @cached_property
    def work_env(self) -> np.ndarray:
        return _cumtrapz(-np.einsum("ti,ti->t", self.tau_env, self.dtheta), self.t)

    @cached_property
    def modes(self) -> dict[str, np.ndarray]:
        tr = self.robot.transmission
        out: dict[str, np.ndarray] = {}
        n = tr.n
        if len(self.t):
            from ..model.transmission import input_specs

            rotor = np.array([s.inertia for _, s in input_specs(tr)])
            fr = dyn.friction_torque(_friction_robot(self.robot), self.phi, self.dphi,
                                     smooth=self.meta.get("smooth"))
            # power each prime mover delivers past its own rotor into the transmission
            p_in = (self.gamma - fr - rotor * self.ddphi) * self.dphi
            for col, j in enumerate(tr.pfva_joint):
                p_o = -self.tau_joint[:, j] * self.dtheta[:, j]
                out[tr.joint_names[j]] = power_flow_mode(p_in[:, j], p_in[:, n + col], p_o,
                                                         rtol=1e-9)
        return out

    # ---------------------------------------------------------------- views
    @property
    def names(self) -> tuple[str, ...]:
        """Input names."""
        return self.robot.input_names

    @property
    def energy(self) -> np.ndarray:
        """E_k + E_p (T,) [J]."""
        return self.kinetic + self.potential

    @property
    def dissipated(self) -> np.ndarray:
        """Energy lost to friction and efficiency so far [J]: input and environment work less
        the change of E_k + E_p (≥ 0 up to the integration error)."""
        e = self.energy
        return self.work_input + self.work_env - (e - e[0])

    def input(self, name: str) -> dict[str, np.ndarray]:
        """``{"q", "dq", "ddq", "tau"}`` of one input as (T,) arrays."""
        k = self.robot.transmission.index(name)
        return {"q": self.phi[:, k], "dq": self.dphi[:, k], "ddq": self.ddphi[:, k],
                "tau": self.gamma[:, k]}

    def joint(self, name: str) -> dict[str, np.ndarray]:
        """``{"q", "dq", "tau"}`` of one joint (joint side) as (T,) arrays."""
        if name not in self.robot.joint_names:
            raise KeyError(f"unknown joint {name!r}; joints are {list(self.robot.joint_names)}")
        j = self.robot.joint_names.index(name)
        return {"q": self.theta[:, j], "dq": self.dtheta[:, j], "tau": self.tau_joint[:, j]}

    def event(self, name: str) -> EventRecord | None:
        """First event whose name starts with ``name``, or None."""
        return next((e for e in self.events if e.name.startswith(name)), None)

    def __repr__(self) -> str:
        state = "complete" if self.complete else "PARTIAL"
        tt = f"{self.t[0]:g}..{self.t[-1]:g} s" if len(self.t) else "empty"
        return (f"Result({self.robot.name!r}, {len(self.t)} samples, {tt}, {state}, "
                f"events={[e.name for e in self.events]})")

    # ---------------------------------------------------------------- export
    def to_measurement(self) -> Any:
        """The run in the measurement format (:class:`pfva_dyn.measure.Measurement`).

        Columns: ``J.va.q/dq/ddq/tau`` and ``J.fa.q/dq/ddq/tau`` per PFVA joint, the FA's
        transmitted torque as ``J.fa.sensor``, the output encoder ``J.q``; ``J.q/dq/ddq/tau``
        (joint side) per single-input joint; ``wrench.F.fx`` … per external wrench; and
        simulation extras ``contact.<name>``, ``energy.kinetic``, ``energy.potential``.
        """
        from ..measure import Measurement

        tr = self.robot.transmission
        cols: dict[str, np.ndarray] = {}
        n = tr.n
        ddth = self.ddphi @ tr.G.T
        for j, jn in enumerate(tr.joint_names):
            if tr.is_pfva[j]:
                col = int(np.flatnonzero(tr.pfva_joint == j)[0])
                for role, k in (("va", j), ("fa", n + col)):
                    cols[f"{jn}.{role}.q"] = self.phi[:, k]
                    cols[f"{jn}.{role}.dq"] = self.dphi[:, k]
                    cols[f"{jn}.{role}.ddq"] = self.ddphi[:, k]
                    cols[f"{jn}.{role}.tau"] = self.gamma[:, k]
                cols[f"{jn}.fa.sensor"] = tr.g[n + col] * self.tau_joint[:, j]
                cols[f"{jn}.q"] = self.theta[:, j]
            else:
                cols[f"{jn}.q"] = self.theta[:, j]
                cols[f"{jn}.dq"] = self.dtheta[:, j]
                cols[f"{jn}.ddq"] = ddth[:, j]
                cols[f"{jn}.tau"] = self.tau_joint[:, j]
        for fr, w in self.wrenches.items():
            for c, lab in enumerate(("fx", "fy", "fz", "mx", "my", "mz")):
                cols[f"wrench.{fr}.{lab}"] = w[:, c]
        for name, v in self.contact.items():
            cols[f"contact.{name}"] = v
        cols["energy.kinetic"] = self.kinetic
        cols["energy.potential"] = self.potential
        meta = dict(self.meta)
        meta.update(simulated=True, complete=self.complete,
                    events=[{"name": e.name, "t": e.t} for e in self.events])
        try:
            meta["transmission"] = transmission_to_dict(tr)
        except Exception:  # noqa: BLE001 - a spec that cannot be serialised is not fatal
            pass
        return Measurement(self.t, cols, meta)

    def save(self, path: str | Path, *, allow_partial: bool = False) -> Path:
        """Write the run as CSV (+ ``.meta.json``) or Parquet, by suffix (atomic write).

        A partial result (failed run) is refused unless ``allow_partial=True``, in which case
        its metadata says ``"complete": false``.
        """
        from ..measure import write_measurement

        if not self.complete and not allow_partial:
            raise ValueError(f"{path}: refusing to save a partial result (the run failed at "
                             f"t = {self.t[-1] if len(self.t) else 0:.6g} s); pass "
                             "allow_partial=True to write it, marked complete=false")
        return write_measurement(self.to_measurement(), path)

    def contact_panels(self) -> list[tuple[str, list[str]]]:
        """The contact values grouped by unit, as :meth:`plot` draws them: (axis label,
        names) per panel, in the order of first appearance."""
        cu = self.meta.get("contact_units") or {}
        by_unit: dict[str, list[str]] = {}
        for nm in self.contact:
            by_unit.setdefault(cu.get(nm, ""), []).append(nm)
        return [(f"contact [{u}]" if u else "contact (unit not given)", nms)
                for u, nms in by_unit.items()]

    def plot(self, path: str | Path, inputs: Sequence[str] | None = None) -> Path:
        """Write :meth:`figure` to a PNG with matplotlib's Agg backend, atomically; returns
        the path."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from .._atomic import atomic_write

        fig = self.figure(inputs)
        try:
            return atomic_write(Path(path), lambda tmp: fig.savefig(tmp, dpi=90, format="png"))
        finally:
            plt.close(fig)

    def figure(self, inputs: Sequence[str] | None = None) -> Any:
        """A matplotlib figure of the run: input velocities, input torques, joint angles
        (prismatic joints' positions in a panel of their own, m), contacts and the energy
        balance (change of E_k + E_p, input and environment work, dissipated), one quantity
        (one unit) per panel, sharing the time axis.

        Contact values get one panel per unit (``meta["contact_units"]``: joint obstacles and
        joint loads in the joint's N·m, or N on a prismatic joint; ``<name>.force`` and frame
        obstacles in N; a value of an element that names no unit in a panel of its own); the
        legend names them.

        Parameters
        ----------
        inputs : sequence of str, optional
            The inputs drawn in the first two panels (default: the first eight).

        Returns
        -------
        matplotlib.figure.Figure
            Made with pyplot in the current backend (``plt.show()`` shows it).
        """
        import matplotlib.pyplot as plt

        from ..model import is_prismatic

        names = list(inputs) if inputs is not None else list(self.names)[:8]
        panels = self.contact_panels()
        joints = list(self.robot.joint_names[:8])
        slides = [j for j in joints if is_prismatic(self.robot.model, j)]   # positions in m
        positions = [g for g in (([j for j in joints if j not in slides], "joint angle [deg]",
                                  180.0 / np.pi), (slides, "joint position [m]", 1.0)) if g[0]]
        # the panels after the inputs': (axis label, [(legend name, series)])
        series = ([(lab, [(jn, sc * self.theta[:, joints.index(jn)]) for jn in group])
                   for group, lab, sc in positions]
                  + [(lab, [(nm, self.contact[nm]) for nm in nms]) for lab, nms in panels])
        rows = 3 + len(series)
        fig, ax = plt.subplots(rows, 1, figsize=(9, 2.4 * rows + 0.6), sharex=True,
                               layout="constrained")
        for nm in names:
            d = self.input(nm)
            ax[0].plot(self.t, d["dq"], label=nm)
            ax[1].plot(self.t, d["tau"], label=nm)
        labels = ["input velocity [rad/s]", "input torque [N·m]"]
        for row, (label, lines) in enumerate(series, 2):
            for nm, v in lines:
                ax[row].plot(self.t, v, label=nm)
            labels.append(label)
        # the balance, not ΔE alone: a load or an obstacle that does work changes E_k + E_p
        # without any error of the integration (Result.meta["energy_error"] is that error)
        ax[-1].plot(self.t, self.energy - self.energy[0], "k-", label="Δ(E_k + E_p)")
        ax[-1].plot(self.t, self.work_input, "C0--", label="input work")
        if np.any(self.work_env != 0.0):
            ax[-1].plot(self.t, self.work_env, "C1--", label="environment work")
        ax[-1].plot(self.t, self.dissipated, "C3:", label="dissipated")
        labels.append("energy [J]")
        for a, lab in zip(ax, labels):
            a.set_ylabel(lab)
            a.grid(True, alpha=0.3)
            if a.get_legend_handles_labels()[0]:
                a.legend(fontsize=7, loc="best")
        for e in self.events:
            for a in ax:
                a.axvline(e.t, color="gray", ls=":", lw=0.8)
        ax[-1].set_xlabel("time [s]")
        fig.suptitle(f"{self.robot.name}: {self.meta.get('integrator', '')}"
                     + ("" if self.complete else " (PARTIAL)"))
        return fig


def _friction_robot(robot: PFVARobot) -> PFVARobot:
    from ..model.effects import Efficiency

    if any(isinstance(e, Efficiency) for e in robot.effects):
        return robot.with_effects([e for e in robot.effects if not isinstance(e, Efficiency)],
                                  replace=True)
    return robot


def _cumtrapz(y: np.ndarray, t: np.ndarray) -> np.ndarray:
    out = np.zeros_like(y)
    if len(t) > 1:
        out[1:] = np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t))
    return out
