"""Benchmarks of the n-DOF core against the floor (bare Pinocchio) and against MuJoCo.

Every figure is a *ratio* measured in the same run, on the same robot and the same states,
against a reference: the machines this runs on are shared and noisy, absolute times are
reported for context only. Measurements are interleaved (all operations of one robot take
turns, in alternating order, for several repeats) and a ratio is the median of the
per-repeat ratios; a ratio with a target is measured again on back-to-back pairs of its two
operations (:func:`paired_ratio`), the figure the target is checked on.

References
----------
floor
    Bare Pinocchio on the same link model and joint states: ``rnea``, ``crba`` and ``aba``
    (the latter on the model with the effective armature diag(A⁻¹)) as plain Python loops,
    and ``rneaInParallel``/``abaInParallel`` (one thread) where they apply, all in
    Pinocchio's default (LOCAL) convention; the single ``aba`` also in the WORLD convention
    (``floor.aba_single_world``), which our single-state path uses from 5 joints on.
dense
    :func:`~pfva_dyn.dynamics.dense_inverse_dynamics` and
    :func:`~pfva_dyn.dynamics.dense_forward_dynamics`, which assemble the 2n×2n I* and
    multiply or solve with it.
MuJoCo
    The same PFVA robot as an MJCF model (:func:`mujoco_mjcf`): per input a rotor hinge with
    armature, per joint a fixed tendon g_v φ_v + g_f φ_f − θ and a tendon equality. Its step
    time, its accelerations against ours and its constraint drift over a 10 s rollout.

Entry points: :func:`add_arguments` and :func:`run` (``pfva bench``), ``benchmarks/run.py``.
The runner writes ``results.json`` and ``scaling.png`` into ``--out``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import statistics
import sys
import time
import xml.etree.ElementTree as ET
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from .. import dynamics as D
from .._atomic import atomic_write, check_writable
from .._validate import count, real
from ..model import (
    PFVA,
    InputSpec,
    PFVARobot,
    Transmission,
    example_robot,
    random_pfva_transmission,
)

__all__ = [
    "ROBOTS",
    "TARGETS",
    "add_arguments",
    "run",
    "main",
    "make_robot",
    "measure",
    "paired_ratio",
    "benchmark_robot",
    "mujoco_mjcf",
    "diagonal_coupling",
    "mujoco_comparison",
    "SIM_TARGETS",
]

ROBOTS = ("3r", "ur5", "panda", "chain12", "chain24", "chain48")
QUICK_ROBOTS = ("3r", "panda", "chain12", "chain48")

# name → (numerator op, denominator op, bound, "max" (ratio ≤ bound) / "min" (≥) / None)
TARGETS: dict[str, tuple[str, str, float | None, str | None]] = {
    "id_total/rnea_loop": ("ours.id_total", "floor.rnea_loop", 1.3, "max"),
    "id_total/rnea_parallel": ("ours.id_total", "floor.rnea_parallel", None, None),
    "id_partitioned/rnea_loop": ("ours.id_partitioned", "floor.rnea_loop", 3.5, "max"),
    "id_partitioned/rnea_parallel": ("ours.id_partitioned", "floor.rnea_parallel", None, None),
    "istar/crba_loop": ("ours.istar", "floor.crba_loop", None, None),
    "fd_fast/aba_single": ("ours.fd_fast", "floor.aba_single", 2.0, "max"),
    "fd_fast/aba_single_world": ("ours.fd_fast", "floor.aba_single_world", None, None),
    "fd_state/aba_single": ("ours.fd_state", "floor.aba_single", None, None),
    "fd_public/aba_single": ("ours.fd_public", "floor.aba_single", None, None),
    "fd_traj/aba_loop": ("ours.fd_traj", "floor.aba_loop", None, None),
    "fd_traj/aba_parallel": ("ours.fd_traj", "floor.aba_parallel", None, None),
    "rollouts/aba_loop": ("ours.rollouts", "floor.aba_batch_loop", 1.3, "max"),
    "rollouts/aba_parallel": ("ours.rollouts", "floor.aba_batch_parallel", None, None),
    "dense_fd/fd_traj": ("dense.fd", "ours.fd_traj", 5.0, "min"),
    "dense_id/id_total": ("dense.id", "ours.id_total", None, None),
}
DENSE_AT_48 = 50.0     # dense_fd/fd_traj ≥ 50 at n = 48; ≥ 5 applies at n = 7


# ---------------------------------------------------------------------- robots
def make_robot(name: str, seed: int = 0) -> PFVARobot:
    """A benchmark robot by name: ``"3r"``, ``"ur5"``, ``"panda"`` or ``"chain<N>"``.

    UR5 and Panda (fingers locked) get a random all-PFVA layer
    (:func:`~pfva_dyn.model.random_pfva_transmission` seeded with ``seed``); the 3R arm is
    design case 3; chains are :func:`~pfva_dyn.model.chains.serial_chain_robot` (random ρ, Π_M).
    """
    if name == "3r":
        from ..model.arm3r import robot as arm3r_robot

        return arm3r_robot(case=3)
    if name in ("ur5", "panda"):
        r = example_robot(name)
        return r.with_transmission(random_pfva_transmission(r.joint_names,
                                                            np.random.default_rng(seed)))
    if name.startswith("chain") and name[5:].isdigit():
        from ..model.chains import serial_chain_robot

        return serial_chain_robot(int(name[5:]), seed=seed)
    raise KeyError(f"unknown benchmark robot {name!r}; known: {list(ROBOTS)} or chain<N>")


def _states(robot: PFVARobot, T: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Random input states whose joint motion is of order one: θ ∈ [−π, π], θ̇, θ̈ ~ N(0, 1),
    plus some null-space motion of the inputs; input torques ~ N(0, 0.1) N·m."""
    tr = robot.transmission
    n, p = tr.n, tr.p

    def inputs(joint: np.ndarray) -> np.ndarray:
        return joint @ tr.G_pinv.T + 0.1 * rng.normal(size=(T, p)) @ tr.N.T

    return {"phi": inputs(rng.uniform(-np.pi, np.pi, (T, n))),
            "dphi": inputs(rng.normal(size=(T, n))),
            "ddphi": inputs(rng.normal(size=(T, n))),
            "gamma": rng.normal(0.0, 0.1, (T, tr.m))}


