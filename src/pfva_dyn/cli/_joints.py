"""``pfva diagnose``: which joints a run actuates, logs kinematically or leaves locked."""

from __future__ import annotations

from typing import Any


def _has_torque(meas: Any, j: str) -> bool:
    return meas.has(f"{j}.tau") or (meas.has(f"{j}.va.tau") and meas.has(f"{j}.fa.tau"))


def _angle(meas: Any, j: str) -> Any:
    if meas.has(f"{j}.q"):
        return meas.channel(f"{j}.q")
    return None


def _joint_of(column: str) -> str | None:
    """The joint a ``J.q`` / ``J.va.tau`` ... column belongs to (None for other columns)."""
    parts = column.split(".")
    if len(parts) < 2 or parts[-1] not in ("q", "dq", "ddq", "tau"):
        return None
    if len(parts) >= 3 and parts[-2] in ("va", "fa"):
        return ".".join(parts[:-2])
    return ".".join(parts[:-1])


def _is_joint_column(column: str) -> bool:
    """A joint's column (``J.q``, ``J.va.tau`` ...): the only ones the diagnosis reads."""
    return _joint_of(column) is not None


def _has_angle(meas: Any, j: str) -> bool:
    return meas.has(f"{j}.q") or (meas.has(f"{j}.va.q") and meas.has(f"{j}.fa.q"))


def classify_joints(joints: list[tuple[str, str, int, int]], meas: Any,
                    locks: dict[str, float | None]) -> dict[str, Any]:
    """Which joints are actuated, kinematic or locked, from the run's columns.

    Parameters
    ----------
    joints : list of (name, kind, nq, nv)
        :func:`pfva_dyn.model.urdf_joints`.
    meas : Measurement
    locks : dict joint → value or None
        ``--lock`` requests.

    Returns
    -------
    dict
        ``locked`` {joint: value or None (neutral)}, ``lock_reason`` {joint: str},
        ``kinematic`` [joint], ``actuated`` [joint].
    """
    import numpy as np

    names = [j[0] for j in joints]
    bad = [j for j in locks if j not in names]
    if bad:
        raise KeyError(f"--lock names joint(s) {bad} that the robot does not have; its joints "
                       f"are {names}")
    locked: dict[str, float | None] = {}
    reason: dict[str, str] = {}
    kin, act = [], []
    for name, kind, nq, nv in joints:
        q = _angle(meas, name)
        one_dof = nq == 1 and nv == 1
        if name in locks or not one_dof or not _has_angle(meas, name):
            v = locks.get(name)
            if v is not None:
                locked[name], reason[name] = v, "given"
            elif q is not None:
                locked[name], reason[name] = float(np.median(q)), "median of the run"
            else:
                locked[name], reason[name] = None, "neutral"
            if not one_dof and name not in locks:
                reason[name] += f"; {kind} joints are not modelled"
            elif _has_torque(meas, name) and name not in locks:
                reason[name] += "; its torque is logged but no angle: check the column map"
            continue
        (act if _has_torque(meas, name) else kin).append(name)
    return {"locked": locked, "lock_reason": reason, "kinematic": kin, "actuated": act}


def _lock_line(cls: dict[str, Any]) -> str:
    groups: dict[str, list[str]] = {}
    for j, v in cls["locked"].items():
        r = cls["lock_reason"][j]
        label = j if v is None else f"{j}={v:.4g}"
        groups.setdefault(r, []).append(label)
    parts = []
    for r, js in groups.items():
        shown = ", ".join(js[:12]) + (f" and {len(js) - 12} more" if len(js) > 12 else "")
        parts.append(f"{shown} ({r})")
    more = " (all in the JSON report under setup.locked)" if len(cls["locked"]) > 12 else ""
    return (f"locked {len(cls['locked'])} joint(s) without data or on request{more}: "
            + "; ".join(parts))
