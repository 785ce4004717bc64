"""The reports as a reader sees them: headless Chromium at 1200×900.

Two reports: the real Panda run through ``pfva diagnose`` (skipped when the data are absent)
and a generated 3R run made as in the README walk-through. One Chromium launch each dumps the
DOM, after a small probe script has written the bounding boxes of the headline and of the
ladder image into it, and takes a screenshot of the first screen. Without Chromium the tests
skip, unless ``PFVA_REQUIRE_CHROMIUM`` is set (CI), where they fail.
"""

from __future__ import annotations

import base64
import contextlib
import html as htmllib
import io
import json
import os
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest

from pfva_dyn.diagnose.report.words import num
from pfva_dyn.view.browser import find_chromium

CHROMIUM = find_chromium()
if CHROMIUM is None and os.environ.get("PFVA_REQUIRE_CHROMIUM"):   # CI: fail, never skip
    raise RuntimeError("PFVA_REQUIRE_CHROMIUM is set but no chromium was found")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium not installed "
                                "(Debian: apt-get install chromium; or set PFVA_CHROMIUM)")

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("PFVA_SHARED", REPO.parent / "shared"))
PANDA = SHARED / "data" / "real" / "panda-gaz2019"
W, H = 1200, 900

PROBE = """<script>
window.addEventListener('load', function () {
  function box(sel) {
    var e = document.querySelector(sel);
    if (!e) return null;
    var r = e.getBoundingClientRect();
    return {top: r.top, bottom: r.bottom, left: r.left, right: r.right, width: r.width,
            height: r.height, text: e.innerText || '', natural: e.naturalWidth || 0};
  }
  var ext = [];
  document.querySelectorAll('[src],[href]').forEach(function (e) {
    var u = e.getAttribute('src') || e.getAttribute('href');
    if (u.indexOf('data:') !== 0 && u.charAt(0) !== '#') ext.push(u);
  });
  var out = {viewport: [innerWidth, innerHeight], headline: box('#headline'),
             errors: box('#headline-errors'), verdict: box('#verdict'),
             ladder: box('#ladder-img'), added: box('#added li'), external: ext};
  document.body.setAttribute('data-layout', JSON.stringify(out));
});
</script>"""


def _render(report: Path, tmp: Path) -> tuple[dict, np.ndarray]:
    """Open the report in headless Chromium at W×H: (probe layout, first-screen RGB image)."""
    from matplotlib.image import imread

    probe = tmp / "probe.html"
    probe.write_text(report.read_text(encoding="utf-8").replace("</body>", PROBE + "</body>"),
                     encoding="utf-8")
    shot = tmp / "first_screen.png"
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={tmp / 'profile'}", f"--window-size={W},{H}", "--hide-scrollbars",
           "--virtual-time-budget=5000", f"--screenshot={shot}", "--dump-dom", probe.as_uri()]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
    m = re.search(r'data-layout="([^"]*)"', res.stdout)
    assert m, f"no layout probe in the DOM (rc {res.returncode}): {res.stderr[-2000:]}"
    return json.loads(htmllib.unescape(m.group(1))), imread(shot)[..., :3]


def _saturated(img: np.ndarray) -> float:
    """Share of coloured pixels (data in blue, the colour map), not grey/black/white."""
    return float(np.mean(img.max(axis=-1) - img.min(axis=-1) > 0.25))