# ---------------------------------------------------------------------- timing
def _time(fn: Callable[[], Any], number: int) -> float:
    t0 = time.perf_counter()
    for _ in range(number):
        fn()
    return (time.perf_counter() - t0) / number


def measure(ops: dict[str, tuple[Callable[[], Any], int]], *, repeats: int = 7,
            min_time: float = 0.02) -> dict[str, list[float]]:
    """Interleaved timing of several operations.

    Parameters
    ----------
    ops : mapping name → (callable, units)
        ``units`` is what one call covers (samples of a trajectory, rollouts of a batch,
        1 for a single call); times are reported per unit.
    repeats : int
        Rounds; in each, every op is timed once, in alternating forward/backward order.
    min_time : float
        Each timing loops the call so that it lasts at least this long [s].

    Returns
    -------
    dict name → list of per-unit times [s], one per repeat.
    """
    numbers = {k: _calls_for(fn, min_time) for k, (fn, _) in ops.items()}
    out: dict[str, list[float]] = {k: [] for k in ops}
    order = list(ops)
    for r in range(repeats):
        for k in order if r % 2 == 0 else order[::-1]:
            fn, units = ops[k]
            out[k].append(_time(fn, numbers[k]) / units)
    return out


def _calls_for(fn: Callable[[], Any], min_time: float) -> int:
    """Warm ``fn`` up and return how many calls last at least ``min_time`` [s]."""
    fn()                                       # warm-up (caches, lazy constants)
    num = 1
    while True:
        t = _time(fn, num) * num
        if t >= min_time or num >= 1 << 20:
            return num
        num = min(1 << 20, max(2 * num, int(num * 1.2 * min_time / max(t, 1e-9))))


def paired_ratio(num: tuple[Callable[[], Any], int], den: tuple[Callable[[], Any], int], *,
                 pairs: int = 15, min_time: float = 0.025) -> dict[str, float]:
    """Ratio of two operations timed back to back, ``pairs`` times.

    Each pair times the numerator and the denominator (``(callable, units)`` as in
    :func:`measure`) right after each other, in alternating order, each looped for at least
    ``min_time``; the ratio of a pair therefore sees (nearly) the same machine load on both
    sides, and the median over pairs discards pairs where the load changed in between.
    This is the figure the targets are checked on.

    Returns
    -------
    dict with ``value`` (median of the per-pair ratios), ``q25``, ``q75`` and ``pairs``.
    """
    (fn, un), (fd, ud) = num, den
    nn, nd = _calls_for(fn, min_time), _calls_for(fd, min_time)
    rs = []
    for i in range(pairs):
        if i % 2 == 0:
            a = _time(fn, nn)
            b = _time(fd, nd)
        else:
            b = _time(fd, nd)
            a = _time(fn, nn)
        rs.append((a / un) / (b / ud))
    q25, q50, q75 = np.percentile(rs, [25, 50, 75])
    return {"value": float(q50), "q25": float(q25), "q75": float(q75), "pairs": pairs}


def _ratio(times: dict[str, list[float]], num: str, den: str) -> float:
    return float(statistics.median(a / b for a, b in zip(times[num], times[den])))


