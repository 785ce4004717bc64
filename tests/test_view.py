"""Meshcat scenes without a browser: what the scene encodes, offline pages, the CLI server.

The browser-rendered checks (robot drawn, overlay colours on screen) are in
tests/test_view_browser.py.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
import uuid
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import umsgpack

from pfva_dyn import arm3r
from pfva_dyn.model import PFVARobot, example_robot
from pfva_dyn.model.prototype import prototype_robot
from pfva_dyn.simulate import ExternalWrench, TorqueCommand, simulate
from pfva_dyn.studies import run_finishing_task
from pfva_dyn.view import Playback, SceneRecorder, export_html, playback, recorded_scene, show
from pfva_dyn.view.html import external_urls
from pfva_dyn.view.scene import base_rotation, frame_camera, robot_geometry
from pfva_dyn.view.study import design_robot, design_rsf

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"


@pytest.fixture(scope="module")
def finishing():
    return run_finishing_task(3)


def _clips(rec: SceneRecorder) -> dict[str, dict]:
    anim = umsgpack.unpackb(rec.tree.animation)
    return {a["path"]: {t["name"]: t["keys"] for t in a["clip"]["tracks"]}
            for a in anim["animations"]}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# ----------------------------------------------------------------------------- geometry
def test_base_rotation_puts_gravity_down():
    R = base_rotation(arm3r.GRAVITY)
    assert np.allclose(R @ np.array([0.0, -1.0, 0.0]), [0.0, 0.0, -1.0])
    assert np.allclose(R @ R.T, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)
    assert np.allclose(R @ [1.0, 0.0, 0.0], [1.0, 0.0, 0.0])     # the arm's x axis is kept
    assert np.allclose(base_rotation((0, 0, -9.81)), np.eye(3))
    g = np.array([1.0, 2.0, -0.5])
    assert np.allclose(base_rotation(g) @ (g / np.linalg.norm(g)), [0, 0, -1])
    with pytest.raises(ValueError, match="gravity"):
        base_rotation([0.0, np.nan, 0.0])


def test_camera_frames_the_points():
    rng = np.random.default_rng(0)
    pts = rng.uniform(-0.4, 0.6, (50, 3))
    cam, center = frame_camera(pts, aspect=800 / 600)
    px = cam.project(pts - center, 800, 600)
    assert np.all((px > 0) & (px < [800, 600])), "every point is inside the page"
    planar = np.c_[pts[:, 0], np.zeros(50), pts[:, 2]]
    cam, center = frame_camera(planar)
    assert np.allclose(cam.position / np.linalg.norm(cam.position), [0, -1, 0])
    assert np.allclose(cam.project(np.zeros((1, 3)), 800, 600), [[400, 300]])


def test_visuals_from_urdf_and_primitives():
    g = robot_geometry(arm3r.robot(3))
    assert g.source == "urdf" and g.visual.ngeoms == 5       # base, 3 links, tool ball
    panda = example_robot("panda")
    g = robot_geometry(panda)
    assert g.source == "urdf" and g.visual.ngeoms > 7
    assert all(o.meshPath and Path(o.meshPath).is_file() for o in g.visual.geometryObjects)
    assert max(o.parentJoint for o in g.visual.geometryObjects) == panda.model.njoints - 1
    bare = PFVARobot(panda.model, panda.transmission)          # no URDF: primitives
    g = robot_geometry(bare)
    assert g.source == "primitive" and g.visual.ngeoms >= panda.n
    with pytest.raises(ValueError, match="no URDF visual geometry"):
        robot_geometry(bare, primitive=False)


def _mybot(tmp_path: Path) -> tuple[Path, Path]:
    """A one-joint URDF whose link is drawn by a package:// mesh under tmp_path/share."""
    mesh = tmp_path / "share" / "mybot" / "meshes" / "link.stl"
    mesh.parent.mkdir(parents=True)
    tris = [((0, 0, 0), (1, 0, 0), (0, 1, 0)), ((0, 0, 0), (0, 1, 0), (0, 0, 1)),
            ((0, 0, 0), (0, 0, 1), (1, 0, 0)), ((1, 0, 0), (0, 0, 1), (0, 1, 0))]
    mesh.write_text("solid t\n" + "".join(
        "facet normal 0 0 0\nouter loop\n" + "".join(f"vertex {x} {y} {z}\n" for x, y, z in t)
        + "endloop\nendfacet\n" for t in tris) + "endsolid t\n")
    urdf = tmp_path / "mybot.urdf"
    urdf.write_text("""<robot name="mybot">
  <link name="base"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
  <link name="l1"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01"
    iyz="0" izz="0.01"/></inertial>
    <visual><geometry><mesh filename="package://mybot/meshes/link.stl" scale="0.1 0.1 0.1"/>
    </geometry></visual></link>
</robot>""")
    return urdf, mesh


