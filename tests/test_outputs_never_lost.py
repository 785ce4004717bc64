"""Outputs are never lost: checked before work, written atomically, one failure never
prevents the others, SIGKILL leaves the previous file, concurrent writers, SIGINT."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from pfva_dyn.cli import main
from pfva_dyn.diagnose import generate
from pfva_dyn.diagnose.library.export import _pseudo_inertia
from pfva_dyn.measure import atomic_write, write_measurement
from pfva_dyn.model import Gear, InputSpec, arm3r, load_urdf, resource_path
from pfva_dyn.model.effects import Coulomb, InertialDelta

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT / "src") + os.pathsep
       + os.environ.get("PYTHONPATH", "")}

# a two-link arm whose second link is a point mass: its reference link parameters are not
# physically consistent (pseudo-inertia of rank 1); the export ties to the nearest
# consistent ones, with a warning
TWO = """<?xml version="1.0"?>
<robot name="two">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0.25 0 0"/><mass value="2.0"/>
    <inertia ixx="0.01" iyy="0.05" izz="0.05" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.2 0 0"/><mass value="1.0"/>
    <inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="100" velocity="3"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.5 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="100" velocity="3"/></joint>
</robot>
"""


@pytest.fixture(scope="module")
def data_dir():
    """World-readable folder (the read-only test runs as another user when root)."""
    d = Path(tempfile.mkdtemp(prefix="pfva-real-"))
    d.chmod(0o755)
    rob = arm3r.robot(case=3)
    m, _ = generate(rob, [Coulomb("joint2", "fa", 0.4, 0.4)], duration=4.0, dt=2e-3, seed=4)
    write_measurement(m, d / "run.csv")
    long, _ = generate(rob, [Coulomb("joint2", "fa", 0.4, 0.4)], duration=40.0, dt=1e-3,
                       seed=5)
    write_measurement(long, d / "long.csv")
    (d / "two.urdf").write_text(TWO)
    two = load_urdf(d / "two.urdf", default=Gear(1.0, InputSpec(inertia=0.0)))
    m2, _ = generate(two, [InertialDelta("j1", (0.6, 0.3, 0, 0, 0, 0.02, 0, 0, 0.02, 0))],
                     duration=6.0, dt=2e-3, seed=2)
    write_measurement(m2, d / "two.csv")
    for f in d.iterdir():
        f.chmod(0o644)
    yield d
    for f in d.iterdir():
        f.unlink()
    d.rmdir()


def _cli(*argv, env=None, **kw):
    return subprocess.Popen([sys.executable, "-u", "-m", "pfva_dyn", *map(str, argv)],
                            env=env or ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, **kw)


# ------------------------------------------------------------------ checked before work


def _read_only_folder() -> Path:
    """A folder nobody can write into, root included (chmod, else ``chattr +i``)."""
    ro = Path(tempfile.mkdtemp(prefix="pfva-ro-"))
    ro.chmod(0o555)
    if os.access(ro, os.W_OK) or os.geteuid() == 0:
        subprocess.run(["chattr", "+i", str(ro)], capture_output=True)
    try:
        (ro / "probe").touch()
    except OSError:
        return ro
    (ro / "probe").unlink()
    _release(ro)
    pytest.skip("cannot make a read-only folder here (root without chattr)")


def _release(ro: Path) -> None:
    subprocess.run(["chattr", "-i", str(ro)], capture_output=True)
    ro.chmod(0o755)
    ro.rmdir()


def test_read_only_output_folder_checked_before_work(data_dir, tmp_path):
    ro = _read_only_folder()
    try:
        for opt, target in (("--json", ro / "out.json"), ("--save", ro / "m.toml"),
                            ("--report", ro)):
            t0 = time.perf_counter()
            p = _cli("diagnose", "--robot", "arm3r", "--data", data_dir / "run.csv", opt,
                     target)
            out, err = p.communicate(timeout=120)
            assert p.returncode == 2, err
            where = "" if opt == "--report" else ": its folder"   # the folder itself
            assert f"{opt} '{target}'{where} is not writable" in err, err
            assert "Traceback" not in err and "baseline" not in out      # before any work
            assert len(err.strip().splitlines()) == 1
            assert time.perf_counter() - t0 < 60
        assert list(ro.iterdir()) == []
    finally:
        _release(ro)


@pytest.mark.parametrize("opt", ["--save", "--report"])
def test_other_outputs_checked_before_work(data_dir, tmp_path, capsys, opt):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    rc = main(["diagnose", "--robot", "arm3r", "--data", str(data_dir / "run.csv"), opt,
               str(blocker / "sub" / "x.toml")])
    cap = capsys.readouterr()
    assert rc == 2 and f"{opt} '" in cap.err and "is not a folder" in cap.err
    assert "baseline" not in cap.out


# ------------------------------------------------------------------ atomic writes


@pytest.mark.parametrize("which", ["json", "html"])
def test_sigkill_while_writing_leaves_the_previous_file(data_dir, tmp_path, which):
    rep = tmp_path / "rep"
    rep.mkdir()
    old = {"html": "<html>previous good report</html>", "json": '{"previous": true}'}
    (rep / "report.html").write_text(old["html"])
    (tmp_path / "out.json").write_text(old["json"])
    target = {"json": tmp_path / "out.json", "html": rep / "report.html"}[which]
    fn = {"json": "write_json", "html": "write_html"}[which]
    argv = ["diagnose", "--robot", "arm3r", "--data", str(data_dir / "run.csv"), "--ladder",
            "1", "--kinds", "coulomb", "--json", str(tmp_path / "out.json")]
    if which == "html":
        argv += ["--report", str(rep)]
    code = (
        "import sys, time\n"
        "import pfva_dyn.diagnose as D\n"
        "def slow(*a):\n"
        "    path = a[1] if len(a) == 2 else a[1]\n"
        "    with open(path, 'w') as fh:\n"
        "        fh.write('{\"partial\": ' + 'x' * 16384)\n"
        "        fh.flush()\n"
        "    print('WRITING', flush=True)\n"
        "    time.sleep(120)\n"
        f"D.{fn} = slow\n"
        "from pfva_dyn.cli import main\n"
        f"sys.exit(main({argv!r}))\n")
    p = subprocess.Popen([sys.executable, "-u", "-c", code], env=ENV, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    for line in p.stdout:
        if line.strip() == "WRITING":
            break
    else:  # pragma: no cover
        raise AssertionError(p.stderr.read())
    p.send_signal(signal.SIGKILL)
    p.wait(timeout=30)
    assert p.returncode == -signal.SIGKILL
    assert target.read_text() == old[which]                      # intact
    if which == "json":
        assert json.loads(target.read_text()) == {"previous": True}


def test_atomic_write_failure_leaves_nothing(tmp_path):
    f = tmp_path / "a.txt"
    f.write_text("old")

    def broken(tmp):
        Path(tmp).write_text("half")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        atomic_write(f, broken)
    assert f.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]


def _spec_ok(path: Path) -> None:
    import tomllib

    assert set(tomllib.loads(path.read_text())["joints"]) == {"joint1", "joint2", "joint3"}
    assert [p.name for p in path.parent.iterdir()] == [path.name]     # no temporary left


def test_concurrent_writers(tmp_path):
    """60 concurrent ``pfva spec --to-toml`` runs to one file (threads in one process, and
    12 processes): all succeed, the file is whole."""
    urdf = str(resource_path("urdf", "planar3r.urdf"))
    out = tmp_path / "spec.toml"
    rcs: list[int] = []
    barrier = threading.Barrier(60)

    def one() -> None:
        barrier.wait()
        rcs.append(main(["spec", "--urdf", urdf, "--to-toml", str(out)]))

    th = [threading.Thread(target=one) for _ in range(60)]
    for t in th:
        t.start()
    for t in th:
        t.join()
    assert rcs == [0] * 60
    _spec_ok(out)
    procs = [subprocess.Popen([sys.executable, "-m", "pfva_dyn", "spec", "--urdf", urdf,
                               "--to-toml", str(out)], env=ENV, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(12)]
    res = [p.communicate(timeout=300) for p in procs]
    bad = [(p.returncode, e) for p, (_, e) in zip(procs, res) if p.returncode != 0]
    assert not bad, bad[:2]
    _spec_ok(out)


def test_concurrent_writers_threads(tmp_path):
    """The library's TOML writer too: 40 threads, one file."""
    from pfva_dyn.model.spec import write_toml

    rob = arm3r.robot(case=3)
    out = tmp_path / "t.toml"
    errors: list[BaseException] = []

    def one() -> None:
        try:
            for _ in range(5):
                write_toml(out, rob.transmission)
        except BaseException as e:  # noqa: BLE001
            errors.append(e)

    th = [threading.Thread(target=one) for _ in range(40)]
    for t in th:
        t.start()
    for t in th:
        t.join()
    assert not errors, errors[:2]
    assert [p.name for p in tmp_path.iterdir()] == ["t.toml"]


