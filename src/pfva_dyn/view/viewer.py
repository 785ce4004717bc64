"""Play PFVA robots back in meshcat: :func:`show` (a live viewer) and :func:`export_html`.

Both build the same scene: the robot drawn by Pinocchio's ``MeshcatVisualizer``, the
overlays of :mod:`pfva_dyn.view.overlays`, and a meshcat animation (the viewer's
"Animations" panel: play, pause, reset, a time scrubber and a time scale). The animation
runs at real time by default (``speed`` scales it: 2 plays twice as fast).

Example
-------
>>> from pfva_dyn import arm3r, view
>>> from pfva_dyn.studies import run_finishing_task
>>> view.export_html(arm3r.robot(3), run_finishing_task(3), "finishing.html")  # doctest: +SKIP
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from .._atomic import check_writable
from .._validate import real
from .html import import_meshcat, live_page, static_page, write_atomic
from .overlays import COLORS, LEGEND_CSS, MODE_COLORS, OverlayStyle, legend_html
from .playback import Playback, playback
from .scene import (
    ROBOT_NODE,
    Camera,
    RobotGeometry,
    SceneRecorder,
    base_rotation,
    frame_camera,
    robot_geometry,
)

__all__ = ["Scene", "build_scene", "recorded_scene", "show", "export_html", "Viewer"]

_OV = "pfva/overlays"


@dataclass
class Scene:
    """A built scene: what was drawn and where (for tests and screenshots).

    Attributes
    ----------
    vis : meshcat.Visualizer
    viz : pinocchio.visualize.MeshcatVisualizer
    robot, playback : what is shown
    frames : (K,) sample indices of the animation frames
    frame_times : (K,) animation time of each frame [s]
    camera : Camera
    rotation : (3, 3) robot world → viewer rotation (before centring)
    refs : bar scales per input {"torque": (m,), "speed": (m,)}
    legend : the legend's HTML
    """

    vis: Any
    viz: Any
    robot: Any
    playback: Playback
    frames: np.ndarray
    frame_times: np.ndarray
    camera: Camera
    rotation: np.ndarray
    refs: dict[str, np.ndarray] = field(default_factory=dict)
    legend: str = ""
    geometry_source: str = ""

    def to_viewer(self, p_world: np.ndarray) -> np.ndarray:
        """Robot-world points (N, 3) in viewer coordinates (the scene is centred)."""
        return np.asarray(p_world, float) @ self.rotation.T - self.camera.center

    def joint_positions(self, k: int) -> np.ndarray:
        """Robot-world positions (n + 1, 3) of the base and every joint at sample ``k``, plus
        the tool frame's when there is one (appended)."""
        model, data = self.robot.model, self.robot.data
        pin.framesForwardKinematics(model, data, self.playback.theta[k])
        pts = [data.oMi[j].translation.copy() for j in range(model.njoints)]
        if self.playback.tool_frame is not None:
            pts.append(data.oMf[self.robot.frame_id(self.playback.tool_frame)].translation
                       .copy())
        return np.array(pts)

    def sample_at(self, time: float) -> int:
        """The sample shown at animation time ``time`` [s]."""
        i = int(np.searchsorted(self.frame_times, time + 1e-9, side="right")) - 1
        return int(self.frames[max(i, 0)])


def _frames(t: np.ndarray, fps: float, max_frames: int, speed: float) -> np.ndarray:
    """Sample indices for animation frames: evenly in time, at most ``max_frames``."""
    if len(t) == 1:
        return np.zeros(1, dtype=int)
    dur = (t[-1] - t[0]) / speed
    K = int(min(max(2, np.ceil(dur * fps) + 1), max_frames, len(t)))
    want = np.linspace(t[0], t[-1], K)
    idx = np.clip(np.searchsorted(t, want), 0, len(t) - 1)
    prev = np.clip(idx - 1, 0, len(t) - 1)
    idx = np.where(np.abs(t[prev] - want) < np.abs(t[idx] - want), prev, idx)
    return np.unique(idx)


def _mat(R: np.ndarray | None = None, p: Any = None) -> np.ndarray:
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if p is not None:
        T[:3, 3] = p
    return T


def _refs(x: np.ndarray | None, m: int) -> np.ndarray:
    if x is None:
        return np.zeros(m)
    r = np.nanmax(np.abs(x), axis=0)
    return np.where(np.isfinite(r), r, 0.0)


def _scale(v: float, ref: float) -> float:
    """Signed bar scale in [−1, 1], never exactly 0 (a singular transform)."""
    s = float(v) / ref if ref > 0 and np.isfinite(v) else 0.0
    s = max(-1.0, min(1.0, s))
    return s if abs(s) > 1e-3 else 1e-3


