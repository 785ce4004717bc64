"""Every Python code block of the README and of the docs pages runs as written (in a fresh
interpreter, in a temporary folder) and prints what the page says it prints."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
# the README and the docs pages it links
BLOCKS = [b for page in [README, *sorted((ROOT / "docs").glob("*.md"))]
          for b in re.findall(r"```python\n(.*?)```", page.read_text(), flags=re.S)]


def test_readme_has_python_blocks():
    assert len(BLOCKS) >= 4


@pytest.mark.parametrize("k", range(len(BLOCKS)))
def test_readme_block_runs(k, tmp_path):
    code = BLOCKS[k]
    res = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 0, f"README block {k} failed:\n{code}\n{res.stderr[-3000:]}"
    # a block that says what a print shows (``print(...)  # True``) must show it
    for line in code.splitlines():
        m = re.match(r"\s*print\(.*\)\s*#\s*(.+)$", line)
        if m:
            assert m.group(1).strip() in res.stdout, (line, res.stdout)
