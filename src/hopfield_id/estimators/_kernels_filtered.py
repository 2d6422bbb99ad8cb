"""Compiled step of the filtered-weights Hopfield network (REFERENCE.md section 2).

The network sees low-pass filtered normal equations instead of the instantaneous sample:

$$
\\dot R = -\\lambda R + A^\\top A/m^2, \\qquad \\dot r = -\\lambda r + A^\\top y/m^2,
\\qquad m^2 = b + \\|A\\|_F^2, \\\\
\\dot\\mu = -D(R\\theta - r), \\qquad \\theta = c + D\\tanh(\\mu/\\beta),
$$

i.e. $W = -DRD$, $I = D(Rc - r)$ in the Hopfield form
$\\dot\\mu = Ws - I$.

Integration over a held sample. $R, r$ are linear with constant input and are
advanced exactly. For $\\mu$ the trick of `_kernels` applies once $R$ is
written as the normal matrix of a virtual regressor: with $R = Q\\Lambda Q^\\top$,
$\\tilde A = \\Lambda^{1/2}Q^\\top$ gives $\\tilde A^\\top\\tilde A = R$, and
$r$ lies in the range of $R$ (both are sums over the same regressor rows), so
$R\\theta - r = \\tilde A^\\top\\tilde e$ with
$\\tilde e = \\Lambda^{-1/2}Q^\\top(R\\theta - r)$. The network then is the ordinary
Hopfield network on the sample $(\\tilde A, \\tilde y)$ and each sub-step is the same
exponential Rosenbrock-Euler step, with $R, r$ taken at the sub-step midpoint.
Directions with eigenvalue below ``1e-12`` of the largest carry no information and are
dropped.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .._numba_cache import invalidate_with_siblings
from ._kernels import NONFINITE, OK, exponential_solve, phi_gain, sample_is_finite

# Cached functions here may inline code of any estimators/_*.py (see _numba_cache).
invalidate_with_siblings(__file__)

_jit = numba.njit(cache=True, fastmath=False, nogil=True)

_RCOND = 1e-12

# hp = [beta, substeps, lambda, bias, c (n), d (n)];  z = [mu (n), R (n*n), r (n)]


@_jit
def filtered_hopfield_readout(hp: np.ndarray, z: np.ndarray, theta: np.ndarray) -> None:
    """$\\theta = c + D\\tanh(\\mu/\\beta)$."""
    n = theta.shape[0]
    beta = hp[0]
    for j in range(n):
        theta[j] = hp[4 + j] + hp[4 + n + j] * math.tanh(z[j] / beta)


@_jit
def _advance_filters(
    z: np.ndarray, M: np.ndarray, v: np.ndarray, lam: float, t: float,
    R: np.ndarray, r: np.ndarray,
) -> None:
    """``R, r`` = the filters in ``z`` advanced by ``t`` (exact for held input)."""
    n = v.shape[0]
    decay = math.exp(-lam * t)
    gain = phi_gain(lam, t)
    for i in range(n):
        for j in range(n):
            R[i, j] = decay * z[n + i * n + j] + gain * M[i, j]
        r[i] = decay * z[n + n * n + i] + gain * v[i]


@_jit
def _normalised_sample(A: np.ndarray, y: np.ndarray, b: float, M: np.ndarray,
                       v: np.ndarray) -> None:
    """``M = A^T A / m^2`` and ``v = A^T y / m^2`` with ``m^2 = b + |A|_F^2``.

    The quotients are bounded (``|M| <= 1``) even where ``|A|^2`` overflows, so such a
    sample is a sample like any other: it is computed again with ``A`` divided by its
    largest entry, which changes no bit where the plain formula is finite (it is used
    only where it is not).
    """
    m, n = A.shape
    m2 = b
    for i in range(m):
        for j in range(n):
            m2 += A[i, j] * A[i, j]
    scale = 1.0
    if not math.isfinite(m2):
        scale = 0.0
        for i in range(m):
            for j in range(n):
                scale = max(scale, abs(A[i, j]))
        m2 = b / scale / scale
        for i in range(m):
            for j in range(n):
                a = A[i, j] / scale
                m2 += a * a
    for r_ in range(n):
        for j in range(r_, n):
            acc = 0.0
            for i in range(m):
                acc += (A[i, r_] / scale) * (A[i, j] / scale)
            M[r_, j] = acc / m2
            M[j, r_] = acc / m2
        acc = 0.0
        for i in range(m):
            acc += (A[i, r_] / scale) * (y[i] / scale)
        v[r_] = acc / m2


@_jit
def filtered_hopfield_step(
    hp: np.ndarray, z: np.ndarray, A: np.ndarray, y: np.ndarray, h: float
) -> int:
    """Advance filters and network over one held sample."""
    if not sample_is_finite(A, y):
        return NONFINITE
    n = A.shape[1]
    beta = hp[0]
    nsub = int(hp[1])
    lam = hp[2]
    c = hp[4 : 4 + n]
    d = hp[4 + n : 4 + 2 * n]
    hs = h / nsub
    M = np.empty((n, n))
    v = np.empty(n)
    _normalised_sample(A, y, hp[3], M, v)
    R = np.empty((n, n))
    r = np.empty(n)
    g = np.empty(n)
    w = np.empty(n)
    for _ in range(nsub):
        _advance_filters(z, M, v, lam, 0.5 * hs, R, r)
        lamR, Q = np.linalg.eigh(R)
        lmax = lamR[n - 1]
        if lmax > 0.0:
            for j in range(n):
                s = math.tanh(z[j] / beta)
                w[j] = d[j] * d[j] * (1.0 - s * s) / beta
                th = c[j] + d[j] * s
                g[j] = th  # theta for now; turned into R theta - r below
            gg = np.empty(n)
            for i in range(n):
                acc = -r[i]
                for j in range(n):
                    acc += R[i, j] * g[j]
                gg[i] = acc
            keep = 0
            for k in range(n):
                if lamR[k] > _RCOND * lmax:
                    keep += 1
            At = np.empty((keep, n))
            e = np.empty(keep)
            q = 0
            for k in range(n):
                if lamR[k] > _RCOND * lmax:
                    sq = math.sqrt(lamR[k])
                    acc = 0.0
                    for j in range(n):
                        At[q, j] = sq * Q[j, k]
                        acc += Q[j, k] * gg[j]
                    e[q] = acc / sq
                    q += 1
            G = np.empty((keep, keep))
            for a in range(keep):
                for b in range(a, keep):
                    acc = 0.0
                    for j in range(n):
                        acc += At[a, j] * w[j] * At[b, j]
                    G[a, b] = acc
                    G[b, a] = acc
            xi = np.empty(keep)
            exponential_solve(G, e, hs, xi)
            for j in range(n):
                acc = 0.0
                for a in range(keep):
                    acc += At[a, j] * xi[a]
                z[j] -= d[j] * acc
        # Exact filter update over the whole sub-step.
        _advance_filters(z, M, v, lam, hs, R, r)
        for i in range(n):
            for j in range(n):
                z[n + i * n + j] = R[i, j]
            z[n + n * n + i] = r[i]
    for k in range(z.shape[0]):
        if not math.isfinite(z[k]):
            return NONFINITE
    return OK
