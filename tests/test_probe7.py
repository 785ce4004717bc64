"""Several runs diagnosed as a new user brings them (probe 7): what broke or misled, one test
per fix.

* Runs sampled at different rates: each run's longest accepted step is its own (10 of its
  steps), not the first run's; a run with a gap is refused with the advice to split it at
  the gap into run files (--window cuts every run).
* A run whose Nyquist frequency is below the first run's cutoff (chosen from its data, or
  given) is named, and the message says where the cutoff came from and what to give.
* A --validate run inside a --data folder is held out, not fitted as well; a file named
  twice (--data and --validate, or twice as --data) is refused.
* The ranks' threads never import a module for the first time side by side (a fresh Dask
  worker failed one rank of four at random: "partially initialized module").
* fit_shards takes one run as prepare does, and refuses bad Identifier options before any
  run is read.
* The report of several generated runs does not give the first run's seed as theirs.
* A joint the first run locks (no angle) but a later run logs is refused; one it makes
  kinematic (no torque) that a later run logs the torque of is named in a warning.
* The HTML report's split table gives each run a row (its file, grids, cutoff, shift), not
  a list of dicts in one cell.
* A TOML spec that leaves joints out says what to write in TOML, not "use Gear()".
* A PFVA joint's output encoder logged in some runs only is named (its ratio is then no
  candidate).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from pfva_dyn.cli.diagnose import main
from pfva_dyn.diagnose import generate, prepare
from pfva_dyn.diagnose.runs.shards import fit_shards
from pfva_dyn.measure import Measurement, MeasurementError, write_measurement
from pfva_dyn.model import arm3r
from pfva_dyn.model.effects import Viscous

HIDDEN = [Viscous("joint2", "fa", 0.05)]
KINDS = ["--kinds", "viscous,offset", "--ladder", "2"]


@pytest.fixture(scope="module")
def robot():
    return arm3r.robot(case=3)


def test_runs_at_different_rates_each_keep_their_own_gap_limit(robot, tmp_path):
    # a 1 kHz run first, then a 100 Hz run: the first run's 10 ms limit made every step of
    # the second a "gap" (501 of them), though neither run has one
    fast = generate(robot, HIDDEN, duration=5.0, dt=1e-3, seed=1)[0]
    slow = generate(robot, HIDDEN, duration=8.0, dt=1e-2, seed=2, jitter=0.1)[0]
    files = [str(write_measurement(m, tmp_path / f"r{i}.csv")) for i, m in enumerate((fast, slow))]
    js = tmp_path / "r.json"
    assert main(["--robot", "arm3r", "--data", *files, *KINDS, "--json", str(js)]) == 0
    rep = json.loads(js.read_text())
    assert [r["source"]["main"] for r in rep["split"]["runs"]] == files
    assert "viscous@joint2.fa" in [g["added"] for g in rep["ladder"]]
    # a real gap is still refused, naming the run (10 of its own steps: 0.1 s here)
    a, b = slow.time_slice(None, 3.0), slow.time_slice(3.5, None)
    gappy = Measurement(np.concatenate([a.t, b.t]),
                        {k: np.concatenate([a.channel(k), b.channel(k)]) for k in slow.names})
    write_measurement(gappy, tmp_path / "r1.csv")
    with pytest.raises(MeasurementError, match=r"r1\.csv: 1 gap\(s\) longer than max_gap.*"
                       r"; split the run at its gaps into run files \(several runs are "
                       r"fitted together, each filtered on its own\), pass --max-gap"):
        main(["--robot", "arm3r", "--data", *files, *KINDS])


def test_first_runs_cutoff_above_another_runs_nyquist_is_named(robot):
    # run 1 (1 kHz, fast motion) picks 40 Hz; run 2 is logged at 50 Hz (Nyquist 25 Hz): the
    # user, who gave no cutoff, read "cutoff_hz must be in (0, 24.9) Hz, got 40" of no run
    fast = generate(robot, HIDDEN, duration=3.0, dt=1e-3, seed=1,
                    trajectory_options={"base_frequency": 2.0})[0]
    slow = generate(robot, HIDDEN, duration=6.0, dt=2e-2, seed=2)[0]
    with pytest.raises(ValueError, match=r"run 2 of 2: cutoff_hz must be in \(0, 24\.\d+\) "
                       r"Hz .*got 39\.\d+: the cutoff is run 1's \(40 Hz, chosen from its "
                       r"data\).*--cutoff HZ"):
        fit_shards([fast, slow], robot, options={"kinds": ("viscous",)})
    # a cutoff given for all runs: the run it does not fit is named
    with pytest.raises(ValueError, match=r"run 2 of 2: cutoff_hz must be .* got 30\.0$"):
        fit_shards([fast, slow], robot, cutoff_hz=30.0, options={"kinds": ("viscous",)})
    sh = fit_shards([fast, slow], robot, cutoff_hz=10.0, options={"kinds": ("viscous",)})
    assert [r["cutoff_hz"] for r in sh.run_.meta["split"]["runs"]] == [10.0, 10.0]


def test_a_validation_run_is_never_fitted_too(robot, tmp_path, capsys, monkeypatch):
    # all runs in one folder, one of them named by --validate: it was fitted AND held out
    # ("fitted on ... of 4 runs", the held-out RMS that of a fitted run)
    runs = tmp_path / "runs"
    runs.mkdir()
    ms = [generate(robot, HIDDEN, duration=4.0, dt=2e-3, seed=s)[0] for s in range(3)]
    files = [str(write_measurement(m, runs / f"r{i}.csv")) for i, m in enumerate(ms)]
    monkeypatch.chdir(tmp_path)
    js = tmp_path / "v.json"
    assert main(["--robot", "arm3r", "--data", "runs", "--validate", "./runs/r2.csv", *KINDS,
                 "--json", str(js)]) == 0
    err = capsys.readouterr().err
    rep = json.loads(js.read_text())
    assert [(r["source"]["main"], r["role"]) for r in rep["split"]["runs"]] \
        == [("runs/r0.csv", "fit"), ("runs/r1.csv", "fit"), ("runs/r2.csv", "validation")]
    assert rep["setup"]["data"] == ["runs/r0.csv", "runs/r1.csv"]
    line = "runs/r2.csv of --data runs is the --validate run ./runs/r2.csv: held out, not fitted"
    assert line in err and line in rep["setup"]["warnings"]
    # a file named twice (as --data and --validate, or twice as --data) is refused
    assert main(["--robot", "arm3r", "--data", files[0], files[1], "--validate",
                 "runs/../runs/r1.csv", *KINDS]) == 2
    assert (f"--data {files[1]} and --validate runs/../runs/r1.csv are the same file: a run "
            "is fitted or held out, not both") in capsys.readouterr().err
    assert main(["--robot", "arm3r", "--data", "runs", files[0], *KINDS]) == 2
    assert (f"--data runs/r0.csv and {files[0]} are the same file: each run is given "
            "once") in capsys.readouterr().err
    assert main(["--robot", "arm3r", "--data", "runs", "--validate", "runs", *KINDS]) == 2
    assert "every run is also a --validate run; nothing is left to fit" \
        in capsys.readouterr().err


_FRESH = """
import sys, threading
from pfva_dyn.diagnose import generate, prepare
from pfva_dyn.diagnose.runs.shards import fit_shards
from pfva_dyn.model import arm3r
from pfva_dyn.model.effects import Viscous
rob = arm3r.robot(case=3)
runs = [generate(rob, [Viscous("joint2", "fa", 0.05)], duration=2.0, dt=2e-3, seed=s)[0]
        for s in range(2)]
