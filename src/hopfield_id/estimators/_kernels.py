"""Compiled steps of the first-order estimators (gradient and Hopfield).

Every estimator step has the signature ``step(hp, z, A, y, h) -> status`` and updates its
state vector ``z`` in place from one regression sample ``(A, y)`` held constant for a time
``h`` (zero-order hold). ``hp`` packs the frozen hyperparameters. ``status`` is 0 on
success and `NONFINITE` when the sample or the new state is not finite, or when a
quantity the step needs (a gain, the prediction error) overflows: a step never drops a
sample silently, the caller raises instead.

Both continuous-time laws move the estimate along the row space of the held regressor,
which gives an exact reduction to $m$ dimensions. Writing the estimate as
$\\vartheta = \\vartheta_0 + M A^\\top \\xi$ (with $M = 2K$ for the gradient law
and the state $\\mu = \\mu_0 + D A^\\top \\xi$ for the network), both become

$$
\\dot\\xi = -e(\\xi), \\qquad \\xi(0) = 0 ,
$$

with $e$ the prediction error. For the gradient law $e$ is affine in
$\\xi$, $\\dot\\xi = -e_0 - G\\xi$ with $G = 2AKA^\\top$, and the solution
after $h$ is exact:
$\\xi(h) = -Q\\,\\mathrm{diag}\\big((1 - e^{-h\\lambda_i})/\\lambda_i\\big)Q^\\top e_0$,
$G = Q\\Lambda Q^\\top$. For the network the same formula with the Jacobian
$G = A D\\,\\mathrm{diag}((1 - s_i^2)/\\beta)\\,D A^\\top$ evaluated at the start of a
sub-step is the exponential Rosenbrock-Euler method: second order, exact on the linear
part and stable for any step, so stiff gains do not make the integrator oscillate.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .._numba_cache import invalidate_with_siblings

# Status codes of every kernel step (messages: ``_refusals.py``).
OK = 0
NONFINITE = 1
#: The sample has another number of outputs than the estimator's state was made for.
WRONG_OUTPUTS = 2


# Cached functions here may inline code of any estimators/_*.py (see _numba_cache).
invalidate_with_siblings(__file__)

_jit = numba.njit(cache=True, fastmath=False, nogil=True)
# Helpers of the hot m = 1 paths are inlined at Numba-IR level: every call of a compiled
# function with array arguments costs an atomic reference-count increment and decrement
# per array, which for n = 3 took a third of the step's time (perf, ``lock incq``).
_jit_inline = numba.njit(cache=True, fastmath=False, nogil=True, inline="always")


@_jit
def phi_gain(lam: float, h: float) -> float:
    """$(1 - e^{-h\\lambda})/\\lambda$, continuous at $\\lambda = 0$."""
    x = h * lam
    if x < 1e-8:
        return h * (1.0 - 0.5 * x)
    return -math.expm1(-x) / lam


@_jit_inline
def fast_tanh(u: float) -> float:
    """$\\tanh u = \\mathrm{expm1}(2u)/(\\mathrm{expm1}(2u) + 2)$.

    Within 2.3e-16 of ``math.tanh`` (checked on 1e6 points) and about a quarter cheaper
    with glibc, which is a tenth of a first-order Hopfield step. Past |u| = 20 tanh is
    +-1 to double precision (and expm1(2u) would overflow beyond 354).
    """
    if u > 20.0:
        return 1.0
    if u < -20.0:
        return -1.0
    e = math.expm1(2.0 * u)
    return e / (e + 2.0)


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


@_jit
def system_is_finite(G: np.ndarray, e: np.ndarray) -> bool:
    """Whether the m x m matrix and the right-hand side of an exponential step are finite.

    Checked before `exponential_solve`: the eigen-decomposition raises on inf/NaN,
    and an overflowed gain would make the step a silent no-op (phi_gain(inf) = 0).
    """
    m = e.shape[0]
    for i in range(m):
        if not math.isfinite(e[i]):
            return False
        for r in range(m):
            if not math.isfinite(G[i, r]):
                return False
    return True


# -- gradient law:  theta' = -2 K A^T (A theta - y) ------------------------------------
# hp = [k_1 .. k_n];  z = theta (full parameter values)


@_jit
def gradient_step(hp: np.ndarray, z: np.ndarray, A: np.ndarray, y: np.ndarray, h: float) -> int:
    """Exact zero-order-hold step of the gradient estimator (paper Eq. 3)."""
    m, n = A.shape
    if m == 1:
        # One output: G is a scalar; no allocation, and the finiteness check rides along
        # the pass that forms e0 and g (z is not touched before the check is complete).
        y0 = y[0]
        finite = math.isfinite(y0)
        e0 = -y0
        g = 0.0
        for j in range(n):
            a = A[0, j]
            finite = finite and math.isfinite(a)
            e0 += a * z[j]
            g += a * hp[j] * a
        lam = 2.0 * g
        # An overflowed gain would give phi_gain(inf) = 0, a silent no-op step.
        if not (finite and math.isfinite(lam) and math.isfinite(e0)):
            return NONFINITE
        xi0 = phi_gain(lam, h) * e0
        for j in range(n):
            z[j] -= 2.0 * hp[j] * A[0, j] * xi0
        return OK
    if not sample_is_finite(A, y):
        return NONFINITE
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
    if not system_is_finite(G, e):
        return NONFINITE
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


@_jit_inline
def gradient_m1_step_at(
    hp: np.ndarray,
    z: np.ndarray,
    As: np.ndarray,
    ys: np.ndarray,
    k: int,
    h: float,
    thetas: np.ndarray,
    errors: np.ndarray,
    row: int,
) -> int:
    """Replay form of `gradient_step` for one output: records the estimate and its
    prediction error at ``row``, then steps, reading sample ``k`` by index."""
    n = As.shape[2]
    y0 = ys[k, 0]
    finite = math.isfinite(y0)
    e0 = -y0
    g = 0.0
    for j in range(n):
        a = As[k, 0, j]
        finite = finite and math.isfinite(a)
        thetas[row, j] = z[j]
        e0 += a * z[j]
        g += a * hp[j] * a
    errors[row, 0] = e0
    lam = 2.0 * g
    if not (finite and math.isfinite(lam) and math.isfinite(e0)):
        return NONFINITE
    xi0 = phi_gain(lam, h) * e0
    for j in range(n):
        z[j] -= 2.0 * hp[j] * As[k, 0, j] * xi0
    return OK


# -- Hopfield network:  mu' = W s - I = -D A^T (A (c + D s) - y),  s = tanh(mu / beta) --
# hp = [beta, substeps, c_1..c_n, d_1..d_n, lower_1..lower_n, upper_1..upper_n,
#       step_tolerance, max_substeps];  z = mu
#
# Indices into hp are written out (hp[2 + j], ...) instead of slicing c = hp[2:2 + n]:
# a slice is an array view whose creation and reference counting cost as much as the
# whole m = 1 arithmetic of a small model.
#
# Sub-steps: at least ``substeps`` per sample; more where one sub-step would move some
# tanh argument mu_j / beta by more than ``step_tolerance`` (the exponential step is exact
# for the linearisation, so its error is set by how far tanh bends over the step). The
# count is decided once per sample from the first sub-step's prediction, uniform within
# the sample, and capped at ``max_substeps``.


@_jit_inline
def _clamp_to_box(hp: np.ndarray, n: int, j: int, th: float) -> float:
    # c + d*tanh can round one ulp past a bound when tanh saturates at +-1.
    return min(max(th, hp[2 + 2 * n + j]), hp[2 + 3 * n + j])


@_jit_inline
def _refined_substeps(hp: np.ndarray, n: int, r: float, nmin: int) -> int:
    """Sub-step count giving a tanh-argument change of at most ``step_tolerance``, given
    the change ``r`` predicted for one of ``nmin`` sub-steps."""
    tol = hp[2 + 4 * n]
    if r <= tol:
        return nmin
    want = nmin * r / tol
    cap = hp[3 + 4 * n]
    # Compared as floats: a huge residual (y = 1e25) makes ``want`` exceed the int64
    # range, and ceil() of it wrapped to a negative count that skipped the sample. The
    # negated test also sends inf and NaN to the cap.
    if not want < cap:
        return int(cap)
    return math.ceil(want)


@_jit
def hopfield_readout(hp: np.ndarray, z: np.ndarray, theta: np.ndarray) -> None:
    """$\\theta = c + D\\tanh(\\mu/\\beta)$."""
    n = theta.shape[0]
    # Multiplying by 1/beta, as the replay kernel does, keeps the two read-outs identical.
    inv_beta = 1.0 / hp[0]
    for j in range(n):
        th = hp[2 + j] + hp[2 + n + j] * fast_tanh(z[j] * inv_beta)
        theta[j] = _clamp_to_box(hp, n, j, th)


@_jit_inline
def hopfield_m1_step_at(
    hp: np.ndarray,
    z: np.ndarray,
    As: np.ndarray,
    ys: np.ndarray,
    k: int,
    h: float,
    thetas: np.ndarray,
    errors: np.ndarray,
    row: int,
    write: bool,
) -> int:
    """One held sample ``(As[k], ys[k])`` with one output, integrated in place on ``z``.

    With ``write``, the estimate before the step goes to ``thetas[row]`` and its
    prediction error to ``errors[row, 0]`` in the same pass that forms the first
    sub-step, so a replay evaluates each tanh once for both. Samples are read by index,
    not through views.
    """
    n = As.shape[2]
    beta = hp[0]
    # One division per sample instead of one per parameter and sub-step.
    inv_beta = 1.0 / beta
    y0 = ys[k, 0]
    finite = math.isfinite(y0)
    e0 = -y0
    ec = -y0
    lam = 0.0
    amax = 0.0
    for j in range(n):
        s = fast_tanh(z[j] * inv_beta)
        dj = hp[2 + n + j]
        aj = As[k, 0, j]
        finite = finite and math.isfinite(aj)
        th = hp[2 + j] + dj * s
        if write:
            tc = _clamp_to_box(hp, n, j, th)
            thetas[row, j] = tc
            ec += aj * tc
        a = aj * dj
        lam += a * a * (1.0 - s * s)
        e0 += aj * th
        amax = max(amax, abs(a))
    if write:
        errors[row, 0] = ec
    rate = lam * inv_beta
    # An overflowed rate would give phi_gain(inf) = 0: the sample would be dropped.
    if not (finite and math.isfinite(rate) and math.isfinite(e0)):
        return NONFINITE
    nmin = int(hp[1])
    hs = h / nmin
    phi = phi_gain(rate, hs)
    nsub = _refined_substeps(hp, n, amax * phi * abs(e0) * inv_beta, nmin)
    if nsub != nmin:
        hs = h / nsub
        phi = phi_gain(rate, hs)
    for sub in range(nsub):
        if sub > 0:
            e0 = -y0
            lam = 0.0
            for j in range(n):
                s = fast_tanh(z[j] * inv_beta)
                a = As[k, 0, j] * hp[2 + n + j]
                lam += a * a * (1.0 - s * s)
                e0 += As[k, 0, j] * (hp[2 + j] + hp[2 + n + j] * s)
            rate = lam * inv_beta
            if not (math.isfinite(rate) and math.isfinite(e0)):
                return NONFINITE
            phi = phi_gain(rate, hs)
        xi0 = phi * e0
        for j in range(n):
            z[j] -= hp[2 + n + j] * As[k, 0, j] * xi0
    for j in range(n):
        if not math.isfinite(z[j]):
            return NONFINITE
    return OK


@_jit
def _hopfield_general(
    hp: np.ndarray, z: np.ndarray, A: np.ndarray, y: np.ndarray, h: float
) -> int:
    """Any number of outputs: the m x m Jacobian is diagonalised each sub-step."""
    m, n = A.shape
    beta = hp[0]
    nmin = int(hp[1])
    e = np.empty(m)
    w = np.empty(n)
    G = np.empty((m, m))
    xi = np.empty(m)
    nsub = nmin
    hs = h / nmin
    sub = 0
    while sub < nsub:
        for i in range(m):
            e[i] = -y[i]
        for j in range(n):
            dj = hp[2 + n + j]
            s = fast_tanh(z[j] / beta)
            w[j] = dj * dj * (1.0 - s * s) / beta
            th = hp[2 + j] + dj * s
            for i in range(m):
                e[i] += A[i, j] * th
        for i in range(m):
            for r in range(i, m):
                acc = 0.0
                for j in range(n):
                    acc += A[i, j] * w[j] * A[r, j]
                G[i, r] = acc
                G[r, i] = acc
        if not system_is_finite(G, e):
            return NONFINITE
        exponential_solve(G, e, hs, xi)
        if sub == 0:
            change = 0.0
            for j in range(n):
                acc = 0.0
                for i in range(m):
                    acc += A[i, j] * xi[i]
                change = max(change, abs(hp[2 + n + j] * acc) / beta)
            refined = _refined_substeps(hp, n, change, nmin)
            if refined != nmin:
                nsub = refined
                hs = h / nsub
                exponential_solve(G, e, hs, xi)
        for j in range(n):
            acc = 0.0
            for i in range(m):
                acc += A[i, j] * xi[i]
            z[j] -= hp[2 + n + j] * acc
        sub += 1
    for j in range(n):
        if not math.isfinite(z[j]):
            return NONFINITE
    return OK


@_jit
def hopfield_step(hp: np.ndarray, z: np.ndarray, A: np.ndarray, y: np.ndarray, h: float) -> int:
    """Exponential Rosenbrock-Euler sub-steps of the first-order Hopfield network."""
    m, n = A.shape
    if m == 1:
        # Copies, not reshapes: A may be a strided view (a broadcast batch). The replay
        # loop in _engine calls the kernel on the record directly and never comes here.
        As = np.empty((1, 1, n))
        ys = np.empty((1, 1))
        for j in range(n):
            As[0, 0, j] = A[0, j]
        ys[0, 0] = y[0]
        # ys doubles as the (unused) output buffers: nothing is written when write is False.
        return hopfield_m1_step_at(hp, z, As, ys, 0, h, ys, ys, 0, False)
    if not sample_is_finite(A, y):
        return NONFINITE
    return _hopfield_general(hp, z, A, y, h)
