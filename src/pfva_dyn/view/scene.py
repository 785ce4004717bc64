"""The robot in a meshcat scene: geometry, base orientation, camera, scene recording.

The robot is drawn by Pinocchio's own :class:`pinocchio.visualize.MeshcatVisualizer` from
the URDF's visual geometry (meshes found through the robot's package directories, the
example-robot-data share folder, or the URDF's folder). A robot without visual geometry
(a chain built in code, a URDF with no ``<visual>``) gets primitive visuals: a cylinder
along each joint axis and a rod from each joint to the next.

Scenes are built against a :class:`meshcat.Visualizer`. For files and for the command-line
server the visualizer's window is a :class:`SceneRecorder`, which keeps every command in
meshcat's own scene tree (the structure meshcat's server keeps) instead of sending it to a
server process: the same tree becomes a static HTML page (:func:`pfva_dyn.view.html.
static_page`) or is served by an in-process meshcat bridge (:func:`pfva_dyn.view.server.
serve`).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

__all__ = ["SceneRecorder", "RobotGeometry", "robot_geometry", "base_rotation", "Camera",
           "frame_camera", "ROBOT_NODE"]

ROBOT_NODE = "pfva/robot"
"""Meshcat path of the robot's visuals (Pinocchio's ``rootNodeName``)."""


class SceneRecorder:
    """A meshcat window that records commands into meshcat's scene tree.

    It takes the place of :class:`meshcat.visualizer.ViewerWindow` in
    ``meshcat.Visualizer(window=SceneRecorder())``: no server, no port, no browser. The
    tree has meshcat's server semantics (a node keeps its object, properties, transform and
    animation as msgpack blobs; ``delete`` removes a subtree), so it can be written as a
    static page or served to browsers (:class:`pfva_dyn.view.server.SceneServer`).
    """

    def __init__(self) -> None:
        from meshcat.servers.tree import SceneTree

        self._new_tree = SceneTree
        self.tree = SceneTree()
        self.web_url: str | None = None
        self.server_proc = None
        self.listeners: list[Any] = []
        """Callables given each new command's msgpack blob (a live server forwards them)."""

    def send(self, command: Any) -> None:
        """Record one meshcat command (``SetObject``, ``SetTransform``, ``SetProperty``,
        ``SetAnimation``, ``Delete`` or a lowered Pinocchio mesh object)."""
        import umsgpack
        from meshcat.servers.tree import find_node

        data = command.lower()
        kind = data["type"]
        path = [p for p in data.get("path", "").split("/") if p]
        blob = umsgpack.packb(data)
        if kind == "set_object":
            node = find_node(self.tree, path)
            node.object = blob
            node.properties = []
        elif kind == "set_transform":
            find_node(self.tree, path).transform = blob
        elif kind == "set_property":
            find_node(self.tree, path).properties.append(blob)
        elif kind == "set_animation":
            find_node(self.tree, path).animation = blob
        elif kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = self._new_tree()
        else:
            raise ValueError(f"meshcat command type {kind!r} cannot be recorded; expected "
                             "set_object, set_transform, set_property, set_animation or delete")
        for listener in self.listeners:
            listener(blob)

    def commands(self) -> list[bytes]:
        """All recorded commands as msgpack blobs, in replay order: per node object,
        properties, transform (parents before children), then the animations."""
        from meshcat.servers.tree import walk

        out: list[bytes] = []
        animations: list[bytes] = []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
            if node.animation is not None:
                animations.append(node.animation)
        # animations bind to the objects that exist when they load: meshcat's own replay
        # (root first) would bind them before set_object replaces those objects
        return out + animations

    def get_scene(self) -> str:
        """The recorded scene as a standalone HTML page (what ``Visualizer.static_html()``
        returns)."""
        from .html import static_page

        return static_page(self.commands())

    def get_image(self) -> Any:  # pragma: no cover - needs a browser
        raise RuntimeError("a recorded scene has no browser to capture from; export it with "
                           "export_html and take a screenshot with a browser")


# ------------------------------------------------------------------------- geometry
@dataclass
class RobotGeometry:
    """The link model and its visual geometry, joint for joint like ``robot.model``.

    Attributes
    ----------
    model : pinocchio.Model
        ``robot.model`` (the kinematics used for drawing).
    visual : pinocchio.GeometryModel
    source : str
        ``"urdf"`` or ``"primitive"``.
    """

    model: pin.Model
    visual: pin.GeometryModel
    source: str


