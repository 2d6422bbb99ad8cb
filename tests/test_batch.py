"""The public batch API: every trajectory equals its single run, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from hopfield_id.batch import BatchRun, run_batch
from hopfield_id.errors import DataError, SettingError
from hopfield_id.estimators import Gradient, Hopfield

LOWER, UPPER, THETA0 = [-14.0, -3.0, 0.0], [-5.0, 1.0, 2.0], [-9.81, -1.0, 1.0]


def _record(rng: np.random.Generator, *shape: int) -> tuple[np.ndarray, np.ndarray]:
    A = rng.normal(size=(*shape, 1, 3))
    y = A[..., 0, :] @ np.array([-8.0, -0.5, 1.2]) + 0.05 * rng.normal(size=shape)
    return A, y[..., None]


def _hopfield(beta: float = 1.0) -> Hopfield:
    return Hopfield(beta=beta, lower=LOWER, upper=UPPER, theta0=THETA0)


@pytest.mark.parametrize("threads", [1, 2])
def test_noise_realisations_equal_single_runs(threads: int):
    rng = np.random.default_rng(0)
    A, y = _record(rng, 7, 200)
    est = _hopfield()
    batch = run_batch(est, A, y, 1e-3, threads=threads)
    assert isinstance(batch, BatchRun) and batch.success and len(batch) == 7
    for b in range(7):
        single = est.run(A[b], y[b], 1e-3)
        np.testing.assert_array_equal(batch[b].theta, single.theta)
        np.testing.assert_array_equal(batch[b].prediction_error, single.prediction_error)
        np.testing.assert_array_equal(batch[b].final_state, single.final_state)


def test_gain_sweep_on_a_shared_record_and_initial_conditions():
    rng = np.random.default_rng(1)
    A, y = _record(rng, 300)
    ests = [Gradient(gain=k, theta0=THETA0) for k in (1.0, 10.0, 100.0)]
    starts = np.array([[-9.0, -1.0, 1.0], [-7.0, 0.0, 0.5], [-12.0, -2.0, 1.5]])
    batch = run_batch(ests, A, y, 1e-2, states=starts)
    for b, est in enumerate(ests):
        single = est.run(A, y, 1e-2, state=starts[b])
        np.testing.assert_array_equal(batch.theta[b], single.theta)
        np.testing.assert_array_equal(batch.final_state[b], single.final_state)


def test_one_estimator_one_record_needs_a_size():
    rng = np.random.default_rng(2)
    A, y = _record(rng, 50)
    batch = run_batch(_hopfield(), A[:, 0, :], y[:, 0], 1e-3, size=4)
    assert batch.theta.shape == (4, 50, 3)
    np.testing.assert_array_equal(batch.theta[0], batch.theta[3])


def test_failure_is_reported_per_trajectory():
    rng = np.random.default_rng(3)
    A, y = _record(rng, 2, 20)
    est = _hopfield()
    states = np.stack([est.init(), np.array([np.inf, 0.0, 0.0])])
    batch = run_batch(est, A, y, 1e-3, states=states)
    assert not batch.success
    assert batch.failed_at.tolist() == [-1, 0]
    assert "trajectory 1 at sample 0" in batch.message
    batch[0]
    with pytest.raises(DataError, match="trajectory 1"):
        batch[1]


def test_inputs_are_checked():
    rng = np.random.default_rng(4)
    A, y = _record(rng, 3, 10)
    est = _hopfield()
    with pytest.raises(SettingError, match="same type"):
        run_batch([est, Gradient(gain=1.0, theta0=THETA0)], A[:2], y[:2], 1e-3)
    with pytest.raises(SettingError, match="inconsistent batch sizes"):
        run_batch([est, est], A, y, 1e-3)
    with pytest.raises(DataError, match="shapes"):
        run_batch(est, A, y[..., 0, None, None], 1e-3)
    bad = A.copy()
    bad[1, 2, 0, 0] = np.nan
    with pytest.raises(DataError, match="non-finite"):
        run_batch(est, bad, y, 1e-3)
    with pytest.raises(SettingError, match="threads"):
        run_batch(est, A, y, 1e-3, threads=0)
