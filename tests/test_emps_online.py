"""EMPS online example (issue 6 §4)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from hopfield_id.cli import example
from hopfield_id.data.emps import EMPS_PARAMETERS, EMPS_PUBLISHED


@pytest.fixture(scope="module")
def summary(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, Path]:
    out = tmp_path_factory.mktemp("emps")
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="command")
    example.add_parser(sub)
    args = parser.parse_args(["example", "emps", "--out", str(out)])
    assert example.run(args) == 0
    return json.loads((out / "summary.json").read_text()), out


def test_outputs_and_schema(summary: tuple[dict, Path]) -> None:
    s, out = summary
    for name in ("report.md", "estimates.csv", "estimates.png"):
        assert (out / name).stat().st_size > 0
    assert set(s["estimators"]) == {"recommended", "hopfield", "rls"}
    for name in ("recommended", "hopfield", "rls"):
        assert set(s["estimators"][name]["final"]) == set(EMPS_PARAMETERS)
        assert 0 < s["validation"][name]["force_relative_error"] < 1
    assert s["reference"] == {p: EMPS_PUBLISHED[p] for p in EMPS_PARAMETERS}
    assert "rel. diff." in (out / "report.md").read_text()


def test_recommended_meets_the_targets_of_issue_13(summary: tuple[dict, Path]) -> None:
    """``example emps`` lists the recommended estimator as ``recommended``: M and Fv within
    2 %, Fc within 5 %, the offset within 0.5 N of the published values, and a validation
    error within 0.5 points of IDIM-LS."""
    s, _ = summary
    rec = s["estimators"]["recommended"]
    assert all(rec["meets_target"].values()), rec
    assert rec["hyperparameters"]["memory"] is None
    gap = (s["validation"]["recommended"]["force_relative_error"]
           - s["validation"]["published_idim_ls"]["force_relative_error"])
    assert gap < 0.005


def test_rls_matches_batch_least_squares_and_published(summary: tuple[dict, Path]) -> None:
    s, _ = summary
    rls = s["estimators"]["rls"]["final"]
    for p in EMPS_PARAMETERS:
        assert rls[p] == pytest.approx(s["batch_ls_same_samples"][p], rel=1e-4, abs=1e-3)
    assert all(s["estimators"]["rls"]["meets_target"].values())
    # the published cross-validation error is 5.98 %
    assert s["validation"]["rls"]["force_relative_error"] == pytest.approx(0.0598, abs=0.002)


def test_hopfield_measured_numbers_and_evidence(summary: tuple[dict, Path]) -> None:
    """Pin the measured Hopfield result and the evidence documented in docs/emps.md."""
    s, _ = summary
    hop = s["estimators"]["hopfield"]
    rel = hop["relative_difference"]
    assert abs(rel["M"]) < 0.02 and abs(rel["Fc"]) < 0.05  # reached
    assert 0.08 < rel["Fv"] < 0.17  # not reached: biased along the least excited direction
    assert s["validation"]["hopfield"]["force_relative_error"] < 0.07
    d = s["diagnostics"]
    assert d["excitation"]["eigenvalue_spread"] > 20
    slow = d["excitation"]["slowest_direction_unit_coordinates"]
    assert abs(slow[1]) > 0.8 and abs(slow[2]) > 0.4  # Fv against Fc
    sweep = {(r["beta"], r["start"]): r for r in d["hopfield_beta_sweep"]}
    # with a memory longer than the record the final depends on the start along that direction
    a = sweep[(3000.0, "box_centre")]["final"]["Fv"]
    b = sweep[(3000.0, "centre_plus_slow_direction")]["final"]["Fv"]
    assert abs(a - b) > 0.05 * EMPS_PUBLISHED["Fv"]
