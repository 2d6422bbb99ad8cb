"""Straightforward NumPy per-sample loops of the Hopfield and gradient replays (m = 1).

The baseline a user would write without a compiler: a Python ``for`` over samples with
NumPy vector operations inside, the same maths as
:func:`hopfield_id.estimators._kernels.hopfield_step` / ``gradient_step`` driven by
``_engine.run`` (read out, record the estimate and its prediction error, then step).
"""

from __future__ import annotations

import numpy as np


def _phi(lam: float, h: float) -> float:
    x = h * lam
    if x < 1e-8:
        return h * (1.0 - 0.5 * x)
    return -np.expm1(-x) / lam


def hopfield_run(hp: np.ndarray, z: np.ndarray, A: np.ndarray, y: np.ndarray,
                 dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Replay ``(A (N, 1, n), y (N, 1))``; returns estimates (N, n) and errors (N, 1)."""
    N, _, n = A.shape
    beta, nmin = hp[0], int(hp[1])
    c, d = hp[2:2 + n], hp[2 + n:2 + 2 * n]
    lo, up = hp[2 + 2 * n:2 + 3 * n], hp[2 + 3 * n:2 + 4 * n]
    tol, nmax = hp[2 + 4 * n], hp[3 + 4 * n]
    z = z.copy()
    thetas = np.empty((N, n))
    errors = np.empty((N, 1))
    for k in range(N):
        a, yk = A[k, 0], y[k, 0]
        theta = np.clip(c + d * np.tanh(z / beta), lo, up)
        thetas[k] = theta
        errors[k, 0] = a @ theta - yk
        ad = a * d
        nsub = nmin
        for sub in range(nmax_int := int(nmax)):
            if sub >= nsub:
                break
            s = np.tanh(z / beta)
            g = ad @ (ad * (1.0 - s * s))
            e0 = a @ (c + d * s) - yk
            if sub == 0:
                r = np.max(np.abs(ad)) * _phi(g / beta, dt / nmin) * abs(e0) / beta
                if r > tol:
                    nsub = int(min(np.ceil(nmin * r / tol), nmax_int))
            z -= ad * (_phi(g / beta, dt / nsub) * e0)
    return thetas, errors


def gradient_run(gain: np.ndarray, z: np.ndarray, A: np.ndarray, y: np.ndarray,
                 dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Replay of the exact zero-order-hold gradient law; same outputs as above."""
    N, _, n = A.shape
    z = z.copy()
    thetas = np.empty((N, n))
    errors = np.empty((N, 1))
    for k in range(N):
        a = A[k, 0]
        thetas[k] = z
        e0 = a @ z - y[k, 0]
        errors[k, 0] = e0
        z -= 2.0 * gain * a * (_phi(2.0 * (a * gain) @ a, dt) * e0)
    return thetas, errors