def test_user_package_meshes(tmp_path):
    """A user's URDF with package:// meshes: found through the robot's package_dirs."""
    from pfva_dyn.model import Gear, load_urdf

    urdf, mesh = _mybot(tmp_path)
    robot = load_urdf(urdf, {"j1": Gear(10.0)}, package_dirs=[tmp_path / "share"])
    g = robot_geometry(robot)
    assert g.source == "urdf" and g.visual.ngeoms == 1
    assert Path(g.visual.geometryObjects[0].meshPath).resolve() == mesh.resolve()
    rec, sc = recorded_scene(robot, (np.linspace(0, 1, 5), np.linspace(0, 1, 5)[:, None]))
    clips = _clips(rec)
    path = "/meshcat/pfva/robot/visuals/" + g.visual.geometryObjects[0].name
    q = [k["value"] for k in clips[path][".quaternion"]]
    assert np.allclose(q[-1], [0, 0, np.sin(0.5), np.cos(0.5)])   # turned 1 rad about z


# ----------------------------------------------------------------------------- playback
def test_playback_of_finishing_task(finishing):
    robot, pb = playback(finishing)
    assert pb.torque.shape == (len(finishing.t), 6) and pb.speed.shape == (len(finishing.t), 6)
    assert set(pb.modes) == set(robot.joint_names)
    assert np.array_equal(pb.wrenches["tool"][:, :2], finishing.force)
    # joint 2 of case 3 holds the load while the machine drives it: mode (c) in the run
    assert (pb.modes["joint2"][10:-10] == "c").all()


def test_playback_of_measurement_from_input_angles(tmp_path):
    from pfva_dyn.measure import Measurement, read_measurement, write_measurement

    robot = arm3r.robot(3)
    tr = robot.transmission
    t = np.linspace(0, 1, 21)
    phi = np.stack([np.sin(t + k) for k in range(robot.m)], axis=1)
    cols = {f"{n}.q": phi[:, i] for i, n in enumerate(robot.input_names)}
    cols.update({f"{n}.tau": 0.1 * (i + 1) * np.cos(t) for i, n in enumerate(robot.input_names)})
    path = write_measurement(Measurement.from_arrays(t, cols), tmp_path / "run.csv")
    _, pb = playback(read_measurement(path), robot)
    assert np.allclose(pb.theta, phi @ tr.G.T + tr.offset)
    assert np.allclose(pb.speed, np.gradient(phi, t, axis=0))
    assert set(pb.modes) == set(robot.joint_names)
    # J.q wins over the input angles when both are there
    cols["joint1.q"] = np.full(21, 0.3)
    _, pb = playback(Measurement.from_arrays(t, cols), robot)
    assert np.allclose(pb.theta[:, 0], 0.3)
    with pytest.raises(ValueError, match="joint2"):
        playback(Measurement.from_arrays(t, {"joint1.q": t}), robot)


def test_playback_checks_shapes():
    robot = arm3r.robot(3)
    with pytest.raises(ValueError, match=r"theta has shape \(3, 2\)"):
        playback(Playback(np.arange(3.0), np.zeros((3, 2))), robot)
    with pytest.raises(ValueError, match="increase strictly"):
        playback((np.array([0.0, 1.0, 1.0]), np.zeros((3, 3))), robot)
    with pytest.raises(TypeError, match="cannot play back"):
        playback("run.csv", robot)


