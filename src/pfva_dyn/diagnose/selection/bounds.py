"""Physics enforced in the fit: the bounds of each candidate kind's parameters.

Every fit of the :class:`~.identify.Identifier` (:meth:`~.gram.GramSolver._solve`) is a
least squares under the physical bounds of its groups, solved by an active set: the
unconstrained fit first; every parameter beyond its bound is then held at it and the others
refitted, until none is beyond (the bounds are all at zero in the candidates'
parametrisation, so a parameter held at its bound is a column left out). What each kind must
satisfy, and what is held at zero when it does not (:func:`violations`):

=============== ================================================ ============================
kind            bound                                            held at zero
=============== ================================================ ============================
viscous,        every friction level and viscous coefficient ≥ 0 that parameter
coulomb,
stribeck
efficiency      η_forward ≤ 1 (1/η_f − 1 ≥ 0), η_backdrive ≤ 1   that parameter
coupled_viscous diagonal ≥ 0; symmetric part positive            a negative diagonal entry;
                semi-definite (dissipative, to                   else the couplings
                :data:`PSD_TOLERANCE`)
input_inertia   the input's inertia (the model's + the change)   the change
                ≥ 0
torque_gain     the gain of the reading within [0.5, 2] (a       the gain's change (gain 1)
                calibration or torque constant, not a factor
                of several)
payload         mass > 0; centre of mass within the link's       the whole group (no payload)
                reach (:func:`link_reach`); with its inertia
                ([full]): inertia about the centre of mass
                positive definite
=============== ================================================ ============================

A candidate whose fit holds all its parameters at zero fits only unphysically: the ranking
reports it so (``physical`` False, ``unphysical`` the reason) and the ladder does not add it.
The link-level kinds (inertial) are made consistent on export (:mod:`~.library.export`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ...model.effects.model_level import GAIN_RANGE  # the gains a torque reading may have

#: Margin [m] added to the farthest origin of a link's child joints and frames for the reach
#: of a payload's centre of mass: a tool and what it holds hang beyond the last frame.
REACH_MARGIN = 0.3


#: A coupling's symmetric part counts as positive semi-definite down to this fraction of its
#: largest eigenvalue below zero: a coupling through one shaft (rank one, its small eigenvalue
#: zero) fits with a small eigenvalue of either sign; the export projects it onto the
#: dissipative ones (:meth:`~.library.Candidate.to_effects`, said in its notes).
PSD_TOLERANCE = 0.05


def link_reach(model: Any, frame: str) -> float:
    """The reach [m] of a payload's centre of mass at ``frame`` (a Pinocchio model's frame):
    the largest distance from the frame's origin to the origin of its link's joint, of the
    joints whose parent it is and of the frames on it, plus :data:`REACH_MARGIN`."""
    from ...model.robot import frame_index

    fr = model.frames[frame_index(model, frame)]   # (a link's, where a joint shares its name)
    j = int(fr.parentJoint)
    pts = [np.zeros(3)]
    pts += [np.asarray(model.jointPlacements[k].translation)
            for k in range(1, model.njoints) if int(model.parents[k]) == j]
    pts += [np.asarray(f.placement.translation) for f in model.frames if int(f.parentJoint) == j]
    p0 = np.asarray(fr.placement.translation)
    return float(max(np.linalg.norm(p - p0) for p in pts)) + REACH_MARGIN


def _payload(c: Any, th: np.ndarray, reach: float) -> str | None:
    """Why a payload candidate's parameters ``th`` are not a payload (None: they are)."""
    full = c.extra.get("full")
    p = np.zeros(10)
    if full:
        p[np.asarray(c.extra["sel"], int)] = th
    else:
        p[:4] = th
    m = float(p[0])
    if full and 0 not in list(np.asarray(c.extra["sel"], int)):
        return None   # (its mass not identifiable alone)
    if not m > 0:
        return f"mass {m:.3g} kg ≤ 0"
    com = p[1:4] / m
    if np.linalg.norm(com) > reach:
        return (f"centre of mass {np.linalg.norm(com):.3g} m from the frame, beyond the "
                f"link's reach of {reach:.3g} m")
    if full and th.size == 10:
        Ixx, Ixy, Iyy, Ixz, Iyz, Izz = p[4:]
        Ic = np.array([[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]]) - m * (
            float(com @ com) * np.eye(3) - np.outer(com, com))
        w = float(np.linalg.eigvalsh(Ic).min())
        if not w > 0:
            return f"inertia about the centre of mass not positive definite (eigenvalue {w:.3g})"
    return None


