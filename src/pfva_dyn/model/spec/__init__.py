"""Transmission specs: standalone TOML files and URDF ``<transmission>`` elements.

Both forms round-trip through the same plain-dict form (:mod:`~.dicts`). See the README's
"Transmission specs" section for the TOML and URDF layouts.
"""

from .dicts import transmission_from_dict, transmission_to_dict
from .toml import dumps_toml, read_toml, write_toml
from .urdf import read_urdf_transmissions, transmission_elements, urdf_with_transmissions

__all__ = ['transmission_to_dict', 'transmission_from_dict', 'read_toml', 'write_toml',
           'dumps_toml', 'read_urdf_transmissions', 'urdf_with_transmissions',
           'transmission_elements']