# ---------------------------------------------------------------------- one robot
def benchmark_robot(robot: PFVARobot, *, T: int = 200, batch: int = 64, repeats: int = 7,
                    min_time: float = 0.02, seed: int = 0, pairs: int = 15) -> dict[str, Any]:
    """Time our operations and the floor and dense references on one robot.

    All operations are timed interleaved (:func:`measure`); a ratio with a target is then
    measured again by :func:`paired_ratio` (``pairs`` back-to-back pairs), and that is its
    ``value``; ``value_interleaved`` is the median of the per-repeat ratios of the
    interleaved run.

    Returns
    -------
    dict with ``n``, ``m``, ``times_us`` (median per-unit time of each op [µs]) and
    ``ratios`` (name → {value, target, kind, met, num, den[, value_interleaved, q25, q75,
    pairs]}).
    """
    rng = np.random.default_rng(seed)
    tr, n, m = robot.transmission, robot.n, robot.m
    s = _states(robot, T, rng)
    phi, dphi, ddphi, gamma = s["phi"], s["dphi"], s["ddphi"], s["gamma"]
    # Joint states the floor sees: exactly those our functions compute internally.
    th = phi @ tr.G.T + tr.offset
    dth = dphi @ tr.G.T
    ddth = ddphi @ tr.G.T
    tau_fd = gamma @ tr.W.T
    model, model_fd = robot.model, robot.model_fd
    data, data_fd = model.createData(), model_fd.createData()
    pool, pool_fd = pin.ModelPool(model, 1), pin.ModelPool(model_fd, 1)
    thT, dthT, ddthT, tauT = (np.asfortranarray(a.T) for a in (th, dth, ddth, tau_fd))
    rows = [(th[k], dth[k], ddth[k], tau_fd[k]) for k in range(T)]

    def rnea_loop() -> None:
        for q, v, a, _ in rows:
            pin.rnea(model, data, q, v, a)

    def crba_loop() -> None:
        for q, _, _, _ in rows:
            pin.crba(model, data, q)

    def aba_loop() -> None:
        for q, v, _, t in rows:
            pin.aba(model_fd, data_fd, q, v, t)

    # single state
    p0, d0, dd0, g0 = phi[0].copy(), dphi[0].copy(), ddphi[0].copy(), gamma[0].copy()
    q0, v0, a0, t0 = (x.copy() for x in rows[0])
    x0 = np.concatenate([p0, d0])
    fast = D.fast_dynamics(robot)
    # batch of rollouts
    B = batch
    pb, db, gb = phi[:B].copy(), dphi[:B].copy(), gamma[:B].copy()
    if pb.shape[0] < B:
        reps = -(-B // pb.shape[0])
        pb, db, gb = (np.tile(a, (reps, 1))[:B] for a in (pb, db, gb))
    ro = D.Rollouts(robot, pb, db)
    thb, dthb, taub = pb @ tr.G.T + tr.offset, db @ tr.G.T, gb @ tr.W.T
    brows = [(thb[k], dthb[k], taub[k]) for k in range(B)]
    thbT, dthbT, taubT = (np.asfortranarray(a.T) for a in (thb, dthb, taub))

    def aba_batch_loop() -> None:
        for q, v, t in brows:
            pin.aba(model_fd, data_fd, q, v, t)

    ops: dict[str, tuple[Callable[[], Any], int]] = {
        # trajectory of T samples
        "floor.rnea_loop": (rnea_loop, T),
        "floor.rnea_parallel": (lambda: pin.rneaInParallel(1, pool, thT, dthT, ddthT), T),
        "floor.crba_loop": (crba_loop, T),
        "floor.aba_loop": (aba_loop, T),
        "floor.aba_parallel": (lambda: pin.abaInParallel(1, pool_fd, thT, dthT, tauT), T),
        "ours.id_total": (lambda: D.inverse_dynamics(robot, phi, dphi, ddphi), T),
        "ours.id_partitioned": (lambda: D.partitioned_inverse_dynamics(robot, phi, dphi, ddphi),
                                T),
        "ours.istar": (lambda: D.reflected_inertia(robot, phi), T),
        "ours.fd_traj": (lambda: D.forward_dynamics(robot, phi, dphi, gamma), T),
        "dense.id": (lambda: D.dense_inverse_dynamics(robot, phi, dphi, ddphi), T),
        "dense.fd": (lambda: D.dense_forward_dynamics(robot, phi, dphi, gamma), T),
        # one state
        "floor.rnea_single": (lambda: pin.rnea(model, data, q0, v0, a0), 1),
        "floor.aba_single": (lambda: pin.aba(model_fd, data_fd, q0, v0, t0), 1),
        # the WORLD-convention ABA our single-state path calls from 5 joints on
        "floor.aba_single_world": (lambda: pin.aba(model_fd, data_fd, q0, v0, t0,
                                                   pin.Convention.WORLD), 1),
        "ours.id_single": (lambda: D.inverse_dynamics(robot, p0, d0, dd0), 1),
        "ours.fd_public": (lambda: D.forward_dynamics(robot, p0, d0, g0), 1),
        "ours.fd_fast": (lambda: fast.forward(p0, d0, g0), 1),
        "ours.fd_state": (lambda: fast.forward_state(x0, g0), 1),
        "dense.fd_single": (lambda: D.dense_forward_dynamics(robot, p0, d0, g0), 1),
        # one step of B rollouts
        "floor.aba_batch_loop": (aba_batch_loop, B),
        "floor.aba_batch_parallel": (lambda: pin.abaInParallel(1, pool_fd, thbT, dthbT, taubT),
                                     B),
        "ours.rollouts": (lambda: ro.step(gb, 1e-6), B),
    }
    times = measure(ops, repeats=repeats, min_time=min_time)
    ratios: dict[str, dict[str, Any]] = {}
    for name, (num, den, bound, kind) in TARGETS.items():
        if name == "dense_fd/fd_traj":
            bound = DENSE_AT_48 if n >= 48 else (5.0 if n >= 7 else None)
            kind = "min" if bound is not None else None
        value = _ratio(times, num, den)
        extra: dict[str, Any] = {}
        if bound is not None and pairs > 0:
            pr = paired_ratio(ops[num], ops[den], pairs=pairs, min_time=min_time / 2)
            extra = {"value_interleaved": value, "q25": pr["q25"], "q75": pr["q75"],
                     "pairs": pairs}
            value = pr["value"]
        met = None if bound is None else (value <= bound if kind == "max" else value >= bound)
        ratios[name] = {"value": value, "target": bound, "kind": kind, "met": met,
                        "num": num, "den": den, **extra}
    return {"name": robot.name, "n": n, "m": m, "T": T, "batch": B,
            "times_us": {k: float(statistics.median(v)) * 1e6 for k, v in times.items()},
            "ratios": ratios}


# ---------------------------------------------------------------------- MuJoCo model
_AXES = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}


