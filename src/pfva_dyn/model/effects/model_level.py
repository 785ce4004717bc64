"""Model-level effects: offsets, payloads, inertial changes, a tilted base, ratio errors, an
input's inertia, the gain of a torque reading.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from dataclasses import field as dc_field
from typing import Any

import numpy as np

from .base import column
from .registry import EFFECT_KINDS, effect_from_dict

# --------------------------------------------------------------------------------------------
# model-level effects: a sensor offset, link-model changes, a ratio error (the kinds that
# pfva_dyn.diagnose adds besides the input-side effects above)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Offset:
    """Constant torque bias on one input (sensor offset), ``tau = c`` [N·m].

    Acts like an effect (``torque``/``regressor``/``to_dict``), so it
    can sit in ``robot.effects``. Not dissipative.
    """

    joint: str
    input: str
    c: float = 0.0
    kind: str = dc_field(default="offset", init=False)
    dissipative = False

    @property
    def param_names(self) -> tuple[str, ...]:
        """``("c",)``."""
        return ("c",)

    def get_params(self) -> np.ndarray:
        """``[c]``."""
        return np.array([self.c])

    def with_params(self, p: Any) -> Offset:
        """New offset with ``c = p[0]``."""
        return replace(self, c=float(np.asarray(p, float).ravel()[0]))

    def torque(self, q: Any, dq: Any, names: Sequence[str], *, smooth: float | None = None,
               series: bool = False) -> np.ndarray:
        """(T, m) or (m,): ``c`` on the scoped input, 0 elsewhere."""
        q = np.asarray(q, float)
        out = np.zeros_like(q)
        out[..., column(names, self.joint, self.input)] = self.c
        return out

    def regressor(self, q: Any, dq: Any, names: Sequence[str], *, smooth: float | None = None
                  ) -> np.ndarray:
        """(T, m, 1) or (m, 1)."""
        q = np.asarray(q, float)
        out = np.zeros(q.shape + (1,))
        out[..., column(names, self.joint, self.input), 0] = 1.0
        return out

    def to_dict(self) -> dict[str, Any]:
        """``{"kind": "offset", "joint", "input", "c"}``."""
        return {"kind": "offset", "joint": self.joint, "input": self.input, "c": float(self.c)}


@dataclass(frozen=True)
class Payload:
    """An unmodelled point mass at a frame, optionally off its origin (changes the link model).

    Parameters
    ----------
    frame : str
        Frame of the model; the mass is added to its parent joint's link.
    mass : float
        [kg] (may be negative for a mass the model has too much of).
    joint : str
        Parent joint (filled by :func:`apply_effects` if empty).
    com : (3,) tuple of float
        Centre of mass in the frame's coordinates [m] (default its origin).
    """

    frame: str
    mass: float
    joint: str = ""
    input: str = "joint"
    kind: str = dc_field(default="payload", init=False)
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        c = tuple(float(x) for x in self.com)
        if len(c) != 3 or not all(np.isfinite(c)):
            raise ValueError(f"Payload.com must be 3 finite numbers [m], got {self.com!r}")
        object.__setattr__(self, "com", c)

    def to_dict(self) -> dict[str, Any]:
        """``{"kind": "payload", "frame", "mass", "joint", "com"}``."""
        return {"kind": "payload", "frame": self.frame, "mass": float(self.mass),
                "joint": self.joint, "com": [float(x) for x in self.com]}


@dataclass(frozen=True)
class InertialDelta:
    """Change of one link's dynamic parameters (Pinocchio order: m, m c (3), I at the joint
    origin: Ixx, Ixy, Iyy, Ixz, Iyz, Izz) [kg, kg·m, kg·m²]."""

    joint: str
    delta: tuple[float, ...]
    input: str = "joint"
    kind: str = dc_field(default="inertial", init=False)

    def to_dict(self) -> dict[str, Any]:
        """``{"kind": "inertial", "joint", "delta": [10 floats]}``."""
        return {"kind": "inertial", "joint": self.joint, "delta": [float(x) for x in self.delta]}


@dataclass(frozen=True)
class RatioError:
    """A transmission ratio differing from the model: the input's velocity ratio is
    ``factor`` times the nominal one (back-end ratio of a PFVA input; 1/reduction of a Gear)."""

    joint: str
    input: str
    factor: float
    kind: str = dc_field(default="ratio", init=False)

    def to_dict(self) -> dict[str, Any]:
        """``{"kind": "ratio", "joint", "input", "factor"}``."""
        return {"kind": "ratio", "joint": self.joint, "input": self.input,
                "factor": float(self.factor)}



@dataclass(frozen=True)
class GravityTilt:
    """The base tilted against the model: gravity, in the base frame, is the model's gravity
    rotated by the rotation vector ``rotation`` [rad] (axis × angle, base axes).

    A robot mounted a fraction of a degree off level puts gravity torques on joints whose axes
    the model has vertical (a Panda's first joint) and changes the others' slightly; no change
    of the link parameters can mimic it. Applied to the link model (``model.gravity``) like a
    payload; written ``{"kind": "gravity_tilt", "rotation": [rx, ry, rz]}``.
    """

    rotation: tuple[float, float, float]
    joint: str = ""
    input: str = "joint"
    kind: str = dc_field(default="gravity_tilt", init=False)

    def __post_init__(self) -> None:
        r = tuple(float(x) for x in np.asarray(self.rotation, float).reshape(-1))
        if len(r) != 3 or not all(np.isfinite(r)):
            raise ValueError(f"gravity_tilt rotation = {self.rotation!r}; expected 3 finite "
                             "numbers [rad] (a rotation vector in the base axes)")
        if math.hypot(*r) > 0.5:
            deg = math.degrees(math.hypot(*r))
            raise ValueError(f"gravity_tilt rotation = {list(r)}: {deg:.3g} degrees, not a "
                             "mounting tilt (expected below 0.5 rad); give the "
                             "robot's gravity vector instead (--gravity GX GY GZ)")
        object.__setattr__(self, "rotation", r)

    @property
    def angle(self) -> float:
        """The tilt [rad]."""
        return math.hypot(*self.rotation)

    def apply(self, gravity: Any) -> np.ndarray:
        """The gravity vector (3,) [m/s²] ``gravity`` rotated by :attr:`rotation` (Rodrigues)."""
        g = np.asarray(gravity, float)
        w = np.asarray(self.rotation, float)
        a = float(np.linalg.norm(w))
        if a == 0.0:
            return g.copy()
        k = w / a
        return (g * math.cos(a) + np.cross(k, g) * math.sin(a)
                + k * float(k @ g) * (1.0 - math.cos(a)))

    def to_dict(self) -> dict[str, Any]:
        """``{"kind": "gravity_tilt", "rotation": [3 floats]}``."""
        return {"kind": "gravity_tilt", "rotation": [float(x) for x in self.rotation]}



def _finite(x: Any) -> bool:
    """Is ``x`` a finite real number (not a bool)?"""
    return (not isinstance(x, bool) and isinstance(x, (int, float, np.floating, np.integer))
            and bool(np.isfinite(x)))


#: The gains a torque reading may have (:class:`TorqueGain`): a calibration or a torque
#: constant, not a factor of several.
GAIN_RANGE = (0.5, 2.0)


@dataclass(frozen=True)
class TorqueGain:
    """The torque read on one input is ``gain`` times what it transmits: a torque sensor's
    calibration, or a torque computed as motor current × a nominal torque constant.

    A property of the measurement, not of the robot: it scales the transmitted (rigid-body)
    torque the input is predicted to read, as an efficiency does, but it is no loss (it may
    be above 1) and it leaves the dynamics alone (a simulation does not see it). The other
    torque effects on the input (friction ...) are in the units it reads.
    """

    joint: str
    input: str
    gain: float = 1.0
    kind: str = dc_field(default="torque_gain", init=False)

    def __post_init__(self) -> None:
        g = self.gain
        if not _finite(g) or not GAIN_RANGE[0] <= float(g) <= GAIN_RANGE[1]:
            raise ValueError(f"torque_gain of {self.joint}.{self.input}: gain = {g!r}; "
                             f"expected a factor in [{GAIN_RANGE[0]:g}, {GAIN_RANGE[1]:g}] "
                             "(the torque read / the torque transmitted)")
        object.__setattr__(self, "gain", float(g))

    def to_dict(self) -> dict[str, Any]:
        """``{"kind": "torque_gain", "joint", "input", "gain"}``."""
        return {"kind": "torque_gain", "joint": self.joint, "input": self.input,
                "gain": float(self.gain)}


@dataclass(frozen=True)
class InputInertia:
    """An input's inertia differing from the model: ``delta`` [kg·m²] added to the inertia
    about its shaft (:attr:`~pfva_dyn.model.InputSpec.inertia`, the rotor and what turns with
    it), which then counts ``delta · N²`` at the joint through a reduction N.

    A URDF has the links, not the motors: a torque computed from motor currents carries the
    rotors' inertia (often more than a wrist link's), a link-side torque sensor does not.
    Applied to the transmission like a ratio error (the saved transmission carries it);
    written ``{"kind": "input_inertia", "joint", "input", "delta"}`` as a record.
    """

    joint: str
    input: str
    delta: float = 0.0
    kind: str = dc_field(default="input_inertia", init=False)

    def __post_init__(self) -> None:
        d = self.delta
        if not _finite(d):
            raise ValueError(f"input_inertia of {self.joint}.{self.input}: delta = {d!r}; "
                             "expected a finite inertia change [kg·m²]")
        object.__setattr__(self, "delta", float(d))

    def apply(self, tr: Any) -> Any:
        """The transmission ``tr`` with this input's inertia changed (a refusal naming the
        joint when the inertia would fall below zero, or the joint or input is not there)."""
        from ..transmission import PFVA, TransmissionError

        if self.joint not in tr.specs:
            raise TransmissionError(f"input_inertia: unknown joint {self.joint!r}; joints are "
                                    f"{list(tr.joint_names)}")
        s = tr.specs[self.joint]
        role = self.input
        if isinstance(s, PFVA):
            if role not in ("va", "fa"):
                raise TransmissionError(f"input_inertia of {self.joint!r} (PFVA): input = "
                                        f"{role!r}; expected 'va' or 'fa'")
        elif role not in ("motor", "joint"):
            raise TransmissionError(f"input_inertia of {self.joint!r} (Gear): input = "
                                    f"{role!r}; expected 'motor'")
        field_ = role if isinstance(s, PFVA) else "motor"
        ins = getattr(s, field_)
        new = ins.inertia + self.delta
        if new < 0:
            raise TransmissionError(f"input_inertia of {self.joint}.{role}: delta = "
                                    f"{self.delta:.4g} kg·m² takes the inertia "
                                    f"{ins.inertia:.4g} below zero")
        return tr.replace(self.joint, **{field_: replace(ins, inertia=new)})

    def to_dict(self) -> dict[str, Any]:
        """``{"kind": "input_inertia", "joint", "input", "delta"}``."""
        return {"kind": "input_inertia", "joint": self.joint, "input": self.input,
                "delta": float(self.delta)}




LINK_KINDS = ("payload", "inertial", "gravity_tilt")
MODEL_EFFECT_KINDS: dict[str, type] = {"offset": Offset, "payload": Payload,
                                       "inertial": InertialDelta, "gravity_tilt": GravityTilt,
                                       "torque_gain": TorqueGain, "ratio": RatioError,
                                       "input_inertia": InputInertia}


def model_effect_from_dict(d: Mapping[str, Any]) -> Any:
    """Rebuild any effect of a saved model: the input-side kinds of :data:`EFFECT_KINDS`
    (via :func:`effect_from_dict`) and the model-level kinds of :data:`MODEL_EFFECT_KINDS`
    (``offset``, ``payload``, ``inertial``, ``gravity_tilt``, ``torque_gain``, ``ratio``,
    ``input_inertia``).

    Raises
    ------
    ValueError
        Unknown kind or keys, naming the kind and the allowed keys.
    """
    kind = d.get("kind") if isinstance(d, Mapping) else None
    if kind not in MODEL_EFFECT_KINDS:
        if kind not in EFFECT_KINDS:
            raise ValueError(f"unknown effect kind {kind!r}; known kinds: "
                             f"{sorted(EFFECT_KINDS) + sorted(MODEL_EFFECT_KINDS)}")
        return effect_from_dict(d)
    cls = MODEL_EFFECT_KINDS[kind]
    kw = {k: v for k, v in d.items() if k != "kind"}
    allowed = {f.name for f in fields(cls) if f.init}
    unknown = sorted(set(kw) - allowed)
    if unknown:
        raise ValueError(f"unknown keys {unknown} for effect kind {kind!r}; "
                         f"allowed: {sorted(allowed)}")
    if kind == "inertial" and "delta" in kw:
        kw["delta"] = tuple(float(x) for x in kw["delta"])
        if len(kw["delta"]) != 10:
            raise ValueError(f"inertial effect of {kw.get('joint')!r}: delta has "
                             f"{len(kw['delta'])} values; expected 10 (Pinocchio order)")
    try:
        return cls(**kw)
    except TypeError as exc:
        raise ValueError(f"cannot build effect kind {kind!r} from {dict(d)!r}: {exc}") from None
