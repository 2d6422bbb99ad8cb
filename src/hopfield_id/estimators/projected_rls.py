"""Recursive least squares whose estimate is clipped onto the box (the simple competitor of
the recommended estimator)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np

from ..model.parameters import ParameterBox
from . import _engine
from ._settings import (
    CovarianceInState,
    checked_forgetting_factor,
    exponential_weights,
    matrix_setting,
)
from .base import AbstractEstimator, parameter_vector, require_in_closed_box, setting

__all__ = ["ProjectedRLS"]


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class ProjectedRLS(CovarianceInState, AbstractEstimator):
    r"""RLS with forgetting, its estimate clipped onto the box after every update.

    Per output row, with $e = y - a\hat\theta$:

    $$
    g = P a^\top, \quad s = 1 + a g, \quad
    \hat\theta \leftarrow \Pi_{[\ell, u]}\big(\hat\theta + g e/s\big), \quad
    P \leftarrow P - g g^\top/s ,
    $$

    after the forgetting $P \leftarrow P/\lambda$ of each sample;
    $\Pi$ clips every coordinate to its bounds. Windup protection, chosen and
    documented because clipping alone does not give it:

    * **Trace bound** (as [`RecursiveLeastSquares`][hopfield_id.estimators.RecursiveLeastSquares]):
      P is
      scaled back to trace ``covariance_bound`` when it exceeds it, and reset to ``P0``
      if rounding makes it indefinite.
    * **No covariance update in saturated directions**: a coordinate on a bound whose
      update would push it further out is held for that row; the row updates the other
      parameters with the held one's regressor column set to zero (its contribution
      $a_j\theta_j$ moved to the output side). Without this, P would keep shrinking
      along a direction whose information the clipped estimate cannot hold, and the gain
      needed to leave the bound after a change would be gone.

    With the box never active this is exactly
    [`RecursiveLeastSquares`][hopfield_id.estimators.RecursiveLeastSquares] (same operations, tested
    bit for
    bit). Clipping is a Euclidean projection, not the projection in the metric of
    $P^{-1}$, so a clipped estimate is in general not the box-constrained least
    squares solution (that is what the recommended estimator computes).

    Discrete time: ``dt`` is ignored.

    Parameters
    ----------
    forgetting_factor : float
        $\lambda \in (0, 1]$.
    initial_covariance : float, array_like (n,) or (n, n)
        $P_0$, symmetric positive definite.
    covariance_bound : float or None
        Upper bound on $\mathrm{tr}\,P$ (above $\mathrm{tr}\,P_0$), or None.
    lower, upper : array_like (n,)
        The box (full values).
    theta0 : array_like (n,)
        Default initial estimate, inside the closed box.
    label : str, optional
    """

    name: ClassVar[str] = "projected_rls"
    covariance_meaning: ClassVar[Literal["least_squares"]] = "least_squares"
    kernel: ClassVar[_engine.Kernel] = _engine.kernel("projected_rls")
    notes: ClassVar[dict[str, Any]] = {
        "windup": "trace bound; saturated coordinates left out of the update"}

    forgetting_factor: float = setting(doc="forgetting factor lambda in (0, 1]")
    initial_covariance: Any = setting(doc="initial covariance P0 (scalar, diagonal or matrix)",
                                      to_json=matrix_setting)
    covariance_bound: float | None = setting(doc="bound on trace(P), or None")
    lower: Any = setting(doc="lower bounds of the box")
    upper: Any = setting(doc="upper bounds of the box")
    theta0: Any = setting(doc="default initial estimate, inside the closed box")

    def _validate(self) -> int:
        box = ParameterBox(lower=self.lower, upper=self.upper)
        self._set_box(box)
        self._set("lower", box.lower)
        self._set("upper", box.upper)
        n = box.size
        lam = checked_forgetting_factor(self.forgetting_factor)
        self._set("forgetting_factor", lam)
        self._set_covariance_settings(n)
        theta0 = parameter_vector(self.theta0, n, "theta0")
        require_in_closed_box(box, theta0, "theta0")
        self._set("theta0", theta0)
        return n

    def _pack(self) -> np.ndarray:
        box = self.box
        assert box is not None
        return np.concatenate([[self.forgetting_factor, self._packed_bound], box.lower,
                               box.upper, self.initial_covariance.ravel()])

    def init(self, theta0: Any = None) -> np.ndarray:
        """State ``[theta, P.ravel()]`` with $P = P_0$."""
        box = self.box
        assert box is not None
        th = parameter_vector(self.theta0 if theta0 is None else theta0, self.n, "theta0")
        require_in_closed_box(box, th, "theta0")
        return np.concatenate([th, self.initial_covariance.ravel()])

    def least_squares_weights(self, state: np.ndarray, samples: int, sample_period: float
                              ) -> np.ndarray:
        """$\\lambda^{N-1-k}$, as
        [`RecursiveLeastSquares`][hopfield_id.estimators.RecursiveLeastSquares] (the clipping makes
        the estimate the box-constrained solution only approximately)."""
        del state, sample_period
        return exponential_weights(self.forgetting_factor, samples)
