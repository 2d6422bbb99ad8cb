"""The recommended estimator is the exact minimiser of its stated objective.

After every sample (here: at many sample counts), the estimate of
:class:`~hopfield_id.estimators.BoxLeastSquares` must equal the box-constrained weighted
least-squares optimum of the samples seen, with the stated prior, as an independent
solver (CVXPY with Clarabel) finds it from the raw samples, to 1e-8 of the box width.
The cases are ill-conditioned (box-scaled condition numbers up to 1e4), with one and
two outputs, noise free and noisy, with the truth inside and outside the box.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
from scipy.optimize import lsq_linear

from hopfield_id.estimators import BoxLeastSquares
from hopfield_id.estimators import _kernels_recommended as K

H = 1e-3


def _record(rng: np.random.Generator, n: int, m: int, N: int, cond: float, noise: float,
            outside: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Regressors with a prescribed box-scaled condition number, box [-1, 1]^n scaled."""
    t = np.arange(N) * H
    freqs = rng.uniform(0.2, 5.0, size=2 * n)
    phases = rng.uniform(0, 2 * np.pi, size=2 * n)
    basis = np.sin(2 * np.pi * freqs[None, :] * t[:, None] + phases[None, :])
    Q = np.linalg.qr(rng.normal(size=(2 * n, n)))[0]
    V = np.linalg.qr(rng.normal(size=(n, n)))[0]
    sv = np.logspace(0, -0.5 * np.log10(cond), n)
    half = rng.uniform(0.5, 3.0, size=n)
    centre = rng.uniform(-2.0, 2.0, size=n)
    A = np.empty((N, m, n))
    for i in range(m):
        unit = basis @ Q @ np.diag(sv) @ V.T * (1.0 + 3.0 * i)
        A[:, i, :] = unit / half
    truth = centre + half * rng.uniform(-0.8, 0.8, size=n)
    if outside:
        truth[0] = centre[0] + 1.3 * half[0]
    y = A @ truth
    y = y + noise * np.std(y, axis=0) * rng.normal(size=y.shape)
    return centre - half, centre + half, A, y


def _reference(est: BoxLeastSquares, state: np.ndarray, A: np.ndarray, y: np.ndarray
               ) -> np.ndarray:
    """The box-LS optimum in box units from the raw samples: every sample weighted by h
    and by its output's scale in force (read from the state), plus the prior
    rho |s - s_0|^2 / 2 with the weight the state holds (its schedule's) and the start as
    its anchor."""
    n, m = est.n, est.outputs
    offs = K._offsets(n, m)
    w = state[offs[3]:offs[3] + m]
    c, d = est.box.center, est.box.half_width
    rows = np.sqrt(H * w)[None, :, None] * A * d[None, None, :]
    rhs = np.sqrt(H * w)[None, :] * (y - A @ c)
    # the prior in force (its weight follows a schedule and its anchor moves only at a
    # top-up, neither of which happens without forgetting and restarts after the start)
    rho0 = state[n + K.Z_RHO]
    s0 = state[offs[0]:offs[0] + n]
    assert np.allclose(s0, est.box.to_unit(est.theta0))
    M = np.vstack([rows.reshape(-1, n), np.sqrt(rho0) * np.eye(n)])
    b = np.concatenate([rhs.reshape(-1), np.sqrt(rho0) * s0])
    # The n x n Cholesky form of the same problem keeps the solver's work small and its
    # accuracy that of the problem, not of its N rows.
    R = np.linalg.qr(M, mode="r")
    qb = np.linalg.lstsq(R.T, M.T @ b, rcond=None)[0]
    return _box_ls(R, qb)


