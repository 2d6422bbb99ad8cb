"""Compiled step of the recommended estimator (:class:`~.recommended.BoxLeastSquares`).

Box-constrained exponentially forgetting least squares, advanced one proximal step per
sample, with a test that empties the memory when the parameters change. Every quantity
below is dimensionless or in seconds, so the step is unchanged when a parameter (with its
box) or an output is expressed in other units.

**Coordinates.** :math:`\\theta = c + D s`, :math:`s \\in [-1, 1]^n` (box centre ``c``,
half widths ``D``). Output :math:`i` is divided by a running scale :math:`\\sigma_i`:

.. math::

    \\tilde a_i = D A_i^\\top/\\sigma_i, \\qquad \\tilde y_i = (y_i - A_i c)/\\sigma_i ,

:math:`\\sigma_i^2` = the largest value so far of the time average since the start of
:math:`y_i^2 + \\|A_i D\\|^2`, each sample's contribution capped at :math:`F^2 = 100` times
the current :math:`\\sigma_i^2` (one outlier cannot freeze the scale; a quiet stretch
cannot shrink it and so inflate the normalised noise).

**Information** (a time integral, unit seconds), forgetting :math:`\\lambda = e^{-h/T}`:
:math:`R_k = \\sum_i R_{i,k}/\\sigma_i^2`, :math:`r_k = \\sum_i r_{i,k}/\\sigma_i^2` with
:math:`R_{i,k} = \\lambda R_{i,k-1} + h D A_i^\\top A_i D`,
:math:`r_{i,k} = \\lambda r_{i,k-1} + h D A_i^\\top (y_i - A_i c)` kept per output in the
output's own units, so that every past sample is weighted by the *current* scale (a scale
that grows during a start-up transient must not leave the first, noisy samples with a
larger weight), and :math:`W_k = \\lambda W_{k-1} + h` (memory filled so far).

**Estimate**: one proximal step on the box,

.. math::

    s_k = \\arg\\min_{s\\in[-1,1]^n} J_k(s) + \\tfrac{\\rho_k}{2}\\|s - s_{k-1}\\|^2,\\qquad
    J_k(s) = \\tfrac12 s^\\top R_k s - r_k^\\top s ,

:math:`\\rho_k = \\max(\\epsilon\\, m\\, W_k,\\ h\\hat\\sigma^2/\\delta^2)`, solved exactly by a
primal active-set method warm-started at :math:`s_{k-1}` (:func:`box_qp`).

**Change test.** The a-priori residual :math:`\\nu = \\tilde y - \\tilde A s_{k-1}` has
predicted covariance :math:`\\hat\\sigma^2 C`, :math:`C = I + h\\tilde A_F H_{FF}^{-1}\\tilde
A_F^\\top` (:math:`H = R + \\rho I` of the previous sample, free coordinates :math:`F`);
:math:`u = \\nu^\\top C^{-1}\\nu/m`. The noise level :math:`\\hat\\sigma^2` is a weighted mean of
:math:`u` (weight :math:`(1 + \\ell)^{-2}`, :math:`\\ell = \\mathrm{tr}(C - I)/m`), each term
clipped at the level white noise exceeds once in :math:`10^6` samples. An EWMA of
:math:`u` over a window of :math:`L = 10\\,\\hat\\tau` samples (:math:`\\hat\\tau` the residual's
correlation time from the lag-one autocorrelation of the standardised residuals, with a
prior of 100 white samples; at least 1) above
:math:`\\kappa\\hat\\sigma^2` (:math:`\\kappa = 10`) empties the information:
:math:`R, r, W \\leftarrow 0`; :math:`s` stays as the proximal anchor.

Layouts (offsets are computed by :func:`_offsets`):

``hp = [1/T, eps, sigma2_floor, kappa, window_factor, arm_dof, m, detect, clip_noise,
clip_detect, step_delta, scale_cap, c (n), d (n), lower (n), upper (n)]``

``z = [s (n), W, U, N_w, E, t_total, restarts, qp_iterations, r1_num, r1_den, E_long,
R_i (m n*n), r_i (m n), L (n*n), free (n), S (m), sigma2_scale (m), previous residual (m)]``
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .._numba_cache import invalidate_with_siblings
from ._kernels import NONFINITE, OK, WRONG_OUTPUTS, sample_is_finite
from ._kernels_ls import cholesky_factor_solve

# Cached functions here may inline code of any estimators/_*.py (see _numba_cache).
invalidate_with_siblings(__file__)

_jit = numba.njit(cache=True, fastmath=False, nogil=True)

__all__ = ["WRONG_OUTPUTS", "box_qp", "combined_information", "recommended_readout",
           "recommended_step", "state_size"]

# hp head
(HP_INV_MEMORY, HP_EPS, HP_FLOOR, HP_KAPPA, HP_WINDOW, HP_ARM, HP_OUTPUTS, HP_DETECT,
 HP_CLIP_NOISE, HP_CLIP_DETECT, HP_DELTA, HP_SCALE_CAP, HP_LONG, HP_KAPPA_LONG) = range(14)
HP_HEAD = 14

# scalars after s
(Z_W, Z_U, Z_NW, Z_E, Z_TIME, Z_RESTARTS, Z_QP_ITERATIONS, Z_R1_NUM, Z_R1_DEN,
 Z_E2) = range(10)
Z_SCALARS = 10


@_jit
def _offsets(n: int, m: int) -> tuple[int, int, int, int, int, int, int]:
    """Offsets of the per-output R_i (m n*n), r_i (m n), L, free mask, scale sums,
    scales and previous residuals."""
    o_R = n + Z_SCALARS
    o_r = o_R + m * n * n
    o_L = o_r + m * n
    o_F = o_L + n * n
    o_S = o_F + n
    return o_R, o_r, o_L, o_F, o_S, o_S + m, o_S + 2 * m


def state_size(n: int, m: int) -> int:
    """Length of the state for ``n`` parameters and ``m`` outputs."""
    return n + Z_SCALARS + m * (n * n + n) + n * n + n + 3 * m


# Largest pivot of H below which the proximal step is solved rescaled (recommended_step):
# 1e-15 of it, box_qp's pivot floor, must stay a normal number.
_TINY_PIVOT = 2.0**-900


@_jit
def combined_information(z: np.ndarray, n: int, m: int, R: np.ndarray, r: np.ndarray
                         ) -> None:
    """:math:`R = \\sum_i R_i/\\sigma_i^2`, :math:`r = \\sum_i r_i/\\sigma_i^2` (current scales)."""
    o_R, o_r, _, _, _, o_SIG, _ = _offsets(n, m)
    for j in range(n):
        r[j] = 0.0
        for q in range(n):
            R[j, q] = 0.0
    for i in range(m):
        sig2 = z[o_SIG + i]
        if not sig2 > 0.0:
            continue
        w = 1.0 / sig2
        base = o_R + i * n * n
        for j in range(n):
            for q in range(n):
                R[j, q] += w * z[base + j * n + q]
            r[j] += w * z[o_r + i * n + j]


@_jit
def recommended_readout(hp: np.ndarray, z: np.ndarray, theta: np.ndarray) -> None:
    """:math:`\\theta = c + D s`, clipped to the box against rounding."""
    n = theta.shape[0]
    o = HP_HEAD
    for j in range(n):
        th = hp[o + j] + hp[o + n + j] * z[j]
        theta[j] = min(max(th, hp[o + 2 * n + j]), hp[o + 3 * n + j])


@_jit
def _cholesky(M: np.ndarray, k: int, L: np.ndarray, floor: float) -> None:
    """Lower Cholesky factor of the leading ``k x k`` block of ``M`` into ``L``.

    A pivot below ``floor`` (rounding at the condition number the proximal weight
    allows) is raised to ``floor``: the factor then belongs to a matrix that differs from
    ``M`` by less than ``floor`` on that diagonal entry. Only the lower triangle of ``M``
    is read, column ``j`` only before ``L``'s column ``j`` is written, so ``M`` may be
    ``L`` itself (factored in place).
    """
    for j in range(k):
        acc = M[j, j]
        for p in range(j):
            acc -= L[j, p] * L[j, p]
        if not acc > floor:
            acc = floor
        djj = math.sqrt(acc)
        L[j, j] = djj
        # Four rows at a time: four independent sums, each in the order of the one-row
        # loop (so the same bits), hide the latency of the additions that bounds a
        # single dot product.
        i = j + 1
        while i + 3 < k:
            Lj = L[j]
            L0, L1, L2, L3 = L[i], L[i + 1], L[i + 2], L[i + 3]
            a0, a1, a2, a3 = M[i, j], M[i + 1, j], M[i + 2, j], M[i + 3, j]
            for p in range(j):
                ljp = Lj[p]
                a0 -= L0[p] * ljp
                a1 -= L1[p] * ljp
                a2 -= L2[p] * ljp
                a3 -= L3[p] * ljp
            L0[j] = a0 / djj
            L1[j] = a1 / djj
            L2[j] = a2 / djj
            L3[j] = a3 / djj
            i += 4
        while i < k:
            acc = M[i, j]
            for p in range(j):
                acc -= L[i, p] * L[j, p]
            L[i, j] = acc / djj
            i += 1
        for i in range(j):
            L[i, j] = 0.0


@_jit
def _factor_free(H: np.ndarray, idx: np.ndarray, k: int, L: np.ndarray, floor: float
                 ) -> None:
    """Cholesky factor of ``H[idx[:k]][:, idx[:k]]`` into the leading block of ``L``.

    With every coordinate free (the usual case) ``H`` is factored directly; otherwise the
    lower triangle of the free block is gathered into ``L`` and factored in place, so no
    work matrix is allocated per call.
    """
    n = H.shape[0]
    if k == n:
        _cholesky(H, k, L, floor)
        return
    for a in range(k):
        ha = H[idx[a]]
        for c_ in range(a + 1):
            L[a, c_] = ha[idx[c_]]
    _cholesky(L, k, L, floor)


@_jit
def box_qp(
    H: np.ndarray, g: np.ndarray, s: np.ndarray, free: np.ndarray, L: np.ndarray,
    idx: np.ndarray, max_iter: int,
) -> int:
    """Minimise :math:`\\tfrac12 s^\\top H s - g^\\top s` over :math:`[-1, 1]^n` in place.

    Primal active-set method (Nocedal & Wright, *Numerical Optimization*, Algorithm 16.3,
    for bounds), ``H`` symmetric positive definite. ``s`` must be feasible on entry;
    coordinates at a bound start in the working set. Each iteration minimises over the
    free coordinates with the others held; it then steps towards that minimiser as far
    as the box allows (adding the blocking bound to the working set) or, at the minimiser
    of the current face, releases the bound whose multiplier has the wrong sign. The
    objective never increases, so stopping at ``max_iter`` (degenerate cycling) still
    leaves a feasible point no worse than the start.

    On return ``free[j]`` is 1.0 for the free coordinates, ``idx[:k]`` lists them and
    ``L[:k, :k]`` is the Cholesky factor of ``H[free][:, free]``.

    Returns the number of iterations used.
    """
    n = s.shape[0]
    for j in range(n):
        free[j] = 0.0 if abs(s[j]) >= 1.0 else 1.0
    dmax = 0.0
    for j in range(n):
        dmax = max(dmax, H[j, j])
    floor = 1e-300 if dmax <= 0.0 else dmax * 1e-15
    tol = 1e-12 * dmax
    b = np.empty(n)
    it = 0
    while it < max_iter:
        it += 1
        k = 0
        for j in range(n):
            if free[j] == 1.0:
                idx[k] = j
                k += 1
        if k > 0:
            for a in range(k):
                ja = idx[a]
                acc = g[ja]
                if k < n:
                    for j in range(n):
                        if free[j] == 0.0:
                            acc -= H[ja, j] * s[j]
                b[a] = acc
            _factor_free(H, idx, k, L, floor)
            cholesky_factor_solve(L, k, b)
            alpha = 1.0
            block = -1
            for a in range(k):
                ja = idx[a]
                if b[a] > 1.0:
                    step = (1.0 - s[ja]) / (b[a] - s[ja])
                elif b[a] < -1.0:
                    step = (-1.0 - s[ja]) / (b[a] - s[ja])
                else:
                    continue
                if step < alpha:
                    alpha = step
                    block = ja
            if block >= 0:
                alpha = max(alpha, 0.0)
                for a in range(k):
                    ja = idx[a]
                    s[ja] += alpha * (b[a] - s[ja])
                s[block] = 1.0 if s[block] > 0.0 else -1.0
                free[block] = 0.0
                continue
            for a in range(k):
                s[idx[a]] = b[a]
        # At the minimiser of the current face: release the worst wrong-signed bound
        # (at +1 the bound is right when the gradient is <= 0, at -1 when it is >= 0).
        worst = -1
        worst_val = tol
        for j in range(n):
            if free[j] == 0.0:
                grad = -g[j]
                for p in range(n):
                    grad += H[j, p] * s[p]
                wrong = grad if s[j] > 0.0 else -grad
                if wrong > worst_val:
                    worst_val = wrong
                    worst = j
        if worst < 0:
            return it
        free[worst] = 1.0
    # Iteration cap: factor the final free block so that L matches ``free``.
    k = 0
    for j in range(n):
        if free[j] == 1.0:
            idx[k] = j
            k += 1
    _factor_free(H, idx, k, L, floor)
    return it


@_jit
def _empty_information(z: np.ndarray, n: int, m: int) -> None:
    o_R, o_r, _, _, _, _, _ = _offsets(n, m)
    for p in range(m * n * n):
        z[o_R + p] = 0.0
    for p in range(m * n):
        z[o_r + p] = 0.0
    z[n + Z_W] = 0.0
    z[n + Z_RESTARTS] += 1.0


@_jit
def recommended_step(
    hp: np.ndarray, z: np.ndarray, A: np.ndarray, y: np.ndarray, h: float
) -> int:
    """One sample held for ``h``: scales, change test, information, proximal box step."""
    if not sample_is_finite(A, y):
        return NONFINITE
    m, n = A.shape
    if m != int(hp[HP_OUTPUTS]):
        return WRONG_OUTPUTS
    o = HP_HEAD
    o_R, o_r, o_L, o_F, o_S, o_SIG, o_PREV = _offsets(n, m)
    sc = n
    lam = math.exp(-h * hp[HP_INV_MEMORY])

    # 1. Output scales and the normalised sample.
    z[sc + Z_TIME] += h
    tt = z[sc + Z_TIME]
    At = np.empty((m, n))
    yt = np.empty(m)
    for i in range(m):
        acc = y[i] * y[i]
        for j in range(n):
            ad = A[i, j] * hp[o + n + j]
            acc += ad * ad
        prev = z[o_SIG + i]
        if prev > 0.0:
            acc = min(acc, hp[HP_SCALE_CAP] * prev)
        z[o_S + i] += h * acc
        sig2 = max(prev, z[o_S + i] / tt)
        z[o_SIG + i] = sig2
        inv = 1.0 / math.sqrt(sig2) if sig2 > 0.0 else 0.0
        e = y[i]
        for j in range(n):
            e -= A[i, j] * hp[o + j]
            At[i, j] = A[i, j] * hp[o + n + j] * inv
        yt[i] = e * inv

    # 2. A-priori residual, its predicted covariance sigma^2 C and u = nu^T C^-1 nu / m.
    nu = np.empty(m)
    for i in range(m):
        acc = yt[i]
        for j in range(n):
            acc -= At[i, j] * z[j]
        nu[i] = acc
    k = 0
    idx = np.empty(n, dtype=np.int64)
    for j in range(n):
        if z[o_F + j] == 1.0:
            idx[k] = j
            k += 1
    X = np.empty((m, k))
    for i in range(m):
        # forward solve L x = a_F: then a_F^T H_FF^-1 a_F' = x^T x'
        for a in range(k):
            acc = At[i, idx[a]]
            for p in range(a):
                acc -= z[o_L + a * n + p] * X[i, p]
            X[i, a] = acc / z[o_L + a * n + a]
    C = np.empty((m, m))
    lev = 0.0
    for i in range(m):
        for q in range(i, m):
            acc = 0.0
            for a in range(k):
                acc += X[i, a] * X[q, a]
            C[i, q] = h * acc
            C[q, i] = h * acc
        lev += C[i, i]
        C[i, i] += 1.0
    lev /= m
    # With a leverage beyond 1e12 (no information yet in the directions of this sample)
    # the residual is the distance from the proximal anchor, not noise, and C can no longer
    # be factored to any digit: such a sample is no evidence for the noise level or the test.
    informative = lev < 1e12
    u = 0.0
    if informative:
        Lc = np.empty((m, m))
        _cholesky(C, m, Lc, 1e-300)
        w = np.empty(m)
        for i in range(m):
            w[i] = nu[i]
        cholesky_factor_solve(Lc, m, w)
        for i in range(m):
            u += nu[i] * w[i]
        u /= m

    # 3. Noise level, residual correlation time and the change test.
    NW = z[sc + Z_NW]
    armed = m * NW >= hp[HP_ARM]
    sigma2 = max(z[sc + Z_U] / NW, hp[HP_FLOOR]) if armed else math.inf
    # Lag-one autocorrelation of the standardised residuals (clipped at the alarm level),
    # with a prior of ARM_DOF white samples in the denominator: residuals far below the
    # noise level (exact data at the floor) then read as white, and the first residuals
    # of a change cannot by themselves turn the estimate to "fully correlated".
    num = 0.0
    den = 0.0
    if informative and armed:
        clip_r = math.sqrt(hp[HP_CLIP_NOISE])
        inv_sd = 1.0 / math.sqrt(sigma2)
        for i in range(m):
            e0 = min(max(nu[i] * inv_sd, -clip_r), clip_r)
            num += e0 * z[o_PREV + i]
            den += e0 * e0
            z[o_PREV + i] = e0
    z[sc + Z_R1_NUM] = lam * z[sc + Z_R1_NUM] + num
    z[sc + Z_R1_DEN] = lam * z[sc + Z_R1_DEN] + den
    r1 = z[sc + Z_R1_NUM] / (z[sc + Z_R1_DEN] + hp[HP_ARM])
    r1 = min(max(r1, 0.0), 1.0 - 1e-4)
    window = hp[HP_WINDOW] * (1.0 + r1) / (1.0 - r1)
    if informative and armed:
        # Two windows: ten correlation times against kappa (large changes, fast) and a
        # hundred against kappa_long (smaller but lasting rises).
        uc = min(u, hp[HP_CLIP_DETECT] * sigma2)
        a1 = 1.0 / window
        a2 = 1.0 / (hp[HP_LONG] * window)
        z[sc + Z_E] = (1.0 - a1) * z[sc + Z_E] + a1 * uc
        z[sc + Z_E2] = (1.0 - a2) * z[sc + Z_E2] + a2 * uc
        filled = m * z[sc + Z_W] / h
        alarm = (filled >= window and z[sc + Z_E] > hp[HP_KAPPA] * sigma2) or (
            filled >= hp[HP_LONG] * window and z[sc + Z_E2] > hp[HP_KAPPA_LONG] * sigma2)
        if hp[HP_DETECT] != 0.0 and alarm:
            _empty_information(z, n, m)
            z[sc + Z_E] = sigma2
            z[sc + Z_E2] = sigma2
        u = min(u, hp[HP_CLIP_NOISE] * sigma2)
    elif informative:
        z[sc + Z_E] = u
        z[sc + Z_E2] = u
    wt = 1.0 / ((1.0 + lev) * (1.0 + lev)) if informative else 0.0
    z[sc + Z_U] = lam * z[sc + Z_U] + wt * u
    z[sc + Z_NW] = lam * NW + wt

    # 4. Information with forgetting, per output and in the output's own units (so that
    #    every past sample of output i is weighted by the current 1/sigma_i^2), fused with
    #    its combination (5.) into H = sum_i R_i/sigma_i^2 + rho I and g: one pass over the
    #    m n^2 stored entries instead of five (forgetting, rank update, mirror, combination,
    #    finiteness check). R_i is symmetric, so its entry (j, q) below the diagonal is the
    #    mirror of (q, j): lam R_i[q, j] + (a'_q A_ij) D_j with a'_q = h A_iq D_q, computed
    #    here with the same operations in the same order, hence to the last bit the copy
    #    that the upper triangle used to be mirrored into (and read row by row).
    W = lam * z[sc + Z_W] + h
    z[sc + Z_W] = W
    rho = hp[HP_EPS] * m * W
    if armed:
        rho = max(rho, h * sigma2 / (hp[HP_DELTA] * hp[HP_DELTA]))
    H = np.zeros((n, n))
    g = np.zeros(n)
    # Work vectors of 5. lent to this pass (fewer allocations, which matter at small n):
    # s holds h D A_i^T, free sums 0 x (every stored entry) per column, NaN exactly when
    # one is not finite, without a loop-carried test in the inner loop.
    s = np.empty(n)
    free = np.zeros(n)
    ah = s
    bad = free
    for i in range(m):
        base = o_R + i * n * n
        ey = y[i]
        for j in range(n):
            ey -= A[i, j] * hp[o + j]
        for j in range(n):
            ah[j] = h * A[i, j] * hp[o + n + j]
        sig2 = z[o_SIG + i]
        weighted = sig2 > 0.0
        wi = 1.0 / sig2 if weighted else 0.0
        for j in range(n):
            aj = ah[j]
            Aij = A[i, j]
            dj = hp[o + n + j]
            Rj = z[base + j * n: base + (j + 1) * n]
            Hj = H[j]
            for q in range(j):
                Rj[q] = lam * Rj[q] + ah[q] * Aij * dj
            for q in range(j, n):
                Rj[q] = lam * Rj[q] + aj * A[i, q] * hp[o + n + q]
            if weighted:
                for q in range(n):
                    Hj[q] += wi * Rj[q]
            for q in range(n):
                bad[q] += 0.0 * Rj[q]
            rr = lam * z[o_r + i * n + j] + aj * ey
            z[o_r + i * n + j] = rr
            if weighted:
                g[j] += wi * rr
    check = 0.0
    for q in range(n):
        check += bad[q]
    if not math.isfinite(check):
        return NONFINITE

    # 5. Proximal step on the box.
    for j in range(n):
        H[j, j] += rho
        s[j] = min(max(z[j], -1.0), 1.0)
        g[j] += rho * s[j]
    # Samples held for a subnormal time (h ~ 5e-324) as the first of a record leave every
    # entry of H and g subnormal: box_qp's pivot floor (1e-15 of the largest pivot) then
    # underflows to 0 and its Cholesky factor divides 0 by 0. The minimiser of
    # s'Hs/2 - g's is the same for H, g scaled alike, so such a problem is solved scaled by
    # an even power of two (exact) and its factor stored scaled back by the square root of
    # that power (exact too, and ~sqrt(h), far from underflow). Such a sample carries
    # ~0 information and moves the estimate by ~0, as the mathematics says it should;
    # problems of any usual scale skip this branch and keep their bits.
    unscale = 1.0
    dmax = 0.0
    for j in range(n):
        dmax = max(dmax, H[j, j])
    if 0.0 < dmax < _TINY_PIVOT:
        half_exp = -math.frexp(dmax)[1] // 2
        up = math.ldexp(1.0, half_exp)  # applied twice: 2**(2 half_exp) may overflow
        for j in range(n):
            g[j] = g[j] * up * up
            for q in range(n):
                H[j, q] = H[j, q] * up * up
        unscale = math.ldexp(1.0, -half_exp)
    L = np.empty((n, n))
    z[sc + Z_QP_ITERATIONS] = box_qp(H, g, s, free, L, idx, 4 * n + 10)
    k = 0
    for j in range(n):
        z[j] = min(max(s[j], -1.0), 1.0)
        z[o_F + j] = free[j]
        if free[j] == 1.0:
            k += 1
    # Only the leading k x k block is the factor of H_FF (earlier iterations of the
    # active-set method may have left larger factors behind).
    for j in range(k):
        for q in range(k):
            z[o_L + j * n + q] = L[j, q] * unscale
        for q in range(k, n):
            z[o_L + j * n + q] = 0.0
    for p in range(o_L + k * n, o_L + n * n):
        z[p] = 0.0
    # Every entry but the per-output information (checked above).
    for p in range(o_R):
        if not math.isfinite(z[p]):
            return NONFINITE
    for p in range(o_r, z.shape[0]):
        if not math.isfinite(z[p]):
            return NONFINITE
    return OK


@_jit
def box_qp_reference(H: np.ndarray, g: np.ndarray, s0: np.ndarray) -> np.ndarray:
    """:func:`box_qp` from ``s0`` with fresh work arrays (for tests)."""
    n = s0.shape[0]
    s = s0.copy()
    free = np.empty(n)
    L = np.zeros((n, n))
    idx = np.empty(n, dtype=np.int64)
    box_qp(H, g, s, free, L, idx, 4 * n + 10)
    return s
