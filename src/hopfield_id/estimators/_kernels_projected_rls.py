"""Compiled step of [`ProjectedRLS`][hopfield_id.estimators.ProjectedRLS].

Recursive least squares with forgetting (the arithmetic of
`hopfield_id.estimators._kernels_ls.rls_step`, operation for operation) whose
estimate is clipped onto the box after every output row, plus two windup guards:

* the trace bound and covariance reset of the plain RLS (no excitation: P would grow as
  $\\lambda^{-k}$);
* saturated coordinates are left out of the update. A coordinate is saturated when it
  sits on a bound and the unconstrained update would push it further out; the row is then
  processed with those regressor columns set to zero, i.e. as the measurement
  $y - a_S\\theta_S = a_F\\theta_F$ of the free parameters with the pinned ones
  known. P loses no variance through the pinned columns, so the gain in a pinned
  direction is not used up on information the clipped estimate cannot hold.

hp = [lambda, trace_bound, lower (n), upper (n), P0 (n*n)];  z = [theta (n), P (n*n)]
"""

from __future__ import annotations

import numba
import numpy as np

from .._numba_cache import invalidate_with_siblings
from ._kernels import NONFINITE, OK, sample_is_finite
from ._kernels_ls import (
    P_INDEFINITE,
    _finite,
    _guard_covariance,
    _scale_covariance,
    row_update,
)

# Cached functions here may inline code of any estimators/_*.py (see _numba_cache).
invalidate_with_siblings(__file__)

_jit = numba.njit(cache=True, fastmath=False, nogil=True)


@_jit
def projected_rls_readout(hp: np.ndarray, z: np.ndarray, theta: np.ndarray) -> None:
    """The estimate is kept (clipped) in ``z[:n]``."""
    for j in range(theta.shape[0]):
        theta[j] = z[j]


@_jit
def projected_rls_step(
    hp: np.ndarray, z: np.ndarray, A: np.ndarray, y: np.ndarray, h: float
) -> int:
    """Forgetting, then per output: saturation check, RLS row update, clip to the box."""
    if not sample_is_finite(A, y):
        return NONFINITE
    m, n = A.shape
    lo = hp[2 : 2 + n]
    hi = hp[2 + n : 2 + 2 * n]
    _scale_covariance(z, n, 1.0 / hp[0])
    a = np.empty(n)
    g = np.empty(n)
    for i in range(m):
        # Direction of the unconstrained update of each coordinate: sign(g_j * e).
        e = y[i]
        for j in range(n):
            e -= A[i, j] * z[j]
        pinned = False
        for r in range(n):
            acc = 0.0
            for j in range(n):
                acc += z[n + r * n + j] * A[i, j]
            push = acc * e
            out = (z[r] >= hi[r] and push > 0.0) or (z[r] <= lo[r] and push < 0.0)
            a[r] = 0.0 if out else A[i, r]
            pinned = pinned or out
        if pinned:
            # The pinned parameters' share of the prediction moves to the output side.
            yi = y[i]
            for j in range(n):
                if a[j] == 0.0 and A[i, j] != 0.0:
                    yi -= A[i, j] * z[j]
            status = row_update(z, a, yi, g, 1.0)
        else:
            status = row_update(z, a, y[i], g, 1.0)
        # An indefinite P changed nothing; the guard below resets it, and the next rows
        # still count.
        if status != OK and status != P_INDEFINITE:
            return status
        for j in range(n):
            z[j] = min(max(z[j], lo[j]), hi[j])
    _guard_covariance(z, n, hp[2 + 2 * n :], hp[1])
    return OK if _finite(z) else NONFINITE
