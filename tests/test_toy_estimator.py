"""An estimator added in one place: its kernel, its class and its registry entry, here.

The toy is the gradient law integrated by explicit Euler steps,
:math:`\\hat\\theta \\leftarrow \\hat\\theta + h\\,g\\,A^\\top(y - A\\hat\\theta)`. Nothing
else in the package names it: once its entry is in the registry (for the length of each
test), the library's ``build_from`` and ``run``, the ``estimate`` command, ``compare``,
sweeps, :class:`~hopfield_id.estimators.Stream` and
:class:`~hopfield_id.simulation.OnlineEstimator` all run it, through the engine's
entry points compiled for its kernel. Each result is checked against a NumPy
implementation of the same law or against the library's own replay, bit for bit.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numba
import numpy as np
import pandas as pd
import pytest

from hopfield_id.errors import SettingError
from hopfield_id.estimators import AbstractEstimator
from hopfield_id.estimators._engine import KERNELS, Kernel, code_of, is_cached
from hopfield_id.estimators._refusals import NONFINITE, OK
from hopfield_id.estimators.base import parameter_vector, positive_float, setting
from hopfield_id.estimators.registry import ESTIMATORS, EstimatorEntry, Problem, get_entry

# -- the toy estimator: kernel, class, entry ------------------------------------------------


@numba.njit
def euler_step(hp: np.ndarray, z: np.ndarray, A: np.ndarray, y: np.ndarray,
               h: float) -> int:
    """``z += h g A^T (y - A z)``; a non-finite sample is refused, ``z`` unchanged."""
    m, n = A.shape
    e = np.empty(m)
    for i in range(m):
        acc = y[i]
        for j in range(n):
            acc -= A[i, j] * z[j]
        if not math.isfinite(acc):
            return NONFINITE
        e[i] = acc
    for j in range(n):
        g = 0.0
        for i in range(m):
            g += A[i, j] * e[i]
        z[j] += h * hp[0] * g
    return OK


@numba.njit
def euler_readout(hp: np.ndarray, z: np.ndarray, theta: np.ndarray) -> None:
    for j in range(theta.shape[0]):
        theta[j] = z[j]


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class EulerGradient(AbstractEstimator):
    """The gradient law by explicit Euler steps (stable for ``h g |a|^2 < 2``)."""

    name: ClassVar[str] = "toy_euler_gradient"
    kernel: ClassVar[Kernel] = Kernel("toy_euler_gradient", euler_step, euler_readout)

    rate: float = setting(doc="gradient gain g", unit="1/s")
    theta0: Any = setting(doc="default initial estimate")

    def _validate(self) -> int:
        theta0 = np.asarray(self.theta0, dtype=float).reshape(-1)
        self._set("rate", positive_float(self.rate, "rate"))
        self._set("theta0", parameter_vector(theta0, theta0.size, "theta0"))
        return theta0.size

    def _pack(self) -> np.ndarray:
        return np.array([self.rate])

    def init(self, theta0: Any = None) -> np.ndarray:
        return parameter_vector(self.theta0 if theta0 is None else theta0, self.n, "theta0")


ENTRY = EstimatorEntry("toy_euler_gradient", EulerGradient, "rate", 10.0, (3.0, 10.0), "1/s",
                       "gradient law, explicit Euler steps (a test estimator)")


@pytest.fixture
def registered(monkeypatch: pytest.MonkeyPatch) -> EstimatorEntry:
    """The toy's entry in the registry for the length of one test."""
    monkeypatch.setitem(ESTIMATORS._entries, ENTRY.name, ENTRY)
    return ENTRY


def numpy_euler(A: np.ndarray, y: np.ndarray, h: float, g: float,
                theta0: np.ndarray) -> np.ndarray:
    """The estimates before each sample, by the same law in NumPy."""
    theta = theta0.astype(float).copy()
    out = np.empty((A.shape[0], theta.size))
    for k in range(A.shape[0]):
        out[k] = theta
        theta = theta + h * g * (A[k].T @ (y[k] - A[k] @ theta))
    return out


# -- the checks -------------------------------------------------------------------------------


def test_the_toy_kernel_gets_a_code_of_its_own_outside_the_cached_table():
    kind = EulerGradient.kind
    assert kind == code_of(EulerGradient.kernel) and kind >= len(KERNELS)
    assert not is_cached(kind)
    assert all(is_cached(code_of(k)) for k in KERNELS)


def test_library_build_and_run_match_numpy(registered: EstimatorEntry):
    rng = np.random.default_rng(0)
    A, y = rng.normal(size=(300, 2, 3)), rng.normal(size=(300, 2))
    problem = Problem(model=None, lower=-np.ones(3), upper=np.ones(3), theta0=np.zeros(3),
                      sample_period=1e-2)
    est = get_entry("toy_euler_gradient").build_from(problem, {"rate": 5.0})
    run = est.run(A, y, 1e-2)
    np.testing.assert_allclose(run.theta, numpy_euler(A, y, 1e-2, 5.0, np.zeros(3)),
                               rtol=1e-12, atol=1e-12)
    with pytest.raises(SettingError, match="needs rate"):
        get_entry("toy_euler_gradient").build_from(problem, {})