def build_scene(vis: Any, robot: Any, source: Any = None, *, speed: float = 1.0,
                fps: float = 30.0, max_frames: int = 600, style: OverlayStyle | None = None,
                primitive: bool | None = None, background: tuple = ((1.0, 1.0, 1.0),
                                                                    (1.0, 1.0, 1.0)),
                grid: bool = False, aspect: float = 4 / 3, shift: float = 0.12,
                play: bool = True) -> Scene:
    """Draw ``robot`` and animate ``source`` in the meshcat visualizer ``vis``.

    Parameters
    ----------
    vis : meshcat.Visualizer
        A live one, or ``meshcat.Visualizer(window=SceneRecorder())``.
    robot : PFVARobot
    source : see :func:`pfva_dyn.view.playback.playback`; None shows the neutral pose
    speed : animation time scale (1 = real time) [-]
    fps : animation frames per second of animation time (at most ``max_frames``)
    style : overlay sizes
    primitive : force primitive visuals (see :func:`robot_geometry`)
    background : (top, bottom) RGB colours in [0, 1]
    grid : show meshcat's grid (it lies in the viewer's z = 0 plane, through the scene's
        centre; off by default)
    aspect : page aspect ratio the camera frames for
    shift : move the robot right by this fraction of the page width (room for the legend)
    play : start the animation when a browser connects / the page opens
    """
    import_meshcat()
    import meshcat.geometry as mg
    from meshcat.animation import Animation
    from pinocchio.visualize import MeshcatVisualizer

    if not speed > 0 or not np.isfinite(speed):
        raise ValueError(f"speed = {speed!r}; expected a positive finite time scale")
    if source is None:
        source = (np.zeros(1), pin.neutral(robot.model)[None, :])
    robot, pb = playback(source, robot)
    style = style or OverlayStyle()
    geo: RobotGeometry = robot_geometry(robot, primitive=primitive)
    model, data = robot.model, robot.model.createData()
    vdata = geo.visual.createData()
    t = np.asarray(pb.t, float)
    ks = _frames(t, fps, max_frames, speed)
    R = base_rotation(robot.gravity)

    # -- where everything is, per animation frame (robot world)
    n = robot.n
    tool_id = robot.frame_id(pb.tool_frame) if pb.tool_frame else None
    wr_ids = {fr: robot.frame_id(fr) for fr in pb.wrenches}
    joint_pos = np.zeros((len(ks), n, 3))
    geom_M: list[list[pin.SE3]] = []
    frame_pos = {fr: np.zeros((len(ks), 3)) for fr in wr_ids}
    for a, k in enumerate(ks):
        pin.framesForwardKinematics(model, data, pb.theta[k])
        pin.updateGeometryPlacements(model, data, geo.visual, vdata)
        geom_M.append([pin.SE3(M) for M in vdata.oMg])
        joint_pos[a] = [data.oMi[j].translation for j in range(1, model.njoints)]
        for fr, fid in wr_ids.items():
            frame_pos[fr][a] = data.oMf[fid].translation
    tool_path = None
    if tool_id is not None:
        step = max(1, len(t) // 2000)
        tp = []
        for k in range(0, len(t), step):
            pin.framesForwardKinematics(model, data, pb.theta[k])
            tp.append(data.oMf[tool_id].translation.copy())
        tool_path = np.array(tp)
    pts = [joint_pos.reshape(-1, 3), np.zeros((1, 3))]
    for M in geom_M[:: max(1, len(geom_M) // 20)]:
        pts.append(np.array([m.translation for m in M]).reshape(-1, 3))
    if tool_path is not None:
        pts.append(tool_path)
    cam, center = frame_camera(np.concatenate(pts) @ R.T, aspect=aspect, shift=shift)
    allp = np.concatenate(pts) @ R.T
    L = float(max(np.ptp(allp, axis=0).max(), 0.1))

    # -- scene setup
    vis["pfva"].delete()
    vis["/Background"].set_property("top_color", list(background[0]))
    vis["/Background"].set_property("bottom_color", list(background[1]))
    vis["/Grid"].set_property("visible", bool(grid))
    vis["/Axes"].set_property("visible", False)
    vis["/Cameras/default/rotated/<object>"].set_property("position", cam.threejs_position())
    vis["pfva"].set_transform(_mat(R, -center))

    viz = MeshcatVisualizer(model, geo.visual, geo.visual)
    viz.initViewer(viewer=vis)
    viz.loadViewerModel(rootNodeName=ROBOT_NODE)
    viz.display(pb.theta[ks[0]])

    # -- overlays (robot-world coordinates, under the rotated root)
    right, up, fwd = cam.view_basis()
    right_w, up_w, toward_w = R.T @ right, R.T @ up, R.T @ (-fwd)
    Rg = np.stack([right_w, up_w, toward_w], axis=1)        # gauge frame: x right, y up
    tr = robot.transmission
    fa_col = {int(j): tr.n + c for c, j in enumerate(tr.pfva_joint)}
    refs = {"torque": _refs(pb.torque, robot.m), "speed": _refs(pb.speed, robot.m)}
    bl, bw, sw, gap = (style.bar_length * L, style.bar_width * L, style.speed_width * L,
                       style.bar_gap * L)
    ball_off = toward_w * style.gauge_offset * L
    gauge_off = right_w * style.gauge_offset * L + toward_w * style.gauge_offset * L
    basic = mg.MeshBasicMaterial
    bars: list[tuple[str, int, str, float]] = []          # (path, input column, kind, x)
    for i, j in enumerate(robot.joint_names):
        g = f"{_OV}/gauges/{j}"
        x = 0.0
        cols = [("va", i)] + ([("fa", fa_col[i])] if i in fa_col else [])
        items = [(f"{r}_torque", c, "torque", bw) for r, c in cols] + \
                [(f"{r}_speed", c, "speed", sw) for r, c in cols]
        for name, c, kind, w in items:
            sig = pb.torque if kind == "torque" else pb.speed
            if sig is None:
                continue
            node = f"{g}/{name}"
            vis[node].set_transform(_mat(p=[x + w / 2, 0.0, 0.0]))
            vis[f"{node}/bar"].set_object(mg.Box([w, 1.0, w]),
                                          basic(color=COLORS[name]))
            vis[f"{node}/bar"].set_transform(_mat(p=[0.0, 0.5, 0.0]))
            bars.append((node, c, kind, x + w / 2))
            x += w + gap
        vis[g].set_transform(_mat(Rg, joint_pos[0, i] + gauge_off))
    modes_nodes = {}
    for j, m in pb.modes.items():
        node = f"{_OV}/modes/{j}"
        letters = sorted(set(np.asarray(m)[ks].tolist()) | {""})
        for letter in letters:
            key = letter or "idle"
            vis[f"{node}/{key}"].set_object(mg.Sphere(style.mode_radius * L),
                                            basic(color=MODE_COLORS.get(letter, MODE_COLORS[''])))
        modes_nodes[j] = (node, letters)
    arrows = []
    for fr, w in pb.wrenches.items():
        for part, sl in (("force", slice(0, 3)), ("moment", slice(3, 6))):
            mag = np.linalg.norm(w[:, sl], axis=1)
            ref = float(mag.max(initial=0.0))
            if ref <= 1e-12:
                continue
            node = f"{_OV}/wrenches/{fr}/{part}"
            r = style.arrow_radius * L
            vis[f"{node}/shaft"].set_object(mg.Cylinder(0.8, r), basic(color=COLORS[part]))
            vis[f"{node}/shaft"].set_transform(_mat(p=[0.0, 0.4, 0.0]))
            vis[f"{node}/head"].set_object(mg.Cylinder(0.2, radiusTop=0.0,
                                                       radiusBottom=2.2 * r),
                                           basic(color=COLORS[part]))
            vis[f"{node}/head"].set_transform(_mat(p=[0.0, 0.9, 0.0]))
            arrows.append((node, fr, sl, ref))
    if tool_path is not None and len(tool_path) > 1:
        vis[f"{_OV}/tool_path"].set_object(mg.Line(
            mg.PointsGeometry(tool_path.T.astype(np.float32)),
            mg.LineBasicMaterial(color=COLORS["tool_path"], linewidth=2)))
        vis[f"{_OV}/tool_path_start"].set_object(mg.Sphere(0.008 * L),
                                                 basic(color=COLORS["tool_path"]))
        vis[f"{_OV}/tool_path_start"].set_transform(_mat(p=tool_path[0]))

    # -- the animation
    times = (t[ks] - t[0]) / speed
    anim = Animation(default_framerate=fps)
    vis_paths = [viz.getViewerNodeName(g, pin.GeometryType.VISUAL)
                 for g in geo.visual.geometryObjects]
    scales = [np.asarray(g.meshScale, float) for g in geo.visual.geometryObjects]
    for a, k in enumerate(ks):
        frame = float(times[a] * fps)
        with anim.at_frame(vis, frame) as f:
            for path, M, s in zip(vis_paths, geom_M[a], scales):
                f[path].set_transform(M.homogeneous)
                if np.any(s != 1.0) and (a == 0 or a == len(ks) - 1):
                    f[path].set_property("scale", "vector3", s.tolist())
            for i, j in enumerate(robot.joint_names):
                if any(b[0].startswith(f"{_OV}/gauges/{j}/") for b in bars):
                    f[f"{_OV}/gauges/{j}"].set_transform(_mat(Rg, joint_pos[a, i] + gauge_off))
                if j in modes_nodes:
                    node, letters = modes_nodes[j]
                    f[node].set_transform(_mat(p=joint_pos[a, i] + ball_off))
            for node, c, kind, _ in bars:
                sig = pb.torque if kind == "torque" else pb.speed
                f[node].set_property("scale", "vector3",
                                     [1.0, _scale(sig[k, c], refs[kind][c]) * bl, 1.0])
            for node, fr, sl, ref in arrows:
                v = pb.wrenches[fr][k, sl]
                mag = float(np.linalg.norm(v))
                Rot = _rotation_y_to(v) if mag > 1e-12 else np.eye(3)
                f[node].set_transform(_mat(Rot, frame_pos[fr][a]))
                f[node].set_property("scale", "vector3",
                                     [1.0, max(mag / ref, 1e-3) * style.arrow_length * L, 1.0])
    # mode balls: shown (scale 1) or hidden (scale ~0), switching between two frames
    for j, (node, letters) in modes_nodes.items():
        cur = np.asarray(pb.modes[j])[ks].astype(str)
        for letter in letters:
            key = f"{node}/{letter or 'idle'}"
            on = cur == letter
            change = np.flatnonzero(on[1:] != on[:-1]) + 1
            keys = [(0.0, on[0])]
            for a in change:
                fr = float(times[a] * fps)
                keys += [(max(fr - 1e-3, float(times[a - 1] * fps)), on[a - 1]), (fr, on[a])]
            keys.append((float(times[-1] * fps), on[-1]))
            for fr, v in keys:
                s = 1.0 if v else 1e-4
                anim.at_frame(vis, fr)[key].set_property("scale", "vector3", [s, s, s])
    if len(ks) > 1:
        vis.set_animation(anim, play=play, repetitions=1)
    else:
        # a single pose: apply the frame as static transforms
        for path, M in zip(vis_paths, geom_M[0]):
            vis[path].set_transform(M.homogeneous)
    # the static state is frame 0 too (what shows without an animation); scales go into the
    # transforms, which meshcat applies after properties. With an animation the bars keep an
    # unscaled transform: a negative scale would be decomposed into a half turn that the
    # animation's scale track does not undo.
    k0 = int(ks[0])
    for node, c, kind, x in bars:
        sig = pb.torque if kind == "torque" else pb.speed
        sy = _scale(sig[k0, c], refs[kind][c]) * bl if len(ks) == 1 else 1.0
        vis[node].set_transform(_mat(p=[x, 0.0, 0.0]) @ np.diag([1.0, sy, 1.0, 1.0]))
    for node, fr, sl, ref in arrows:
        v = pb.wrenches[fr][k0, sl]
        mag = float(np.linalg.norm(v))
        S = np.diag([1.0, max(mag / ref, 1e-3) * style.arrow_length * L, 1.0, 1.0])
        vis[node].set_transform(_mat(_rotation_y_to(v) if mag > 1e-12 else np.eye(3),
                                     frame_pos[fr][0]) @ S)
    for j, (node, letters) in modes_nodes.items():
        vis[node].set_transform(_mat(p=joint_pos[0, robot.joint_names.index(j)] + ball_off))
        for letter in letters:
            s = 1.0 if letter == str(pb.modes[j][ks[0]]) else 1e-4
            vis[f"{node}/{letter or 'idle'}"].set_property("scale", [s, s, s])
    legend = legend_html(robot, refs, title=pb.label, has_modes=bool(pb.modes),
                         has_wrench=bool(arrows), has_tool=tool_path is not None,
                         fa_present=bool(fa_col),
                         time_label=f"{t[-1] - t[0]:.3g} s run, animation at {speed:g}x "
                                    "real time")
    return Scene(vis, viz, robot, pb, ks, times, cam, R, refs, legend, geo.source)


def _rotation_y_to(v: np.ndarray) -> np.ndarray:
    """A rotation taking +y onto the direction of ``v``."""
    from .scene import _rotation_between

    return _rotation_between(np.array([0.0, 1.0, 0.0]), np.asarray(v, float))


def recorded_scene(robot: Any, source: Any = None, **kwargs: Any) -> tuple[SceneRecorder, Scene]:
    """Build the scene into a :class:`SceneRecorder` (no server, no browser)."""
    meshcat = import_meshcat()

    rec = SceneRecorder()
    scene = build_scene(meshcat.Visualizer(window=rec), robot, source, **kwargs)
    return rec, scene


def export_html(robot: Any, source: Any, path: str | Path, *, start: float | None = None,
                legend: bool = True, title: str | None = None, **kwargs: Any) -> Path:
    """Write the animated scene as one standalone HTML file (opens offline, from a file).

    Parameters
    ----------
    robot : PFVARobot
    source : Result, finishing-task result, Measurement, Playback or (t, theta)
    path : output ``.html`` (written atomically)
    start : open paused at this animation time [s]; default: play from the start
    legend : draw the HTML legend over the scene
    title : page title (default: the playback's label)
    **kwargs : passed to :func:`build_scene` (speed, fps, max_frames, style, ...)

    Returns
    -------
    Path of the file.
    """
    check_writable(path, what="export_html path")   # before any work
    if start is not None:
        start = real("export_html", "start", start, nonneg=True)
    rec, scene = recorded_scene(robot, source, **kwargs)
    t = np.asarray(scene.playback.t, dtype=float)
    span = float(t[-1] - t[0]) / float(kwargs.get("speed", 1.0))
    if start is not None and start > span:
        raise ValueError(f"start time {start:g} s (export_html start, pfva view --start) is "
                         f"past the end of the animation; expected an animation time in "
                         f"[0, {span:.6g}] s")
    page = static_page(rec.commands(), title=title or scene.playback.label or "pfva-dyn",
                       overlay=scene.legend if legend else "", style=LEGEND_CSS,
                       start=start, play=kwargs.get("play", True))
    return write_atomic(path, page)


class Viewer:
    """A live meshcat viewer showing a robot (what :func:`show` returns).

    Attributes
    ----------
    vis : meshcat.Visualizer
    scene : Scene
    server : SceneServer or None (None when drawing into a meshcat server of your own)
    url : str, the page to open in a browser
    """

    def __init__(self, vis: Any, scene: Scene, server: Any = None) -> None:
        self.vis = vis
        self.scene = scene
        self.server = server

    @property
    def url(self) -> str:
        return self.vis.url()

    def open(self) -> Viewer:
        """Open the page in the default browser (does nothing without one)."""
        import webbrowser

        webbrowser.open(self.url, new=2)
        return self

    def play(self, source: Any, **kwargs: Any) -> Viewer:
        """Replace the animation with another run of the same robot."""
        self.scene = build_scene(self.vis, self.scene.robot, source, **kwargs)
        if self.server is not None:
            self.server.page = live_page(title=self.scene.playback.label or "pfva-dyn",
                                         overlay=self.scene.legend, style=LEGEND_CSS)
        return self

    def static_html(self) -> str:
        """The current scene as a standalone page (meshcat's static HTML)."""
        return self.vis.static_html()

    def close(self) -> None:
        """Stop the server this viewer started (if it started one)."""
        if self.server is not None:
            self.server.close()
            self.server = None

    def __enter__(self) -> Viewer:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Viewer({self.scene.robot.name!r}, url={self.url!r})"


def show(robot: Any, source: Any = None, *, port: int | None = None, host: str = "127.0.0.1",
         vis: Any = None, open: bool = False, **kwargs: Any) -> Viewer:
    """Show ``robot`` (playing back ``source``) in a live meshcat viewer.

    Parameters
    ----------
    robot : PFVARobot
    source : what to play back (see :func:`export_html`); None: the neutral pose
    port, host : where to serve the page (default: the first free port from 7000, localhost
        only); served from a thread of this process, stopped by :meth:`Viewer.close` or at
        exit
    vis : draw into this ``meshcat.Visualizer`` instead (e.g. one connected to your own
        ``meshcat-server``); no server is started
    open : open the page in the default browser
    **kwargs : passed to :func:`build_scene`

    Returns
    -------
    Viewer (``.url`` is the page; ``.play(other)`` swaps the run)
    """
    from .server import SceneServer

    meshcat = import_meshcat()

    server = None
    if vis is None:
        rec = SceneRecorder()
        server = SceneServer(rec, host=host, port=port, thread=True)
        vis = meshcat.Visualizer(window=rec)
    viewer = Viewer(vis, build_scene(vis, robot, source, **kwargs), server)
    if server is not None:
        server.page = live_page(title=viewer.scene.playback.label or "pfva-dyn",
                                overlay=viewer.scene.legend, style=LEGEND_CSS)
    if open:
        viewer.open()
    return viewer