def _joint_axis(joint: Any) -> tuple[str, tuple[float, float, float]]:
    """(MJCF joint type, axis) of a 1-DOF Pinocchio joint model."""
    sn = joint.shortname()
    for prefix, kind in (("JointModelR", "hinge"), ("JointModelP", "slide")):
        if sn.startswith(prefix) and sn[-1] in _AXES and len(sn) == len(prefix) + 1:
            return kind, _AXES[sn[-1]]
    if sn in ("JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"):
        ax = tuple(float(a) for a in joint.extract().axis)
        return ("hinge" if "Revolute" in sn else "slide"), ax
    raise ValueError(f"joint type {sn} has no MJCF equivalent in this builder")


def _fmt(x: Sequence[float]) -> str:
    return " ".join(f"{float(v):.17g}" for v in x)


def diagonal_coupling(robot: PFVARobot) -> PFVARobot:
    """The robot with I_vf = 0: each input keeps its diagonal Π_M entry as its rotor inertia.

    MuJoCo's armature is per degree of freedom (diagonal), so the gear-train cross term
    I_vf of Π_M cannot be given to it directly; the compared PFVA model drops it too.
    Requires an all-PFVA transmission.
    """
    tr = robot.transmission
    if tr.p != tr.n:
        raise ValueError("diagonal_coupling needs an all-PFVA robot")
    specs = {}
    for i, j in enumerate(tr.joint_names):
        s = tr.specs[j]
        k = tr.n + i
        specs[j] = PFVA(rsf=s.rsf, allow_low_rsf=s.allow_low_rsf,
                        va=InputSpec(inertia=float(tr.Pi[i, i]),
                                     backend_ratio=s.va.backend_ratio),
                        fa=InputSpec(inertia=float(tr.Pi[k, k]),
                                     backend_ratio=s.fa.backend_ratio))
    return robot.with_transmission(
        Transmission(tr.joint_names, specs, dict(zip(tr.joint_names, tr.offset))))


