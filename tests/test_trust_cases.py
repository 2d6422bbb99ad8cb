"""Small cases of the trust suite (``benchmarks/trust.py``) that the default estimator must pass.

Each case runs the recommended estimator through the public API on a record of at most
50 s at 1 ms. A case the estimator still fails is marked ``xfail(strict=False)`` with
the failure as measured.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import sympy as sp
from scipy.optimize import lsq_linear

from hopfield_id import (
    GrayBoxModel,
    Multisine,
    Parameter,
    ParameterRamp,
    PiecewiseConstant,
    cosimulate,
    recommended_estimator,
)

H = 1e-3
FORCE = Multisine(frequencies=(0.2, 0.5, 1.1, 2.3), amplitudes=2.0)
CURRENT = Multisine(frequencies=(0.2, 0.5, 1.1, 2.3), amplitudes=8.0)


def msd_model() -> GrayBoxModel:
    """The README's mass-spring-damper, q'' = -k q - c q' + b F."""
    q, qdot, F, k, c, b = sp.symbols("q qdot F k c b")
    return GrayBoxModel(
        name="msd", states=["q", "qdot"], inputs=["F"],
        parameters=[Parameter("k", nominal=4.0, lower=1.0, upper=10.0),
                    Parameter("c", nominal=0.5, lower=0.0, upper=2.0),
                    Parameter("b", nominal=1.0, lower=0.2, upper=3.0)],
        equations={"q": qdot, "qdot": -k * q - c * qdot + b * F})


def motor_model() -> GrayBoxModel:
    """The tutorial's DC motor, w' = Kt_J i - b_J w - Fc_J sign(w)."""
    w, i, kt, b, fc = sp.symbols("w i Kt_J b_J Fc_J")
    return GrayBoxModel(
        name="dc_motor", states=["w"], inputs=["i"],
        parameters=[Parameter("Kt_J", nominal=4.0, lower=1.0, upper=10.0),
                    Parameter("b_J", nominal=1.0, lower=0.0, upper=5.0),
                    Parameter("Fc_J", nominal=5.0, lower=0.0, upper=20.0)],
        equations={"w": kt * i - b * w - fc * sp.sign(w)})


def run(model: GrayBoxModel, theta, t_end: float, inputs: dict, **measure):
    """The recommended estimator co-simulated with ``model``: (estimator, run, result)."""
    est = recommended_estimator(model, sample_period=H)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a truth outside the box warns, on purpose
        result = cosimulate(model, {"recommended": est}, theta=theta, inputs=inputs,
                            x0=[0.0] * len(model.states), t_end=t_end, sample_period=H,
                            **measure)
    return est, result.estimates["recommended"], result


def box_error(model: GrayBoxModel, theta: np.ndarray, truth) -> float:
    """Largest error over parameters in fractions of the box width."""
    width = model.box.upper - model.box.lower
    return float(np.max(np.abs(np.asarray(theta) - np.asarray(truth)) / width))


@pytest.mark.parametrize("frequencies", [(0.2, 0.5, 1.1), (0.2, 0.5, 1.1, 2.3),
                                         (0.2, 0.5, 1.1, 2.3, 3.1, 4.7)])
def test_readme_quick_start_change_is_tracked(frequencies: tuple[float, ...]) -> None:
    """README quick start, noise free, with 3, 4 and 6 tones: theta (5, 0.8, 1.5) ->
    (5, 0.8, 0.9) at 20 s, found once, and the estimate on the new value."""
    truth = PiecewiseConstant(times=(20.0,), values=((5.0, 0.8, 1.5), (5.0, 0.8, 0.9)))
    est, r, _ = run(msd_model(), truth, 40.0,
                    {"F": Multisine(frequencies=frequencies, amplitudes=2.0)})
    np.testing.assert_allclose(r.theta[-1], [5.0, 0.8, 0.9], atol=1e-3)
    assert est.restarts(r.final_state) == 1


def test_dc_motor_coulomb_30dB_output_noise_no_restart() -> None:
    """DC motor with Coulomb friction, constant parameters, 30 dB white noise on the
    regression output w' only (the regressors i, -w, -sign(w) exact): no restart, final
    estimate within 2 % of the box."""
    model = motor_model()
    truth = (5.0, 2.0, 10.0)
    est, r, _ = run(model, PiecewiseConstant(times=(), values=(truth,)), 30.0,
                    {"i": CURRENT}, snr_db=30.0, noisy_signals=["wdot"], seed=1,
                    solver="rk4")
    assert est.restarts(r.final_state) == 0
    assert box_error(model, r.theta[-1], truth) <= 0.02


def test_dc_motor_coulomb_30dB_measured_speed_no_restart() -> None:
    """The same motor measured as by :func:`hopfield_id.measure` (30 dB on w and w'):
    still no restart on constant parameters."""
    model = motor_model()
    truth = (5.0, 2.0, 10.0)
    est, r, _ = run(model, PiecewiseConstant(times=(), values=(truth,)), 30.0,
                    {"i": CURRENT}, snr_db=30.0, seed=1, solver="rk4")
    assert est.restarts(r.final_state) == 0


@pytest.mark.parametrize("snr_db", [None, 30.0])
def test_box_excluding_truth_at_most_one_restart(snr_db: float | None) -> None:
    """True k = 12 above the box [1, 10], stationary data: at most one restart."""
    measure = {} if snr_db is None else {"snr_db": snr_db, "seed": 1}
    est, r, _ = run(msd_model(), PiecewiseConstant(times=(), values=((12.0, 0.8, 1.5),)),
                    40.0, {"F": FORCE}, **measure)
    assert est.restarts(r.final_state) <= 1


def test_box_excluding_truth_reaches_box_ls_optimum() -> None:
    """Noise free, true k = 12 outside the box: the final estimate is the box-constrained
    least-squares fit of the record (SciPy's BVLS) to 1e-3 box widths."""
    model = msd_model()
    est, r, result = run(model, PiecewiseConstant(times=(), values=((12.0, 0.8, 1.5),)),
                         40.0, {"F": FORCE})
    s = model.linear_regression().samples(result.signals)
    A, y = s.A.reshape(-1, 3), s.y.reshape(-1)
    opt = lsq_linear(A, y, bounds=(model.box.lower, model.box.upper), method="bvls",
                     tol=1e-14).x
    assert box_error(model, est.theta(r.final_state), opt) <= 1e-3


def test_slow_drift_is_tracked() -> None:
    """k ramps 4 -> 6 over 40 s (5-45 s), noise free: within 2 % of the box 5 s after
    the ramp's end, by shortening the memory (noise free, the fit's residual variance is
    all misfit, so the drift rule must measure it against the young variance)."""
    model = msd_model()
    truth = ParameterRamp(start=5.0, end=45.0, before=(4.0, 0.5, 1.0), after=(6.0, 0.5, 1.0))
    est, r, _ = run(model, truth, 50.0, {"F": FORCE})
    assert box_error(model, r.theta[-1], (6.0, 0.5, 1.0)) <= 0.02
    assert est.memory_shrinks(r.final_state) >= 1


@pytest.mark.parametrize("snr_db", [None, 30.0])
def test_constant_parameters_keep_their_memory(snr_db: float | None) -> None:
    """The README's mass-spring-damper with constant parameters, noise free and at
    30 dB: no restart and no shortening of the memory in 40 s."""
    model = msd_model()
    measure = {} if snr_db is None else {"snr_db": snr_db, "seed": 3}
    est, r, _ = run(model, PiecewiseConstant(times=(), values=((5.0, 0.8, 1.5),)), 40.0,
                    {"F": FORCE}, **measure)
    assert est.restarts(r.final_state) == 0
    assert est.memory_shrinks(r.final_state) == 0
    tol = 1e-6 if snr_db is None else 0.02
    assert box_error(model, r.theta[-1], (5.0, 0.8, 1.5)) <= tol


def _time_to_band(est, A: np.ndarray, y: np.ndarray, truth: np.ndarray, width: np.ndarray,
                  h: float, t_change: float) -> tuple[float, object]:
    """Seconds after ``t_change`` until the estimate stays within 2 % of the box."""
    state = est.init()
    err = np.empty(len(y))
    for k in range(len(y)):
        state = est.update(state, A[k], y[k], h)
        err[k] = np.max(np.abs(est.theta(state) - truth[k]) / width)
    outside = np.flatnonzero(err > 0.02)
    return (outside[-1] + 1) * h - t_change, state


def test_noise_free_two_output_change_within_twice_a_tuned_rls() -> None:
    # n = 8, m = 2, box-scaled regressors from low-pass filtered noise, a jump of 10 % of
    # the box at 20 s. After the alarm the old information keeps the weight of one
    # sample, whose pull after N new samples is 1/(1 + N) of the jump; an RLS with a
    # memory of 0.1 s (the best of the trust suite's grid here) sets the pace.
    from scipy.signal import lfilter

    from hopfield_id import BoxLeastSquares, RecursiveLeastSquares

    rng = np.random.default_rng(8)
    n, m, h, N = 8, 2, 1e-2, 4001
    lower, upper = -np.ones(n), np.ones(n)
    X = np.empty((N * m + 2000, n))
    for j in range(n):
        a = np.exp(-2 * np.pi * np.exp(rng.uniform(np.log(0.3), np.log(3.0))) * h)
        X[:, j] = lfilter([1.0 - a], [1.0, -a], rng.standard_normal(N * m + 2000))
    X = X[2000:] / np.sqrt(np.mean(X[2000:] ** 2, axis=0))
    A = X.reshape(N, m, n)
    base = rng.uniform(-0.8, 0.8, n)
    truth = np.tile(base, (N, 1))
    truth[2000:, 0] -= 0.2  # 10 % of the box width 2
    y = np.einsum("kij,kj->ki", A, truth)
    width = upper - lower
    rec = BoxLeastSquares(lower=lower, upper=upper, theta0=np.zeros(n), sample_period=h,
                          outputs=m)
    t_rec, state = _time_to_band(rec, A, y, truth, width, h, 20.0)
    assert rec.restarts(state) == 1
    rls = RecursiveLeastSquares(forgetting_factor=float(np.exp(-h / 0.1)),
                                initial_covariance=1e4 * np.ones(n), covariance_bound=1e6,
                                theta0=np.zeros(n))
    t_rls, _ = _time_to_band(rls, A, y, truth, width, h, 20.0)
    assert 0.0 < t_rec <= 2.0 * t_rls, (t_rec, t_rls)
