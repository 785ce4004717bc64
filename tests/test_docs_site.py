"""The documentation site builds with warnings as errors, and its pages render in headless
Chromium with their figures: the index (the 3R arm's picture), an API page (its gallery
thumbnail, "Examples using ...") and a gallery page (the figure its script drew at build
time). A copy of the gallery page whose figure file is missing must be caught.

The build is the one command the docs give (``sphinx-build -W -b html docs OUT``), into a
temporary folder; the gallery's scripts run during it. Without Sphinx or Chromium the tests
skip, unless ``PFVA_REQUIRE_CHROMIUM`` is set (CI), where they fail.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from pfva_dyn.view import find_chromium

ROOT = Path(__file__).resolve().parents[1]
REQUIRED = bool(os.environ.get("PFVA_REQUIRE_CHROMIUM"))

try:
    import numpydoc  # noqa: F401
    import pydata_sphinx_theme  # noqa: F401
    import sphinx  # noqa: F401
    import sphinx_gallery  # noqa: F401
except ImportError as e:
    if REQUIRED:
        raise RuntimeError(f"PFVA_REQUIRE_CHROMIUM is set but the docs extra is missing ({e}); "
                           "pip install -e '.[docs]'") from None
    pytest.skip(f"the docs extra is not installed ({e.name}): pip install -e '.[docs]'",
                allow_module_level=True)
if find_chromium() is None:
    if REQUIRED:
        raise RuntimeError("PFVA_REQUIRE_CHROMIUM is set but no chromium was found")
    pytest.skip("headless Chromium is not installed (apt-get install chromium)",
                allow_module_level=True)

# after the page's load event: every <img>, whether it loaded and how wide it is drawn
PROBE = """<script>
window.addEventListener("load", () => {
  const out = [...document.images].map(i => ({src: i.getAttribute("src"), ok: i.complete &&
    i.naturalWidth > 0, natural: i.naturalWidth, drawn: i.getBoundingClientRect().width}));
  const p = document.createElement("pre");
  p.id = "pfva-probe"; p.textContent = JSON.stringify(out);
  document.body.appendChild(p);
});
</script>"""


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    out = tmp_path_factory.mktemp("site")
    res = subprocess.run([sys.executable, "-m", "sphinx", "-W", "-b", "html", "-d",
                          str(out / "doctrees"), str(ROOT / "docs"), str(out / "html")],
                         cwd=ROOT, capture_output=True, text=True, timeout=1800,
                         env={**os.environ, "PYTHONPATH": str(ROOT / "src") + os.pathsep
                              + os.environ.get("PYTHONPATH", "")})
    assert res.returncode == 0, f"the site does not build:\n{res.stderr[-4000:]}"
    return out / "html"


def _images(page: Path) -> list[dict]:
    """The <img> elements of ``page`` as headless Chromium loaded and laid them out."""
    probe = page.with_name(f"_probe_{page.name}")
    text = page.read_text()
    probe.write_text(text.replace("</body>", PROBE + "</body>", 1))
    with tempfile.TemporaryDirectory(prefix="pfva-chromium-") as profile:
        res = subprocess.run([find_chromium(), "--headless", "--no-sandbox",
                              "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                              "--no-first-run", f"--user-data-dir={profile}",
                              "--window-size=1200,1400", "--virtual-time-budget=5000",
                              "--dump-dom", probe.as_uri()],
                             capture_output=True, text=True, timeout=180)
    probe.unlink()
    m = re.search(r'<pre id="pfva-probe"[^>]*>(.*?)</pre>', res.stdout, flags=re.S)
    assert m, f"no probe output for {page} (chromium exit {res.returncode}): " \
              f"{res.stderr[-1500:]}"
    text = m.group(1).replace("&lt;", "<").replace("&gt;", ">").replace("&amp;", "&")
    return json.loads(text)


def _figures(images: list[dict], pattern: str) -> list[dict]:
    return [i for i in images if re.search(pattern, i["src"] or "")]


def test_index_shows_the_3r_arm(site):
    figs = _figures(_images(site / "index.html"), r"view-finishing\.png$")
    assert len(figs) == 1 and figs[0]["ok"], figs
    assert figs[0]["natural"] >= 400 and figs[0]["drawn"] >= 300, figs


def test_api_page_documents_the_name_and_shows_its_example(site):
    page = site / "api" / "generated" / "pfva_dyn.diagnose.generate.html"
    text = page.read_text()
    assert "torque_noise_abs" in text and "Random seed" in text    # from the docstring
    figs = _figures(_images(page), r"sphx_glr_diagnose_generated_thumb\.png$")
    assert len(figs) == 1 and figs[0]["ok"] and figs[0]["drawn"] >= 100, figs


def test_gallery_page_shows_the_figure_its_script_drew(site):
    page = site / "auto_examples" / "design_3r.html"
    assert "FA step [ 6.274 -1.012 -1.059]" in page.read_text()    # the script's output
    figs = _figures(_images(page), r"sphx_glr_design_3r_001\.png$")
    assert len(figs) == 1 and figs[0]["ok"], figs
    assert figs[0]["natural"] >= 600 and figs[0]["drawn"] >= 300, figs


def test_a_missing_figure_is_caught(site, tmp_path):
    # the same gallery page with its figure file gone: the check must fail it
    copy = tmp_path / "html"
    shutil.copytree(site, copy)
    (copy / "_images" / "sphx_glr_design_3r_001.png").unlink()
    figs = _figures(_images(copy / "auto_examples" / "design_3r.html"),
                    r"sphx_glr_design_3r_001\.png$")
    assert len(figs) == 1 and not figs[0]["ok"], figs


def test_every_public_name_is_documented(site):
    # each stage package's __all__ and the __all__ of the modules it exports by name: an
    # entry with the name's anchor (its own page, or the stage page for a constant)
    sys.path.insert(0, str(ROOT / "docs"))
    try:
        import conf
    finally:
        sys.path.pop(0)
    anchors = set()
    for page in (site / "api").rglob("*.html"):
        anchors.update(re.findall(r'id="(pfva_dyn\.[\w.]+)"', page.read_text()))
    names = [f"{pkg}.{n}" for pkg, _ in conf.STAGES for n in conf.public_names(pkg)]
    names += [f"{full}.{n}" for pkg, _ in conf.STAGES
              for full, sub in conf.public_namespaces(pkg) for n in sub]
    assert len(names) > 300 and "pfva_dyn.dynamics.metrics.coupling_factor" in names
    missing = [n for n in names if n not in anchors]
    assert not missing, missing
