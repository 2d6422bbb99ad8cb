"""Hostile regression samples: every estimator handles each sample or says it cannot.

A step may not drop a sample silently. For every estimator and hostile record the run
must either raise :class:`~hopfield_id.errors.DataError` (the compiled step returned its
non-finite status) or return the correct estimate; each case runs in a forked child
bounded to :data:`~._guard.TIME_LIMIT` seconds and :data:`~._guard.MEMORY_LIMIT` bytes.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from hopfield_id.errors import DataError
from hopfield_id.estimators import (
    AbstractEstimator,
    BoundedGainLS,
    ContinuousLS,
    FilteredHopfield,
    Gradient,
    Hopfield,
    KalmanFilter,
    NormalizedGradient,
    RecursiveLeastSquares,
    SlidingWindowLS,
)

from ._guard import MEMORY_LIMIT, TIME_LIMIT, run_guarded

N = 3
LOWER, UPPER = -3.0 * np.ones(N), 3.0 * np.ones(N)
THETA0 = np.zeros(N)
THETA = np.array([0.5, -1.0, 1.5])
DT = 1e-3
BOX = {"lower": LOWER, "upper": UPPER}

ESTIMATORS: dict[str, Callable[[], AbstractEstimator]] = {
    "gradient": lambda: Gradient(gain=20.0, theta0=THETA0),
    "hopfield": lambda: Hopfield(beta=0.2, **BOX, theta0=THETA0),
    "rls": lambda: RecursiveLeastSquares(
        forgetting_factor=0.999, initial_covariance=100.0, covariance_bound=1e4, theta0=THETA0
    ),
    "kalman": lambda: KalmanFilter(
        process_noise=1e-10, measurement_noise=1e-4, initial_covariance=100.0, theta0=THETA0
    ),
    "nlms": lambda: NormalizedGradient(
        adaptation_gain=0.02, normalization_bias=1e-3, theta0=THETA0
    ),
    "sliding_window": lambda: SlidingWindowLS(window_length=5, theta0=THETA0),
    "continuous_ls": lambda: ContinuousLS(
        forgetting_rate=0.5, initial_covariance=100.0, covariance_bound=1e4, theta0=THETA0
    ),
    "bounded_gain_forgetting": lambda: BoundedGainLS(
        max_forgetting_rate=1.0, gain_bound=1e3, initial_covariance=100.0, theta0=THETA0
    ),
    "filtered_hopfield": lambda: FilteredHopfield(
        beta=0.05, forgetting_rate=1.0, normalization_bias=1.0, **BOX, theta0=THETA0
    ),
}


def _regressors(m: int = 1, samples: int = 12) -> np.ndarray:
    rng = np.random.default_rng(7)
    return rng.normal(size=(samples, m, N))


def _scaled(scale: float) -> tuple[np.ndarray, np.ndarray]:
    A = _regressors()
    return A * scale, (A @ THETA) * scale


def _with(value: float, where: str) -> tuple[np.ndarray, np.ndarray]:
    A = _regressors()
    y = A @ THETA
    if where == "A":
        A[4, 0, 1] = value
    else:
        y[4, 0] = value
    return A, y


#: id -> record whose intermediate results overflow or that is not finite. Every
#: estimator must raise DataError on it (a correct result is not representable).
OVERFLOWING: dict[str, tuple[np.ndarray, np.ndarray]] = {
    "data x 1e300": _scaled(1e300),
    "data x 1e200 (a'Pa overflows)": _scaled(1e200),
    "NaN in A": _with(np.nan, "A"),
    "inf in y": _with(np.inf, "y"),
    "-inf in A": _with(-np.inf, "A"),
}


def _run(make: Callable[[], AbstractEstimator], A: np.ndarray, y: np.ndarray) -> np.ndarray:
    return make().run(A, y, DT).theta


@pytest.fixture(scope="module", autouse=True)
def _compiled() -> None:
    # Compile every kernel in this process, so the forked children inherit the machine
    # code instead of each loading it from Numba's cache.
    A, y = _scaled(1.0)
    for make in ESTIMATORS.values():
        _run(make, A, y)


# The filtered network normalises each sample by m^2 = b + |A|^2, so a scaled record is
# the same regression: its correct result is representable, and must be computed.
SCALE_FREE = {"filtered_hopfield"}
OVERFLOW_CASES = [
    pytest.param(name, record, id=f"{name}-{record}")
    for name in ESTIMATORS
    for record in OVERFLOWING
    if not (name in SCALE_FREE and "x 1e" in record)
]
SCALED_CASES = [
    pytest.param(name, record, id=f"{name}-{record}")
    for name in SCALE_FREE
    for record in OVERFLOWING
    if "x 1e" in record
]


@pytest.mark.parametrize(("name", "record"), OVERFLOW_CASES)
def test_overflowing_sample_is_reported_not_dropped(name: str, record: str) -> None:
    A, y = OVERFLOWING[record]
    outcome = run_guarded(_run, ESTIMATORS[name], A, y)
    assert outcome.kind == "raised" and outcome.error_type is not None, outcome.describe()
    assert issubclass(outcome.error_type, DataError), outcome.describe()
    assert "sample" in outcome.message
    assert outcome.seconds <= TIME_LIMIT and outcome.peak_bytes <= MEMORY_LIMIT


@pytest.mark.parametrize(("name", "record"), SCALED_CASES)
def test_a_normalised_estimator_gives_the_unscaled_result_on_scaled_data(
        name: str, record: str) -> None:
    # |A|^2 overflows, but A^T A / m^2 does not: the estimate of data x s is the
    # estimate of the data with the bias b / s^2 (here b / 1e400 and less: none), to
    # rounding (the scaled sample is divided by its largest entry, the plain one is not).
    A, y = OVERFLOWING[record]
    outcome = run_guarded(_run, ESTIMATORS[name], A, y)
    assert outcome.kind == "returned", outcome.describe()
    unbiased = ESTIMATORS[name]().replace(normalization_bias=1e-300)
    np.testing.assert_allclose(outcome.value, unbiased.run(*_scaled(1.0), DT).theta,
                               rtol=1e-10, atol=1e-15)
    assert outcome.seconds <= TIME_LIMIT and outcome.peak_bytes <= MEMORY_LIMIT


@pytest.mark.parametrize("name", [n for n in ESTIMATORS if n not in SCALE_FREE])
def test_update_refuses_an_overflowing_sample_and_keeps_the_state(name: str) -> None:
    estimator = ESTIMATORS[name]()
    state = estimator.init()
    A, y = _scaled(1e300)
    with pytest.raises(DataError):
        estimator.update(state, A[0], y[0], DT)
    with pytest.raises(DataError):
        estimator.update(state, A[0, 0], float(y[0, 0]), DT)  # the one-output fast path
    np.testing.assert_array_equal(state, estimator.init())


def _hopfield_huge_residual(y0: float, m: int) -> dict[str, Any]:
    estimator = Hopfield(beta=0.2, **BOX, theta0=THETA0)
    A = np.zeros((1, m, N))
    for i in range(m):
        A[0, i, i] = 1.0
    y = np.array([[y0 * (-1) ** i for i in range(m)]])
    run = estimator.run(A, y, DT)
    return {"state": run.final_state, "theta": estimator.theta(run.final_state)}


@pytest.mark.parametrize("m", [1, 2], ids=["one output", "two outputs"])
@pytest.mark.parametrize("y0", [1e25, -1e25, 1e300, -1.7e308])
def test_hopfield_huge_residual_saturates_the_network(y0: float, m: int) -> None:
    # Held for 1 ms, a residual of 1e25 drives mu_j by ~ d_j a_j y h = 3e22: the exact
    # solution is tanh saturated at the bound on the side of the residual's sign.
    outcome = run_guarded(_hopfield_huge_residual, y0, m)
    assert outcome.kind == "returned", outcome.describe()
    theta, state = outcome.value["theta"], outcome.value["state"]
    expected = [UPPER[i] if y0 * (-1) ** i > 0 else LOWER[i] for i in range(m)]
    np.testing.assert_array_equal(theta[:m], expected)
    assert np.all(np.isfinite(state)) and np.all(np.abs(state[:m]) > 1e20)
    np.testing.assert_array_equal(theta[m:], THETA0[m:])
    assert outcome.seconds <= TIME_LIMIT and outcome.peak_bytes <= MEMORY_LIMIT


@pytest.mark.parametrize("m", [1, 2], ids=["one output", "two outputs"])
def test_hopfield_gain_beyond_float_range_is_reported(m: int) -> None:
    # a'Da = 9e400 overflows: the step's rate is not finite, so no correct step exists.
    estimator = Hopfield(beta=0.2, **BOX, theta0=THETA0)
    A = np.full((1, m, N), 1e200)
    with pytest.raises(DataError, match="sample 0"):
        estimator.run(A, np.ones((1, m)), DT)


def test_gradient_huge_residual_is_integrated_exactly() -> None:
    # One parameter, a = 1, gain k: theta(h) = y (1 - exp(-2 k h)) from theta(0) = 0.
    estimator = Gradient(gain=3.0, theta0=[0.0])
    for y0 in (1e25, -1e300):
        run = estimator.run(np.ones((1, 1, 1)), np.full((1, 1), y0), DT)
        np.testing.assert_allclose(run.final_state, [y0 * -np.expm1(-6.0 * DT)], rtol=1e-12)


def _run_message(make: Callable[[], AbstractEstimator], A: np.ndarray, y: np.ndarray,
                 state: np.ndarray | None = None) -> str:
    try:
        make().run(A, y, DT, state=state)
    except DataError as exc:
        return str(exc)
    return "no error"


@pytest.mark.parametrize("name", [n for n in ESTIMATORS if n not in SCALE_FREE])
def test_run_names_the_overflow_and_its_fix(name: str) -> None:
    # A finite record whose sample 7 is 1e200 times the others: the step overflows on the
    # sample's magnitude, so the message says so and says to rescale (not "non-finite").
    A, y = _scaled(1.0)
    A[7:], y[7:] = A[7:] * 1e200, y[7:] * 1e200
    outcome = run_guarded(_run_message, ESTIMATORS[name], A, y)
    assert outcome.kind == "returned", outcome.describe()
    message = outcome.value
    assert message.startswith(f"{name}: the step overflowed at sample 7: its largest entry, "
                              f"{np.max(np.abs(np.concatenate([A[7].ravel(), y[7]]))):.3g}"), \
        message
    assert "rescale the signals" in message and "float range" in message
    assert outcome.seconds <= TIME_LIMIT and outcome.peak_bytes <= MEMORY_LIMIT


def test_run_tells_a_diverged_state_from_an_overflowing_sample() -> None:
    # Moderate data from a start state at the float maximum: the state, not the sample,
    # makes the step overflow, so rescaling the signals would not help.
    estimator = ESTIMATORS["gradient"]
    A, y = _scaled(1.0)
    start = np.full(N, 1.7e308)
    message = _run_message(estimator, A, y, start)
    assert re.match(r"gradient: the state became non-finite at sample \d+: the estimate "
                    r"diverged .*; lower the gain", message), message
    assert "rescale" not in message


# ------------------------------------------------------------------ the other side: underflow

#: id -> record so small that |A|^2 underflows: the steps would see zeros and return their
#: start (1e-200, 1e-300) or divide by a subnormal number (1e-160). Refused like overflow.
UNDERFLOWING = {f"data x {s:g}": s for s in (1e-160, 1e-200, 1e-300)}


def _recommended() -> AbstractEstimator:
    from hopfield_id.estimators import recommended_estimator
    from hopfield_id.model.parameters import ParameterBox

    class Model:
        box = ParameterBox(lower=LOWER, upper=UPPER)
        theta_nominal = THETA0
        n_parameters = N

    return recommended_estimator(Model(), sample_period=DT)


@pytest.mark.parametrize("record", sorted(UNDERFLOWING))
@pytest.mark.parametrize("name", [*ESTIMATORS, "recommended"])
def test_an_underflowing_record_is_refused_not_returned_as_the_start(
        name: str, record: str) -> None:
    make = _recommended if name == "recommended" else ESTIMATORS[name]
    A, y = _scaled(UNDERFLOWING[record])
    outcome = run_guarded(_run, make, A, y)
    assert outcome.kind == "raised" and outcome.error_type is DataError, outcome.describe()
    assert re.search(r"the regressors A underflow: the largest entry, \S+, is below "
                     r"1.49e-154.*rescale the signals", outcome.message), outcome.message
    assert outcome.seconds <= TIME_LIMIT and outcome.peak_bytes <= MEMORY_LIMIT


def test_small_but_representable_data_is_still_estimated() -> None:
    A, y = _scaled(1e-150)  # |A|^2 about 1e-300: normal floats
    est = _recommended()
    theta = est.run(np.repeat(A, 200, axis=0), np.repeat(y, 200, axis=0), DT).theta[-1]
    assert np.allclose(theta, THETA, atol=1e-6), theta


# ------------------------------------------------------------------ loose types

@pytest.mark.parametrize("value", ["10", b"10", np.str_("10"), True, 1 + 0j])
def test_a_number_setting_given_as_text_or_a_flag_is_refused(value: Any) -> None:
    from hopfield_id.errors import SettingError
    from hopfield_id.estimators import recommended_estimator
    from hopfield_id.model.parameters import ParameterBox

    class Model:
        box = ParameterBox(lower=LOWER, upper=UPPER)
        theta_nominal = THETA0
        n_parameters = N

    with pytest.raises(SettingError, match=r"memory must be a (real number|time in seconds) "
                                           r"or None, got"):
        recommended_estimator(Model(), sample_period=DT, memory=value)
    with pytest.raises(SettingError, match=r"forgetting_factor must be a real number, got"):
        RecursiveLeastSquares(forgetting_factor=value, initial_covariance=100.0,
                              covariance_bound=None, theta0=THETA0)
    assert recommended_estimator(Model(), sample_period=DT, memory=10).memory == 10.0


@pytest.mark.parametrize("value", [True, np.bool_(False), np.array(True)])
def test_a_boolean_measurement_is_refused(value: Any) -> None:
    from hopfield_id.model.builtin import get_model
    from hopfield_id.simulation.online import OnlineEstimator

    model = get_model("manipulator")
    online = OnlineEstimator(model, Hopfield(beta=2.0, lower=model.box.lower,
                                             upper=model.box.upper,
                                             theta0=model.theta_nominal))
    sample = dict.fromkeys(online.required, 0.5)
    online.update(0.0, sample)
    with pytest.raises(DataError, match=r"'x': a boolean .*not a measurement"):
        online.update(1e-3, {**sample, "x": value})
    assert online.samples == 1  # unchanged


@pytest.mark.parametrize("dtype", [bool, "U3", complex])
def test_a_record_of_flags_or_text_is_refused(dtype: Any) -> None:
    A, y = _scaled(1.0)
    with pytest.raises(DataError, match=r"A must hold real numbers, got an array of dtype "):
        ESTIMATORS["rls"]().run(A.astype(dtype), y, DT)
