"""``hopfield-id reproduce adaptive --quick``: it runs, writes its outputs, and its metrics
satisfy the claims that hold (checked here against the numbers, not the report's text)."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from hopfield_id.cli import main
from hopfield_id.paper import EXPERIMENTS, EXPLICIT_ONLY
from hopfield_id.paper.adaptive import AdaptiveConfig, build_loops, cases

CE = ("ce+hopfield", "ce+gradient_k10", "ce+gradient_k100", "ce+rls", "ce+kf",
      "ce+recommended")
LOOPS = (*CE, "slotine_li", "fixed", "ce_truth")


@pytest.fixture(scope="module")
def out(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("adaptive")
    assert main(["reproduce", "adaptive", "--quick", "--out", str(path)]) == 0
    return path


@pytest.fixture(scope="module")
def metrics(out: Path) -> dict:
    return json.loads((out / "metrics.json").read_text())


def test_outputs_are_written(out: Path) -> None:
    for case in ("paper", "noise", "box"):
        for fig in ("tracking_error", "input", "estimates"):
            assert (out / f"fig_{case}_{fig}.png").stat().st_size > 10_000
        table = pd.read_csv(out / f"timeseries_{case}.csv")
        assert {"t", "reference.x", "ce+hopfield.theta3", "fixed.u",
                "slotine_li.tracking_error.x"} <= set(table.columns)
        assert table["t"].diff().dropna().round(6).eq(0.01).all()  # 100 Hz
    report = (out / "report.md").read_text()
    assert "Quick run" in report and "who lost the loop" in report
    config = json.loads((out / "config.json").read_text())
    assert config["bandwidth"] == 10.0 and set(config["cases"]) == {"paper", "noise", "box"}
    assert config["cases"]["box"]["theta_true_after_change"][2] == pytest.approx(0.071)


def test_every_pair_has_every_metric(metrics: dict) -> None:
    for case in ("paper", "noise", "box"):
        m = metrics["cases"][case]
        assert tuple(m) == LOOPS
        for r in m.values():
            assert {"tracking_rms_before", "tracking_rms_after", "peak_error_after",
                    "control_rms", "peak_command", "parameter_error_end", "loop_kept"} <= set(r)


def test_measured_claims(metrics: dict) -> None:
    for case in ("paper", "noise", "box"):
        m = metrics["cases"][case]
        claims = metrics["claims"][case]
        # Nobody lost the loop, in any case (the box case included: see the report).
        assert all(r["loop_kept"] for r in m.values()), case
        assert claims["loops_kept"]["holds"]
        # Adaptation pays after the change: every adaptive loop beats the fixed one.
        for k in (*CE, "slotine_li"):
            assert m[k]["tracking_rms_after"] < m["fixed"]["tracking_rms_after"], (case, k)
        assert claims["adaptation_pays"]["holds"]
        # Slotine-Li's peak error after the change is above every certainty-equivalence loop's.
        assert all(m["slotine_li"]["peak_error_after"] > m[k]["peak_error_after"] for k in CE)
        # The network's 1/(ml^2) stays inside the box; the paper's ranking does not carry
        # into the loop (both gradient gains track better after the change).
        assert m["ce+hopfield"]["theta3_hat_min"] > 0.0
        assert m["ce+hopfield"]["theta3_negative_samples"] == 0
        assert not claims["network_beats_gradient"]["holds"]
        # The gradient laws reach the digital loop's limit (within 2x the oracle's error).
        for k in ("ce+gradient_k10", "ce+gradient_k100"):
            assert m[k]["tracking_rms_final"] <= 2.0 * m["ce_truth"]["tracking_rms_final"]
        # The recommended estimator (issue 13) ends at the oracle's error (measured: equal
        # to 1e-6 relative in every case) and never leaves its box.
        assert m["ce+recommended"]["tracking_rms_final"] <= 1.1 * m["ce_truth"][
            "tracking_rms_final"]
        assert m["ce+recommended"]["theta3_negative_samples"] == 0
        assert "ce+recommended" in claims["ce_reaches_oracle"]["within"]
        # The oracle: the sampled loop's own error, 0.1-0.2 mrad at 2 ms.
        assert m["ce_truth"]["tracking_rms_after"] < 3e-4
    box = metrics["cases"]["box"]
    # In the box case the unbounded gradient estimates of 1/(ml^2) cross zero.
    assert box["ce+gradient_k10"]["theta3_negative_samples"] > 0
    assert box["ce+gradient_k100"]["theta3_negative_samples"] > 0
    assert metrics["claims"]["box"]["bounded_stays_positive"]["crossed_zero"]
    assert metrics["estimators"]["ce+hopfield"]["loop_kept"] is True


def test_the_adaptive_study_is_explicit_only() -> None:
    # `reproduce all` stays the paper's two experiments (the README's 3-minute promise).
    assert "adaptive" in EXPERIMENTS and EXPLICIT_ONLY == {"adaptive"}


def test_the_recommended_estimator_hook_is_one_name(monkeypatch: pytest.MonkeyPatch) -> None:
    import hopfield_id.paper.adaptive as adaptive

    cfg = AdaptiveConfig().quick()
    monkeypatch.setattr(adaptive, "RECOMMENDED_ESTIMATOR", "nlms")  # any registry name
    loops = build_loops(cfg, cases(cfg)["paper"])
    assert "ce+nlms" in loops and loops["ce+nlms"][1].label == "nlms"


def test_adaptive_refuses_the_claims_map_options(tmp_path: Path) -> None:
    from hopfield_id.errors import SettingError
    from hopfield_id.paper import reproduce

    with pytest.raises(SettingError, match="no option --beta"):
        reproduce("adaptive", tmp_path, quick=True, beta=0.5)
    with pytest.raises(SettingError, match="--scheduler and --workers do not apply"):
        reproduce("adaptive", tmp_path, quick=True, scheduler="dask")