# ----------------------------------------------------------------------------- the scene
def test_overlays_encode_torques_modes_and_wrenches():
    """The animation carries the run: bar lengths are the signed torques and speeds over
    their input's largest value, the mode ball shown is the sample's mode, the force arrow
    points along the wrench."""
    robot = prototype_robot(gravity=True)
    cmd = TorqueCommand(lambda t: np.array([0.02 * np.sin(20 * t), 0.4 * np.cos(15 * t)]))
    res = simulate(robot, cmd, 0.4, integrator="rk4", dt=1e-3, output_dt=0.01,
                   environment=[ExternalWrench(robot.model.frames[-1].name,
                                               [2.0, 3.0, -1.0, 0.0, 0.0, 0.0])])
    rec, sc = recorded_scene(robot, res, fps=25)
    clips = _clips(rec)
    j = robot.joint_names[0]
    L_bar = None
    for col, name in ((0, "va_torque"), (1, "fa_torque"), (0, "va_speed"), (1, "fa_speed")):
        keys = clips[f"/meshcat/pfva/overlays/gauges/{j}/{name}"][".scale"]
        sig = res.gamma if name.endswith("torque") else res.dphi
        ref = np.abs(sig[:, col]).max()
        got = np.array([k["value"][1] for k in keys])
        want = sig[sc.frames, col] / ref
        if L_bar is None:
            L_bar = np.max(np.abs(got)) / np.max(np.abs(want))
        big = np.abs(want) > 1e-2
        assert np.allclose(got[big], want[big] * L_bar, rtol=1e-6), name
        assert np.all(np.sign(got[big]) == np.sign(want[big])), name
    # mode balls: at every frame exactly the sample's mode has scale 1
    modes = res.modes[j][sc.frames]
    node = f"/meshcat/pfva/overlays/modes/{j}"
    for letter in set(modes.tolist()):
        keys = clips[f"{node}/{letter or 'idle'}"][".scale"]
        kt = np.array([k["time"] for k in keys]) / 25.0
        kv = np.array([k["value"][0] for k in keys])
        shown = np.interp(sc.frame_times, kt, kv) > 0.5
        assert np.array_equal(shown, modes == letter), letter
    # force arrow: +y of the arrow along the wrench direction, rotated into place
    frame = robot.model.frames[-1].name
    keys = clips[f"/meshcat/pfva/overlays/wrenches/{frame}/force"][".quaternion"]
    x, y, z, w = keys[0]["value"]
    R = pin.Quaternion(w, x, y, z).matrix()
    assert np.allclose(R @ [0, 1, 0], np.array([2.0, 3.0, -1.0]) / np.sqrt(14), atol=1e-9)


def test_export_html_is_offline_and_atomic(tmp_path, finishing):
    out = export_html(finishing.robot, finishing, tmp_path / "fin.html", max_frames=50)
    page = out.read_text()
    assert external_urls(page) == []
    assert "pfva-legend" in page and "(c) machine drives VA and FA" in page
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fin.html"]       # no temp files
    assert out.stat().st_mode & 0o044 == 0o044                               # shareable
    # the URL check itself finds what a browser would fetch
    assert external_urls('<script src="https://cdn.example.org/three.js"></script>')
    assert external_urls('<img src="//cdn.example.org/a.png">')
    assert external_urls("new WebSocket('ws://10.0.0.2:7000/')")


def test_scene_replays_animations_after_objects(finishing):
    rec, sc = recorded_scene(finishing.robot, finishing, max_frames=20)
    cmds = [umsgpack.unpackb(c)["type"] for c in rec.commands()]
    assert cmds[-1] == "set_animation" and cmds.count("set_animation") == 1
    assert len(sc.frames) == 20 and sc.frames[0] == 0 and sc.frames[-1] == len(finishing.t) - 1
    assert np.allclose(sc.frame_times[-1], finishing.t[-1])                 # real time
    rec2, sc2 = recorded_scene(finishing.robot, finishing, max_frames=20, speed=5.0)
    assert np.allclose(sc2.frame_times, sc.frame_times / 5.0)


def test_show_serves_the_scene():
    robot = arm3r.robot(3)
    v = show(robot, port=_free_port())
    try:
        page = urllib.request.urlopen(v.url, timeout=10).read().decode()
        assert "pfva-legend" in page and "viewer.connect()" in page
        js = urllib.request.urlopen(v.url + "main.min.js", timeout=10).read()
        assert len(js) > 100_000
        assert "set_object" in [umsgpack.unpackb(c)["type"] for c in v.scene.vis.window
                                .commands()]
    finally:
        v.close()