def mujoco_mjcf(robot: PFVARobot, *, timestep: float = 1e-3, solref: Sequence[float] | None
                = None, solimp: Sequence[float] | None = None,
                integrator: str = "Euler") -> str:
    """MJCF of a lossless, frictionless all-PFVA robot with I_vf = 0.

    The link tree, joint placements and inertias come from the Pinocchio model (bodies in
    Pinocchio joint frames). Per input x a rotor body on the world with a hinge ``x`` whose
    armature is Π_M[x, x]; per joint a fixed tendon g_v φ_v + g_f φ_f − θ held at zero by a
    tendon equality. qpos order: the n link joints, then the n VA rotors, then the n FA
    rotors, i.e. [θ; φ].

    Parameters
    ----------
    robot : PFVARobot
        All-PFVA, Π_M diagonal (see :func:`diagonal_coupling`), zero joint offsets.
    timestep : float
        [s].
    solref, solimp : optional
        Equality-constraint solver parameters; MuJoCo's defaults when ``None``.
    integrator : str
        MuJoCo integrator name.
    """
    tr, model = robot.transmission, robot.model
    if tr.p != tr.n:
        raise ValueError("mujoco_mjcf needs an all-PFVA robot")
    off = np.abs(tr.Pi - np.diag(np.diag(tr.Pi))).max()
    if off > 0:
        raise ValueError("Pi_M has off-diagonal terms (I_vf) MuJoCo's armature cannot hold; "
                         "use diagonal_coupling(robot) first")
    if np.any(tr.offset):
        raise ValueError("mujoco_mjcf needs zero joint offsets")
    g = np.asarray(model.gravity.linear)
    root = ET.Element("mujoco", model=f"{robot.name}_pfva")
    # balanceinertia lifts principal inertias that violate A + B ≥ C (e.g. planar-arm URDFs
    # that only give I_zz); it leaves the inertia about the dominant axis unchanged.
    ET.SubElement(root, "compiler", angle="radian", inertiafromgeom="false", autolimits="true",
                  balanceinertia="true")
    ET.SubElement(root, "option", timestep=f"{timestep:g}", gravity=_fmt(g),
                  integrator=integrator)
    world = ET.SubElement(root, "worldbody")
    bodies = {0: world}
    for i in range(1, model.njoints):
        M = model.jointPlacements[i]
        quat = pin.Quaternion(M.rotation)
        b = ET.SubElement(bodies[model.parents[i]], "body", name=f"link_{model.names[i]}",
                          pos=_fmt(M.translation),
                          quat=_fmt([quat.w, quat.x, quat.y, quat.z]))
        kind, axis = _joint_axis(model.joints[i])
        ET.SubElement(b, "joint", name=model.names[i], type=kind, axis=_fmt(axis),
                      armature=f"{float(model.armature[model.joints[i].idx_v]):.17g}")
        Y = model.inertias[i]
        mass = max(float(Y.mass), 1e-9)
        # MuJoCo needs strictly positive principal inertias: lift zero ones (thin rods,
        # point masses) to 1e-9 of the largest (≥ 1e-12 kg·m²), negligible for the dynamics.
        w, V = np.linalg.eigh(np.asarray(Y.inertia))
        w = np.maximum(w, max(1e-9 * float(w.max()), 1e-12))
        I = (V * w) @ V.T
        ET.SubElement(b, "inertial", pos=_fmt(Y.lever), mass=f"{mass:.17g}",
                      fullinertia=_fmt([I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2],
                                        I[1, 2]]))
        bodies[i] = b
    names = tr.input_names
    for x, nm in enumerate(names):
        rb = ET.SubElement(world, "body", name=f"rotor_{nm}")
        ET.SubElement(rb, "joint", name=nm, type="hinge", axis="0 0 1",
                      armature=f"{float(tr.Pi[x, x]):.17g}")
        # MuJoCo needs a positive body mass; 1e-12 kg·m² about the axis is negligible next
        # to the armature (≥ 1e-5 kg·m² here).
        ET.SubElement(rb, "inertial", pos="0 0 0", mass="1e-9", diaginertia="1e-12 1e-12 1e-12")
    tendon = ET.SubElement(root, "tendon")
    equality = ET.SubElement(root, "equality")
    eq_kw: dict[str, str] = {}
    if solref is not None:
        eq_kw["solref"] = _fmt(solref)
    if solimp is not None:
        eq_kw["solimp"] = _fmt(solimp)
    for i, j in enumerate(tr.joint_names):
        k = tr.n + i
        t = ET.SubElement(tendon, "fixed", name=f"pfva_{j}")
        ET.SubElement(t, "joint", joint=names[i], coef=f"{tr.g[i]:.17g}")
        ET.SubElement(t, "joint", joint=names[k], coef=f"{tr.g[k]:.17g}")
        ET.SubElement(t, "joint", joint=j, coef="-1")
        ET.SubElement(equality, "tendon", name=f"eq_{j}", tendon1=f"pfva_{j}", **eq_kw)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")


def _our_step(fast: D.FastDynamics, phi: np.ndarray, dphi: np.ndarray, gamma: np.ndarray,
              dt: float) -> None:
    """One semi-implicit Euler step of our exact model, in place."""
    ddphi = fast.forward(phi, dphi, gamma)
    dphi += ddphi * dt
    phi += dphi * dt


