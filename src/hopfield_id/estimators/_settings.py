"""Validation of the settings shared by the least-squares estimators.

Each check raises [`SettingError`][hopfield_id.errors.SettingError] naming the option, what it
must be and what was received.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import Arg, SettingError
from .base import parameter_vector

__all__ = [
    "CovarianceInState",
    "covariance_and_bound",
    "covariance_matrix",
    "estimate_size",
    "optional_bound",
]


def estimate_size(theta0: Any) -> tuple[int, np.ndarray]:
    """Number of parameters and the validated default estimate."""
    arr = np.asarray(theta0, dtype=float).reshape(-1)
    if arr.size == 0:
        raise SettingError(Arg("theta0"), " must hold at least one parameter")
    return arr.size, parameter_vector(arr, arr.size, "theta0")


def checked_forgetting_factor(value: Any) -> float:
    """A forgetting factor $\\lambda \\in (0, 1]$ per sample, as a float."""
    try:
        lam = float(value)
    except (TypeError, ValueError) as exc:
        raise SettingError(Arg("forgetting_factor"), f" must be a number, got {value!r}") from exc
    if not (0.0 < lam <= 1.0):
        raise SettingError(Arg("forgetting_factor"), f" must be in (0, 1]; got {value!r}")
    return lam


def exponential_weights(factor: float, samples: int) -> np.ndarray:
    """$w_k = q^{N-1-k}$, $k = 0..N-1$: the weight of each of the last ``samples``
    samples under forgetting factor ``factor`` per sample (the last sample weighs 1)."""
    return np.power(float(factor), np.arange(int(samples) - 1, -1, -1, dtype=float))


def covariance_matrix(value: Any, n: int, name: str, *, definite: bool) -> np.ndarray:
    """An ``n x n`` symmetric matrix from a scalar (times I), a diagonal or a matrix.

    ``definite=True`` demands positive definite (an initial covariance), else positive
    semi-definite (a process noise covariance).
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise SettingError(Arg(name), f" must be numeric, got {value!r}") from exc
    if arr.ndim == 0:
        arr = float(arr) * np.eye(n)
    elif arr.ndim == 1:
        if arr.shape != (n,):
            raise SettingError(Arg(name), f" as a diagonal must have length {n}; got {arr.shape}")
        arr = np.diag(arr)
    if arr.shape != (n, n):
        raise SettingError(
            Arg(name), f" must be a scalar, a length-{n} diagonal or an {n}x{n} matrix; "
            f"got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise SettingError(Arg(name), f" must be finite, got {arr.tolist()}")
    if not np.allclose(arr, arr.T, rtol=1e-12, atol=0.0):
        raise SettingError(Arg(name), f" must be symmetric; got {arr.tolist()}")
    arr = 0.5 * (arr + arr.T)
    eig = np.linalg.eigvalsh(arr)
    kind = "positive definite" if definite else "positive semi-definite"
    ok = eig.min() > 0 if definite else eig.min() >= -1e-14 * max(eig.max(), 1.0)
    if not ok:
        raise SettingError(
            Arg(name), f" must be {kind} (a covariance); its smallest eigenvalue is {eig.min():.6g}"
        )
    return np.ascontiguousarray(arr)


def optional_bound(value: float | None, name: str) -> float:
    """A positive bound, or None for no bound (stored as +inf)."""
    if value is None:
        return float("inf")
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise SettingError(Arg(name), f" must be a number or None, got {value!r}") from exc
    if not (np.isfinite(v) and v > 0):
        raise SettingError(Arg(name), " must be finite and > 0 (or None for no bound), got "
                           f"{value!r}")
    return v


def matrix_setting(P: np.ndarray) -> float | list[float] | list[list[float]]:
    """Compact JSON form of a covariance: scalar if c*I, diagonal if diagonal."""
    d = np.diag(P)
    if np.all(P == np.diag(d)):
        return float(d[0]) if np.all(d == d[0]) else d.tolist()
    return P.tolist()


def covariance_and_bound(
    initial_covariance: Any, covariance_bound: float | None, n: int
) -> tuple[np.ndarray, float]:
    """A positive-definite ``P0`` and a trace bound above its trace (inf for no bound)."""
    P0 = covariance_matrix(initial_covariance, n, "initial_covariance", definite=True)
    bound = optional_bound(covariance_bound, "covariance_bound")
    if bound <= np.trace(P0):
        raise SettingError(
            Arg("covariance_bound"), f" ({bound:.6g}) must exceed the trace of initial_covariance "
            f"({np.trace(P0):.6g})"
        )
    return P0, bound


class CovarianceInState:
    """For estimators whose state is ``[theta (n), P (n*n), ...]``."""

    if TYPE_CHECKING:  # provided by the estimator classes this is mixed into
        n: int
        initial_covariance: Any
        covariance_bound: float | None

        def _set(self, name: str, value: Any) -> None: ...

    def _set_covariance_settings(self, n: int) -> None:
        """Validate and store ``initial_covariance`` and ``covariance_bound`` (least-squares
        estimators with a trace bound)."""
        P0, bound = covariance_and_bound(self.initial_covariance,
                                         self.covariance_bound, n)
        self._set("initial_covariance", P0)
        self._set("covariance_bound",
                  None if self.covariance_bound is None else bound)

    @property
    def _packed_bound(self) -> float:
        bound = self.covariance_bound
        return float("inf") if bound is None else float(bound)


    def covariance(self, state: np.ndarray) -> np.ndarray:
        """The matrix P held in ``state``, shape (n, n)."""
        n = self.n
        return np.asarray(state, dtype=float)[n : n + n * n].reshape(n, n).copy()