def violations(c: Any, theta: np.ndarray, reach: float = np.inf) -> tuple[np.ndarray, list[str]]:
    """The parameters of candidate ``c`` to hold at zero for its fit ``theta`` (width,) to
    be physical, and why (see the module); ``reach`` [m]: a payload's (:func:`link_reach`).

    Returns
    -------
    fix : (width,) bool array
    why : list of str
        ``"<key>: <parameter> <value> < 0"`` and the like.
    """
    th = np.asarray(theta, float)
    fix = np.zeros(th.size, bool)
    why: list[str] = []
    names = list(c.param_names)
    k = c.kind

    def below(i: int) -> None:
        if th[i] < 0:
            fix[i] = True
            why.append(f"{c.key}: {names[i]} {th[i]:.3g} < 0")

    if k in ("viscous", "coulomb", "stribeck"):
        for i in range(th.size):
            below(i)
    elif k == "efficiency" and th.size == 2:
        if th[0] < 0:
            fix[0] = True
            why.append(f"{c.key}: forward efficiency {1.0 / (1.0 + th[0]):.4g} > 1")
        if th[1] > 0:
            fix[1] = True
            why.append(f"{c.key}: backdrive efficiency {1.0 + th[1]:.4g} > 1")
    elif k == "coupled_viscous":
        diag, offd = ((0, 2), (1,)) if th.size == 3 else ((0, 3), (1, 2))
        for i in diag:
            below(i)
        if not fix.any():
            B = (np.array([[th[0], th[1]], [th[1], th[2]]]) if th.size == 3
                 else np.array([[th[0], th[1]], [th[2], th[3]]]))
            ws = np.linalg.eigvalsh(0.5 * (B + B.T))
            w = float(ws.min())
            if w < -PSD_TOLERANCE * float(np.abs(ws).max()):
                fix[list(offd)] = True
                why.append(f"{c.key}: not dissipative (symmetric part's eigenvalue {w:.3g})")
    elif k == "torque_gain" and th.size:
        if not GAIN_RANGE[0] <= 1.0 + th[0] <= GAIN_RANGE[1]:
            fix[0] = True
            why.append(f"{c.key}: gain {1.0 + th[0]:.4g} outside [{GAIN_RANGE[0]:g}, "
                       f"{GAIN_RANGE[1]:g}]")
    elif k == "input_inertia" and th.size:
        nom = float(c.extra.get("nominal", 0.0))
        if nom + th[0] < 0:
            fix[0] = True
            why.append(f"{c.key}: inertia {nom + th[0]:.3g} kg·m² < 0")
    elif k == "payload" and th.size:
        bad = _payload(c, th, reach)
        if bad is not None:
            fix[:] = True
            why.append(f"{c.key}: {bad}")
    return fix, why


def within_bounds(cands: Any, keys: Any, theta: np.ndarray, reach: Any, plan: dict) -> bool:
    """Is the fit ``theta`` of the candidates ``keys`` (of ``cands``) within every bound
    (:func:`violations` holds nothing)? The friction kinds' bound, every parameter ≥ 0, is
    read on all their parameters at once; ``reach(c)``: a payload's; ``plan``: a dict
    where the positions of the keys' parameters are kept (while their layout is)."""
    got = plan.get(("signs", tuple(keys)))
    if got is None:
        signs, other, off = [], [], 0
        for key in keys:
            c = cands[key]
            if bounded(c) and c.kind in ("viscous", "coulomb", "stribeck"):
                signs.append(np.arange(off, off + c.width))
            elif bounded(c):
                other.append((key, off, c.width))
            off += c.width
        got = plan[("signs", tuple(keys))] = (
            np.concatenate(signs) if signs else np.zeros(0, int), other)
    signs, other = got
    return not np.any(theta[signs] < 0) and not any(
        violations(cands[k], theta[o : o + w], reach(cands[k]))[0].any() for k, o, w in other)


def bounded(c: Any) -> bool:
    """Has candidate ``c``'s kind bounds (:func:`violations` can hold its parameters)?"""
    return c.kind in ("viscous", "coulomb", "stribeck", "efficiency", "coupled_viscous",
                      "payload", "input_inertia", "torque_gain") and not c.structural


def tolerated(c: Any, theta: np.ndarray, sd: np.ndarray) -> bool:
    """The check of an unconstrained fit (:attr:`~.gram.GramSolver._bounded` False, the
    reference the suite's recorded numbers were made with): friction ≥ 0, 0 < η ≤ 1, a
    dissipative coupling, each up to the smaller of 3 stds and 5 % of the group's largest
    parameter; the other kinds pass."""
    th = np.asarray(theta, float)
    scale = float(np.abs(th).max()) if th.size else 0.0
    tol = np.minimum(3.0 * np.where(np.isfinite(sd), sd, 0.0), 0.05 * scale) + 1e-12
    if c.kind in ("viscous", "coulomb", "stribeck"):
        return bool(np.all(th > -tol))
    if c.kind == "efficiency":  # 1/η_f − 1 ≥ 0, η_b − 1 ≤ 0
        return bool(th[0] > -tol[0] and th[1] < tol[1])
    if c.kind == "coupled_viscous":
        B = (np.array([[th[0], th[1]], [th[2], th[3]]]) if th.size == 4
             else np.array([[th[0], th[1]], [th[1], th[2]]]))
        return bool(np.linalg.eigvalsh(0.5 * (B + B.T)).min() > -float(tol.max()))
    return True
