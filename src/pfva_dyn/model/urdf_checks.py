"""Checks of a URDF's text before Pinocchio reads it (urdfdom only prints what it refuses,
or silently zeroes it): numbers, masses, inertias, limits, names, axes. Used by
:func:`~pfva_dyn.model.load_urdf` through :func:`parse_urdf`."""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from .._validate import read_text

__all__ = ["parse_urdf", "ABSURD_MASS", "ABSURD_LENGTH"]

#: A link mass [kg] and a joint's distance from its parent [m] no robot has (a unit error).
ABSURD_MASS, ABSURD_LENGTH = 1e6, 1e4


_NUMERIC = {"origin": ("xyz", "rpy"), "axis": ("xyz",), "mass": ("value",),
            "inertia": ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"),
            "limit": ("lower", "upper", "effort", "velocity"),
            "dynamics": ("damping", "friction")}


def _numbers(where: str, el: ET.Element) -> dict[str, np.ndarray]:
    """The numeric attributes of a URDF element, refused unless they are finite numbers."""
    out = {}
    for a in _NUMERIC.get(el.tag, ()):
        raw = el.get(a)
        if raw is None:
            continue
        try:
            v = np.array([float(x) for x in raw.split()])
        except ValueError:
            v = np.array([np.nan])
        size = 3 if a in ("xyz", "rpy") else 1
        if v.size != size or not np.isfinite(v).all():
            raise ValueError(f"{where}: <{el.tag} {a}={raw!r}>; expected "
                             + ("3 finite numbers" if size == 3 else "a finite number"))
        out[a] = v
    return out


def _check_links_and_joints(name: str, root: ET.Element) -> None:
    """Refuse what urdfdom would only print or silently zero: non-numeric or non-finite
    numbers, a negative mass, a negative moment of inertia; warn (one line) of inertia
    tensors that are not positive semidefinite (vendor files ship small ones: TIAGo's
    antenna links)."""
    doubted, lopsided, absurd = [], [], []
    for link in root.findall("link"):
        where = f"{name}: link {link.get('name')!r}"
        inertial = link.find("inertial")
        if inertial is None:
            continue
        for el in inertial:
            _numbers(where, el)
        mass = inertial.find("mass")
        if mass is None or mass.get("value") is None:
            raise ValueError(f"{where}: <inertial> has no <mass value=...>; expected a mass "
                             ">= 0 [kg]")
        m = float(_numbers(where, mass)["value"][0])
        if m > ABSURD_MASS:
            absurd.append(f"link {link.get('name')!r} has a mass of {m:.3g} kg")
        if m < 0:
            raise ValueError(f"{where}: <mass value={mass.get('value')!r}> is negative; "
                             "expected a mass >= 0 [kg]")
        el = inertial.find("inertia")
        if el is None:
            continue
        got = _numbers(where, el)
        xx, xy, xz, yy, yz, zz = (float(got[k][0]) if k in got else 0.0
                                  for k in _NUMERIC["inertia"])
        tol = 1e-9 * max(1.0, abs(xx), abs(yy), abs(zz)) + 1e-12   # rounding in the file
        neg = [k for k, v in (("ixx", xx), ("iyy", yy), ("izz", zz)) if v < -tol]
        if neg:
            raise ValueError(f"{where}: <inertia {neg[0]}={el.get(neg[0])!r}> is negative; "
                             "expected moments of inertia >= 0 [kg·m²]")
        eig = np.linalg.eigvalsh(np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]))
        if eig[0] < -tol:
            doubted.append(f"{link.get('name')!r} (eigenvalues "
                           f"{', '.join(f'{x:.3g}' for x in eig)})")
        elif eig[0] > tol and eig[0] + eig[1] < eig[2] * (1 - 1e-6) - tol:
            # (a planar model's links state only izz: zero moments are an idealization)
            lopsided.append(f"{link.get('name')!r} (principal moments "
                            f"{', '.join(f'{x:.3g}' for x in eig)})")
    if doubted:
        warnings.warn(f"{name}: the inertia tensor of link(s) {', '.join(doubted)} [kg·m²] is "
                      "not positive semidefinite (no rigid body has one): their dynamics "
                      "are doubtful", stacklevel=3)
    if lopsided:
        warnings.warn(f"{name}: the inertia tensor of link(s) {', '.join(lopsided)} [kg·m²] "
                      "has a principal moment larger than the sum of the other two (no rigid "
                      "body has one; expected each at most the sum of the others): their "
                      "dynamics are doubtful", stacklevel=3)
    for tag in ("link", "joint"):
        names = [e.get("name") for e in root.findall(tag)]
        twice = sorted({n for n in names if names.count(n) > 1}, key=str)
        if twice:
            raise ValueError(f"{name}: {tag} name(s) {twice} appear more than once; expected "
                             f"each {tag} named once")
    for j in root.findall("joint"):
        where = f"{name}: joint {j.get('name')!r}"
        for el in j:
            got = _numbers(where, el)
            if el.tag == "origin" and "xyz" in got and np.abs(got["xyz"]).max() > ABSURD_LENGTH:
                absurd.append(f"joint {j.get('name')!r} is {np.abs(got['xyz']).max():.3g} m "
                              "from its parent")
            if el.tag == "limit":
                for a in ("effort", "velocity"):
                    if a in got and got[a][0] < 0:
                        raise ValueError(f"{where}: <limit {a}={el.get(a)!r}> is negative; "
                                         f"expected {a} >= 0")
                if ("lower" in got and "upper" in got and got["lower"][0] > got["upper"][0]
                        and j.get("type") in ("revolute", "prismatic")):
                    raise ValueError(f"{where}: <limit lower={el.get('lower')!r} "
                                     f"upper={el.get('upper')!r}>; expected lower <= upper")
            if el.tag == "axis" and "xyz" in got and not np.any(got["xyz"]) \
                    and j.get("type") in ("revolute", "continuous", "prismatic"):
                raise ValueError(f"{where} ({j.get('type')}): <axis xyz={el.get('xyz')!r}> is "
                                 "zero; expected the direction it moves along")
    if absurd:
        warnings.warn(f"{name}: {'; '.join(absurd)}: beyond any robot (> {ABSURD_MASS:.0e} kg, "
                      f"> {ABSURD_LENGTH:.0e} m); is it in other units (g, mm)?", stacklevel=3)


def parse_urdf(urdf: str | Path, text: str | None = None) -> tuple[str, ET.Element]:
    """The text and XML root of a URDF, checked before Pinocchio reads it.

    Raises
    ------
    FileNotFoundError
        Naming the file.
    ValueError
        Naming the file (and link or joint) for an empty, binary or mistyped file, a root
        that is not ``<robot>``, a negative or non-finite mass or moment of inertia, a
        non-finite origin, axis or limit, a moving joint's zero axis. An inertia tensor that
        is not positive semidefinite draws one warning naming the links.
    """
    if not isinstance(urdf, (str, Path)):
        raise TypeError(f"urdf = {urdf!r}; expected the path of a URDF file")
    urdf = Path(urdf)
    name = f"URDF {str(urdf)!r}"
    if text is None:
        text = read_text(urdf, "URDF")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as e:
        raise ValueError(f"{name} is not valid XML: {e}") from None
    if root.tag != "robot":
        raise ValueError(f"{name}: the root element is <{root.tag}>; expected <robot>")
    if root.find("link") is None:
        raise ValueError(f"{name} has no <link>; expected a robot's links and joints")
    _check_links_and_joints(name, root)
    return text, root
