"""The hostile sweep's open cases in the diagnosis: a dead (all-zero) torque channel, the grid
arguments of ``prepare``, the arguments of ``generate`` and a run too short for the fitting
grid. Each is refused naming the argument, the value and what was expected, or diagnosed
without a traceback."""

from __future__ import annotations

import re

import numpy as np
import pytest

from pfva_dyn.cli import main
from pfva_dyn.diagnose import KINDS, Identifier, generate, prepare
from pfva_dyn.measure import Measurement, MeasurementError, write_measurement
from pfva_dyn.model import arm3r, resolve_robot
from pfva_dyn.model.effects import Coulomb


@pytest.fixture(scope="module")
def robot():
    return arm3r.robot(case=3)


@pytest.fixture(scope="module")
def meas(robot):
    m, _ = generate(robot, [Coulomb("joint2", "fa", 0.4, 0.4)], duration=3.0, dt=2e-3, seed=4)
    return m


def _zeroed(m: Measurement, cols: list[str]) -> Measurement:
    return Measurement(m.t, {c: np.zeros(len(m)) if c in cols else m.channel(c)
                             for c in m.columns}, meta=dict(m.meta))


# -- a dead torque channel ---------------------------------------------------------------------
@pytest.mark.parametrize("dead", ["one", "all"])
def test_dead_torque_channel_gives_no_candidates_and_the_run_is_diagnosed(robot, meas, dead):
    """A torque channel at 0 in every sample: the efficiency kind fitted it exactly with
    a = -1 (η_forward = 1 / (1 + a): a ZeroDivisionError); it now proposes nothing there."""
    taus = [c for c in meas.columns if c.endswith(".tau")]
    cols = ["joint2.va.tau"] if dead == "one" else taus
    with pytest.warns(UserWarning, match=r"joint2\.va\.tau is 0 in every sample"):
        run = prepare(_zeroed(meas, cols), robot)
    ident = Identifier(robot, kinds=list(KINDS)).fit(run)
    dead_k = {run.channels.index(c[:-4] + ".tau") for c in cols}
    on_dead = [k for k, c in ident.candidates_.items()
               if "channel" in c.extra and c.extra["channel"] in dead_k]
    assert on_dead == []
    if dead == "one":   # the other channels keep their candidates
        assert any(c.kind == "efficiency" for c in ident.candidates_.values())
    ident.ladder(1)
    assert len(ident.added_) == 1 and ident.ranking_
    assert np.all(np.isfinite(ident.residual()))


def test_efficiency_of_a_zero_transmitted_torque_is_inf_not_a_division_error(robot, meas):
    ident = Identifier(robot, kinds=["efficiency"]).fit(prepare(meas, robot))
    c = next(c for c in ident.candidates_.values() if c.kind == "efficiency")
    p = c.physical_params(np.array([-1.0, -1.0]), np.array([0.1, 0.1]))
    assert p["eta_forward"] == {"value": np.inf, "std": None}
    assert p["eta_backdrive"]["value"] == 0.0
    q = c.physical_params(np.array([0.25, -0.2]), np.array([0.1, 0.1]))   # unchanged
    assert q["eta_forward"]["value"] == pytest.approx(0.8)
    assert q["eta_forward"]["std"] == pytest.approx(0.1 / 1.25 ** 2)


#: a ROS-style SCARA (the sweep's): a revolute joint with a SimpleTransmission (a gear), a
#: continuous and a prismatic joint, all direct: there the efficiency kind fitted a zero
#: torque channel exactly (a = -1)
SCARA = """<?xml version="1.0"?>
<robot name="scara">
  <link name="world"/>
  <joint name="base_joint" type="fixed"><parent link="world"/><child link="base"/></joint>
  <link name="base"><inertial><mass value="2"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" effort="40" velocity="3"/></joint>
  <link name="upper"><inertial><origin xyz="0.15 0 0"/><mass value="1.5"/>
    <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial></link>
  <joint name="elbow" type="continuous"><parent link="upper"/><child link="fore"/>
    <origin xyz="0.3 0 0"/><axis xyz="0 1 0"/><limit effort="20" velocity="4"/></joint>
  <link name="fore"><inertial><origin xyz="0.1 0 0"/><mass value="0.8"/>
    <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.008" iyz="0" izz="0.008"/></inertial></link>
  <joint name="lift" type="prismatic"><parent link="fore"/><child link="quill"/>
    <origin xyz="0.2 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.1" upper="0.1" effort="100" velocity="0.5"/></joint>
  <link name="quill"><inertial><origin xyz="0 0 -0.05"/><mass value="0.3"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.0005"/></inertial></link>
  <transmission name="shoulder_trans"><type>transmission_interface/SimpleTransmission</type>
    <joint name="shoulder"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="shoulder_motor"><mechanicalReduction>50</mechanicalReduction>
    </actuator></transmission>
</robot>
"""


