"""The report on a generated run through the CLI: JSON summary, printed summary block, HTML."""

from __future__ import annotations

import json
import re

import pytest

from pfva_dyn.cli.diagnose import main
from pfva_dyn.diagnose import generate, summary_text
from pfva_dyn.diagnose.report.words import num
from pfva_dyn.measure import write_measurement
from pfva_dyn.model import arm3r
from pfva_dyn.model import effects as fx


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cli")
    robot = arm3r.robot(case=3)
    meas, _ = generate(robot, [fx.Coulomb("joint2", "fa", 0.8, 0.6)], duration=12.0, dt=2e-3,
                       seed=4)
    data = write_measurement(meas, tmp / "run.csv")
    out = tmp / "rep"
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["--robot", "arm3r", "--data", str(data), "--held-out", "0.3", "--ladder", "4",
                   "--report", str(out), "--json", str(tmp / "r.json"),
                   "--save", str(tmp / "fitted.toml")])
    assert rc == 0
    return tmp, out, buf.getvalue(), json.loads((tmp / "r.json").read_text(encoding="utf-8"))


def test_cli_report_html_and_json(cli_run):
    tmp, out, _, rep = cli_run
    assert set(rep["baseline"]) >= {"rms", "rms_total", "fit_percent"}
    assert "joint2.fa.tau" in rep["baseline"]["rms"]
    top = rep["candidates"][0]
    assert (top["kind"], top["joint"], top["input"]) == ("coulomb", "joint2", "fa")
    assert {"explained", "params", "rms_total_heldout_after"} <= set(top)
    assert all(c["input"] in ("va", "fa", "joint", None) for c in rep["candidates"])
    assert rep["ladder"][0]["added"] is None and rep["ladder"][1]["added"] == "coulomb@joint2.fa"
    assert {"rms_total", "rms_total_heldout", "white"} <= set(rep["ladder"][1])
    assert rep["filters"]["derivative_filter"]["method"] == "butterworth"
    assert rep["units"] == dict.fromkeys(rep["channels"], "N·m")   # PFVA inputs: motor side
    assert 'kind = "coulomb"' in (tmp / "fitted.toml").read_text()
    # written atomically: no temporary files left next to the outputs
    assert sorted(p.name for p in out.iterdir()) == ["report.html", "report.json"]
    assert not list(tmp.glob(".*.tmp"))


def test_summary_agrees_with_ladder_and_fit(cli_run):
    _, _, _, rep = cli_run
    s, lad = rep["summary"], rep["ladder"]
    assert s["baseline"]["rms_total"] == lad[0]["rms_total_heldout"]
    assert s["final"]["rms_total"] == lad[-1]["rms_total_heldout"]
    assert s["final"]["rms_total"] == pytest.approx(rep["final"]["rms_total"], rel=1e-9)
    assert s["baseline"]["fit_percent"] == pytest.approx(rep["baseline"]["fit_percent_total"])
    assert [a["key"] for a in s["added"]] == [g["added"] for g in lad[1:]]
    assert [a["rms_total_heldout"] for a in s["added"]] == [g["rms_total_heldout"]
                                                           for g in lad[1:]]
    # the Coulomb friction in words, with the fitted numbers and the unit
    a = s["added"][0]
    fitted = {f["key"]: f for f in rep["fitted"]}[a["key"]]["params"]
    assert a["params"]["fc_pos"]["value"] == pytest.approx(fitted["fc_pos"]["value"])
    assert a["params"]["fc_pos"]["unit"] == "N·m"
    assert a["params"]["fc_pos"]["value"] == pytest.approx(0.8, rel=0.05)
    assert a["params"]["fc_neg"]["value"] == pytest.approx(0.6, rel=0.05)
    m = re.fullmatch(r"Coulomb friction on joint2 FA: \+([\d.]+) / −([\d.]+) N·m", a["words"])
    assert m, a["words"]
    assert float(m.group(1)) == pytest.approx(a["params"]["fc_pos"]["value"], abs=0.01)
    assert float(m.group(2)) == pytest.approx(a["params"]["fc_neg"]["value"], abs=0.01)
    # the verdict follows the final residual: what is not white is named, channel by channel
    # (issue 13: the identifier decides, against its noise floor too: white, unbiased and at
    # the floor; the channel sentences follow its verdict sentence)
    v = s["verdict"]
    assert v["source"] == "identifier"
    assert v["nothing_left"] is rep["nothing_left"]
    if rep["final"]["white"] is False:
        assert v["nothing_left"] is False
    not_white = [w.split(":")[0] for w in rep["final"]["words"] if "not white" in w
                 and w.split(":")[0] in rep["channels"]]
    assert set(not_white) <= set(v["channels_left"])
    for ch in set(v["channels_left"]) - set(not_white):   # left, though white
        assert ch in v["channels_above_floor"] or ch in v["features"].get("bias", [])
    if not v["nothing_left"] and v["words"] == v["report_words"]:
        n = len(v["channels_left"])
        assert v["words"].startswith(f"Something systematic is left on {n} of 6")
        units = {"joint1.va.tau": "joint1 VA", "joint2.fa.tau": "joint2 FA"}
        for ch in not_white:
            if ch in units:
                assert units[ch] in v["words"]
    assert s["headline"].startswith(f"{num(lad[0]['rms_total_heldout'])} → "
                                    f"{num(lad[-1]['rms_total_heldout'])} N·m held-out RMS")
    assert "by adding Coulomb friction on joint2 FA" in s["headline"]


