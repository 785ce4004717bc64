"""A Coulomb friction that reverses over a presliding displacement (Dahl's model), and the
diagnosis that finds it (issue 29: real logs better than least squares).

On the real Panda log the textbook model with every Coulomb friction reversing over a few
milliradians predicts the held-out torques 10 % better than with the sign, joint 7's twice as
well. The switch is checked against a step-by-step integration of Dahl's equation, its energy
over closed cycles (passive: a hysteresis loop), the effect's evaluation along a run and per
state, and the diagnosis on generated runs with and without it.
"""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pfva_dyn import resolve_robot
from pfva_dyn.cli import main
from pfva_dyn.diagnose import Habits, generate
from pfva_dyn.measure import write_measurement
from pfva_dyn.model import effects as fx
from pfva_dyn.model.effects import effect_from_dict, presliding_switch


def _dahl(q: np.ndarray, xs: float) -> np.ndarray:
    """Dahl's du/dq = (1 − u)/x_s forwards, −u/x_s backwards, one exact step per sample."""
    d = np.diff(q)
    nz = np.flatnonzero(d)
    u = np.empty(q.size)
    u[0] = float(d[nz[0]] > 0)
    for i, dx in enumerate(d, start=1):
        u[i] = 1 - (1 - u[i - 1]) * np.exp(-dx / xs) if dx > 0 else u[i - 1] * np.exp(dx / xs)
    return u


@pytest.mark.parametrize("xs", [1e-5, 1e-3, 0.1])
def test_the_switch_is_dahls_equation_integrated(xs):
    rng = np.random.default_rng(3)
    q = np.cumsum(rng.normal(size=4000)) * 1e-3
    u = presliding_switch(q, xs)
    assert np.abs(u - _dahl(q, xs)).max() < 1e-10
    assert u.min() >= 0.0 and u.max() <= 1.0
    both = presliding_switch(np.column_stack([q, -q]), xs)   # columns are independent
    assert np.allclose(both[:, 0], u) and np.allclose(both[:, 1], 1.0 - u, atol=1e-12)


def test_a_tiny_displacement_is_the_sign_and_a_long_slide_saturates():
    t = np.linspace(0, 4 * np.pi, 8001)
    q = np.sin(t)
    u = presliding_switch(q, 1e-9)
    moving = np.abs(np.cos(t[1:])) > 1e-3
    assert np.allclose(u[1:][moving], (np.diff(q) > 0)[moving], rtol=0, atol=1e-15)
    u = presliding_switch(q, 0.05)
    # a quarter period forwards (1 rad = 20 x_s) from a reversal: saturated to e^-20
    assert abs(u[np.argmin(np.abs(t - np.pi / 2 - 2 * np.pi))] - 1.0) < 1e-8
    # just after a reversal the friction has not switched yet
    k = int(np.argmin(np.abs(t - 3 * np.pi / 2))) + 5
    assert 0.0 < u[k] < 0.05


@settings(max_examples=30, deadline=None)
@given(amp=st.floats(1e-3, 1.0), xs=st.floats(1e-4, 0.05), fp=st.floats(0.1, 3.0),
       fn=st.floats(0.1, 3.0))
def test_a_closed_cycle_dissipates(amp, xs, fp, fn):
    """Over whole cycles the friction's work ∮ τ dq ≥ 0 (Dahl's model is passive: its
    bristles give back only what they stored), though not at every instant."""
    t = np.linspace(0.0, 6 * np.pi, 6001)
    q = amp * np.sin(t)
    c = fx.Coulomb("j", "motor", fp, fn, presliding=xs)
    tau = c.torque(q[:, None], np.gradient(q, t)[:, None], ["j.motor"], series=True)[:, 0]
    half = t.size // 3   # the cycles after the first (its start is saturated, not cyclic)
    work = np.sum(0.5 * (tau[half + 1:] + tau[half:-1]) * np.diff(q[half:]))
    assert work >= -1e-9 * (fp + fn) * amp


def test_the_effect_along_a_run_and_per_state():
    q = np.linspace(0.0, 0.01, 11)[:, None]
    v = np.full_like(q, 1.0)
    c = fx.Coulomb("j", "motor", 2.0, 1.0, presliding=0.002)
    along = c.torque(q, v, ["j.motor"], series=True)[:, 0]
    u = presliding_switch(q[:, 0], 0.002)
    assert np.allclose(along, 2.0 * u + 1.0 * (u - 1.0))
    # every row a state of its own (a simulation step, a batch of configurations): the sign
    assert np.allclose(c.torque(q, v, ["j.motor"]), 2.0)
    assert np.allclose(c.torque(q[0], -v[0], ["j.motor"]), -1.0)
    d = c.to_dict()
    assert d["presliding"] == 0.002 and effect_from_dict(d) == c
    assert "presliding" not in fx.Coulomb("j", "motor", 1.0).to_dict()   # files as before
    with pytest.raises(ValueError, match="Coulomb.presliding must be a finite value >= 0"):
        fx.Coulomb("j", "motor", 1.0, presliding=-1e-3)
    with pytest.raises(ValueError, match="displacement = 0"):
        presliding_switch(q, 0.0)


