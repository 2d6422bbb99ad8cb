"""One table of every regression estimator, checked for the same properties.

Each row builds an estimator for n = 3 parameters in the box [-3, 3]^3 from settings
suited to the regression of ``conftest.pe_regression`` (sample period 1 ms). The
properties: convergence on persistently exciting exact data, finiteness after 1e5
samples without excitation and recovery afterwards, estimates inside the box for the
bounded estimators, streaming == batch bit for bit, and clear errors for bad settings.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest

from conftest import pe_regression
from hopfield_id.errors import SettingError
from hopfield_id.estimators import (
    AbstractEstimator,
    BoundedGainLS,
    BoxLeastSquares,
    ContinuousLS,
    FilteredHopfield,
    Gradient,
    Hopfield,
    KalmanFilter,
    NormalizedGradient,
    ProjectedRLS,
    RecursiveLeastSquares,
    SlidingWindowLS,
)

N_PARAM = 3
LOWER = -3.0 * np.ones(N_PARAM)
UPPER = 3.0 * np.ones(N_PARAM)
THETA0 = np.zeros(N_PARAM)
THETA_TRUE = np.array([0.5, -1.0, 1.5])
DT = 1e-3


@dataclass(frozen=True)
class Row:
    name: str
    make: Callable[..., AbstractEstimator]
    settings: dict[str, Any]
    bounded: bool = False
    # Absolute tolerance on the final estimate after 20 s of exact PE data. Continuous-
    # time first-order laws converge exponentially at a rate set by the gain; the LS
    # family is exact up to its prior.
    tol: float = 1e-6
    bad: list[dict[str, Any]] = field(default_factory=list)
    # The setting that fixes the number of outputs per sample, if the state depends on it.
    outputs: str | None = None

    def build(self, **override: Any) -> AbstractEstimator:
        return self.make(**{**self.settings, **override})

    def build_for(self, m: int, **override: Any) -> AbstractEstimator:
        """The estimator for samples with ``m`` outputs."""
        return self.build(**({self.outputs: m} if self.outputs else {}), **override)


BOX = {"lower": LOWER, "upper": UPPER}
TABLE = [
    Row("gradient", Gradient, {"gain": 20.0, "theta0": THETA0}, tol=1e-4,
        bad=[{"gain": -1.0}, {"gain": np.nan}]),
    Row("hopfield", Hopfield, {"beta": 0.2, **BOX, "theta0": THETA0}, bounded=True, tol=1e-4,
        bad=[{"beta": 0.0}, {"beta": -1.0}, {"substeps": 0}, {"theta0": [5.0, 0, 0]}]),
    Row("rls", RecursiveLeastSquares,
        {"forgetting_factor": 0.999, "initial_covariance": 100.0, "covariance_bound": 1e4,
         "theta0": THETA0},
        bad=[{"forgetting_factor": 0.0}, {"forgetting_factor": 1.01},
             {"forgetting_factor": -0.5}, {"initial_covariance": -1.0},
             {"initial_covariance": [[1.0, 2.0, 0], [2.0, 1.0, 0], [0, 0, 1.0]]},
             {"initial_covariance": [[1.0, 0.5, 0], [0.0, 1.0, 0], [0, 0, 1.0]]},
             {"covariance_bound": 10.0}, {"covariance_bound": -1.0}]),
    Row("kalman", KalmanFilter,
        {"process_noise": 1e-10, "measurement_noise": 1e-4, "initial_covariance": 100.0,
         "theta0": THETA0},
        bad=[{"process_noise": -1e-3}, {"measurement_noise": 0.0},
             {"initial_covariance": 0.0}, {"process_noise": [1.0, 1.0]}]),
    # On densely sampled, slowly turning regressors NLMS converges only in its averaging
    # regime (small gain): near gamma = 1 each step is a projection onto the current
    # sample's hyperplane and the orthogonal error decays with the squared turning angle.
    Row("nlms", NormalizedGradient,
        {"adaptation_gain": 0.02, "normalization_bias": 1e-3, "theta0": THETA0},
        bad=[{"adaptation_gain": 0.0}, {"adaptation_gain": 2.0},
             {"normalization_bias": 0.0}]),
    Row("sliding_window", SlidingWindowLS, {"window_length": 500, "theta0": THETA0},
        bad=[{"window_length": 2}, {"window_length": 10.5}]),
    Row("continuous_ls", ContinuousLS,
        {"forgetting_rate": 0.5, "initial_covariance": 100.0, "covariance_bound": 1e4,
         "theta0": THETA0},
        bad=[{"forgetting_rate": -0.1}, {"initial_covariance": [1.0, -1.0, 1.0]},
             {"covariance_bound": 1.0}]),
    Row("bounded_gain_forgetting", BoundedGainLS,
        {"max_forgetting_rate": 1.0, "gain_bound": 1e3, "initial_covariance": 100.0,
         "theta0": THETA0},
        bad=[{"max_forgetting_rate": 0.0}, {"gain_bound": 100.0},
             {"initial_covariance": np.ones((3, 3))}]),
    Row("filtered_hopfield", FilteredHopfield,
        {"beta": 0.05, "forgetting_rate": 1.0, "normalization_bias": 1.0, **BOX,
         "theta0": THETA0}, bounded=True, tol=1e-4,
        bad=[{"beta": 0.0}, {"forgetting_rate": -1.0}, {"normalization_bias": 0.0},
             {"theta0": [0, 0, 3.0]}]),
    Row("recommended", BoxLeastSquares, {**BOX, "theta0": THETA0, "sample_period": DT},
        bounded=True, outputs="outputs",
        bad=[{"memory": -1.0}, {"memory": 0.0}, {"memory": 1e-4}, {"sample_period": 0.0},
             {"outputs": 0}, {"detect_changes": 1}, {"theta0": [0, 0, 3.5]}]),
    Row("projected_rls", ProjectedRLS,
        {"forgetting_factor": 0.999, "initial_covariance": 100.0, "covariance_bound": 1e4,
         **BOX, "theta0": THETA0},
        bounded=True,
        bad=[{"forgetting_factor": 0.0}, {"forgetting_factor": 1.01},
             {"initial_covariance": -1.0}, {"covariance_bound": 10.0},
             {"theta0": [3.5, 0, 0]}]),
]
IDS = [row.name for row in TABLE]


@pytest.fixture(scope="module")
def pe_data() -> tuple[np.ndarray, np.ndarray]:
    return pe_regression(np.random.default_rng(0), 20_000, THETA_TRUE)


@pytest.mark.parametrize("row", TABLE, ids=IDS)
def test_converges_on_persistently_exciting_data(row: Row, pe_data: Any) -> None:
    A, y = pe_data
    est = row.build()
    run = est.run(A, y, DT)
    err = np.max(np.abs(est.theta(run.final_state) - THETA_TRUE))
    assert err < row.tol, f"{row.name}: final error {err:.3g} >= {row.tol}"


@pytest.mark.parametrize("row", TABLE, ids=IDS)
def test_finite_without_excitation_then_recovers(row: Row, pe_data: Any) -> None:
    # 1e5 samples with zero regressor (windup), then excitation returns.
    est = row.build()
    zeros_A = np.zeros((100_000, 1, N_PARAM))
    zeros_y = np.zeros((100_000, 1))
    idle = est.run(zeros_A, zeros_y, DT)
    assert np.all(np.isfinite(idle.final_state))
    assert np.all(np.isfinite(idle.theta))
    A, y = pe_data
    run = est.run(A, y, DT, state=idle.final_state)
    assert np.all(np.isfinite(run.theta))
    err = np.max(np.abs(est.theta(run.final_state) - THETA_TRUE))
    assert err < max(row.tol, 1e-4), f"{row.name}: no recovery after windup ({err:.3g})"


@pytest.mark.parametrize("row", [r for r in TABLE if r.bounded], ids=lambda r: r.name)
def test_bounded_estimators_stay_in_their_box(row: Row) -> None:
    # True parameters far outside the box, with large regressors: the estimate must
    # press against the bounds but never cross them.
    A, y = pe_regression(np.random.default_rng(1), 5000, np.array([10.0, -10.0, 4.0]),
                         scale=20.0)
    est = row.build()
    theta = est.run(A, y, DT).theta
    assert np.all(theta >= LOWER) and np.all(theta <= UPPER)


@pytest.mark.parametrize("row", TABLE, ids=IDS)
def test_streaming_equals_batch(row: Row) -> None:
    A, y = pe_regression(np.random.default_rng(2), 700, THETA_TRUE, m=2)
    rng = np.random.default_rng(3)
    y = y + 0.01 * rng.normal(size=y.shape)
    dts = DT * (1.0 + 0.5 * rng.random(700))  # uneven sample periods
    est = row.build_for(2)
    batch = est.run(A, y, dts)
    state = est.init()
    for k in range(700):
        assert np.array_equal(est.theta(state), batch.theta[k])
        state = est.update(state, A[k], y[k], dts[k])
    assert np.array_equal(state, batch.final_state)


@pytest.mark.parametrize("row", TABLE, ids=IDS)
def test_bad_settings_raise(row: Row) -> None:
    assert row.bad, "every estimator lists some bad settings"
    for bad in row.bad:
        with pytest.raises(SettingError):
            row.build(**bad)


@pytest.mark.parametrize("row", TABLE, ids=IDS)
def test_state_is_flat_float_and_hyperparameters_complete(row: Row) -> None:
    est = row.build()
    z = est.init()
    assert z.ndim == 1 and z.dtype == np.float64
    hp = est.hyperparameters()
    for key, value in row.settings.items():
        if key not in ("lower", "upper", "theta0"):
            assert key in hp, f"{row.name}: hyperparameters() misses {key}"
            assert value is None or hp[key] is not None
    with pytest.raises(AttributeError):
        est.theta0 = THETA0  # frozen
