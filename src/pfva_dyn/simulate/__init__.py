"""The simulate stage: integrators, events, results, controllers and the environment.

:class:`Simulation` integrates the full input state ``[φ, φ̇]`` with the exact forward
dynamics of :mod:`pfva_dyn.dynamics`; :mod:`~.control` holds the controllers,
:mod:`~.environment` obstacles, wrenches and loads, :mod:`~.events` the located events and
:mod:`~.results` the :class:`Result` and its export.
"""

from . import control, environment
from .control import (
    PID,
    Controller,
    ForceControl,
    Limits,
    NullSpaceVelocity,
    PerInput,
    Saturate,
    Sum,
    Switched,
    TorqueCommand,
    quintic,
    trapezoid,
)
from .environment import (
    EnvironmentLoad,
    ExternalWrench,
    FrameObstacle,
    JointLoad,
    JointObstacle,
    environment_load,
)
from .events import Event, EventRecord
from .results import Result, SimulationError
from .simulation import INTEGRATORS, Simulation, contact_sensor, simulate

__all__ = ['INTEGRATORS', 'SimulationError', 'Event', 'EventRecord', 'Result', 'Simulation',
           'simulate', 'contact_sensor', 'Controller', 'trapezoid', 'quintic', 'TorqueCommand',
           'PID', 'Saturate', 'ForceControl', 'NullSpaceVelocity', 'PerInput', 'Sum',
           'Switched', 'Limits', 'EnvironmentLoad', 'JointObstacle', 'FrameObstacle',
           'ExternalWrench', 'JointLoad', 'environment_load', 'control', 'environment']
