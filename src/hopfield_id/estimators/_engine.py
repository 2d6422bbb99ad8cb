"""One compiled loop for every regression estimator.

Numba's on-disk cache cannot store functions that receive other jitted functions as
arguments or closures over them, so the estimators are selected by an integer ``kind``
inside a few module-level dispatch functions. The branch is perfectly predictable and
costs nothing measurable; in exchange every loop below is compiled once and cached.

To add an estimator: write its ``*_step`` and ``*_readout`` kernels, give it a new code
below, and add one branch to :func:`step` and :func:`readout`.
"""

from __future__ import annotations

from pathlib import Path

import numba
import numpy as np

from .._numba_cache import invalidate_if_changed
from . import _kernels as K
from . import _kernels_filtered as KF
from . import _kernels_ls as LS

# The loops below inline kernels from other files; see _numba_cache.
invalidate_if_changed(__file__, [str(p) for p in Path(__file__).parent.glob("_kernels*.py")])

GRADIENT = 0
HOPFIELD = 1
RLS = 2
KALMAN = 3
NLMS = 4
SLIDING_WINDOW = 5
CONTINUOUS_LS = 6
FILTERED_HOPFIELD = 7

UNKNOWN_KIND = -1

_jit = numba.njit(cache=True, fastmath=False, nogil=True)


@_jit
def step(kind: int, hp: np.ndarray, z: np.ndarray, A: np.ndarray, y: np.ndarray, h: float) -> int:
    """Advance state ``z`` of estimator ``kind`` by one sample held for ``h``."""
    if kind == GRADIENT:
        return K.gradient_step(hp, z, A, y, h)
    if kind == HOPFIELD:
        return K.hopfield_step(hp, z, A, y, h)
    if kind == RLS:
        return LS.rls_step(hp, z, A, y, h)
    if kind == KALMAN:
        return LS.kalman_step(hp, z, A, y, h)
    if kind == NLMS:
        return LS.nlms_step(hp, z, A, y, h)
    if kind == SLIDING_WINDOW:
        return LS.window_step(hp, z, A, y, h)
    if kind == CONTINUOUS_LS:
        return LS.continuous_ls_step(hp, z, A, y, h)
    if kind == FILTERED_HOPFIELD:
        return KF.filtered_hopfield_step(hp, z, A, y, h)
    return UNKNOWN_KIND


@_jit
def readout(kind: int, hp: np.ndarray, z: np.ndarray, theta: np.ndarray) -> None:
    """Write the parameter estimate held in state ``z`` to ``theta``."""
    if kind == GRADIENT:
        K.gradient_readout(hp, z, theta)
    elif kind == HOPFIELD:
        K.hopfield_readout(hp, z, theta)
    elif kind == FILTERED_HOPFIELD:
        KF.filtered_hopfield_readout(hp, z, theta)
    elif RLS <= kind <= CONTINUOUS_LS:
        # These keep the estimate in the first n entries of the state.
        LS.theta_readout(hp, z, theta)


@_jit
def step_one_output(
    kind: int, hp: np.ndarray, z: np.ndarray, a: np.ndarray, y0: float, h: float
) -> int:
    """:func:`step` for one output given as a regressor row ``a`` and a scalar ``y0``:
    the per-sample API's common case, without building 2-D arrays in Python."""
    n = a.shape[0]
    A = np.empty((1, n))
    y = np.empty(1)
    for j in range(n):
        A[0, j] = a[j]
    y[0] = y0
    return step(kind, hp, z, A, y, h)


@numba.njit(cache=True, fastmath=False, nogil=True, inline="always")
def _step_at(
    kind: int,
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
    """Record the estimate before sample ``k`` and its prediction error at ``row``, then
    step. The first-order laws with one output use their fused kernels, which read the
    sample by index and record while stepping (no per-sample views or array calls)."""
    m = As.shape[1]
    if m == 1 and kind == HOPFIELD:
        return K.hopfield_m1_step_at(hp, z, As, ys, k, h, thetas, errors, row, True)
    if m == 1 and kind == GRADIENT:
        return K.gradient_m1_step_at(hp, z, As, ys, k, h, thetas, errors, row)
    n = As.shape[2]
    readout(kind, hp, z, thetas[row])
    for i in range(m):
        acc = -ys[k, i]
        for j in range(n):
            acc += As[k, i, j] * thetas[row, j]
        errors[row, i] = acc
    return step(kind, hp, z, As[k], ys[k], h)


@_jit
def run(
    kind: int,
    hp: np.ndarray,
    z: np.ndarray,
    As: np.ndarray,
    ys: np.ndarray,
    dts: np.ndarray,
    thetas: np.ndarray,
    errors: np.ndarray,
) -> int:
    """Replay a record; ``thetas[k]`` is the estimate available at sample ``k`` (before it
    is used) and ``errors[k] = A_k thetas[k] - y_k`` its prediction error.

    Returns -1 on success, else the index of the sample whose step failed.
    """
    for k in range(As.shape[0]):
        if _step_at(kind, hp, z, As, ys, k, dts[k], thetas, errors, k) != 0:
            return k
    return -1


@numba.njit(cache=True, parallel=True, nogil=True)
def run_batch(
    kind: int,
    hp: np.ndarray,
    z: np.ndarray,
    As: np.ndarray,
    ys: np.ndarray,
    dts: np.ndarray,
    thetas: np.ndarray,
    errors: np.ndarray,
    failed_at: np.ndarray,
) -> None:
    """:func:`run` over a leading batch axis of every array, in parallel threads."""
    B = z.shape[0]
    for b in numba.prange(B):
        failed_at[b] = run(kind, hp[b], z[b], As[b], ys[b], dts, thetas[b], errors[b])


@_jit
def run_every(
    kind: int,
    hp: np.ndarray,
    z: np.ndarray,
    As: np.ndarray,
    ys: np.ndarray,
    dts: np.ndarray,
    every: int,
    thetas: np.ndarray,
    errors: np.ndarray,
    sq_errors: np.ndarray,
) -> int:
    """:func:`run` recording only every ``every``-th sample (row ``k // every`` holds
    sample ``k``), plus the sum over *all* samples of the squared prediction error of
    each output in ``sq_errors``. Long batches then need not hold their trajectories.

    Returns -1 on success, else the index of the sample whose step failed.
    """
    N = As.shape[0]
    m = As.shape[1]
    n = As.shape[2]
    theta = np.empty((1, n))
    err = np.empty((1, m))
    for i in range(m):
        sq_errors[i] = 0.0
    for k in range(N):
        status = _step_at(kind, hp, z, As, ys, k, dts[k], theta, err, 0)
        for i in range(m):
            sq_errors[i] += err[0, i] * err[0, i]
        if k % every == 0:
            r = k // every
            for j in range(n):
                thetas[r, j] = theta[0, j]
            for i in range(m):
                errors[r, i] = err[0, i]
        if status != 0:
            return k
    return -1


@numba.njit(cache=True, parallel=True, nogil=True)
def run_batch_every(
    kind: int,
    hp: np.ndarray,
    z: np.ndarray,
    As: np.ndarray,
    ys: np.ndarray,
    dts: np.ndarray,
    every: int,
    thetas: np.ndarray,
    errors: np.ndarray,
    sq_errors: np.ndarray,
    failed_at: np.ndarray,
) -> None:
    """:func:`run_every` over a leading batch axis, in parallel threads."""
    B = z.shape[0]
    for b in numba.prange(B):
        failed_at[b] = run_every(kind, hp[b], z[b], As[b], ys[b], dts, every, thetas[b],
                                 errors[b], sq_errors[b])