def _check(report: Path, rep: dict, tmp: Path) -> dict:
    s = rep["summary"]
    layout, shot = _render(report, tmp)
    assert shot.shape[:2] == (H, W)
    assert layout["external"] == []                       # self-contained
    # the headline with the baseline and final numbers is on the first screen
    e = layout["errors"]
    b, f = num(s["baseline"]["rms_total"]), num(s["final"]["rms_total"])
    assert b == num(rep["ladder"][0]["rms_total_heldout"])
    assert f == num(rep["ladder"][-1]["rms_total_heldout"])
    assert f"{b} → {f} N·m held-out RMS" in e["text"]
    assert 0 <= e["top"] and e["bottom"] <= H
    assert 0 <= layout["verdict"]["top"] and layout["verdict"]["bottom"] <= H
    assert s["verdict"]["words"][:60] in layout["verdict"]["text"]
    if s["added"]:   # the first effect added, in physical words with units
        assert s["added"][0]["words"] in layout["added"]["text"]
        assert layout["added"]["bottom"] <= H
    # and so is the ladder figure, whole and decoded
    lad = layout["ladder"]
    assert lad["natural"] > 0 and lad["width"] >= 400
    assert 0 <= lad["top"] and lad["bottom"] <= H, lad
    region = shot[int(lad["top"]):int(lad["bottom"]), int(lad["left"]):int(lad["right"])]
    blue = np.mean((region[..., 2] > 0.55) & (region[..., 0] < 0.35))
    assert blue > 0.003, blue                             # the blue held-out line is drawn
    top = shot[int(e["top"]):int(e["bottom"]), :]
    assert np.mean(top.max(axis=-1) < 0.3) > 0.01         # the headline text is there
    # no figure is an empty axes grid: from the figure list and from the images
    html = report.read_text(encoding="utf-8")
    drawn = [fg for fg in rep["figures"] if fg["panels"]]
    assert drawn and all(fg["data_panels"] == fg["panels"] for fg in drawn)
    assert all(fg["notes"] for fg in rep["figures"] if not fg["panels"])
    pngs = re.findall(r'src="data:image/png;base64,([^"]+)"', html)
    assert len(pngs) == len(drawn)
    from matplotlib.image import imread

    for data in pngs:
        img = imread(io.BytesIO(base64.b64decode(data)))[..., :3]
        assert _saturated(img) > 0.002
    return layout


def test_panda_report_first_screen(tmp_path):
    if not (PANDA / "exciting_traj_torques.txt").is_file():
        pytest.skip(f"Panda gaz2019 data not found at {PANDA} (set PFVA_SHARED)")
    from pfva_dyn.cli.diagnose import main
    from pfva_dyn.diagnose import summary_text

    out = tmp_path / "out"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["--robot", "panda", "--data", str(PANDA), "--map", "panda_gaz2019",
                   "--held-out", "0.3", "--ladder", "20", "--report", str(out),
                   "--json", str(tmp_path / "panda.json")])
    assert rc == 0
    rep = json.loads((tmp_path / "panda.json").read_text(encoding="utf-8"))
    assert summary_text(rep) in buf.getvalue()
    s = rep["summary"]
    assert 1.6 < s["baseline"]["rms_total"] < 2.1 and s["final"]["rms_total"] <= 0.2
    assert s["added"][0]["words"].startswith("link inertial parameters of all links")
    assert "Coulomb friction on all 7 joints" in s["added_words"]
    assert all(u == "N·m" for u in rep["units"].values())
    sp = {f["id"]: f for f in rep["figures"]}["spatial_spectrum"]
    assert sp["panels"] == 0 and "less than one revolution" in sp["notes"][0]
    layout = _check(out / "report.html", rep, tmp_path)
    assert "Coulomb friction on all 7 joints" in layout["headline"]["text"]


def test_generated_3r_report_first_screen(tmp_path):
    """The README walk-through: generate, prepare, Identifier, ladder, build_report,
    write_html."""
    from pfva_dyn import arm3r
    from pfva_dyn import effects as fx
    from pfva_dyn.diagnose import Identifier, build_report, generate, prepare, write_html

    robot = arm3r.robot(case=3)
    meas, _ = generate(robot, [fx.Coulomb("joint2", "fa", 0.8, 0.6)])
    run = prepare(meas, robot, cutoff_hz=10, held_out=0.3)
    ident = Identifier(robot).fit(run)
    ident.ladder()
    rep = build_report(ident)
    path = write_html(ident, tmp_path / "report.html", rep)
    assert "figures" in rep
    s = rep["summary"]
    assert [a["key"] for a in s["added"]] == ["coulomb@joint2.fa"]
    assert s["verdict"]["nothing_left"] is True    # white: the hidden effect was all
    layout = _check(path, rep, tmp_path)
    assert "Nothing systematic is left" in layout["verdict"]["text"]
    assert "Coulomb friction on joint2 FA: +0.80" in layout["added"]["text"]
    assert "Coulomb friction on joint2 FA" in layout["headline"]["text"]
