"""One meaning per robot name, and every option an error message suggests is accepted.

* ``pfva_dyn.model.resolve_robot`` is what ``pfva view``, ``pfva diagnose`` and ``pfva study``
  read ``--robot``/``--transmissions`` with: the same joints, inputs and transmission layer
  for every name, URDF file and ``--transmissions`` value.
* ``pfva view --robot panda --run LOG`` plays the joint-side log that ``pfva diagnose --robot
  panda --data LOG`` diagnoses (it used to refuse it, suggest ``--transmissions direct`` and
  then refuse that too).
* Every error or warning text in pfva_dyn that names a command-line option names one the
  commands have (the command's own where the text is in ``cli/COMMAND.py``) with a value the
  option accepts; the messages that suggest ``--transmissions`` are triggered and the
  suggestion given, which must then work.
"""

from __future__ import annotations

import argparse
import ast
import re
from pathlib import Path

import numpy as np
import pytest

from pfva_dyn.cli import COMMANDS, _parser, main
from pfva_dyn.cli.diagnose import load_robot as diagnose_robot
from pfva_dyn.cli.study import load_study_robot
from pfva_dyn.cli.view import load_robot as view_robot
from pfva_dyn.diagnose import generate
from pfva_dyn.measure import Measurement, read_measurement, write_measurement
from pfva_dyn.model import PFVA, Gear, arm3r, resolve_robot, robot_names, with_pfvas
from pfva_dyn.view.playback import from_measurement

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "pfva_dyn"
URDF = """<robot name="arm">
  <link name="base"/>
  <link name="l1"><inertial><mass value="1"/><origin xyz="0.2 0 0"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l2"><inertial><mass value="1"/><origin xyz="0.2 0 0"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="50" velocity="3"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.4 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="50" velocity="3"/></joint>
  <transmission name="t1"><type>transmission_interface/SimpleTransmission</type>
    <joint name="j1"/><actuator name="m1"><mechanicalReduction>50</mechanicalReduction>
    </actuator></transmission>
</robot>
"""


def _layer(robot):
    tr = robot.transmission
    return (tuple(robot.joint_names), tuple(robot.input_names), tr.G.round(12).tolist(),
            [(type(tr.specs[j]).__name__, getattr(tr.specs[j], "rsf", None),
              getattr(tr.specs[j], "reduction", None)) for j in robot.joint_names],
            tuple(robot.model.gravity.linear.round(12)), robot.tool_frame)


@pytest.fixture(scope="module")
def urdf(tmp_path_factory):
    p = tmp_path_factory.mktemp("robot") / "arm.urdf"
    p.write_text(URDF)
    return str(p)


@pytest.mark.parametrize("transmissions", [None, "pfva", "direct"])
def test_every_command_reads_a_name_as_resolve_robot_does(transmissions, urdf):
    for name in robot_names() + [urdf]:
        ref = _layer(resolve_robot(name, transmissions))
        assert _layer(view_robot(name, transmissions)) == ref, name
        assert _layer(diagnose_robot(name, transmissions).robot) == ref, name
        assert _layer(load_study_robot(name, transmissions)) == ref, name


def test_what_each_name_means(urdf):
    panda = resolve_robot("panda")          # the real Panda: joint-side direct drives
    assert panda.n == 7 and all(isinstance(s, Gear) and s.reduction == 1.0
                                for s in panda.transmission.specs.values())
    assert panda.input_names[0] == "panda_joint1.motor"
    assert "panda_finger_joint1" not in panda.joint_names
    xarm = resolve_robot("xarm7")           # its URDF's <transmission> elements
    assert xarm.transmission.specs["joint1"].reduction == 100.0
    r3 = resolve_robot("arm3r")             # design case 3
    assert r3.name == "planar3r-case3"
    assert [r3.transmission.specs[j].rsf for j in r3.joint_names] == [255.4, 24.3, 1.0]
    assert _layer(resolve_robot("planar3r")) == _layer(r3) == _layer(arm3r.robot(3))
    own = resolve_robot(urdf)               # a URDF's own gear, direct drive elsewhere
    assert own.transmission.specs["j1"].reduction == 50.0
    assert own.transmission.specs["j2"].reduction == 1.0
    pf = resolve_robot(urdf, "pfva")
    assert all(isinstance(s, PFVA) for s in pf.transmission.specs.values())
    d3 = resolve_robot("arm3r", "direct")
    assert all(isinstance(s, Gear) and s.reduction == 1.0 for s in d3.transmission.specs.values())
    case1 = resolve_robot("arm3r", str(ROOT / "urdf" / "planar3r_case1.toml"))
    assert [case1.transmission.specs[j].rsf for j in case1.joint_names] == [255.4] * 3
    # a study's varied joints get a PFVA, the others keep theirs
    half = with_pfvas(panda, ["panda_joint2"])
    assert isinstance(half.transmission.specs["panda_joint2"], PFVA)
    assert isinstance(half.transmission.specs["panda_joint1"], Gear)
    assert with_pfvas(r3, r3.joint_names) is r3


