"""Measured runs whose data would otherwise be dropped or trusted without a word: every column
that maps to nothing is named, a PFVA joint logged by halves is refused, blank rows are
counted, magnitudes no robot produces and single spikes are named."""

from __future__ import annotations

import numpy as np
import pytest

from pfva_dyn.cli import main
from pfva_dyn.diagnose import generate
from pfva_dyn.measure import (
    half_logged,
    magnitude_notes,
    read_measurement,
    unread_columns,
    write_measurement,
)
from pfva_dyn.model import arm3r
from pfva_dyn.model.effects import Coulomb


@pytest.fixture(scope="module")
def df():
    m, _ = generate(arm3r.robot(case=3), [Coulomb("joint2", "fa", 0.4, 0.4)], duration=2.0,
                    dt=2e-3, seed=4)
    return m.to_pandas()


def _diag(capsys, path):
    rc = main(["diagnose", "--robot", "arm3r", "--data", str(path), "--ladder", "0",
               "--kinds", "viscous"])
    cap = capsys.readouterr()
    assert "Traceback" not in cap.err
    return rc, cap.err


def test_renamed_torque_columns_refused_and_named(df, tmp_path, capsys):
    """The issue's run: joint1.va.tau renamed joint1.va.torque, joint2.fa.tau J2_FA_TAU."""
    p = tmp_path / "renamed.csv"
    df.rename(columns={"joint1.va.tau": "joint1.va.torque", "joint2.fa.tau": "J2_FA_TAU"}
              ).to_csv(p, index=False)
    rc, err = _diag(capsys, p)
    assert rc == 2
    assert "PFVA joint joint1 logs joint1.fa.tau but not joint1.va.tau" in err
    assert "PFVA joint joint2 logs joint2.va.tau but not joint2.fa.tau" in err
    assert "2 column(s) map to no channel of the robot and are ignored: 'joint1.va.torque', " \
           "'J2_FA_TAU'" in err


def test_extra_columns_named_in_a_warning(df, tmp_path, capsys):
    p = tmp_path / "extra.csv"
    d = df.copy()
    d["joint1.va.current"] = 0.0
    d["temperature"] = 30.0
    d["joint9.tau"] = 0.0
    d.to_csv(p, index=False)
    rc, err = _diag(capsys, p)
    assert rc == 0
    assert (f"warning: --data {p}: 3 column(s) map to no channel of the robot and are "
            "ignored: 'joint1.va.current', 'temperature', 'joint9.tau'") in err


def test_a_run_in_the_format_has_no_column_warning(df, tmp_path, capsys):
    p = tmp_path / "good.csv"
    df.to_csv(p, index=False)
    rc, err = _diag(capsys, p)
    assert rc == 0 and "warning" not in err


@pytest.mark.parametrize("columns, joints, unread", [
    (["t", "j.q", "j.tau", "j.va.q", "j.fa.sensor", "wrench.tool.fx"], ["j"], []),
    (["t", "j.torque", "J_TAU", "k.q", "j.va.tau.x", "wrench.tool.f"], ["j"],
     ["j.torque", "J_TAU", "k.q", "j.va.tau.x", "wrench.tool.f"]),
    (["time", "a.b.q"], ["a.b"], ["time"]),      # joint names with dots
])
def test_unread_columns(columns, joints, unread):
    assert unread_columns(columns, joints) == unread


def test_half_logged():
    assert half_logged(["j.va.tau", "j.va.q", "j.fa.q", "k.va.q", "k.fa.q"], ["j", "k"]) == \
        {"j": ("j.va.tau", "j.fa.tau")}
    assert half_logged(["j.va.q", "j.va.tau", "j.fa.tau"], ["j"]) == \
        {"j": ("j.va.q", "j.fa.q")}


def test_blank_rows_counted_in_a_warning(df, tmp_path):
    p = tmp_path / "run.csv"
    df.to_csv(p, index=False)
    lines = p.read_text().splitlines()
    p.write_text("\n".join(lines[:50] + ["", ",,,,,,,,,,,,", ""] + lines[50:]) + "\n")
    with pytest.warns(UserWarning, match=rf"{p}: 3 blank row\(s\) between the data rows "
                                         r"dropped \(file line\(s\) 51, 52, 53\)"):
        m = read_measurement(p)
    assert len(m) == len(df)