def mujoco_comparison(robot: PFVARobot, *, seconds: float = 10.0, timestep: float = 1e-3,
                      samples: int = 20, repeats: int = 7, min_time: float = 0.02,
                      seed: int = 0, sim_seconds: float = 2.0, pairs: int = 15
                      ) -> dict[str, Any]:
    """MuJoCo against our exact model on the same PFVA robot (I_vf = 0 in both).

    Returns
    -------
    dict with step times and their ratio, acceleration agreement (relative error of the
    input accelerations at random consistent states, MuJoCo defaults and a stiff equality
    setting) and the constraint drift max |θ − Gφ| over a passive ``seconds`` rollout from
    rest (gravity on, zero input torques); our drift is zero by construction (θ is not a
    state, θ = Gφ). Also ``Simulation.run`` (euler, rk4; without and with a PID) per step
    over ``sim_seconds``, timed interleaved with ``mj_step`` (:data:`SIM_TARGETS`).
    """
    import mujoco

    rd = diagonal_coupling(robot)
    tr, n, m = rd.transmission, rd.n, rd.m
    fast = D.fast_dynamics(rd)
    rng = np.random.default_rng(seed)
    s = _states(rd, samples, rng)
    settings = {"default": {}, "stiff": {"solref": (2 * timestep, 1.0),
                                         "solimp": (0.9999, 0.9999, 0.001, 0.5, 2)}}
    out: dict[str, Any] = {"robot": robot.name, "n": n, "timestep": timestep,
                           "seconds": seconds, "mujoco_version": mujoco.__version__,
                           "note": "I_vf = 0 in both models (MuJoCo armature is diagonal)",
                           "settings": {}}
    ours_fd = D.forward_dynamics(rd, s["phi"], s["dphi"], s["gamma"])
    for label, kw in settings.items():
        mm = mujoco.MjModel.from_xml_string(mujoco_mjcf(rd, timestep=timestep, **kw))
        md = mujoco.MjData(mm)
        errs = []
        for k in range(samples):
            md.qpos[:] = np.concatenate([s["phi"][k] @ tr.G.T, s["phi"][k]])
            md.qvel[:] = np.concatenate([s["dphi"][k] @ tr.G.T, s["dphi"][k]])
            md.qfrc_applied[:] = np.concatenate([np.zeros(n), s["gamma"][k]])
            mujoco.mj_forward(mm, md)
            ref = ours_fd[k]
            errs.append(float(np.linalg.norm(md.qacc[n:] - ref) / np.linalg.norm(ref)))
        # passive rollout from rest at a non-singular pose, gravity on
        p0 = s["phi"][0].copy()
        mujoco.mj_resetData(mm, md)
        md.qpos[:] = np.concatenate([p0 @ tr.G.T, p0])
        steps = int(round(seconds / timestep))
        drift = 0.0
        for _ in range(steps):
            mujoco.mj_step(mm, md)
            drift = max(drift, float(np.abs(md.qpos[:n] - tr.G @ md.qpos[n:]).max()))
        phi_mj = md.qpos[n:].copy()
        ph, dph, z = p0.copy(), np.zeros(m), np.zeros(m)
        for _ in range(steps):
            _our_step(fast, ph, dph, z, timestep)
        ours_drift = float(np.abs((ph @ tr.G.T) - tr.G @ ph).max())   # identically 0
        out["settings"][label] = {
            "solref": list(kw.get("solref", (0.02, 1.0))),
            "solimp": list(kw.get("solimp", (0.9, 0.95, 0.001, 0.5, 2))),
            "acc_rel_err_median": float(np.median(errs)),
            "acc_rel_err_max": float(np.max(errs)),
            "drift_max_rad": drift,
            "ours_drift_rad": ours_drift,
            "final_input_angle_diff_rad": float(np.abs(phi_mj - ph).max()),
        }
    # step timing: MuJoCo defaults vs our semi-implicit Euler step and vs Simulation.run
    mm = mujoco.MjModel.from_xml_string(mujoco_mjcf(rd, timestep=timestep))
    md = mujoco.MjData(mm)
    p0 = s["phi"][0]
    md.qpos[:] = np.concatenate([p0 @ tr.G.T, p0])
    ph, dph, gam = p0.copy(), np.zeros(m), np.zeros(m)
    runs = _simulation_ops(rd, p0, timestep, sim_seconds)
    step_ops = {"mujoco.step": (lambda: mujoco.mj_step(mm, md), 1),
                "ours.step": (lambda: _our_step(fast, ph, dph, gam, timestep), 1), **runs}
    times = measure(step_ops, repeats=repeats, min_time=min_time)
    out["times_us"] = {k: float(statistics.median(v)) * 1e6 for k, v in times.items()}
    out["times_us_min"] = {k: float(min(v)) * 1e6 for k, v in times.items()}
    out["sim_seconds"] = sim_seconds
    out["ratios"] = {}
    for name, (num, den, bound) in SIM_TARGETS.items():
        value = _ratio(times, num, den)
        extra: dict[str, Any] = {}
        if pairs > 0:
            pr = paired_ratio(step_ops[num], step_ops[den], pairs=pairs, min_time=min_time / 2)
            extra = {"value_interleaved": value, "q25": pr["q25"], "q75": pr["q75"],
                     "pairs": pairs}
            value = pr["value"]
        out["ratios"][name] = {"value": value, "target": bound, "kind": "max",
                               "met": value <= bound, "num": num, "den": den, **extra}
    out["ratios_of_minima"] = {name: min(times[num]) / min(times[den])
                               for name, (num, den, _) in SIM_TARGETS.items()}
    return out


# name → (numerator, denominator, bound): Simulation.run per step against MuJoCo's mj_step
SIM_TARGETS = {
    "step/mujoco_step": ("ours.step", "mujoco.step", 1.0),
    "sim_euler/mujoco_step": ("sim.euler", "mujoco.step", 1.0),
    "sim_euler_pid/mujoco_step": ("sim.euler_pid", "mujoco.step", 1.0),
    "sim_rk4/sim_euler": ("sim.rk4", "sim.euler", 4.5),
    "sim_rk4_pid/sim_euler_pid": ("sim.rk4_pid", "sim.euler_pid", 4.5),
}


