"""Bad robot descriptions and transmission specs: refused at load or where they are made,
naming the file, the link, joint or field, the value and what was expected; doubtful ones
load with a warning that names them."""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import pytest

from pfva_dyn.cli import main
from pfva_dyn.model import PFVA, Gear, InputSpec, TransmissionError, example_robot, load_urdf

ROOT = Path(__file__).resolve().parents[1]
URDF = ROOT / "urdf" / "planar3r.urdf"
TEXT = URDF.read_text()
MASS1 = '<mass value="10.0"/>'   # link1's mass in planar3r.urdf
assert TEXT.count(MASS1) == 2


def _edit(old: str, new: str) -> str:
    assert old in TEXT
    return TEXT.replace(old, new, 1)


INERTIA1 = '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0.25"/>'
BAD_URDFS = {
    # name: (file content (str or bytes), what the message must say after the file name)
    "negative mass": (_edit(MASS1, '<mass value="-10"/>'),
                      r"link 'link1': <mass value='-10'> is negative; expected a mass >= 0"),
    "nan mass": (_edit(MASS1, '<mass value="nan"/>'),
                 r"link 'link1': <mass value='nan'>; expected a finite number"),
    "text mass": (_edit(MASS1, '<mass value="ten"/>'),
                  r"link 'link1': <mass value='ten'>; expected a finite number"),
    "no mass": (_edit(MASS1, ""), r"link 'link1': <inertial> has no <mass value=...>"),
    "negative inertia": (_edit(INERTIA1, INERTIA1.replace('izz="0.25"', 'izz="-0.25"')),
                         r"link 'link1': <inertia izz='-0.25'> is negative"),
    "inf inertia": (_edit(INERTIA1, INERTIA1.replace('izz="0.25"', 'izz="inf"')),
                    r"link 'link1': <inertia izz='inf'>; expected a finite number"),
    "nan joint origin": (re.sub(r'(<joint name="joint2".*?<origin xyz=")[^"]*"', r'\1nan 0 0"',
                                TEXT, count=1, flags=re.S),
                         r"joint 'joint2': <origin xyz='nan 0 0'>; expected 3 finite numbers"),
    "zero axis": (re.sub(r'<axis xyz="[^"]*"', '<axis xyz="0 0 0"', TEXT, count=1),
                  r"joint 'joint1' \(revolute\): <axis xyz='0 0 0'> is zero; expected the "
                  "direction it moves along"),
    "short axis": (re.sub(r'<axis xyz="[^"]*"', '<axis xyz="0 1"', TEXT, count=1),
                   r"joint 'joint1': <axis xyz='0 1'>; expected 3 finite numbers"),
    "empty": ("", r"is empty"),
    "blank": ("  \n\n", r"is empty"),
    "binary": (bytes(range(256)) * 4, r"is a binary file, not text"),
    "latin-1": (TEXT.replace("Masses", "Mass\xe9s").encode("latin-1"), r"is not UTF-8 text"),
    "truncated": (TEXT[: len(TEXT) // 2], r"is not valid XML: .*line \d+"),
    "not xml": ("robot: {links: []}\n", r"is not valid XML"),
    "sdf": ('<?xml version="1.0"?><sdf version="1.6"><model name="m"/></sdf>',
            r"the root element is <sdf>; expected <robot>"),
    "no links": ('<robot name="r"></robot>', r"has no <link>"),
}


def _write(tmp_path: Path, content: str | bytes) -> Path:
    p = tmp_path / "robot.urdf"
    (p.write_bytes if isinstance(content, bytes) else p.write_text)(content)
    return p


@pytest.mark.parametrize("case", list(BAD_URDFS))
def test_bad_urdf_refused_at_load_naming_file(case, tmp_path):
    content, why = BAD_URDFS[case]
    p = _write(tmp_path, content)
    with pytest.raises(ValueError, match=rf"^URDF '{re.escape(str(p))}'(: | ){why}"):
        load_urdf(p, default=Gear(1.0))


@pytest.mark.parametrize("case", ["negative mass", "nan mass", "empty", "binary", "truncated"])
@pytest.mark.parametrize("command", ["spec", "diagnose", "view", "study"])
def test_bad_urdf_through_every_command(case, command, tmp_path, capsys):
    p = _write(tmp_path, BAD_URDFS[case][0])
    run = tmp_path / "run.csv"
    run.write_text("t,joint1.q,joint1.tau\n0,0,0\n0.1,0,0\n0.2,0,0\n")
    argv = {"spec": ["spec", "--urdf", p],
            "diagnose": ["diagnose", "--robot", p, "--data", run],
            "view": ["view", "--robot", p, "--html", tmp_path / "x.html"],
            "study": ["study", "rsf", "--robot", p, "--task", "fourier", "--values", "10",
                      "--out", tmp_path / "s"]}[command]
    rc = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err
    assert f"URDF '{p}'" in err and re.search(BAD_URDFS[case][1], err)


def test_inertia_not_positive_semidefinite_loads_with_a_warning(tmp_path):
    """Vendor files ship such tensors (TIAGo's antenna links): one warning names the link and
    its eigenvalues."""
    bad = INERTIA1.replace('ixx="0"', 'ixx="0.1"').replace('iyy="0"', 'iyy="0.1"') \
        .replace('ixy="0"', 'ixy="0.3"')
    p = _write(tmp_path, _edit(INERTIA1, bad))
    with pytest.warns(UserWarning, match=r"inertia tensor of link\(s\) 'link1' \(eigenvalues "
                                         r"-0\.2, 0\.25, 0\.4\) \[kg·m²\] is not positive "
                                         "semidefinite"):
        rob = load_urdf(p, default=Gear(1.0))
    assert rob.n == 3


def test_good_urdf_loads_without_a_word():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_urdf(URDF, default=Gear(1.0))


def test_example_robot_name_not_a_string():
    with pytest.raises(TypeError, match=r"example_robot: name = None; expected one of \[.*'ur5'"):
        example_robot(None)


@pytest.mark.parametrize("table, why", [
    ('type = "pfva"\nrsf = -1.0', r"joints.joint1: PFVA: rsf = -1.0 is singular"),
    ('type = "pfva"\nrsf = 24.0\n[joints.joint1.va]\nefficiency = 1.5',
     r"joints.joint1.va: InputSpec: efficiency = 1.5 must lie in \(0, 1\]"),
    ('type = "gear"\nreduction = 0', r"joints.joint1: Gear: reduction = 0 is not a "
                                     "transmission"),
    ('type = "pfva"\nrsf = "big"', r"joints.joint1: PFVA: rsf = 'big'; expected a real "
                                   "number"),
])
def test_bad_toml_spec_names_file_table_and_field(table, why, tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text(f"[joints.joint1]\n{table}\n")
    with pytest.raises(TransmissionError, match=rf"^{re.escape(str(spec))}: {why}"):
        load_urdf(URDF, spec, default=Gear(1.0))


@pytest.mark.parametrize("content", [b"\x00\x01\x02binary", b"", b"[joints\n"])
def test_unreadable_toml_spec_names_the_file(content, tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_bytes(content)
    with pytest.raises(ValueError, match=rf"{re.escape(str(spec))}"):
        load_urdf(URDF, spec, default=Gear(1.0))


def test_input_spec_refused_where_made():
    with pytest.raises(TransmissionError, match=r"^InputSpec: backdrive_efficiency = 0.0 must "
                                                r"lie in \(0, 1\]"):
        InputSpec(backdrive_efficiency=0)


@pytest.mark.parametrize("call, error, words", [
    (lambda: load_urdf(3), TypeError, r"urdf = 3; expected the path of a URDF file"),
    (lambda: load_urdf(URDF, 3), TypeError, r"transmissions = 3; expected a TOML spec's path"),
    (lambda: load_urdf(URDF, default=Gear(1.0), gravity=[1, 2]), ValueError,
     r"gravity = \[1, 2\]; expected 3 finite numbers"),
    (lambda: load_urdf(URDF, default=Gear(1.0), gravity="down"), ValueError,
     r"gravity = 'down'; expected 3 finite numbers"),
    (lambda: PFVA(10.0, va=3), TransmissionError, r"^PFVA: va = 3; expected an InputSpec"),
    (lambda: Gear(5.0, motor="m"), TransmissionError, r"^Gear: motor = 'm'; expected an "
                                                      "InputSpec"),
    (lambda: load_urdf(URDF, default=Gear(1.0)).with_rsf("big"), TransmissionError,
     r"with_rsf: rsf = 'big'; expected a real number"),
])
def test_library_arguments_named(call, error, words):
    with pytest.raises(error, match=words):
        call()
