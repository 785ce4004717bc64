"""The README's shell blocks run as written, in order, in one folder (``pfva`` on PATH).

The quick start is what CI itself runs, and the section "Your own robot and logs" has its own
test (tests/test_real_readme.py); every other shell block is run here. A line marked
``Ctrl-C stops`` starts a server: it must print its URL, then stop cleanly on SIGINT.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TEXT = (ROOT / "README.md").read_text()
OWN = TEXT.index("## Your own robot and logs")
OWN_END = TEXT.index("\n## ", OWN + 5)
BLOCKS = [m.group(2) for m in re.finditer(r"```(bash|sh)\n(.*?)```", TEXT, flags=re.S)
          if not (OWN <= m.start() < OWN_END) and ".venv/bin/pytest" not in m.group(2)]
SHARED = ROOT.parent / "shared"


def _commands(block: str) -> list[str]:
    """Shell commands of a block, continuation lines joined."""
    return [c.strip() for c in block.replace("\\\n", " ").splitlines()
            if c.strip() and not c.strip().startswith("#")]


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("readme-sh")
    bin_ = tmp / "bin"
    bin_.mkdir()
    f = bin_ / "pfva"
    f.write_text(f'#!/bin/sh\nexec "{sys.executable}" -m pfva_dyn "$@"\n')
    f.chmod(0o755)
    work = tmp / "work"
    work.mkdir()
    if SHARED.is_dir():    # the README's relative ../shared paths, as from the repo root
        (tmp / "shared").symlink_to(SHARED)
    e = {**os.environ, "PATH": f"{bin_}{os.pathsep}{os.environ['PATH']}",
         "PYTHONPATH": str(ROOT / "src") + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return work, e


def test_readme_has_shell_blocks():
    assert len(BLOCKS) >= 3


def _serve(cmd: str, work: Path, env: dict) -> None:
    p = subprocess.Popen(["bash", "-c", "exec " + cmd.split("#")[0]], cwd=work, env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        t0, line = time.monotonic(), ""
        while "http://" not in line and time.monotonic() - t0 < 120:
            line = p.stdout.readline()
            if not line and p.poll() is not None:
                break
        assert "http://" in line, f"{cmd}: no URL printed ({p.stderr.read()[-2000:]})"
        p.send_signal(signal.SIGINT)
        rc = p.wait(timeout=30)
        err = p.stderr.read()
        assert rc == 0 and "Traceback" not in err, (cmd, rc, err[-2000:])
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()


@pytest.mark.parametrize("k", range(len(BLOCKS)))
def test_readme_shell_block_runs(k, env):
    work, e = env
    for cmd in _commands(BLOCKS[k]):
        if "../shared/" in cmd and not SHARED.is_dir():
            pytest.skip(f"needs {SHARED}")
        if "Ctrl-C stops" in cmd:
            _serve(cmd, work, e)
            continue
        res = subprocess.run(["bash", "-e", "-c", cmd], cwd=work, env=e, capture_output=True,
                             text=True, timeout=600)
        assert res.returncode == 0, f"README command failed:\n{cmd}\n{res.stderr[-3000:]}"