@pytest.mark.parametrize("dead", ["shoulder.tau", "all"])
def test_cli_diagnoses_a_run_with_dead_torque_channels(dead, tmp_path, capsys):
    """``pfva diagnose`` with every kind on a run whose torque channels are all zero (or one
    of them): diagnosed, the dead channels named in a warning, no traceback."""
    urdf = tmp_path / "scara.urdf"
    urdf.write_text(SCARA)
    scara = resolve_robot(str(urdf))
    m, _ = generate(scara, [Coulomb("elbow", "motor", 0.3, 0.3)], duration=3.0, dt=4e-3,
                    seed=11)
    taus = [c for c in m.columns if c.endswith(".tau")]
    p = tmp_path / "run.csv"
    write_measurement(_zeroed(m, taus if dead == "all" else [dead]), p)
    rc = main(["diagnose", "--robot", str(urdf), "--data", str(p), "--ladder", "1"])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert rc == 0, err
    for c in taus if dead == "all" else [dead]:
        assert f"{c} is 0 in every sample" in err


# -- prepare ------------------------------------------------------------------------------------
@pytest.mark.parametrize("kw, words", [
    (dict(edge=-1.0), r"prepare: edge = -1\.0; expected >= 0"),
    (dict(edge=float("nan")), r"prepare: edge = nan; expected a finite real number"),
    (dict(edge="1"), r"prepare: edge = '1'; expected a real number"),
    (dict(fit_dt=-1.0), r"prepare: fit_dt = -1\.0; expected > 0"),
    (dict(fit_dt=0), r"prepare: fit_dt = 0; expected > 0"),
    (dict(fit_dt=float("inf")), r"prepare: fit_dt = inf; expected a finite real number"),
])
def test_prepare_grid_arguments_refused_naming_argument_value_range(robot, meas, kw, words):
    with pytest.raises(ValueError, match=words):
        prepare(meas, robot, **kw)


def test_prepare_grid_arguments_in_range_accepted(robot, meas):
    run = prepare(meas, robot, edge=0.0, fit_dt=0.01)
    assert run.meta["fit_grid"]["edge_s"] == 0.0
    assert run.meta["fit_grid"]["fit_dt"] == pytest.approx(5 * run.dt)   # 0.01 s, 2 ms steps
    assert run.dt == pytest.approx(2e-3, rel=1e-2)


@pytest.mark.parametrize("rows", [5, 12])
def test_a_run_too_short_for_the_grid_says_how_long_a_run_is_needed(robot, meas, rows):
    short = Measurement(meas.t[:rows], {c: meas.channel(c)[:rows] for c in meas.columns})
    with pytest.raises(MeasurementError) as e:
        prepare(short, robot)
    msg = str(e.value)
    m = re.search(rf"the run has {rows} samples .*nothing is left on the fitting grid after "
                  r"trimming ([0-9.]+) s of filter edges at both ends; expected a run of at "
                  r"least (\d+) samples \(([0-9.]+) s at its step of ([0-9.]+) s\)", msg)
    assert m, msg
    edge, need, secs, dt = float(m[1]), int(m[2]), float(m[3]), float(m[4])
    assert dt == pytest.approx(2e-3, rel=0.1) and edge > 0.05
    assert need > 2 * edge / dt + 1 > rows and secs == pytest.approx((need - 1) * dt, rel=1e-3)


