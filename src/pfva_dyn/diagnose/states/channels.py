"""The one place where robot inputs are mapped to measurement columns: :class:`ChannelMap`.

Residuals are named as the measurement columns: ``J.va.tau`` / ``J.fa.tau`` for the two inputs
of a PFVA joint, ``J.tau`` for a single-input (Gear) joint, whose measurement is joint side; a
*kinematic* joint (angles logged, no torque) keeps its inputs but has no channel (see
:mod:`~.preparation`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...model import PFVARobot, is_prismatic


@dataclass(frozen=True)
class ChannelMap:
    """Map between robot inputs and measurement columns.

    A *kinematic* joint (angles logged, no torque) keeps its inputs — its measured motion
    drives the model — but has no torque channel. Per-channel attributes (length m_c, the
    residual channels) and per-input attributes (length m, every robot input) are separate;
    without kinematic joints they coincide (``index = arange(m)``).

    Attributes
    ----------
    inputs : tuple of str, length m_c
        Robot input of each channel (``"J.va"``, ``"J.fa"``, ``"J.motor"``).
    prefixes : tuple of str, length m_c
        Column prefix of each channel: ``"J.va"``, ``"J.fa"``, or ``"J"`` for a Gear joint.
    channels : tuple of str, length m_c
        Torque columns (``"J.va.tau"``, ``"J.tau"``): the residual channel names.
    joints : tuple of str, length m_c
        Joint name of each channel.
    roles : tuple of str, length m_c
        ``"va"``, ``"fa"`` or ``"motor"``.
    angle_scale : (m,) array
        φ = (q_column − angle_offset) · angle_scale  (1 for PFVA inputs, 1/g = N for a Gear).
    angle_offset : (m,) array
        Joint offset subtracted from a Gear joint's column [rad].
    torque_scale : (m_c,) array
        Channel torque = Γ · torque_scale (1 for PFVA inputs, 1/g for a Gear: joint side).
    output_encoders : tuple of str
        ``"J.q"`` columns of PFVA joints (optional output encoders), one per joint (n).
    index : (m_c,) int array
        Robot input of each channel.
    all_inputs, all_prefixes : tuple of str, length m
        Every robot input and its column prefix (angles are read for all of them).
    kinematic : tuple of str
        Joints without a torque channel.
    units : tuple of str, length m_c
        ``"N·m"``, or ``"N"`` for the joint-side force of a prismatic single-input joint.
    """

    inputs: tuple[str, ...]
    prefixes: tuple[str, ...]
    channels: tuple[str, ...]
    joints: tuple[str, ...]
    roles: tuple[str, ...]
    angle_scale: np.ndarray
    angle_offset: np.ndarray
    torque_scale: np.ndarray
    output_encoders: tuple[str, ...]
    index: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    all_inputs: tuple[str, ...] = ()
    all_prefixes: tuple[str, ...] = ()
    kinematic: tuple[str, ...] = ()
    units: tuple[str, ...] = ()

    @classmethod
    def from_robot(cls, robot: PFVARobot, kinematic: Any = ()) -> ChannelMap:
        """Build the map for a robot (its transmission decides the column naming).

        Parameters
        ----------
        robot : PFVARobot
        kinematic : iterable of str
            Joints whose angles are measured but not their torques.
        """
        tr = robot.transmission
        kin = tuple(dict.fromkeys(kinematic))
        bad = [j for j in kin if j not in tr.joint_names]
        if bad:
            raise KeyError(
                f"kinematic joint(s) {bad} are not joints of the robot; joints are "
                f"{list(tr.joint_names)}"
            )
        pre, ch, js, roles, units = [], [], [], [], []
        asc = np.ones(tr.m)
        aoff = np.zeros(tr.m)
        tsc = np.ones(tr.m)
        model = robot.model
        for k, name in enumerate(tr.input_names):
            j, role = name.rsplit(".", 1)
            js.append(j)
            roles.append(role)
            unit = "N·m"
            if role == "motor":
                ji = tr.input_joint[k]
                pre.append(j)
                asc[k] = 1.0 / tr.g[k]
                aoff[k] = tr.offset[ji]
                tsc[k] = 1.0 / tr.g[k]
                if is_prismatic(model, j):
                    unit = "N"
            else:
                pre.append(name)
            units.append(unit)
            ch.append(pre[-1] + ".tau")
        enc = tuple(f"{j}.q" for j in tr.joint_names)
        idx = np.array([k for k in range(tr.m) if js[k] not in kin], dtype=int)

        def sel(x: list[str]) -> tuple[str, ...]:
            return tuple(x[k] for k in idx)

        return cls(
            sel(list(tr.input_names)),
            sel(pre),
            sel(ch),
            sel(js),
            sel(roles),
            asc,
            aoff,
            tsc[idx],
            enc,
            idx,
            tuple(tr.input_names),
            tuple(pre),
            kin,
            sel(units),
        )

    def __post_init__(self) -> None:  # maps built field by field: no kinematic joints
        if not self.all_inputs:
            m = len(self.inputs)
            object.__setattr__(self, "index", np.arange(m))
            object.__setattr__(self, "all_inputs", tuple(self.inputs))
            object.__setattr__(self, "all_prefixes", tuple(self.prefixes))
        if not self.units:
            object.__setattr__(self, "units", ("N·m",) * len(self.channels))

    def columns(self, suffix: str) -> list[str]:
        """Measurement column names ``prefix + "." + suffix`` for every robot input."""
        return [f"{p}.{suffix}" for p in self.all_prefixes]

    def to_channels(self, x: np.ndarray) -> np.ndarray:
        """Input torques (..., m) [N·m] → channel torques (..., m_c) in channel units."""
        return np.asarray(x)[..., self.index] * self.torque_scale

    def channel_of(self, joint: str, role: str) -> int:
        """Index of the channel of ``joint`` with role ``role``."""
        key = f"{joint}.{role}"
        if key not in self.inputs:
            raise KeyError(f"no channel for input {key!r}; channels are of {list(self.inputs)}")
        return self.inputs.index(key)

    def input_of(self, joint: str, role: str) -> int:
        """Index of the robot input of ``joint`` with role ``role`` (channels or not)."""
        key = f"{joint}.{role}"
        if key not in self.all_inputs:
            raise KeyError(f"no input {key!r}; inputs are {list(self.all_inputs)}")
        return self.all_inputs.index(key)

    def public_input(self, role: str | None) -> str | None:
        """Role as reported: ``va``/``fa`` for PFVA inputs, ``joint`` for a Gear joint."""
        return "joint" if role == "motor" else role
