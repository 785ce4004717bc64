"""Bad input to ``pfva diagnose``, each with its clear message or behaviour; logs as they
come (delimiters, degrees, gaps, duplicates, windows); pandas interop."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pfva_dyn.cli import _parser, main
from pfva_dyn.diagnose import generate
from pfva_dyn.measure import (
    Measurement,
    MeasurementError,
    motor_side_degrees,
    read_measurement,
    write_measurement,
)
from pfva_dyn.model import arm3r
from pfva_dyn.model.effects import Coulomb

SRC = Path(__file__).resolve().parents[1] / "src" / "pfva_dyn"


@pytest.fixture(scope="module")
def meas():
    rob = arm3r.robot(case=3)
    m, _ = generate(rob, [Coulomb("joint2", "fa", 0.4, 0.4)], duration=5.0, dt=2e-3, seed=4,
                    output_encoder=True)
    return m


@pytest.fixture()
def csv(meas, tmp_path):
    return write_measurement(meas, tmp_path / "run.csv")


def _diag(capsys, *argv):
    rc = main(["diagnose", "--robot", "arm3r", *map(str, argv)])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


@pytest.mark.parametrize("value", ["0", "1.5", "-0.2", "1", "nan"])
def test_held_out_out_of_range(csv, capsys, value):
    rc, out, err = _diag(capsys, "--data", csv, "--held-out", value)
    assert rc == 2
    assert f"--held-out {float(value):g}: expected a fraction in (0, 1)" in err
    assert "--validate FILE" in err and "Traceback" not in err and out == ""


def test_held_out_api_refuses_zero(meas):
    from pfva_dyn.diagnose import prepare

    with pytest.raises(ValueError, match=r"held_out = 0; expected a fraction in \(0, 1\)"):
        prepare(meas, arm3r.robot(case=3), held_out=0)


def test_ladder_negative(csv, capsys):
    rc, out, err = _diag(capsys, "--data", csv, "--ladder", "-1")
    assert rc == 2 and "--ladder -1: expected a number of rungs >= 0" in err and out == ""


@pytest.mark.parametrize("argv, msg", [
    (["--cutoff", "0"], "--cutoff 0: expected a frequency > 0"),
    (["--window", "5"], "--window '5': expected T0:T1"),
    (["--window", "4:2"], "T0 = 4 must be less than T1 = 2"),
    (["--max-gap", "-1"], "--max-gap -1: expected a time step > 0"),
    (["--kinds", "viscous,glue"], "--kinds: unknown kind(s) ['glue']"),
    (["--lock", "joint1=abc"], "VALUE 'abc' is not a number"),
])
def test_other_bad_arguments(csv, capsys, argv, msg):
    rc, _, err = _diag(capsys, "--data", csv, *argv)
    assert rc == 2 and msg in err


def test_version(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert re.match(r"pfva-dyn \d+\.\d+", capsys.readouterr().out)


def test_every_option_a_message_suggests_exists():
    """Options named in messages (``--duplicates`` ...) are options of a ``pfva`` command."""
    p = _parser()
    sub = next(a for a in p._actions if a.dest == "command")
    opts = {o for s in sub.choices.values() for a in s._actions for o in a.option_strings}
    opts |= {o for a in p._actions for o in a.option_strings}
    files = [SRC / "cli" / "diagnose.py", *sorted((SRC / "measure").glob("*.py")),
             *sorted((SRC / "diagnose").rglob("*.py")), SRC / "model" / "robot.py",
             SRC / "model" / "spec" / "urdf.py"]
    named = set()
    for f in files:
        for lit in re.findall(r'"([^"\n]*)"', f.read_text()):
            named |= set(re.findall(r"(?<![\w-])--[a-z][a-z-]+", lit))
    assert {"--duplicates", "--degrees-ok", "--max-gap", "--kinds"} <= named
    assert named <= opts, sorted(named - opts)


# ------------------------------------------------------------------ logs as they come


def test_semicolon_file_detected(meas, tmp_path, capsys):
    f = tmp_path / "semi.csv"
    tab = meas.to_table()
    f.write_text(";".join(["t", *meas.names]) + "\n"
                 + "".join(";".join(map(repr, r)) + "\n" for r in tab.tolist()))
    m = read_measurement(f)
    assert m.meta["delimiter"] == ";"
    np.testing.assert_array_equal(m.to_table(), tab)
    rc, out, err = _diag(capsys, "--data", f, "--ladder", "1", "--kinds", "coulomb")
    assert rc == 0, err
    assert "coulomb@joint2.fa" in out


def test_semicolon_file_hinted_through_a_map(meas, tmp_path):
    f = tmp_path / "semi.txt"
    f.write_text("".join(";".join(map(repr, r)) + "\n" for r in meas.to_table()[:20].tolist()))
    cmap = {"header": False, "time": 0, "columns": {"joint1.va.q": 1}}
    with pytest.raises(MeasurementError, match=r"cannot read '0\.0;.*' as a number \(the file "
                       r"looks ';'-separated: give delimiter = ';' in a column map"):
        read_measurement(f, column_map=cmap)
    cmap["delimiter"] = ";"
    assert read_measurement(f, column_map=cmap, degrees_ok=True).names == ["joint1.va.q"]


def test_degrees_on_the_motor_side(meas, tmp_path, capsys):
    deg = meas.with_columns({c: np.rad2deg(meas.channel(c)) for c in meas.names
                             if c.endswith((".va.q", ".fa.q"))})
    f = write_measurement(deg, tmp_path / "deg.csv")
    rc, out, err = _diag(capsys, "--data", f)
    assert rc == 2 and out == ""
    assert re.search(r"columns 'joint1\.va\.q', 'joint1\.fa\.q' look like degrees: the output "
                     r"encoder follows 0\.017\d* × G·φ", err), err
    assert "--degrees-ok" in err
    # forcing it through gives an absurd fit, and a hint about units and maps
    rc, out, err = _diag(capsys, "--data", f, "--degrees-ok", "--ladder", "0", "--kinds",
                         "viscous")
    assert rc == 0
    fit = float(re.search(r"\(fit (-?[\d.]+) %\)", out).group(1))
    assert fit < -100 and "hint: the baseline fit is" in out and "units" in out


def test_motor_side_degrees_rule():
    t = np.linspace(0, 5, 500)
    th = 0.5 * np.sin(t)
    va, fa = 40 * np.sin(t), 0.2 * np.sin(3 * t)   # θ = g_v φ_v + 0 · φ_f
    assert motor_side_degrees(th, {"j.va.q": (va, 0.5 / 40), "j.fa.q": (fa, 0.0)}) is None
    hit = motor_side_degrees(th, {"j.va.q": (np.rad2deg(va), 0.5 / 40),
                                  "j.fa.q": (np.rad2deg(fa), 0.0)})
    assert hit and "look like degrees" in hit
    hit = motor_side_degrees(np.rad2deg(th), {"j.va.q": (va, 0.5 / 40)})
    assert hit and "output encoder looks like degrees" in hit


def test_gap_duplicates_window(meas, tmp_path, capsys):
    t = meas.t.copy()
    t[1500:] += 2.0                                    # a 2 s gap (a second run pasted on)
    gap = Measurement(t, meas.columns, meas.meta)
    f = write_measurement(gap, tmp_path / "gap.csv")
    rc, _, err = _diag(capsys, "--data", f, "--ladder", "0")
    assert rc == 2 and "gap(s) longer than max_gap" in err and "--max-gap SECONDS" in err
    assert "--window T0:T1" in err
    rc, out, err = _diag(capsys, "--data", f, "--ladder", "0", "--window", ":2.9",
                         "--json", tmp_path / "w.json")
    assert rc == 0, err
    assert json.loads((tmp_path / "w.json").read_text())["setup"]["window"] == [None, 2.9]
    rc, _, err = _diag(capsys, "--data", f, "--ladder", "0", "--max-gap", "inf")
    assert rc == 0, err
    # duplicated rows
    tab = meas.to_table()
    tab = np.insert(tab, 100, tab[99], axis=0)
    dup = Measurement.from_table(tab, meas.names, meta=meas.meta)
    f2 = write_measurement(dup, tmp_path / "dup.csv")
    rc, _, err = _diag(capsys, "--data", f2, "--ladder", "0")
    assert rc == 2 and "repeats time stamps (pass --duplicates drop or first)" in err
    rc, _, err = _diag(capsys, "--data", f2, "--ladder", "0", "--duplicates", "drop")
    assert rc == 0, err


def test_pandas_interop(meas, tmp_path):
    df = meas.to_pandas()
    assert list(df.columns) == ["t", *meas.names]
    back = Measurement.from_pandas(df)
    np.testing.assert_array_equal(back.to_table(), meas.to_table())
    assert back.meta == meas.meta
    m2 = read_measurement(df)                          # validated like a file
    np.testing.assert_array_equal(m2.to_table(), meas.to_table())
    bad = df.copy()
    bad.loc[3, "joint1.va.tau"] = np.nan
    with pytest.raises(MeasurementError, match=r"column 'joint1\.va\.tau' has nan at row 3"):
        read_measurement(bad)
    # through a column map, from a user's own column names and an index
    raw = pd.DataFrame({"time_ms": meas.t * 1e3, "cur": meas.channel("joint1.va.tau") / 0.05})
    raw = raw.set_index("time_ms")
    cm = {"time": {"source": "time_ms", "scale": 1e-3},
          "columns": {"joint1.va.tau": {"source": "cur", "scale": 0.05}}}
    m3 = read_measurement(raw, column_map=cm)
    np.testing.assert_allclose(m3.channel("joint1.va.tau"), meas.channel("joint1.va.tau"))
    np.testing.assert_allclose(m3.t, meas.t)


def test_columns_of_unknown_joints_are_named(meas, tmp_path, capsys):
    m = meas.with_columns({"jiont2.fa.q": meas.channel("joint2.fa.q")})
    f = write_measurement(m, tmp_path / "typo.csv")
    rc, _, err = _diag(capsys, "--data", f, "--ladder", "0", "--kinds", "viscous")
    assert rc == 0
    assert ("warning: --data " + str(f) + ": 1 column(s) map to no channel of the robot and "
            "are ignored: 'jiont2.fa.q'") in err


def test_pfva_log_on_a_direct_drive_model_says_transmissions_pfva(tmp_path, capsys):
    """An example robot in `pfva diagnose` is direct drive unless told otherwise: a log with
    VA/FA columns is one error naming the joints and `--transmissions pfva`, which then
    models every joint as the default PFVA (the model example_robot() gives)."""
    from pfva_dyn.model import example_robot

    ur5 = example_robot("ur5")                  # the default PFVA on every joint
    m, _ = generate(ur5, [], duration=6.0, dt=2e-3, seed=0)
    f = write_measurement(m, tmp_path / "ur5.parquet")
    rc = main(["diagnose", "--robot", "ur5", "--data", str(f), "--ladder", "0"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1
    assert "--transmissions pfva" in err and "shoulder_pan_joint" in err
    out = tmp_path / "ur5.json"
    rc = main(["diagnose", "--robot", "ur5", "--data", str(f), "--transmissions", "pfva",
               "--ladder", "0", "--json", str(out)])
    assert rc == 0, capsys.readouterr().err
    rep = json.loads(out.read_text())
    assert len(rep["channels"]) == 2 * ur5.n
    assert rep["verdict"] == "nothing systematic is left"


def test_transmissions_direct_is_taken_as_the_help_offers(tmp_path, capsys):
    """``--transmissions direct`` (joint-side direct drives), offered by the help like
    ``pfva``, is a spec, not a file name: a run of the geared xArm 7 generated with direct
    drives is diagnosed with them (it was refused with "no such file")."""
    from pfva_dyn import resolve_robot

    rob = resolve_robot("xarm7", "direct")
    m, _ = generate(rob, [], duration=4.0, dt=2e-3, seed=0)
    f = write_measurement(m, tmp_path / "x.csv")
    out = tmp_path / "x.json"
    rc = main(["diagnose", "--robot", "xarm7", "--transmissions", "direct", "--data", str(f),
               "--ladder", "0", "--no-merit", "--json", str(out)])
    assert rc == 0, capsys.readouterr().err
    rep = json.loads(out.read_text())
    assert rep["channels"] == [f"{j}.tau" for j in rob.joint_names]
    assert rep["verdict"] == "nothing systematic is left"
    rc = main(["diagnose", "--robot", "xarm7", "--transmissions", "nodirect", "--data", str(f),
               "--ladder", "0"])
    assert rc == 2 and "--transmissions 'nodirect': no such file" in capsys.readouterr().err
