"""Reading and writing transmission specs: standalone TOML files and URDF ``<transmission>``.

Two equivalent ways to write a robot's transmission layer; both round-trip.

TOML (keyed by URDF joint names)::

    [joints.joint1]
    type = "pfva"            # or "gear"
    rsf = 255.4
    gear_inertia = 0.0146    # optional, reflected as I_g*g_i*g_j
    # gear_train = [I_vv, I_vf, I_ff]   optional, at the motor shafts
    # allow_low_rsf = true              opt-in for |rsf| < 1
    offset = 0.0             # optional joint angle at zero input angles [rad]

    [joints.joint1.va]       # and [joints.joint1.fa]; a gear has [joints.J.motor]
    inertia = 9.2436e-6      # kg m^2
    backend_ratio = 1.0      # belt/gear velocity ratio motor -> differential
    efficiency = 0.225
    backdrive_efficiency = 0.225
    viscous = 0.0            # N m s/rad
    coulomb = 0.0            # N m (coulomb_neg for an asymmetric level)

    [joints.joint4]
    type = "gear"
    reduction = 100.0        # motor turns per joint turn; 1 = direct drive

    [[effects]]              # optional effects (pfva_dyn.effects): input-side kinds, and
    kind = "viscous"         # offset, payload, inertial, ratio of a saved fitted model
    joint = "joint1"
    input = "fa"
    b = 0.002

URDF (following URDF / ros2_control naming: type, joint, actuator, role,
mechanical_reduction, offset, param)::

    <transmission name="joint1_pfva">
      <type>pfva_dyn/PFVA</type>
      <joint name="joint1" role="output"><offset>0.0</offset></joint>
      <actuator name="joint1_va" role="va">
        <mechanical_reduction>1.0</mechanical_reduction>  <!-- 1 / backend_ratio -->
        <param name="inertia">9.2436e-06</param>
        <param name="efficiency">0.225</param>
      </actuator>
      <actuator name="joint1_fa" role="fa"> ... </actuator>
      <param name="rsf">255.4</param>
      <param name="gear_inertia">0.0146</param>
    </transmission>

A geared joint uses ``<type>pfva_dyn/Gear</type>`` (``transmission_interface/SimpleTransmission``
is read too) with ``<mechanical_reduction>`` (or ROS 1 ``<mechanicalReduction>``) on the joint
or the actuator, and one actuator of role ``motor``. The URDF is parsed here with
ElementTree (yourdfpy 0.0.60 drops ``<transmission>`` elements).
"""

from __future__ import annotations

import math
import sys
import xml.etree.ElementTree as ET
from dataclasses import fields
from pathlib import Path
from typing import Any

from .transmission import PFVA, Gear, InputSpec, Transmission, TransmissionError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = [
    "transmission_to_dict",
    "transmission_from_dict",
    "read_toml",
    "write_toml",
    "dumps_toml",
    "read_urdf_transmissions",
    "urdf_with_transmissions",
    "transmission_elements",
]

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
    return InputSpec(**d)


def transmission_to_dict(tr: Transmission, effects: list[Any] | None = None) -> dict[str, Any]:
    """The TOML form of a transmission layer as a plain dict.

    Parameters
    ----------
    tr : Transmission
    effects : list of effects, optional
        Objects with ``to_dict()`` (see :mod:`pfva_dyn.effects`), written as ``[[effects]]``.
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
            specs[j] = PFVA(rsf=jd["rsf"], va=_input_from_dict(jd.get("va", {}), f"{where}.va"),
                            fa=_input_from_dict(jd.get("fa", {}), f"{where}.fa"),
                            gear_inertia=jd.get("gear_inertia"),
                            gear_train=tuple(gt) if gt is not None else None,
                            allow_low_rsf=bool(jd.get("allow_low_rsf", False)))
        elif kind == "gear":
            bad = sorted(set(jd) - _GEAR_KEYS)
            if bad:
                raise TransmissionError(f"{where}: unknown key(s) {bad}; expected some of "
                                        f"{sorted(_GEAR_KEYS)}")
            specs[j] = Gear(reduction=jd.get("reduction", 1.0),
                            motor=_input_from_dict(jd.get("motor", {}), f"{where}.motor"),
                            gear_inertia=jd.get("gear_inertia", 0.0))
        else:
            raise TransmissionError(f"{where}: type = {kind!r}; expected 'pfva' or 'gear'")
        if "offset" in jd:
            offsets[j] = jd["offset"]
    names = list(joint_names) if joint_names is not None else list(specs)
    tr = Transmission(names, specs, offsets)
    effects: list[Any] = []
    if d.get("effects"):
        from .effects import model_effect_from_dict

        effects = [model_effect_from_dict(e) for e in d["effects"]]
    return tr, effects


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        f = float(v)
        if not math.isfinite(f):
            raise TransmissionError(f"cannot write non-finite value {v!r} to TOML")
        return repr(f)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TransmissionError(f"cannot write {v!r} ({type(v).__name__}) to TOML")


def _toml_key(k: str) -> str:
    if k and all(c.isalnum() or c in "_-" for c in k):
        return k
    return _toml_value(k)


def dumps_toml(d: dict[str, Any]) -> str:
    """Serialise the dict form (:func:`transmission_to_dict`) as TOML text."""
    lines = ["# pfva-dyn transmission spec (SI units: kg m^2, N m, N m s/rad)"]
    for j, jd in d["joints"].items():
        lines.append("")
        lines.append(f"[joints.{_toml_key(j)}]")
        subs = {}
        for k, v in jd.items():
            if isinstance(v, dict):
                subs[k] = v
            else:
                lines.append(f"{k} = {_toml_value(v)}")
        for sk, sv in subs.items():
            lines.append(f"[joints.{_toml_key(j)}.{sk}]")
            for k, v in sv.items():
                lines.append(f"{k} = {_toml_value(v)}")
    for e in d.get("effects", []):
        lines.append("")
        lines.append("[[effects]]")
        for k, v in e.items():
            if v is None:
                continue
            lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
    return "\n".join(lines) + "\n"


def write_toml(path: str | Path, tr: Transmission, effects: list[Any] | None = None) -> Path:
    """Write a transmission layer (and effects) to a TOML file; returns the path."""
    path = Path(path)
    text = dumps_toml(transmission_to_dict(tr, effects))
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)
    return path


def read_toml(path: str | Path, joint_names: list[str] | tuple[str, ...] | None = None
              ) -> tuple[Transmission, list[Any]]:
    """Read a TOML transmission spec; see the module docstring for the format."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"transmission spec {str(path)!r} not found")
    try:
        d = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise TransmissionError(f"{path}: not valid TOML: {e}") from None
    return transmission_from_dict(d, joint_names, source=str(path))