def _simulation_ops(robot: PFVARobot, phi0: np.ndarray, dt: float, seconds: float
                    ) -> dict[str, tuple[Callable[[], Any], int]]:
    """``Simulation.run`` of ``seconds`` at step ``dt`` from rest at ``phi0`` (gravity on),
    euler and rk4, without controller and with a PID on every VA (position, with integral,
    a 20 rad/s loop on the inertia each VA sees) tracking a sinusoid about the start; per
    step (the whole run, Result included)."""
    from ..simulate import PID, Simulation

    tr = robot.transmission
    names = [f"{j}.va" for j in robot.joint_names]
    refs = [(lambda t, k=k: (phi0[k] + 0.05 * np.sin(2 * t), 0.1 * np.cos(2 * t),
                             -0.2 * np.sin(2 * t))) for k in range(tr.n)]
    # gains from the inertia each VA sees: a 20 rad/s loop, damping ratio 0.7
    inertia = np.diag(D.reflected_inertia(robot, phi0))[: tr.n]
    wc = 20.0
    pid = PID(names, refs, kp=inertia * wc**2, ki=inertia * wc**3 / 10, kd=1.4 * inertia * wc)
    free, ctrl = Simulation(robot), Simulation(robot, pid)
    steps = int(round(seconds / dt))

    def op(sim: Any, integrator: str) -> tuple[Callable[[], Any], int]:
        return (lambda: sim.run(seconds, phi0=phi0, integrator=integrator, dt=dt), steps)

    return {"sim.euler": op(free, "euler"), "sim.euler_pid": op(ctrl, "euler"),
            "sim.rk4": op(free, "rk4"), "sim.rk4_pid": op(ctrl, "rk4")}


# ---------------------------------------------------------------------- plot and report
PLOT_OPS = ("floor.rnea_loop", "floor.aba_loop", "ours.id_total", "ours.id_partitioned",
            "ours.fd_traj", "ours.rollouts", "ours.fd_fast", "dense.fd")


def _slope(ns: Sequence[int], ts: Sequence[float]) -> float:
    return float(np.polyfit(np.log(ns), np.log(ts), 1)[0])


def scaling(results: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Log-log slopes of per-sample time against n, over all robots and over n ≥ 12."""
    rs = sorted(results.values(), key=lambda r: r["n"])
    out: dict[str, Any] = {"n": [r["n"] for r in rs], "slope_all": {}, "slope_n_ge_12": {}}
    for op in PLOT_OPS:
        ns = [r["n"] for r in rs]
        ts = [r["times_us"][op] for r in rs]
        if len(set(ns)) >= 2:
            out["slope_all"][op] = _slope(ns, ts)
        big = [(a, b) for a, b in zip(ns, ts) if a >= 12]
        if len({a for a, _ in big}) >= 2:
            out["slope_n_ge_12"][op] = _slope(*zip(*big))
    return out


def plot_scaling(results: dict[str, dict[str, Any]], path: Path) -> None:
    """Log-log plot of per-sample (per-call) time against n, written to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rs = sorted(results.values(), key=lambda r: r["n"])
    ns = np.array([r["n"] for r in rs], dtype=float)
    fig, ax = plt.subplots(figsize=(7, 5))
    for op in PLOT_OPS:
        ts = [r["times_us"][op] for r in rs]
        ls = "--" if op.startswith("floor") else (":" if op.startswith("dense") else "-")
        ax.loglog(ns, ts, ls, marker="o", label=op)
    if len(ns):
        ref = rs[-1]["times_us"]["ours.fd_traj"]
        ax.loglog(ns, ref * ns / ns[-1], color="0.6", lw=0.8, label="∝ n")
        ax.loglog(ns, ref * (ns / ns[-1]) ** 2, color="0.8", lw=0.8, label="∝ n²")
    ax.set_xlabel("joints n")
    ax.set_ylabel("time per sample / call [µs]")
    ax.set_title("pfva-dyn vs bare Pinocchio and the dense 2n×2n reference")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=120, format="png"))
    plt.close(fig)


def _machine() -> dict[str, Any]:
    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import numpy
    versions = {"python": sys.version.split()[0], "numpy": numpy.__version__,
                "pinocchio": pin.__version__}
    try:
        import mujoco

        versions["mujoco"] = mujoco.__version__
    except ImportError:
        versions["mujoco"] = None
    return {"cpu": cpu, "cpus": os.cpu_count(), "platform": platform.platform(),
            "versions": versions,
            "env": {k: os.environ.get(k) for k in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE",
                                                   "OMP_NUM_THREADS")}}


def _print_summary(res: dict[str, Any]) -> None:
    rows = []
    for name, r in res["robots"].items():
        for k, v in r["ratios"].items():
            rows.append((name, k, v))
    for name, r in res.get("mujoco", {}).items():
        for k, v in r["ratios"].items():
            rows.append((name, k, v))
    for name, k, v in rows:
        tgt = "" if v["target"] is None else (("≤ " if v["kind"] == "max" else "≥ ")
                                              + f"{v['target']:g}")
        met = "" if v["met"] is None else ("met" if v["met"] else "MISSED")
        print(f"{name:>10s}  {k:30s} {v['value']:8.3f}  {tgt:7s} {met}")
    for name, r in res.get("mujoco", {}).items():
        for label, st in r["settings"].items():
            print(f"{name:>10s}  mujoco[{label}] acc rel err median {st['acc_rel_err_median']:.2e}"
                  f" max {st['acc_rel_err_max']:.2e}, drift {st['drift_max_rad']:.2e} rad "
                  f"(ours {st['ours_drift_rad']:.1e})")


