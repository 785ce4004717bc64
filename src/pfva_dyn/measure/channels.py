"""What a run's columns mean for a robot: the channel names of the format, the columns no
channel reads, the joints logged by halves, and magnitudes no robot produces.

Checks that a reader cannot make alone (it does not know the robot): the diagnosis calls them
once it knows the joints, and names every column it would otherwise drop without a word.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from .format import Measurement, MeasurementError, MissingChannelError
from .habits import habit_notes

__all__ = ["JOINT_QUANTITIES", "channel_joint", "unread_columns", "half_logged",
           "magnitude_notes", "unread_message", "check_run_columns", "warn_doubtful",
           "check_length"]

#: The quantities of a joint channel: ``J.<q>`` (joint side, or a PFVA's output encoder) and
#: ``J.va.<q>`` / ``J.fa.<q>`` (the prime movers); ``J.fa.sensor`` is the in-line sensor.
JOINT_QUANTITIES = ("q", "dq", "ddq", "tau")
_WRENCH = ("fx", "fy", "fz", "mx", "my", "mz")

#: Magnitudes no robot arm's log holds (they are a unit or scale error): angles [rad],
#: velocities [rad/s], torques or forces [N·m or N].
ABSURD = {"q": 1e6, "dq": 1e5, "ddq": 1e8, "tau": 1e6, "sensor": 1e6}
#: A sample further from the channel's median than this many times the channel's 99th
#: percentile distance is an outlier worth naming (a spike, a corrupt sample).
SPIKE_FACTOR = 100.0


def channel_joint(column: str) -> str | None:
    """The joint a channel column belongs to (``"j1"`` for ``j1.q``, ``j1.va.tau``,
    ``j1.fa.sensor``), None for ``t``, ``wrench.*`` and names that are no channel."""
    parts = column.split(".")
    if len(parts) >= 3 and parts[-2] in ("va", "fa") and (
            parts[-1] in JOINT_QUANTITIES or column.endswith(".fa.sensor")):
        return ".".join(parts[:-2])
    if len(parts) >= 2 and parts[-1] in JOINT_QUANTITIES:
        return ".".join(parts[:-1])
    return None


def _is_wrench(column: str) -> bool:
    parts = column.split(".")
    return len(parts) >= 3 and parts[0] == "wrench" and parts[-1] in _WRENCH


def unread_columns(columns: Iterable[str], joints: Iterable[str], *,
                   time: str = "t") -> list[str]:
    """The columns of a run that no channel of a robot with ``joints`` reads: names outside
    the format (``joint1.va.torque``, ``J2_FA_TAU``) and channels of joints the robot does not
    have, in the run's order."""
    known = set(joints)
    out = []
    for c in columns:
        if c == time or _is_wrench(c):
            continue
        j = channel_joint(c)
        if j is None or j not in known:
            out.append(c)
    return out


def unread_message(unread: Sequence[str], where: str, *, robot: bool = True) -> str:
    """One line naming the columns :func:`unread_columns` found (``robot=False``: read
    without a robot, so only names outside the format; the run keeps them)."""
    shown = ", ".join(repr(c) for c in unread[:8]) + (" ..." if len(unread) > 8 else "")
    fate = ("of the robot and are ignored" if robot else
            "of the format (kept in the run, but no stage reads them)")
    return (f"{where}: {len(unread)} column(s) map to no channel {fate}: {shown} (channels "
            f"are t, J.q, J.dq, J.ddq, J.tau, J.va.q ... J.va.tau, "
            "J.fa.q ... J.fa.tau, J.fa.sensor, wrench.F.fx ... wrench.F.mz for the robot's "
            "joints J and frames F; rename them, or map them with a column map)")


def warn_unread_format(columns: Iterable[str], where: str, *, stacklevel: int = 4) -> None:
    """Warn (:func:`unread_message`) of the columns outside the format, read without a robot
    (:func:`~pfva_dyn.measure.read_measurement`: the run keeps them; a command that knows the
    robot names channels of other joints as well)."""
    columns = list(columns)
    unread = unread_columns(columns, {channel_joint(c) for c in columns} - {None})
    if unread:
        warnings.warn(unread_message(unread, where, robot=False), stacklevel=stacklevel)


def half_logged(columns: Iterable[str], pfva_joints: Iterable[str]) -> dict[str, tuple[str, str]]:
    """PFVA joints with one prime mover's torque (or angle) logged and the other's missing:
    joint → (the column present, the column missing). Such a joint cannot be compared and
    would otherwise become kinematic without a word."""
    have = set(columns)
    out = {}
    for j in pfva_joints:
        for k in ("tau", "q"):
            va, fa = f"{j}.va.{k}", f"{j}.fa.{k}"
            if (va in have) != (fa in have):
                out[j] = (va, fa) if va in have else (fa, va)
                break
    return out


