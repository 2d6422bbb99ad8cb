"""Calibration of the reported standard deviations: Monte Carlo coverage of the 95 %
interval estimate +- 1.96 std, for batch least squares with :func:`hac_covariance` and for
the recommended estimator end to end through :func:`diagnose_regression`.

The regression is y_k = a x_k + b + v_k, (a, b) = (2, 0.5), N = 2000 samples, with x an
AR(1) regressor (coefficient 0.8, unit variance, drawn afresh in every run). Three cases:

* ``white``: v white, standard deviation 0.1;
* ``ar1``: v AR(1) with coefficient 0.9 (standard deviation 0.1): the scores x_k v_k and
  v_k are coloured, and sigma^2 (A^T A)^-1 is overconfident;
* ``unmodelled``: an unmodelled term 0.06 (z_k^2 - 1)/sqrt(2), z an AR(1) input (0.8)
  the model does not know (3 % of the output's standard deviation), independent of x and
  of mean zero, plus white noise 0.02. The population least-squares projection is then
  the truth (2, 0.5), so the coverage is well defined; the residual is coloured and not
  Gaussian.

Each case runs 400 records (a binomial standard error of 1.1 % at 95 %); the coverage
must lie within 90-98 % for every parameter. With the fixed seeds, (a, b) are covered

==========  ==============  ========================  ===================
case        batch LS, HAC   batch LS, s^2 (A^T A)^-1  recommended, HAC
==========  ==============  ========================  ===================
white       96.5 %, 94.8 %  96.5 %, 95.5 %            96.3 %, 94.0 %
ar1         92.3 %, 90.5 %  56.0 %, 36.0 %            91.5 %, 91.0 %
unmodelled  95.0 %, 93.8 %  75.0 %, 65.8 %            95.0 %, 93.5 %
==========  ==============  ========================  ===================

(the recommended estimator's former number, the record's Fisher deviation, covers
53.8 %, 33.8 % in the ar1 case). The Bartlett kernel's bias makes the sandwich slightly
short for the strongly persistent offset score of the ar1 case (90.5 %).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter

from hopfield_id import BoxLeastSquares
from hopfield_id.studies.diagnostics import diagnose_regression, hac_covariance

N = 2000
RUNS = 400
THETA = np.array([2.0, 0.5])
TS = 0.01
LOWER, UPPER = np.array([0.0, -1.0]), np.array([4.0, 2.0])
CASES = ("white", "ar1", "unmodelled")


def _ar1(rng: np.random.Generator, phi: float) -> np.ndarray:
    """A stationary AR(1) series of unit variance."""
    v = rng.normal(size=N)
    v[0] /= np.sqrt(1.0 - phi**2)  # the stationary start
    return lfilter([1.0], [1.0, -phi], v) * np.sqrt(1.0 - phi**2)


def _records(case: str, seed: int):
    rng = np.random.default_rng(seed)
    for _ in range(RUNS):
        x = _ar1(rng, 0.8)
        A = np.column_stack([x, np.ones(N)])
        if case == "white":
            v = 0.1 * rng.normal(size=N)
        elif case == "ar1":
            v = 0.1 * _ar1(rng, 0.9)
        else:
            v = 0.02 * rng.normal(size=N) + 0.06 * (_ar1(rng, 0.8) ** 2 - 1.0) / np.sqrt(2)
        yield A, A @ THETA + v


def _coverage(case: str) -> tuple[np.ndarray, np.ndarray]:
    """Coverage of batch least squares: with the sandwich, with sigma^2 (A^T A)^-1."""
    hits_new = np.zeros(2)
    hits_old = np.zeros(2)
    for A, y in _records(case, seed=3):
        theta, *_ = np.linalg.lstsq(A, y, rcond=None)
        e = A @ theta - y
        std_new = hac_covariance(A, e).std
        std_old = np.sqrt(e @ e / (N - 2) * np.diag(np.linalg.inv(A.T @ A)))
        hits_new += np.abs(theta - THETA) <= 1.96 * std_new
        hits_old += np.abs(theta - THETA) <= 1.96 * std_old
    return hits_new / RUNS, hits_old / RUNS


@pytest.mark.parametrize("case", CASES)
def test_batch_least_squares_sandwich_covers_95_percent(case: str) -> None:
    new, old = _coverage(case)
    assert np.all((new >= 0.90) & (new <= 0.98)), (case, new)
    if case == "white":
        # white noise of constant variance: the textbook formula is right as well
        assert np.all((old >= 0.90) & (old <= 0.98)), old
    else:
        # coloured residuals: sigma^2 (A^T A)^-1 is overconfident, the offset most
        assert np.all(old < 0.80), (case, old)


def test_sandwich_of_white_scores_is_the_textbook_formula() -> None:
    # One long white record: bandwidth of about one sample, the textbook sigma^2 (A^T A)^-1
    # within the sampling error of the long-run covariance (a few %).
    rng = np.random.default_rng(11)
    n = 50_000
    A = np.column_stack([rng.normal(size=n), np.ones(n), rng.uniform(-1, 1, size=n)])
    y = A @ [1.0, -2.0, 0.3] + 0.5 * rng.normal(size=n)
    theta, *_ = np.linalg.lstsq(A, y, rcond=None)
    e = A @ theta - y
    hac = hac_covariance(A, e)
    textbook = np.sqrt(e @ e / (n - 3) * np.diag(np.linalg.inv(A.T @ A)))
    np.testing.assert_allclose(hac.std, textbook, rtol=0.03)
    assert hac.lags <= 3 and hac.effective_samples == pytest.approx(n)


def test_sandwich_equals_the_direct_bartlett_sum() -> None:
    # The window-sum evaluation against the definition sum_{|j|<L} (1 - |j|/L) Gamma_j,
    # with weights, two outputs per sample and a dof factor N_e/(N_e - n).
    rng = np.random.default_rng(2)
    n_s, m, n = 300, 2, 3
    S = rng.normal(size=(n_s, m, n))
    e = lfilter([1.0], [1.0, -0.7], rng.normal(size=(n_s, m)), axis=0)
    w = 0.99 ** np.arange(n_s - 1, -1, -1)
    hac = hac_covariance(S, e, w)
    G = w[:, None] * np.einsum("kmi,km->ki", S, e)
    L = hac.lags
    assert L > 1
    omega = G.T @ G
    for j in range(1, L):
        gamma = G[j:].T @ G[:-j]
        omega += (1 - j / L) * (gamma + gamma.T)
    B = np.einsum("k,kmi,kmj->ij", w, S, S)
    n_eff = w.sum() ** 2 / np.sum(w**2)
    Bi = np.linalg.inv(B)
    expected = n_eff / (n_eff - n) * Bi @ omega @ Bi
    np.testing.assert_allclose(hac.covariance, expected, rtol=1e-9)
    assert hac.effective_samples == pytest.approx(n_eff)


def test_sandwich_leaves_undetermined_parameters_without_a_deviation() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=500)
    A = np.column_stack([x, 2 * x, np.ones(500)])  # only a + 2 b is determined
    hac = hac_covariance(A, rng.normal(size=500))
    assert np.isinf(hac.std[0]) and np.isinf(hac.std[1]) and np.isfinite(hac.std[2])


@pytest.mark.parametrize("case", CASES)
def test_recommended_estimator_deviation_covers_95_percent(case: str) -> None:
    # End to end: the recommended estimator (no forgetting) replayed on each record, its
    # standard deviation from diagnose_regression (the sandwich over its memory: all
    # samples, or those since a detected change).
    est = BoxLeastSquares(lower=LOWER, upper=UPPER, theta0=np.array([1.0, 0.0]),
                          sample_period=TS, memory=None)
    hits = np.zeros(2)
    for A, y in _records(case, seed=5):
        run = est.run(A, y, TS)
        diag = diagnose_regression(A, y, {"r": run}, {"r": est}, parameter_names=["a", "b"],
                                   lower=LOWER, upper=UPPER, sample_period=TS,
                                   output_names=["y"], warn=False).estimators["r"]
        assert diag.std_source == "hac_newey_west"
        std = np.array([diag.std["a"], diag.std["b"]])
        hits += np.abs(est.theta(run.final_state) - THETA) <= 1.96 * std
    coverage = hits / RUNS
    assert np.all((coverage >= 0.90) & (coverage <= 0.98)), (case, coverage)
