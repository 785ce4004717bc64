"""Robots: a Pinocchio model plus a transmission layer.

:class:`PFVARobot` is the *model* in Pinocchio's model/data split: immutable after
construction, holding the link model (``pin.Model``), the :class:`~pfva_dyn.model.
Transmission`, any extra input-side effects and the constants derived from them (a model
copy with the effective armature for forward dynamics). Buffers for computation live in
the ``pin.Data`` objects that the dynamics functions create once per robot and reuse.

Loading
-------
* :func:`load_urdf` — any URDF, with its ``<transmission>`` elements or a TOML spec;
* :func:`example_robot` — robots of example-robot-data by name (``"ur5"``, ``"panda"``…);
  version 6 ships URDFs only, located in the installed distribution's share folder.
"""

from __future__ import annotations

import functools
import importlib.metadata
import re
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from .spec.toml import read_toml
from .spec.urdf import describe_unmodelled, read_urdf_transmissions
from .transmission import PFVA, Gear, InputSpec, Transmission, TransmissionError
from .urdf_checks import parse_urdf

__all__ = [
    "PFVARobot",
    "load_urdf",
    "example_robot",
    "example_robot_data_dir",
    "EXAMPLE_ROBOTS",
    "resource_path",
    "default_pfva",
    "urdf_joints",
    "is_prismatic",
    "mesh_package_dirs",
    "frame_index",
]

# name → (path under robots/, joints locked by default, tool frame)
EXAMPLE_ROBOTS: dict[str, tuple[str, tuple[str, ...], str]] = {
    "ur5": ("ur_description/urdf/ur5_robot.urdf", (), "tool0"),
    "ur5_limited": ("ur_description/urdf/ur5_joint_limited_robot.urdf", (), "tool0"),
    "panda": ("panda_description/urdf/panda.urdf",
              ("panda_finger_joint1", "panda_finger_joint2"), "panda_link8"),
    "ur3": ("ur_description/urdf/ur3_robot.urdf", (), "tool0"),
    "ur10": ("ur_description/urdf/ur10_robot.urdf", (), "tool0"),
    "xarm7": ("xarm_description/urdf/xarm7.urdf", (), "link_eef"),
    "z1": ("z1_description/urdf/z1.urdf", ("jointGripper",), "gripperStator"),
}


def resource_path(*parts: str) -> Path:
    """A file shipped with pfva-dyn (``urdf/...``), from a source checkout or a wheel."""
    pkg = Path(__file__).resolve().parents[1]     # pfva_dyn/ (a wheel ships urdf/ here)
    for base in (pkg, pkg.parents[1]):            # then the source checkout's root
        p = base.joinpath(*parts)
        if p.exists():
            return p
    raise FileNotFoundError(f"pfva-dyn resource {'/'.join(parts)!r} not found next to "
                            f"{pkg} or in the source tree")


