"""Bad options and arguments: every command and the main library entry points end with a
named error (the option or argument, the value, what was expected) and exit 2, or run with a
warning that says what is doubtful; no traceback, no silent acceptance."""

from __future__ import annotations

import math
import re
import warnings

import numpy as np
import pytest

from pfva_dyn.cli import _parser, main
from pfva_dyn.model import arm3r


def _cli(capsys, *argv):
    rc = main([str(a) for a in argv])
    cap = capsys.readouterr()
    assert "Traceback" not in cap.err
    return rc, cap.out, cap.err


BASE = ["study", "rsf", "--robot", "arm3r", "--task", "fourier"]
STUDY = [*BASE, "--values", "10", "20"]
BAD_OPTIONS = [
    (["bench", "--T", "0"], r"--T = 0; expected a whole number >= 2"),
    (["bench", "--repeats", "-1"], r"--repeats = -1; expected a whole number >= 1"),
    (["bench", "--batch", "0"], r"--batch = 0; expected a whole number >= 1"),
    (["bench", "--pairs", "-1"], r"--pairs = -1; expected a whole number >= 0"),
    (["bench", "--min-time", "0"], r"--min-time = 0.0; expected > 0"),
    (["bench", "--mujoco-seconds", "nan"], r"--mujoco-seconds = nan; expected a finite"),
    (["bench", "--robots", "nosuch"], r"unknown benchmark robot 'nosuch'"),
    (["bench", "--robots", "3r", "--mujoco-robot", "nosuch"],
     r"unknown benchmark robot 'nosuch'"),
    ([*STUDY, "--duration", "-5"], r"--duration = -5.0; expected > 0"),
    ([*STUDY, "--workers", "0"], r"--workers = 0; expected a whole number >= 1"),
    ([*STUDY, "--timeout", "-1"], r"--timeout = -1.0; expected > 0"),
    ([*BASE, "--range", "1", "10", "--generations", "0"],
     r"--generations = 0; expected a whole number >= 1"),
    ([*BASE, "--range", "1", "10", "--pop-size", "0"],
     r"--pop-size = 0; expected a whole number >= 2"),
    ([*STUDY, "--samples", "1"], r"--samples = 1; expected a whole number >= 2"),
    (["view", "--robot", "arm3r", "--html", "{tmp}/x.html", "--start", "-5"],
     r"--start = -5.0; expected >= 0"),
    (["view", "--robot", "arm3r", "--start", "3"], r"--start applies to --html pages"),
    (["view", "--robot", "arm3r", "--html", "{tmp}/x.html", "--speed", "0"],
     r"--speed = 0.0; expected > 0"),
    (["view", "--robot", "arm3r", "--study", "{tmp}/none", "--design", "0", "--html",
      "{tmp}/x.html"], r"--study '.*/none': no results.parquet there"),
    (["demo", "--out", "{tmp}/file"], r"--out '.*/file' exists and is not a folder"),
]


@pytest.mark.parametrize("argv, message", BAD_OPTIONS,
                         ids=[" ".join(a[:1] + a[-2:]) for a, _ in BAD_OPTIONS])
