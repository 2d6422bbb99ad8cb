"""Recursive least squares with exponential forgetting (MATLAB ``recursiveLS``,
``EstimationMethod='ForgettingFactor'``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np

from . import _engine
from ._settings import (
    CovarianceInState,
    checked_forgetting_factor,
    estimate_size,
    exponential_weights,
    matrix_setting,
)
from .base import AbstractEstimator, parameter_vector, setting

__all__ = ["RecursiveLeastSquares"]


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class RecursiveLeastSquares(CovarianceInState, AbstractEstimator):
    r"""Recursive least squares with exponential forgetting (Ljung).

    For each sample, with prediction error $e = y - A\hat\theta$:

    $$
    K = P A^\top (\lambda I + A P A^\top)^{-1}, \qquad
    \hat\theta \leftarrow \hat\theta + K e, \qquad
    P \leftarrow (P - K A P)/\lambda ,
    $$

    which minimises $\sum_k \lambda^{N-k}\|y_k - A_k\theta\|^2$ plus the prior
    $\lambda^N (\theta - \theta_0)^\top P_0^{-1}(\theta - \theta_0)$. The memory is
    about $1/(1 - \lambda)$ samples. Several outputs are processed row by row after
    the forgetting (algebraically identical to the joint update above).

    Safeguards, both documented because they change the pure recursion:

    * P is updated as $P - g g^\top/s$ on the upper triangle and mirrored, so it is
      exactly symmetric; if rounding ever makes a diagonal entry non-positive, P is reset
      to ``initial_covariance`` (covariance reset).
    * With no excitation P grows as $\lambda^{-k}$ (windup, then overflow). When
      ``covariance_bound`` is set, P is scaled back to trace ``covariance_bound`` whenever
      its trace exceeds it; this keeps the direction of P and caps the gain.

    Discrete time: ``dt`` is ignored.

    Parameters
    ----------
    forgetting_factor : float
        $\lambda \in (0, 1]$; 1 is ordinary (growing-memory) least squares, typical
        values 0.98-0.999.
    initial_covariance : float, array_like (n,) or (n, n)
        $P_0$, symmetric positive definite (a scalar means $p_0 I$). Large values
        (1e2-1e6) mean little trust in ``theta0``.
    covariance_bound : float or None
        Upper bound on $\mathrm{tr}\,P$ (must exceed $\mathrm{tr}\,P_0$), or None
        for no bound. Required, because with forgetting below 1 "no bound" eventually
        overflows when excitation stops.
    theta0 : array_like (n,)
        Default initial estimate.
    label : str, optional

    Examples
    --------
    >>> import numpy as np
    >>> rls = RecursiveLeastSquares(forgetting_factor=1.0, initial_covariance=1e6,
    ...                             covariance_bound=None, theta0=[0.0, 0.0])
    >>> A = np.array([[[1.0, 0.0]], [[0.0, 1.0]], [[1.0, 1.0]]]); y = A @ [2.0, -1.0]
    >>> np.round(rls.run(A, y, 1.0).final_state[:2], 5)
    array([ 2., -1.])
    """

    name: ClassVar[str] = "rls"
    covariance_meaning: ClassVar[Literal["least_squares"]] = "least_squares"
    kernel: ClassVar[_engine.Kernel] = _engine.kernel("rls")

    forgetting_factor: float = setting(doc="forgetting factor lambda in (0, 1]")
    initial_covariance: Any = setting(doc="initial covariance P0 (scalar, diagonal or matrix)",
                                      to_json=matrix_setting)
    covariance_bound: float | None = setting(doc="bound on trace(P), or None")
    theta0: Any = setting(doc="default initial estimate")

    def _validate(self) -> int:
        n, th0 = estimate_size(self.theta0)
        lam = checked_forgetting_factor(self.forgetting_factor)
        self._set_covariance_settings(n)
        self._set("forgetting_factor", lam)
        self._set("theta0", th0)
        return n

    def _pack(self) -> np.ndarray:
        return np.concatenate([[self.forgetting_factor, self._packed_bound],
                               self.initial_covariance.ravel()])

    def init(self, theta0: Any = None) -> np.ndarray:
        """State ``[theta, P.ravel()]`` with $P = P_0$."""
        th = parameter_vector(self.theta0 if theta0 is None else theta0, self.n, "theta0")
        return np.concatenate([th, self.initial_covariance.ravel()])

    def least_squares_weights(self, state: np.ndarray, samples: int, sample_period: float
                              ) -> np.ndarray:
        """$\\lambda^{N-1-k}$: the exponentially weighted least-squares problem the
        recursion solves (the prior $P_0^{-1}$, weighted $\\lambda^N$, aside)."""
        del state, sample_period
        return exponential_weights(self.forgetting_factor, samples)