# ------------------------------------------------------------------ SIGINT


def test_sigint_one_line_130_no_partial_files(data_dir, tmp_path):
    out = tmp_path / "out"
    p = _cli("diagnose", "--robot", "arm3r", "--data", data_dir / "long.csv", "--report", out,
             "--json", out / "x.json", "--save", out / "m.toml",
             env={**ENV, "PFVA_PROGRESS_AFTER": "0"})
    for line in p.stderr:          # interrupted while fitting: well into the work
        if "pfva diagnose: [" in line and "fitting and ranking" in line:
            break
    p.send_signal(signal.SIGINT)
    so, se = p.communicate(timeout=120)
    assert p.returncode == 130, (so, se)
    lines = [ln for ln in se.splitlines() if ln.strip()]
    assert lines[-1] == "pfva diagnose: interrupted; no partial output files were left"
    assert "Traceback" not in se and len([ln for ln in lines if "interrupted" in ln]) == 1
    assert not out.exists() or list(out.iterdir()) == []


def test_sigint_while_writing(data_dir, tmp_path):
    code = (
        "import sys, time\n"
        "import pfva_dyn.diagnose as D\n"
        "def slow(rep, path):\n"
        "    open(path, 'w').write('{\"partial\": ')\n"
        "    print('WRITING', flush=True)\n"
        "    time.sleep(120)\n"
        "D.write_json = slow\n"
        "from pfva_dyn.cli import main\n"
        f"sys.exit(main(['diagnose', '--robot', 'arm3r', '--data', "
        f"{str(data_dir / 'run.csv')!r}, '--ladder', '0', '--kinds', 'coulomb', '--json', "
        f"{str(tmp_path / 'o.json')!r}]))\n")
    p = subprocess.Popen([sys.executable, "-u", "-c", code], env=ENV, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    for line in p.stdout:
        if line.strip() == "WRITING":
            break
    p.send_signal(signal.SIGINT)
    _, se = p.communicate(timeout=60)
    assert p.returncode == 130 and "Traceback" not in se
    assert list(tmp_path.iterdir()) == []                         # no partial, no temporary


# ------------------------------------------------------------------ one failure, not all


def test_save_from_a_point_mass_urdf_link_warns_and_writes(data_dir, tmp_path, capsys):
    rc = main(["diagnose", "--robot", str(data_dir / "two.urdf"), "--data",
               str(data_dir / "two.csv"), "--kinds", "inertial,viscous", "--ladder", "2",
               "--save", str(tmp_path / "m.toml"), "--json", str(tmp_path / "o.json")])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert "warning: the reference (URDF) link parameters of joint j2 (smallest " \
           "pseudo-inertia eigenvalue 0) are degenerate" in cap.err
    rep = json.loads((tmp_path / "o.json").read_text())
    assert rep["outputs"]["save"]["written"] is True
    saved = load_urdf(data_dir / "two.urdf", tmp_path / "m.toml")
    for i in range(1, saved.model.njoints):    # every saved link consistent (to round-off)
        lam = np.linalg.eigvalsh(_pseudo_inertia(saved.model.inertias[i].toDynamicParameters()))
        assert lam[0] >= -1e-12 * lam[-1]


def test_save_refused_still_writes_json_and_report(data_dir, tmp_path, capsys, monkeypatch):
    import pfva_dyn.diagnose as D

    def refuse(path, spec):
        raise ValueError("the spec cannot be written (a refusal for the test)")

    monkeypatch.setattr(D, "save_model", refuse)
    rc = main(["diagnose", "--robot", str(data_dir / "two.urdf"), "--data",
               str(data_dir / "two.csv"), "--kinds", "inertial,viscous", "--ladder", "2",
               "--save", str(tmp_path / "m.toml"), "--json", str(tmp_path / "o.json"),
               "--report", str(tmp_path / "rep")])
    cap = capsys.readouterr()
    assert rc == 1
    assert f"error: save {tmp_path / 'm.toml'} not written: the spec cannot be written" in cap.err
    rep = json.loads((tmp_path / "o.json").read_text())
    assert rep["ladder"][1]["added"] == "inertial@j1.joint"      # the full ladder is kept
    s = rep["outputs"]["save"]
    assert s["written"] is False
    assert "a refusal for the test" in s["error"]
    assert rep["outputs"]["report_html"]["written"] and rep["outputs"]["json"]["written"]
    assert (tmp_path / "rep" / "report.html").stat().st_size > 1000
    assert json.loads((tmp_path / "rep" / "report.json").read_text())["outputs"]["save"] == s
    assert not (tmp_path / "m.toml").exists()