def test_bad_option_named_before_any_work(argv, message, tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    rc, out, err = _cli(capsys, *argv, *(["--out", tmp_path / "o"] if argv[0] in
                                         ("study", "bench") and "--out" not in argv else []))
    assert rc == 2, err
    assert re.search(rf"pfva {argv[0]}: error: {message}", err), err
    assert out == "" and not (tmp_path / "o").exists()   # nothing done, nothing written


def test_view_start_past_the_end_of_the_run(tmp_path, capsys):
    from pfva_dyn.diagnose import generate
    from pfva_dyn.measure import write_measurement

    m, _ = generate(arm3r.robot(case=3), duration=2.0, dt=1e-2, seed=0)
    run = write_measurement(m, tmp_path / "run.csv")
    rc, _, err = _cli(capsys, "view", "--robot", "arm3r", "--run", run, "--html",
                      tmp_path / "x.html", "--start", "1e6", "--primitive")
    assert rc == 2
    assert re.search(r"start time 1e\+06 s \(export_html start, pfva view --start\) is past "
                     r"the end of the animation; expected an animation time in \[0, 2\.0\d*\] s",
                     err), err
    assert not (tmp_path / "x.html").exists()


def test_export_html_start_checked_before_work(tmp_path):
    from pfva_dyn.view import export_html

    with pytest.raises(ValueError, match=r"export_html: start = -3; expected >= 0"):
        export_html(arm3r.robot(case=3), None, tmp_path / "x.html", start=-3)


@pytest.mark.parametrize("value", ["-9.81e0", "-1e1", "-9.81", "-.5e+1"])
def test_negative_numbers_in_scientific_notation_are_values(value):
    args = _parser().parse_args(["diagnose", "--robot", "arm3r", "--data", "x.csv",
                                 "--gravity", "0", value, "0"])
    assert args.gravity == [0.0, float(value), 0.0]


# ---------------------------------------------------------------------- library
def test_dynamics_refuse_empty_and_non_numeric_states():
    from pfva_dyn import dynamics as D

    rob = arm3r.robot(case=3)
    z = np.zeros((0, rob.m))
    for f in (D.inverse_dynamics, D.forward_dynamics):
        with pytest.raises(ValueError, match=r"phi has no samples \(shape \(0, 6\)\); expected "
                                             r"\(6,\) or \(T, 6\) with T >= 1"):
            f(rob, z, z, z)
    with pytest.raises(ValueError, match=r"phi = 'x'; expected an array of real numbers"):
        D.inverse_dynamics(rob, "x", z, z)


@pytest.mark.parametrize("kw, message", [
    ({"duration": -1}, r"exciting_trajectory: duration = -1; expected > 0"),
    ({"duration": math.nan}, r"duration = nan; expected a finite real number"),
])
def test_exciting_trajectory_arguments(kw, message):
    from pfva_dyn.dynamics import exciting_trajectory

    with pytest.raises(ValueError, match=message):
        exciting_trajectory(arm3r.robot(case=3), **kw)


def _wall_run(integrator, dt, t_end=1.3):
    from pfva_dyn.model.prototype import I_VF, I_VV, prototype_robot
    from pfva_dyn.simulate import Event, JointObstacle, Simulation, TorqueCommand, trapezoid

    robot = prototype_robot()
    ref = trapezoid(29.42, 70.219)
    cmd = TorqueCommand(lambda t: np.array([I_VV, I_VF]) * ref(t)[2])
    wall = JointObstacle("joint1", math.radians(50), 94_000.0, lever=0.5)
    sim = Simulation(robot, cmd, environment=[wall], events=[Event.contact(wall, robot)])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = sim.run(t_end, integrator=integrator, dt=dt, energy_check="off")
    return res, [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)]


@pytest.mark.parametrize("integrator, dt, words", [
    ("rk4", 10.0, [r"only 1 step\(s\), ending at t = 10 s",
                   r"exceeds the stable step of rk4, 0.0102 s"]),
    ("euler", 1.0, [r"only 2 step\(s\)", r"exceeds the stable step of euler, 0.00731 s"]),
    ("rk4", 0.01, [r"dt = 0.01 s is too coarse to resolve a contact \(environment stiffness "
                   r"9.4e\+04 N·m/rad .* it lasts about 0.0115 s\)"]),
])
def test_coarse_steps_warned(integrator, dt, words):
    """The README's wall: rk4 at dt = 0.01 s misses the impact (peak force 0 instead of
    ~255 N at 2.5e-4 s): a warning says so before the run."""
    _, notes = _wall_run(integrator, dt)
    assert len(notes) == len(words)
    for note, w in zip(notes, words):
        assert re.search(w, note), note


def test_readme_step_resolves_the_wall_without_a_warning():
    res, notes = _wall_run("rk4", 2.5e-4)
    assert notes == []
    assert float(np.max(next(iter(res.contact.values())))) > 200.0


def test_simulation_arguments_named():
    from pfva_dyn.simulate import Simulation, simulate

    rob = arm3r.robot(case=3)
    with pytest.raises(ValueError, match=r"Simulation.run: dt = 'x'; expected a real number"):
        simulate(rob, None, 0.1, dt="x")
    with pytest.raises(TypeError, match=r"Simulation: environment element 3 is not one"):
        Simulation(rob, None, environment=3)