@functools.lru_cache(maxsize=1)
def example_robot_data_dir() -> Path:
    """The ``share/example-robot-data`` folder of the installed example-robot-data."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        raise FileNotFoundError("example-robot-data is not installed (pip install "
                                "example-robot-data)") from None
    for f in dist.files or []:
        s = str(f).replace("\\", "/")
        i = s.find("share/example-robot-data/robots/")
        if i >= 0:
            root = Path(dist.locate_file(s[: i + len("share/example-robot-data")]))
            if root.is_dir():
                return root
    raise FileNotFoundError("example-robot-data is installed but its share/example-robot-data "
                            "folder was not found among its files")


def mesh_package_dirs(urdf: Path | str | None, package_dirs: Sequence[Path | str] = ()
                      ) -> list[Path]:
    """Folders where the ``package://PKG/...`` meshes of ``urdf`` are looked up, in order.

    The given ``package_dirs``; then every folder above the URDF (the ROS layout, where
    ``package://PKG/urdf/x.urdf`` lives in ``<folder>/PKG/urdf/``); then the share folder of
    example-robot-data when it is installed. Each ``package://PKG/rest`` is ``DIR/PKG/rest``
    for the first ``DIR`` that has it (as ``pinocchio.buildGeomFromUrdf`` resolves it).
    Folders that do not exist are left out.
    """
    dirs = [Path(p) for p in package_dirs]
    if urdf is not None:
        dirs += list(Path(urdf).resolve().parent.parents)
        dirs.insert(len(package_dirs), Path(urdf).resolve().parent)
    try:
        root = example_robot_data_dir()
        dirs += [root.parent, root / "robots"]
    except FileNotFoundError:
        pass
    out: list[Path] = []
    for d in dirs:
        if d.is_dir() and d not in out:
            out.append(d)
    return out


def _missing_meshes(urdf: Path, text: str, package_dirs: Sequence[Path]) -> list[str]:
    """``(file, link, candidates)`` for every mesh file that cannot be found."""
    root = ET.fromstring(text)
    dirs = mesh_package_dirs(urdf, package_dirs)
    out = []
    for link in root.findall("link"):
        for mesh in link.iter("mesh"):
            fn = mesh.get("filename", "")
            if fn.startswith("package://"):
                rel = fn[len("package://"):]
                cands = [Path(d) / rel for d in dirs]
            elif fn.startswith("file://"):
                cands = [Path(fn[len("file://"):])]
            else:
                cands = [urdf.parent / fn]
            if not any(c.is_file() for c in cands):
                out.append((fn, link.get("name"), cands))
    return out


def _check_meshes(urdf: Path, text: str, package_dirs: Sequence[Path], mode: Any = True
                  ) -> None:
    """Raise (``mode`` True/"raise") or warn in one line ("warn") for missing meshes."""
    missing = _missing_meshes(urdf, text, package_dirs)
    if not missing:
        return
    fn, link, cands = missing[0]
    if mode == "warn":
        more = f" and {len(missing) - 1} more" if len(missing) > 1 else ""
        warnings.warn(f"{urdf.name}: mesh {fn!r} of link {link!r}{more} not found (meshes do "
                      "not matter for dynamics; to draw the robot give package_dirs, pfva "
                      "view --package-dir DIR)", stacklevel=3)
        return
    shown = [str(c) for c in cands[:6]] + ([f"... {len(cands) - 6} more"]
                                           if len(cands) > 6 else [])
    raise FileNotFoundError(f"{urdf}: mesh {fn!r} of link {link!r} "
                            f"not found (looked for {shown})")


class PFVARobot:
    """A robot whose joints are driven by PFVAs or gears.

    Parameters
    ----------
    model : pinocchio.Model
        The link model. Every joint must have one position and one velocity coordinate
        (revolute or prismatic); lock others first (``pin.buildReducedModel``).
    transmission : Transmission
        One spec per joint, in model order.
    effects : sequence of effects, optional
        Extra input-side effects (:mod:`pfva_dyn.model.effects`), added to the friction term.
    name : str
        For reports.
    urdf_path : Path, optional
        Where the model came from (for visualisation and reports).
    tool_frame : str, optional
        Default frame for task-space quantities.

    Attributes
    ----------
    n, m : int
        Joints and inputs.
    joint_names : tuple of str
    model_fd : pinocchio.Model
        A copy of ``model`` with ``armature = diag(A⁻¹)`` (design note §2) for forward
        dynamics.
    """

    def __init__(self, model: pin.Model, transmission: Transmission, *,
                 effects: Sequence[Any] = (), name: str | None = None,
                 urdf_path: Path | str | None = None, tool_frame: str | None = None,
                 package_dirs: Sequence[Path | str] = ()) -> None:
        if model.nq != model.nv:
            bad = [model.names[i] for i in range(1, model.njoints)
                   if model.joints[i].nq != model.joints[i].nv]
            raise TransmissionError(f"joints {bad} have nq != nv (free, planar or spherical "
                                    "joints); PFVA transmissions need 1-DOF revolute or prismatic "
                                    "joints: lock them (load_urdf(..., locked_joints={J: value})"
                                    ", pfva diagnose --lock J=VALUE) or replace them")
        names = tuple(model.names[i] for i in range(1, model.njoints))
        if len(names) != model.nv:
            raise TransmissionError(f"model has {model.nv} velocities but {len(names)} joints; "
                                    "only 1-DOF joints are supported")
        if tuple(transmission.joint_names) != names:
            raise TransmissionError(f"transmission joints {list(transmission.joint_names)} do "
                                    f"not match the model's joints {list(names)} (in order)")
        if tool_frame is not None and not model.existFrame(tool_frame):
            bodies = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
            raise KeyError(f"tool_frame {tool_frame!r} is not a frame of the model; expected "
                           f"one of its {len(bodies)} link frames, e.g. {bodies[-4:]}")
        self.model = model
        self.transmission = transmission
        self.effects = tuple(effects)
        for e in self.effects:
            if e.joint not in names:
                raise TransmissionError(f"effect {e!r} names unknown joint {e.joint!r}; "
                                        f"joints are {list(names)}")
        self.name = name or model.name
        self.urdf_path = Path(urdf_path) if urdf_path is not None else None
        self.package_dirs = tuple(Path(p) for p in package_dirs)
        self.tool_frame = tool_frame
        self.joint_names = names
        self.n = model.nv
        self.m = transmission.m
        md = pin.Model(model)
        md.armature = np.asarray(model.armature) + transmission.armature
        self.model_fd = md
        self.data = model.createData()
        self.data_fd = md.createData()

    # ---------------------------------------------------------------- variants
    def with_transmission(self, transmission: Transmission) -> PFVARobot:
        """The same links with another transmission layer (effects are kept)."""
        return PFVARobot(self.model, transmission, effects=self.effects, name=self.name,
                         urdf_path=self.urdf_path, tool_frame=self.tool_frame,
                         package_dirs=self.package_dirs)

    def with_rsf(self, rsf: Any) -> PFVARobot:
        """The same robot with other RSF values; see :meth:`Transmission.with_rsf`."""
        return self.with_transmission(self.transmission.with_rsf(rsf))

    def with_effects(self, effects: Sequence[Any], *, replace: bool = False) -> PFVARobot:
        """The same robot with extra input-side effects added (or replacing the current)."""
        eff = tuple(effects) if replace else self.effects + tuple(effects)
        return PFVARobot(self.model, self.transmission, effects=eff, name=self.name,
                         urdf_path=self.urdf_path, tool_frame=self.tool_frame,
                         package_dirs=self.package_dirs)

    def with_gravity(self, gravity: Sequence[float] | None) -> PFVARobot:
        """A copy with another gravity vector [m/s²] (``None`` or zeros: gravity off)."""
        md = pin.Model(self.model)
        md.gravity = pin.Motion(_gravity(gravity), np.zeros(3))
        return PFVARobot(md, self.transmission, effects=self.effects, name=self.name,
                         urdf_path=self.urdf_path, tool_frame=self.tool_frame,
                         package_dirs=self.package_dirs)

    def check_meshes(self) -> None:
        """Raise ``FileNotFoundError`` naming a mesh of the URDF that cannot be found (call it
        before drawing the robot; dynamics do not need meshes)."""
        if self.urdf_path is not None and self.urdf_path.is_file():
            _check_meshes(self.urdf_path, self.urdf_path.read_text(), list(self.package_dirs),
                          True)

    @property
    def gravity(self) -> np.ndarray:
        """Gravity vector of the link model [m/s²], (3,)."""
        return np.array(self.model.gravity.linear)

    @property
    def input_names(self) -> tuple[str, ...]:
        """Names of the m inputs, ``"<joint>.va"`` etc."""
        return self.transmission.input_names

    def frame_id(self, frame: str | None) -> int:
        """Pinocchio frame id; clear error for an unknown name."""
        name = frame if frame is not None else self.tool_frame
        if name is None:
            raise ValueError("no frame given and the robot has no default tool_frame")
        if not self.model.existFrame(name):
            names = [f.name for f in self.model.frames]
            raise KeyError(f"frame {name!r} is not in the model; frames are {names}")
        return frame_index(self.model, name)

    def __repr__(self) -> str:
        return f"PFVARobot({self.name!r}, n={self.n}, {self.transmission!r})"


def _gravity(gravity: Any) -> np.ndarray:
    """A gravity vector [m/s²] (None: zeros), refused unless 3 finite numbers."""
    try:
        g = np.zeros(3) if gravity is None else np.asarray(gravity, dtype=float)
    except (TypeError, ValueError):
        g = np.full(1, np.nan)
    if g.shape != (3,) or not np.all(np.isfinite(g)):
        raise ValueError(f"gravity = {gravity!r}; expected 3 finite numbers [m/s^2]")
    if np.linalg.norm(g) > 1e3:
        warnings.warn(f"gravity = {g.tolist()}: {np.linalg.norm(g):.3g} m/s^2, beyond any "
                      "planet (Earth's is 9.81 m/s^2): is it in other units?", stacklevel=3)
    return g


def apply_link_effects(model: pin.Model, effects: Sequence[Any]) -> tuple[pin.Model, list[Any]]:
    """A copy of the link model with payloads and inertial changes applied.

    Parameters
    ----------
    model : pinocchio.Model
    effects : sequence of Payload / InertialDelta / GravityTilt
        :class:`~.effects.Payload`, :class:`~.effects.InertialDelta` and
        :class:`~.effects.GravityTilt` (the model's gravity rotated; other kinds raise).

    Returns
    -------
    (model, effects) with each payload's ``joint`` filled in.
    """
    from dataclasses import replace

    if not effects:
        return model, []
    model = pin.Model(model)
    out = []
    for e in effects:
        if e.kind == "payload":
            if not model.existFrame(e.frame):
                raise KeyError(f"payload frame {e.frame!r} is not in the model; frames are "
                               f"{[f.name for f in model.frames]}")
            fr = model.frames[frame_index(model, e.frame)]
            jid = fr.parentJoint
            com = np.array(fr.placement.translation) + np.array(fr.placement.rotation) @ \
                np.asarray(getattr(e, "com", (0.0, 0.0, 0.0)), float)
            model.inertias[jid] = model.inertias[jid] + pin.Inertia(
                float(e.mass), com, np.zeros((3, 3)))
            if not e.joint:
                e = replace(e, joint=model.names[jid])
        elif e.kind == "inertial":
            if not model.existJointName(e.joint):
                raise KeyError(f"inertial effect names unknown joint {e.joint!r}; joints are "
                               f"{list(model.names)[1:]}")
            jid = model.getJointId(e.joint)
            pi = model.inertias[jid].toDynamicParameters() + np.asarray(e.delta, float)
            model.inertias[jid] = pin.Inertia.FromDynamicParameters(pi)
        elif e.kind == "gravity_tilt":
            model.gravity = pin.Motion(e.apply(model.gravity.linear), model.gravity.angular)
        else:
            raise ValueError(f"{e.kind!r} is not a link-model effect; expected payload, "
                             "inertial or gravity_tilt")
        out.append(e)
    return model, out


def default_pfva(rsf: float = 24.27) -> PFVA:
    """A generic PFVA with the prototype's RSF and plausible inertias and efficiencies."""
    return PFVA(rsf=rsf, va=InputSpec(inertia=1e-4, efficiency=0.9, backdrive_efficiency=0.69),
                fa=InputSpec(inertia=5e-3, efficiency=0.98), gear_inertia=0.0146)


def _lock_configuration(model: pin.Model, locked: Mapping[str, float | None], where: str
                        ) -> tuple[list[int], np.ndarray]:
    """Joint ids to lock and the reference configuration (neutral, or the given values)."""
    q = pin.neutral(model)
    ids = []
    for j, v in locked.items():
        if not model.existJointName(j):
            raise KeyError(f"{where}: joint {j!r} to lock is not in the model; joints are "
                           f"{list(model.names)[1:]}")
        jid = model.getJointId(j)
        ids.append(jid)
        if v is None:
            continue
        jm = model.joints[jid]
        v = float(v)
        if not np.isfinite(v):
            raise ValueError(f"{where}: lock value of joint {j!r} = {v!r}; expected a finite "
                             "number [rad or m]")
        if jm.nq == 1:
            lo, hi = model.lowerPositionLimit[jm.idx_q], model.upperPositionLimit[jm.idx_q]
            if lo < hi and not lo - 1e-9 <= v <= hi + 1e-9:
                raise ValueError(f"{where}: lock value of joint {j!r} = {v!r} is outside its "
                                 f"limits; expected a value in [{lo:g}, {hi:g}] [rad or m]")
            q[jm.idx_q] = v
        elif jm.nq == 2 and jm.nv == 1:      # continuous (cos θ, sin θ)
            q[jm.idx_q: jm.idx_q + 2] = (np.cos(v), np.sin(v))
        else:
            raise ValueError(f"{where}: joint {j!r} has {jm.nq} position coordinates; it can "
                             "only be locked at its neutral position (give no value)")
    return ids, q


_UNBOUNDED = 1e12   # stands for ±inf in the URDF text (urdfdom does not read "inf")


def _urdf_problem(root: ET.Element) -> str | None:
    """What urdfdom refuses in a URDF (it only prints it): the first joint whose limits,
    parent or child are missing; None if none is found."""
    links = {ln.get("name") for ln in root.findall("link")}
    for j in root.findall("joint"):
        name, kind = j.get("name"), j.get("type")
        where = f"joint {name!r} ({kind})"
        for end in ("parent", "child"):
            el = j.find(end)
            if el is None or el.get("link") not in links:
                return (f"{where}: <{end} link=...> names no link of the file "
                        f"({None if el is None else el.get('link')!r})")
        if kind in ("revolute", "prismatic"):
            lim = j.find("limit")
            if lim is None:
                return (f"{where} has no <limit>; URDF requires one, with effort= [N·m or N] "
                        "and velocity= [rad/s or m/s], on revolute and prismatic joints")
            gone = [a for a in ("effort", "velocity") if lim.get(a) is None]
            if gone:
                return (f"{where}: <limit> has no {' and no '.join(gone)} attribute; URDF "
                        "requires effort= [N·m or N] and velocity= [rad/s or m/s] (0 is "
                        "accepted)")
    return None


def _pin_model(urdf: Path, root: ET.Element, xml: str | None) -> pin.Model:
    """Pinocchio's model of the URDF (``xml``: edited text), with the reason named when
    urdfdom refuses the file (its own message goes to stderr only)."""
    try:
        return (pin.buildModelFromUrdf(str(urdf)) if xml is None
                else pin.buildModelFromXML(xml))
    except ValueError as e:
        why = _urdf_problem(root)
        raise ValueError(f"{urdf}: not a valid URDF: "
                         + (why if why else str(e))) from None


def _urdf_model(urdf: Path, text: str | None = None) -> tuple[pin.Model, dict[str, str]]:
    """The link model of a URDF with continuous joints as unbounded revolute joints (one
    angle coordinate instead of Pinocchio's (cos, sin) pair: the same dynamics), and the
    URDF type of every joint."""
    # text given: the caller checked it (parse_urdf), root parsed again as it is edited below
    text, root = parse_urdf(urdf) if text is None else (text, ET.fromstring(text))
    types = {j.get("name", ""): j.get("type", "") for j in root.iter("joint")
             if j.get("type") is not None}
    cont = [j for j in root.iter("joint") if j.get("type") == "continuous"]
    if not cont:
        return _pin_model(urdf, root, None), types
    for j in cont:
        j.set("type", "revolute")
        lim = j.find("limit")
        if lim is None:
            lim = ET.SubElement(j, "limit", {"effort": "0", "velocity": "0"})
        lim.set("lower", repr(-_UNBOUNDED))
        lim.set("upper", repr(_UNBOUNDED))
    model = _pin_model(urdf, root, ET.tostring(root, encoding="unicode"))
    lo, hi = np.array(model.lowerPositionLimit), np.array(model.upperPositionLimit)
    for j in cont:
        name = j.get("name", "")
        if model.existJointName(name):
            i = model.joints[model.getJointId(name)].idx_q
            lo[i], hi[i] = -np.inf, np.inf
    model.lowerPositionLimit, model.upperPositionLimit = lo, hi
    return model, types


def frame_index(model: pin.Model, name: str) -> int:
    """Pinocchio frame id of ``name``; where a URDF gives a link and a fixed joint the same
    name (legal: they are separate namespaces; Unitree's Z1 ``gripperStator``), the link's
    frame (``pin.getFrameId`` refuses the ambiguous name)."""
    ids = [i for i, f in enumerate(model.frames) if f.name == name]
    if len(ids) > 1:
        body = [i for i in ids if model.frames[i].type == pin.FrameType.BODY]
        return body[0] if body else ids[0]
    return model.getFrameId(name)


def _reduce(model: pin.Model, ids: list[int], q: np.ndarray) -> pin.Model:
    """``pin.buildReducedModel`` of a model whose frame names may repeat (a link and a fixed
    joint of one name: Pinocchio's reduction looks frames up by name and refuses)."""
    names = [f.name for f in model.frames]
    dup = {n for n in names if names.count(n) > 1}
    if not dup:
        return pin.buildReducedModel(model, ids, q)
    model = pin.Model(model)
    tag = "\x1fpfva-frame-"
    for i, f in enumerate(model.frames):
        if f.name in dup:
            f.name = f"{f.name}{tag}{i}"
    red = pin.buildReducedModel(model, ids, q)
    for f in red.frames:
        if tag in f.name:
            f.name = f.name.split(tag, 1)[0]
    return red


def _build_model(urdf: Path, locked: Mapping[str, float | None], text: str | None = None
                 ) -> pin.Model:
    model, _ = _urdf_model(urdf, text)
    if locked:
        ids, q = _lock_configuration(model, locked, str(urdf))
        model = _reduce(model, ids, q)
    return model


def is_prismatic(model: Any, joint: str) -> bool:
    """True when the Pinocchio joint ``joint`` of ``model`` is prismatic (any axis, or
    unaligned): its torques are forces [N] and its positions lengths [m]. False for an
    unknown joint, and for an object that is not a Pinocchio model (taken as revolute)."""
    try:
        jid = model.getJointId(joint)
        if jid >= model.njoints:
            return False
        sn = model.joints[jid].shortname()
    except Exception:  # noqa: BLE001 - not a pinocchio model: revolute
        return False
    return "Prismatic" in sn or bool(re.fullmatch(r"JointModelP[XYZ]", sn))


def urdf_joints(urdf: str | Path) -> list[tuple[str, str, int, int]]:
    """The movable joints of a URDF as :func:`load_urdf` models them: ``(name, kind, nq,
    nv)``, kind the URDF type (``"revolute"``, ``"prismatic"``, ``"continuous"`` — modelled
    as an unbounded revolute joint, nq = nv = 1 — ``"floating"``, ``"planar"``)."""
    with warnings.catch_warnings():   # load_urdf says what is doubtful; this lists joints
        warnings.simplefilter("ignore")
        model, types = _urdf_model(Path(urdf))
    return [(model.names[i], types.get(model.names[i], model.joints[i].shortname()),
             model.joints[i].nq, model.joints[i].nv) for i in range(1, model.njoints)]


def _as_lock_map(locked: Sequence[str] | Mapping[str, float | None]) -> dict[str, float | None]:
    if isinstance(locked, Mapping):
        return dict(locked)
    if isinstance(locked, str):
        return {locked: None}
    return dict.fromkeys(locked)


def load_urdf(urdf: str | Path, transmissions: str | Path | Transmission | Mapping[str, Any]
              | None = None, *, locked_joints: Sequence[str] | Mapping[str, float | None] = (),
              default: Any = None, package_dirs: Sequence[str | Path] = (),
              check_meshes: bool | str = "warn",
              gravity: Sequence[float] | None = None, tool_frame: str | None = None,
              name: str | None = None) -> PFVARobot:
    """Load any URDF robot with a transmission layer.

    Parameters
    ----------
    urdf : path
        The URDF file.
    transmissions : path to a TOML spec, Transmission, mapping joint → spec, or None
        ``None`` reads the URDF's own ``<transmission>`` elements.
    locked_joints : sequence of str, or mapping joint → value (or None)
        Joints held fixed (e.g. gripper fingers, wheels): at their neutral position, or at
        the given angle [rad] / position [m] (a continuous joint at that angle).
    default : PFVA or Gear, optional
        Spec for joints that neither the URDF nor the spec covers; without it, such joints
        raise. Joints driven by a URDF transmission type that is not modelled
        (``DifferentialTransmission``, vendor reducers ...) are named in one warning and
        get ``default``, or a joint-side direct drive (measured torque = joint torque).
    package_dirs : sequence of paths
        Where ``package://`` meshes are looked up.
    check_meshes : bool or "warn"
        Missing mesh files: warn in one line ("warn", the default: meshes do not matter for
        dynamics), raise ``FileNotFoundError`` naming the first (True; what drawing the
        robot needs, see :meth:`PFVARobot.check_meshes`) or skip the check (False).
    gravity : 3 floats, optional
        Overrides Pinocchio's default (0, 0, −9.81) [m/s²].
    tool_frame : str, optional
        Default task frame.

    Returns
    -------
    PFVARobot
    """
    text, _ = parse_urdf(urdf)
    urdf = Path(urdf)
    if check_meshes not in (True, False, "warn", "raise"):
        raise ValueError(f"check_meshes = {check_meshes!r}; expected True or 'raise', 'warn' "
                         "or False")
    if isinstance(package_dirs, (str, Path)):
        package_dirs = [package_dirs]
    for d in package_dirs:
        if not Path(d).is_dir():
            raise FileNotFoundError(f"package_dirs: {str(d)!r} is not a folder; expected "
                                    "folders holding the URDF's mesh packages")
    if check_meshes:
        _check_meshes(urdf, text, [Path(p) for p in package_dirs], check_meshes)
    locked_map = _as_lock_map(locked_joints)
    model = _build_model(urdf, locked_map, text)
    mimic = {j.get("name"): j.find("mimic").get("joint") for j in ET.fromstring(text).iter("joint")
             if j.find("mimic") is not None and model.existJointName(j.get("name", ""))}
    if mimic:
        warnings.warn(f"{urdf.name}: joint(s) with <mimic> are modelled as independent joints "
                      "(their own transmission, torque and motion): "
                      + ", ".join(f"{k} (mimics {v})" for k, v in mimic.items())
                      + "; lock them (locked_joints, pfva diagnose --lock J) if they only "
                      "follow another joint", stacklevel=2)
    if gravity is not None:
        model.gravity = pin.Motion(_gravity(gravity), np.zeros(3))
    joints = [model.names[i] for i in range(1, model.njoints)]
    effects: list[Any] = []
    offsets: dict[str, float] = {}
    if isinstance(transmissions, Transmission):
        tr = transmissions
    else:
        unmodelled: dict[str, list[str]] = {}
        if transmissions is None:
            specs, offsets = read_urdf_transmissions(urdf, text=text, unmodelled=unmodelled)
            specs = {k: v for k, v in specs.items() if k not in locked_map}
            # a ROS URDF often keeps the <transmission> of a joint it made fixed (Kinova's
            # fingers) or left out (TALOS's one-arm file): it drives nothing; one warning
            types = {j.get("name", ""): j.get("type") for j in ET.fromstring(text).iter("joint")
                     if j.get("type") is not None}
            idle = {k: types.get(k) or "not in the URDF" for k in specs
                    if k not in joints and types.get(k) in (None, "fixed")}
            if idle:
                warnings.warn(f"{urdf.name}: ignoring the <transmission> element(s) of "
                              f"joint(s) that do not move: "
                              + ", ".join(f"{k} ({v})" for k, v in idle.items()), stacklevel=2)
                specs = {k: v for k, v in specs.items() if k not in idle}
            unmodelled = {t: [j for j in js if j in joints] for t, js in unmodelled.items()}
            unmodelled = {t: js for t, js in unmodelled.items() if js}
            if unmodelled:
                warnings.warn(describe_unmodelled(unmodelled, urdf.name), stacklevel=2)
                side = default if default is not None else Gear(1.0, InputSpec(inertia=0.0))
                for js in unmodelled.values():
                    for j in js:
                        specs.setdefault(j, side)
        elif isinstance(transmissions, Mapping):
            specs = dict(transmissions)
        elif not isinstance(transmissions, (str, Path)):
            raise TypeError(f"transmissions = {transmissions!r}; expected a TOML spec's path, "
                            "a Transmission, a mapping joint -> PFVA/Gear, or None")
        else:
            tr0, effects = read_toml(transmissions)
            for e in effects:   # an input's inertia: into the transmission
                if e.kind == "input_inertia":
                    tr0 = e.apply(tr0)
            specs = dict(tr0.specs)
            offsets = dict(zip(tr0.joint_names, tr0.offset))
            # a saved model: link changes go into the link model; ratio entries are only a
            # record (the spec's transmission already carries them)
            from .effects.model_level import LINK_KINDS

            model, _ = apply_link_effects(model, [e for e in effects if e.kind in LINK_KINDS])
            # a torque reading's gain belongs to the measurement (pfva_dyn.diagnose.load_model
            # keeps it), not to the robot's dynamics
            effects = [e for e in effects
                       if e.kind not in LINK_KINDS + ("ratio", "torque_gain", "input_inertia")]
        for k in list(specs):
            if k in locked_map:
                del specs[k]
        unknown = [k for k in specs if k not in joints]
        if unknown:
            raise TransmissionError(f"transmission spec names joint(s) {unknown} that the URDF "
                                    f"{urdf.name} does not have; its joints are {joints}")
        missing = [j for j in joints if j not in specs]
        if missing:
            if default is None:
                raise TransmissionError(f"{urdf.name}: no transmission for joint(s) {missing}; "
                                        "give a spec for each, or default=PFVA(...)/Gear(...)")
            for j in missing:
                specs[j] = default
        tr = Transmission(joints, specs, {k: v for k, v in offsets.items() if k in joints})
    if not joints:
        raise ValueError(f"URDF {str(urdf)!r} has no moving joint"
                         + (f" left after locking {sorted(locked_map)}" if locked_map else "")
                         + "; expected at least one revolute, continuous or prismatic joint")
    robot = PFVARobot(model, tr, effects=effects, name=name or urdf.stem, urdf_path=urdf,
                      tool_frame=tool_frame, package_dirs=package_dirs)
    _warn_singular(model, tr, urdf.name)   # a model PFVARobot accepted (1-DOF joints)
    return robot


def _warn_singular(model: pin.Model, tr: Transmission, where: str) -> None:
    """Warn when the input-space mass matrix Gᵀ M G + Π at the neutral position is singular:
    a joint that moves no mass (massless links beyond it) through a drive without inertia."""
    M = pin.crba(model, model.createData(), pin.neutral(model))
    with np.errstate(all="ignore"):   # absurd URDF numbers are warned of by parse_urdf
        A = tr.G.T @ (0.5 * (M + M.T)) @ tr.G + tr.Pi
    if not np.all(np.isfinite(A)):
        return
    scale = max(float(np.max(np.abs(np.diag(A)))), 1e-300)
    if np.linalg.eigvalsh(A)[0] > 1e-12 * scale:
        return
    idle = [tr.input_names[k] for k in range(A.shape[0]) if A[k, k] <= 1e-12 * scale]
    warnings.warn(f"{where}: the mass matrix is singular at the neutral position"
                  + (f" (input(s) {', '.join(idle)} move no inertia: massless links beyond "
                     "the joint and a drive without rotor or gear inertia)" if idle else "")
                  + ": forward dynamics and simulation are undefined (inverse dynamics and "
                  "diagnosis are not); expected a mass on the links or an inertia on the "
                  "drive", stacklevel=3)


def example_robot(name: str, transmissions: Any = None, *, default: Any = None,
                  locked_joints: Sequence[str] | None = None) -> PFVARobot:
    """An example-robot-data robot by name, with a transmission layer (a PFVA on every joint
    unless said otherwise).

    The robot a name means in the commands (the URDF's own transmissions, joint-side direct
    drives elsewhere) is :func:`pfva_dyn.model.resolve_robot`; this loader is for building a
    robot with other transmissions.

    Parameters
    ----------
    name : str
        One of :data:`EXAMPLE_ROBOTS` (``"ur3"``, ``"ur5"``, ``"ur5_limited"``, ``"ur10"``,
        ``"panda"``, ``"xarm7"``, ``"z1"``), or a path under ``robots/`` of the
        example-robot-data share folder.
    transmissions : see :func:`load_urdf`
        Default: every joint gets ``default`` (or :func:`default_pfva`).
    locked_joints : sequence of str, optional
        Default: the robot's grippers (the Panda's two finger joints).
    """
    if not isinstance(name, str):
        raise TypeError(f"example_robot: name = {name!r}; expected one of "
                        f"{sorted(EXAMPLE_ROBOTS)} or a path like "
                        "'ur_description/urdf/ur5_robot.urdf'")
    root = example_robot_data_dir()
    if name in EXAMPLE_ROBOTS:
        rel, locked, tool = EXAMPLE_ROBOTS[name]
    elif name.endswith(".urdf"):
        rel, locked, tool = name, (), None
    else:
        raise KeyError(f"unknown example robot {name!r}; known: {sorted(EXAMPLE_ROBOTS)} or a "
                       "path like 'ur_description/urdf/ur5_robot.urdf'")
    urdf = root / "robots" / rel
    if transmissions is None and default is None:
        default = default_pfva()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_urdf(urdf, transmissions if transmissions is not None else {},
                         default=default,
                         locked_joints=locked if locked_joints is None else locked_joints,
                         package_dirs=[root.parent, root / "robots"], tool_frame=tool,
                         name=name if name in EXAMPLE_ROBOTS else Path(rel).stem)


def random_pfva_transmission(joint_names: Sequence[str], rng: np.random.Generator, *,
                             rsf_range: tuple[float, float] = (1.0, 300.0),
                             negative: bool = True) -> Transmission:
    """A random all-PFVA layer (RSF log-uniform, random SPD Π_M blocks) for tests and
    benchmarks."""
    specs = {}
    for j in joint_names:
        r = float(np.exp(rng.uniform(np.log(rsf_range[0] + 0.05), np.log(rsf_range[1]))))
        if negative and rng.random() < 0.3:
            r = -max(r, 1.2)
        ivv, iff = rng.uniform(1e-5, 1e-2, 2)
        ivf = rng.uniform(-0.9, 0.9) * np.sqrt(ivv * iff)
        specs[j] = PFVA(rsf=r, va=InputSpec(inertia=float(rng.uniform(1e-5, 1e-3)),
                                            backend_ratio=float(rng.choice([1.0, 0.4383])),
                                            efficiency=0.9, backdrive_efficiency=0.7),
                        fa=InputSpec(inertia=float(rng.uniform(1e-4, 5e-2)), efficiency=0.98),
                        gear_train=(float(ivv), float(ivf), float(iff)))
    return Transmission(joint_names, specs)


__all__ += ["random_pfva_transmission", "Gear", "apply_link_effects"]
