"""The --quick Section 5.1 reproduction (the paper's network): files, schema, and the
claims recorded consistently with the numbers behind them."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hopfield_id.cli import main
from hopfield_id.paper import claims as cl
from hopfield_id.paper.manipulator import ManipulatorConfig, criteria
from hopfield_id.studies.sweep.features import oscillation_amplitude


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("manip")
    assert main(["reproduce", "manipulator", "--quick", "--out", str(out)]) == 0
    return out


def test_files_and_schema(quick_run: Path) -> None:
    for name in ("fig2_theta1_error.png", "fig3_prediction_error_integral.png",
                 "fig_parameters.png", "config.json", "timeseries.csv", "metrics.json",
                 "report.md", "claims_map.csv", "claims_map.png"):
        assert (quick_run / name).stat().st_size > 0, name
    cfg = json.loads((quick_run / "config.json").read_text())
    assert cfg["sample_period"] > 0
    assert len(cfg["theta_nominal"]) == 3
    for key in ("beta", "lower", "upper"):
        assert key in cfg["hopfield"]
    assert cfg["variant"] == "paper"
    np.testing.assert_array_equal(cfg["hopfield"]["lower"], np.asarray(cfg["theta_nominal"]) - 1)
    np.testing.assert_array_equal(cfg["hopfield"]["upper"], np.asarray(cfg["theta_nominal"]) + 1)
    ts = pd.read_csv(quick_run / "timeseries.csv")
    expected = ["t", "x", "xdot", "u", "xddot", "true.theta1", "true.theta2", "true.theta3"]
    for name in ("hopfield", "gradient_k10", "gradient_k100"):
        expected += [f"{name}.theta{j}" for j in (1, 2, 3)] + [
            f"{name}.prediction_error.xddot"]
    assert set(expected) <= set(ts.columns)
    metrics = json.loads((quick_run / "metrics.json").read_text())
    assert metrics["experiment"] == "manipulator"
    for name in ("hopfield", "gradient_k10", "gradient_k100"):
        m = metrics["estimators"][name]
        assert len(m["param_error_rms_5_15"]) == 3
        assert len(m["param_error_rms_20_end"]) == 3
        for key in ("theta1_error_max_after_change", "theta1_total_variation",
                    "prediction_error_integral", "prediction_error_integral_after_change"):
            assert np.isfinite(m[key])
    report = (quick_run / "report.md").read_text()
    for claim in ("(a)", "(b)", "(c)", "(d)"):
        assert claim in report


def test_timeseries_is_consistent(quick_run: Path) -> None:
    ts = pd.read_csv(quick_run / "timeseries.csv")
    cfg = ManipulatorConfig()
    before, after, _ = cfg.true_parameters()
    np.testing.assert_allclose(ts.loc[ts.t < 15, ["true.theta1", "true.theta2",
                                                  "true.theta3"]].iloc[0], before)
    np.testing.assert_allclose(ts.loc[ts.t >= 15, ["true.theta1", "true.theta2",
                                                   "true.theta3"]].iloc[-1], after)
    # Prediction error column = A theta_hat - y, recomputed from the table.
    A = np.column_stack([np.sin(ts.x), ts.xdot, ts.u])
    th = ts[["hopfield.theta1", "hopfield.theta2", "hopfield.theta3"]].to_numpy()
    np.testing.assert_allclose(np.sum(A * th, axis=1) - ts.xddot,
                               ts["hopfield.prediction_error.xddot"],
                               atol=1e-6)


def test_claims_follow_from_the_recorded_numbers(quick_run: Path) -> None:
    doc = json.loads((quick_run / "metrics.json").read_text())
    assert doc["variant"] == "paper" and set(doc["claims"]) == {"a", "b", "c", "d"}
    # Re-deciding the claims from the recorded features gives the recorded verdicts.
    f = doc["claim_features"]
    checks = cl.manipulator_claims({"hopfield": f["hopfield"], "k10": f["gradient_k10"],
                                    "k100": f["gradient_k100"]},
                                   criteria(ManipulatorConfig().quick()))
    assert {k: c.holds for k, c in checks.items()} == doc["claims"]
    for k, c in checks.items():
        assert c.metrics == pytest.approx(doc["claim_metrics"][k], nan_ok=True)
        assert [x[3] for x in c.failures] == doc["claim_failures"][k]
    # The features are the metrics' numbers under another name where they coincide.
    m = doc["estimators"]
    ts = pd.read_csv(quick_run / "timeseries.csv")
    for name in ("hopfield", "gradient_k10", "gradient_k100"):
        # claim (b)'s oscillation, recomputed from the written time series
        th1 = ts.loc[(ts.t >= cl.TRANSIENT) & (ts.t < 15.0), f"{name}.theta1"].to_numpy()
        assert f[name]["theta1_oscillation"] == pytest.approx(
            oscillation_amplitude(th1, round(0.5 * 4.0 / 2e-3)), rel=1e-6)
        assert f[name]["iae"] == pytest.approx(m[name]["prediction_error_integral"],
                                               rel=1e-9)
    report = (quick_run / "report.md").read_text()
    for k, holds in doc["claims"].items():
        assert f"**({k})**" in report
        assert ("**holds**" if holds else "**does not hold**") in report