first = []   # modules imported for the first time by a rank's thread
sys.addaudithook(lambda ev, a: ev == "import" and threading.current_thread()
                 is not threading.main_thread() and first.append(a[0]))
fit_shards(runs, rob, options={"kinds": ("viscous",)})
print(sorted(set(first)))
"""


def test_ranks_never_import_a_module_side_by_side():
    # a fresh process (a Dask worker, a script): the ranks' threads imported scipy together,
    # and one of four ranks failed at random with "partially initialized module"
    import os
    import subprocess
    import sys
    from pathlib import Path

    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1] / "src"))
    out = subprocess.run([sys.executable, "-c", _FRESH], capture_output=True, text=True,
                         env=env, timeout=120, check=True).stdout
    assert out.strip().splitlines()[-1] == "[]"


def test_fit_shards_takes_runs_as_prepare_does_and_checks_options_first(robot):
    ms = [generate(robot, HIDDEN, duration=2.5, dt=2e-3, seed=s)[0] for s in range(2)]
    # prepare(runs, robot, validation=run) takes one run; fit_shards said "'Measurement'
    # object is not iterable"
    sh = fit_shards(ms[0], robot, validation=ms[1], options={"kinds": ("viscous",)})
    assert [r["role"] for r in sh.run_.meta["split"]["runs"]] == ["fit", "validation"]
    assert sh.run_.held.sum() == prepare([ms[0]], robot, validation=ms[1]).held.sum()
    # a bad option is refused before any run is read (it stopped every rank after reading)
    read = []

    def reader():
        read.append(1)
        return ms[0]

    with pytest.raises(TypeError, match="unexpected keyword argument 'kind'"):
        fit_shards([reader, reader], robot, options={"kind": ("viscous",)})
    with pytest.raises(ValueError, match=r"unknown candidate kind\(s\) \['viscus'\]"):
        fit_shards([reader, reader], robot, options={"kinds": ("viscus",)})
    assert read == []
    with pytest.raises(TypeError, match=r"functools\.partial\(read_measurement, path\)"):
        fit_shards(["run.csv"], robot)


def test_the_report_of_several_generated_runs_names_no_one_seed(robot):
    from pfva_dyn.diagnose import build_report

    ms = [generate(robot, HIDDEN, duration=2.5, dt=2e-3, seed=s)[0] for s in (3, 4)]
    # the header read "generated by ... (seed 3)": the first run's seed, for both
    rep = build_report(fit_shards(ms, robot, options={"kinds": ("viscous",)}))
    assert rep["summary"]["run"]["source"] == "generated by pfva_dyn.diagnose.synthetic.generate"
    one = build_report(fit_shards(ms[1], robot, options={"kinds": ("viscous",)}))
    assert one["summary"]["run"]["source"].endswith("generate (seed 4)")


def test_what_the_first_run_lacks_and_later_runs_log_is_said(robot, tmp_path, capsys):
    # the first run decides which joints are kinematic or locked; a later run's torque or
    # angle of such a joint was dropped without a word (locked at neutral while it moved)
    from pfva_dyn.model import resource_path

    urdf = str(resource_path("urdf", "planar3r.urdf"))
    ms = [generate(robot, HIDDEN, duration=3.0, dt=2e-3, seed=s)[0] for s in range(2)]

    def without(m, cols):
        return Measurement(m.t, {k: m.channel(k) for k in m.names if k not in cols})

    full = str(write_measurement(ms[1], tmp_path / "full.csv"))
    no_tau = str(write_measurement(without(ms[0], ("joint3.va.tau", "joint3.fa.tau")),
                                   tmp_path / "no_tau.parquet"))
    js = tmp_path / "k.json"
    assert main(["--robot", urdf, "--data", no_tau, full, *KINDS, "--json", str(js)]) == 0
    line = (f"--data {no_tau} has no torque of joint3, so it is kinematic in every run, but "
            f"{full} logs it: ignored there (a residual channel for it needs its torque in "
            "every run)")
    assert line in capsys.readouterr().err
    assert line in json.loads(js.read_text())["setup"]["warnings"]
    no_j3 = str(write_measurement(without(ms[0], [n for n in ms[0].names
                                                  if n.startswith("joint3.")]),
                                  tmp_path / "no_j3.csv"))
    assert main(["--robot", urdf, "--data", no_j3, full, *KINDS]) == 2
    assert (f"--data {no_j3} has no angle of joint3, so it is locked at neutral for every "
            f"run, but {full} logs it: every run must log the angle of a joint that moves; "
            "leave out the runs without it, or --lock joint3=VALUE to lock it on purpose") \
        in capsys.readouterr().err
    assert main(["--robot", urdf, "--data", no_j3, full, "--lock", "joint3=0.2", *KINDS]) == 0
    assert "joint3" not in capsys.readouterr().err


def test_the_html_split_table_gives_each_run_a_row(robot, tmp_path):
    import html
    import re

    from pfva_dyn.diagnose import write_html

    ms = [generate(robot, HIDDEN, duration=2.5, dt=2e-3, seed=s)[0] for s in (5, 6)]
    ms[0].meta["source_files"] = {"main": "a.csv"}
    ms[1].meta["source_files"] = {"main": "b.parquet"}
    sh = fit_shards(ms[0], robot, validation=ms[1], options={"kinds": ("viscous",)})
    write_html(sh, tmp_path / "r.html")
    page = html.unescape((tmp_path / "r.html").read_text())
    split = page[page.index('id="audit-split"'):]
    split = re.sub(r"\s+", " ", re.sub(r"<[^>]+>", " ", split[:split.index("</details>")]))
    # the runs were one cell: "{'source': {'main': 'a.csv'}, 'role': 'fit', ..."
    assert "{'source'" not in split
    recs = sh.run_.meta["split"]["runs"]
    for i, (r, name) in enumerate(zip(recs, ("a.csv", "b.parquet")), 1):
        a, b = r["segment"]
        assert (f"run {i} ({r['role']}) {name}: {r['samples']} samples on its uniform grid, "
                f"{b - a} on the fitting grid (rows {a}–{b - 1}), cutoff ") in split


def test_a_toml_spec_missing_joints_says_what_to_write(robot, tmp_path):
    # a spec for the PFVA joints only: "every joint needs a PFVA or a Gear (use Gear() for
    # direct drive)", Python the TOML user does not write
    from pfva_dyn.model import resource_path

    spec = tmp_path / "part.toml"
    spec.write_text('[joints.joint1]\ntype = "gear"\nreduction = 10\n')
    run = str(write_measurement(generate(robot, HIDDEN, duration=2.0, dt=2e-3)[0],
                                tmp_path / "r.csv"))
    from pfva_dyn.model.transmission import TransmissionError

    msg = (f"--transmissions {spec}: no transmission spec for joint(s) ['joint2', 'joint3']; "
           "every joint needs a PFVA or a Gear (a TOML spec names every joint: [joints.J] "
           'with type = "gear" and reduction = 1 for direct drive)')
    with pytest.raises(TransmissionError) as e:
        main(["--robot", str(resource_path("urdf", "planar3r.urdf")), "--transmissions",
              str(spec), "--data", run, *KINDS])
    assert str(e.value) == msg


def test_an_output_encoder_in_some_runs_only_is_named(robot, tmp_path, capsys):
    # a ratio is fitted on every run's output encoder: with J.q in run 1 only, the hidden
    # ratio error was never a candidate and the ladder added offsets instead, without a word
    from pfva_dyn.model.effects import RatioError

    hid = [RatioError("joint1", "fa", 1.03)]
    a = str(write_measurement(generate(robot, hid, duration=3.0, dt=2e-3, seed=1,
                                       output_encoder=True)[0], tmp_path / "enc.csv"))
    b = str(write_measurement(generate(robot, hid, duration=3.0, dt=2e-3, seed=2)[0],
                              tmp_path / "no_enc.csv"))
    for data in ([a, b], [b, a]):
        assert main(["--robot", "arm3r", "--data", *data, "--ladder", "0"]) == 0
        assert ("warning: the output encoders (J.q) of PFVA joint(s) joint1, joint2, joint3 "
                f"are not in {b}: no ratio candidate for them (a ratio needs the encoder in "
                "every run)") in capsys.readouterr().err
    c = str(write_measurement(generate(robot, hid, duration=3.0, dt=2e-3, seed=3,
                                       output_encoder=True)[0], tmp_path / "enc3.csv"))
    assert main(["--robot", "arm3r", "--data", a, c, "--ladder", "1"]) == 0
    out = capsys.readouterr()
    assert "output encoders" not in out.err and "ratio@joint1.fa" in out.out
