"""The tutorial "Your own robot and logs" (docs/tutorials/own-robot.md) runs as written, shell
blocks included, in order in one folder, and says what the commands print."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SECTION = (ROOT / "docs" / "tutorials" / "own-robot.md").read_text()
BLOCKS = re.findall(r"```(python|sh)\n(.*?)```", SECTION, flags=re.S)


def test_section_has_the_four_topics():
    for words in ("currents", "position, velocity and effort", "locking joints",
                  "--validate", "ROS URDF"):
        assert words in SECTION, words
    assert [k for k, _ in BLOCKS].count("sh") == 2


def test_section_runs_in_order(tmp_path):
    bin_ = tmp_path / "bin"
    bin_.mkdir()
    for name, cmd in (("pfva", f'exec "{sys.executable}" -m pfva_dyn "$@"'),
                      ("python", f'exec "{sys.executable}" "$@"')):
        f = bin_ / name
        f.write_text("#!/bin/sh\n" + cmd + "\n")
        f.chmod(0o755)
    env = {**os.environ, "PATH": f"{bin_}{os.pathsep}{os.environ['PATH']}",
           "PYTHONPATH": str(ROOT / "src") + os.pathsep + os.environ.get("PYTHONPATH", "")}
    work = tmp_path / "work"
    work.mkdir()
    outs = []
    for kind, code in BLOCKS:
        argv = [sys.executable, "-c", code] if kind == "python" else ["bash", "-e", "-c", code]
        res = subprocess.run(argv, cwd=work, env=env, capture_output=True, text=True,
                             timeout=600)
        assert res.returncode == 0, f"{kind} block failed:\n{code}\n{res.stderr[-3000:]}"
        for line in code.splitlines():
            m = re.match(r"\s*print\(.*\)\s*#\s*(.+)$", line)
            if m:
                assert m.group(1).strip() in res.stdout, (line, res.stdout)
        outs.append((kind, res.stdout, res.stderr))
    ur5, tiago = (o for o in outs if o[0] == "sh")
    assert re.search(r"^\s+1 viscous@elbow_joint\.joint ", ur5[1], flags=re.M), ur5[1]
    assert (work / "ur5.json").is_file()
    out, err = tiago[1], tiago[2]
    assert "locked 40 joint(s)" in out and "head_1_joint=0.3 (given)" in out
    assert "kinematic joints" in out and "arm_6_joint, arm_7_joint" in out
    assert len([ln for ln in err.splitlines() if "DifferentialTransmission" in ln]) == 1
    assert re.search(r"^\s+1 coulomb@arm_2_joint\.joint ", out, flags=re.M), out
    assert (work / "tiago" / "report.html").is_file()
