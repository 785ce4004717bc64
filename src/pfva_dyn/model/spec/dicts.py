"""Transmission layers as plain dicts (the TOML form).
"""

from __future__ import annotations

from dataclasses import fields
from typing import Any

from ..transmission import PFVA, Gear, InputSpec, Transmission, TransmissionError, naming

_INPUT_FIELDS = {f.name for f in fields(InputSpec)}
_PFVA_KEYS = {"type", "rsf", "gear_inertia", "gear_train", "allow_low_rsf", "offset", "va", "fa"}
_GEAR_KEYS = {"type", "reduction", "gear_inertia", "offset", "motor"}


def _input_to_dict(s: InputSpec) -> dict[str, Any]:
    d: dict[str, Any] = {"inertia": s.inertia, "backend_ratio": s.backend_ratio,
                         "efficiency": s.efficiency}
    if s.backdrive_efficiency is not None:
        d["backdrive_efficiency"] = s.backdrive_efficiency
    d["viscous"] = s.viscous
    d["coulomb"] = s.coulomb
    if s.coulomb_neg is not None:
        d["coulomb_neg"] = s.coulomb_neg
    return d


def _input_from_dict(d: Any, where: str) -> InputSpec:
    if not isinstance(d, dict):
        raise TransmissionError(f"{where}: expected a table of input parameters, got {d!r}")
    bad = sorted(set(d) - _INPUT_FIELDS)
    if bad:
        raise TransmissionError(f"{where}: unknown key(s) {bad}; expected some of "
                                f"{sorted(_INPUT_FIELDS)}")
    with naming(where):
        return InputSpec(**d)


def transmission_to_dict(tr: Transmission, effects: list[Any] | None = None) -> dict[str, Any]:
    """The TOML form of a transmission layer as a plain dict.

    Parameters
    ----------
    tr : Transmission
    effects : list of effects, optional
        Objects with ``to_dict()`` (see :mod:`pfva_dyn.model.effects`), written as ``[[effects]]``.
    """
    joints: dict[str, Any] = {}
    for j, off in zip(tr.joint_names, tr.offset):
        s = tr.specs[j]
        if isinstance(s, PFVA):
            d: dict[str, Any] = {"type": "pfva", "rsf": s.rsf}
            if s.gear_inertia is not None:
                d["gear_inertia"] = s.gear_inertia
            if s.gear_train is not None:
                d["gear_train"] = list(s.gear_train)
            if s.allow_low_rsf:
                d["allow_low_rsf"] = True
            if off:
                d["offset"] = float(off)
            d["va"] = _input_to_dict(s.va)
            d["fa"] = _input_to_dict(s.fa)
        else:
            d = {"type": "gear", "reduction": s.reduction}
            if s.gear_inertia:
                d["gear_inertia"] = s.gear_inertia
            if off:
                d["offset"] = float(off)
            d["motor"] = _input_to_dict(s.motor)
        joints[j] = d
    out: dict[str, Any] = {"joints": joints}
    if effects:
        out["effects"] = [e.to_dict() for e in effects]
    return out


def transmission_from_dict(d: dict[str, Any], joint_names: list[str] | tuple[str, ...] | None
                           = None, *, source: str = "spec") -> tuple[Transmission, list[Any]]:
    """Build a :class:`Transmission` (and effects) from the TOML dict form.

    Parameters
    ----------
    d : dict
        ``{"joints": {name: {...}}, "effects": [...]}``.
    joint_names : sequence of str, optional
        The robot's joints in model order; default: the order of the spec.
    source : str
        Named in error messages (e.g. the file path).

    Returns
    -------
    (Transmission, list of effects)
    """
    if "joints" not in d or not isinstance(d["joints"], dict):
        raise TransmissionError(f"{source}: expected a [joints.<name>] table per joint")
    bad_top = sorted(set(d) - {"joints", "effects"})
    if bad_top:
        raise TransmissionError(f"{source}: unknown top-level key(s) {bad_top}; expected "
                                "'joints' and optionally 'effects'")
    specs: dict[str, Any] = {}
    offsets: dict[str, float] = {}
    for j, jd in d["joints"].items():
        where = f"{source}: joints.{j}"
        if not isinstance(jd, dict):
            raise TransmissionError(f"{where}: expected a table, got {jd!r}")
        kind = jd.get("type")
        if kind == "pfva":
            bad = sorted(set(jd) - _PFVA_KEYS)
            if bad:
                raise TransmissionError(f"{where}: unknown key(s) {bad}; expected some of "
                                        f"{sorted(_PFVA_KEYS)}")
            if "rsf" not in jd:
                raise TransmissionError(f"{where}: missing 'rsf'")
            gt = jd.get("gear_train")
            va = _input_from_dict(jd.get("va", {}), f"{where}.va")
            fa = _input_from_dict(jd.get("fa", {}), f"{where}.fa")
            with naming(where):
                specs[j] = PFVA(rsf=jd["rsf"], va=va, fa=fa,
                                gear_inertia=jd.get("gear_inertia"),
                                gear_train=tuple(gt) if gt is not None else None,
                                allow_low_rsf=bool(jd.get("allow_low_rsf", False)))
        elif kind == "gear":
            bad = sorted(set(jd) - _GEAR_KEYS)
            if bad:
                raise TransmissionError(f"{where}: unknown key(s) {bad}; expected some of "
                                        f"{sorted(_GEAR_KEYS)}")
            motor = _input_from_dict(jd.get("motor", {}), f"{where}.motor")
            with naming(where):
                specs[j] = Gear(reduction=jd.get("reduction", 1.0), motor=motor,
                                gear_inertia=jd.get("gear_inertia", 0.0))
        else:
            raise TransmissionError(f"{where}: type = {kind!r}; expected 'pfva' or 'gear'")
        if "offset" in jd:
            offsets[j] = jd["offset"]
    names = list(joint_names) if joint_names is not None else list(specs)
    tr = Transmission(names, specs, offsets)
    effects: list[Any] = []
    if d.get("effects"):
        from ..effects.model_level import model_effect_from_dict

        effects = [model_effect_from_dict(e) for e in d["effects"]]
    return tr, effects