def test_the_searchs_cross_validation_is_that_of_the_whole_columns():
    """``coulomb_cv`` (the other columns' Gram formed once) gives delay.cv_rms of the
    textbook columns with the Coulomb columns replaced, to rounding."""
    from pfva_dyn.diagnose import prepare
    from pfva_dyn.diagnose.selection.delay import (
        _input_columns,
        _scaled_rows,
        cv_parts,
        cv_rms,
        run_folds,
    )
    from pfva_dyn.diagnose.selection.merit import least_squares_columns
    from pfva_dyn.diagnose.selection.presliding import coulomb_cv

    robot = resolve_robot("ur5")
    n = robot.joint_names
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m, _ = generate(robot, [fx.Coulomb(n[1], "motor", 1.0)], duration=12.0, dt=2e-3,
                        seed=4)
        run = prepare(m, robot, cutoff_hz=10.0, held_out=0.3)
    X = least_squares_columns(robot, run)[0]
    k = len(run.channels)
    cc = X.shape[2] - 3 * k + 3 * np.arange(k)
    X = np.concatenate([X, _input_columns(robot, run)], axis=2)
    train, y, _, folds = run_folds(run, k)
    fast = coulomb_cv(X, cc, train, y, folds)
    rng = np.random.default_rng(1)
    for scale in (0.0, 0.5):
        Z = X[:, np.arange(k), cc] + scale * rng.normal(size=(X.shape[0], k))
        Xc = X.copy()
        Xc[:, np.arange(k), cc] = Z
        A = _scaled_rows(Xc, train)
        slow = cv_rms(A, A.T @ A, cv_parts(A, folds), y, train)
        assert abs(fast(Z) / slow - 1.0) < 1e-9, (fast(Z), slow)


def _diagnose(tmp_path, capsys, hidden, seed, habits=None, extra=()):
    robot = resolve_robot("ur5")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m, _ = generate(robot, hidden(robot.joint_names), duration=20.0, dt=2e-3, seed=seed,
                        habits=habits)
    f = str(write_measurement(m, tmp_path / "run.csv"))
    js, toml = tmp_path / "r.json", tmp_path / "m.toml"
    assert main(["diagnose", "--robot", "ur5", "--data", f, "--held-out", "0.3",
                 "--json", str(js), "--save", str(toml), *extra]) == 0
    return json.loads(js.read_text()), capsys.readouterr().out, toml


@pytest.mark.parametrize("seed", [1, 2])
def test_a_hidden_presliding_is_found_named_and_saved(tmp_path, capsys, seed):
    """A UR5 whose shoulder's Coulomb friction (1.0 N·m) reverses over 4 mrad, and a viscous
    elbow: the presliding is found within 20 %, the delay search does not take it for a
    delay, the levels are named within 20 %, nothing is left, and the saved model holds it."""
    rep, out, toml = _diagnose(
        tmp_path, capsys,
        lambda n: [fx.Coulomb(n[1], "motor", 1.0, presliding=0.004), fx.Viscous(n[2], "motor",
                                                                                1.0)], seed)
    n = resolve_robot("ur5").joint_names
    ps = rep["setup"]["presliding"]
    assert ps["kept"], ps
    assert abs(ps["displacement_rad"][f"{n[1]}.tau"] / 0.004 - 1) < 0.2, ps
    assert not rep["setup"]["torque_delay"]["kept"], rep["setup"]["torque_delay"]
    coul = next(e for e in rep["fitted"] if e["kind"] == "coulomb" and e["joint"] == n[1])
    for name in ("fc_pos", "fc_neg"):
        assert abs(coul["params"][name]["value"] - 1.0) < 0.2, coul
    assert rep["nothing_left"], out
    assert "reversing over" in out and "mrad of travel (presliding)" in out
    assert rep["merit"]["ratio_to_least_squares"] < 0.5
    saved = toml.read_text()
    assert "presliding = " in saved


@pytest.mark.parametrize("seed, habits", [(1, None), (2, None),
                                          (1, Habits(gain_error=0.05, torque_quantum=0.02,
                                                     rate=(150, 250)))])
