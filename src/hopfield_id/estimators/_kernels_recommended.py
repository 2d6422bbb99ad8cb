"""Compiled step of the recommended estimator
([`BoxLeastSquares`][hopfield_id.estimators.BoxLeastSquares]).

Box-constrained, exponentially forgetting, weighted least squares, solved exactly at
every sample from a factorisation that is *updated*, never rebuilt in the steady state,
and a change test that restarts the information when the parameters jump. Every
quantity is dimensionless or in seconds, so the step is unchanged when a parameter (with
its box) or an output is expressed in other units.

**Coordinates.** $\\theta = c + D s$, $s \\in [-1, 1]^n$. Output $i$ is
weighted by $w_i$, its weight in force:
$\\tilde a_i = \\sqrt{w_i}\\, D A_i^\\top$, $\\tilde y_i = \\sqrt{w_i}(y_i - A_i c)$.
Two running powers per output are the largest values so far of the time averages of
$y_i^2 + \\|A_i D\\|^2$ (the scale $P_i$) and of $y_i^2$ (the output's own power
$P_{y,i}$, at least ``floor`` $P_i$), each sample's contribution capped at ``scale_cap``
times the current value. The target weight is
$w_i = m' / (P_{y,i} \\sum_j P_j/P_{y,j})$ ($m'$ the outputs with a scale): the
outputs weigh relative to their own power (their inverse noise variance when the noise is
given as an SNR), whatever the box, and $\\sum_i w_i P_i = m'$, the normalisation the
prior and the noise floor are stated in ($w = 1/P$ for one output). The weights in force
are renewed to the targets when one is a factor ``renew`` (4) off, and the information is
then recombined with the new weights (every past sample weighted by the weights now in
force).

**Objective** after sample $k$, with $\\lambda = e^{-h/T}$ ($T$ the
memory) and the information since the last detected change:

$$
J_k(s) = \\tfrac12 s^\\top H_k s - g_k^\\top s, \\quad
H_k = \\sum_i w_i R_{i,k} + \\rho_k I, \\quad
g_k = \\sum_i w_i r_{i,k} + \\rho_k a_k,
$$

$R_{i,k} = \\lambda R_{i,k-1} + h D A_i^\\top A_i D$,
$r_{i,k} = \\lambda r_{i,k-1} + h D A_i^\\top (y_i - A_i c)$: weighted least squares
plus an isotropic prior of weight $\\rho$ anchored at $a$. The prior follows
the schedule $\\rho^*_N = \\max(\\rho_f, \\rho_0 e^{-N/N_0})$ after N samples
(``prior``: $\\rho_0$ = one sample's information, times m; ``prior_floor``
$\\rho_f$ = 1e-9 of it; ``prior_samples`` $N_0$ = n): it holds the first
samples near the start (no jump to the box's corners while fewer than n directions are
seen), and it reaches its floor after $21 N_0$ samples. It
forgets like the data and is reset to the schedule (downwards, or upwards anchored at the
current estimate) whenever it is a factor 2 off, so
$\\rho^*/2 \\le \\rho \\le 2\\rho^*$ at every sample. The estimate is the exact
minimiser $s_k = \\arg\\min_{[-1,1]^n} J_k$.

**Factorisation.** $H = L \\operatorname{diag}(d) L^\\top$, $L$ unit lower
triangular, stored as its transpose (row $j$ of ``U`` is column $j$ of
$L$). Forgetting scales $d$ (O(n)); each output adds a rank-one term by
method C1 of Gill, Golub, Murray & Saunders (1974), 2 multiply-adds per entry, which
also returns the leverage $h\\tilde a^\\top H^{-1}\\tilde a$ at no extra cost. The
per-output $R_i$ are kept (upper triangles, under one lazy forgetting scale) only to
recombine at a scale renewal or a prior top-up; those rebuild the factor in O(mn² + n³)
and happen a bounded number of times (renewals: the running powers only grow, so the
weights cannot oscillate; at most $m$ plus $\\log_2$ of the product over the outputs of
the growth of $P_i$ and of $P_{y,i}$ (floored), $\\log_4$ of the growth of $P$ for
one output; top-ups: once per $T\\ln 2$ seconds and after each restart). Per sample:
O(mn²) for the updates, O(n²) for the unconstrained
minimiser $s_u = H^{-1}g$ (two triangular solves), O(|B| n²) when $|B|$
parameters are held at a bound.

**Box.** When $s_u$ lies in the box it is $s_k$. Otherwise a primal
active-set method (Nocedal & Wright, Algorithm 16.3), warm-started at the previous
working set, solves the equality-constrained problems through the Schur complement of
the held set in $H^{-1}$: $s = s_u + V\\nu$, $V = H^{-1}E_B$,
$(E_B^\\top V)\\nu = b_B - E_B^\\top s_u$; $\\nu$ are the multipliers
($\\nabla J = E_B\\nu$), so the optimality check costs nothing more.

**Change test.** A bank of exponential windows of $L_j = L_0 4^j$ samples
($L_0$ = ``window0``) accumulates the score of the *unconstrained* fit's a-priori
residual $e = \\tilde y - \\tilde a^\\top s_u$ (so a box that excludes the truth
raises no alarm): $z_j = \\sum \\lambda_j^{k-l} h\\tilde a_l e_l$, with its null
expectation $E_j = \\sum \\lambda_j^{2(k-l)} h\\ell_l$ ($\\ell$ the leverage).
Every $L_j/8$ samples $T_j = z_j^\\top H^{-1} z_j/(\\hat\\sigma^2 E_j)$ is formed,
$\\hat\\sigma^2$ the residual variance of the fit itself ($(Y - g^\\top
s_u)/(mW - nh)$, floored at ``floor``). Under white noise and a right model $T$ has
mean 1; coloured noise and model error scale it and change its spread, so each window
learns the mean and second moment of its own $T$ (winsorised) and alarms when
$T$ exceeds the scaled $\\chi^2_k/k$ quantile at ``z_alarm`` standard normal
deviates (Wilson-Hilferty), $k = 2\\mu^2/\\mathrm{var}$ the effective degrees of
freedom (Satterthwaite), on two evaluations in a row. A window is armed once the memory
holds ``arm`` times its length. Residuals are clipped at ``clip`` standard deviations,
and samples at a jump of a regressor (a switched term such as ``sign(v)`` at a reversal,
whose measured sign chatters) and ``guard`` samples after it stay out of the test (they
stay in the fit). An alarm multiplies all information by $\\gamma = \\min(1,
K h/W)$: the old information keeps the weight of ``keep`` samples, the shape of a prior
that holds the unexcited directions, and the new data dominates after a few samples.

Layouts (offsets from `_offsets`):

``hp = [head (HP_HEAD), c (n), d (n), lower (n), upper (n)]``

``z = [s (n), scalars (Z_SCALARS), anchor (n), s_u (n), working set (n), w (m),
S (2m: of P, then of P_y), running powers (2m: P, then P_y), y2 (m), r (m n), R (m n n),
previous a (m n), jump means (m n),
U (n n), d (n), windows (NW x (n + W_FIELDS))]``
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

__all__ = ["WRONG_OUTPUTS", "box_qp_factored", "recommended_readout", "recommended_step",
           "state_size"]

# hp head
(HP_INV_MEMORY, HP_OUTPUTS, HP_DETECT, HP_PRIOR, HP_FLOOR, HP_KEEP, HP_WINDOW0, HP_ZALARM,
 HP_ARM, HP_LEARN, HP_CLIP, HP_JUMP, HP_GUARD, HP_SCALE_CAP, HP_RENEW, HP_PERIOD,
 HP_PRIOR_FLOOR, HP_PRIOR_SAMPLES) = range(18)
HP_HEAD = 18

# scalars after s
(Z_LAZY, Z_RHO, Z_W, Z_TIME, Z_RESTARTS, Z_QP_ITERATIONS, Z_GUARD, Z_SIGMA2, Z_REBUILDS,
 Z_T_MAX, Z_HALVINGS, Z_SAMPLES) = range(12)
Z_SCALARS = 12

#: windows of the change test
N_WINDOWS = 8
# per window, after its score z (n): E, mean, second moment, count, above, countdown, age
(W_E, W_MU, W_M2, W_COUNT, W_ABOVE, W_NEXT, W_AGE, W_BORN, W_YMU, W_YM2, W_YCOUNT,
 W_YABOVE, W_SEGMENT, W_S2, W_YS2) = range(15)
W_FIELDS = 15
#: evaluations after a restart that the young null is learnt from
SEGMENT_LEARNING = 128.0
#: the memory shrinks when the statistic exceeds this many times the young null's alarm
#: level (the young null is learnt on few evaluations; real residuals vary along a
#: trajectory more than in its first window lengths)
YOUNG_MARGIN = 4.0
#: evaluations of a window's statistic (eight window lengths) before it may alarm
MIN_LEARNED = 64.0
#: evaluations in a row above the threshold that make an alarm
PERSISTENCE = 3.0
#: prior weight (in evaluations) of the white-noise values of the learnt moments
PRIOR_EVALUATIONS = 8.0


@_jit
def _offsets(n: int, m: int) -> tuple[int, int, int, int, int, int, int, int, int, int,
                                       int, int, int, int, int]:
    """Offsets of: anchor, s_u, working set, w, S (m sums of the scale's power, then m of
    the output's own), the running powers (the same two halves), y2, r, R, previous a,
    jump means, U, d, windows; and the end."""
    o_anchor = n + Z_SCALARS
    o_su = o_anchor + n
    o_ws = o_su + n
    o_w = o_ws + n
    o_S = o_w + m
    o_run = o_S + 2 * m
    o_y2 = o_run + 2 * m
    o_r = o_y2 + m
    o_R = o_r + m * n
    o_prev = o_R + m * n * n
    o_jump = o_prev + m * n
    o_U = o_jump + m * n
    o_d = o_U + n * n
    o_win = o_d + n
    end = o_win + N_WINDOWS * (n + W_FIELDS)
    return (o_anchor, o_su, o_ws, o_w, o_S, o_run, o_y2, o_r, o_R, o_prev, o_jump, o_U,
            o_d, o_win, end)


def state_size(n: int, m: int) -> int:
    """Length of the state for ``n`` parameters and ``m`` outputs."""
    return int(_offsets(n, m)[-1])


@_jit
def recommended_readout(hp: np.ndarray, z: np.ndarray, theta: np.ndarray) -> None:
    """$\\theta = c + D s$, clipped to the box against rounding."""
    n = theta.shape[0]
    o = HP_HEAD
    for j in range(n):
        th = hp[o + j] + hp[o + n + j] * z[j]
        theta[j] = min(max(th, hp[o + 2 * n + j]), hp[o + 3 * n + j])


# -- factor algebra ------------------------------------------------------------------------

@_jit
def ldl_rank_one(U: np.ndarray, d: np.ndarray, x: np.ndarray) -> float:
    """$LDL^\\top \\leftarrow LDL^\\top + x x^\\top$ in place (method C1); ``x`` is
    overwritten. Returns $x^\\top (LDL^\\top)^{-1} x$ of the matrix before the
    update."""
    n = d.shape[0]
    alpha = 1.0
    lev = 0.0
    for j in range(n):
        p = x[j]
        if p == 0.0:
            continue
        dj = d[j]
        lev += p * p / dj
        dbar = dj + alpha * p * p
        beta = p * alpha / dbar
        alpha = dj * alpha / dbar
        d[j] = dbar
        Uj = U[j]
        for q in range(j + 1, n):
            xq = x[q] - p * Uj[q]
            x[q] = xq
            Uj[q] += beta * xq
    return lev


@_jit
def ldl_solve(U: np.ndarray, d: np.ndarray, b: np.ndarray) -> None:
    """$b \\leftarrow (LDL^\\top)^{-1} b$ in place."""
    n = d.shape[0]
    for j in range(n):
        bj = b[j]
        if bj != 0.0:
            Uj = U[j]
            for q in range(j + 1, n):
                b[q] -= bj * Uj[q]
    for j in range(n):
        b[j] /= d[j]
    for j in range(n - 1, -1, -1):
        Uj = U[j]
        acc = b[j]
        for q in range(j + 1, n):
            acc -= Uj[q] * b[q]
        b[j] = acc


@_jit
def ldl_quadratic(U: np.ndarray, d: np.ndarray, b: np.ndarray, work: np.ndarray) -> float:
    """$b^\\top (LDL^\\top)^{-1} b$ (one forward substitution)."""
    n = d.shape[0]
    for j in range(n):
        work[j] = b[j]
    q = 0.0
    for j in range(n):
        wj = work[j]
        if wj != 0.0:
            Uj = U[j]
            for k in range(j + 1, n):
                work[k] -= wj * Uj[k]
        sq = wj * wj
        if sq < math.inf:
            q += sq / d[j]
        else:
            # A score of an outlier beyond 1.34e154 whose information is in d[j] too:
            # (wj / sqrt(d_j))**2 is the same term without the overflow of wj**2.
            r = wj / math.sqrt(d[j])
            q += r * r
    return q


@_jit
def ldl_factor(U: np.ndarray, d: np.ndarray) -> None:
    """Factor the symmetric matrix whose upper triangle is in ``U`` (in place) into
    ``U`` (unit upper, $L^\\top$) and ``d``. A pivot below 1e-15 of the largest
    diagonal entry (rounding at that condition number) is raised to it."""
    n = d.shape[0]
    dmax = 0.0
    for j in range(n):
        dmax = max(dmax, U[j, j])
    floor = max(dmax * 1e-15, 1e-300)
    for j in range(n):
        dj = U[j, j]
        if not dj > floor:
            dj = floor
        d[j] = dj
        Uj = U[j]
        for k in range(j + 1, n):
            f = Uj[k] / dj
            if f != 0.0:
                Uk = U[k]
                for q in range(k, n):
                    Uk[q] -= f * Uj[q]
        U[j, j] = 1.0
        for k in range(j + 1, n):
            Uj[k] /= dj
        for k in range(j):
            U[j, k] = 0.0


# -- the box -------------------------------------------------------------------------------

@_jit
def _small_cholesky_solve(S: np.ndarray, k: int, b: np.ndarray) -> None:
    """Solve the leading ``k x k`` block of the SPD ``S`` against ``b`` (in place)."""
    Lc = np.zeros((k, k))
    dmax = 0.0
    for a in range(k):
        dmax = max(dmax, S[a, a])
    floor = max(dmax * 1e-15, 1e-300)
    for j in range(k):
        acc = S[j, j]
        for p in range(j):
            acc -= Lc[j, p] * Lc[j, p]
        if not acc > floor:
            acc = floor
        djj = math.sqrt(acc)
        Lc[j, j] = djj
        for i in range(j + 1, k):
            acc = S[i, j]
            for p in range(j):
                acc -= Lc[i, p] * Lc[j, p]
            Lc[i, j] = acc / djj
    cholesky_factor_solve(Lc, k, b)


@_jit
def _solve_working_set(U: np.ndarray, d: np.ndarray, su: np.ndarray, ws: np.ndarray,
                       p: np.ndarray, nu: np.ndarray, idx: np.ndarray, V: np.ndarray
                       ) -> int:
    """Minimiser ``p`` of J with the coordinates of the working set ``ws`` (+-1) held at
    their bounds, and the multipliers ``nu[:k]`` of ``idx[:k]``; returns k."""
    n = su.shape[0]
    k = 0
    for j in range(n):
        if ws[j] != 0.0:
            idx[k] = j
            k += 1
    for j in range(n):
        p[j] = su[j]
    if k == 0:
        return 0
    for a in range(k):
        col = V[a]
        for j in range(n):
            col[j] = 0.0
        col[idx[a]] = 1.0
        ldl_solve(U, d, col)
    S = np.empty((k, k))
    for a in range(k):
        for b in range(k):
            S[a, b] = V[b, idx[a]]
        nu[a] = ws[idx[a]] - su[idx[a]]
    _small_cholesky_solve(S, k, nu)
    for a in range(k):
        va = V[a]
        na = nu[a]
        for j in range(n):
            p[j] += na * va[j]
    for a in range(k):
        p[idx[a]] = ws[idx[a]]
    return k


@_jit
def box_qp_factored(U: np.ndarray, d: np.ndarray, su: np.ndarray, s: np.ndarray,
                    ws: np.ndarray, max_iter: int) -> int:
    """Minimise $J(s) = \\tfrac12 s^\\top H s - g^\\top s$ over $[-1, 1]^n$,
    $H = LDL^\\top$, given its unconstrained minimiser ``su`` (so g is not needed).

    ``s`` (feasible on entry, the previous estimate) and ``ws`` (the working set: +1 or
    -1 for a coordinate held at that bound, 0 free; consistent with ``s``) are updated in
    place. Primal active-set method: each iteration solves the problem with the working
    set held (`_solve_working_set`); it steps towards that point as far as the box
    allows (adding the blocking bound) or, at it, releases the held bound whose
    multiplier has the wrong sign (at +1 the gradient must be <= 0). J never increases,
    so stopping at ``max_iter`` still leaves a feasible point no worse than the start.
    Returns the number of iterations.
    """
    n = su.shape[0]
    inside = True
    for j in range(n):
        if not (-1.0 <= su[j] <= 1.0):
            inside = False
            break
    if inside:
        # The unconstrained minimiser is feasible, hence the minimiser (J is convex).
        for j in range(n):
            s[j] = su[j]
            ws[j] = 0.0
        return 1
    p = np.empty(n)
    nu = np.empty(n)
    idx = np.empty(n, dtype=np.int64)
    V = np.empty((n, n))
    dmax = 0.0
    for j in range(n):
        dmax = max(dmax, d[j])
    tol = 1e-13 * dmax
    it = 0
    while it < max_iter:
        it += 1
        k = _solve_working_set(U, d, su, ws, p, nu, idx, V)
        alpha = 1.0
        block = -1
        for j in range(n):
            if ws[j] != 0.0:
                continue
            if p[j] > 1.0:
                step = (1.0 - s[j]) / (p[j] - s[j])
            elif p[j] < -1.0:
                step = (-1.0 - s[j]) / (p[j] - s[j])
            else:
                continue
            if step < alpha:
                alpha = step
                block = j
        if block >= 0:
            alpha = max(alpha, 0.0)
            for j in range(n):
                if ws[j] == 0.0:
                    s[j] += alpha * (p[j] - s[j])
            ws[block] = 1.0 if p[block] > 1.0 else -1.0
            s[block] = ws[block]
            continue
        for j in range(n):
            s[j] = p[j]
        worst = -1
        worst_val = tol
        for a in range(k):
            j = idx[a]
            wrong = nu[a] * ws[j]  # at +1 the multiplier (gradient) must be <= 0
            if wrong > worst_val:
                worst_val = wrong
                worst = j
        if worst < 0:
            return it
        ws[worst] = 0.0
    return it


# -- recombination -------------------------------------------------------------------------

@_jit
def _rebuild(hp: np.ndarray, z: np.ndarray, n: int, m: int) -> None:
    """Factor $H = \\Lambda\\sum_i w_i \\tilde R_i + \\rho I$ afresh (after a scale
    renewal or a prior top-up)."""
    (_, _, _, o_w, _, _, _, _, o_R, _, _, o_U, o_d, _, _) = _offsets(n, m)
    lazy = z[n + Z_LAZY]
    U = z[o_U:o_U + n * n].reshape((n, n))
    d = z[o_d:o_d + n]
    for j in range(n):
        Uj = U[j]
        for q in range(n):
            Uj[q] = 0.0
    for i in range(m):
        wi = z[o_w + i] * lazy
        if wi == 0.0:
            continue
        base = o_R + i * n * n
        for j in range(n):
            Uj = U[j]
            row = base + j * n
            for q in range(j, n):
                Uj[q] += wi * z[row + q]
    rho = z[n + Z_RHO]
    for j in range(n):
        U[j, j] += rho
    ldl_factor(U, d)
    z[n + Z_REBUILDS] += 1.0


@_jit
def _prior_target(hp: np.ndarray, z: np.ndarray, n: int) -> float:
    """$\\rho^*_N = \\max(\\rho_f, \\rho_0 e^{-N/N_0})$ after N samples."""
    return max(hp[HP_PRIOR_FLOOR],
               hp[HP_PRIOR] * math.exp(-z[n + Z_SAMPLES] / hp[HP_PRIOR_SAMPLES]))


@_jit
def _keep_prior_on_schedule(hp: np.ndarray, z: np.ndarray, n: int, m: int, s: np.ndarray
                            ) -> bool:
    """Hold the prior weight within a factor 2 of its schedule (a top-up is anchored at
    ``s``); True when the factor was rebuilt."""
    o_anchor = n + Z_SCALARS
    rho = z[n + Z_RHO]
    target = _prior_target(hp, z, n)
    if rho < 0.5 * target:
        for j in range(n):
            z[o_anchor + j] = (rho * z[o_anchor + j] + (target - rho) * s[j]) / target
    elif rho > 2.0 * target:
        pass  # the anchor stays; only its weight follows the schedule down
    else:
        return False
    z[n + Z_RHO] = target
    _rebuild(hp, z, n, m)
    return True


@_jit
def _gradient_rhs(z: np.ndarray, n: int, m: int, g: np.ndarray) -> float:
    """$g = \\Lambda\\sum_i w_i \\tilde r_i + \\rho a$ into ``g``; returns
    $Y = \\Lambda\\sum_i w_i \\tilde y2_i + \\rho\\|a\\|^2$."""
    (o_anchor, _, _, o_w, _, _, o_y2, o_r, _, _, _, _, _, _, _) = _offsets(n, m)
    lazy = z[n + Z_LAZY]
    rho = z[n + Z_RHO]
    Y = 0.0
    for j in range(n):
        aj = z[o_anchor + j]
        g[j] = rho * aj
        Y += rho * aj * aj
    for i in range(m):
        wi = z[o_w + i] * lazy
        if wi == 0.0:
            continue
        Y += wi * z[o_y2 + i]
        base = o_r + i * n
        for j in range(n):
            g[j] += wi * z[base + j]
    return Y


@_jit
def _restart(hp: np.ndarray, z: np.ndarray, n: int, m: int) -> None:
    """A detected change: the information keeps the weight of ``keep`` samples."""
    W = z[n + Z_W]
    gamma = min(1.0, hp[HP_KEEP] * hp[HP_PERIOD] / W) if W > 0.0 else 1.0
    # An alarm before the third window could arm after the last restart is that change
    # still being resolved (the kept information disagreeing with the new data while the
    # excitation visits the directions it changed): it restarts again but is not counted
    # as another change.
    if W >= 16.0 * hp[HP_ARM] * hp[HP_WINDOW0] * hp[HP_PERIOD] or z[n + Z_RESTARTS] == 0.0:
        z[n + Z_RESTARTS] += 1.0
    _forget(z, n, m, gamma)


@_jit
def _scale_information(z: np.ndarray, n: int, m: int, gamma: float) -> None:
    """Multiply all information (and the prior) by ``gamma``."""
    o_d = _offsets(n, m)[12]
    z[n + Z_LAZY] *= gamma
    z[n + Z_RHO] *= gamma
    z[n + Z_W] *= gamma
    for j in range(n):
        z[o_d + j] *= gamma


@_jit
def _forget(z: np.ndarray, n: int, m: int, gamma: float) -> None:
    """Multiply all information (and the prior) by ``gamma``; the test starts anew."""
    _scale_information(z, n, m, gamma)
    _reset_windows(z, n, _offsets(n, m)[13])


@_jit
def _reset_windows(z: np.ndarray, n: int, o_win: int) -> None:
    for w in range(N_WINDOWS):
        base = o_win + w * (n + W_FIELDS)
        for j in range(n):
            z[base + j] = 0.0
        f = base + n
        z[f + W_E] = 0.0
        z[f + W_ABOVE] = 0.0
        z[f + W_NEXT] = 0.0
        z[f + W_AGE] = 0.0
        z[f + W_YABOVE] = 0.0
        z[f + W_SEGMENT] = 0.0
        z[f + W_YS2] = 0.0


@_jit
def _chi2_quantile_ratio(k: float, zq: float) -> float:
    """Wilson-Hilferty: the chi-square(k) quantile at ``zq`` normal deviates, over k."""
    c = 2.0 / (9.0 * k)
    v = 1.0 - c + zq * math.sqrt(c)
    return v * v * v


@_jit
def _threshold(f: np.ndarray, base: int, n: int, zq: float) -> float:
    """Alarm level of a window from the learnt mean and second moment at ``base``."""
    mu = f[base]
    var = f[base + 1] - mu * mu
    # Satterthwaite: a scaled chi-square with the learnt mean and variance has
    # 2 mean^2/var degrees of freedom; below the white-noise level (mu < 1: residuals at
    # the floor) the level and spread of white noise stand in.
    mu_e = max(mu, 1.0)
    k = float(n)
    if var > 0.0:
        k = min(max(2.0 * mu_e * mu_e / var, 1.0), float(n))
    return mu_e * _chi2_quantile_ratio(k, zq)


@_jit
def _output_power(hp: np.ndarray, z: np.ndarray, m: int, o_run: int, i: int) -> float:
    """The running power of output ``i``'s own values, at least ``NOISE_FLOOR`` of its
    scale's (an output that stays at zero counts as exact data, not as infinitely so)."""
    run = z[o_run + i]
    return max(z[o_run + m + i], hp[HP_FLOOR] * run)


@_jit
def _weight_normaliser(hp: np.ndarray, z: np.ndarray, m: int, o_run: int
                       ) -> tuple[float, float]:
    """$\\sum_i P_i / P_{y,i}$ over the outputs that have a scale, and $m'$, their
    number."""
    total = 0.0
    active = 0.0
    for i in range(m):
        run = z[o_run + i]
        if run > 0.0:
            total += run / _output_power(hp, z, m, o_run, i)
            active += 1.0
    return total, active


@_jit
def _weight_target(hp: np.ndarray, z: np.ndarray, m: int, o_run: int, i: int,
                   total: float, active: float) -> float:
    """$w_i = m' / (P_{y,i} \\sum_j P_j / P_{y,j})$ (0 for an output without a scale yet,
    $m'$ the outputs with one): relative weights from each output's own power, and
    $\\sum_i w_i P_i = m'$, the normalisation of the prior and the noise floor (one
    output: $w = 1/P$)."""
    if not z[o_run + i] > 0.0:
        return 0.0
    return active / (total * _output_power(hp, z, m, o_run, i))


# -- the step ------------------------------------------------------------------------------

@_jit
def recommended_step(
    hp: np.ndarray, z: np.ndarray, A: np.ndarray, y: np.ndarray, h: float
) -> int:
    """One sample held for ``h``: scales, information and factor, change test, box."""
    if not sample_is_finite(A, y):
        return NONFINITE
    m, n = A.shape
    if m != int(hp[HP_OUTPUTS]):
        return WRONG_OUTPUTS
    o = HP_HEAD
    (o_anchor, o_su, o_ws, o_w, o_S, o_run, o_y2, o_r, o_R, o_prev, o_jump, o_U, o_d,
     o_win, _) = _offsets(n, m)
    sc = n
    U = z[o_U:o_U + n * n].reshape((n, n))
    d = z[o_d:o_d + n]
    su = z[o_su:o_su + n]

    # 1. Forgetting: the lazy scale of the stored R_i, r_i, y2_i; d; the prior; W.
    lam = math.exp(-h * hp[HP_INV_MEMORY])
    z[sc + Z_LAZY] *= lam
    z[sc + Z_RHO] *= lam
    for j in range(n):
        d[j] *= lam
    W = lam * z[sc + Z_W] + h
    z[sc + Z_W] = W
    lazy = z[sc + Z_LAZY]
    if lazy < 1e-150:
        for p in range(o_y2, o_R + m * n * n):
            z[p] *= lazy
        z[sc + Z_LAZY] = 1.0
        lazy = 1.0
    inv_lazy = 1.0 / lazy

    # 2. Output scales; a renewal (a weight 4-fold off its target) recombines the
    #    information below.
    z[sc + Z_TIME] += h
    tt = z[sc + Z_TIME]
    renew = False
    for i in range(m):
        yy = y[i] * y[i]
        acc = yy
        for j in range(n):
            ad = A[i, j] * hp[o + n + j]
            acc += ad * ad
        prev = z[o_run + i]
        prev_y = z[o_run + m + i]
        if prev > 0.0:
            acc = min(acc, hp[HP_SCALE_CAP] * prev)
        if prev_y > 0.0:
            yy = min(yy, hp[HP_SCALE_CAP] * prev_y)
        z[o_S + i] += h * acc
        z[o_S + m + i] += h * yy
        z[o_run + i] = max(prev, z[o_S + i] / tt)
        z[o_run + m + i] = max(prev_y, z[o_S + m + i] / tt)
    total, active = _weight_normaliser(hp, z, m, o_run)
    for i in range(m):
        target = _weight_target(hp, z, m, o_run, i, total, active)
        if target == 0.0:
            continue
        wi = z[o_w + i]
        if wi == 0.0:
            # The output's first power: its stored information is this sample alone, so
            # the rank-one update below adds it with the new weight (no rebuild).
            z[o_w + i] = target
        elif wi > hp[HP_RENEW] * target or target > hp[HP_RENEW] * wi:
            renew = True
    if renew:
        for i in range(m):
            target = _weight_target(hp, z, m, o_run, i, total, active)
            if target > 0.0:
                z[o_w + i] = target

    # 3. Per output: a-priori residual of the unconstrained fit, the stored information,
    #    the rank-one update of the factor (with the leverage) and the test's scores.
    detect = hp[HP_DETECT] != 0.0
    guard_jump = False
    x = np.empty(n)
    ad = np.empty(n)
    sigma2 = z[sc + Z_SIGMA2]
    clip = hp[HP_CLIP] * math.sqrt(sigma2) if sigma2 > 0.0 else math.inf
    scored = not renew and z[sc + Z_GUARD] <= 0.0
    lev_sum = 0.0
    for i in range(m):
        ey = y[i]
        for j in range(n):
            ey -= A[i, j] * hp[o + j]
            ad[j] = A[i, j] * hp[o + n + j]
        # stored information, in the output's own units, under the lazy scale
        hl = h * inv_lazy
        base = o_R + i * n * n
        for j in range(n):
            aj = hl * ad[j]
            row = base + j * n
            for q in range(j, n):
                z[row + q] += aj * ad[q]
            z[o_r + i * n + j] += aj * ey
        z[o_y2 + i] += hl * ey * ey
        wi = z[o_w + i]
        sw = math.sqrt(wi)
        # regressor jumps (switched terms): mean absolute change per entry
        for j in range(n):
            at = sw * ad[j]
            pj = o_prev + i * n + j
            delta = abs(at - z[pj])
            mean = z[o_jump + i * n + j]
            if mean > 0.0 and delta > hp[HP_JUMP] * mean \
                    and delta > 1e-12 * (abs(at) + abs(z[pj])):
                guard_jump = True
                delta = hp[HP_JUMP] * mean
            z[o_jump + i * n + j] = mean + (delta - mean) / 256.0 if mean > 0.0 else delta
            z[pj] = at
        if renew:
            continue
        e = sw * ey
        for j in range(n):
            e -= sw * ad[j] * su[j]
        sh = math.sqrt(h * wi)
        for j in range(n):
            x[j] = sh * ad[j]
        lev = ldl_rank_one(U, d, x)
        lev_sum += lev
        if detect and scored:
            ec = min(max(e, -clip * math.sqrt(1.0 + lev)), clip * math.sqrt(1.0 + lev))
            for w in range(N_WINDOWS):
                wb = o_win + w * (n + W_FIELDS)
                for j in range(n):
                    z[wb + j] += h * sw * ad[j] * ec
                z[wb + n + W_E] += h * lev
    if renew:
        _rebuild(hp, z, n, m)
        _reset_windows(z, n, o_win)
    if guard_jump:
        z[sc + Z_GUARD] = hp[HP_GUARD]
    elif z[sc + Z_GUARD] > 0.0:
        z[sc + Z_GUARD] -= 1.0

    # 4. Prior: held within a factor 2 of its schedule (it forgets with the data, and
    #    its schedule decays as the samples accumulate).
    z[sc + Z_SAMPLES] += 1.0
    s = np.empty(n)
    for j in range(n):
        s[j] = min(max(z[j], -1.0), 1.0)
    _keep_prior_on_schedule(hp, z, n, m, s)

    # 5. The unconstrained minimiser and the fit's residual variance.
    g = np.empty(n)
    Y = _gradient_rhs(z, n, m, g)
    for j in range(n):
        su[j] = g[j]
    ldl_solve(U, d, su)
    rss = Y
    for j in range(n):
        rss -= g[j] * su[j]
    dof = m * W - n * hp[HP_PERIOD]
    # 0 stands for "not yet": no more samples than parameters
    sigma2 = max(rss / dof, hp[HP_FLOOR]) if dof > 0.0 else 0.0
    z[sc + Z_SIGMA2] = sigma2

    # 6. Change test: decay the windows, evaluate those that are due and armed.
    if detect:
        window0 = hp[HP_WINDOW0]
        alarm = False
        halve = False
        shrink = 1.0
        tmax = 0.0
        for w in range(N_WINDOWS):
            wb = o_win + w * (n + W_FIELDS)
            f = wb + n
            L = window0 * 4.0**w
            lw = 1.0 - 1.0 / L
            for j in range(n):
                z[wb + j] *= lw
            z[f + W_E] *= lw * lw
            z[f + W_AGE] += 1.0
            z[f + W_NEXT] -= 1.0
            if z[f + W_NEXT] > 0.0:
                continue
            z[f + W_NEXT] = max(1.0, math.floor(L / 8.0))
            armed = (W >= hp[HP_ARM] * L * hp[HP_PERIOD] and z[f + W_AGE] >= 2.0 * L
                     and z[f + W_E] > 0.0 and sigma2 > 0.0)
            # Nothing is learnt, nor tested, before the prior has faded to its floor: until
            # then the fit is still converging (the first samples, or a weak direction),
            # and its residual says so, not what the null of the record is.
            if not armed or _prior_target(hp, z, n) > hp[HP_PRIOR_FLOOR]:
                continue
            # The residual variance of the window's own past (one window length back):
            # right after a change the fit's variance jumps with the misfit itself, and
            # normalising by it would hide the change it measures.
            s2_ref = z[f + W_S2]
            s2_test = min(sigma2, s2_ref) if s2_ref > 0.0 else sigma2
            z[f + W_S2] = sigma2 if s2_ref <= 0.0 else s2_ref + (sigma2 - s2_ref) / 8.0
            q = ldl_quadratic(U, d, z[wb:wb + n], x)
            T = q / (s2_test * z[f + W_E])
            thr = _threshold(z, f + W_MU, n, hp[HP_ZALARM])
            thr_young = YOUNG_MARGIN * _threshold(z, f + W_YMU, n, hp[HP_ZALARM])
            if T > thr:
                z[f + W_ABOVE] += 1.0
            else:
                z[f + W_ABOVE] = 0.0
            tmax = max(tmax, T / thr)
            if z[f + W_COUNT] == 0.0:
                z[f + W_BORN] = tt
            # The null is learnt over at least half of the record so far, so that it has
            # seen the slow structure of the excitation (model error and noise in the
            # regressors change the statistic along the excitation's cycle).
            learnt = z[f + W_COUNT] >= MIN_LEARNED and tt - z[f + W_BORN] >= 0.5 * tt
            if learnt and z[f + W_ABOVE] >= PERSISTENCE:
                alarm = True
            # Learn the null, winsorised at the threshold.
            a = max(1.0 / (z[f + W_COUNT] + PRIOR_EVALUATIONS), hp[HP_LEARN])
            Tc = min(T, thr)
            z[f + W_MU] += a * (Tc - z[f + W_MU])
            z[f + W_M2] += a * (Tc * Tc - z[f + W_M2])
            z[f + W_COUNT] += 1.0
            # The young null: learnt only over the first SEGMENT_LEARNING evaluations of
            # each segment (after a restart or a renewed output scale; a shortening of
            # the memory does not start it again). A drift makes the statistic grow with
            # the segment's age, a model error or coloured noise does not; persistently
            # above the young null, the information is multiplied by
            # max(1/4, level/T^y) (a shorter memory while the data keep disagreeing).
            # The young statistic is in the young residual variance's units: a drift
            # raises the fit's own variance with the misfit it causes, and normalising by
            # today's variance would cancel the growth the young null is there to see (in
            # exact data the misfit is all of the variance).
            ys2 = z[f + W_YS2]
            Ty = T * s2_test / ys2 if ys2 > 0.0 else T
            if Ty > thr_young:
                z[f + W_YABOVE] += 1.0
            else:
                z[f + W_YABOVE] = 0.0
            if z[f + W_YCOUNT] >= MIN_LEARNED and z[f + W_YABOVE] >= PERSISTENCE:
                halve = True
                shrink = min(shrink, max(0.25, thr_young / Ty))
                z[f + W_YABOVE] = 0.0
            if z[f + W_SEGMENT] < SEGMENT_LEARNING:
                Tc = min(Ty, thr_young)
                a = max(1.0 / (z[f + W_YCOUNT] + PRIOR_EVALUATIONS), hp[HP_LEARN])
                z[f + W_YMU] += a * (Tc - z[f + W_YMU])
                z[f + W_YM2] += a * (Tc * Tc - z[f + W_YM2])
                # the young variance is this segment's own: its mean over the segment's
                # young evaluations (a restart or a new output scale starts it again)
                z[f + W_YS2] = (s2_test if ys2 <= 0.0
                                else ys2 + (s2_test - ys2) / (z[f + W_SEGMENT] + 1.0))
                z[f + W_YCOUNT] += 1.0
            z[f + W_SEGMENT] += 1.0
        z[sc + Z_T_MAX] = tmax
        if halve and not alarm:
            _scale_information(z, n, m, shrink)
            z[sc + Z_HALVINGS] += 1.0
        if alarm:
            _restart(hp, z, n, m)
        if (alarm or halve) and _keep_prior_on_schedule(hp, z, n, m, s):
            Y = _gradient_rhs(z, n, m, g)
            for j in range(n):
                su[j] = g[j]
            ldl_solve(U, d, su)

    # 7. The box.
    ws = z[o_ws:o_ws + n]
    for j in range(n):
        if ws[j] != 0.0:
            s[j] = ws[j]
    z[sc + Z_QP_ITERATIONS] = box_qp_factored(U, d, su, s, ws, 4 * n + 10)
    for j in range(n):
        z[j] = min(max(s[j], -1.0), 1.0)
    for p in range(o_anchor):
        if not math.isfinite(z[p]):
            return NONFINITE
    for j in range(n):
        if not (math.isfinite(su[j]) and d[j] > 0.0 and math.isfinite(d[j])):
            return NONFINITE
    return OK


def init_state(hp: np.ndarray, n: int, m: int, s0: np.ndarray) -> np.ndarray:
    """State at ``s0`` (box units) with only the prior as information."""
    z = np.zeros(state_size(n, m))
    z[:n] = s0
    (o_anchor, o_su, _, _, _, _, _, _, _, _, _, o_U, o_d, o_win, _) = _offsets(n, m)
    z[n + Z_LAZY] = 1.0
    z[n + Z_RHO] = hp[HP_PRIOR]
    z[o_anchor:o_anchor + n] = s0
    z[o_su:o_su + n] = s0
    z[o_U:o_U + n * n].reshape(n, n)[np.diag_indices(n)] = 1.0
    z[o_d:o_d + n] = hp[HP_PRIOR]
    for w in range(N_WINDOWS):
        f = o_win + w * (n + W_FIELDS) + n
        z[f + W_MU] = 1.0
        z[f + W_M2] = 1.0 + 2.0 / n
        z[f + W_YMU] = 1.0
        z[f + W_YM2] = 1.0 + 2.0 / n
    return z
