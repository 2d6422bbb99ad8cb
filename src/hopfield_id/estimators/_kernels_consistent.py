r"""Compiled pieces of the physically consistent estimator
([`consistent`][hopfield_id.estimators.consistent]).

The estimate minimises, over full link parameters and friction,

$$
F(\theta) = \tfrac12\theta^\top H\theta - g^\top\theta
  + \gamma\sum_b \big[-\log\det J_b(\theta) + \operatorname{tr}(J_b^{0\,-1}J_b(\theta))\big]
  + \gamma\sum_{j\in\mathcal B} D_{\phi}(\theta_j \,\|\, \theta^0_j)
  + \tfrac\gamma2\sum_{j\in\mathcal F}(\theta_j - \theta^0_j)^2,
$$

with $H = \sum_k \lambda^{N-k}A_k^\top W A_k$, $g = \sum_k \lambda^{N-k}A_k^\top W y_k$,
$J_b$ the 4 × 4 pseudo-inertia of body $b$ (linear in its 10 parameters),
$J_b^0$ its prior, and $D_\phi$ the Bregman divergence of the log barrier
$\phi(x) = -\log(x-\ell) - \log(u-x)$ of a bounded coordinate. Both regularisers are
Bregman divergences of barriers of the feasible set, centred at the prior: they vanish with
zero gradient at the prior and are infinite outside the set, so every iterate of a damped
Newton method that starts inside stays inside ($J_b \succ 0$, $\ell < \theta_j < u$).
The coordinates $\mathcal F$ that are neither in a body nor bounded (a friction
offset) get the quadratic prior of the same weight, so that $F$ is strictly convex
in every direction, excited or not.
The log-det divergence is the entropic prior of Lee, Wensing and Park (2020).

Pseudo-inertia of $\pi = (m, h_x, h_y, h_z, I_{xx}, I_{xy}, I_{yy}, I_{xz}, I_{yz}, I_{zz})$
(Pinocchio's order, inertia about the body frame's origin):
$J = \begin{bmatrix}\tfrac12\operatorname{tr}(I)\mathbf 1 - I & h\\ h^\top & m\end{bmatrix}$.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .._numba_cache import invalidate_with_siblings
from ._kernels_ls import cholesky_factor_solve

# Cached functions here may inline code of any estimators/_*.py (see _numba_cache).
invalidate_with_siblings(__file__)

__all__ = ["accumulate", "accumulation_fits", "detect_change", "newton_solve", "objective",
           "pseudo_inertia_basis", "run_samples", "run_samples_detect", "step_sample"]

_jit = nb.njit(cache=True, fastmath=False, nogil=True)

#: Relative size of the Newton decrement, against :math:`\gamma + |F|`, below which it is
#: the rounding of :math:`F` (about 500 units in the last place) and the solve stops. The
#: prior weight :math:`\gamma` (in the units of :math:`F`) is the floor, not 1: the test
#: then means the same for a record in any units (a fixed floor of 1 would stop a record in
#: units 10^-8 times smaller at once, at the prior).
ROUNDING = 1e-13
#: Relative decrement below which a feasible full Newton step is accepted as it is.
QUADRATIC = 1e-8


def pseudo_inertia_basis() -> np.ndarray:
    """``E`` of shape (10, 4, 4) with $J(\\pi) = \\sum_k \\pi_k E_k$."""
    E = np.zeros((10, 4, 4))
    E[0, 3, 3] = 1.0
    for k, i in ((1, 0), (2, 1), (3, 2)):
        E[k, i, 3] = E[k, 3, i] = 1.0
    # diagonal of ½tr(I)·1 − I
    E[4, 0, 0], E[4, 1, 1], E[4, 2, 2] = -0.5, 0.5, 0.5
    E[6, 0, 0], E[6, 1, 1], E[6, 2, 2] = 0.5, -0.5, 0.5
    E[9, 0, 0], E[9, 1, 1], E[9, 2, 2] = 0.5, 0.5, -0.5
    for k, (i, j) in ((5, (0, 1)), (7, (0, 2)), (8, (1, 2))):
        E[k, i, j] = E[k, j, i] = -1.0
    return E


@_jit
def _pseudo(theta: np.ndarray, idx: np.ndarray, E: np.ndarray) -> np.ndarray:
    J = np.zeros((4, 4))
    for k in range(10):
        v = theta[idx[k]]
        if v != 0.0:
            J += v * E[k]
    return J


@_jit
def _chol4(J: np.ndarray) -> tuple[bool, np.ndarray]:
    # Cholesky of a 4 × 4 matrix, False if not positive definite.
    L = np.zeros((4, 4))
    for i in range(4):
        for j in range(i + 1):
            s = J[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                if not s > 0.0:
                    return False, L
                L[i, i] = np.sqrt(s)
            else:
                L[i, j] = s / L[j, j]
    return True, L


@_jit
def accumulate(H: np.ndarray, g: np.ndarray, A: np.ndarray, y: np.ndarray, w: np.ndarray,
               forget: float) -> None:
    """$H \\leftarrow \\lambda H + A^\\top W A$,
    $g \\leftarrow \\lambda g + A^\\top W y$."""
    m, n = A.shape
    if forget != 1.0:
        H *= forget
        g *= forget
    Aw = np.empty((m, n))
    for i in range(m):
        for j in range(n):
            Aw[i, j] = w[i] * A[i, j]
    H += Aw.T @ A
    g += Aw.T @ y


@_jit
def accumulation_fits(H: np.ndarray, g: np.ndarray, A: np.ndarray, y: np.ndarray,
                      w: np.ndarray, forget: float) -> bool:
    """Whether [`accumulate`][hopfield_id.estimators._kernels_consistent.accumulate] keeps
    $H$ and $g$ finite: the diagonal of $H$ and $g$ are checked, which bounds every
    entry (term by term $|w a_i a_j| \\le w(a_i^2 + a_j^2)/2$)."""
    m, n = A.shape
    for j in range(n):
        d = forget * H[j, j]
        e = forget * g[j]
        for i in range(m):
            d += w[i] * A[i, j] * A[i, j]
            e += w[i] * A[i, j] * y[i]
        if not (math.isfinite(d) and math.isfinite(e)):
            return False
    return True


@_jit
def objective(theta: np.ndarray, H: np.ndarray, g: np.ndarray, bodies: np.ndarray,
              E: np.ndarray, J0inv: np.ndarray, lower: np.ndarray, upper: np.ndarray,
              phi0: np.ndarray, dphi0: np.ndarray, prior: np.ndarray, free: np.ndarray,
              weight: float) -> float:
    """$F(\\theta)$ up to a constant, ``inf`` outside the feasible set."""
    f = 0.5 * (theta @ (H @ theta)) - g @ theta
    for b in range(bodies.shape[0]):
        J = _pseudo(theta, bodies[b], E)
        ok, L = _chol4(J)
        if not ok:
            return np.inf
        logdet = 0.0
        for i in range(4):
            logdet += 2.0 * np.log(L[i, i])
        f += weight * (-logdet + np.sum(J0inv[b] * J))
    for j in range(theta.size):
        lo, hi = lower[j], upper[j]
        if lo == -np.inf and hi == np.inf:
            if free[j]:
                f += 0.5 * weight * (theta[j] - prior[j]) ** 2
            continue
        x = theta[j]
        if not (lo < x < hi):
            return np.inf
        phi = 0.0
        if lo > -np.inf:
            phi -= np.log(x - lo)
        if hi < np.inf:
            phi -= np.log(hi - x)
        f += weight * (phi - phi0[j] - dphi0[j] * (x - prior[j]))
    return f


@_jit
def _inverse4(L: np.ndarray) -> np.ndarray:
    # (L L^T)^{-1} from the Cholesky factor of a 4 × 4 matrix.
    Li = np.zeros((4, 4))
    for j in range(4):
        Li[j, j] = 1.0 / L[j, j]
        for i in range(j + 1, 4):
            s = 0.0
            for k in range(j, i):
                s -= L[i, k] * Li[k, j]
            Li[i, j] = s / L[i, i]
    return Li.T @ Li


@_jit
def _cholesky_into(M: np.ndarray, L: np.ndarray, shift: float) -> bool:
    # Lower Cholesky factor of M + shift·I into L; False if not positive definite.
    n = M.shape[0]
    for j in range(n):
        s = M[j, j] + shift
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return False
        d = np.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, n):
            t = M[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / d
    return True


@_jit
def _shifted_cholesky(M: np.ndarray, L: np.ndarray) -> np.ndarray:
    """Cholesky factor of the Newton matrix, shifted by the smallest multiple of the
    identity (from 1e-14 of its largest diagonal, times 10) that makes it numerically
    positive definite. The matrix is positive definite in exact arithmetic; the shift only
    guards rounding when the data's information dwarfs the prior's, and it changes the
    path of Newton's method, not the minimiser it converges to."""
    if _cholesky_into(M, L, 0.0):
        return L
    top = 0.0
    for i in range(M.shape[0]):
        top = max(top, abs(M[i, i]))
    shift = 1e-14 * top
    while not _cholesky_into(M, L, shift):
        shift *= 10.0
        if not (0.0 < shift < np.inf):
            # A matrix with a non-finite entry: no shift helps; NaN makes the Newton step
            # fail its line search, so the solve ends (bounded) with a NaN decrement.
            L[:, :] = np.nan
            return L
    return L


