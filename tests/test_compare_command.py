"""``hopfield-id compare`` end to end on a short scenario, and the scenarios' contracts."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hopfield_id.errors import SettingError
from hopfield_id.estimators.registry import ESTIMATORS
from hopfield_id.studies.comparison import DEFAULT_SIGNAL_ESTIMATORS, compare, estimators_for
from hopfield_id.studies.scenarios import SCENARIOS, get_scenario


def _args(tmp: Path, *extra: str) -> argparse.Namespace:
    from hopfield_id.cli import compare as cmd

    parser = argparse.ArgumentParser()
    cmd.add_parser(parser.add_subparsers(dest="command"))
    return parser.parse_args(["compare", *extra, "--out", str(tmp)])


def test_compare_writes_every_output(tmp_path: Path) -> None:
    from hopfield_id.cli import compare as cmd

    args = _args(tmp_path, "manipulator", "--quick", "--estimators",
                 "hopfield,gradient,rls,kf", "--tune")
    assert cmd.run(args) == 0
    names = {p.name for p in tmp_path.iterdir()}
    expected = {"theta_theta1.png", "theta_theta2.png", "theta_theta3.png",
                "prediction_error.png", "metrics.csv", "metrics.md", "timeseries.csv",
                "config.json"}
    assert expected <= names
    metrics = pd.read_csv(tmp_path / "metrics.csv")
    # "kf" is an alias of "kalman": accepted, and results use the entry's name.
    assert list(metrics["estimator"]) == ["hopfield", "gradient", "rls", "kalman"]
    for col in ("rms_seg0_theta1", "rms_seg1_theta3", "settling_s_ev1", "overshoot_pct_ev1",
                "iae_prediction", "saturation_fraction", "us_per_update"):
        assert col in metrics.columns
    cfg = json.loads((tmp_path / "config.json").read_text())
    assert cfg["tuned"] is True
    for name in ("hopfield", "gradient", "rls", "kalman"):
        entry = cfg["estimators"][name]
        # The chosen value is on the grid and is the one the estimator was built with.
        assert entry["main_value"] in entry["grid"]
        assert entry["settings"][entry["main_hyperparameter"]] == entry["main_value"]
        assert entry["tuning"]["tuning_seed"] == 1
    ts = pd.read_csv(tmp_path / "timeseries.csv")
    assert {"t", "true.theta1", "rls.theta2", "kalman.prediction_error.xddot"} <= set(ts.columns)


def test_compare_nonlip_command(tmp_path: Path) -> None:
    # The non-LIP scenario through the command: signal estimators only, same outputs as
    # the manipulator scenarios, and untuned it runs exactly reproduce nonlip's estimators.
    from hopfield_id.cli import compare as cmd
    from hopfield_id.paper import nonlip as NL

    assert cmd.run(_args(tmp_path, "nonlip", "--quick")) == 0
    names = {p.name for p in tmp_path.iterdir()}
    assert {"theta_theta1.png", "theta_theta2.png", "prediction_error.png", "metrics.csv",
            "metrics.md", "timeseries.csv", "config.json"} <= names
    metrics = pd.read_csv(tmp_path / "metrics.csv")
    assert list(metrics["estimator"]) == list(DEFAULT_SIGNAL_ESTIMATORS)
    for col in ("rms_seg0_theta1", "rms_seg1_theta2", "settling_s_ev1", "overshoot_pct_ev1",
                "iae_prediction", "saturation_fraction", "us_per_update"):
        assert col in metrics.columns
    assert np.all(np.isfinite(metrics["iae_prediction"]))
    networks = metrics["estimator"].str.startswith("highorder_hopfield")
    assert (metrics["saturation_fraction"][networks] < 1).all()
    cfg = json.loads((tmp_path / "config.json").read_text())
    assert cfg["tuned"] is False
    assert cfg["estimators"]["highorder_hopfield"]["settings"]["order"] == 2
    assert cfg["estimators"]["highorder_hopfield"]["settings"]["expansion"] == "fixed"
    assert cfg["estimators"]["highorder_hopfield_moving"]["settings"]["expansion"] == "moving"
    assert cfg["estimators"]["highorder_hopfield_exact"]["settings"]["variant"] == "exact"
    assert cfg["scenario"]["nonlip_setup"]["change_time"] == 20.0
    assert "f(x, u, θ̂) − ẋ" in (tmp_path / "metrics.md").read_text()

    ts = pd.read_csv(tmp_path / "timeseries.csv")
    ref = NL.run_experiment(NL.quick_config("wide-box"))  # compare's nonlip settings
    np.testing.assert_allclose(ts["t"], ref.t)
    for ours, theirs in (("highorder_hopfield", "hopfield_order2"),
                         ("highorder_hopfield_exact", "hopfield_exact"),
                         ("nonlinear_gradient", "gradient"), ("ekf", "ekf")):
        for j in (1, 2):
            np.testing.assert_allclose(ts[f"{ours}.theta{j}"],
                                       ref.estimates[theirs].theta[:, j - 1],
                                       rtol=1e-9, atol=1e-9)
        # Prediction error of a signal estimator: predicted minus measured derivative.
        np.testing.assert_allclose(ts[f"{ours}.predicted.xdot"] - ts["xdot"],
                                   ts[f"{ours}.prediction_error.xdot"], rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(ts[f"{ours}.predicted.xdot"], ref.outputs[theirs][:, 0],
                                   rtol=1e-9, atol=1e-9)


def test_compare_nonlip_tune() -> None:
    s = get_scenario("nonlip", quick=True)
    result = compare(s, ["highorder_hopfield", "ekf"], tune=True, timing_repeats=0)
    for name in ("highorder_hopfield", "ekf"):
        t = result.tuning[name]
        assert t["chosen"] in ESTIMATORS[name].grid
        assert t["tuning_seed"] == 1 and t["input_shift_s"] > 0
        finite = [v for v in t["objective"] if v is not None]
        assert t["objective"][t["grid"].index(t["chosen"])] == min(finite)
        assert result.chosen[name] == t["chosen"]
        assert result.estimators[name].hyperparameters() is not None


def test_regression_estimators_on_nonlip_raise_listing_available() -> None:
    s = get_scenario("nonlip", quick=True)
    assert s.record(0).A is None and s.record(0).y is None
    with pytest.raises(SettingError, match="not linear in its parameters") as info:
        compare(s, ["hopfield", "rls", "kf"])
    msg = str(info.value)
    assert "rls, kalman" in msg  # "kf" is an alias: the message names the entry
    for name in DEFAULT_SIGNAL_ESTIMATORS:
        assert name in msg
    with pytest.raises(SettingError, match="unknown estimator"):
        compare(s, ["magic"])


def test_command_rejects_regression_estimator_on_nonlip(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from hopfield_id import cli

    code = cli.main(["compare", "nonlip", "--quick", "--estimators", "hopfield,rls",
                     "--out", str(tmp_path)])
    assert code == 2
    err = capsys.readouterr().err
    assert "not linear in its parameters" in err and "highorder_hopfield_moving" in err
    assert not (tmp_path / "metrics.csv").exists()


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


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_every_estimator_finite_quick(name: str) -> None:
    # Every estimator available on a scenario runs on its short version without a NaN.
    s = get_scenario(name, quick=True)
    result = compare(s, list(estimators_for(s)), timing_repeats=0)
    assert set(result.runs) == set(estimators_for(s))
    for n, run in result.runs.items():
        assert np.all(np.isfinite(run.theta)), n
        assert np.all(np.isfinite(run.prediction_error)), n


# Estimators known not to converge to the truth in a noise-free scenario, with the reason
# (docs/baselines.md): they are still required to stay finite and inside their box.
BIASED = {
    # Order-2 Taylor energy expanded once at the nominal point: after the change theta2 =
    # 1.3 is 0.8 from the expansion point and the truncated energy's minimum is not the
    # truth (docs/high-order.md); theta1, which enters linearly, is still recovered.
    ("nonlip", "hopfield"): (1,),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(SCENARIOS))
def test_every_estimator_finite_and_recovers(name: str) -> None:
    # Issue 4, section 4: in every scenario (nonlip included) every estimator available on
    # it stays finite; noise free, each also ends within 10 % (of the box half width) of
    # the truth, except the parameters listed in BIASED. With noise in the regressor the
    # estimates are biased (errors in variables, docs/baselines.md), so only finiteness
    # is required there.
    s = get_scenario(name)
    names = list(estimators_for(s))
    result = compare(s, names, timing_repeats=0)
    half = 0.5 * (s.upper - s.lower)
    for n, run in result.runs.items():
        assert np.all(np.isfinite(run.theta)), n
        assert np.all(np.isfinite(run.prediction_error)), n
        if s.snr_db is not None:
            continue
        err = np.abs(run.theta[-1] - result.record.theta[-1]) / half
        biased = BIASED.get((name, n), ())
        if biased:
            assert np.all((run.theta > s.lower) & (run.theta < s.upper)), n
            err[list(biased)] = 0.0
        assert np.max(err) < 0.1, (n, err)


def test_compare_carries_diagnostics_and_named_runs() -> None:
    s = get_scenario("manipulator", quick=True)
    result = compare(s, ["rls", "hopfield"], timing_repeats=0)
    diag = result.diagnostics
    assert diag is not None and diag.identifiability.identified
    assert set(diag.estimators) == {"rls", "hopfield"}
    assert diag.estimators["rls"].std_source == "hac_newey_west"
    assert diag.estimators["hopfield"].std_source == "not_available"
    frame = result.runs["rls"].to_dataframe(result.record.t)
    assert list(frame.columns) == ["t", *s.parameter_names, "prediction_error.xddot"]