def _box_ls(R: np.ndarray, b: np.ndarray) -> np.ndarray:
    """min 1/2 |R s - b|^2 on [-1, 1]^n by two independent solvers, SciPy's
    bounded-variable least squares (an active-set method) and CVXPY with Clarabel (an
    interior-point method, on the problem scaled to unit size): the better of the two.
    (On the first samples, cond ~ 1e9, BVLS may stop at a worse point than Clarabel.)"""
    n = R.shape[1]
    bvls = lsq_linear(R, b, bounds=(-1.0, 1.0), method="bvls", tol=1e-15).x
    k = 1.0 / np.abs(R).max()
    s = cp.Variable(n)
    prob = cp.Problem(cp.Minimize(0.5 * cp.sum_squares(k * R @ s - k * b)),
                      [s >= -1, s <= 1])
    prob.solve(solver=cp.CLARABEL)
    assert prob.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)
    ipm = np.clip(np.asarray(s.value), -1.0, 1.0)

    def J(x):
        return 0.5 * np.sum((R @ x - b) ** 2)
    return bvls if J(bvls) <= J(ipm) else ipm


def _objective(Hs: np.ndarray, g: np.ndarray, s: np.ndarray) -> float:
    return float(0.5 * s @ Hs @ s - g @ s)


@pytest.mark.parametrize("cond", [1.0, 1e2, 1e4])
@pytest.mark.parametrize("m", [1, 2])
@pytest.mark.parametrize("case", ["exact", "noisy", "outside"])
def test_estimate_is_the_box_least_squares_optimum(cond, m, case):
    rng = np.random.default_rng(int(np.log10(cond)) * 10 + m + len(case))
    n = 5
    N = 6000
    lower, upper, A, y = _record(rng, n, m, N, cond, 0.05 if case != "exact" else 0.0,
                                 case == "outside")
    est = BoxLeastSquares(lower=lower, upper=upper, theta0=0.5 * (lower + upper),
                          sample_period=H, outputs=m, detect_changes=False)
    state = est.init()
    done = checked = 0
    for count in (40, 150, 600, 2000, N):
        state = est.run(A[done:count], y[done:count], H, state=state).final_state
        done = count
        ref = _reference(est, state, A[:count], y[:count])
        got = state[:n]
        Hs, g, _ = est.information(state)
        # Never worse than either independent solver ...
        scale = abs(_objective(Hs, g, ref)) + 1e-300
        assert _objective(Hs, g, got) <= _objective(Hs, g, ref) + 1e-10 * scale
        # ... and the same point, to 1e-8 of the box width (2e-8 of the half width),
        # wherever the information determines it to that accuracy: after the first
        # samples, cond(H) stays below 1e6 here (the regressors' own cond up to 1e4).
        if np.linalg.cond(Hs) < 1e6:
            np.testing.assert_allclose(got, ref, rtol=0, atol=2e-8,
                                       err_msg=f"after {count} samples")
            checked += 1
        # The factor still factors the stored information (no drift of the updates).
        offs = K._offsets(n, m)
        U = state[offs[11]:offs[11] + n * n].reshape(n, n)
        dd = state[offs[12]:offs[12] + n]
        np.testing.assert_allclose(U.T @ np.diag(dd) @ U, Hs, rtol=1e-9,
                                   atol=1e-12 * np.abs(Hs).max())
    assert checked >= 3
    if case == "outside":
        assert abs(state[0]) == 1.0
        assert est.unconstrained(state)[0] > upper[0]
    assert est.restarts(state) == 0


def test_change_test_keeps_the_estimate_exact_between_changes():
    """With the test on and one abrupt change: the estimate after the restart is the
    optimum of the information the state holds (its stated objective, kept old
    information included), solved independently."""
    rng = np.random.default_rng(9)
    n, m, N = 4, 1, 12000
    lower, upper, A, y = _record(rng, n, m, N, 10.0, 0.0, False)
    y[N // 2:] += A[N // 2:, :, 1] * 0.2 * (upper[1] - lower[1])
    est = BoxLeastSquares(lower=lower, upper=upper, theta0=0.5 * (lower + upper),
                          sample_period=H, outputs=m)
    state = est.run(A, y, H).final_state
    assert est.restarts(state) == 1
    Hs, g, _ = est.information(state)
    Lc = np.linalg.cholesky(Hs)
    np.testing.assert_allclose(state[:n], _box_ls(Lc.T, np.linalg.solve(Lc, g)), rtol=0,
                               atol=2e-8)