# ----------------------------------------------------------------------------- studies
def _write_study(folder: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    folder.mkdir()
    pq.write_table(pa.table({"rsf.joint1": [255.4, 100.0], "rsf.joint2": [24.3, 50.0],
                             "rsf.joint3": [1.0, 2.0], "peak_fa": [55.9, 40.0]}),
                   folder / "results.parquet")
    (folder / "summary.json").write_text('{"task": "finishing", "n_designs": 2}')


def test_study_design_is_rebuilt(tmp_path):
    _write_study(tmp_path / "study")
    robot = arm3r.robot(3)
    assert design_rsf(tmp_path / "study", 1, robot) == {"joint1": 100.0, "joint2": 50.0,
                                                        "joint3": 2.0}
    d = design_robot(tmp_path / "study", 1, robot)
    assert np.allclose([d.transmission.specs[j].rsf for j in robot.joint_names], [100, 50, 2])
    with pytest.raises(ValueError, match="has 2 designs"):
        design_rsf(tmp_path / "study", 2, robot)
    with pytest.raises(ValueError, match="panda_joint1"):
        design_rsf(tmp_path / "study", 0, example_robot("panda"))
    with pytest.raises(FileNotFoundError, match="results.parquet"):
        design_rsf(tmp_path, 0, robot)


# ----------------------------------------------------------------------------- the CLI
def _cli(*args: str, env: dict | None = None, **kw):
    e = dict(os.environ, PYTHONPATH=str(SRC))
    e.update(env or {})
    return subprocess.run([sys.executable, "-m", "pfva_dyn", "view", *args], env=e,
                          capture_output=True, text=True, timeout=240, **kw)


def test_cli_html_needs_no_browser(tmp_path):
    _write_study(tmp_path / "study")
    out = tmp_path / "design.html"
    env = {"PATH": "/nonexistent", "BROWSER": "/bin/false", "DISPLAY": ""}
    r = _cli("--study", str(tmp_path / "study"), "--design", "1", "--html", str(out),
             "--speed", "10", env=env)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == f"wrote {out}"
    page = out.read_text()
    assert external_urls(page) == [] and "finishing task" in page
    r = _cli("--study", str(tmp_path / "study"), "--html", str(out), env=env)
    assert r.returncode == 2 and "--design K" in r.stderr


def test_cli_meshes_package_dir_and_primitive(tmp_path):
    """A URDF whose mesh package is elsewhere: one error naming the mesh, its link and both
    ways out; --package-dir finds it; --primitive draws cylinders (a one-joint model too)."""
    urdf, mesh = _mybot(tmp_path)
    out = tmp_path / "bot.html"
    r = _cli("--robot", str(urdf), "--html", str(out))
    assert r.returncode == 2 and not out.exists()
    assert r.stderr.count("\n") == 1, r.stderr
    for word in ("package://mybot/meshes/link.stl", "'l1'", "--package-dir", "--primitive"):
        assert word in r.stderr
    r = _cli("--robot", str(urdf), "--html", str(out), "--package-dir", str(tmp_path / "share"))
    assert r.returncode == 0, r.stderr
    assert _paths(out) >= {"/meshcat/pfva/robot/visuals/l1_0"}       # the mesh itself
    r = _cli("--robot", str(urdf), "--html", str(out), "--primitive")
    assert r.returncode == 0, r.stderr
    visuals = {p for p in _paths(out) if p.startswith("/meshcat/pfva/robot/visuals/")}
    assert visuals == {"/meshcat/pfva/robot/visuals/j1_joint"}        # a cylinder (no rod)


def _paths(page: Path) -> set[str]:
    """The scene paths an offline page's meshcat commands set objects at."""
    import base64
    import re

    blobs = re.findall(r'^"([A-Za-z0-9+/=]{16,})",?$', page.read_text(), re.M)
    cmds = [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]
    return {c["path"] for c in cmds if c.get("type") == "set_object"}


def test_cli_taken_port_is_one_clear_line():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        r = _cli("--port", str(port))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and f"port {port}" in lines[0] and "already in use" in lines[0]
    assert "Traceback" not in r.stderr


def _marked_processes(marker: str) -> list[int]:
    out = []
    for p in Path("/proc").iterdir():
        if not p.name.isdigit():
            continue
        try:
            if marker.encode() in (p / "environ").read_bytes():
                out.append(int(p.name))
        except OSError:
            continue
    return out


def test_cli_ctrl_c_stops_cleanly():
    """Serve, fetch the page, SIGINT: exit 0 without a traceback, no process left, the port
    free again."""
    port = _free_port()
    marker = f"PFVA_VIEW_TEST={uuid.uuid4().hex}"
    env = dict(os.environ, PYTHONPATH=str(SRC), PFVA_VIEW_TEST=marker.split("=")[1])
    proc = subprocess.Popen([sys.executable, "-m", "pfva_dyn", "view", "--port", str(port)],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert f"http://127.0.0.1:{port}/static/" in line, (line, proc.stderr.read()
                                                            if proc.poll() is not None else "")
        page = urllib.request.urlopen(f"http://127.0.0.1:{port}/static/", timeout=20).read()
        assert b"MeshCat.Viewer" in page
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    assert err.strip().splitlines()[-1] == "pfva view: stopped"
    deadline = time.time() + 10
    while _marked_processes(marker.split("=")[1]) and time.time() < deadline:
        time.sleep(0.2)
    assert _marked_processes(marker.split("=")[1]) == [], "processes left behind"
    with socket.socket() as s:                           # the port is free again
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("127.0.0.1", port))
        s.listen()