@_jit
def newton_solve(theta: np.ndarray, H: np.ndarray, g: np.ndarray, bodies: np.ndarray,
                 E: np.ndarray, J0inv: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                 phi0: np.ndarray, dphi0: np.ndarray, prior: np.ndarray, free: np.ndarray,
                 weight: float, tol: float, max_iter: int) -> tuple[int, float]:
    """Damped Newton on $F$ from a feasible ``theta`` (updated in place).

    Stops when half the squared Newton decrement,
    $\\tfrac12\\Delta^\\top\\nabla^2F\\,\\Delta$, which estimates
    $F(\\theta) - \\min F$ near the optimum, is at most ``tol``. Returns the
    iteration count and the last half decrement (``inf`` if ``theta`` is not feasible).
    """
    n = theta.size
    n_b = bodies.shape[0]
    dec = np.inf
    grad = np.empty(n)
    hess = np.empty((n, n))
    step = np.empty(n)
    trial = np.empty(n)
    P = np.empty((10, 4, 4))
    work = np.empty((n, n))
    f0 = objective(theta, H, g, bodies, E, J0inv, lower, upper, phi0, dphi0, prior, free, weight)
    if f0 == np.inf:
        return 0, dec
    for it in range(max_iter):
        grad[:] = H @ theta - g
        hess[:, :] = H
        for b in range(n_b):
            idx = bodies[b]
            _, Lj = _chol4(_pseudo(theta, idx, E))  # feasible: the factor exists
            Jinv = _inverse4(Lj)
            for k in range(10):
                P[k] = Jinv @ E[k]
            for k in range(10):
                tk = P[k, 0, 0] + P[k, 1, 1] + P[k, 2, 2] + P[k, 3, 3]
                grad[idx[k]] += weight * (np.sum(J0inv[b] * E[k]) - tk)
                for m in range(k, 10):
                    s = 0.0
                    for i in range(4):
                        for j in range(4):
                            s += P[k, i, j] * P[m, j, i]
                    hess[idx[k], idx[m]] += weight * s
                    if m != k:
                        hess[idx[m], idx[k]] += weight * s
        for j in range(n):
            lo, hi = lower[j], upper[j]
            if lo == -np.inf and hi == np.inf:
                if free[j]:
                    grad[j] += weight * (theta[j] - prior[j])
                    hess[j, j] += weight
                continue
            x = theta[j]
            d1, d2 = 0.0, 0.0
            if lo > -np.inf:
                d1 -= 1.0 / (x - lo)
                d2 += 1.0 / (x - lo) ** 2
            if hi < np.inf:
                d1 += 1.0 / (hi - x)
                d2 += 1.0 / (hi - x) ** 2
            grad[j] += weight * (d1 - dphi0[j])
            hess[j, j] += weight * d2
        L = _shifted_cholesky(hess, work)
        for i in range(n):
            grad[i] = -grad[i]
        step[:] = grad
        cholesky_factor_solve(L, n, step)
        dec = 0.5 * (grad @ step)
        # Below ROUNDING·|F| the decrement is rounding noise of F itself.
        if dec <= tol or dec <= ROUNDING * (weight + abs(f0)):
            return it, dec
        # In the quadratic region a feasible full step is taken without the sufficient-
        # decrease test, whose difference of F is lost in rounding there.
        quadratic = dec <= QUADRATIC * (weight + abs(f0))
        slope = -(grad @ step)
        alpha = 1.0
        while True:
            for i in range(n):
                trial[i] = theta[i] + alpha * step[i]
            f1 = objective(trial, H, g, bodies, E, J0inv, lower, upper, phi0, dphi0, prior,
                           free, weight)
            if f1 <= f0 + 0.25 * alpha * slope or (quadratic and f1 < np.inf):
                break
            alpha *= 0.5
            if alpha < 1e-12:
                return it, dec
        theta[:] = trial
        f0 = f1
        # F/weight is self-concordant (a convex quadratic plus log barriers), so after a
        # full step at the scaled decrement lam < 1 the next one is at most
        # (lam/(1-lam))^2 (Nesterov and Nemirovskii): when that leaves F within its
        # rounding of the minimum, the verifying iteration is not needed.
        lam = np.sqrt(2.0 * dec / weight)
        if alpha == 1.0 and lam < 0.25:
            nxt = (lam / (1.0 - lam)) ** 2
            if 0.5 * weight * nxt * nxt <= max(tol, ROUNDING * (weight + abs(f0))):
                return it + 1, 0.5 * weight * nxt * nxt
    return max_iter, dec


