"""Exported scenes rendered by headless Chromium: the robot is drawn and the overlays show.

Three pages, three Chromium launches: the 3R arm's finishing task, a short simulated Panda
run, and the finishing-task page with the robot and overlays deleted (background only),
which every check must reject. Chromium is Debian's ``chromium``; without it the tests skip,
unless ``PFVA_REQUIRE_CHROMIUM`` is set (CI), where they fail.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from pfva_dyn.model import example_robot
from pfva_dyn.simulate import ExternalWrench, TorqueCommand, simulate
from pfva_dyn.studies import run_finishing_task
from pfva_dyn.view import COLORS, MODE_COLORS, find_chromium, recorded_scene, screenshot
from pfva_dyn.view.html import external_urls, static_page, write_atomic
from pfva_dyn.view.overlays import LEGEND_CSS, hex_rgb

W, H = 800, 600
BACKGROUND = np.array([255, 255, 255])
# the legend's box (top left; the Panda's, with 7 joints, is the tallest) and meshcat's
# controls bar (top right) are left out of every pixel check
MASKS = ((0, 0, 270, 380), (540, 0, W, 24))

if find_chromium() is None:
    if os.environ.get("PFVA_REQUIRE_CHROMIUM"):
        raise RuntimeError("PFVA_REQUIRE_CHROMIUM is set but no chromium was found")
    pytest.skip("headless Chromium is not installed (apt-get install chromium)",
                allow_module_level=True)


def _page(rec, scene, start):
    return static_page(rec.commands(), title=scene.playback.label, overlay=scene.legend,
                       style=LEGEND_CSS, start=start)


@pytest.fixture(scope="module")
def shots(tmp_path_factory):
    d = tmp_path_factory.mktemp("view")
    out = {}
    fin = run_finishing_task(3)
    rec, sc = recorded_scene(fin.robot, fin)
    out["3r"] = (write_atomic(d / "finishing.html", _page(rec, sc, 12.0)), sc, 12.0)
    sc.vis["pfva"].delete()                      # background only: same page, no robot
    out["blank"] = (write_atomic(d / "blank.html", _page(rec, sc, 12.0)), sc, 12.0)

    panda = example_robot("panda")
    amp = np.r_[np.full(7, 0.02), np.full(7, 0.5)]
    res = simulate(panda, TorqueCommand(lambda t: amp * np.sin(2 * np.pi * 3 * t
                                                               + np.arange(14))),
                   0.3, theta0=[0, -0.6, 0, -2.2, 0, 1.6, 0.8], integrator="rk4", dt=1e-3,
                   output_dt=0.01,
                   environment=[ExternalWrench("panda_link8", [10.0, 0, -15.0, 0, 0, 0])])
    rec, sc = recorded_scene(panda, res)
    out["panda"] = (write_atomic(d / "panda.html", _page(rec, sc, 0.15)), sc, 0.15)
    return {k: (html, screenshot(html, d / f"{k}.png", width=W, height=H), sc, t)
            for k, (html, sc, t) in out.items()}


def _image(png) -> np.ndarray:
    import matplotlib.image as mpimg

    img = mpimg.imread(png)
    assert img.shape[:2] == (H, W), img.shape
    return np.round(img[..., :3] * 255).astype(int)


def _masked(xy: np.ndarray) -> np.ndarray:
    x, y = xy[..., 0], xy[..., 1]
    m = np.zeros(x.shape, bool)
    for x0, y0, x1, y1 in MASKS:
        m |= (x >= x0) & (x < x1) & (y >= y0) & (y < y1)
    return m


def _overlay_palette() -> np.ndarray:
    return np.array([hex_rgb(c) for c in list(COLORS.values())
                     + [c for k, c in MODE_COLORS.items() if k]])   # not the idle grey


def robot_coverage(img: np.ndarray, scene, time: float) -> np.ndarray:
    """Per link segment (joint to joint, and to the tool) of the pose shown at ``time``:
    the fraction of points along its middle that have robot pixels (not background, not an
    overlay colour) within 3 px (the legend's and the controls' boxes left out)."""
    k = scene.sample_at(time)
    pts = scene.to_viewer(scene.joint_positions(k)[1:])     # joints, then the tool
    px = scene.camera.project(pts, W, H)
    pal = _overlay_palette()
    diff = np.abs(img - BACKGROUND).max(-1) > 24
    # overlays are unlit: their pixels are their colour (anti-aliased edges aside)
    near_overlay = np.min(np.linalg.norm(img[..., None, :] - pal, axis=-1), axis=-1) < 12
    robot = diff & ~near_overlay
    out = []
    for a, b in zip(px[:-1], px[1:]):
        if np.linalg.norm(b - a) < 25:                       # too short to sample
            continue
        s = np.linspace(0.2, 0.8, 25)[:, None]
        samples = a + s * (b - a)
        samples = samples[~_masked(samples)]
        samples = samples[(samples[:, 0] >= 3) & (samples[:, 0] < W - 3)
                          & (samples[:, 1] >= 3) & (samples[:, 1] < H - 3)]
        if len(samples) < 5:
            continue
        hit = [robot[int(y) - 3:int(y) + 4, int(x) - 3:int(x) + 4].any() for x, y in samples]
        out.append(float(np.mean(hit)))
    assert out, "no link segment of the pose falls inside the page"
    return np.array(out)


def colour_pixels(img: np.ndarray, colour: int, tol: float = 30) -> int:
    """Pixels outside the legend within ``tol`` of an overlay colour (flat, unlit)."""
    yy, xx = np.mgrid[0:H, 0:W]
    keep = ~_masked(np.stack([xx, yy], -1))
    d = np.linalg.norm(img - np.array(hex_rgb(colour)), axis=-1)
    return int(((d < tol) & keep).sum())


@pytest.mark.parametrize("name", ["3r", "panda"])
def test_robot_is_drawn_where_it_stands(shots, name):
    html, png, sc, t = shots[name]
    assert external_urls(html.read_text()) == []
    cov = robot_coverage(_image(png), sc, t)
    # a joint-to-joint line can pass beside an offset link (the Panda's elbow): the median
    # segment is covered, and most of all samples
    assert np.median(cov) >= 0.8 and cov.mean() >= 0.6, \
        f"{name}: robot pixels along its links {cov.round(2)}"


@pytest.mark.parametrize("name", ["3r", "panda"])
def test_overlay_colours_are_on_screen(shots, name):
    html, png, sc, t = shots[name]
    img = _image(png)
    for key in ("va_torque", "fa_torque", "va_speed", "fa_speed", "force"):
        n = colour_pixels(img, COLORS[key])
        assert n >= 40, f"{name}: {key} overlay has {n} pixels"
    k = sc.sample_at(t)
    shown = {str(m[k]) for m in sc.playback.modes.values()}
    n = sum(colour_pixels(img, MODE_COLORS[m]) for m in shown)
    assert n >= 60, f"{name}: mode balls {shown} have {n} pixels"
    if name == "3r":
        assert colour_pixels(img, COLORS["tool_path"], tol=60) >= 20    # a thin line


def test_checks_fail_on_a_background_only_scene(shots):
    """The same page without the robot and its overlays: every check above rejects it."""
    _, png, sc, t = shots["blank"]
    img = _image(png)
    assert robot_coverage(img, sc, t).max() < 0.1
    for key in ("va_torque", "fa_torque", "va_speed", "fa_speed", "force"):
        assert colour_pixels(img, COLORS[key]) < 5, key
    assert all(colour_pixels(img, c) < 5 for k, c in MODE_COLORS.items() if k)