def test_a_coulomb_friction_without_presliding_keeps_its_sign(tmp_path, capsys, seed, habits):
    """The same UR5 with a Coulomb friction that switches with the sign (and current-based
    torques on one run): no presliding is kept, and the run's words say none."""
    rep, out, toml = _diagnose(
        tmp_path, capsys,
        lambda n: [fx.Coulomb(n[1], "motor", 1.0), fx.Viscous(n[2], "motor", 1.0)], seed,
        habits)
    assert not rep["setup"]["presliding"]["kept"], rep["setup"]["presliding"]
    assert "presliding" not in out.split("summary:")[-1]
    assert "presliding" not in toml.read_text()


def test_the_presliding_given_on_the_command_line(tmp_path, capsys):
    """``--presliding RAD`` puts it on every channel (said as given, nothing searched);
    ``--presliding 0`` keeps the sign: the same hidden 4 mrad then predicts worse."""
    def hidden(n):
        return [fx.Coulomb(n[1], "motor", 1.0, presliding=0.004), fx.Viscous(n[2], "motor", 1.0)]

    rep, out, toml = _diagnose(tmp_path, capsys, hidden, 1, extra=("--presliding", "0.004"))
    ps = rep["setup"]["presliding"]
    assert ps["why"] == "given" and set(ps["displacement_rad"].values()) == {0.004}, ps
    assert "presliding = 0.004" in toml.read_text()
    given = rep["merit"]["ratio_to_least_squares"]
    rep, out, toml = _diagnose(tmp_path, capsys, hidden, 1, extra=("--presliding", "0"))
    assert not rep["setup"]["presliding"]["kept"] and "presliding" not in toml.read_text()
    assert rep["merit"]["ratio_to_least_squares"] > 2 * given
    with pytest.raises(SystemExit):
        main(["diagnose", "--robot", "ur5", "--data", "x.csv", "--presliding", "-1"])
    assert "expected a finite displacement >= 0 rad" in capsys.readouterr().err


def test_the_frictions_lag_is_not_taken_for_a_delay(tmp_path, capsys):
    """A 100 Hz proxy of an industrial arm (issue 29's): every UR5 joint's Coulomb friction
    (2.0 / 1.6 N·m) reverses over 3 mrad beside a viscous one, the torques are currents
    times a constant 6 % off, 90–110 Hz steps, judged on a separate run. The delay search
    alone took the frictions' lag for a 54 ms delay (the figure of merit 0.63 × least
    squares); with the presliding looked for on the run without it, no delay is kept and
    every joint's presliding is found within 20 %."""
    robot = resolve_robot("ur5")
    hidden = [e for j in robot.joint_names for e in (
        fx.Coulomb(j, "motor", 2.0, 1.6, presliding=0.003), fx.Viscous(j, "motor", 1.5))]
    habits = Habits(gain_error=0.06, torque_quantum=0.02, rate=(90, 110))
    files = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for seed, role, duration in ((3, "fit", 40.0), (4, "val", 20.0)):
            m, _ = generate(robot, hidden, duration=duration, dt=1e-2, seed=seed, habits=habits)
            files.append(str(write_measurement(m, tmp_path / f"{role}.csv")))
    js = tmp_path / "r.json"
    assert main(["diagnose", "--robot", "ur5", "--data", files[0], "--validate", files[1],
                 "--json", str(js)]) == 0
    rep = json.loads(js.read_text())
    assert not rep["setup"]["torque_delay"]["kept"], rep["setup"]["torque_delay"]
    xs = rep["setup"]["presliding"]["displacement_rad"]
    assert len(xs) == 6 and all(abs(x / 0.003 - 1) < 0.2 for x in xs.values()), xs
    assert rep["merit"]["ratio_to_least_squares"] < 0.2, rep["merit"]


SHARED = Path(os.environ.get("PFVA_SHARED", Path(__file__).resolve().parents[2] / "shared"))
PANDA = SHARED / "data" / "real" / "panda-gaz2019"


def test_the_real_panda_friction_presliding(tmp_path, capsys):
    """The real Panda log at the command's defaults: every joint's Coulomb friction reverses
    over 1–6 mrad, and the saved model predicts the held-out part better than least squares
    by more than the issue asks (0.9 ×); before presliding 0.96 ×."""
    if not (PANDA / "exciting_traj_torques.txt").is_file():
        pytest.skip(f"Panda gaz2019 data not found at {PANDA} (set PFVA_SHARED)")
    js = tmp_path / "p.json"
    assert main(["diagnose", "--robot", "panda", "--data", str(PANDA), "--map",
                 "panda_gaz2019", "--held-out", "0.3", "--ladder", "20",
                 "--json", str(js)]) == 0
    rep = json.loads(js.read_text())
    xs = rep["setup"]["presliding"]["displacement_rad"]
    assert len(xs) == 7 and all(1e-3 < x < 6e-3 for x in xs.values()), xs
    assert rep["merit"]["ratio_to_least_squares"] < 0.9, rep["merit"]