def test_cli_prints_the_summary_block(cli_run):
    _, _, printed, rep = cli_run
    block = summary_text(rep)
    assert block in printed
    assert printed.rstrip().splitlines()[-1].startswith("done in")
    tail = printed[printed.index("summary: "):]
    lad = rep["ladder"]
    assert (f"{num(lad[0]['rms_total_heldout'])} → {num(lad[-1]['rms_total_heldout'])} N·m "
            "held-out RMS") in tail
    for a in rep["summary"]["added"]:
        assert f"{num(a['rms_total_heldout'])} N·m  {a['words']}" in tail
    assert f"verdict: {rep['summary']['verdict']['words']}" in tail
    fit = rep["summary"]["final"]["fit_percent"]
    assert f"{fit:.1f} %" in tail


def test_html_story_first_audit_last(cli_run):
    _, out, _, rep = cli_run
    html = (out / "report.html").read_text(encoding="utf-8")
    order = [html.index(k) for k in ('id="headline"', 'id="verdict"', 'id="fig-ladder"',
                                     'id="fig-channels"', 'id="added"', 'id="where"',
                                     'id="audit"')]
    assert order == sorted(order)
    head = html[html.index('id="headline"'):html.index('id="story"')]
    s = rep["summary"]
    assert f'id="baseline-rms">{num(s["baseline"]["rms_total"])}<' in head
    assert f'id="final-rms">{num(s["final"]["rms_total"])}<' in head
    assert "Coulomb friction on joint2 FA" in html[:html.index('id="where"')]
    # the audit trail is collapsible, the candidate table complete, the filters readable
    audit = html[html.index('id="audit"'):]
    for sec in ("audit-channels", "audit-ladder", "audit-candidates", "audit-fitted",
                "audit-filters", "audit-resampling", "audit-split", "audit-figures"):
        assert f'<details id="{sec}">' in audit
    assert audit.count("<code>coulomb@") >= 1
    assert html.count("</tr>") > len(rep["candidates"])
    assert "0.0009999" not in html and '"padlen"' not in html[:html.index('id="audit"')]
    # self-contained: every resource is a data: URI
    assert not re.search(r"""(src|href)\s*=\s*["'](?!data:|#)""", html)
    assert "url(" not in html and "<link" not in html and "<script src" not in html
    assert html.count("data:image/png;base64,") == sum(1 for f in rep["figures"] if f["panels"])


