"""The dynamics stage: kinematics, partitioned inverse and exact forward dynamics, energies,
metrics, and dense references.

Model/data split as in Pinocchio: a :class:`~pfva_dyn.model.PFVARobot` is immutable; the
per-robot constants and buffers of the hot paths live in :class:`FastDynamics`
(:func:`fast_dynamics` caches one per robot).

Modules: :mod:`~.base` (shapes, the :class:`InputTorques` container), :mod:`~.fast` (hot
paths, :class:`Rollouts`), :mod:`~.loads` (wrench, friction and efficiency terms),
:mod:`~.inverse`, :mod:`~.forward`, :mod:`~.modes` (the power-flow modes of forward
dynamics with efficiencies), :mod:`~.energy`, :mod:`~.dense` (independent 2n×2n
references), :mod:`~.kinematics`, :mod:`~.metrics`, :mod:`~.trajectories` (exciting
trajectories).
"""

from . import kinematics, metrics, modes, trajectories
from .base import EFFICIENCY_MODELS, InputTorques, Wrenches, as_trajectory
from .dense import dense_forward_dynamics, dense_inverse_dynamics
from .energy import kinetic_energy, potential_energy, reflected_inertia
from .fast import FastDynamics, Rollouts, fast_dynamics, forward_dynamics_single
from .forward import forward_dynamics
from .inverse import inverse_dynamics, joint_torque_from_inputs, partitioned_inverse_dynamics
from .loads import friction_torque, load_torque
from .modes import ModeSolver, mode_solver
from .trajectories import Trajectory, exciting_trajectory

__all__ = ['EFFICIENCY_MODELS', 'InputTorques', 'Wrenches', 'as_trajectory', 'inverse_dynamics',
           'partitioned_inverse_dynamics', 'reflected_inertia', 'kinetic_energy',
           'potential_energy', 'friction_torque', 'load_torque', 'forward_dynamics',
           'joint_torque_from_inputs', 'dense_inverse_dynamics', 'dense_forward_dynamics',
           'FastDynamics', 'fast_dynamics', 'forward_dynamics_single', 'Rollouts',
           'Trajectory', 'exciting_trajectory', 'kinematics', 'metrics', 'trajectories',
           'ModeSolver', 'mode_solver', 'modes']