def check_run_columns(runs: Sequence[tuple[str, Sequence[str]]], joints: Iterable[str],
                      pfva_joints: Iterable[str]) -> list[str]:
    """Check the columns of runs for a robot: refuse a PFVA joint logged by halves, name
    every column no channel reads.

    Parameters
    ----------
    runs : sequence of (label, columns)
        Each run's label in messages (``"--data run.csv"``) and its column names.
    joints, pfva_joints : iterables of str
        The robot's joints and its PFVA joints.

    Returns
    -------
    list of str
        One warning line per run with unread columns (:func:`unread_message`).

    Raises
    ------
    MissingChannelError
        Naming the run, each half-logged joint, the column present and the one missing
        (and the unread columns, where the missing one may hide).
    """
    joints, pfva = list(joints), list(pfva_joints)
    lines = []
    for label, cols in runs:
        unread = unread_columns(cols, joints)
        half = half_logged(cols, pfva)
        if half:
            raise MissingChannelError(
                f"{label}: " + "; ".join(f"PFVA joint {j} logs {a} but not {b}"
                                         for j, (a, b) in half.items())
                + ": a PFVA's torque (and angle) needs both prime movers; rename the column "
                "that holds it (or map it with a column map), or leave both out to make the "
                "joint kinematic" + (f". {unread_message(unread, 'The run')}" if unread else ""))
        if unread:
            lines.append(unread_message(unread, label))
    return lines


def magnitude_notes(names: Sequence[str], values: Any, where: str, t: Any = None
                    ) -> list[str]:
    """Lines naming channels whose magnitudes no robot produces (a unit or scale error),
    angles or torques constant over the whole run (a dead sensor, a joint that never moves),
    single samples far outside their channel (spikes) and, with ``t``, torques stored
    low-passed or on a coarse grid (:func:`~pfva_dyn.measure.habits.habit_notes`, one line
    each for all such channels), for a warning.

    Parameters
    ----------
    names : sequence of str
        Channel names (columns of ``values``).
    values : (T, len(names)) array or sequence of (T,) arrays
    where : str
        The run, named in every line.
    t : (T,) array, optional
        Time [s]: angles are then checked by the velocity they imply as well, and torques
        (``*.tau``, ``*.fa.sensor``) by their spectrum and values (:func:`~.habits.sensor_habits`).
    """
    notes = []
    torques: list[tuple[str, Any]] = []
    for name, col in zip(names, values):
        kind = name.rsplit(".", 1)[-1]
        if kind not in ABSURD or channel_joint(name) is None:
            continue
        x = np.asarray(col, dtype=float)
        x = x[np.isfinite(x)]
        if x.size == 0:
            continue
        peak = float(np.max(np.abs(x)))
        if peak > ABSURD[kind]:
            unit = {"q": "rad (or m)", "dq": "rad/s", "ddq": "rad/s²"}.get(kind, "N·m (or N)")
            notes.append(f"{where}: {name} reaches {peak:.3g} {unit}, beyond any robot "
                         f"(> {ABSURD[kind]:.0e}): check its unit or scale factor")
            continue
        if kind in ("q", "tau") and x.size >= 3 and float(np.ptp(x)) == 0.0:
            notes.append(f"{where}: {name} is {x[0]:g} in every sample: " + (
                "the joint does not move, so nothing of its dynamics can be identified "
                "(expected a joint that moves; lock it if it is held)" if kind == "q" else
                "a dead or unplugged sensor? a constant torque carries nothing of the "
                "dynamics (expected a torque that follows the motion)"))
            continue
        if kind == "q" and t is not None and len(col) > 1:
            with np.errstate(divide="ignore", invalid="ignore"):
                rate = np.abs(np.diff(np.asarray(col, dtype=float)) / np.diff(t))
            rate = rate[np.isfinite(rate)]
            if rate.size and float(rate.max()) > ABSURD["dq"]:
                notes.append(f"{where}: {name} moves at up to {float(rate.max()):.3g} rad/s "
                             f"(or m/s) between samples, beyond any robot (> "
                             f"{ABSURD['dq']:.0e}): check its unit or scale factor")
                continue
        if kind in ("tau", "sensor") and t is not None and len(col) == len(t):
            torques.append((name, col))
        if x.size < 20:
            continue
        med = float(np.median(x))
        dev = np.abs(x - med)
        scale = float(np.percentile(dev, 99))
        if scale <= 0:
            continue
        out = np.flatnonzero(dev > SPIKE_FACTOR * scale)
        if out.size and out.size <= max(3, x.size // 1000):
            worst = float(x[out[np.argmax(dev[out])]])
            notes.append(f"{where}: {name} has {out.size} outlier sample(s), the worst "
                         f"{worst:.3g}, more than {SPIKE_FACTOR:.0f}× the channel's "
                         f"99th-percentile spread ({scale:.3g}) from its median ({med:.3g}): "
                         "a spike or a corrupt sample, which weighs on a fit; drop it or "
                         "leave it out of the window")
    if torques:
        notes += habit_notes([n for n, _ in torques], [c for _, c in torques], t, where)
    return notes


def warn_doubtful(m: Any, joints: Iterable[str] | None = None, where: str = "the run"
                  ) -> None:
    """Warnings for what is doubtful in a :class:`Measurement` (anything else, a reader of
    one, is left alone): its columns no channel of a robot with ``joints`` reads
    (:func:`unread_columns`), one line per :func:`magnitude_notes`."""
    if not isinstance(m, Measurement):
        return
    unread = unread_columns(m.names, joints) if joints is not None else []
    notes = [unread_message(unread, where)] if unread else []
    for note in notes + magnitude_notes(m.names, [m.channel(n) for n in m.names], where, m.t):
        warnings.warn(note, stacklevel=3)


def check_length(m: Any, minimum: int, needs: str) -> None:
    """Refuse a run of fewer than ``minimum`` samples, naming what ``needs`` them."""
    if len(m) < minimum:
        raise MeasurementError(f"the run has {len(m)} sample(s); expected at least {minimum} "
                               f"({needs} need {minimum})")
