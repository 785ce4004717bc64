"""Bad input to the diagnosis library and ``pfva diagnose``: wrong objects, calls out of
order, runs too short or without any torque, absurd magnitudes: a named error or a warning,
never an AttributeError or a ZeroDivisionError."""

from __future__ import annotations

import re

import pytest

from pfva_dyn.cli import main
from pfva_dyn.diagnose import KINDS, Identifier, generate, prepare
from pfva_dyn.measure import MeasurementError, MissingChannelError, write_measurement
from pfva_dyn.model import arm3r
from pfva_dyn.model.effects import Coulomb


@pytest.fixture(scope="module")
def robot():
    return arm3r.robot(case=3)


@pytest.fixture(scope="module")
def meas(robot):
    m, _ = generate(robot, [Coulomb("joint2", "fa", 0.4, 0.4)], duration=3.0, dt=2e-3, seed=4)
    return m


@pytest.fixture(scope="module")
def run(meas, robot):
    return prepare(meas, robot)


@pytest.mark.parametrize("arg, words", [
    ("str", r"Identifier.fit: run = 'str' \(str\); expected a PreparedRun: "
            r"prepare\(measurement, robot\) first"),
    (None, r"Identifier.fit: run = None \(NoneType\); expected a PreparedRun"),
])
def test_fit_refuses_what_is_not_a_prepared_run(robot, arg, words):
    with pytest.raises(TypeError, match=words):
        Identifier(robot).fit(arg)


def test_fit_on_a_measurement_says_prepare_first(robot, meas):
    with pytest.raises(TypeError, match=r"Identifier.fit: run is a Measurement; expected a "
                                        r"PreparedRun: prepare\(measurement, robot\) first"):
        Identifier(robot).fit(meas)


@pytest.mark.parametrize("call", ["ladder", "save", "rank", "predict", "score", "residual",
                                  "fitted_effects"])
def test_calls_before_fit_say_fit_first(robot, call, tmp_path):
    ident = Identifier(robot)
    args = (tmp_path / "m.toml",) if call == "save" else ()
    with pytest.raises(ValueError, match=rf"Identifier.{call}: not fitted yet; call "
                                         r"fit\(run\) first"):
        getattr(ident, call)(*args)


def test_ladder_refuses_negative_rungs(robot, run):
    ident = Identifier(robot, kinds=["coulomb"]).fit(run)
    for bad in (-3, 1.5, "2"):
        with pytest.raises(ValueError, match=rf"Identifier.ladder: max_rungs = {bad!r}; "
                                             r"expected a whole number >= 0"):
            ident.ladder(bad)
    assert len(ident.ladder(0)) == 1   # 0: the baseline alone, on purpose


def test_add_an_unknown_kind_lists_the_kinds(robot, run):
    ident = Identifier(robot, kinds=["coulomb"]).fit(run)
    with pytest.raises(ValueError, match=rf"Identifier.add: kind = 'friction'; expected one "
                                         rf"of {re.escape(str(list(KINDS)))}"):
        ident.add("friction", "joint2", "fa")
    with pytest.raises(KeyError, match=r"no candidate 'coulomb' at joint 'joint9'.*available: "
                                       r"\['coulomb@joint1.fa'"):
        ident.add("coulomb", "joint9", "fa")


def test_a_run_with_angles_and_no_torque(robot, meas, tmp_path, capsys):
    angles = meas.select([n for n in meas.names if not n.endswith(".tau")])
    with pytest.raises(MissingChannelError, match=r"no torque channel to compare: every "
                                                  r"joint is kinematic"):
        prepare(angles, robot, kinematic=list(robot.joint_names))
    f = write_measurement(angles, tmp_path / "angles.csv")
    rc = main(["diagnose", "--robot", "arm3r", "--data", str(f)])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err
    assert "no torque channel to compare" in err


@pytest.mark.parametrize("rows", [1, 2])
def test_too_short_a_run(robot, meas, rows, tmp_path, capsys):
    short = meas.slice(0, rows)
    with pytest.raises(MeasurementError, match=rf"the run has {rows} sample\(s\); expected at "
                                               "least 3"):
        prepare(short, robot)
    f = write_measurement(short, tmp_path / "short.csv")
    rc = main(["diagnose", "--robot", "arm3r", "--data", str(f)])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err and f"has {rows} sample(s)" in err


@pytest.mark.parametrize("kw, words", [
    ({"duration": -1}, r"generate: duration = -1; expected > 0"),
    ({"dt": 0}, r"generate: dt = 0; expected > 0"),
    ({"dt": float("nan")}, r"generate: dt = nan; expected a finite real number"),
    ({"duration": 1.0, "dt": 2.0}, r"generate: dt = 2.0 s is not smaller than duration = 1.0"),
])
def test_generate_arguments(robot, kw, words):
    with pytest.raises(ValueError, match=words):
        generate(robot, **kw)


def test_prepare_warns_of_absurd_magnitudes(robot, meas):
    big = meas.with_columns({"joint1.va.tau": meas.channel("joint1.va.tau") * 1e30})
    with pytest.warns(UserWarning, match=r"joint1.va.tau reaches .*e\+29 N·m \(or N\), beyond "
                                         "any robot"):
        prepare(big, robot)


def test_identifier_save_names_the_users_path(robot, run, tmp_path):
    """A path that cannot be written (here: below a file) is named, not a temporary file."""
    ident = Identifier(robot, kinds=["coulomb"]).fit(run)
    (tmp_path / "a-file").write_text("x")
    target = tmp_path / "a-file" / "model.toml"
    with pytest.raises(OSError, match=re.escape(str(target))):
        ident.save(target)
    ok = ident.save(tmp_path / "model.toml")
    assert "[joints.joint1]" in ok.read_text()


def test_prepare_names_columns_it_does_not_read(robot, meas):
    m = meas.with_columns({"joint1.va.torque": meas.channel("joint1.va.tau")})
    with pytest.warns(UserWarning, match=r"the run: 1 column\(s\) map to no channel of the "
                                         r"robot and are ignored: 'joint1.va.torque'"):
        prepare(m, robot)
