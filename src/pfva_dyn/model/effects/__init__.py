"""Effects: physical effects a model can carry, one module per family.

Input-side effects act on one input's torque (or a joint's, for a geared joint):
:mod:`~.friction` (viscous, Coulomb, Stribeck), :mod:`~.ripple` (position ripple),
:mod:`~.coupling` (viscous coupling between the VA and the FA), :mod:`~.efficiency`
(power-flow-dependent efficiency). Model-level effects (:mod:`~.model_level`) change the
model itself: offsets, payloads, inertial changes, a tilted base, ratio errors, a torque
reading's gain, an input's inertia.
:mod:`~.registry` reads them from dicts by kind and sums their torques.
"""

from .base import ROLES, Effect, column, presliding_switch
from .coupling import CoupledViscous
from .efficiency import Efficiency
from .friction import PROTOTYPE_FA_FRICTION, ContinuousStribeck, Coulomb, Stribeck, Viscous
from .model_level import (
    LINK_KINDS,
    MODEL_EFFECT_KINDS,
    GravityTilt,
    InertialDelta,
    InputInertia,
    Offset,
    Payload,
    RatioError,
    TorqueGain,
    model_effect_from_dict,
)
from .registry import EFFECT_KINDS, effect_from_dict, total_torque
from .ripple import PositionRipple

__all__ = ['ROLES', 'PROTOTYPE_FA_FRICTION', 'Effect', 'Viscous', 'Coulomb', 'Stribeck',
           'ContinuousStribeck', 'PositionRipple', 'CoupledViscous', 'Efficiency', 'column',
           'total_torque', 'effect_from_dict', 'EFFECT_KINDS', 'MODEL_EFFECT_KINDS', 'LINK_KINDS',
           'Offset', 'Payload', 'InertialDelta', 'GravityTilt', 'RatioError', 'TorqueGain',
           'InputInertia', 'presliding_switch',
           'model_effect_from_dict']
