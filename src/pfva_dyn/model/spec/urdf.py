"""URDF <transmission> elements (parsed with ElementTree).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

from ..._validate import read_text
from ..transmission import PFVA, Gear, InputSpec, Transmission, TransmissionError, naming
from .dicts import _input_to_dict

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
    with naming(where):
        return InputSpec(**kw)


#: ROS ``transmission_interface`` types that are single-joint gears (read as :class:`Gear`).
SIMPLE_TYPES = ("SimpleTransmission",)


def _is_ours(typ: str) -> bool:
    return typ.startswith("pfva_dyn/") or typ in ("PFVA", "Gear")


def read_urdf_transmissions(urdf: str | Path, *, text: str | None = None,
                            unmodelled: dict[str, list[str]] | None = None
                            ) -> tuple[dict[str, Any], dict[str, float]]:
    """Parse the ``<transmission>`` elements of a URDF, as ROS URDFs come.

    * ``pfva_dyn/PFVA`` and ``pfva_dyn/Gear`` are read strictly (errors name the element);
    * ``transmission_interface/SimpleTransmission`` (one joint) is a :class:`Gear` of the
      joint's (or the actuator's) ``mechanicalReduction``; vendor elements inside it
      (``hardwareInterface``, ``role``, saturation limits ...) are ignored;
    * every other type (``DifferentialTransmission``, ``FourBarLinkageTransmission``, vendor
      reducers such as ``tiago_transmissions/Hey5Reducer``), and a ROS transmission that does
      not name exactly one joint, is *not modelled*: its joints get no spec here (the caller
      models them at the joint side) and are reported in ``unmodelled``.

    Parameters
    ----------
    urdf : path
        The URDF file (used for reading and in error messages).
    text : str, optional
        URDF text to parse instead of reading ``urdf``.
    unmodelled : dict, optional
        Filled with ``{type: [joint, ...]}`` for the transmissions not modelled.

    Returns
    -------
    specs : dict joint → PFVA or Gear
    offsets : dict joint → offset [rad]
    """
    where0 = str(urdf)
    if text is None:
        text = read_text(urdf, "URDF")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as e:
        raise TransmissionError(f"{where0}: not valid XML: {e}") from None
    specs: dict[str, Any] = {}
    offsets: dict[str, float] = {}
    skipped = unmodelled if unmodelled is not None else {}

    def skip(typ: str, joints: list[ET.Element]) -> None:
        names = [j.get("name") or "?" for j in joints]
        skipped.setdefault(typ or "(no type)", []).extend(n for n in names if n not in specs)

    for t in root.findall("transmission"):
        tname = t.get("name", "?")
        where = f"{where0}: transmission {tname!r}"
        typ = (t.findtext("type") or t.findtext("plugin") or "").strip()
        joints = t.findall("joint")
        ours = _is_ours(typ)
        simple = typ.rsplit("/", 1)[-1] in SIMPLE_TYPES
        if not ours and not simple:
            skip(typ, joints)
            continue
        if len(joints) != 1:
            if ours:
                raise TransmissionError(f"{where}: expected exactly one <joint>, found "
                                        f"{len(joints)}")
            skip(f"{typ} with {len(joints)} joints", joints)
            continue
        jel = joints[0]
        jname = jel.get("name")
        if not jname:
            if ours:
                raise TransmissionError(f"{where}: <joint> without a name")
            skip(typ, joints)
            continue
        if jname in specs:
            if ours:
                raise TransmissionError(f"{where}: joint {jname!r} has a second transmission")
            continue   # a ROS file's second transmission for a joint: the first one counts
        acts = {a.get("role", "") or a.findtext("role", "") or "": a
                for a in t.findall("actuator")}
        if typ.endswith("PFVA") or typ.endswith("PFVATransmission"):
            off = jel.find("offset")
            if off is not None:
                offsets[jname] = _float(off.text, f"{where} <offset>")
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
            va = _actuator_input(acts["va"], f"{where} actuator va", backend=True)
            fa = _actuator_input(acts["fa"], f"{where} actuator fa", backend=True)
            gtf = (tuple(_float(x, f"{where} gear_train") for x in str(gt).split())
                   if gt is not None else None)
            with naming(where):
                specs[jname] = PFVA(
                    rsf=float(ps["rsf"]), va=va, fa=fa,
                    gear_inertia=float(ps["gear_inertia"]) if "gear_inertia" in ps else None,
                    gear_train=gtf, allow_low_rsf=bool(ps.get("allow_low_rsf", 0.0)))
        elif typ.endswith("Gear") or simple:
            act = acts.get("motor") or (next(iter(acts.values())) if len(acts) == 1 else None)
            if act is None:
                if ours:
                    raise TransmissionError(f"{where}: a Gear needs one <actuator> (role "
                                            "\"motor\")")
                skip(f"{typ} with {len(acts)} actuators", joints)
                continue
            try:
                red = _reduction(jel, where)
                red = _reduction(act, where) if red is None else red
                red = 1.0 if red is None else red   # 0 is refused by Gear, not read as 1
                off = jel.find("offset")
                if off is not None:
                    offsets[jname] = _float(off.text, f"{where} <offset>")
                ps = _params(t, where) if ours else {}
                motor = (_actuator_input(act, f"{where} actuator", backend=False) if ours
                         else InputSpec())
                with naming(where):
                    specs[jname] = Gear(reduction=red, motor=motor,
                                        gear_inertia=float(ps.get("gear_inertia", 0.0)))
            except TransmissionError as e:
                if ours:
                    raise
                offsets.pop(jname, None)
                why = str(e).removeprefix(f"{where}: ").removeprefix(f"{where}")
                skip(f"{typ} (unreadable: {why.strip(': ')})", joints)
        else:
            raise TransmissionError(f"{where}: type {typ!r} is not supported; expected "
                                    "pfva_dyn/PFVA, pfva_dyn/Gear or "
                                    "transmission_interface/SimpleTransmission")
    for typ in list(skipped):
        skipped[typ] = [j for j in dict.fromkeys(skipped[typ]) if j not in specs]
        if not skipped[typ]:
            del skipped[typ]
    return specs, offsets


def describe_unmodelled(unmodelled: dict[str, list[str]], where: str = "") -> str:
    """One line naming the transmission types not modelled and the joints they drive."""
    parts = []
    for typ, js in unmodelled.items():
        shown = ", ".join(js[:4]) + (f" and {len(js) - 4} more" if len(js) > 4 else "")
        parts.append(f"{typ} ({shown})")
    pre = f"{where}: " if where else ""
    return (pre + "transmission type(s) not modelled: " + "; ".join(parts)
            + "; their joints are modelled at the joint side (measured torque = joint torque) "
            "unless a spec (--transmissions) overrides them")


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