# ---------------------------------------------------------------------- URDF
_PARAM_INPUT = ("inertia", "efficiency", "backdrive_efficiency", "viscous", "coulomb",
                "coulomb_neg")


def _float(text: str | None, where: str) -> float:
    try:
        return float((text or "").strip())
    except ValueError:
        raise TransmissionError(f"{where}: {text!r} is not a number") from None


def _params(el: ET.Element, where: str) -> dict[str, float | str]:
    out: dict[str, float | str] = {}
    for p in el.findall("param"):
        name = p.get("name")
        if not name:
            raise TransmissionError(f"{where}: <param> without a name attribute")
        txt = (p.text or "").strip()
        out[name] = txt if name == "gear_train" else _float(txt, f"{where} param {name!r}")
    return out


def _reduction(el: ET.Element, where: str) -> float | None:
    for tag in ("mechanical_reduction", "mechanicalReduction"):
        r = el.find(tag)
        if r is not None:
            return _float(r.text, f"{where} <{tag}>")
    return None


def _actuator_input(el: ET.Element, where: str, *, backend: bool) -> InputSpec:
    ps = _params(el, where)
    bad = sorted(set(ps) - set(_PARAM_INPUT))
    if bad:
        raise TransmissionError(f"{where}: unknown param(s) {bad}; expected some of "
                                f"{list(_PARAM_INPUT)}")
    kw: dict[str, Any] = {k: v for k, v in ps.items()}
    red = _reduction(el, where)
    if backend and red is not None:
        if red == 0:
            raise TransmissionError(f"{where}: mechanical_reduction = 0; expected nonzero")
        kw["backend_ratio"] = 1.0 / red
    return InputSpec(**kw)


