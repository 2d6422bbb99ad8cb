"""Least-squares baselines against batch least squares and the peer libraries.

padasip 1.2.2 and filterpy 2.0.0 are pinned test dependencies (pyproject ``test`` extra).
"""

from __future__ import annotations

import numpy as np
import pytest

from hopfield_id.estimators import KalmanFilter, RecursiveLeastSquares


def _noisy_regression(rng: np.random.Generator, N: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    A = rng.normal(size=(N, 1, n))
    theta = rng.normal(size=n)
    y = A @ theta + 0.05 * rng.normal(size=(N, 1))
    return A, y


def test_rls_without_forgetting_equals_lstsq(rng: np.random.Generator) -> None:
    A, y = _noisy_regression(rng, 3000, 4)
    # P0 = 1e8 I: the prior's pull is 1e-8 / lambda_min(A^T A) ~ 3e-12 relative, far
    # below the tolerance, while rounding from the huge first updates stays ~1e-10.
    rls = RecursiveLeastSquares(forgetting_factor=1.0, initial_covariance=1e8,
                                covariance_bound=None, theta0=np.zeros(4))
    est = rls.theta(rls.run(A, y, 1.0).final_state)
    ref = np.linalg.lstsq(A[:, 0, :], y[:, 0], rcond=None)[0]
    assert np.linalg.norm(est - ref) / np.linalg.norm(ref) < 1e-8


def test_rls_multi_output_equals_lstsq(rng: np.random.Generator) -> None:
    # Row-by-row processing of a 3-output sample must equal the stacked batch problem.
    A = rng.normal(size=(500, 3, 3))
    y = A @ np.array([0.3, -1.0, 2.0]) + 0.01 * rng.normal(size=(500, 3))
    rls = RecursiveLeastSquares(forgetting_factor=1.0, initial_covariance=1e8,
                                covariance_bound=None, theta0=np.zeros(3))
    est = rls.theta(rls.run(A, y, 1.0).final_state)
    ref = np.linalg.lstsq(A.reshape(-1, 3), y.reshape(-1), rcond=None)[0]
    assert np.linalg.norm(est - ref) / np.linalg.norm(ref) < 1e-8


@pytest.mark.parametrize("forgetting", [1.0, 0.99, 0.95])
def test_rls_equals_padasip(rng: np.random.Generator, forgetting: float) -> None:
    padasip = pytest.importorskip("padasip")
    n, N = 3, 2000
    A, y = _noisy_regression(rng, N, n)
    eps = 0.01  # padasip initialises R = I / eps
    ref = padasip.filters.FilterRLS(n, mu=forgetting, eps=eps, w="zeros")
    rls = RecursiveLeastSquares(forgetting_factor=forgetting, initial_covariance=1.0 / eps,
                                covariance_bound=None, theta0=np.zeros(n))
    run = rls.run(A, y, 1.0)
    worst = 0.0
    for k in range(N):
        # Row k of a run is the estimate before sample k: compare before adapting.
        worst = max(worst, float(np.max(np.abs(run.theta[k] - ref.w))))
        ref.adapt(y[k, 0], A[k, 0])
    worst = max(worst, float(np.max(np.abs(rls.theta(run.final_state) - ref.w))))
    np.testing.assert_allclose(rls.covariance(run.final_state), ref.R, rtol=1e-9, atol=1e-12)
    assert worst < 1e-9


def test_kalman_equals_filterpy(rng: np.random.Generator) -> None:
    kalman = pytest.importorskip("filterpy.kalman")
    n, N = 3, 2000
    A, y = _noisy_regression(rng, N, n)
    Q = np.diag([1e-4, 2e-5, 5e-4])
    R2 = 0.05**2
    P0 = 10.0
    ref = kalman.KalmanFilter(dim_x=n, dim_z=1)
    ref.x = np.zeros((n, 1))
    ref.P = P0 * np.eye(n)
    ref.F = np.eye(n)
    ref.Q = Q
    ref.R = np.array([[R2]])
    kf = KalmanFilter(process_noise=Q, measurement_noise=R2, initial_covariance=P0,
                      theta0=np.zeros(n))
    run = kf.run(A, y, 1.0)
    worst = 0.0
    for k in range(N):
        worst = max(worst, float(np.max(np.abs(run.theta[k] - ref.x[:, 0]))))
        # Our state is the a-priori estimate: measurement update, then time update.
        ref.H = A[k]
        ref.update(y[k])
        ref.predict()
    worst = max(worst, float(np.max(np.abs(kf.theta(run.final_state) - ref.x[:, 0]))))
    np.testing.assert_allclose(kf.covariance(run.final_state), ref.P, rtol=1e-9, atol=1e-14)
    assert worst < 1e-9
