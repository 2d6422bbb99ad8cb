"""``reproduce all --quick``: the claims maps, the one-page verdict, and the equality of a
map cell with a direct run at its settings (issue 12)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hopfield_id.cli import main
from hopfield_id.paper import manipulator as mp
from hopfield_id.paper import nonlip as nl
from hopfield_id.paper.claims import MANIPULATOR_WORDS, NONLIP_WORDS


@pytest.fixture(scope="module")
def quick_all(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("all")
    assert main(["reproduce", "all", "--quick", "--out", str(out)]) == 0
    return out


def _grid(out: Path) -> dict:
    return json.loads((out / "claims_map_sweep" / "grid.json").read_text())


def _runs(out: Path) -> pd.DataFrame:
    path = out / "claims_map_sweep" / "runs.parquet"
    return pd.read_parquet(path) if path.exists() else pd.read_csv(path.with_suffix(".csv"))


def test_outputs_and_verdict(quick_all: Path) -> None:
    for name in ("manipulator", "nonlip"):
        for f in ("claims_map.csv", "claims_map.png", "metrics.json", "config.json",
                  "report.md"):
            assert (quick_all / name / f).stat().st_size > 0, (name, f)
        cfg = json.loads((quick_all / name / "config.json").read_text())
        assert cfg["variant"] == "paper"
    m = json.loads((quick_all / "manipulator" / "metrics.json").read_text())
    assert set(m["claims"]) == {"a", "b", "c", "d"}
    assert all(isinstance(v, bool) for v in m["claims"].values())
    n = json.loads((quick_all / "nonlip" / "metrics.json").read_text())
    assert set(n["claims"]) == set(NONLIP_WORDS)
    summary = (quick_all / "summary.md").read_text()
    assert "| claim | the paper's words | holds at this run's settings? | where it holds " \
           "| why not elsewhere |" in summary
    for k in MANIPULATOR_WORDS:
        row = next(r for r in summary.splitlines() if r.startswith(f"| 5.1 ({k}) |"))
        assert f"| {'yes' if m['claims'][k] else 'no'} |" in row
    for k in NONLIP_WORDS:
        row = next(r for r in summary.splitlines() if r.startswith(f"| 5.2 {k} |"))
        assert f"| {'yes' if n['claims'][k] else 'no'} |" in row
    # the plain verdict first, with the count of the claims that hold at the run's settings
    held = sum(m["claims"].values()) + sum(n["claims"].values())
    total = len(m["claims"]) + len(n["claims"])
    assert summary.startswith(f"# Verdict: at the paper's settings {held} of {total} claims "
                              "hold\n")
    assert f"At the paper's settings {held} of {total} of the paper's claims hold" in summary
    # one sentence per claim, with its numbers named by what they measure, not by key
    assert summary.count("\n- **5.") == total
    for key in ("k10_theta1_rise", "hopfield_theta1_tv", "theta2_rms_after",
                "k100_theta1_max_before", "prediction_ratio", "theta2_max_final"):
        assert key not in summary, key
    for name in ("manipulator", "nonlip"):
        report = (quick_all / name / "report.md").read_text()
        assert "## Claims map" in report and "hold together" in report
        assert "**This run**" in report and "Where each claim fails, and why" in report


def test_manipulator_map_has_holding_and_failing_cells(quick_all: Path) -> None:
    table = pd.read_csv(quick_all / "manipulator" / "claims_map.csv")
    grid = _grid(quick_all / "manipulator")
    assert len(table) == len(grid["beta"]) * len(grid["input_amplitude"])
    assert np.ptp(np.log10(grid["beta"])) >= 3 - 1e-9
    assert max(grid["input_amplitude"]) / min(grid["input_amplitude"]) >= 8
    cols = [f"claim_{k}" for k in "abcd"]
    values = table[cols].to_numpy(bool)
    assert values.any() and not values.all()
    # The grid brackets the network's gain: convergence (a) and damping (b) each hold
    # somewhere and fail somewhere.
    for k in ("claim_a", "claim_b"):
        assert table[k].any() and not table[k].all(), k
    assert (table["all_hold"] == table[cols].all(axis=1)).all()
    # Every failing claim names its mechanism.
    for k in "abcd":
        assert (table.loc[~table[f"claim_{k}"], f"why_{k}"].fillna("") != "").all()


def test_manipulator_map_row_equals_a_direct_run(quick_all: Path) -> None:
    out = quick_all / "manipulator"
    grid = _grid(out)
    beta, amp = grid["beta"][1], grid["input_amplitude"][1]
    cfg = mp.make_config("paper", quick=True, beta=beta, input_amplitude=amp)
    result = mp.run_experiment(cfg, mp.default_estimators(cfg))
    feats = mp.claim_features(result, cfg)
    checks = mp.evaluate_claims(feats, cfg)
    table = pd.read_csv(out / "claims_map.csv")
    row = table[np.isclose(table["beta"], beta, rtol=1e-9)
                & np.isclose(table["input_amplitude"], amp)].iloc[0]
    for k, c in checks.items():
        assert bool(row[f"claim_{k}"]) is c.holds, k
        for name, value in c.metrics.items():  # the CSV holds 10 significant digits
            assert math.isclose(row[name], value, rel_tol=1e-9, abs_tol=1e-12) or (
                math.isnan(row[name]) and math.isnan(value)), (k, name)
    # The sweep's own rows hold the same features bit for bit.
    runs = _runs(out)
    at = runs[runs["input_amplitude"] == amp]
    hop = at[(at["estimator"] == "hopfield") & (at["beta"] == beta)].iloc[0]
    k10 = at[(at["estimator"] == "gradient") & (at["gain"] == 10.0)].iloc[0]
    for name, value in feats["hopfield"].items():
        assert hop[name] == value or (math.isnan(hop[name]) and math.isnan(value)), name
    for name, value in feats["gradient_k10"].items():
        assert k10[name] == value or (math.isnan(k10[name]) and math.isnan(value)), name


def test_nonlip_map_row_equals_a_direct_run(quick_all: Path) -> None:
    out = quick_all / "nonlip"
    grid = _grid(out)
    assert set(grid["order"]) == {"2", "3", "exact"} and len(grid["theta2_change"]) >= 3
    beta, change = grid["beta"][0], grid["theta2_change"][-1]
    cfg = nl.make_config("paper", quick=True, beta=beta, theta2_change=change, order=3)
    result = nl.run_experiment(cfg)
    feats = nl.claim_features(result, cfg)
    checks = nl.evaluate_claims(feats, cfg)
    table = pd.read_csv(out / "claims_map.csv", dtype={"order": str})
    row = table[(table["order"] == "3") & np.isclose(table["beta"], beta, rtol=1e-9)
                & np.isclose(table["theta2_change"], change)].iloc[0]
    for k, c in checks.items():
        assert bool(row[f"claim_{k}"]) is c.holds, k
        for name, value in c.metrics.items():
            assert math.isclose(row[name], value, rel_tol=1e-9, abs_tol=1e-12), (k, name)
    runs = _runs(out)
    hit = runs[(runs["estimator"] == "taylor") & (runs["order"] == 3.0)
               & (runs["beta"] == beta) & (runs["theta2_change"] == change)].iloc[0]
    for name, value in feats["hopfield_order3"].items():
        assert hit[name] == value, name