def test_figures_have_data_units_and_sentences(cli_run):
    _, out, _, rep = cli_run
    figs = {f["id"]: f for f in rep["figures"]}
    assert list(figs)[:2] == ["ladder", "channels"]
    assert {"residual_time", "residual_velocity", "residual_angle", "spatial_spectrum",
            "residual_acceleration", "autocorrelation", "cross_correlation"} <= set(figs)
    for f in figs.values():
        if f["panels"]:
            assert f["data_panels"] == f["panels"], f   # no empty axes
        else:
            assert f["notes"], f                          # not drawn: said in a sentence
    for fid in ("residual_time", "residual_velocity", "residual_angle",
                "residual_acceleration", "autocorrelation", "spatial_spectrum"):
        for xl, yl in figs[fid]["axis_labels"]:
            assert re.search(r"\[.+\]", xl) and re.search(r"\[.+\]", yl), (fid, xl, yl)
    assert figs["autocorrelation"]["axis_labels"][0][0] == "lag [s]"
    # the 3R FA shafts turn less than once: no spectrum panel for them, a sentence instead
    sp = figs["spatial_spectrum"]
    assert "joint2.fa.tau" not in sp["channels"]
    assert any("less than one revolution" in n and "joint2 FA" in n for n in sp["notes"])
    html = (out / "report.html").read_text(encoding="utf-8")
    assert "less than one revolution" in html


def test_residual_against_time_shows_every_runs_held_out_part_and_breaks_at_joins(monkeypatch):
    """Three runs fitted together: the last 30 % of each is held out, so three spans are
    shaded, and the residual lines break where one run ends (no straight line across a
    join); before, a held-out part was shaded only for one run split at one time."""
    import importlib

    import numpy as np

    from pfva_dyn.diagnose import Identifier, prepare

    figures = importlib.import_module("pfva_dyn.diagnose.report.figures")

    R3 = arm3r.robot(case=3)
    runs = [generate(R3, [fx.Viscous("joint2", "fa", 0.3)], duration=6.0, dt=2e-3,
                     seed=50 + s)[0] for s in range(3)]
    ident = Identifier(R3).fit(prepare(runs, R3))
    ident.ladder(2)
    seen = {}
    finish = figures._finish

    def spy(fig, fid, *a, **k):
        if fid == "residual_time":
            ax = fig.axes[0]
            seen["spans"] = len(ax.patches)
            seen["breaks"] = [int(np.isnan(ln.get_xdata()).sum()) for ln in ax.get_lines()
                              if ln.get_gid() != figures._REF]
        return finish(fig, fid, *a, **k)

    monkeypatch.setattr(figures, "_finish", spy)
    figures.figures(ident)
    assert seen["spans"] == 3
    assert seen["breaks"] == [2, 2]   # baseline and final, each broken at the two joins


def test_figures_drawn_again_on_one_figure_are_those_drawn_each_alone(monkeypatch):
    """The figures of one panel per channel are drawn on one figure, emptied for the next,
    and the autocorrelation's bars as collections: the same PNGs, pixel for pixel, as each
    figure on new axes with ``Axes.bar`` (the figures as drawn before)."""
    import base64
    import importlib
    import io

    import numpy as np
    from PIL import Image

    from pfva_dyn.diagnose import Identifier, prepare

    figures = importlib.import_module("pfva_dyn.diagnose.report.figures")
    R3 = arm3r.robot(case=3)
    m, _ = generate(R3, [fx.Viscous("joint2", "fa", 0.3), fx.Coulomb("joint1", "va", 0.3, 0.3)],
                    duration=6.0, dt=2e-3, seed=8)
    ident = Identifier(R3).fit(prepare(m, R3, held_out=0.3))
    ident.ladder(2)
    new = {f.id: f for f in figures.figures(ident)}

    monkeypatch.setattr(figures._Panels, "next", lambda self: figures._small(self.n))
    monkeypatch.setattr(figures, "_bars", lambda ax, x, h, w, color: ax.bar(x, h, w, color=color))
    old = {f.id: f for f in figures.figures(ident)}
    import matplotlib.pyplot as plt

    plt.close("all")
    assert list(new) == list(old)
    drawn = [k for k, f in new.items() if f.png is not None]
    assert {"residual_time", "residual_velocity", "autocorrelation"} <= set(drawn)
    for k in drawn:
        a, b = (np.asarray(Image.open(io.BytesIO(base64.b64decode(f[k].png))).convert("RGB"))
                for f in (new, old))
        assert a.shape == b.shape and np.array_equal(a, b), k
        assert (new[k].panels, new[k].data_panels, new[k].axis_labels) == (
            old[k].panels, old[k].data_panels, old[k].axis_labels)
