"""Units per channel, numbers rounded to meaningful digits, and effects in physical words.

The one place that decides how a channel, a parameter or a number is written, shared by the
summary, the figures, the HTML and the terminal, so all of them say the same thing.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..._validate import is_real as _finite
from ...model import is_prismatic

MINUS = "\u2212"
_SUP = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")

# --------------------------------------------------------------------------------------------
# numbers
# --------------------------------------------------------------------------------------------


def num(x: Any, sig: int = 3, *, sign: bool = False, trim: bool = False) -> str:
    """``x`` with ``sig`` significant digits, a real minus sign, optionally a ``+``.

    Trailing zeros are kept (``0.170``) unless ``trim``; integers are written whole.

    ``None`` and non-finite values are written ``–``.
    """
    if not _finite(x):
        return "–"
    if isinstance(x, (int, np.integer)) and not isinstance(x, bool) and abs(x) < 10**9:
        s = str(int(x))
    else:
        x = float(x)
        if x == 0 or 1e-4 <= abs(x) < 1e6:
            s = f"{x:{'' if trim else '#'}.{sig}g}".rstrip(".")
            if "e" in s or abs(x) >= 10**sig:
                s = f"{x:.0f}"
        else:
            mant, ex = f"{x:.{sig - 1}e}".split("e")
            if trim:
                mant = mant.rstrip("0").rstrip(".")
            s = f"{mant}×10{str(int(ex)).translate(_SUP)}"
    if sign and float(x) >= 0:
        s = "+" + s
    return s.replace("-", MINUS)


def rounded(
    v: Any,
    std: Any = None,
    *,
    std_digits: int = 1,
    min_sig: int = 2,
    max_sig: int = 4,
    sign: bool = False,
    sig: int = 3,
) -> str:
    """A value rounded to the digits its uncertainty supports.

    With a finite ``std`` the value keeps the decimal places of the ``std_digits``-th
    significant digit of ``std``, but at least ``min_sig`` and at most ``max_sig``
    significant digits of its own; without one, ``sig`` significant digits.

    Examples: ``rounded(0.2198, 0.0356)`` → ``0.22``; ``rounded(0.2198, 0.0356,
    std_digits=2)`` → ``0.220``; ``rounded(1234.5, None)`` → ``1.23×10^3``.
    """
    if not _finite(v):
        return "–"
    v = float(v)
    if v == 0.0:
        return "0"
    mag = math.floor(math.log10(abs(v)))
    if _finite(std) and float(std) > 0:
        dec = std_digits - 1 - math.floor(math.log10(float(std)))
    else:
        dec = sig - 1 - mag
    dec = min(max(dec, min(min_sig, sig) - 1 - mag), max_sig - 1 - mag)
    if abs(mag) > 4:
        return num(v, max(1, dec + mag + 1), sign=sign)
    s = f"{v:.{max(dec, 0)}f}" if dec >= 0 else f"{round(v, dec):.0f}"
    if sign and v >= 0:
        s = "+" + s
    return s.replace("-", MINUS)


def with_std(v: Any, std: Any, *, std_digits: int = 2) -> str:
    """``value ± std`` with both rounded consistently (tables)."""
    if not _finite(std) or float(std) == 0:
        return rounded(v)
    s = float(std)
    return f"{rounded(v, s, std_digits=std_digits)} ± {num(s, std_digits)}"


def pct(x: Any, digits: int = 1) -> str:
    """A percentage, ``73.3 %``."""
    return "–" if not _finite(x) else f"{float(x):.{digits}f} %".replace("-", MINUS)


def seconds(x: Any) -> str:
    """A duration or time with 4 significant digits, ``14.65 s``."""
    return f"{num(x, 4, trim=True)} s"


# --------------------------------------------------------------------------------------------
# channels and their units
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ChannelUnits:
    """How one residual channel is written.

    Attributes
    ----------
    channel : str
        Column name (``J.va.tau``, ``J.tau``).
    joint, role : str
        Joint name and input role (``va``, ``fa``, ``motor``).
    where : str
        The channel in words: ``"joint2 FA"``, ``"panda_joint4"``.
    torque, angle, velocity, accel, damping : str
        Units of the channel, of its angle axis and of a viscous coefficient on it:
        input side (N·m, rad) for PFVA inputs; joint side for a single-input joint
        (N·m, rad for a revolute joint; N, m for a prismatic one).
    prismatic : bool
        Joint-side channel of a prismatic joint.
    torque_scale : float
        Channel value per input-side value of a torque-like effect parameter.
    angle_scale : float
        Input angle per channel angle (``φ = θ · angle_scale`` for a geared joint; 1 for PFVA).
    """

    channel: str
    joint: str
    role: str
    where: str
    torque: str
    angle: str
    velocity: str
    accel: str
    damping: str
    prismatic: bool
    torque_scale: float
    angle_scale: float

    @property
    def joint_side(self) -> bool:
        """True for the single input of a geared or direct-drive joint (joint-side torque)."""
        return self.role == "motor"


def channel_units(robot: Any, cmap: Any) -> list[ChannelUnits]:
    """:class:`ChannelUnits` of every channel of a :class:`~pfva_dyn.diagnose.ChannelMap`."""
    out = []
    model = getattr(robot, "model", None)
    for k, ch in enumerate(cmap.channels):
        j, role = cmap.joints[k], cmap.roles[k]
        pris = role == "motor" and model is not None and is_prismatic(model, j)
        where = j if role == "motor" else f"{j} {role.upper()}"
        if pris:
            units = ("N", "m", "m/s", "m/s²", "N·s/m")
        else:
            units = ("N·m", "rad", "rad/s", "rad/s²", "N·m·s/rad")
        out.append(
            ChannelUnits(
                ch,
                j,
                role,
                where,
                *units,
                pris,
                float(cmap.torque_scale[k]),
                float(cmap.angle_scale[k]),
            )
        )
    return out


def unit_groups(units: Sequence[ChannelUnits]) -> dict[str, list[int]]:
    """Channel indices grouped by torque unit, ``{"N·m": [0, 1], "N": [2]}``."""
    g: dict[str, list[int]] = {}
    for k, u in enumerate(units):
        g.setdefault(u.torque, []).append(k)
    return g


def compact(names: Sequence[str]) -> str:
    """Names in words, runs of numbered names shortened: ``panda_joint4–7, panda_joint1``."""
    names = list(dict.fromkeys(names))
    if not names:
        return ""
    parsed = [re.fullmatch(r"(.*?)(\d+)", n) for n in names]
    groups: list[str] = []
    if all(parsed) and len({p.group(1) for p in parsed if p}) == 1:
        pre = parsed[0].group(1) if parsed[0] else ""
        nums = sorted(int(p.group(2)) for p in parsed if p)
        runs: list[list[int]] = []
        for x in nums:
            if runs and x == runs[-1][-1] + 1:
                runs[-1].append(x)
            else:
                runs.append([x])
        for r in runs:
            if len(r) >= 3:
                groups.append(f"{pre}{r[0]}–{r[-1]}")
            else:
                groups += [f"{pre}{x}" for x in r]
    else:
        groups = names
    return and_join(groups)


def and_join(items: Sequence[str]) -> str:
    """``a``, ``a and b``, ``a, b and c``."""
    items = [i for i in items if i]
    if len(items) <= 1:
        return "".join(items)
    return ", ".join(items[:-1]) + " and " + items[-1]


# --------------------------------------------------------------------------------------------
# effects in words
# --------------------------------------------------------------------------------------------

#: Kind → (short label for ladder rungs, long name in sentences).
KIND_WORDS: dict[str, tuple[str, str]] = {
    "viscous": ("viscous", "viscous friction"),
    "coulomb": ("Coulomb", "Coulomb friction"),
    "stribeck": ("Stribeck", "Stribeck friction"),
    "position_ripple": ("ripple", "position-dependent torque ripple"),
    "input_inertia": ("input inertia", "inertia of the input"),
    "coupled_viscous": ("coupled drag", "coupled viscous drag"),
    "offset": ("offset", "torque offset"),
    "payload": ("payload", "payload"),
    "inertial": ("link inertias", "link inertial parameters"),
    "gravity_tilt": ("base tilt", "tilt of the base (gravity direction)"),
    "torque_gain": ("torque gain", "gain of the torque reading"),
    "efficiency": ("efficiency", "transmission efficiency"),
    "ratio": ("ratio", "transmission ratio error"),
}

_INERTIA = [
    ("m", "kg"),
    ("m·c_x", "kg·m"),
    ("m·c_y", "kg·m"),
    ("m·c_z", "kg·m"),
    ("I_xx", "kg·m²"),
    ("I_xy", "kg·m²"),
    ("I_yy", "kg·m²"),
    ("I_xz", "kg·m²"),
    ("I_yz", "kg·m²"),
    ("I_zz", "kg·m²"),
]


def _channel_of(
    units: Sequence[ChannelUnits], joint: str | None, inp: str | None
) -> ChannelUnits | None:
    role = "motor" if inp == "joint" else inp
    for u in units:
        if u.joint == joint and u.role == role:
            return u
    return None


def where_words(units: Sequence[ChannelUnits], joint: str | None, inp: str | None) -> str:
    """Where an effect acts: ``joint2 FA``, ``panda_joint4``, ``joint2 (VA and FA)``."""
    if joint is None:
        return "all links"
    u = _channel_of(units, joint, inp)
    if u is not None:
        return u.where
    if inp is None:
        return f"{joint} (VA and FA)"
    return joint


def param_units(
    kind: str,
    names: Sequence[str],
    u: ChannelUnits | None,
    link_joints: Sequence[str] | None = None,
) -> list[tuple[str, str, float]]:
    """(label, unit, factor) of each parameter as reported: channel units for a joint-side
    channel (factor converts the input-side value), input-side units for PFVA inputs."""
    tq = u.torque if u is not None else "N·m"
    dmp = u.damping if u is not None else "N·m·s/rad"
    vel = u.velocity if u is not None else "rad/s"
    ts = u.torque_scale if u is not None and u.joint_side else 1.0
    asc = u.angle_scale if u is not None and u.joint_side else 1.0
    out = []
    for n in names:
        if kind in ("coulomb", "offset", "position_ripple") or n.startswith(("fc_", "fs_")):
            out.append((n, tq, ts))
        elif kind in ("viscous", "coupled_viscous") or n in ("b", "b_neg"):
            out.append((n, dmp, ts * ts))
        elif kind == "input_inertia":
            out.append((n, "kg·m²", ts * ts))
        elif n == "vs":
            out.append((n, vel, 1.0 / asc))
        elif n == "mass":
            out.append((n, "kg", 1.0))
        elif kind == "torque_gain":
            out.append((n, "", 1.0))
        elif kind == "gravity_tilt":
            out.append((n, "°" if n == "angle_deg" else "rad", 1.0))
        elif kind == "inertial" and re.fullmatch(r"(beta|pi)_\d+", n):
            i = int(n.split("_")[1])
            lab, unit = _INERTIA[i % 10]
            if n.startswith("beta") and link_joints:
                lab = f"{link_joints[i // 10]} {lab}"
            out.append((lab, unit, 1.0))
        else:
            out.append((n, "", 1.0))
    return out


def physical_params(
    kind: str,
    params: Mapping[str, Any],
    u: ChannelUnits | None,
    link_joints: Sequence[str] | None = None,
) -> dict[str, dict[str, Any]]:
    """Parameters with units, in channel units: {name: {value, std, unit, label}}."""
    names = list(params)
    out = {}
    for n, (lab, unit, f) in zip(names, param_units(kind, names, u, link_joints)):
        p = params[n]
        v, s = p.get("value"), p.get("std")
        out[n] = {
            "value": None if v is None else float(v) * f,
            "std": None if s is None else float(s) * abs(f),
            "unit": unit,
            "label": lab,
        }
    return out


def _drop(params: Mapping[str, Any], d: str) -> bool | None:
    """Whether a Stribeck friction's breakaway is above its Coulomb level in direction
    ``d`` ("pos" or "neg"); None when either value is missing."""
    fs, fc = ((params.get(f"{n}_{d}") or {}).get("value") for n in ("fs", "fc"))
    if not (_finite(fs) and _finite(fc)):
        return None
    return abs(float(fs)) > abs(float(fc))


def _vs(p: Mapping[str, Any], name: str, *, sign: bool = False) -> str:
    d = p.get(name) or {}
    v, s = d.get("value"), d.get("std")
    txt = rounded(v, s, sign=sign, sig=2)
    if _finite(s) and _finite(v) and float(s) > 0.5 * abs(float(v)):
        txt += f" ± {num(s, 1)}"
    return txt


def _neg(p: Mapping[str, Any], name: str) -> str:
    """A negative-direction level given as a magnitude, written with its sign (−0.76)."""
    d = dict(p.get(name) or {})
    if _finite(d.get("value")):
        d["value"] = -float(d["value"])
    return _vs({name: d}, name, sign=True)


def effect_words(
    kind: str, where: str, params: Mapping[str, Any], *, extra: Mapping[str, Any] | None = None
) -> str:
    """One effect in physical words with units.

    ``params`` are :func:`physical_params` (channel units). Examples:
    ``"Coulomb friction on panda_joint4: +0.22 / −0.76 N·m"``,
    ``"viscous friction on joint2 FA: 0.031 N·m·s/rad"``.
    """
    extra = extra or {}
    name = KIND_WORDS.get(kind, (kind, kind))[1]
    unit = next((d["unit"] for d in params.values() if d.get("unit")), "")
    need = _EXPECTED.get(kind)
    if need is not None and not need <= set(params):
        return _generic_words(
            name,
            where if kind != "payload" else str(extra.get("frame") or where),
            params,
            "at" if kind == "payload" else "on",
        )
    if kind == "coulomb":
        ps = float(extra.get("presliding") or 0.0)
        return (
            f"{name} on {where}: {_vs(params, 'fc_pos', sign=True)} / "
            f"{_neg(params, 'fc_neg')} {unit}"
            + (f", reversing over {1e3 * ps:.2g} mrad of travel (presliding)" if ps else "")
        )
    if kind == "viscous":
        return f"{name} on {where}: {_vs(params, 'b')} {unit}"
    if kind == "offset":
        return f"{name} on {where}: {_vs(params, 'c', sign=True)} {unit}"
    if kind == "stribeck":
        tq = params["fc_pos"]["unit"]
        dmp = params["b"]["unit"]
        vel = params.get("vs", {}).get("unit", "rad/s")
        rest = (f"{_vs(params, 'fs_pos', sign=True)} / {_neg(params, 'fs_neg')} {tq}")
        coul = (f"{_vs(params, 'fc_pos', sign=True)} / {_neg(params, 'fc_neg')} {tq}")
        tail = (f"viscous {_vs(params, 'b')} / {_vs(params, 'b_neg')} {dmp}")
        drops = [_drop(params, d) for d in ("pos", "neg")]
        if not any(drops) and None not in drops:
            # the words say what the parameters say: friction that rises from rest to the
            # Coulomb level is a smoothed switch (as torques low-passed before they were
            # stored show), not a Stribeck drop from a breakaway
            return (f"{name} on {where}, without a drop from rest: friction rising from "
                    f"{rest} at rest to the Coulomb level {coul} over {_vs(params, 'vs')} "
                    f"{vel} (a smoothed switch, as torques low-passed before they were "
                    f"stored show), {tail}")
        return (
            f"{name} on {where}: breakaway {rest} "
            f"{'above' if all(drops) else 'against'} Coulomb {coul}, "
            f"Stribeck velocity {_vs(params, 'vs')} {vel}, {tail}"
        )
    if kind == "position_ripple":
        hs = list(extra.get("harmonics") or [])
        amps = []
        for h in hs:
            a = (params.get(f"a_{h}") or {}).get("value")
            b = (params.get(f"b_{h}") or {}).get("value")
            if _finite(a) and _finite(b):
                amps.append((math.hypot(a, b), h))
        if not amps:
            return f"{name} on {where}"
        amp, h = max(amps)
        if len(hs) == 1:   # over less than a turn: a torque smooth in the angle
            span = extra.get("span")
            over = f" over the angle's span of {num(span, 2)} rad" if _finite(span) else ""
            return (f"position-dependent torque on {where}: {num(amp, 2)} {unit} at "
                    f"1 cycle/rev{over} (a spring, cables or a sensor's angle dependence)")
        return (
            f"{name} on {where}: largest {num(amp, 2)} {unit} at {h} cycle(s)/rev "
            f"({len(hs)} harmonics)"
        )
    if kind == "coupled_viscous":
        return (
            f"{name} on {where}: " + ", ".join(f"{n} {_vs(params, n)}" for n in params) + f" {unit}"
        )
    if kind == "payload" and {"mass", "com_x", "com_y", "com_z"} <= set(params):
        txt = (
            f"{name} at {extra.get('frame') or where}: {_vs(params, 'mass')} kg, centre of "
            f"mass ({', '.join(_vs(params, f'com_{a}') for a in 'xyz')}) m"
        )
        if {"Icxx", "Icyy", "Iczz"} <= set(params):  # the full rigid body
            txt += (
                ", inertia about it "
                + " / ".join(_vs(params, f"Ic{a}{a}") for a in "xyz")
                + " kg·m² (xx / yy / zz)"
            )
        return txt
    if kind == "payload" and len(params) > 1:
        return _generic_words(name, str(extra.get("frame") or where), params, "at")
    if kind == "payload":
        frame = extra.get("frame")
        return f"{name} at {frame or where}: {_vs(params, 'mass')} kg"
    if kind == "efficiency":
        return (
            f"{name} on {where}: forward η {_vs(params, 'eta_forward')}, backdriving η "
            f"{_vs(params, 'eta_backdrive')}"
        )
    if kind == "ratio":
        return f"{name} on {where}: ratio × {_vs(params, 'factor')}"
    if kind == "input_inertia":
        return (f"{name} on {where}: {_vs(params, 'J')} {unit} more than the model's (a "
                "rotor's inertia through its gear: in a torque computed from motor currents, "
                "not in a URDF)")
    if kind == "torque_gain":
        g = (params.get("gain") or {}).get("value")
        more = (f" (the torque read is {num(abs(g - 1) * 100, 2)} % "
                f"{'above' if g > 1 else 'below'} the one transmitted: a torque sensor's "
                "calibration, or a current times a torque constant)" if _finite(g) else "")
        return f"{name} on {where}: × {num(g, 4)}{more}"
    if kind == "inertial":
        what = "of all links" if where == "all links" else f"of the {where} link"
        return f"{name} {what}: {len(params)} base parameters"
    if kind == "gravity_tilt":
        txt = f"{name}: {_vs(params, 'angle_deg')}°"
        axes = extra.get("axes")
        vals = [(params.get(n) or {}).get("value") for n in ("tilt_1", "tilt_2")]
        if axes is not None and all(_finite(v) for v in vals):
            w = np.asarray(vals, float) @ np.asarray(axes, float)   # the rotation vector
            txt += (" (gravity turned by the rotation vector ("
                    + ", ".join(num(x if abs(x) > 1e-12 else 0, 2) for x in w)
                    + ") rad in the base axes)")
        return txt
    return f"{name} on {where}"


#: Parameters the specific sentence of a kind needs; other parameter sets are listed.
_EXPECTED: dict[str, set[str]] = {
    "coulomb": {"fc_pos", "fc_neg"},
    "viscous": {"b"},
    "offset": {"c"},
    "stribeck": {"fc_pos", "fc_neg", "fs_pos", "fs_neg", "b", "b_neg", "vs"},
    "efficiency": {"eta_forward", "eta_backdrive"},
    "ratio": {"factor"},
    "input_inertia": {"J"},
    "torque_gain": {"gain"},
    "payload": {"mass"},
    "gravity_tilt": {"angle_deg"},
}


def _generic_words(
    name: str, where: str, params: Mapping[str, Any], prep: str = "on", limit: int = 6
) -> str:
    """``name on where: label value unit, …`` for any parameter set (long ones counted)."""
    items = [
        f"{d.get('label', n)} {_vs(params, n)} {d.get('unit', '')}".rstrip()
        for n, d in params.items()
    ]
    if len(items) > limit:
        return f"{name} {prep} {where}: {len(items)} parameters"
    return f"{name} {prep} {where}" + (": " + ", ".join(items) if items else "")


def rung_label(kind: str | None, where: str) -> str:
    """A ladder rung in a few words: ``+ Coulomb panda_joint4``."""
    if kind is None:
        return "baseline model"
    short = KIND_WORDS.get(kind, (kind, kind))[0]
    return f"+ {short}" if where == "all links" else f"+ {short} {where}"


def presliding_words(xs: Mapping[str, float] | None) -> str | None:
    """The Coulomb frictions' presliding in words; None without any."""
    if not xs:
        return None
    lo, hi = 1e3 * min(xs.values()), 1e3 * max(xs.values())
    span = f"{lo:.2g}" if f"{lo:.2g}" == f"{hi:.2g}" else f"{lo:.2g}–{hi:.2g}"
    return (f"{span} mrad of travel on {len(xs)} input{'s' if len(xs) > 1 else ''} (Dahl's "
            "model, found by cross-validating the textbook model): a Coulomb friction added "
            "there reverses over it, in the fit and in the saved model")