def test_stream_and_online_estimator_equal_the_replay(registered: EstimatorEntry):
    from hopfield_id.model import get_model
    from hopfield_id.simulation import OnlineEstimator

    model = get_model("manipulator")
    est = EulerGradient(rate=20.0, theta0=model.theta_nominal)
    rng = np.random.default_rng(1)
    rows = rng.normal(size=(400, len(model.signals)))
    samples = model.linear_regression().samples(rows)
    ts = 1e-3
    run = est.run(samples.A, samples.y, ts)

    stream = est.stream()
    for k in range(rows.shape[0]):
        stream.update(samples.A[k, 0], float(samples.y[k, 0]), ts)
    np.testing.assert_array_equal(stream.state, run.final_state)

    online = OnlineEstimator(model, est, sample_period=ts)
    got = np.array([online.update(k * ts, dict(zip(model.signals, map(float, rows[k]),
                                                    strict=True)))
                    for k in range(rows.shape[0])])
    np.testing.assert_array_equal(got, run.theta)


def test_compare_runs_the_toy_next_to_a_package_estimator(registered: EstimatorEntry):
    from hopfield_id.studies.comparison import compare
    from hopfield_id.studies.scenarios import get_scenario

    result = compare(get_scenario("manipulator", quick=True), ["toy_euler_gradient", "gradient"],
                     timing_repeats=1)
    table = pd.DataFrame(result.metrics)
    assert list(table["estimator"]) == ["toy_euler_gradient", "gradient"]
    assert np.isfinite(table["iae_prediction"]).all()


def test_sweep_runs_the_toy(registered: EstimatorEntry, tmp_path: Path):
    from hopfield_id.studies.sweep import design_from_dict, run_sweep

    design = design_from_dict({
        "name": "toy",
        "scenario": {"builtin": "manipulator", "quick": True, "t_end": 2.0},
        "estimators": {"toy_euler_gradient": {"grid": {"rate": [3.0, 30.0]}}},
        "design": {"seeds": 2, "snr_db": [math.inf]},
    })
    table = run_sweep(design, tmp_path / "out", progress=False).table
    assert list(table["status"]) == ["ok"] * 4
    assert set(table["method"]) == {"toy_euler_gradient"}
    assert table["param_error"].notna().all()


def test_estimate_command_runs_the_toy(registered: EstimatorEntry, tmp_path: Path):
    from hopfield_id.cli import estimate

    ts, N = 1e-3, 4000
    t = np.arange(N) * ts
    x = np.sin(3 * t) + 0.5 * np.sin(7.3 * t + 1)
    xd = 3 * np.cos(3 * t) + 3.65 * np.cos(7.3 * t + 1)
    xdd = -9 * np.sin(3 * t) - 26.645 * np.sin(7.3 * t + 1)
    u = (xdd + 9.0 * np.sin(x) + 0.5 * xd) / 1.3
    data = tmp_path / "rec.csv"
    pd.DataFrame({"t": t, "x": x, "xdot": xd, "u": u, "xddot": xdd}).to_csv(data, index=False)
    parser = argparse.ArgumentParser()
    estimate.add_parser(parser.add_subparsers(dest="command"))
    out = tmp_path / "out"
    args = parser.parse_args(["estimate", "manipulator", str(data), "--method",
                              "toy_euler_gradient", "--rate", "2", "--out", str(out)])
    assert estimate.run(args) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["method"] == "toy_euler_gradient" and summary["samples"] == N
    table = pd.read_csv(out / "estimates.csv")
    assert np.isfinite(table[["theta1", "theta2", "theta3"]].to_numpy()).all()


def test_state_view_names_the_estimate_and_the_covariance():
    from hopfield_id.estimators import Hopfield, RecursiveLeastSquares

    rng = np.random.default_rng(2)
    A, y = rng.normal(size=(50, 1, 2)), rng.normal(size=(50, 1))
    rls = RecursiveLeastSquares(forgetting_factor=0.99, initial_covariance=10.0,
                                covariance_bound=None, theta0=[0.5, -0.5])
    final = rls.run(A, y, 1e-2).final_state
    view = rls.state_view(final)
    np.testing.assert_array_equal(view.theta, final[:2])
    np.testing.assert_array_equal(view.covariance, final[2:6].reshape(2, 2))
    hop = Hopfield(beta=1.0, lower=[-1.0, -1.0], upper=[1.0, 1.0], theta0=[0.0, 0.0])
    state = hop.run(A, y, 1e-2).final_state
    assert hop.state_view(state).covariance is None
    np.testing.assert_array_equal(hop.state_view(state).theta, hop.theta(state))
