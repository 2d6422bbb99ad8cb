"""The gradient estimator of the paper (Eq. 3)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ..errors import SettingError
from . import _engine
from .base import AbstractEstimator, parameter_vector, setting, vector_setting

__all__ = ["Gradient"]


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class Gradient(AbstractEstimator):
    r"""Continuous-time gradient estimator

    $$
    \dot{\hat\theta} = -k\,\nabla_{\hat\theta}\|e\|^2 = -2K A^\top (A\hat\theta - y)
    $$

    with $K = \mathrm{diag}(k)$ (a scalar gain or one per parameter).

    Between samples $A, y$ are held (zero-order hold), the law is linear and is
    integrated exactly (see `hopfield_id.estimators._kernels`), so any gain is
    numerically stable and the result does not depend on an integration step.

    Parameters
    ----------
    gain : float or array_like of shape (n,)
        $k \ge 0$ in 1/s per squared regressor unit; the paper uses 10 and 100.
    theta0 : array_like of shape (n,)
        Default initial estimate (full parameter values; the paper starts at nominal).
    label : str, optional
        Name used in results.
    """

    name: ClassVar[str] = "gradient"
    kernel: ClassVar[_engine.Kernel] = _engine.kernel("gradient")
    notes: ClassVar[dict[str, str]] = {"integration": "exact zero-order-hold solution"}

    gain: Any = setting(doc="gradient gain k (scalar or one per parameter)", unit="1/s",
                        to_json=vector_setting)
    theta0: Any = setting(doc="default initial estimate")

    def _validate(self) -> int:
        theta0 = np.asarray(self.theta0, dtype=float).reshape(-1)
        n = theta0.size
        if n == 0:
            raise SettingError("theta0 must hold at least one parameter")
        k = parameter_vector(self.gain, n, "gain")
        if np.any(k < 0):
            raise SettingError(f"gain must be >= 0 (a negative gain climbs the error); got {k}")
        self._set("gain", k)
        self._set("theta0", parameter_vector(theta0, n, "theta0"))
        return n

    def _pack(self) -> np.ndarray:
        return self.gain

    def init(self, theta0: Any = None) -> np.ndarray:
        """State = estimate; ``theta0`` defaults to the constructor's."""
        return parameter_vector(self.theta0 if theta0 is None else theta0, self.n, "theta0")