def test_the_run_length_asked_for_is_enough_and_one_sample_fewer_is_not(robot):
    """On a uniform 2 ms run with a 20 ms edge and the fitting step dt: 2·10 + 1 + 1 = 22."""
    m, _ = generate(robot, [], duration=1.0, dt=2e-3, seed=1, jitter=0.0)
    kw = dict(edge=0.02, fit_dt=2e-3, cutoff_hz=50.0)

    def first(n):
        return Measurement(m.t[:n], {c: m.channel(c)[:n] for c in m.columns})

    with pytest.raises(MeasurementError, match=r"the run has 21 samples \(0\.04 s\).*expected "
                                               r"a run of at least 22 samples \(0\.042 s at its "
                                               r"step of 0\.002 s\)"):
        prepare(first(21), robot, **kw)
    assert prepare(first(22), robot, **kw).meta["fit_grid"]["samples"] == 2


def test_cli_short_run_says_how_long_a_run_is_needed(meas, tmp_path, capsys):
    p = tmp_path / "short.csv"
    write_measurement(Measurement(meas.t[:12], {c: meas.channel(c)[:12] for c in meas.columns}),
                      p)
    rc = main(["diagnose", "--robot", "arm3r", "--data", str(p), "--ladder", "1"])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err
    assert re.search(r"expected a run of at least \d+ samples \([0-9.]+ s", err), err


# -- generate -----------------------------------------------------------------------------------
@pytest.mark.parametrize("kw, error, words", [
    (dict(hidden="coulomb"), TypeError,
     r"generate: hidden = 'coulomb'; expected a list of effect objects \(pfva_dyn\.model\."
     r"effects: Viscous, Coulomb, .*\) of the kinds viscous, coulomb, stribeck, .*ratio"),
    (dict(hidden=["coulomb"]), TypeError,
     r"generate: hidden holds 'coulomb', not an effect; expected a list of effect objects"),
    (dict(hidden=3), TypeError, r"generate: hidden = 3; expected a list of effect objects"),
    (dict(encoder_counts=0), ValueError,
     r"generate: encoder_counts = 0; expected a whole number >= 1"),
    (dict(encoder_counts=2.5), ValueError,
     r"generate: encoder_counts = 2\.5; expected a whole number >= 1"),
    (dict(output_encoder_counts=0), ValueError,
     r"generate: output_encoder_counts = 0; expected a whole number >= 1"),
    (dict(torque_noise=-1.0), ValueError, r"generate: torque_noise = -1\.0; expected >= 0"),
    (dict(torque_noise_abs=float("nan")), ValueError,
     r"generate: torque_noise_abs = nan; expected a finite real number"),
    (dict(angle_noise=-0.1), ValueError, r"generate: angle_noise = -0\.1; expected >= 0"),
    (dict(jitter=5.0), ValueError, r"generate: jitter = 5\.0; expected a fraction of dt in "
                                   r"\[0, 1\)"),
    (dict(jitter=1.0), ValueError, r"generate: jitter = 1\.0; expected a fraction of dt in "
                                   r"\[0, 1\)"),
    (dict(jitter=-0.1), ValueError, r"generate: jitter = -0\.1; expected >= 0"),
    (dict(seed="x"), ValueError, r"generate: seed = 'x'; expected a whole number >= 0"),
    (dict(seed=-1), ValueError, r"generate: seed = -1; expected a whole number >= 0"),
])
def test_generate_refuses_naming_argument_value_expected(robot, kw, error, words):
    hidden = kw.pop("hidden", ())
    with pytest.raises(error, match=words):
        generate(robot, hidden, duration=1.0, dt=0.01, **kw)


def test_generate_valid_arguments_unchanged(robot):
    """The checks change no number: a seed as numpy integer, jitter 0 and just below 1."""
    a, _ = generate(robot, (), duration=1.0, dt=0.01, seed=3)
    b, _ = generate(robot, [], duration=1.0, dt=0.01, seed=np.int64(3))
    np.testing.assert_array_equal(a.t, b.t)
    for c in a.columns:
        np.testing.assert_array_equal(a.channel(c), b.channel(c))
    for j in (0.0, 0.99):
        m, _ = generate(robot, (), duration=1.0, dt=0.01, jitter=j)
        assert np.all(np.diff(m.t) > 0)
