"""The model stage: a Pinocchio model plus a transmission layer, and the built-in robots.

:class:`PFVARobot` pairs a ``pin.Model`` (links and joints) with a :class:`Transmission`
(one :class:`PFVA` or :class:`Gear` per joint). Specs are read from TOML or URDF
(:mod:`~.spec`); effects (:mod:`~.effects`) add friction, ripple, coupling, efficiencies and
model-level changes. Built-in robots: :mod:`~.arm3r` (the Appendix D planar 3R arm),
:mod:`~.prototype` (the seed's 1-DOF PFVA), :mod:`~.chains` (generated n-joint chains);
:func:`resolve_robot` is what a robot name means in every command and in Python.

Nothing here imports another pfva_dyn stage.
"""

from . import arm3r, chains, effects, prototype, spec
from .named import ARM3R_NAMES, resolve_robot, robot_names, with_pfvas
from .robot import (
    EXAMPLE_ROBOTS,
    PFVARobot,
    apply_link_effects,
    default_pfva,
    example_robot,
    example_robot_data_dir,
    frame_index,
    is_prismatic,
    load_urdf,
    mesh_package_dirs,
    random_pfva_transmission,
    resource_path,
    urdf_joints,
)
from .transmission import PFVA, Gear, InputSpec, Transmission, TransmissionError, rsf_ratios

__all__ = ['InputSpec', 'PFVA', 'Gear', 'Transmission', 'TransmissionError', 'rsf_ratios',
           'PFVARobot', 'load_urdf', 'example_robot', 'example_robot_data_dir', 'EXAMPLE_ROBOTS',
           'resource_path', 'urdf_joints', 'default_pfva', 'random_pfva_transmission',
           'apply_link_effects', 'is_prismatic', 'mesh_package_dirs', 'frame_index',
           'resolve_robot', 'robot_names', 'with_pfvas', 'ARM3R_NAMES',
           'arm3r', 'chains', 'effects', 'prototype', 'spec']
