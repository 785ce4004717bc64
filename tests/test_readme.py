"""Every Python code block of the README and of the documentation's Markdown pages (the
tutorials included) runs as written (in a fresh interpreter, in a temporary folder) and prints
what the page says it prints; the README stays a few screens."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
GENERATED = ("_build", "auto_examples", "api")
# the README and the site's pages
PAGES = [README] + sorted(p for p in (ROOT / "docs").rglob("*.md")
                          if not set(p.relative_to(ROOT / "docs").parts) & set(GENERATED))
BLOCKS = [b for page in PAGES
          for b in re.findall(r"```python\n(.*?)```", page.read_text(), flags=re.S)]


def test_readme_has_python_blocks():
    assert len(BLOCKS) >= 4
    assert len(re.findall(r"```python\n", README.read_text())) >= 3


def test_readme_is_a_few_screens():
    text = README.read_text()
    assert len(text.splitlines()) <= 250
    # one picture per capability, every picture and page it links present
    for section in ("## Design scripts", "## RSF studies", "## Simulation",
                    "## Watching a robot move: meshcat", "## Diagnosis"):
        part = text[text.index(section):]
        end = part.find("\n## ", 5)
        part = part if end < 0 else part[:end]
        assert re.search(r"!\[[^]]+\]\(docs/img/[^)]+\.png\)", part), section
    links = re.findall(r"\]\(((?:docs|examples)/[^)#]+)", text)
    assert links and not [ln for ln in links if not (ROOT / ln).is_file()], links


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
