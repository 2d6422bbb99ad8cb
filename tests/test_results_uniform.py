"""Every result type has ``to_pandas()``, in one column scheme shared by the CSV files.

The scheme is ``[<estimator>.][<quantity>.]<name>``: a table of several estimators
prefixes each column with the estimator, a table of one drops the prefix
(``estimates.csv``), and ``to_dataframe`` is the same method.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hopfield_id import (
    BatchRun,
    ClosedLoopResult,
    ComparisonResult,
    EstimationResult,
    EstimatorRun,
    Hopfield,
    Multisine,
    PiecewiseConstant,
    RecursiveLeastSquares,
    SweepResult,
    compare,
    cosimulate,
    get_scenario,
    run_batch,
)
from hopfield_id.model.modelfile import load_model_file
from hopfield_id.report.estimate import estimates_frame
from hopfield_id.studies.comparison import EstimatorScore

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("kind", [EstimatorRun, BatchRun, EstimationResult, ClosedLoopResult,
                                  ComparisonResult, SweepResult])
def test_every_result_type_has_to_pandas(kind: type) -> None:
    assert callable(kind.to_pandas)
    assert kind.to_dataframe is kind.to_pandas


def _result() -> EstimationResult:
    model = load_model_file(ROOT / "examples" / "msd.toml").model
    th0 = model.theta_nominal
    ests = {"hopfield": Hopfield(beta=1.0, lower=model.box.lower, upper=model.box.upper,
                                 theta0=th0),
            "rls": RecursiveLeastSquares(forgetting_factor=0.999, initial_covariance=1e3,
                                         covariance_bound=1e5, theta0=th0)}
    return cosimulate(model, ests, theta=PiecewiseConstant((), ((5.0, 0.8, 1.5),)),
                      inputs={"F": Multisine((0.2, 0.5, 1.1), 2.0)}, x0=[0.0, 0.0],
                      t_end=1.0, sample_period=1e-3)


def test_estimates_csv_is_the_result_table_without_the_prefix() -> None:
    result = _result()
    wide = result.to_pandas()
    for label in result.estimates:
        one = estimates_frame(result, label)
        own = {c.removeprefix(f"{label}."): c for c in wide.columns
               if c.startswith(f"{label}.")}
        assert set(own) <= set(one.columns), sorted(set(own) - set(one.columns))
        for short, long in own.items():
            np.testing.assert_array_equal(one[short], wide[long])
        np.testing.assert_array_equal(one["t"], wide["t"])
        # The measured output is the signal of its name, the prediction that plus the error.
        np.testing.assert_array_equal(one["measured.qddot"], wide["qddot"])
        np.testing.assert_allclose(one["predicted.qddot"],
                                   wide["qddot"] + wide[f"{label}.prediction_error.qddot"],
                                   rtol=0, atol=1e-12)


def test_a_batch_table_names_each_trajectory() -> None:
    rng = np.random.default_rng(3)
    A = rng.normal(size=(50, 1, 3))
    y = A[:, 0, :] @ np.array([-8.0, -0.5, 1.2])
    box = {"lower": [-14.0, -3.0, 0.0], "upper": [-5.0, 1.0, 2.0], "theta0": [-9.81, -1.0, 1.0]}
    ests = [Hopfield(beta=1.0, label="slow", **box), Hopfield(beta=2.0, label="fast", **box)]
    batch = run_batch(ests, A, y[:, None], 1e-3)
    t = np.arange(50) * 1e-3
    table = batch.to_pandas(t, parameter_names=("a", "b", "c"), output_names=("y",))
    assert list(table.columns) == ["sample", "t", *[f"{n}.{q}" for n in ("slow", "fast")
                                                    for q in ("a", "b", "c",
                                                              "prediction_error.y")]]
    np.testing.assert_array_equal(table["t"], t)
    for b, n in enumerate(("slow", "fast")):
        np.testing.assert_array_equal(table[f"{n}.b"], batch.theta[b, :, 1])
        np.testing.assert_array_equal(table[f"{n}.prediction_error.y"],
                                      batch.prediction_error[b, :, 0])
    # Repeated labels are told apart by the trajectory's index.
    same = run_batch(ests[0], A, y[:, None], 1e-3, size=2).to_pandas()
    assert list(same.columns) == ["sample", *[f"slow[{b}].{q}" for b in (0, 1) for q in (
        "theta[0]", "theta[1]", "theta[2]", "prediction_error.0")]]


def test_comparison_metrics_are_typed_and_tabled() -> None:
    result = compare(get_scenario("manipulator", quick=True), ["rls", "hopfield"],
                     timing_repeats=0)
    assert all(isinstance(m, EstimatorScore) for m in result.metrics)
    table = result.to_pandas()
    assert list(table["estimator"]) == ["rls", "hopfield"]
    assert list(table.columns) == list(result.metrics[0].row())
    rls = result.score_of("rls")
    assert table.loc[0, "rms_seg0_theta1"] == rls.rms[0][0]
    assert table.loc[0, "settling_s_ev1"] == rls.settling_s[1] or (
        np.isnan(rls.settling_s[1]) and np.isnan(table.loc[0, "settling_s_ev1"]))
    assert len(rls.rms) == len(rls.settling_s) == len(result.scenario.events) + 1
    with pytest.raises(Exception, match="no estimator 'kf'"):
        result.score_of("kf")


def test_a_sweep_table_is_a_copy() -> None:
    table = pd.DataFrame({"run_id": ["a", "b"], "value": [1.0, 2.0]})
    result = SweepResult(table=table, runs=2, computed=2, missing=(), seconds=1.0,
                         out=Path("."))
    copy = result.to_pandas()
    pd.testing.assert_frame_equal(copy, table)
    copy.loc[0, "value"] = 5.0
    assert table.loc[0, "value"] == 1.0