# ---------------------------------------------------------------------- CLI
def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the benchmark options to ``parser`` (``pfva bench`` and ``benchmarks/run.py``)."""
    parser.add_argument("--quick", action="store_true",
                        help="small sizes and few repeats (< 60 s); what CI smoke-runs")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/out"),
                        help="folder for results.json and scaling.png")
    parser.add_argument("--robots", nargs="+", default=None,
                        help=f"robots (default {' '.join(ROBOTS)}; quick: "
                             f"{' '.join(QUICK_ROBOTS)})")
    parser.add_argument("--T", type=int, default=None, help="trajectory samples (200; quick 20)")
    parser.add_argument("--batch", type=int, default=None, help="rollouts per batch (64; "
                                                                "quick 16)")
    parser.add_argument("--repeats", type=int, default=None, help="interleaved rounds (9; "
                                                                  "quick 3)")
    parser.add_argument("--pairs", type=int, default=None,
                        help="back-to-back pairs per ratio with a target (15; quick 3; 0: "
                             "only the interleaved figure)")
    parser.add_argument("--min-time", type=float, default=None,
                        help="minimum duration of one timing [s] (0.05; quick 0.005)")
    parser.add_argument("--mujoco-robot", default="panda",
                        help="robot for the MuJoCo comparison ('none' to skip)")
    parser.add_argument("--mujoco-seconds", type=float, default=10.0,
                        help="length of the MuJoCo drift rollout [s]")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-plot", action="store_true", help="skip scaling.png")


def run(args: argparse.Namespace) -> int:
    """Run the benchmarks; write ``results.json`` (and ``scaling.png``) into ``args.out``.

    Returns
    -------
    0 (targets are reported, never asserted).
    """
    quick = bool(args.quick)

    def given(opt: str, value: Any, default: Any, check: Callable[..., Any], **kw: Any) -> Any:
        return default if value is None else check("", opt, value, **kw)

    robots = args.robots or list(QUICK_ROBOTS if quick else ROBOTS)
    T = given("--T", args.T, 20 if quick else 200, count, minimum=2)
    batch = given("--batch", args.batch, 16 if quick else 64, count)
    repeats = given("--repeats", args.repeats, 3 if quick else 9, count)
    min_time = given("--min-time", args.min_time, 0.005 if quick else 0.05, real,
                     positive=True)
    pairs = given("--pairs", args.pairs, 3 if quick else 15, count, minimum=0)
    real("", "--mujoco-seconds", args.mujoco_seconds, positive=True)
    check_writable(args.out, what="--out", directory=True)   # before any work
    made = {name: make_robot(name, seed=args.seed) for name in robots}   # unknown: refused now
    mj = args.mujoco_robot
    mj_robot = make_robot(mj, seed=args.seed) if mj and mj != "none" else None
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    res: dict[str, Any] = {
        "meta": {"date": datetime.datetime.now(datetime.timezone.utc).isoformat(
            timespec="seconds"), "quick": quick, "T": T, "batch": batch, "repeats": repeats,
            "min_time_s": min_time, "pairs": pairs, "seed": args.seed, "machine": _machine(),
            "method": "interleaved repeats (times_us: medians); a ratio with a target = "
                      "median over back-to-back pairs of its two ops (value_interleaved: "
                      "median of per-repeat ratios of the interleaved run); times per "
                      "trajectory sample, per call or per rollout"},
        "robots": {}, "mujoco": {}}
    for name, robot in made.items():
        r = benchmark_robot(robot, T=T, batch=batch, repeats=repeats, min_time=min_time,
                            seed=args.seed, pairs=pairs)
        res["robots"][name] = r
        print(f"[bench] {name} (n={r['n']}) done at {time.perf_counter() - t_start:.1f} s",
              flush=True)
    if mj_robot is not None:
        try:
            import mujoco  # noqa: F401
        except ImportError:
            print("[bench] mujoco not installed (pip install pfva-dyn[bench]); skipped")
        else:
            res["mujoco"][mj] = mujoco_comparison(
                mj_robot,
                seconds=args.mujoco_seconds if not quick else min(args.mujoco_seconds, 2.0),
                repeats=repeats, min_time=min_time, seed=args.seed,
                sim_seconds=0.3 if quick else 2.0, pairs=pairs)
            print(f"[bench] mujoco ({mj}) done at {time.perf_counter() - t_start:.1f} s",
                  flush=True)
    res["scaling"] = scaling(res["robots"])
    res["meta"]["wall_s"] = time.perf_counter() - t_start
    atomic_write(out / "results.json", json.dumps(res, indent=1))
    if not args.no_plot:
        plot_scaling(res["robots"], out / "scaling.png")
    _print_summary(res)
    print(f"[bench] wrote {out / 'results.json'} in {res['meta']['wall_s']:.1f} s")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m pfva_dyn.bench`` / ``benchmarks/run.py``."""
    p = argparse.ArgumentParser(prog="pfva bench", description=__doc__.split("\n\n")[0])
    add_arguments(p)
    return run(p.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
