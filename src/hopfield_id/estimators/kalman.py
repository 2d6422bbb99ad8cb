"""Kalman filter for random-walk parameters (MATLAB ``recursiveLS``,
``EstimationMethod='KalmanFilter'``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np

from . import _engine
from ._settings import (
    CovarianceInState,
    covariance_matrix,
    estimate_size,
    matrix_setting,
)
from .base import AbstractEstimator, parameter_vector, positive_float, setting

__all__ = ["KalmanFilter"]


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class KalmanFilter(CovarianceInState, AbstractEstimator):
    r"""Kalman filter with the parameters as a random walk.

    Model $\theta_{k+1} = \theta_k + w_k$, $y_k = A_k\theta_k + v_k$ with
    $w \sim N(0, R_1)$ (``process_noise``) and $v \sim N(0, R_2 I)$
    (``measurement_noise``). Per sample, with $e = y - A\hat\theta$:

    $$
    K = P A^\top (R_2 I + A P A^\top)^{-1}, \qquad
    \hat\theta \leftarrow \hat\theta + K e, \qquad
    P \leftarrow P - K A P + R_1 .
    $$

    The state holds the *a-priori* covariance (measurement update, then time update), so
    row k of a run is the prediction $\hat\theta_{k|k-1}$; this equals filterpy's
    ``update(z)`` followed by ``predict()`` with ``F = I``, ``Q = R_1``. Outputs are
    processed row by row (identical to the joint update because $R_2 I$ is
    diagonal); P is kept exactly symmetric.

    With no excitation P grows linearly by $R_1$ per sample: it stays finite, and
    the gain it builds is what lets the filter track when excitation returns.

    Discrete time: ``dt`` is ignored (scale ``process_noise`` with the sample period
    yourself if you resample).

    Parameters
    ----------
    process_noise : float, array_like (n,) or (n, n)
        $R_1$, symmetric positive semi-definite; the expected squared parameter
        change per sample. 0 gives recursive least squares without forgetting.
    measurement_noise : float
        $R_2 > 0$, variance of each output's noise.
    initial_covariance : float, array_like (n,) or (n, n)
        $P_0$, symmetric positive definite.
    theta0 : array_like (n,)
        Default initial estimate.
    label : str, optional
    """

    name: ClassVar[str] = "kalman"
    covariance_meaning: ClassVar[Literal["filter_covariance"]] = "filter_covariance"
    kernel: ClassVar[_engine.Kernel] = _engine.kernel("kalman")

    process_noise: Any = setting(doc="random-walk covariance R1 per sample",
                                 to_json=matrix_setting)
    measurement_noise: float = setting(doc="measurement noise variance R2")
    initial_covariance: Any = setting(doc="initial covariance P0", to_json=matrix_setting)
    theta0: Any = setting(doc="default initial estimate")

    def _validate(self) -> int:
        n, th0 = estimate_size(self.theta0)
        self._set("process_noise",
                  covariance_matrix(self.process_noise, n, "process_noise", definite=False))
        self._set("measurement_noise", positive_float(self.measurement_noise,
                                                      "measurement_noise"))
        self._set("initial_covariance", covariance_matrix(
            self.initial_covariance, n, "initial_covariance", definite=True))
        self._set("theta0", th0)
        return n

    def _pack(self) -> np.ndarray:
        return np.concatenate([[self.measurement_noise], self.process_noise.ravel()])

    def init(self, theta0: Any = None) -> np.ndarray:
        """State ``[theta, P.ravel()]`` with $P = P_0$."""
        th = parameter_vector(self.theta0 if theta0 is None else theta0, self.n, "theta0")
        return np.concatenate([th, self.initial_covariance.ravel()])