def test_trailing_newlines_are_not_blank_rows(df, tmp_path):
    import warnings

    p = tmp_path / "run.csv"
    df.to_csv(p, index=False)
    p.write_text(p.read_text() + "\n\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert len(read_measurement(p)) == len(df)


@pytest.mark.parametrize("column, scale, words", [
    ("joint1.va.tau", 1e30, r"joint1.va.tau reaches 6.\d+e\+29 N·m \(or N\), beyond any robot"),
    ("joint1.va.q", 1e6, r"joint1.va.q reaches \d.\d+e\+0\d rad \(or m\), beyond any robot"),
])
def test_absurd_magnitudes_warned(df, tmp_path, capsys, column, scale, words):
    p = tmp_path / "scaled.csv"
    d = df.copy()
    d[column] *= scale
    d.to_csv(p, index=False)
    rc, err = _diag(capsys, p)
    import re

    assert rc == 0 and re.search(rf"warning: --data {p}: {words}", err), err


def test_a_spike_is_named():
    rng = np.random.default_rng(0)
    t = np.arange(5000) * 1e-3
    x = 10 * np.sin(t) + rng.normal(0, 0.1, t.size)
    assert magnitude_notes(["j.tau"], [x], "run", t) == []
    x[1234] = 5e3      # within any robot's range, but a hundred spreads out
    (note,) = magnitude_notes(["j.tau"], [x], "run", t)
    assert note.startswith("run: j.tau has 1 outlier sample(s), the worst 5e+03, more than "
                           "100× the channel's 99th-percentile spread")
    q = 200.0 * (-1.0) ** np.arange(t.size)    # in range, but 4e5 rad/s between samples
    assert magnitude_notes(["j.va.q"], [q], "run", t) == [
        "run: j.va.q moves at up to 4e+05 rad/s (or m/s) between samples, beyond any robot "
        "(> 1e+05): check its unit or scale factor"]


def test_real_panda_run_has_no_magnitude_note():
    """The real Panda log (shared data) is in range: no false alarm."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "real" / \
        "panda-gaz2019"
    if not root.is_dir():
        pytest.skip("shared Panda data not present")
    from pfva_dyn.measure import panda_gaz2019_map

    m = read_measurement(root, column_map=panda_gaz2019_map())
    assert magnitude_notes(m.names, [m.channel(n) for n in m.names], "panda", m.t) == []


def test_write_then_read_keeps_every_column(df, tmp_path):
    m = read_measurement(df)
    p = write_measurement(m, tmp_path / "r.csv")
    assert unread_columns(read_measurement(p).names, ["joint1", "joint2", "joint3"]) == []


@pytest.mark.parametrize("name, content, words", [
    ("none.toml", None, r"column map '.*none.toml' not found"),
    ("bin.toml", b"\x00\xff\x10binary", r"column map '.*bin.toml' is a binary file"),
    ("bad.toml", b"[columns\n", r"column map '.*bad.toml': not valid TOML: .*line 1"),
    ("list.json", b"[1, 2]", r"column map '.*list.json': expected a table"),
    ("bad.json", b"{nope", r"column map '.*bad.json': not valid JSON"),
])
def test_unreadable_column_map_names_the_file(df, tmp_path, capsys, name, content, words):
    import re

    run = tmp_path / "run.csv"
    df.to_csv(run, index=False)
    if content is not None:
        (tmp_path / name).write_bytes(content)
    rc = main(["diagnose", "--robot", "arm3r", "--data", str(run), "--map",
               str(tmp_path / name)])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err and re.search(words, err), err


@pytest.mark.parametrize("content, words", [
    (bytes(range(256)) * 8, r"run file '.*run.csv' is a binary file, not text"),
    ("t,joint1.va.q\n".encode("utf-16"), r"run file '.*run.csv' is a binary file"),
    ("t,joint1.va.q\n0,1\n0.1,\xe9\n".encode("latin-1"), r"run file '.*run.csv' is not UTF-8 text"),
])
def test_unreadable_run_file_names_the_file(tmp_path, capsys, content, words):
    import re

    run = tmp_path / "run.csv"
    run.write_bytes(content)
    rc = main(["diagnose", "--robot", "arm3r", "--data", str(run)])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err and re.search(words, err), err


def test_unreadable_parquet_names_the_file(tmp_path):
    from pfva_dyn.measure import MeasurementError

    p = tmp_path / "run.parquet"
    p.write_text("t,x\n0,1\n")
    with pytest.raises(MeasurementError, match=rf"{p}: not a readable Parquet file"):
        read_measurement(p)
