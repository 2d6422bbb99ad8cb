"""The in-place streaming path (:class:`hopfield_id.estimators._stream.Stream`).

For every estimator of the estimator table: a stream fed a record sample by sample holds,
after each sample, the state ``run`` holds, bit for bit (one output on the fast path, two
outputs and off-path inputs through the converting path), and it refuses what ``update``
refuses, leaving its state unchanged.
"""

from __future__ import annotations

import numpy as np
import pytest

from conftest import pe_regression
from hopfield_id.errors import DataError, SettingError
from hopfield_id.estimators import Hopfield
from hopfield_id.estimators._stream import Stream
from test_estimator_table import IDS, TABLE, THETA_TRUE, Row

DT = 1e-3


@pytest.mark.parametrize("row", TABLE, ids=IDS)
def test_stream_equals_run_bit_for_bit(row: Row):
    A, y = pe_regression(np.random.default_rng(0), 3000, THETA_TRUE)
    y = y + 0.01 * np.random.default_rng(1).normal(size=y.shape)
    est = row.build()
    run = est.run(A, y, DT)
    stream = Stream(est)
    for k in range(A.shape[0]):
        np.testing.assert_array_equal(stream.theta, run.theta[k])
        stream.update(A[k, 0], float(y[k, 0]), DT)
    np.testing.assert_array_equal(stream.state, run.final_state)
    # ... and continues where run stops, from a state given to it.
    more = est.run(A[:200], y[:200], DT, state=run.final_state)
    again = Stream(est, state=run.final_state)
    for k in range(200):
        again.update(A[k, 0], y[k, 0], DT)  # np.float64 output: still the fast path
    np.testing.assert_array_equal(again.state, more.final_state)


@pytest.mark.parametrize("row", TABLE, ids=IDS)
def test_two_outputs_and_converted_inputs_equal_run(row: Row):
    A, y = pe_regression(np.random.default_rng(2), 500, THETA_TRUE, m=2)
    est = row.build_for(2)
    run = est.run(A, y, DT)
    stream = Stream(est)
    for k in range(A.shape[0]):
        stream.update(A[k].tolist(), y[k].tolist(), np.float64(DT))
    np.testing.assert_array_equal(stream.state, run.final_state)
    est = row.build_for(1)
    one = est.run(A[:, :1], y[:, :1], DT)
    stream = Stream(est)
    for k in range(A.shape[0]):
        stream.update(A[k, :1], [y[k, 0]], DT)  # a (1, n) row: the converting path
    np.testing.assert_array_equal(stream.state, one.final_state)


def test_status_codes_agree_with_the_kernels():
    from hopfield_id.estimators import _kernels, _refusals

    assert (_refusals.OK, _refusals.NONFINITE, _refusals.WRONG_OUTPUTS) == (
        _kernels.OK, _kernels.NONFINITE, _kernels.WRONG_OUTPUTS)


def _hopfield() -> Hopfield:
    return Hopfield(beta=0.5, lower=[-3.0] * 3, upper=[3.0] * 3, theta0=[0.0] * 3)


def test_refused_samples_leave_the_state_unchanged():
    stream = Stream(_hopfield())
    stream.update(np.array([1.0, 2.0, 3.0]), 0.5, DT)
    before = stream.state
    for a, y in ((np.array([np.nan, 0.0, 0.0]), 1.0), (np.array([1.0, 0.0, 0.0]), np.inf),
                 (np.array([[1.0, 0.0, 0.0], [0.0, np.inf, 0.0]]), [1.0, 2.0])):
        with pytest.raises(DataError, match="left unchanged"):
            stream.update(a, y, DT)
        np.testing.assert_array_equal(stream.state, before)


def test_a_state_that_becomes_non_finite_is_not_kept():
    # A finite sample that overflows the covariance update of RLS: update refuses the
    # step, and the stream keeps its state (the step ran on a scratch copy).
    est = next(row for row in TABLE if row.name == "rls").build()
    huge = np.full(3, 1e308)
    with pytest.raises(DataError):
        est.update(est.init(), huge, 1e308, DT)
    stream = Stream(est)
    before = stream.state
    with pytest.raises(DataError, match="left unchanged"):
        stream.update(huge, 1e308, DT)
    np.testing.assert_array_equal(stream.state, before)


@pytest.mark.parametrize("dt", [0.0, -1e-3, np.nan, np.inf])
def test_bad_hold_times_are_refused(dt: float):
    with pytest.raises(SettingError, match="dt"):
        Stream(_hopfield()).update(np.ones(3), 0.0, dt)


def test_bad_shapes_and_states_are_refused():
    est = _hopfield()
    with pytest.raises(DataError, match="shape"):
        Stream(est).update(np.ones(4), 0.0, DT)
    with pytest.raises(DataError, match="shape"):
        Stream(est).update(np.ones((2, 3)), [0.0], DT)
    with pytest.raises(DataError, match="state"):
        Stream(est, state=np.zeros(5))


@pytest.mark.parametrize("row", TABLE, ids=IDS)
def test_update_theta_equals_update_then_theta(row: Row):
    # The fused step + readout (OnlineEstimator's per-sample call) is update then theta,
    # bit for bit, and returns a new array each time (the buffer is not handed out).
    A, y = pe_regression(np.random.default_rng(2), 300, THETA_TRUE)
    est = row.build()
    fused, plain = Stream(est), Stream(est)
    previous = None
    for k in range(A.shape[0]):
        got = fused.update_theta(A[k, 0], float(y[k, 0]), DT)
        plain.update(A[k, 0], float(y[k, 0]), DT)
        np.testing.assert_array_equal(got, plain.theta)
        if previous is not None:
            assert got is not previous and not np.shares_memory(got, previous)
        previous = got
    np.testing.assert_array_equal(fused.state, plain.state)
    # Off the fast path (a list row): converted as update converts it.
    np.testing.assert_array_equal(fused.update_theta(list(A[0, 0]), float(y[0, 0]), DT),
                                  (plain.update(list(A[0, 0]), float(y[0, 0]), DT),
                                   plain.theta)[1])