def read_urdf_transmissions(urdf: str | Path, *, text: str | None = None
                            ) -> tuple[dict[str, Any], dict[str, float]]:
    """Parse the ``<transmission>`` elements of a URDF.

    Parameters
    ----------
    urdf : path
        The URDF file (used for reading and in error messages).
    text : str, optional
        URDF text to parse instead of reading ``urdf``.

    Returns
    -------
    specs : dict joint → PFVA or Gear
    offsets : dict joint → offset [rad]
    """
    where0 = str(urdf)
    if text is None:
        p = Path(urdf)
        if not p.is_file():
            raise FileNotFoundError(f"URDF {where0!r} not found")
        text = p.read_text()
    try:
        root = ET.fromstring(text)
    except ET.ParseError as e:
        raise TransmissionError(f"{where0}: not valid XML: {e}") from None
    specs: dict[str, Any] = {}
    offsets: dict[str, float] = {}
    for t in root.findall("transmission"):
        tname = t.get("name", "?")
        where = f"{where0}: transmission {tname!r}"
        typ = (t.findtext("type") or t.findtext("plugin") or "").strip()
        joints = t.findall("joint")
        if len(joints) != 1:
            raise TransmissionError(f"{where}: expected exactly one <joint>, found {len(joints)}")
        jel = joints[0]
        jname = jel.get("name")
        if not jname:
            raise TransmissionError(f"{where}: <joint> without a name")
        if jname in specs:
            raise TransmissionError(f"{where}: joint {jname!r} has a second transmission")
        off = jel.find("offset")
        if off is not None:
            offsets[jname] = _float(off.text, f"{where} <offset>")
        acts = {a.get("role", ""): a for a in t.findall("actuator")}
        if typ.endswith("PFVA") or typ.endswith("PFVATransmission"):
            for role in ("va", "fa"):
                if role not in acts:
                    raise TransmissionError(f"{where}: PFVA needs an <actuator role=\"{role}\">; "
                                            f"found roles {sorted(acts)}")
            ps = _params(t, where)
            bad = sorted(set(ps) - {"rsf", "gear_inertia", "gear_train", "allow_low_rsf"})
            if bad:
                raise TransmissionError(f"{where}: unknown param(s) {bad}; expected rsf, "
                                        "gear_inertia, gear_train, allow_low_rsf")
            if "rsf" not in ps:
                raise TransmissionError(f"{where}: missing <param name=\"rsf\">")
            gt = ps.get("gear_train")
            specs[jname] = PFVA(
                rsf=float(ps["rsf"]),
                va=_actuator_input(acts["va"], f"{where} actuator va", backend=True),
                fa=_actuator_input(acts["fa"], f"{where} actuator fa", backend=True),
                gear_inertia=float(ps["gear_inertia"]) if "gear_inertia" in ps else None,
                gear_train=tuple(_float(x, f"{where} gear_train") for x in str(gt).split())
                if gt is not None else None,
                allow_low_rsf=bool(ps.get("allow_low_rsf", 0.0)))
        elif typ.endswith("Gear") or typ.endswith("SimpleTransmission"):
            act = acts.get("motor") or (next(iter(acts.values())) if len(acts) == 1 else None)
            if act is None:
                raise TransmissionError(f"{where}: a Gear needs one <actuator> (role \"motor\")")
            red = _reduction(jel, where) or _reduction(act, where) or 1.0
            ps = _params(t, where)
            motor = _actuator_input(act, f"{where} actuator", backend=False)
            specs[jname] = Gear(reduction=red, motor=motor,
                                gear_inertia=float(ps.get("gear_inertia", 0.0)))
        else:
            raise TransmissionError(f"{where}: type {typ!r} is not supported; expected "
                                    "pfva_dyn/PFVA, pfva_dyn/Gear or "
                                    "transmission_interface/SimpleTransmission")
    return specs, offsets


def _fmt(x: float) -> str:
    return repr(float(x))


def _actuator_xml(parent: ET.Element, name: str, role: str, s: InputSpec, *,
                  backend: bool) -> None:
    a = ET.SubElement(parent, "actuator", {"name": name, "role": role})
    if backend:
        ET.SubElement(a, "mechanical_reduction").text = _fmt(1.0 / s.backend_ratio)
    d = _input_to_dict(s)
    for k in _PARAM_INPUT:
        if k in d:
            ET.SubElement(a, "param", {"name": k}).text = _fmt(d[k])


def transmission_elements(tr: Transmission) -> list[ET.Element]:
    """``<transmission>`` elements for every joint of ``tr``."""
    out = []
    for j, off in zip(tr.joint_names, tr.offset):
        s = tr.specs[j]
        if isinstance(s, PFVA):
            t = ET.Element("transmission", {"name": f"{j}_pfva"})
            ET.SubElement(t, "type").text = "pfva_dyn/PFVA"
            je = ET.SubElement(t, "joint", {"name": j, "role": "output"})
            ET.SubElement(je, "offset").text = _fmt(off)
            _actuator_xml(t, f"{j}_va", "va", s.va, backend=True)
            _actuator_xml(t, f"{j}_fa", "fa", s.fa, backend=True)
            ET.SubElement(t, "param", {"name": "rsf"}).text = _fmt(s.rsf)
            if s.gear_inertia is not None:
                ET.SubElement(t, "param", {"name": "gear_inertia"}).text = _fmt(s.gear_inertia)
            if s.gear_train is not None:
                ET.SubElement(t, "param", {"name": "gear_train"}).text = " ".join(
                    _fmt(x) for x in s.gear_train)
            if s.allow_low_rsf:
                ET.SubElement(t, "param", {"name": "allow_low_rsf"}).text = "1"
        else:
            t = ET.Element("transmission", {"name": f"{j}_gear"})
            ET.SubElement(t, "type").text = "pfva_dyn/Gear"
            je = ET.SubElement(t, "joint", {"name": j, "role": "joint1"})
            ET.SubElement(je, "mechanical_reduction").text = _fmt(s.reduction)
            ET.SubElement(je, "offset").text = _fmt(off)
            _actuator_xml(t, f"{j}_motor", "motor", s.motor, backend=False)
            if s.gear_inertia:
                ET.SubElement(t, "param", {"name": "gear_inertia"}).text = _fmt(s.gear_inertia)
        out.append(t)
    return out


def urdf_with_transmissions(urdf_text: str, tr: Transmission) -> str:
    """URDF text with its ``<transmission>`` elements replaced by those of ``tr``."""
    root = ET.fromstring(urdf_text)
    for t in root.findall("transmission"):
        root.remove(t)
    for t in transmission_elements(tr):
        root.append(t)
    ET.indent(root, space="  ")
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