def _package_dirs(robot: Any) -> list[str]:
    from ..model import mesh_package_dirs

    return [str(d) for d in mesh_package_dirs(getattr(robot, "urdf_path", None),
                                              getattr(robot, "package_dirs", ()))]


def _urdf_visuals(robot: Any) -> pin.GeometryModel | None:
    """The URDF's visual geometry on ``robot.model`` itself: locked joints are then drawn at
    the values they were locked at (not at neutral), and a URDF whose link and fixed joint
    share a name is read (``buildReducedModel`` refuses its frames); None when the model's
    links are not the URDF's."""
    urdf = getattr(robot, "urdf_path", None)
    if urdf is None or not Path(urdf).is_file():
        return None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return pin.buildGeomFromUrdf(robot.model, str(urdf), pin.GeometryType.VISUAL,
                                         package_dirs=_package_dirs(robot))
    except (ValueError, RuntimeError):     # links of the URDF missing from the model
        return None


def _primitive_visuals(model: pin.Model) -> pin.GeometryModel:
    """A cylinder along each joint axis and a rod from each joint to its children."""
    import coal

    data = model.createData()
    q0 = pin.neutral(model)
    pin.forwardKinematics(model, data, q0)
    reach = max([np.linalg.norm(data.oMi[j].translation) for j in range(model.njoints)]
                + [0.1])
    r = 0.03 * reach
    geom = pin.GeometryModel()
    grey = np.array([0.6, 0.6, 0.65, 1.0])
    orange = np.array([0.9, 0.5, 0.1, 1.0])
    for j in range(1, model.njoints):
        axis = _joint_axis_local(model, j)
        R = _rotation_z_to(axis)
        obj = pin.GeometryObject(f"{model.names[j]}_joint", j, pin.SE3(R, np.zeros(3)),
                                 coal.Cylinder(1.4 * r, 3.0 * r))
        obj.meshColor = grey
        geom.addGeometryObject(obj)
    for j in range(1, model.njoints):
        p = model.jointPlacements[j].translation
        length = float(np.linalg.norm(p))
        parent = model.parents[j]
        if length < 1e-9:
            continue
        R = _rotation_z_to(p / length)
        obj = pin.GeometryObject(f"{model.names[j]}_rod", parent, pin.SE3(R, p / 2),
                                 coal.Cylinder(r, length))
        obj.meshColor = orange
        geom.addGeometryObject(obj)
    return geom


def robot_geometry(robot: Any, *, primitive: bool | None = None) -> RobotGeometry:
    """The visual geometry of a robot.

    Parameters
    ----------
    robot : PFVARobot
    primitive : bool, optional
        Force primitive visuals (True) or the URDF's (False; raises when it has none).
        Default: the URDF's visuals if it has any, else primitives.
    """
    geom = None if primitive else _urdf_visuals(robot)
    if primitive is False and (geom is None or geom.ngeoms == 0):
        raise ValueError(f"robot {getattr(robot, 'name', robot)!r} has no URDF visual geometry "
                         f"(urdf_path = {getattr(robot, 'urdf_path', None)}); use "
                         "primitive=True or None")
    if geom is None or geom.ngeoms == 0:
        return RobotGeometry(robot.model, _primitive_visuals(robot.model), "primitive")
    return RobotGeometry(robot.model, geom, "urdf")


def _joint_axis_local(model: pin.Model, j: int) -> np.ndarray:
    """Unit motion axis of 1-DOF joint ``j`` in its own frame (angular, else linear)."""
    data = model.createData()
    q = pin.neutral(model)
    pin.computeJointJacobians(model, data, q)
    # (6, nv); a one-joint model's comes back from Eigen as a flat (6,) array
    J = np.asarray(pin.getJointJacobian(model, data, j, pin.ReferenceFrame.LOCAL)).reshape(
        6, model.nv)
    col = J[:, model.joints[j].idx_v]
    a = col[3:] if np.linalg.norm(col[3:]) > 1e-12 else col[:3]
    n = np.linalg.norm(a)
    return a / n if n > 0 else np.array([0.0, 0.0, 1.0])


def _rotation_z_to(v: np.ndarray) -> np.ndarray:
    """A rotation taking +z onto the unit vector ``v``."""
    return _rotation_between(np.array([0.0, 0.0, 1.0]), v)


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    c = float(a @ b)
    if c > 1 - 1e-12:
        return np.eye(3)
    if c < -1 + 1e-12:
        perp = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(perp) < 1e-6:
            perp = np.cross(a, [0.0, 1.0, 0.0])
        perp /= np.linalg.norm(perp)
        return 2 * np.outer(perp, perp) - np.eye(3)
    return pin.Quaternion.FromTwoVectors(a, b).matrix()