#: Newton iterations allowed per solve; a solve that needs more keeps its last (feasible)
#: iterate and is counted in the estimator's ``solver_report``.
MAX_NEWTON = 50

# State layout after theta (n), H (n*n), g (n); _BURST counts the samples still to be
# solved one by one after a release.
_SAMPLES, _SINCE, _ITERATIONS, _UNCONVERGED, _DECREMENT, _SOLVES, _BURST = range(7)
_TAIL = 7


@_jit
def counted_solve(z: np.ndarray, n: int, bodies: np.ndarray, E: np.ndarray,
                  J0inv: np.ndarray, lower: np.ndarray, upper: np.ndarray, phi0: np.ndarray,
                  dphi0: np.ndarray, prior: np.ndarray, free: np.ndarray,
                  weight: float) -> None:
    """Minimise $F_N$ for the information in ``z`` (in place) and count the solve, its
    iterations and whether it converged in the state's tail."""
    tail = z[2 * n + n * n:]
    it, dec = newton_solve(z[:n], z[n:n + n * n].reshape((n, n)), z[n + n * n:2 * n + n * n],
                           bodies, E, J0inv, lower, upper, phi0, dphi0, prior, free, weight,
                           0.0, MAX_NEWTON)
    tail[_ITERATIONS] += it
    tail[_SOLVES] += 1.0
    tail[_DECREMENT] = dec
    if it >= MAX_NEWTON:
        tail[_UNCONVERGED] += 1.0


