"""The shell blocks of the README and of the tutorials run as written, in order, in one folder
(``pfva`` and ``python`` on PATH), and print what the page shows.

The quick start is what CI itself runs, and the tutorial "Your own robot and logs" has its own
test (tests/test_readme_own_robot.py); every other shell block is run here, the README's first,
then the tutorials' in the site's order. A ``text`` block right after a shell block is what
its last command prints: each of its lines, whitespace aside, must be a line of the output,
in order (a line ``...`` stands for lines left out). A line marked ``Ctrl-C stops`` starts a
server: it must print its URL, then stop cleanly on SIGINT.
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
TUTORIALS = ["design", "studies", "simulation", "meshcat", "diagnosis"]
PAGES = [ROOT / "README.md"] + [ROOT / "docs" / "tutorials" / f"{t}.md" for t in TUTORIALS]
SHELL = re.compile(r"```(bash|sh)\n(.*?)```(?:\s*```text\n(.*?)```)?", flags=re.S)
BLOCKS = [(page.relative_to(ROOT), m.group(2), m.group(3)) for page in PAGES
          for m in SHELL.finditer(page.read_text()) if ".venv/bin/pytest" not in m.group(2)]
SHARED = ROOT.parent / "shared"


def _commands(block: str) -> list[str]:
    """Shell commands of a block, continuation lines joined."""
    return [c.strip() for c in block.replace("\\\n", " ").splitlines()
            if c.strip() and not c.strip().startswith("#")]


def _norm(line: str) -> str:
    return " ".join(line.split())


def printed_as_shown(shown: str, out: str) -> list[str]:
    """The lines of ``shown`` that ``out`` does not print in that order (``...`` skips)."""
    lines = [_norm(ln) for ln in out.splitlines()]
    missing, at = [], 0
    for want in (_norm(ln) for ln in shown.strip().splitlines()):
        if want == "...":
            continue
        try:
            at = lines.index(want, at) + 1
        except ValueError:
            missing.append(want)
    return missing


def test_the_output_check_can_fail():
    out = "a 1\nb  2\nc 3\n"
    assert printed_as_shown("a 1\n...\nc 3", out) == []
    assert printed_as_shown("b 2\na 1", out) == ["a 1"]          # order matters
    assert printed_as_shown("b 2.0", out) == ["b 2.0"]           # numbers are compared exactly


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("readme-sh")
    bin_ = tmp / "bin"
    bin_.mkdir()
    for name, cmd in (("pfva", f'exec "{sys.executable}" -m pfva_dyn "$@"'),
                      ("python", f'exec "{sys.executable}" "$@"')):
        f = bin_ / name
        f.write_text("#!/bin/sh\n" + cmd + "\n")
        f.chmod(0o755)
    work = tmp / "work"
    work.mkdir()
    if SHARED.is_dir():    # the pages' relative ../shared paths, as from the repo root
        (tmp / "shared").symlink_to(SHARED)
    e = {**os.environ, "PATH": f"{bin_}{os.pathsep}{os.environ['PATH']}",
         "PYTHONPATH": str(ROOT / "src") + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return work, e, {}


def test_readme_has_shell_blocks():
    assert len([b for b in BLOCKS if b[0].name == "README.md"]) >= 3
    # the README's Panda summary is checked against what the command prints
    assert any(b[0].name == "README.md" and b[2] and b[2].startswith("summary: panda")
               for b in BLOCKS)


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


@pytest.mark.parametrize("k", range(len(BLOCKS)),
                         ids=[f"{b[0]}-{i}" for i, b in enumerate(BLOCKS)])
def test_readme_shell_block_runs(k, env):
    work, e, done = env     # done: output of each command already run (README and tutorial)
    page, block, shown = BLOCKS[k]
    res = None
    for cmd in _commands(block):
        if "../shared/" in cmd and not SHARED.is_dir():
            pytest.skip(f"needs {SHARED}")
        if "Ctrl-C stops" in cmd:
            _serve(cmd, work, e)
            continue
        key = _norm(cmd)
        if key not in done:
            done[key] = subprocess.run(["bash", "-e", "-c", cmd], cwd=work, env=e,
                                       capture_output=True, text=True, timeout=600)
        res = done[key]
        assert res.returncode == 0, f"{page}: command failed:\n{cmd}\n{res.stderr[-3000:]}"
    if shown:
        assert res is not None
        missing = printed_as_shown(shown, res.stdout)
        assert not missing, (f"{page}: the block after\n{block}\nshows lines the command does "
                             f"not print:\n" + "\n".join(missing) + "\n--- it printed:\n"
                             + res.stdout[-4000:])
