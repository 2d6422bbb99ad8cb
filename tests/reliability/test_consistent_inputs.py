"""Hostile settings and records for the physically consistent estimator.

Each case gives a one-line ``SettingError`` or ``DataError`` naming the argument, or the
correct estimate, in a forked child bounded to :data:`~._guard.TIME_LIMIT` seconds and
:data:`~._guard.MEMORY_LIMIT` bytes. The compiled step is warmed up in the parent first,
so the bound measures the case, not the compilation.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from hopfield_id.errors import DataError, SettingError
from hopfield_id.estimators.consistent import PhysicallyConsistentLS

from ._guard import MEMORY_LIMIT, TIME_LIMIT, run_guarded

#: A unit-mass cube about its centre (Pinocchio's order), the prior.
BODY = np.array([1.0, 0, 0, 0, 1 / 6, 0, 1 / 6, 0, 0, 1 / 6])
#: Another realisable body, the truth of the records.
TRUE = np.array([2.0, 0.1, 0, 0, 0.5, 0, 0.5, 0, 0, 0.5])
A = np.random.default_rng(0).normal(size=(60, 3, 10))
Y = A @ TRUE


def _estimator(**settings: Any) -> PhysicallyConsistentLS:
    base = {"bodies": np.arange(10)[None], "prior": BODY, "prior_weight": 1e-6}
    return PhysicallyConsistentLS(**{**base, **settings})


@pytest.fixture(scope="module", autouse=True)
def _compiled() -> None:
    est = _estimator()
    est.run(A[:12], Y[:12], 1e-3)
    est.update(est.init(), A[0], Y[0], 1e-3)


def _build(settings: dict[str, Any]) -> int:
    return _estimator(**settings).n


def _run(settings: dict[str, Any], scale: float, dt: Any, state: Any) -> Any:
    est = _estimator(**settings)
    return est.theta(est.run(A * scale, Y * scale, dt, state=state).final_state)


def _update(state: Any, dt: Any) -> Any:
    est = _estimator(memory=1.0)
    return est.update(state if state is not None else est.init(), A[0], Y[0], dt)


SIZE = _estimator().state_size
READ_ONLY = np.zeros(SIZE)
READ_ONLY.flags.writeable = False

#: id -> (function, arguments, error class, regex of the message)
REFUSED: dict[str, tuple[Callable[..., Any], tuple[Any, ...], type, str]] = {
    "prior of text": (_build, ({"prior": ["a"] * 10},), SettingError, r"prior must hold real"),
    "complex prior": (_build, ({"prior": BODY + 1j},), SettingError, r"prior must hold real"),
    "fractional body indices": (_build, ({"bodies": np.arange(10)[None] + 0.5},),
                                SettingError, r"bodies must be integer indices"),
    "boolean body indices": (_build, ({"bodies": np.ones((1, 10), bool)},), SettingError,
                             r"bodies must be integer indices"),
    "solve_every beyond int64": (_build, ({"solve_every": 10**30},), SettingError,
                                 r"solve_every must be a positive integer below 2\*\*62"),
    "NaN sample period with memory": (_run, ({"memory": 1.0}, 1.0, np.nan, None), SettingError,
                                      r"dt \(the sample period\) must be finite and > 0"),
    "negative sample period": (_run, ({"memory": 1.0}, 1.0, -1.0, None), SettingError,
                               r"dt \(the sample period\) must be finite and > 0"),
    "sample periods of the wrong length": (_run, ({}, 1.0, np.ones(7), None), DataError,
                                           r"dt must be a scalar or have shape \(60,\)"),
    "sample period as text": (_run, ({}, 1.0, "0.001", None), DataError, r"dt must hold real"),
    "overflowing record": (_run, ({}, 1e300, 1e-3, None), DataError,
                           r"overflowed at sample 0.*rescale the signals"),
    "state of the wrong size": (_run, ({}, 1.0, 1e-3, np.zeros(5)), DataError,
                                r"state must have \d+ entries, as made by init\(\)"),
    "NaN state": (_run, ({}, 1.0, 1e-3, np.full(SIZE, np.nan)), DataError,
                  r"state holds non-finite information"),
    "infeasible state": (_run, ({}, 1.0, 1e-3, np.zeros(SIZE)), SettingError,
                         r"the estimate in state must be feasible"),
    "update: NaN sample period": (_update, (None, np.nan), SettingError,
                                  r"dt \(the sample period\) must be finite"),
    "update: read-only state": (_update, (READ_ONLY, 1e-3), DataError,
                                r"state must be a writeable 1-D float64 array"),
    "update: state of the wrong size": (_update, (np.zeros(4), 1e-3), DataError,
                                        r"state must be a writeable 1-D float64 array"),
}


@pytest.mark.parametrize("case", list(REFUSED))
def test_a_hostile_setting_or_record_is_refused_in_one_line(case: str) -> None:
    fn, args, error, pattern = REFUSED[case]
    outcome = run_guarded(fn, *args)
    assert outcome.kind == "raised", outcome.describe()
    assert outcome.error_type is not None and issubclass(outcome.error_type, error), (
        outcome.describe())
    assert re.search(pattern, outcome.message), outcome.message
    assert "\n" not in outcome.message
    assert outcome.seconds <= TIME_LIMIT and outcome.peak_bytes <= MEMORY_LIMIT


@pytest.mark.parametrize("scale", [1e-100, 1e100, 1e152])
def test_a_record_at_the_edge_of_the_float_range_gives_the_unscaled_estimate(
        scale: float) -> None:
    """Up to the scale where |A|^2 still fits in a float, the record scaled by s with the
    prior weight scaled by s^2 (the same objective times s^2) gives the same estimate."""
    outcome = run_guarded(_run, {"prior_weight": 1e-6 * scale**2}, scale, 1e-3, None)
    assert outcome.kind == "returned", outcome.describe()
    np.testing.assert_allclose(outcome.value, _run({}, 1.0, 1e-3, None), rtol=1e-9,
                               atol=1e-12)
    assert outcome.seconds <= TIME_LIMIT


def test_for_robot_refuses_what_is_not_a_robot_model() -> None:
    with pytest.raises(SettingError, match=r"model must be a RobotModel .*got str"):
        PhysicallyConsistentLS.for_robot("panda", prior_weight=1.0)
