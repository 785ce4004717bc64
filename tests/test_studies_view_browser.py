"""``pfva view --study DIR --design K`` rendered by headless Chromium: the page title and
the legend name the design and its ρ per joint, and the screenshot shows them.

The page of design 13 (ρ 24.3/24.3/24.3) of the 27-design 3R grid is screenshot as
written, with the design number changed and with the ρ changed (the same page otherwise):
each change moves pixels, and only inside the legend's title line, so the design number and
the ρ are drawn there. Chromium is Debian's ``chromium``; without it the tests skip, unless
``PFVA_REQUIRE_CHROMIUM`` is set (CI), where they fail.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from pfva_dyn.cli import main
from pfva_dyn.view import find_chromium, screenshot

if find_chromium() is None:
    if os.environ.get("PFVA_REQUIRE_CHROMIUM"):
        raise RuntimeError("PFVA_REQUIRE_CHROMIUM is set but no chromium was found")
    pytest.skip("headless Chromium is not installed (apt-get install chromium)",
                allow_module_level=True)

W, H = 800, 600
LABEL = "design 13 (ρ 24.3/24.3/24.3)"


def _image(png) -> np.ndarray:
    import matplotlib.image as mpimg

    img = mpimg.imread(png)
    assert img.shape[:2] == (H, W), img.shape
    return np.round(img[..., :3] * 255).astype(int)


@pytest.fixture(scope="module")
def pages(tmp_path_factory):
    d = tmp_path_factory.mktemp("sv")
    assert main(["study", "rsf", "--robot", "arm3r", "--task", "finishing", "--values", "1",
                 "24.3", "255.4", "--out", str(d / "s"), "--workers", "1", "--no-figures",
                 "--no-progress"]) == 0
    html = d / "d13.html"
    assert main(["view", "--study", str(d / "s"), "--design", "13", "--html", str(html),
                 "--start", "12"]) == 0
    text = html.read_text()
    out = {"page": text}
    for key, new in (("as written", LABEL), ("number", "design 88 (ρ 24.3/24.3/24.3)"),
                     ("rho", "design 13 (ρ 77.7/77.7/77.7)")):
        p = d / f"{key.replace(' ', '_')}.html"
        p.write_text(text.replace(LABEL, new))
        out[key] = _image(screenshot(p, d / f"{p.stem}.png", width=W, height=H))
    return out


def test_title_and_legend_name_the_design(pages):
    text = pages["page"]
    assert f"<title>finishing task, planar3r, {LABEL}</title>" in text
    assert f'pl-title">finishing task, planar3r, {LABEL}<' in text


@pytest.mark.parametrize("changed", ["number", "rho"])
def test_screenshot_shows_the_design_number_and_its_rho(pages, changed):
    ref, alt = pages["as written"], pages[changed]
    diff = np.any(ref != alt, axis=2)
    ys, xs = np.nonzero(diff)
    assert len(ys) > 20, "changing the label moved no pixels: the label is not drawn"
    # only inside the legend's title line (top left), nothing else on the page moved
    assert ys.max() < 45 and xs.max() < 270, (ys.max(), xs.max())
    # and it is dark text on the legend's light box
    assert ref[diff].min() < 80