@_jit
def step_sample(z: np.ndarray, n: int, A: np.ndarray, y: np.ndarray, w: np.ndarray,
                forget: float, bodies: np.ndarray, E: np.ndarray, J0inv: np.ndarray,
                lower: np.ndarray, upper: np.ndarray, phi0: np.ndarray, dphi0: np.ndarray,
                prior: np.ndarray, free: np.ndarray, weight: float, solve_every: int,
                err: np.ndarray) -> bool:
    """One sample; False (and ``z`` unchanged) when the information would overflow."""
    theta = z[:n]
    H = z[n:n + n * n].reshape((n, n))
    g = z[n + n * n:2 * n + n * n]
    tail = z[2 * n + n * n:]
    if not accumulation_fits(H, g, A, y, w, forget):
        return False
    err[:] = A @ theta - y
    accumulate(H, g, A, y, w, forget)
    tail[_SAMPLES] += 1.0
    tail[_SINCE] += 1.0
    if tail[_SINCE] >= solve_every or tail[_BURST] > 0.0:
        tail[_SINCE] = 0.0
        tail[_BURST] = max(tail[_BURST] - 1.0, 0.0)
        counted_solve(z, n, bodies, E, J0inv, lower, upper, phi0, dphi0, prior, free, weight)
    return True


@_jit
def _finite_sample(A: np.ndarray, y: np.ndarray) -> bool:
    """Every entry of one sample's ``A`` (m, n) and ``y`` (m,) is finite."""
    for i in range(A.shape[0]):
        if not math.isfinite(y[i]):
            return False
        for j in range(A.shape[1]):
            if not math.isfinite(A[i, j]):
                return False
    return True


@_jit
def run_samples(z: np.ndarray, n: int, A: np.ndarray, Y: np.ndarray, w: np.ndarray,
                forget: np.ndarray, bodies: np.ndarray, E: np.ndarray, J0inv: np.ndarray,
                lower: np.ndarray, upper: np.ndarray, phi0: np.ndarray, dphi0: np.ndarray,
                prior: np.ndarray, free: np.ndarray, weight: float, solve_every: int,
                thetas: np.ndarray, errors: np.ndarray) -> int:
    for k in range(A.shape[0]):
        if not _finite_sample(A[k], Y[k]):
            return k
        thetas[k] = z[:n]
        if not step_sample(z, n, A[k], Y[k], w, forget[k], bodies, E, J0inv, lower, upper,
                           phi0, dphi0, prior, free, weight, solve_every, errors[k]):
            return k
    return -1




