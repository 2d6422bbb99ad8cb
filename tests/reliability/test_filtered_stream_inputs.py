"""Hostile inputs to the derivative-free online path: ``OnlineEstimator(...,
signal_filter=StateVariableFilter(...))`` and its compiled filtered step.

A filter whose discretisation or start-up length is not a finite number is refused when
it is built (naming ``cutoff`` and ``sample_period``); a non-finite sample or a time step
of 0, < 0 or NaN is one ``DataError`` with the estimator and filter state unchanged; a
checkpoint edited with its checksum recomputed (NaN or mis-shaped filter state, a filter
state at count 0) or written for another filter is refused on load.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hopfield_id.data.derivatives import StateVariableFilter
from hopfield_id.errors import DataError, SettingError
from hopfield_id.estimators import Hopfield, recommended_estimator
from hopfield_id.model.builtin import get_model
from hopfield_id.simulation.online import OnlineEstimator, _checksum

MODEL = get_model("manipulator")
GOOD = {"x": 0.1, "xdot": 0.0, "u": 1.0}


def _filter(**edits: Any) -> StateVariableFilter:
    return StateVariableFilter(**{"order": 2, "cutoff": 50.0, "sample_period": 1e-3,
                                  **edits})


def _online(**settings: Any) -> OnlineEstimator:
    est = Hopfield(beta=2.0, lower=MODEL.box.lower, upper=MODEL.box.upper,
                   theta0=MODEL.theta_nominal)
    return OnlineEstimator(MODEL, est, signal_filter=_filter(), **settings)


def _stream(online: OnlineEstimator, n: int = 40) -> None:
    for k in range(n):
        t = 1e-3 * k
        online.update(t, {"x": np.sin(3 * t), "xdot": 3 * np.cos(3 * t), "u": np.cos(t)})


@pytest.mark.parametrize(("edits", "product"), [
    ({"sample_period": 5e-324}, "2.47e-322"),                # start-up length overflows
    ({"sample_period": 1e300}, "5e+301"),                    # the exponential is NaN
    ({"cutoff": 1e200, "order": 3}, "1e+197"),               # omega**2 of the scale
    ({"cutoff": 1e-300, "sample_period": 1e-300}, "0.0"),    # the product underflows
])
def test_a_filter_of_no_finite_discretisation_is_refused(edits: dict[str, Any],
                                                         product: str) -> None:
    with pytest.raises(SettingError) as info:
        _filter(**edits)
    message = str(info.value)
    assert message.startswith("cutoff and sample_period: ") and "\n" not in message
    assert f"(their product {product})" in message and "consistent units" in message


@pytest.mark.parametrize(("edits", "expected"), [({"order": 0}, "order must be an integer"),
                                                 ({"cutoff": float("nan")}, "cutoff must"),
                                                 ({"sample_period": 0.0}, "sample_period")])
def test_a_filter_setting_out_of_range_is_named(edits: dict[str, Any], expected: str
                                                ) -> None:
    with pytest.raises(SettingError, match=expected):
        _filter(**edits)


@pytest.mark.parametrize(("t", "sample", "expected"), [
    (0.05, {"x": np.nan, "xdot": 0.0, "u": 0.0}, "channel(s) 'x' at t = 0.05 not finite"),
    (0.05, {"x": 0.1, "xdot": 0.0, "u": np.inf}, "channel(s) 'u'"),
    (0.039, GOOD, "time must be strictly increasing"),       # a step of 0
    (0.01, GOOD, "time must be strictly increasing"),        # a step < 0
    (0.039 + 5e-324, GOOD, "time must be strictly increasing"),  # rounds to a step of 0
    (float("nan"), GOOD, "time t = nan is not finite"),
])
def test_a_bad_sample_is_one_error_and_changes_nothing(t: float, sample: dict[str, float],
                                                       expected: str) -> None:
    online = _online()
    _stream(online)
    before = (online.theta.copy(), online._now.filter_state.copy(), online.samples)
    with pytest.raises(DataError, match=None) as info:
        online.update(t, sample)
    assert expected in str(info.value) and "\n" not in str(info.value), str(info.value)
    np.testing.assert_array_equal(online.theta, before[0])
    np.testing.assert_array_equal(online._now.filter_state, before[1])
    assert online.samples == before[2]


def test_a_step_that_overflows_is_refused() -> None:
    online = _online()
    online.update(-1.7e308, GOOD)
    with pytest.raises(DataError, match="the step between them overflows to inf"):
        online.update(1.7e308, GOOD)


def _checkpoint(tmp_path: Path) -> Path:
    online = _online()
    _stream(online)
    path = tmp_path / "c.npz"
    online.save(path)
    return path


def _edit(path: Path, field: str, value: Any) -> None:
    with np.load(path) as data:
        arrays = {k: np.array(data[k]) for k in data.files}
    arrays.pop("checksum")
    arrays[field] = value(arrays[field]) if callable(value) else value
    arrays["checksum"] = np.array(_checksum(arrays))
    np.savez(path, **arrays)


def _load(path: Path, **edits: Any) -> OnlineEstimator:
    est = Hopfield(beta=2.0, lower=MODEL.box.lower, upper=MODEL.box.upper,
                   theta0=MODEL.theta_nominal)
    return OnlineEstimator.load(path, MODEL, est, signal_filter=_filter(**edits))


@pytest.mark.parametrize(("field", "value", "expected"), [
    ("filter_state", lambda v: v * np.nan, "field 'filter_state' holds a non-finite value"),
    ("filter_input", lambda v: v + np.inf, "field 'filter_input' holds a non-finite value"),
    ("filter_state", lambda v: v.astype(np.int64), "must be a 2-d float array"),
    ("filter_state", lambda v: np.ascontiguousarray(v.T), "this setup's filter state is"),
    ("filter_input", lambda v: v[:-1], "this setup's filter state is"),
    ("has_filter_state", np.array(1), "field 'has_filter_state' must be a boolean"),
    ("has_filter_state", np.array(False),
     "field 'has_filter_state' is not set after 40 samples of a filtered setup"),
    ("count", np.array(0, dtype=np.int64),
     "field 'count' is 0 but has_filter_state"),
    # A short last row was read past its end by the compiled regression under "hold".
    ("last_row", lambda v: v[:1], "field 'last_row' has shape (1,); this setup's signal "
                                  "row is (4,)"),
    ("last_row", lambda v: np.zeros(10**5), "field 'last_row' has shape (100000,)"),
    ("last_row", lambda v: v * 0 + 1e300,
     "field 'last_row' gives a filter input that is not finite or beyond 1.34e+154"),
    ("filter_input", lambda v: v * 0 + 1e200,
     "field 'filter_input' holds a value beyond 1.34e+154"),
])
def test_an_edited_checkpoint_is_refused(tmp_path: Path, field: str, value: Any,
                                         expected: str) -> None:
    path = _checkpoint(tmp_path)
    _edit(path, field, value)
    with pytest.raises(DataError) as info:
        _load(path)
    assert expected in str(info.value) and "\n" not in str(info.value), str(info.value)


@pytest.mark.parametrize(("A", "y"), [(np.ones((3, 3)), np.ones(3)),
                                      (np.ones((1, 3)), np.ones(2))])
def test_a_pending_sample_of_another_output_count_is_refused(tmp_path: Path, A: np.ndarray,
                                                             y: np.ndarray) -> None:
    # Three rows for a one-output model were integrated as if the model had three.
    online = _online()
    _stream(online, 250)  # past the warm-up: a sample is pending
    path = tmp_path / "c.npz"
    online.save(path)
    _edit(path, "pending_A", A)
    _edit(path, "pending_y", y)
    with pytest.raises(DataError) as info:
        _load(path)
    message = str(info.value)
    assert f"field 'pending_A' has shape {A.shape} (with pending_y {y.shape}); this " \
           "setup's samples are (1, 3) with (1,)" in message, message


@pytest.mark.parametrize("edits", [{"order": 3}, {"cutoff": 40.0},
                                   {"sample_period": 2e-3}])
def test_a_checkpoint_of_another_filter_is_refused(tmp_path: Path, edits: dict[str, Any]
                                                   ) -> None:
    path = _checkpoint(tmp_path)
    with pytest.raises(DataError, match="written for a different model, estimator "
                                        "hyperparameters, filter"):
        _load(path, **edits)


def test_a_checkpoint_resumes_bit_for_bit(tmp_path: Path) -> None:
    path = _checkpoint(tmp_path)
    online, resumed = _online(), _load(path)
    _stream(online)
    for o in (online, resumed):
        o.update(0.05, GOOD)
    np.testing.assert_array_equal(resumed.theta, online.theta)
    np.testing.assert_array_equal(resumed._now.filter_state, online._now.filter_state)


def test_a_checkpoint_is_not_written_through_a_planted_link(tmp_path: Path) -> None:
    target = tmp_path / "target.txt"
    target.write_text("keep")
    link = tmp_path / "link.npz"
    os.symlink(target, link)
    online = _online()
    _stream(online, 5)
    with pytest.raises(DataError, match="is a symbolic link"):
        online.save(link)
    assert target.read_text() == "keep"


def _signal(t: float) -> dict[str, float]:
    return {"x": np.sin(3 * t), "xdot": 3 * np.cos(3 * t), "u": np.cos(t)}


def _after(online: OnlineEstimator, start: int, stop: int) -> int:
    """Stream samples ``start`` to ``stop`` (1 ms apart); return how many were refused."""
    refused = 0
    for k in range(start, stop):
        try:
            online.update(1e-3 * k, _signal(1e-3 * k))
        except DataError:
            refused += 1
    return refused


@pytest.mark.parametrize("spike", [1e300, 1e160, 1.35e154, -1e200, np.finfo(float).max])
def test_one_huge_filter_input_is_one_refusal_not_thousands(spike: float) -> None:
    # The input u enters A[0, 2] unfiltered; a linear filter kept 1e300 in its state for
    # ln(1e300 / 1e154)/(omega T_s) = 6700 samples, each refused as it overflowed the
    # estimator's squares.
    reference, online = _online(), _online()
    _stream(reference, 200)
    _stream(online, 200)
    before = (online.theta.copy(), online._now.filter_state.copy(), online.samples)
    with pytest.raises(DataError) as info:
        online.update(0.2, {**_signal(0.2), "u": spike})
    message = str(info.value)
    assert message.startswith(f"sample at t = 0.2: the filter input A[0, 2] (an entry of "
                              f"the regressor) is {spike:.3g}, which exceeds 1.34e+154")
    assert "\n" not in message and "'skip' or 'hold' go on instead" in message
    np.testing.assert_array_equal(online.theta, before[0])
    np.testing.assert_array_equal(online._now.filter_state, before[1])
    assert online.samples == before[2]
    # The stream goes on as if the sample had not come.
    assert _after(online, 201, 1500) == 0
    assert _after(reference, 201, 1500) == 0
    np.testing.assert_array_equal(online.theta, reference.theta)


def test_a_huge_filter_input_follows_the_bad_sample_policy() -> None:
    runs = {}
    for policy in ("skip", "hold"):
        online = _online(bad_samples=policy)
        _stream(online, 200)
        online.update(0.2, {**_signal(0.2), "u": 1e300})  # no error
        assert _after(online, 201, 1200) == 0
        runs[policy] = online.theta
    skipped, held = _online(), _online()
    _stream(skipped, 200)
    _stream(held, 200)
    held.update(0.2, _signal(0.199))  # the previous row in its place
    _after(skipped, 201, 1200)
    _after(held, 201, 1200)
    np.testing.assert_array_equal(runs["skip"], skipped.theta)
    np.testing.assert_array_equal(runs["hold"], held.theta)


def test_a_large_filter_input_within_the_range_is_data() -> None:
    # Below sqrt(float max) a value is taken: an outlier is data, and the bounded
    # network saturates on it as the least-squares solution of the record would.
    online = _online()
    _stream(online, 200)
    online.update(0.2, {**_signal(0.2), "u": 1.3e154})
    assert _after(online, 201, 400) == 0
    assert np.all(np.isfinite(online.theta))


@pytest.mark.parametrize("policy", ["raise", "skip"])
def test_a_run_of_refused_samples_costs_no_discretisation(
        policy: str, monkeypatch: pytest.MonkeyPatch) -> None:
    # Each refused sample widens the gap to the next time stamp, so every one of them is
    # a step of another length; discretising the filter for it (a matrix exponential,
    # 0.1 to 15 ms on a loaded machine) before refusing it made a burst of 2000 bad
    # samples cost 1.6 to 30 s.
    from hopfield_id.data import _filtered_step

    calls: list[float] = []
    real = _filtered_step._discretise

    def counted(order: int, omega: float, h: float) -> tuple[np.ndarray, np.ndarray]:
        calls.append(h)
        return real(order, omega, h)

    monkeypatch.setattr(_filtered_step, "_discretise", counted)
    online, reference = _online(bad_samples=policy), _online(bad_samples=policy)
    _stream(online, 200)
    _stream(reference, 200)
    for k in range(200, 2200):
        t = 1e-3 * k
        try:
            online.update(t, {**_signal(t), "u": 1e300})
        except DataError:
            pass
    assert calls == []
    online.update(2.2, _signal(2.2))      # the gap since the last taken sample, once
    reference.update(2.2, _signal(2.2))
    assert calls == [pytest.approx(2.2 - 0.199), pytest.approx(2.2 - 0.199)]
    np.testing.assert_array_equal(online.theta, reference.theta)
    np.testing.assert_array_equal(online._now.filter_state, reference._now.filter_state)


@pytest.mark.parametrize(("signal_filter", "at"), [(None, 303), (_filter(cutoff=1000.0), 300)])
def test_an_outlier_within_the_range_does_not_stop_the_recommended_estimator(
        signal_filter: StateVariableFilter | None, at: int) -> None:
    # A regression sample of 1e149 entered the change test's window scores; the next
    # evaluation squared one of them in b' (L D L')^-1 b to inf, the step was refused
    # with the state unchanged, so the same evaluation failed again at every later
    # sample (1695 of 1697 refused). The outlier is data: the stream goes on.
    def signal(t: float) -> dict[str, float]:
        return {**_signal(t), "xddot": -9.0 * np.sin(3 * t)}

    online = OnlineEstimator(MODEL, recommended_estimator(MODEL, sample_period=1e-3),
                             signal_filter=signal_filter)
    for k in range(at):
        online.update(1e-3 * k, signal(1e-3 * k))
    online.update(1e-3 * at, {**signal(1e-3 * at), "u": 1e150})
    refused = 0
    for k in range(at + 1, at + 600):
        try:
            online.update(1e-3 * k, signal(1e-3 * k))
        except DataError:
            refused += 1
    assert refused == 0
    assert np.all(np.isfinite(online.theta))
    assert np.all((MODEL.box.lower <= online.theta) & (online.theta <= MODEL.box.upper))


@pytest.mark.parametrize(("sample", "expected"), [
    ({"x": 0.1, "xdot": 0.0, "u": np.float64(np.inf)}, "channel(s) 'u'"),
    ({"x": 0.1, "xdot": np.float64(-np.inf), "u": np.float64(np.inf)}, "channel(s) 'xdot', 'u'"),
    ({"x": np.float64(1e308), "xdot": np.float64(1e308), "u": 0.0},
     "the filter input 'xdot' (a regressed state) is 1e+308"),
    (np.array([0.1, 1e200, 1e200]), "the filter input 'xdot' (a regressed state) is 1e+200"),
])
def test_a_bad_numpy_sample_is_a_data_error_under_warnings_as_errors(
        sample: Any, expected: str) -> None:
    # A sum or dot product of such values warns (overflow, inf - inf); `python -W error`
    # made that warning, not a DataError, come out of update.
    online = _online()
    _stream(online, 40)
    before = (online.theta.copy(), online._now.filter_state.copy(), online.samples)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(DataError) as info:
            online.update(0.04, sample)
    assert expected in str(info.value), str(info.value)
    np.testing.assert_array_equal(online.theta, before[0])
    np.testing.assert_array_equal(online._now.filter_state, before[1])
    assert online.samples == before[2]


def test_a_bad_first_sample_does_not_offer_hold() -> None:
    # Nothing is held before the first good sample: the hint names only "skip".
    for sample in ({**GOOD, "u": 1e300}, {**GOOD, "u": float("nan")}):
        online = _online()
        with pytest.raises(DataError) as info:
            online.update(0.0, sample)
        message = str(info.value)
        assert "bad_samples='skip' goes on instead" in message and "\n" not in message
        assert "'hold' has nothing to hold at the first sample" in message
        assert online.samples == 0
