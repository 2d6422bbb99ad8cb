"""Continuous-time least squares with forgetting (Slotine & Li, Applied Nonlinear Control,
section 8.7): exponential forgetting and bounded-gain forgetting."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np

from ..errors import SettingError
from . import _engine
from ._settings import (
    CovarianceInState,
    covariance_matrix,
    estimate_size,
    exponential_weights,
    matrix_setting,
)
from .base import AbstractEstimator, parameter_vector, positive_float, setting

__all__ = ["BoundedGainLS", "ContinuousLS"]

_EXPONENTIAL = 0.0
_BOUNDED_GAIN = 1.0


def _state(est: AbstractEstimator, theta0: Any, P0: np.ndarray, default: np.ndarray
           ) -> np.ndarray:
    th = parameter_vector(default if theta0 is None else theta0, est.n, "theta0")
    return np.concatenate([th, P0.ravel()])


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class ContinuousLS(CovarianceInState, AbstractEstimator):
    r"""Continuous-time least squares with exponential forgetting.

    $$
    \dot{\hat\theta} = P A^\top (y - A\hat\theta), \qquad
    \frac{d}{dt}P^{-1} = -\lambda P^{-1} + A^\top A ,
    $$

    the minimiser of $\int_0^t e^{-\lambda(t-\tau)}\|y - A\theta\|^2 d\tau$ (plus the
    decaying prior). Integration is exact for a held sample: with
    $\varphi = (1 - e^{-\lambda h})/\lambda$,
    $P^{-1}(h) = e^{-\lambda h}P^{-1} + \varphi A^\top A$ and
    $\hat\theta(h) = \hat\theta + \varphi P(h) A^\top(y - A\hat\theta)$, computed as
    a rank-m update of P (no matrix inverse, stable for any step and rate). Results do not
    depend on an integration step, only on the sample period ``dt`` actually used.

    With no excitation $P$ grows as $e^{\lambda t}$; ``covariance_bound`` caps
    its trace as in [`RecursiveLeastSquares`][hopfield_id.estimators.RecursiveLeastSquares], and P
    is reset
    to ``initial_covariance`` if rounding ever makes it indefinite.
    [`BoundedGainLS`][hopfield_id.estimators.BoundedGainLS] bounds P by varying the forgetting rate
    instead.

    Parameters
    ----------
    forgetting_rate : float
        $\lambda \ge 0$ in 1/s (memory $\approx 1/\lambda$ seconds). Not a
        forgetting factor: the discrete equivalent at period h is $e^{-\lambda h}$.
    initial_covariance : float, array_like (n,) or (n, n)
        $P_0$, symmetric positive definite.
    covariance_bound : float or None
        Upper bound on $\mathrm{tr}\,P$, or None for none (required: with forgetting
        and no excitation "none" overflows eventually).
    theta0 : array_like (n,)
    label : str, optional
    """

    name: ClassVar[str] = "continuous_ls"
    covariance_meaning: ClassVar[Literal["least_squares"]] = "least_squares"
    kernel: ClassVar[_engine.Kernel] = _engine.kernel("continuous_ls")
    notes: ClassVar[dict[str, str]] = {"integration": "exact zero-order-hold solution"}

    forgetting_rate: float = setting(doc="forgetting rate lambda >= 0", unit="1/s")
    initial_covariance: Any = setting(doc="initial covariance P0", to_json=matrix_setting)
    covariance_bound: float | None = setting(doc="bound on trace(P), or None")
    theta0: Any = setting(doc="default initial estimate")

    def _validate(self) -> int:
        n, th0 = estimate_size(self.theta0)
        lam = positive_float(self.forgetting_rate, "forgetting_rate", allow_zero=True)
        self._set_covariance_settings(n)
        self._set("forgetting_rate", lam)
        self._set("theta0", th0)
        return n

    def _pack(self) -> np.ndarray:
        return np.concatenate([[_EXPONENTIAL, self.forgetting_rate, self._packed_bound],
                               self.initial_covariance.ravel()])

    def init(self, theta0: Any = None) -> np.ndarray:
        """State ``[theta, P.ravel()]``."""
        return _state(self, theta0, self.initial_covariance, self.theta0)

    def least_squares_weights(self, state: np.ndarray, samples: int, sample_period: float
                              ) -> np.ndarray:
        """$e^{-\\lambda h (N-1-k)}$: the forgetting rate's weight on each held
        sample (the zero-order-hold solution is that weighted least-squares problem)."""
        del state
        return exponential_weights(math.exp(-self.forgetting_rate * sample_period), samples)


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class BoundedGainLS(CovarianceInState, AbstractEstimator):
    r"""Continuous-time least squares with bounded-gain forgetting (Slotine & Li eq. 8.84).

    $$
    \dot{\hat\theta} = P A^\top (y - A\hat\theta), \qquad
    \frac{d}{dt}P^{-1} = -\lambda(t) P^{-1} + A^\top A, \qquad
    \lambda(t) = \lambda_0\,(1 - \|P\|/k_0) ,
    $$

    so the forgetting rate falls to zero as the gain approaches $k_0$: P stays bounded
    with or without excitation and no separate covariance bound is needed. Here
    $\|P\| = \mathrm{tr}\,P$, an upper bound of the spectral norm, so
    $\mathrm{tr}\,P \le k_0$ holds (conservative). Per held sample $\lambda$ is
    frozen at its start value, capped so the free growth $e^{\lambda h}\mathrm{tr}P$
    cannot cross $k_0$, and the step is then exact as in
    [`ContinuousLS`][hopfield_id.estimators.ContinuousLS].

    Parameters
    ----------
    max_forgetting_rate : float
        $\lambda_0 > 0$ in 1/s, the rate when P is small (strong excitation).
    gain_bound : float
        $k_0$, must exceed $\mathrm{tr}\,P_0$.
    initial_covariance : float, array_like (n,) or (n, n)
        $P_0$, symmetric positive definite.
    theta0 : array_like (n,)
    label : str, optional
    """

    name: ClassVar[str] = "bounded_gain_forgetting"
    covariance_meaning: ClassVar[Literal["least_squares"]] = "least_squares"
    kernel: ClassVar[_engine.Kernel] = _engine.kernel("continuous_ls")
    notes: ClassVar[dict[str, str]] = {
        "integration": "exact zero-order-hold solution, rate frozen per sample"}

    max_forgetting_rate: float = setting(doc="forgetting rate lambda0 > 0 when P is small",
                                         unit="1/s")
    gain_bound: float = setting(doc="bound k0 on trace(P), above trace(P0)")
    initial_covariance: Any = setting(doc="initial covariance P0", to_json=matrix_setting)
    theta0: Any = setting(doc="default initial estimate")

    def _validate(self) -> int:
        n, th0 = estimate_size(self.theta0)
        lam0 = positive_float(self.max_forgetting_rate, "max_forgetting_rate")
        k0 = positive_float(self.gain_bound, "gain_bound")
        P0 = covariance_matrix(self.initial_covariance, n, "initial_covariance", definite=True)
        if k0 <= np.trace(P0):
            raise SettingError(
                f"gain_bound ({k0:.6g}) must exceed the trace of initial_covariance "
                f"({np.trace(P0):.6g})"
            )
        self._set("max_forgetting_rate", lam0)
        self._set("gain_bound", k0)
        self._set("initial_covariance", P0)
        self._set("theta0", th0)
        return n

    def _pack(self) -> np.ndarray:
        return np.concatenate([[_BOUNDED_GAIN, self.max_forgetting_rate, self.gain_bound],
                               self.initial_covariance.ravel()])

    def init(self, theta0: Any = None) -> np.ndarray:
        """State ``[theta, P.ravel()]``."""
        return _state(self, theta0, self.initial_covariance, self.theta0)

    def least_squares_weights(self, state: np.ndarray, samples: int, sample_period: float
                              ) -> np.ndarray:
        """$e^{-\\lambda_N h (N-1-k)}$ with the rate of the final state,
        $\\lambda_N = \\lambda_0 (1 - \\mathrm{tr} P_N/k_0)$.

        An approximation: the rate varies with $P$ along the record, and the weights
        take its final value for every sample (exact once $P$ has settled, which is
        when the estimate has converged and its uncertainty is asked for).
        """
        rate = self.max_forgetting_rate * max(
            0.0, 1.0 - float(np.trace(self.covariance(state))) / self.gain_bound)
        return exponential_weights(math.exp(-rate * sample_period), samples)
