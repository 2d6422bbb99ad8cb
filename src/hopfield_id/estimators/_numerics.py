r"""Model-independent compiled kernels of the signal-sample estimators.

Exponential Rosenbrock-Euler
    For $\dot\mu = F(\mu)$ with Jacobian $J$, one step of length $h$ is
    $\mu_+ = \mu + h\,\varphi_1(hJ)\,F(\mu)$ with
    $\varphi_1(z) = (e^z - 1)/z$. It is second order, exact for linear vector fields
    and stable for any $h$ on stiff contracting directions, so large gains (small
    $\beta$) do not make the integrator oscillate. $h\varphi_1(hJ)F$ is the top
    right column of $\exp\begin{pmatrix} hJ & hF \\ 0 & 0\end{pmatrix}$, computed by
    scaling and squaring with a [6/6] Padé approximant (truncation below
    $10^{-16}$ at the scaled norm $\le 1/2$).

Sparse polynomial energy
    $V(\sigma) = \sum_t c_t \sigma^{\alpha_t}$; `poly_gradient_hessian` returns
    $\nabla V$ and $\nabla^2 V$ at $\sigma$ from the coefficient vector
    and the exponent table.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .._numba_cache import invalidate_with_siblings

# Cached functions here may inline code of any estimators/_*.py (see _numba_cache).
invalidate_with_siblings(__file__)

_jit = numba.njit(cache=True, fastmath=False, nogil=True)

# [6/6] Padé coefficients of exp: b_k = (12 - k)! 6! / (12! k! (6 - k)!)
_PADE6 = (1.0, 0.5, 5.0 / 44.0, 1.0 / 66.0, 1.0 / 792.0, 1.0 / 15840.0, 1.0 / 665280.0)


@_jit
def _matmul(A: np.ndarray, B: np.ndarray, out: np.ndarray) -> None:
    # Plain loops: for the (n+1) x (n+1) matrices here a BLAS call costs more than the
    # arithmetic (measured: 1.5 us per phi_1 step at n = 2 with @ and linalg.solve).
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for k in range(n):
                acc += A[i, k] * B[k, j]
            out[i, j] = acc


@_jit
def _solve_in_place(M: np.ndarray, R: np.ndarray) -> None:
    """``R <- M^{-1} R`` by Gaussian elimination with partial pivoting (M is overwritten)."""
    n = M.shape[0]
    m = R.shape[1]
    for col in range(n):
        piv = col
        best = abs(M[col, col])
        for r in range(col + 1, n):
            if abs(M[r, col]) > best:
                best = abs(M[r, col])
                piv = r
        if piv != col:
            for j in range(n):
                M[col, j], M[piv, j] = M[piv, j], M[col, j]
            for j in range(m):
                R[col, j], R[piv, j] = R[piv, j], R[col, j]
        inv = 1.0 / M[col, col]
        for r in range(col + 1, n):
            f = M[r, col] * inv
            if f != 0.0:
                for j in range(col, n):
                    M[r, j] -= f * M[col, j]
                for j in range(m):
                    R[r, j] -= f * R[col, j]
    for col in range(n - 1, -1, -1):
        inv = 1.0 / M[col, col]
        for j in range(m):
            acc = R[col, j]
            for k in range(col + 1, n):
                acc -= M[col, k] * R[k, j]
            R[col, j] = acc * inv


@_jit
def expm_small(A: np.ndarray) -> np.ndarray:
    """Matrix exponential of a small dense matrix (scaling and squaring, Padé [6/6])."""
    n = A.shape[0]
    norm = 0.0
    for i in range(n):
        row = 0.0
        for j in range(n):
            row += abs(A[i, j])
        norm = max(norm, row)
    squarings = 0
    if norm > 0.5:
        squarings = int(math.ceil(math.log2(norm / 0.5)))  # noqa: RUF046 - an int for numba
    scale = 2.0 ** (-squarings)
    X = A * scale
    X2 = np.empty((n, n))
    X4 = np.empty((n, n))
    X6 = np.empty((n, n))
    _matmul(X, X, X2)
    _matmul(X2, X2, X4)
    _matmul(X4, X2, X6)
    even = np.empty((n, n))
    inner = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            d = 1.0 if i == j else 0.0
            even[i, j] = (_PADE6[0] * d + _PADE6[2] * X2[i, j] + _PADE6[4] * X4[i, j]
                          + _PADE6[6] * X6[i, j])
            inner[i, j] = _PADE6[1] * d + _PADE6[3] * X2[i, j] + _PADE6[5] * X4[i, j]
    odd = np.empty((n, n))
    _matmul(X, inner, odd)
    den = even - odd
    E = even + odd
    _solve_in_place(den, E)
    tmp = np.empty((n, n))
    for _ in range(squarings):
        _matmul(E, E, tmp)
        E, tmp = tmp, E
    return E


@_jit
def phi1_step(J: np.ndarray, F: np.ndarray, h: float, out: np.ndarray) -> None:
    """``out = h * phi_1(h J) @ F`` through the augmented matrix exponential."""
    n = F.shape[0]
    aug = np.zeros((n + 1, n + 1))
    for i in range(n):
        for j in range(n):
            aug[i, j] = h * J[i, j]
        aug[i, n] = h * F[i]
    E = expm_small(aug)
    for i in range(n):
        out[i] = E[i, n]


@_jit
def poly_gradient_hessian(
    coef: np.ndarray, expo: np.ndarray, sigma: np.ndarray, grad: np.ndarray, hess: np.ndarray
) -> None:
    """Gradient and Hessian of $V(\\sigma) = \\sum_t c_t \\sigma^{\\alpha_t}$."""
    T, n = expo.shape
    for i in range(n):
        grad[i] = 0.0
        for k in range(n):
            hess[i, k] = 0.0
    pw = np.empty(n)
    for t in range(T):
        c = coef[t]
        if c == 0.0:
            continue
        for i in range(n):
            # s**(a) with integer a; 0**0 = 1 as required for a monomial.
            pw[i] = sigma[i] ** expo[t, i]
        for i in range(n):
            a = expo[t, i]
            if a == 0:
                continue
            g = c * a * sigma[i] ** (a - 1)
            for j in range(n):
                if j != i:
                    g *= pw[j]
            grad[i] += g
            # second derivatives, diagonal
            if a >= 2:
                hd = c * a * (a - 1) * sigma[i] ** (a - 2)
                for j in range(n):
                    if j != i:
                        hd *= pw[j]
                hess[i, i] += hd
            for k in range(i + 1, n):
                b = expo[t, k]
                if b == 0:
                    continue
                ho = c * a * sigma[i] ** (a - 1) * b * sigma[k] ** (b - 1)
                for j in range(n):
                    if j != i and j != k:
                        ho *= pw[j]
                hess[i, k] += ho
                hess[k, i] += ho


@_jit
def all_finite(v: np.ndarray) -> bool:
    """Whether every entry of a 1-D array is finite."""
    for i in range(v.shape[0]):
        if not math.isfinite(v[i]):
            return False
    return True
