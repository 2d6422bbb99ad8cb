"""Compiled steps of the first-order estimators (gradient and Hopfield).

Every estimator step has the signature ``step(hp, z, A, y, h) -> status`` and updates its
state vector ``z`` in place from one regression sample ``(A, y)`` held constant for a time
``h`` (zero-order hold). ``hp`` packs the frozen hyperparameters. ``status`` is 0 on
success and :data:`NONFINITE` when the sample or the new state is not finite.

Both continuous-time laws move the estimate along the row space of the held regressor,
which gives an exact reduction to :math:`m` dimensions. Writing the estimate as
:math:`\\vartheta = \\vartheta_0 + M A^\\top \\xi` (with :math:`M = 2K` for the gradient law
and the state :math:`\\mu = \\mu_0 + D A^\\top \\xi` for the network), both become

.. math::  \\dot\\xi = -e(\\xi), \\qquad \\xi(0) = 0 ,

with :math:`e` the prediction error. For the gradient law :math:`e` is affine in
:math:`\\xi`, :math:`\\dot\\xi = -e_0 - G\\xi` with :math:`G = 2AKA^\\top`, and the solution
after :math:`h` is exact:
:math:`\\xi(h) = -Q\\,\\mathrm{diag}\\big((1 - e^{-h\\lambda_i})/\\lambda_i\\big)Q^\\top e_0`,
:math:`G = Q\\Lambda Q^\\top`. For the network the same formula with the Jacobian
:math:`G = A D\\,\\mathrm{diag}((1 - s_i^2)/\\beta)\\,D A^\\top` evaluated at the start of a
sub-step is the exponential Rosenbrock-Euler method: second order, exact on the linear
part and stable for any step, so stiff gains do not make the integrator oscillate.
"""

from __future__ import annotations

import math

import numba
import numpy as np

OK = 0
NONFINITE = 1

_jit = numba.njit(cache=True, fastmath=False, nogil=True)


@_jit
def phi_gain(lam: float, h: float) -> float:
    """:math:`(1 - e^{-h\\lambda})/\\lambda`, continuous at :math:`\\lambda = 0`."""
    x = h * lam
    if x < 1e-8:
        return h * (1.0 - 0.5 * x)
    return -math.expm1(-x) / lam


@_jit
def exponential_solve(G: np.ndarray, e: np.ndarray, h: float, out: np.ndarray) -> None:
    """``out = Q diag(phi_gain(lambda_i, h)) Q^T e`` for symmetric PSD ``G = Q Λ Q^T``."""
    m = e.shape[0]
    if m == 1:
        out[0] = phi_gain(max(G[0, 0], 0.0), h) * e[0]
        return
    lam, Q = np.linalg.eigh(G)
    for i in range(m):
        out[i] = 0.0
    for j in range(m):
        c = 0.0
        for i in range(m):
            c += Q[i, j] * e[i]
        c *= phi_gain(max(lam[j], 0.0), h)
        for i in range(m):
            out[i] += Q[i, j] * c


@_jit
def sample_is_finite(A: np.ndarray, y: np.ndarray) -> bool:
    """Whether every entry of the sample is finite."""
    m, n = A.shape
    for i in range(m):
        if not math.isfinite(y[i]):
            return False
        for j in range(n):
            if not math.isfinite(A[i, j]):
                return False
    return True


# -- gradient law:  theta' = -2 K A^T (A theta - y) ------------------------------------
# hp = [k_1 .. k_n];  z = theta (full parameter values)