# Change detection (``changeable``): a block after the tail holds the learned noise level,
# how many samples it averages, the hold-off left, the alarm count, the first and the last
# alarm's sample, the ring's head, then the ring of the window's weighted squared residuals
# (``window`` x m) and of their outputs' activity (``window`` x m, 1 or 0).
_LEVEL, _LEVEL_N, _HOLD, _ALARMS, _FIRST_ALARM, _LAST_ALARM, _HEAD = range(7)
_DETECT = 7
#: run_samples_detect's codes: every sample done, sample k overflowed, sample k alarmed.
DONE, OVERFLOW, ALARM = 0, 1, 2


@_jit
def detect_change(d: np.ndarray, A: np.ndarray, err: np.ndarray, w: np.ndarray,
                  window: int, memory: int, holdoff: int, quantiles: np.ndarray,
                  sample: float) -> bool:
    r"""Add one sample's a-priori residual ``err`` to the change detector ``d`` (in place);
    True at an alarm.

    Outputs whose row of ``A`` is zero (the caller's way of leaving a joint out) are not
    counted. With $r_{k,i} = w_i e_{k,i}^2$ of the active outputs and $\hat\sigma^2$ the
    learned level, output $i$'s sum over the last ``window`` samples is $R_i$ of $C_i$
    active samples, and $\sum_i R_i/\hat\sigma^2$ is $\chi^2_\nu$, $\nu = \sum_i C_i$, for
    white Gaussian residuals of that level. A change of the bodies moves several outputs
    together, an event of one output (a friction reversal or stiction) only that one: the
    output $i^*$ of the largest $R_i$ is left out, and the alarm is raised when
    $\sum_{i \ne i^*} R_i/\hat\sigma^2 >$ ``quantiles[ν - C_{i*}]`` (conservative: a sum
    less its largest term is below the sum of the others), once the level averages
    ``memory`` samples. The level is the running mean of $s_k/c_k$, $s_k = \sum_i r_{k,i}$
    over the $c_k$ active outputs (gain $1/\min(k, \text{memory})$), over the samples
    that raise no alarm, whose $s_k$ is finite and whose $s_k/\hat\sigma^2$ does not alone
    exceed
    ``quantiles[c_k]``; at an alarm the window is emptied and the next ``holdoff`` samples
    are neither tested nor averaged."""
    if d[_HOLD] > 0.0:
        d[_HOLD] -= 1.0
        return False
    m, n = A.shape
    head = int(d[_HEAD])
    ring_r = d[_DETECT:_DETECT + window * m].reshape((window, m))
    ring_c = d[_DETECT + window * m:_DETECT + 2 * window * m].reshape((window, m))
    s = 0.0
    c = 0
    for i in range(m):
        active = False
        for j in range(n):
            if A[i, j] != 0.0:
                active = True
                break
        if active:
            r = w[i] * err[i] * err[i]
            ring_r[head, i] = r
            ring_c[head, i] = 1.0
            s += r
            c += 1
        else:
            ring_r[head, i] = 0.0
            ring_c[head, i] = 0.0
    d[_HEAD] = (head + 1) % window
    total_s = 0.0
    total_c = 0
    top_s = -1.0
    top_c = 0
    for i in range(m):
        out_s = 0.0
        out_c = 0
        for j in range(window):
            out_s += ring_r[j, i]
            out_c += int(ring_c[j, i])
        total_s += out_s
        total_c += out_c
        if out_s > top_s:
            top_s = out_s
            top_c = out_c
    level = d[_LEVEL]
    armed = d[_LEVEL_N] >= memory and level > 0.0
    if armed and total_c - top_c > 0 and (
            total_s - top_s > quantiles[total_c - top_c] * level):
        d[_ALARMS] += 1.0
        if d[_FIRST_ALARM] < 0.0:
            d[_FIRST_ALARM] = sample
        d[_LAST_ALARM] = sample
        d[_HOLD] = float(holdoff)
        ring_r[:, :] = 0.0
        ring_c[:, :] = 0.0
        d[_HEAD] = 0.0
        return True
    # A squared residual that overflows (a finite sample on a row of tiny regressors) has
    # no place in a mean: averaged, it would make the level inf, then NaN for good.
    if c > 0 and math.isfinite(s) and not (armed and s > quantiles[c] * level):
        d[_LEVEL_N] += 1.0
        d[_LEVEL] = level + (s / c - level) / min(d[_LEVEL_N], float(memory))
    return False


