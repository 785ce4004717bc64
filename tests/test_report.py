"""HTML/JSON report and the CLI on a generated run."""

from __future__ import annotations

import json

from pfva_dyn.cli.diagnose import main
from pfva_dyn.diagnose import generate
from pfva_dyn.measure import write_measurement
from pfva_dyn.model import arm3r
from pfva_dyn.model import effects as fx


def test_cli_report_html_and_json(tmp_path):
    robot = arm3r.robot(case=3)
    meas, _ = generate(robot, [fx.Coulomb("joint2", "fa", 0.8, 0.6)], duration=12.0, dt=2e-3,
                       seed=4)
    data = write_measurement(meas, tmp_path / "run.csv")
    out = tmp_path / "rep"
    rc = main(["--robot", "arm3r", "--data", str(data), "--held-out", "0.3", "--ladder", "4",
               "--report", str(out), "--json", str(tmp_path / "r.json"),
               "--save", str(tmp_path / "fitted.toml")])
    assert rc == 0
    rep = json.loads((tmp_path / "r.json").read_text())
    assert set(rep["baseline"]) >= {"rms", "rms_total", "fit_percent"}
    assert "joint2.fa.tau" in rep["baseline"]["rms"]
    top = rep["candidates"][0]
    assert (top["kind"], top["joint"], top["input"]) == ("coulomb", "joint2", "fa")
    assert {"explained", "params", "rms_total_heldout_after"} <= set(top)
    assert all(c["input"] in ("va", "fa", "joint", None) for c in rep["candidates"])
    assert rep["ladder"][0]["added"] is None and rep["ladder"][1]["added"] == "coulomb@joint2.fa"
    assert {"rms_total", "rms_total_heldout", "white"} <= set(rep["ladder"][1])
    assert rep["filters"]["derivative_filter"]["method"] == "butterworth"
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") >= 8
    for name in ("residual_time", "residual_velocity", "spatial_spectrum", "autocorrelation",
                 "cross_correlation", "ladder"):
        assert f"alt='{name}'" in html
    assert "id='ranking'" in html and "coulomb" in html and "joint2.fa.tau" in html
    assert "http" not in html.split("<body>")[1].split("data:image")[0]  # offline
    assert 'kind = "coulomb"' in (tmp_path / "fitted.toml").read_text()