@_jit
def gradient_step(hp: np.ndarray, z: np.ndarray, A: np.ndarray, y: np.ndarray, h: float) -> int:
    """Exact zero-order-hold step of the gradient estimator (paper Eq. 3)."""
    if not sample_is_finite(A, y):
        return NONFINITE
    m, n = A.shape
    if m == 1:
        # One output: G is a scalar; avoid every allocation on this hot path.
        e0 = -y[0]
        g = 0.0
        for j in range(n):
            e0 += A[0, j] * z[j]
            g += A[0, j] * hp[j] * A[0, j]
        xi0 = phi_gain(2.0 * g, h) * e0
        for j in range(n):
            z[j] -= 2.0 * hp[j] * A[0, j] * xi0
        return OK
    e = np.empty(m)
    for i in range(m):
        acc = -y[i]
        for j in range(n):
            acc += A[i, j] * z[j]
        e[i] = acc
    G = np.empty((m, m))
    for i in range(m):
        for r in range(i, m):
            acc = 0.0
            for j in range(n):
                acc += A[i, j] * hp[j] * A[r, j]
            G[i, r] = 2.0 * acc
            G[r, i] = 2.0 * acc
    xi = np.empty(m)
    exponential_solve(G, e, h, xi)
    for j in range(n):
        acc = 0.0
        for i in range(m):
            acc += A[i, j] * xi[i]
        z[j] -= 2.0 * hp[j] * acc
    return OK


@_jit
def gradient_readout(hp: np.ndarray, z: np.ndarray, theta: np.ndarray) -> None:
    """The gradient estimator's state is the estimate itself."""
    for j in range(theta.shape[0]):
        theta[j] = z[j]


# -- Hopfield network:  mu' = W s - I = -D A^T (A (c + D s) - y),  s = tanh(mu / beta) --
# hp = [beta, substeps, c_1..c_n, d_1..d_n, lower_1..lower_n, upper_1..upper_n];  z = mu


@_jit
def hopfield_readout(hp: np.ndarray, z: np.ndarray, theta: np.ndarray) -> None:
    """:math:`\\theta = c + D\\tanh(\\mu/\\beta)`."""
    n = theta.shape[0]
    beta = hp[0]
    for j in range(n):
        th = hp[2 + j] + hp[2 + n + j] * math.tanh(z[j] / beta)
        # c + d*tanh can round one ulp past a bound when tanh saturates at +-1.
        theta[j] = min(max(th, hp[2 + 2 * n + j]), hp[2 + 3 * n + j])


@_jit
def hopfield_step(hp: np.ndarray, z: np.ndarray, A: np.ndarray, y: np.ndarray, h: float) -> int:
    """Exponential Rosenbrock-Euler sub-steps of the first-order Hopfield network."""
    if not sample_is_finite(A, y):
        return NONFINITE
    m, n = A.shape
    beta = hp[0]
    nsub = int(hp[1])
    hs = h / nsub
    c = hp[2 : 2 + n]
    d = hp[2 + n : 2 + 2 * n]
    if m == 1:
        for _ in range(nsub):
            e0 = -y[0]
            g = 0.0
            for j in range(n):
                s = math.tanh(z[j] / beta)
                a = A[0, j] * d[j]
                g += a * a * (1.0 - s * s)
                e0 += A[0, j] * (c[j] + d[j] * s)
            xi0 = phi_gain(g / beta, hs) * e0
            for j in range(n):
                z[j] -= d[j] * A[0, j] * xi0
        for j in range(n):
            if not math.isfinite(z[j]):
                return NONFINITE
        return OK
    e = np.empty(m)
    w = np.empty(n)
    G = np.empty((m, m))
    xi = np.empty(m)
    for _ in range(nsub):
        for i in range(m):
            e[i] = -y[i]
        for j in range(n):
            s = math.tanh(z[j] / beta)
            w[j] = d[j] * d[j] * (1.0 - s * s) / beta
            th = c[j] + d[j] * s
            for i in range(m):
                e[i] += A[i, j] * th
        for i in range(m):
            for r in range(i, m):
                acc = 0.0
                for j in range(n):
                    acc += A[i, j] * w[j] * A[r, j]
                G[i, r] = acc
                G[r, i] = acc
        exponential_solve(G, e, hs, xi)
        for j in range(n):
            acc = 0.0
            for i in range(m):
                acc += A[i, j] * xi[i]
            z[j] -= d[j] * acc
    for j in range(n):
        if not math.isfinite(z[j]):
            return NONFINITE
    return OK
