"""The candidate library: what could be missing from the model, as regressor columns.

* :mod:`.kinds`: the effect kinds (:data:`KINDS`), a candidate group of columns and its
  evidence (:class:`Candidate`), the link regressor shared by the link-level kinds;
* :mod:`.candidates`: building the library on a prepared run (:class:`CandidateBuilder`:
  every kind's columns on the fitting grid; the nonlinear parts: Stribeck velocity, payload
  centre of mass, ratio), with the switch of the switching columns in :mod:`.switching`;
* :mod:`.modelspec`: the model the chosen effects change (:class:`ModelSpec`), saved to and
  loaded from TOML; :mod:`.export`: physically consistent link parameters.
"""

from .candidates import CandidateBuilder
from .export import consistent_link_parameters
from .kinds import KINDS, Candidate, PackedRegressor, channel_map
from .modelspec import ModelSpec, apply_effects, load_model, save_model
from .switching import SwitchColumns

__all__ = [
    "KINDS",
    "Candidate",
    "PackedRegressor",
    "channel_map",
    "CandidateBuilder",
    "SwitchColumns",
    "ModelSpec",
    "apply_effects",
    "load_model",
    "save_model",
    "consistent_link_parameters",
]