def base_rotation(gravity: Sequence[float]) -> np.ndarray:
    """Rotation (3, 3) from the robot's world to the viewer's (z up): gravity points down.

    The planar 3R arm (gravity −y) stands upright with its x axis kept; a robot with
    Pinocchio's default gravity −z is not rotated; zero gravity leaves the frame as is.
    """
    g = np.asarray(gravity, dtype=float)
    if g.shape != (3,) or not np.all(np.isfinite(g)):
        raise ValueError(f"gravity = {gravity!r}; expected 3 finite numbers [m/s^2]")
    if np.linalg.norm(g) < 1e-12:
        return np.eye(3)
    return _rotation_between(g, np.array([0.0, 0.0, -1.0]))


# ------------------------------------------------------------------------- camera
@dataclass
class Camera:
    """Where the default meshcat camera looks from.

    Attributes
    ----------
    position : (3,) camera position in viewer coordinates (z up) [m]; the camera looks at
        the viewer origin, where the scene is centred.
    center : (3,) the point of the robot's world placed at the viewer origin [m].
    fov : vertical field of view [deg] (meshcat's default camera, 75).
    """

    position: np.ndarray
    center: np.ndarray
    fov: float = 75.0

    def view_basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(right, up, forward) unit vectors of the camera in viewer coordinates."""
        fwd = -self.position / np.linalg.norm(self.position)
        z = np.array([0.0, 0.0, 1.0])
        right = np.cross(fwd, z)
        if np.linalg.norm(right) < 1e-9:
            right = np.array([1.0, 0.0, 0.0])
        right /= np.linalg.norm(right)
        up = np.cross(right, fwd)
        return right, up, fwd

    def project(self, points: np.ndarray, width: int, height: int) -> np.ndarray:
        """Pixel coordinates (N, 2) (x right, y down) of viewer points (N, 3) in a
        ``width`` × ``height`` page."""
        right, up, fwd = self.view_basis()
        d = np.asarray(points, dtype=float) - self.position
        zc = d @ fwd
        f = 0.5 * height / np.tan(np.deg2rad(self.fov) / 2)
        x = width / 2 + f * (d @ right) / zc
        y = height / 2 - f * (d @ up) / zc
        return np.stack([x, y], axis=1)

    def threejs_position(self) -> list[float]:
        """The camera position in meshcat's rotated camera frame (x, z, −y)."""
        p = self.position
        return [float(p[0]), float(p[2]), float(-p[1])]


def frame_camera(points: np.ndarray, *, aspect: float = 4 / 3, fov: float = 75.0,
                 margin: float = 1.5, shift: float = 0.0) -> tuple[Camera, np.ndarray]:
    """A camera that frames viewer points (N, 3).

    Points spread in a plane (a planar arm) are seen along the plane's normal; otherwise
    from the front-right, slightly above. ``shift`` moves the points right by that fraction
    of the page width. Returns the camera and the centre (3,) that the scene must be
    translated by (−centre) to sit at the viewer origin.
    """
    P = np.asarray(points, dtype=float).reshape(-1, 3)
    lo, hi = P.min(0), P.max(0)
    center = (lo + hi) / 2
    X = P - center
    _, s, vt = np.linalg.svd(X, full_matrices=False) if len(P) > 2 else (None, [1, 1, 1],
                                                                          np.eye(3))
    if len(s) == 3 and s[2] < 1e-3 * max(s[0], 1e-12) and abs(vt[2][2]) < 0.5:
        view = vt[2] / np.linalg.norm(vt[2])
        view = view if view[1] < 0 else -view          # look from −y towards +y
    else:
        view = np.array([0.75, -1.0, 0.45])
        view /= np.linalg.norm(view)
    cam = Camera(view, center, fov)
    right, up, _ = cam.view_basis()
    half_w = max(float(np.abs(X @ right).max(initial=0.0)), 0.05)
    half_h = max(float(np.abs(X @ up).max(initial=0.0)), 0.05)
    depth = float(np.abs(X @ view).max(initial=0.0))
    t = np.tan(np.deg2rad(fov) / 2)
    dist = margin * max(half_h / t, half_w / (t * aspect * (1 - 2 * shift))) + depth
    center = center - right * shift * 2 * dist * t * aspect
    return Camera(view * dist, center, fov), center
