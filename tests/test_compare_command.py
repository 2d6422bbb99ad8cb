"""``hopfield-id compare`` end to end on a short scenario, and the scenarios' contracts."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hopfield_id.comparison import ESTIMATORS, compare
from hopfield_id.errors import SettingError
from hopfield_id.scenarios import SCENARIOS, get_scenario


def _args(tmp: Path, *extra: str) -> argparse.Namespace:
    from hopfield_id.commands import compare as cmd

    parser = argparse.ArgumentParser()
    cmd.add_parser(parser.add_subparsers(dest="command"))
    return parser.parse_args(["compare", *extra, "--out", str(tmp)])


def test_compare_writes_every_output(tmp_path: Path) -> None:
    from hopfield_id.commands import compare as cmd

    args = _args(tmp_path, "manipulator", "--quick", "--estimators",
                 "hopfield,gradient,rls,kf", "--tune")
    assert cmd.run(args) == 0
    names = {p.name for p in tmp_path.iterdir()}
    expected = {"theta_theta1.png", "theta_theta2.png", "theta_theta3.png",
                "prediction_error.png", "metrics.csv", "metrics.md", "timeseries.csv",
                "config.json"}
    assert expected <= names
    metrics = pd.read_csv(tmp_path / "metrics.csv")
    assert list(metrics["estimator"]) == ["hopfield", "gradient", "rls", "kf"]
    for col in ("rms_seg0_theta1", "rms_seg1_theta3", "settling_s_ev1", "overshoot_pct_ev1",
                "iae_prediction", "saturation_fraction", "us_per_update"):
        assert col in metrics.columns
    cfg = json.loads((tmp_path / "config.json").read_text())
    assert cfg["tuned"] is True
    for name in ("hopfield", "gradient", "rls", "kf"):
        entry = cfg["estimators"][name]
        # The chosen value is on the grid and is the one the estimator was built with.
        assert entry["main_value"] in entry["grid"]
        assert entry["settings"][entry["main_hyperparameter"]] == entry["main_value"]
        assert entry["tuning"]["tuning_seed"] == 1
    ts = pd.read_csv(tmp_path / "timeseries.csv")
    assert {"t", "theta1_true", "rls_theta2", "kf_prediction_error"} <= set(ts.columns)


def test_unknown_names_raise() -> None:
    with pytest.raises(SettingError, match="unknown scenario"):
        get_scenario("nope")
    with pytest.raises(SettingError, match="unknown estimator"):
        compare(get_scenario("manipulator", quick=True), ["rls", "magic"])


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_scenarios_describe_and_events_in_order(name: str) -> None:
    s = get_scenario(name, quick=True)
    d = json.loads(json.dumps(s.describe()))
    assert d["name"] == name
    assert list(s.events) == sorted(s.events) and 0 < s.events[0] <= s.events[-1] < s.t_end
    assert len(s.event_labels) == len(s.events)


def test_windup_regressor_vanishes_and_noise_has_requested_snr() -> None:
    w = get_scenario("windup", quick=True)
    rec = w.record(0)
    k = np.searchsorted(rec.t, w.events[-1]) - 1
    assert np.max(np.abs(rec.A[k])) < 1e-2  # excitation (almost) gone before it returns
    s = get_scenario("manipulator-noise10", quick=True)
    clean = get_scenario("manipulator", quick=True).record(0)
    noisy = s.record(0)
    j = s.model.signals.index("xddot")
    noise = noisy.signals[:, j] - clean.signals[:, j]
    snr = 10 * np.log10(np.mean(clean.signals[:, j] ** 2) / np.mean(noise**2))
    assert abs(snr - 10.0) < 0.3


@pytest.mark.slow
@pytest.mark.parametrize("name", list(SCENARIOS))
def test_every_estimator_finite_and_recovers(name: str) -> None:
    # Issue 4, section 4: in every scenario every estimator stays finite; noise free, each
    # also ends within 10 % (of the box half width) of the truth. With noise in the
    # regressor the estimates are biased (errors in variables, docs/baselines.md), so only
    # finiteness is required there.
    s = get_scenario(name)
    names = [n for n, spec in ESTIMATORS.items() if spec.feeds == "regression"]
    result = compare(s, names, timing_repeats=0)
    half = 0.5 * (s.upper - s.lower)
    for n, run in result.runs.items():
        assert np.all(np.isfinite(run.theta)), n
        if s.snr_db is not None:
            continue
        err = np.abs(run.theta[-1] - result.record.theta[-1]) / half
        assert np.max(err) < 0.1, (n, err)