def test_unknown_names_and_files_say_what_is_known(tmp_path):
    with pytest.raises(ValueError, match=r"'pandas' is neither a URDF file nor one of .*'panda'"
                                         r".*'arm3r'"):
        resolve_robot("pandas")
    with pytest.raises(FileNotFoundError, match="URDF not found"):
        resolve_robot(str(tmp_path / "missing.urdf"))
    with pytest.raises(FileNotFoundError, match=r"'nope\.toml': no such TOML file; give a TOML "
                                                r"spec, 'pfva' .* or 'direct'"):
        resolve_robot("panda", "nope.toml")
    with pytest.raises(ValueError, match="applies to a URDF file"):
        resolve_robot("panda", locked={"panda_joint1": 0.0})


@pytest.fixture(scope="module")
def panda_log(tmp_path_factory):
    meas, _ = generate(resolve_robot("panda"), duration=3.0, dt=2e-3, seed=3)
    return write_measurement(meas, tmp_path_factory.mktemp("log") / "panda.csv"), meas


def test_view_plays_the_joint_side_log_that_diagnose_diagnoses(panda_log, tmp_path, capsys):
    log, meas = panda_log
    assert meas.has("panda_joint1.tau") and not meas.has("panda_joint1.va.tau")
    assert main(["diagnose", "--robot", "panda", "--data", str(log), "--ladder", "0",
                 "--json", str(tmp_path / "d.json")]) == 0
    html = tmp_path / "panda.html"
    assert main(["view", "--robot", "panda", "--run", str(log), "--html", str(html)]) == 0
    assert html.stat().st_size > 10_000
    # the same robot plays the log's own joint angles and torques
    robot = view_robot("panda")
    assert _layer(robot) == _layer(diagnose_robot("panda").robot)
    run = read_measurement(log)
    pb = from_measurement(run, robot)
    for k, j in enumerate(robot.joint_names):
        assert np.allclose(pb.theta[:, k], run.channel(f"{j}.q"))
        assert np.allclose(pb.torque[:, k], run.channel(f"{j}.tau"))


def test_a_pfva_log_on_a_named_robot_suggests_transmissions_pfva_which_works(tmp_path,
                                                                           capsys):
    # walk the message: a PFVA log of the Panda, played and diagnosed with --robot panda
    meas, _ = generate(resolve_robot("panda", "pfva"), duration=3.0, dt=2e-3, seed=1)
    log = write_measurement(meas, tmp_path / "pfva.csv")
    html = str(tmp_path / "p.html")
    for argv in (["view", "--robot", "panda", "--run", str(log), "--html", html],
                 ["diagnose", "--robot", "panda", "--data", str(log), "--ladder", "0",
                  "--json", str(tmp_path / "p.json")]):
        rc = main(argv)
        err = capsys.readouterr().err
        assert rc != 0 and "--transmissions pfva" in err, (argv, err)
        assert main(argv + ["--transmissions", "pfva"]) == 0, capsys.readouterr().err


def test_direct_is_accepted_for_every_kind_of_robot(urdf, tmp_path, capsys):
    # `--transmissions direct applies to a URDF file as --robot` is gone: a name works too
    t = np.linspace(0.0, 1.0, 51)
    cols = {f"{j}.q": 0.1 * np.sin(t) for j in arm3r.JOINTS}
    log = write_measurement(Measurement(t, cols), tmp_path / "q.csv")
    for robot in ("arm3r", "panda", urdf):
        run = log if robot == "arm3r" else None
        argv = ["view", "--robot", robot, "--transmissions", "direct", "--html",
                str(tmp_path / "v.html")] + (["--run", str(run)] if run else [])
        assert main(argv) == 0, capsys.readouterr().err


# --------------------------------------------------------------------------------------------
# every option a message names is an option the commands accept
# --------------------------------------------------------------------------------------------

# words of a sentence that may follow an option's name ("--start applies to ...")
PROSE = {"applies", "apply", "needs", "need", "with", "is", "are", "and", "or", "to", "sets",
         "sizes", "alone", "for", "of", "in", "on", "at", "as", "the", "a", "an", "was",
         "does", "must", "can", "cannot", "takes", "gives", "given", "only", "also"}
OPTION = re.compile(r"(?<![\w-])--([a-z][a-z0-9]*(?:-[a-z0-9]+)*)(?:[ =]([a-z0-9_.:]+))?")


def _text(node: ast.AST) -> str:
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.JoinedStr):
        return "".join(_text(v) if isinstance(v, ast.Constant) else "{}" for v in node.values)
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Add):
        return _text(node.left) + _text(node.right)
    return ""


