"""Generated serial chains for tests and benchmarks.

:func:`serial_chain_urdf` writes the URDF text of an n-joint serial arm with revolute joints
alternating about z and y, random link lengths, masses and inertias, and simple box/cylinder
visuals. :func:`serial_chain_robot` loads it as a :class:`~pfva_dyn.model.PFVARobot` whose
joints are all PFVAs with random RSF and Π_M (:func:`~pfva_dyn.model.random_pfva_transmission`).
Both are deterministic for a given ``seed``.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pinocchio as pin

from .robot import PFVARobot, random_pfva_transmission
from .transmission import Transmission

__all__ = ["serial_chain_urdf", "serial_chain_robot"]


def _check_n(n: int) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n = {n!r}; expected a positive integer number of joints")
    return int(n)


def serial_chain_urdf(n: int, seed: int = 0) -> str:
    """URDF text of a random n-joint serial chain.

    Parameters
    ----------
    n : int
        Number of revolute joints, ≥ 1. Joint ``k`` (1-based) is named ``joint{k}`` and turns
        about z for odd k, about y for even k; links are ``base_link``, ``link1`` … ``link{n}``
        and a fixed ``tool`` frame at the end.
    seed : int
        Seed of the random link parameters.

    Returns
    -------
    str
        URDF XML. Link lengths 0.05–0.3 m along the link's x axis, masses 0.2–3 kg, centres of
        mass inside the link, principal inertias of a box of the link's size (always physical:
        triangle inequality holds), effort 100 N·m, velocity 10 rad/s, limits ±π.
    """
    n = _check_n(n)
    rng = np.random.default_rng(seed)
    out = ['<?xml version="1.0"?>', f'<robot name="serial_chain_{n}">',
           '  <link name="base_link">',
           '    <visual><geometry><cylinder radius="0.05" length="0.05"/></geometry></visual>',
           '  </link>']
    prev, prev_len = "base_link", 0.05
    for k in range(1, n + 1):
        length = float(rng.uniform(0.05, 0.3))
        mass = float(rng.uniform(0.2, 3.0))
        w = float(rng.uniform(0.03, 0.08))
        cx = float(rng.uniform(0.3, 0.7)) * length
        cy, cz = (float(v) for v in rng.uniform(-0.3, 0.3, 2) * w)
        ixx = mass * (2 * w * w) / 12.0
        iyy = mass * (length * length + w * w) / 12.0
        izz = iyy
        axis = "0 0 1" if k % 2 else "0 1 0"
        geom = (f'<box size="{length:.6g} {w:.6g} {w:.6g}"/>' if k % 2 else
                f'<cylinder radius="{w / 2:.6g}" length="{length:.6g}"/>')
        vis_rpy = "0 0 0" if k % 2 else "0 1.5707963267948966 0"
        out += [
            f'  <joint name="joint{k}" type="revolute">',
            f'    <parent link="{prev}"/><child link="link{k}"/>',
            f'    <origin xyz="{prev_len:.9g} 0 0" rpy="0 0 0"/>',
            f'    <axis xyz="{axis}"/>',
            '    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="100" '
            'velocity="10"/>',
            '  </joint>',
            f'  <link name="link{k}">',
            '    <inertial>',
            f'      <origin xyz="{cx:.9g} {cy:.9g} {cz:.9g}" rpy="0 0 0"/>',
            f'      <mass value="{mass:.9g}"/>',
            f'      <inertia ixx="{ixx:.9g}" ixy="0" ixz="0" iyy="{iyy:.9g}" iyz="0" '
            f'izz="{izz:.9g}"/>',
            '    </inertial>',
            f'    <visual><origin xyz="{length / 2:.9g} 0 0" rpy="{vis_rpy}"/>'
            f'<geometry>{geom}</geometry></visual>',
            '  </link>',
        ]
        prev, prev_len = f"link{k}", length
    out += ['  <joint name="tool_joint" type="fixed">',
            f'    <parent link="{prev}"/><child link="tool"/>',
            f'    <origin xyz="{prev_len:.9g} 0 0" rpy="0 0 0"/>',
            '  </joint>',
            '  <link name="tool"/>',
            '</robot>', '']
    return "\n".join(out)


def serial_chain_robot(n: int, seed: int = 0, transmission: Transmission | None = None
                       ) -> PFVARobot:
    """A generated n-joint chain (:func:`serial_chain_urdf`) as a PFVA robot.

    Parameters
    ----------
    n : int
        Number of joints.
    seed : int
        Seed of the link parameters and of the random transmission.
    transmission : Transmission, optional
        Default: all joints PFVA with random ρ (log-uniform in [1, 300], some negative) and
        random SPD Π_M blocks, from :func:`~pfva_dyn.model.random_pfva_transmission` seeded
        with ``seed + 1``.

    Returns
    -------
    PFVARobot
        Tool frame ``"tool"``.
    """
    text = serial_chain_urdf(n, seed)
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / f"serial_chain_{n}.urdf"
        path.write_text(text)
        model = pin.buildModelFromUrdf(str(path))
    names = [model.names[i] for i in range(1, model.njoints)]
    if transmission is None:
        transmission = random_pfva_transmission(names, np.random.default_rng(seed + 1))
    return PFVARobot(model, transmission, name=f"serial_chain_{n}", tool_frame="tool")
