"""Compiled steps of the least-squares family and of the normalised gradient.

Same contract as `hopfield_id.estimators._kernels`: ``step(hp, z, A, y, h) -> status``
updates the flat state ``z`` in place from one sample ``(A, y)`` held for ``h``.

Matrices live in the state row-major and flattened (``P[i, j] = z[off + i*n + j]``) so a
state is always a 1-D float vector that batches, checkpoints and ``numpy.save`` handle.

A sample with several outputs (``m > 1``) is processed row by row. For the information
form of least squares, $P^{-1} \\leftarrow \\lambda P^{-1} + A^\\top W A$ with
diagonal $W$, forgetting once and then adding one row at a time is algebraically
identical to the joint update, and each row needs only a scalar division (no m x m solve).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .._numba_cache import invalidate_with_siblings
from ._kernels import NONFINITE, OK, phi_gain, sample_is_finite

# Cached functions here may inline code of any estimators/_*.py (see _numba_cache).
invalidate_with_siblings(__file__)

_jit = numba.njit(cache=True, fastmath=False, nogil=True)

# Relative eigenvalue threshold below which a direction counts as unexcited (sliding
# window): ~1e4 * eps keeps the pseudo-inverse away from rounding noise.
_RCOND = 1e-12
# Pivot threshold of the Cholesky shortcut (squared-condition scale: 1e-8 relative pivot
# ~ condition number 1e8 of R, where normal equations still give ~8 digits).
_RCOND_CHOL = 1e-8


@_jit
def theta_readout(hp: np.ndarray, z: np.ndarray, theta: np.ndarray) -> None:
    """Every estimator of this module keeps the estimate in ``z[:n]``."""
    for j in range(theta.shape[0]):
        theta[j] = z[j]


#: ``row_update`` status: :math:`s \le 0`, P lost positive definiteness through
#: rounding; nothing was changed (the caller resets P).
P_INDEFINITE = -1


@_jit
def row_update(z: np.ndarray, a: np.ndarray, yi: float, g: np.ndarray,
               inv_weight: float) -> int:
    r"""Add one row ``(a, yi)`` with weight ``1/inv_weight`` (``g``: work array of n).

    With $g = P a$, $s = \rho + a^\top g$ ($\rho$ = ``inv_weight``):
    $\hat\theta \mathrel{+}= g\,(y - a^\top\hat\theta)/s$,
    $P \mathrel{-}= g g^\top / s$. Only the upper triangle is computed and mirrored,
    so P stays exactly symmetric in floating point.

    Returns `NONFINITE` when $s$ overflows (huge data: the gain $g/s$
    would round to zero and the row would be dropped without a word),
    `P_INDEFINITE` when $s \le 0$, else `OK`.
    """
    n = a.shape[0]
    s = inv_weight
    e = yi
    for r in range(n):
        acc = 0.0
        for j in range(n):
            acc += z[n + r * n + j] * a[j]
        g[r] = acc
        s += a[r] * acc
        e -= a[r] * z[r]
    if not math.isfinite(s):
        return NONFINITE
    if not s > 0.0:
        return P_INDEFINITE
    ge = e / s
    for r in range(n):
        z[r] += g[r] * ge
    for r in range(n):
        gr = g[r] / s
        for j in range(r, n):
            v = z[n + r * n + j] - gr * g[j]
            z[n + r * n + j] = v
            z[n + j * n + r] = v
    return OK


@_jit
def _weighted_rows(z: np.ndarray, A: np.ndarray, y: np.ndarray, inv_weight: float) -> int:
    """Add the rows of ``(A, y)`` with weight ``1/inv_weight``, one `row_update`
    each; a row that finds P indefinite ends the sample (the caller resets P)."""
    m, n = A.shape
    g = np.empty(n)
    for i in range(m):
        status = row_update(z, A[i], y[i], g, inv_weight)
        if status == P_INDEFINITE:
            return OK
        if status != OK:
            return status
    return OK


@_jit
def _scale_covariance(z: np.ndarray, n: int, factor: float) -> None:
    for k in range(n * n):
        z[n + k] *= factor


@_jit
def _trace(z: np.ndarray, n: int) -> float:
    t = 0.0
    for j in range(n):
        t += z[n + j * n + j]
    return t


@_jit
def _guard_covariance(z: np.ndarray, n: int, P0: np.ndarray, bound: float) -> None:
    """Covariance reset when P is no longer positive (rounding after long forgetting),
    then the trace bound against windup."""
    bad = False
    for j in range(n):
        d = z[n + j * n + j]
        if not (d > 0.0 and math.isfinite(d)):
            bad = True
    if bad:
        for k in range(n * n):
            z[n + k] = P0[k]
        return
    tr = _trace(z, n)
    if tr > bound:
        _scale_covariance(z, n, bound / tr)


@_jit
def _finite(z: np.ndarray) -> bool:
    for k in range(z.shape[0]):
        if not math.isfinite(z[k]):
            return False
    return True


# -- RLS with exponential forgetting ------------------------------------------------------
# hp = [lambda, trace_bound (inf = none), P0 (n*n)];  z = [theta (n), P (n*n)]


@_jit
def rls_step(hp: np.ndarray, z: np.ndarray, A: np.ndarray, y: np.ndarray, h: float) -> int:
    """$P \\leftarrow P/\\lambda$, then one unit-weight row update per output."""
    if not sample_is_finite(A, y):
        return NONFINITE
    n = A.shape[1]
    _scale_covariance(z, n, 1.0 / hp[0])
    if _weighted_rows(z, A, y, 1.0) != OK:
        return NONFINITE
    _guard_covariance(z, n, hp[2:], hp[1])
    return OK if _finite(z) else NONFINITE


# -- Kalman filter, random-walk parameters -----------------------------------------------
# hp = [R2, R1 (n*n)];  z = [theta (n), P (n*n)]   (P is the a-priori covariance)


@_jit
def kalman_step(hp: np.ndarray, z: np.ndarray, A: np.ndarray, y: np.ndarray, h: float) -> int:
    """Measurement update with noise ``R2`` per output, then the time update ``P += R1``."""
    if not sample_is_finite(A, y):
        return NONFINITE
    n = A.shape[1]
    if _weighted_rows(z, A, y, hp[0]) != OK:
        return NONFINITE
    for k in range(n * n):
        z[n + k] += hp[1 + k]
    return OK if _finite(z) else NONFINITE


# -- normalised gradient (NLMS) ----------------------------------------------------------
# hp = [gamma, bias];  z = theta


@_jit
def nlms_step(hp: np.ndarray, z: np.ndarray, A: np.ndarray, y: np.ndarray, h: float) -> int:
    """$\\hat\\theta \\mathrel{+}= \\gamma A^\\top e/(b + \\|A\\|_F^2)$."""
    if not sample_is_finite(A, y):
        return NONFINITE
    m, n = A.shape
    norm = hp[1]
    for i in range(m):
        for j in range(n):
            norm += A[i, j] * A[i, j]
    if not math.isfinite(norm):
        # The step gain would round to zero and the sample would be dropped silently.
        return NONFINITE
    c = hp[0] / norm
    for i in range(m):
        e = y[i]
        for j in range(n):
            e -= A[i, j] * z[j]
        for j in range(n):
            z[j] += c * A[i, j] * e
    return OK if _finite(z) else NONFINITE


# -- sliding-window least squares --------------------------------------------------------
# hp = [L];  z = [theta (n), count, head, since_refresh, Rsum (npk), rsum (n),
#                 ring buffer L x (npk + n)]     npk = n (n + 1) / 2 (packed upper triangle)


@_jit
def _pack_index(n: int, r: int, j: int) -> int:
    # Row-major packed upper triangle, r <= j.
    return r * n - (r * (r - 1)) // 2 + (j - r)


@_jit
def _cholesky_solve(R: np.ndarray, b: np.ndarray) -> bool:
    """Solve ``R x = b`` in place of ``b`` by an unpivoted Cholesky factorisation.

    Returns False (``b`` then undefined) when a pivot falls below ``_RCOND_CHOL`` times
    the largest diagonal entry, i.e. R is singular or too ill-conditioned for this
    shortcut; the caller then uses the eigen-decomposition.
    """
    n = b.shape[0]
    dmax = 0.0
    for j in range(n):
        dmax = max(dmax, R[j, j])
    if not dmax > 0.0:
        return False
    Lc = np.zeros((n, n))
    for j in range(n):
        acc = R[j, j]
        for k in range(j):
            acc -= Lc[j, k] * Lc[j, k]
        if not acc > _RCOND_CHOL * dmax:
            return False
        d = math.sqrt(acc)
        Lc[j, j] = d
        for i in range(j + 1, n):
            acc = R[i, j]
            for k in range(j):
                acc -= Lc[i, k] * Lc[j, k]
            Lc[i, j] = acc / d
    cholesky_factor_solve(Lc, n, b)
    return True


@_jit
def cholesky_factor_solve(L: np.ndarray, k: int, b: np.ndarray) -> None:
    """Solve ``L L^T x = b`` in place of ``b`` (the leading ``k x k`` block of the lower
    factor ``L``): forward, then backward substitution."""
    for i in range(k):
        acc = b[i]
        for p in range(i):
            acc -= L[i, p] * b[p]
        b[i] = acc / L[i, i]
    for i in range(k - 1, -1, -1):
        acc = b[i]
        for p in range(i + 1, k):
            acc -= L[p, i] * b[p]
        b[i] = acc / L[i, i]


@_jit
def window_step(hp: np.ndarray, z: np.ndarray, A: np.ndarray, y: np.ndarray, h: float) -> int:
    """Least squares over the last ``L`` samples through a ring buffer of their normal
    equations; the sums are rebuilt from the buffer every ``L`` samples so that add/remove
    rounding cannot accumulate."""
    if not sample_is_finite(A, y):
        return NONFINITE
    m, n = A.shape
    L = int(hp[0])
    npk = n * (n + 1) // 2
    w = npk + n
    o_sum = n + 3
    o_buf = o_sum + w
    count = int(z[n])
    head = int(z[n + 1])
    since = int(z[n + 2])
    slot = o_buf + head * w
    if count == L:
        for k in range(w):
            z[o_sum + k] -= z[slot + k]
    else:
        count += 1
    # This sample's contribution A^T A (packed) and A^T y.
    for r in range(n):
        for j in range(r, n):
            acc = 0.0
            for i in range(m):
                acc += A[i, r] * A[i, j]
            z[slot + _pack_index(n, r, j)] = acc
        acc = 0.0
        for i in range(m):
            acc += A[i, r] * y[i]
        z[slot + npk + r] = acc
    for k in range(w):
        z[o_sum + k] += z[slot + k]
    head = (head + 1) % L
    since += 1
    if since >= L:
        since = 0
        for k in range(w):
            acc = 0.0
            for q in range(count):
                acc += z[o_buf + q * w + k]
            z[o_sum + k] = acc
    z[n] = count
    z[n + 1] = head
    z[n + 2] = since
    R = np.empty((n, n))
    res = np.empty(n)
    for r in range(n):
        for j in range(r, n):
            v = z[o_sum + _pack_index(n, r, j)]
            R[r, j] = v
            R[j, r] = v
    for r in range(n):
        acc = z[o_sum + npk + r]
        for j in range(n):
            acc -= R[r, j] * z[j]
        res[r] = acc
    if not (_finite(res) and _finite(R.ravel())):
        # Overflowed normal equations: eigh would raise on them.
        return NONFINITE
    if _cholesky_solve(R, res):
        # Well-conditioned window (the usual case): theta += R^{-1}(r - R theta) without
        # an eigen-decomposition.
        for j in range(n):
            z[j] += res[j]
        return OK if _finite(z) else NONFINITE
    lam, Q = np.linalg.eigh(R)
    lmax = lam[n - 1]
    if not lmax > 0.0:
        return OK  # nothing excited in the window: keep the estimate
    # theta += R^+ (r - R theta): the window's LS solution when R is regular, and the
    # smallest change that fits the window in the excited directions otherwise.
    for k in range(n):
        if lam[k] > _RCOND * lmax:
            c = 0.0
            for j in range(n):
                c += Q[j, k] * res[j]
            c /= lam[k]
            for j in range(n):
                z[j] += Q[j, k] * c
    return OK if _finite(z) else NONFINITE


# -- continuous-time least squares with forgetting (Slotine & Li 8.7) --------------------
# hp = [mode (0 exponential, 1 bounded gain), lambda0, bound, P0 (n*n)]
# z = [theta (n), P (n*n)]
# mode 0: bound = trace bound (inf = none); mode 1: bound = k0 of lambda = l0 (1 - tr P/k0)


@_jit
def continuous_ls_step(
    hp: np.ndarray, z: np.ndarray, A: np.ndarray, y: np.ndarray, h: float
) -> int:
    """Exact solution over a held sample of $\\dot\\theta = PA^\\top(y - A\\theta)$,
    $\\tfrac{d}{dt}P^{-1} = -\\lambda P^{-1} + A^\\top A$ for constant
    $\\lambda$: $P^{-1}(h) = e^{-\\lambda h}P^{-1} + \\varphi A^\\top A$ and
    $\\theta(h) = \\theta + \\varphi P(h)A^\\top(y - A\\theta)$ with
    $\\varphi = (1 - e^{-\\lambda h})/\\lambda$, i.e. an RLS step with forgetting
    factor $e^{-\\lambda h}$ and sample weight $\\varphi$."""
    if not sample_is_finite(A, y):
        return NONFINITE
    n = A.shape[1]
    lam = hp[1]
    bound = hp[2]
    if hp[0] == 1.0:
        tr = _trace(z, n)
        lam = hp[1] * (1.0 - tr / bound)
        if lam < 0.0:
            lam = 0.0
        # lambda is held over the sample; cap it so the free growth e^{lambda h} tr P
        # cannot cross k0 (the data term only shrinks P), keeping tr P <= k0 exactly.
        if lam > 0.0 and tr > 0.0:
            cap = math.log(bound / tr) / h
            if cap < lam:
                lam = max(cap, 0.0)
    _scale_covariance(z, n, math.exp(lam * h))
    if _weighted_rows(z, A, y, 1.0 / phi_gain(lam, h)) != OK:
        return NONFINITE
    _guard_covariance(z, n, hp[3:], bound)
    return OK if _finite(z) else NONFINITE
