"""One meaning per robot name: :func:`resolve_robot`, used by every command and by Python.

A robot is named by

* ``"arm3r"`` (also ``"planar3r"``, ``"3r"``): the planar 3R arm of Appendix D with the
  PFVAs of design case 3 (:func:`pfva_dyn.model.arm3r.robot`);
* an example-robot-data name (:data:`~pfva_dyn.model.EXAMPLE_ROBOTS`: ``"panda"``,
  ``"ur5"`` ...): that robot's URDF as it ships, its grippers locked;
* a URDF file.

Its transmissions are the robot's own unless ``transmissions`` says otherwise: for a URDF
(a file or an example robot) its ``<transmission>`` elements and a joint-side direct drive
on every other joint, so ``"panda"`` is the real Panda whose logs carry joint-side torques
(``J.tau``). ``"pfva"`` puts the default PFVA (:func:`~pfva_dyn.model.default_pfva`) on every
joint that has no PFVA, ``"direct"`` a joint-side direct drive on every joint, and a TOML
path the spec it holds.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from . import arm3r
from .robot import EXAMPLE_ROBOTS, PFVARobot, default_pfva, example_robot_data_dir, load_urdf
from .transmission import PFVA, Gear, InputSpec, Transmission

__all__ = ["resolve_robot", "robot_names", "ARM3R_NAMES", "with_pfvas"]

ARM3R_NAMES = ("arm3r", "planar3r", "3r")


def robot_names() -> list[str]:
    """The robot names :func:`resolve_robot` knows besides URDF files (sorted, then
    ``"arm3r"``)."""
    return sorted(EXAMPLE_ROBOTS) + ["arm3r"]


def _direct() -> Gear:
    return Gear(1.0, InputSpec(inertia=0.0))


def resolve_robot(name: str | Path, transmissions: str | Path | None = None, *,
                  locked: Mapping[str, float | None] | None = None,
                  package_dirs: Sequence[str | Path] = (),
                  gravity: Sequence[float] | None = None,
                  tool_frame: str | None = None) -> PFVARobot:
    """The robot a name means, with its transmissions (see the module docstring).

    Parameters
    ----------
    name : str or path
        ``"arm3r"``, an example-robot-data name (:func:`robot_names`) or a URDF file.
    transmissions : str or path, optional
        ``None`` (the robot's own), ``"pfva"``, ``"direct"`` or a TOML spec file.
    locked : mapping joint → value [rad or m] (None: neutral), optional
        Joints of a URDF file held fixed (named robots come with their own locks).
    package_dirs : sequence of paths
        Where a URDF file's ``package://`` meshes are looked up.
    gravity : 3 floats, optional
        Gravity in the URDF's world frame [m/s²]; default the robot's (Pinocchio's
        (0, 0, −9.81), the 3R arm's (0, −9.81, 0)).
    tool_frame : str, optional
        Task frame; default the named robot's (none for a URDF file).

    Returns
    -------
    PFVARobot

    Raises
    ------
    ValueError
        For an unknown name (the message lists the known ones) or locks on a named robot.
    FileNotFoundError
        For a URDF or TOML path that does not exist.
    """
    key = str(name)
    p = Path(key)
    lk = dict(locked or {})
    if transmissions is not None and str(transmissions) not in ("pfva", "direct") and \
            not Path(transmissions).is_file():
        raise FileNotFoundError(f"transmissions {str(transmissions)!r}: no such TOML file; "
                                "give a TOML spec, 'pfva' (a PFVA on every joint) or 'direct' "
                                "(joint-side direct drives)")
    kw: dict[str, Any] = {"check_meshes": False}
    if key in ARM3R_NAMES:
        urdf = arm3r.urdf_path()
        kw.update(gravity=arm3r.GRAVITY, tool_frame="tool",
                  name="planar3r-case3" if transmissions is None else "planar3r")
        own: Any = arm3r.transmission(3)
        default: Any = None
    elif key in EXAMPLE_ROBOTS:
        rel, grippers, tool = EXAMPLE_ROBOTS[key]
        root = example_robot_data_dir()
        urdf = root / "robots" / rel
        kw.update(locked_joints=grippers, package_dirs=[root.parent, root / "robots"],
                  tool_frame=tool, name=key)
        own, default = None, _direct()
    elif p.suffix.lower() == ".urdf" or p.is_file():
        if not p.is_file():
            raise FileNotFoundError(f"robot {key!r}: URDF not found")
        urdf = p
        kw.update(locked_joints=lk, package_dirs=list(package_dirs), tool_frame=tool_frame)
        own, default = None, _direct()
    else:
        raise ValueError(f"robot {key!r} is neither a URDF file nor one of {robot_names()}")
    if lk and urdf is not p:
        raise ValueError(f"locking joints applies to a URDF file; robot {key!r} comes with "
                         "its own locks (give its URDF file to lock others)")
    if tool_frame is not None:
        kw["tool_frame"] = tool_frame
    if gravity is not None:   # before a saved model's tilt (applied to the gravity given)
        kw["gravity"] = gravity
    with warnings.catch_warnings():
        if urdf is not p:      # a shipped robot's URDF warns about nothing the user can mend
            warnings.simplefilter("ignore")
        if transmissions is None or str(transmissions) in ("pfva", "direct"):
            rob = load_urdf(urdf, own, default=default, **kw)
        else:
            rob = load_urdf(urdf, transmissions, default=_direct(), **kw)
    if str(transmissions) == "pfva":
        rob = with_pfvas(rob, rob.joint_names)
    elif str(transmissions) == "direct":
        tr = rob.transmission
        rob = rob.with_transmission(Transmission(tr.joint_names, dict.fromkeys(
            tr.joint_names, _direct()), dict(zip(tr.joint_names, tr.offset))))
    return rob


def with_pfvas(robot: PFVARobot, joints: Sequence[str], pfva: PFVA | None = None
               ) -> PFVARobot:
    """``robot`` with a PFVA on each of ``joints`` that has none (``pfva``, default
    :func:`~pfva_dyn.model.default_pfva`); its other joints keep their specs.

    This is what an RSF study does to the joints it varies.
    """
    specs = dict(robot.transmission.specs)
    unknown = [j for j in joints if j not in specs]
    if unknown:
        raise ValueError(f"joint(s) {unknown} are not joints of robot {robot.name!r}; its "
                         f"joints are {list(robot.joint_names)}")
    todo = [j for j in joints if not isinstance(specs[j], PFVA)]
    if not todo:
        return robot
    every = pfva if pfva is not None else default_pfva()
    specs.update(dict.fromkeys(todo, every))
    tr = robot.transmission
    return robot.with_transmission(Transmission(tr.joint_names, specs,
                                                dict(zip(tr.joint_names, tr.offset))))