@_jit
def run_samples_detect(z: np.ndarray, n: int, A: np.ndarray, Y: np.ndarray, w: np.ndarray,
                       forget: np.ndarray, bodies: np.ndarray, E: np.ndarray,
                       J0inv: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                       phi0: np.ndarray, dphi0: np.ndarray, prior: np.ndarray,
                       free: np.ndarray, weight: float, solve_every: int, thetas: np.ndarray,
                       errors: np.ndarray, start: int, window: int, memory: int,
                       holdoff: int, quantiles: np.ndarray) -> tuple[int, int]:
    """``run_samples`` with the change detector, from sample ``start``: returns ``(k, ALARM)``
    at an alarm on sample ``k`` *before* it is accumulated (its a-priori error and the
    estimate it saw are written), ``(k, OVERFLOW)`` at a sample that is not finite or would
    overflow, ``(N, DONE)`` at the end."""
    d = z[2 * n + n * n + _TAIL:]
    scratch = np.empty(A.shape[1])
    for k in range(start, A.shape[0]):
        if not _finite_sample(A[k], Y[k]):
            return k, OVERFLOW
        H = z[n:n + n * n].reshape((n, n))
        g = z[n + n * n:2 * n + n * n]
        if not accumulation_fits(H, g, A[k], Y[k], w, forget[k]):
            return k, OVERFLOW
        thetas[k] = z[:n]
        errors[k] = A[k] @ z[:n] - Y[k]
        if detect_change(d, A[k], errors[k], w, window, memory, holdoff, quantiles,
                         z[2 * n + n * n + _SAMPLES]):
            return k, ALARM
        if not step_sample(z, n, A[k], Y[k], w, forget[k], bodies, E, J0inv, lower, upper,
                           phi0, dphi0, prior, free, weight, solve_every, scratch):
            return k, OVERFLOW
    return A.shape[0], DONE


@_jit
def _beta_fraction(a: float, b: float, x: float) -> float:
    # The continued fraction of the incomplete beta function (modified Lentz), which
    # converges fast for x < (a + 1) / (a + b + 2).
    tiny = 1e-300
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    if abs(d) < tiny:
        d = tiny
    d = 1.0 / d
    h = d
    for k in range(1, 10_000):
        m2 = 2 * k
        aa = k * (b - k) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        d = tiny if abs(d) < tiny else d
        c = 1.0 + aa / c
        c = tiny if abs(c) < tiny else c
        d = 1.0 / d
        h *= d * c
        aa = -(a + k) * (qab + k) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        d = tiny if abs(d) < tiny else d
        c = 1.0 + aa / c
        c = tiny if abs(c) < tiny else c
        d = 1.0 / d
        step = d * c
        h *= step
        if abs(step - 1.0) < 1e-15:
            break
    return h


@_jit
def _beta_regularized(a: float, b: float, x: float) -> float:
    """$I_x(a, b)$, the regularised incomplete beta function."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    log_front = (math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x)
                 + b * math.log1p(-x))
    if x < (a + 1.0) / (a + b + 2.0):
        return math.exp(log_front) * _beta_fraction(a, b, x) / a
    return 1.0 - math.exp(log_front) * _beta_fraction(b, a, 1.0 - x) / b


@_jit
def f_survival(x: float, d1: float, d2: float) -> float:
    """$P(F_{d_1, d_2} > x)$ $= I_{d_2/(d_2 + d_1 x)}(d_2/2, d_1/2)$."""
    if x <= 0.0:
        return 1.0
    return _beta_regularized(0.5 * d2, 0.5 * d1, d2 / (d2 + d1 * x))


@_jit
def f_upper_quantile(alpha: float, d1: float, d2: float) -> float:
    """The $x$ with $P(F_{d_1, d_2} > x) = \\alpha$, by bisection on $\\log x$ to a
    relative 1e-13; ``inf`` when $x$ is beyond the largest float (a bracket doubled to
    ``inf`` would never close)."""
    hi = 1.0
    while f_survival(hi, d1, d2) > alpha:
        if hi > 1e300:
            return math.inf
        hi *= 2.0
    lo = 0.5 * hi
    while f_survival(lo, d1, d2) <= alpha and lo > 1e-300:
        lo *= 0.5
    for _ in range(200):
        mid = math.sqrt(lo * hi)
        if f_survival(mid, d1, d2) > alpha:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-13 * hi:
            break
    return hi
