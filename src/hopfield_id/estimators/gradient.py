"""The gradient estimator of the paper (Eq. 3)."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from ..errors import SettingError
from . import _engine
from .base import AbstractEstimator, parameter_vector

__all__ = ["Gradient"]


class Gradient(AbstractEstimator):
    r"""Continuous-time gradient estimator

    .. math::  \dot{\hat\theta} = -k\,\nabla_{\hat\theta}\|e\|^2 = -2K A^\top (A\hat\theta - y)

    with :math:`K = \mathrm{diag}(k)` (a scalar gain or one per parameter).

    Between samples :math:`A, y` are held (zero-order hold), the law is linear and is
    integrated exactly (see :mod:`hopfield_id.estimators._kernels`), so any gain is
    numerically stable and the result does not depend on an integration step.

    Parameters
    ----------
    gain : float or array_like of shape (n,)
        :math:`k \ge 0`; the paper uses 10 and 100.
    theta0 : array_like of shape (n,)
        Default initial estimate (full parameter values; the paper starts at nominal).
    label : str, optional
        Name used in results.
    """

    kind: ClassVar[int] = _engine.GRADIENT
    label: ClassVar[str] = "gradient"

    def __init__(self, *, gain: Any, theta0: Any, label: str | None = None) -> None:
        theta0 = np.asarray(theta0, dtype=float).reshape(-1)
        n = theta0.size
        if n == 0:
            raise SettingError("theta0 must hold at least one parameter")
        k = parameter_vector(gain, n, "gain")
        if np.any(k < 0):
            raise SettingError(f"gain must be >= 0 (a negative gain climbs the error); got {k}")
        self.n = n
        self.gain = k
        self.theta0 = parameter_vector(theta0, n, "theta0")
        if label is not None:
            self.label = label  # type: ignore[misc]
        self._hp = np.ascontiguousarray(k)
        self._freeze()

    def init(self, theta0: Any = None) -> np.ndarray:
        """State = estimate; ``theta0`` defaults to the constructor's."""
        return parameter_vector(self.theta0 if theta0 is None else theta0, self.n, "theta0")

    def hyperparameters(self) -> dict[str, Any]:
        """Gain and default initial estimate."""
        g = self.gain
        return {
            "method": "gradient",
            "gain": float(g[0]) if np.all(g == g[0]) else g.tolist(),
            "theta0": self.theta0.tolist(),
            "integration": "exact zero-order-hold solution",
        }
