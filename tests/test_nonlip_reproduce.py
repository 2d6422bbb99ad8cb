"""``reproduce nonlip``: files, columns, metrics schema; the study (slow)."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from hopfield_id.paper import nonlip_report as nonlip


def test_quick_reproduction_writes_everything(tmp_path):
    metrics = nonlip.reproduce(tmp_path, quick=True, study=False)
    for name in ("config.json", "timeseries.csv", "metrics.json", "report.md",
                 "figure4_theta1.png", "figure5_theta2.png", "figure6_output.png",
                 "claims_map.csv", "claims_map.png"):
        assert (tmp_path / name).exists(), name
    cfg = json.loads((tmp_path / "config.json").read_text())
    assert {"sample_period", "theta_nominal", "hopfield"} <= set(cfg)
    assert {"beta", "lower", "upper", "taylor_order"} <= set(cfg["hopfield"])
    # The paper's network: nominal 0, box (-1, 1)^2, order 2 at 0.
    assert cfg["variant"] == "paper" and cfg["theta_nominal"] == [0.0, 0.0]
    assert cfg["hopfield"]["lower"] == [-1.0, -1.0] and cfg["hopfield"]["upper"] == [1.0, 1.0]
    assert cfg["hopfield"]["expansion_point"] == [0.0, 0.0]
    assert cfg["hopfield"]["taylor_order"] == 2
    df = pd.read_csv(tmp_path / "timeseries.csv")
    expected = {"t", "x", "u", "xdot", "true.theta1", "true.theta2"}
    for est in ("hopfield_order2", "hopfield_exact", "gradient"):
        expected |= {f"{est}.theta1", f"{est}.theta2", f"{est}.predicted.xdot",
                     f"{est}.prediction_error.xdot"}
    assert expected <= set(df.columns)
    doc = json.loads((tmp_path / "metrics.json").read_text())
    assert doc["experiment"] == "nonlip"
    m = doc["estimators"]["hopfield_order2"]
    assert len(m["param_error_rms_before_change"]) == 2
    assert len(m["param_error_rms_after_change"]) == 2
    assert isinstance(m["prediction_error_rms"], float) and isinstance(m["output_rms"], float)
    assert metrics["experiment"] == "nonlip"
    assert set(doc["claims"]) == {"theta1_accurate", "theta2_degrades", "theta2_converges",
                                  "output_indistinguishable"}
    assert doc["claims"] == metrics["claims"]
    report = (tmp_path / "report.md").read_text()
    assert "finally the estimation converges" in report and "| holds |" in report
    for k, holds in doc["claims"].items():
        row = next(r for r in report.splitlines() if r.startswith(f"| `{k}` |"))
        assert row.endswith(f"| {'yes' if holds else 'no'} |")


@pytest.mark.slow
def test_study_table(tmp_path):
    metrics = nonlip.reproduce(tmp_path, quick=True, study=True)
    rows = metrics["study"]
    assert {r["model"] for r in rows} == {"nonlip", "kinetic"}
    assert {r["variant"] for r in rows} >= {"r=1 fixed", "r=3 moving", "exact"}
    assert len({r["beta"] for r in rows}) >= 4
    assert "## Study" in (tmp_path / "report.md").read_text()
