"""Shared fixtures."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


def pe_regression(rng: np.random.Generator, N: int, theta: np.ndarray, m: int = 1,
                  scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """A persistently exciting regression: smooth multisine regressors, exact outputs."""
    n = theta.size
    t = np.arange(N) * 1e-3
    A = np.empty((N, m, n))
    for i in range(m):
        for j in range(n):
            f1, f2 = 0.3 + 0.7 * j + 0.11 * i, 1.7 + 0.9 * j + 0.23 * i
            A[:, i, j] = scale * (np.sin(2 * np.pi * f1 * t + j) + 0.5 * np.cos(2 * np.pi * f2 * t))
    y = A @ theta
    return A, y