def _messages() -> list[tuple[str, str]]:
    """(file, text) of every raised exception's and every warning's message in pfva_dyn."""
    out = []
    for path in sorted(SRC.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            call = None
            if isinstance(node, ast.Raise) and isinstance(node.exc, ast.Call):
                call = node.exc
            elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and \
                    node.func.attr == "warn":
                call = node
            if call is not None:
                text = "".join(_text(a) for a in call.args)
                if text:
                    out.append((str(path.relative_to(SRC)), text))
    return out


def _actions() -> dict[str, dict[str, argparse.Action]]:
    """command → option string → its argparse action (``study rsf`` as ``study``)."""
    out: dict[str, dict[str, argparse.Action]] = {}

    def walk(parser: argparse.ArgumentParser, name: str) -> None:
        for a in parser._actions:
            if isinstance(a, argparse._SubParsersAction):
                for sub_name, sub in a.choices.items():
                    walk(sub, name or sub_name)
            for s in a.option_strings:
                out.setdefault(name, {})[s] = a

    walk(_parser(), "")
    return out


def _accepts(action: argparse.Action, opt: str, value: str) -> bool | None:
    """Whether ``opt value`` is accepted; None when ``value`` is a word of the sentence, not
    a value (a flag, or a free-text option followed by prose)."""
    if action.nargs == 0 or value in PROSE:
        return None
    if action.choices is not None:
        return value in action.choices
    if action.type in (int, float):
        if not re.match(r"-?\.?[0-9]", value):
            return None
        try:
            action.type(value)
        except ValueError:
            return False
        return True
    if opt == "--transmissions":     # read by resolve_robot: pfva, direct or a TOML file
        return value in ("pfva", "direct") or value.endswith(".toml")
    return None


def test_the_scan_finds_the_suggestions():
    found = {(f, m.group(1), m.group(2)) for f, text in _messages()
             for m in OPTION.finditer(text)}
    assert ("cli/diagnose.py", "map", None) in found
    assert any(o == "transmissions" and v == "pfva" for _, o, v in found)
    assert len(found) >= 40
    bad = argparse.Namespace()      # and _accepts can refuse
    bad.nargs, bad.choices, bad.type = None, ["fast"], None
    assert _accepts(bad, "--x", "slow") is False and _accepts(bad, "--x", "fast")
    bad.choices = None
    assert _accepts(bad, "--transmissions", "pdva") is False


def test_every_option_a_message_names_is_accepted():
    actions = _actions()
    commands = {name for name, *_ in COMMANDS}
    wrong = []
    for path, text in _messages():
        own = Path(path).stem if path.startswith("cli/") and Path(path).stem in commands \
            else None
        for m in OPTION.finditer(text):
            opt, value = "--" + m.group(1), m.group(2)
            where = [own] if own else [c for c in actions if opt in actions[c]]
            if not where or any(opt not in actions.get(c, {}) for c in where):
                wrong.append(f"{path}: {opt} is not an option of {where or 'any command'}: "
                             f"{text[:120]!r}")
                continue
            # the command's own message: its command must take the value; a lower stage's
            # (which several commands may show): one of the commands with the option
            verdicts = [_accepts(actions[c][opt], opt, value) for c in where] if value else []
            if verdicts and (False in verdicts if own else
                             all(v is False for v in verdicts)):
                wrong.append(f"{path}: pfva {'/'.join(where)} does not accept {opt} {value}: "
                             f"{text[:120]!r}")
    assert not wrong, "\n".join(wrong)


def test_view_finishing_task_on_another_robot_names_the_way_out(tmp_path, capsys):
    # it was a Pinocchio "wrong argument size: expected 7, got 3"
    html = str(tmp_path / "f.html")
    assert main(["view", "--robot", "panda", "--task", "finishing", "--html", html]) == 2
    err = capsys.readouterr().err
    assert "--task finishing is the planar 3R arm's" in err and "--robot arm3r" in err, err
    assert main(["view", "--robot", "arm3r", "--task", "finishing", "--html", html]) == 0


@pytest.mark.parametrize("name,transmissions", [("panda", None), ("arm3r", None),
                                                ("ur5", "pfva")])
def test_spec_writes_the_spec_a_name_means_and_it_reads_back(name, transmissions, tmp_path):
    toml = tmp_path / "spec.toml"
    argv = ["spec", "--robot", name, "--to-toml", str(toml)]
    assert main(argv + (["--transmissions", transmissions] if transmissions else [])) == 0
    ref = _layer(resolve_robot(name, transmissions))
    for load in (resolve_robot, view_robot, load_study_robot):
        assert _layer(load(name, str(toml))) == ref
    assert _layer(diagnose_robot(name, str(toml)).robot) == ref


def test_diagnose_with_a_spec_is_not_called_by_the_design_case_it_replaced(tmp_path, capsys):
    # `--robot arm3r --transmissions planar3r_case1.toml` said "planar3r-case3" in its summary
    toml = str(ROOT / "urdf" / "planar3r_case1.toml")
    model = diagnose_robot("arm3r", toml)
    assert model.robot.name == "planar3r"
    assert [model.robot.transmission.specs[j].rsf for j in arm3r.JOINTS] == [255.4] * 3
    meas, _ = generate(model.robot, duration=4.0, dt=2e-3)
    log = write_measurement(meas, tmp_path / "case1.csv")
    assert main(["diagnose", "--robot", "arm3r", "--transmissions", toml, "--data", str(log),
                 "--ladder", "0", "--json", str(tmp_path / "c.json")]) == 0
    out = capsys.readouterr().out
    assert "summary: planar3r," in out and "case3" not in out
