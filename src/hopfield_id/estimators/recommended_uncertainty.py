"""What the final estimate of :class:`~hopfield_id.estimators.BoxLeastSquares` solves, for
the uncertainty diagnostics.

Its estimate is the box-constrained least-squares solution over its memory: samples
weighted :math:`q^{N-1-k}`, :math:`q = e^{-h/T}` (:math:`q = 1` without forgetting), since
the last detected change. The number of samples since that change follows from the
accumulated memory :math:`W = h\\sum_{j<K} q^j` of the state (``information(state)[2]``):
:math:`K = W/h` for :math:`q = 1`, else :math:`K = \\ln(1 - W(1-q)/h)/\\ln q`.

Two approximations, both exact for one output and an estimate inside the box: each output
is weighted by its running scale :math:`1/\\sigma_i^2` inside the estimator (the weights
here are per sample, the same for every output), and at an active bound the estimate is the
constrained solution, whose scatter the unconstrained sandwich covariance overstates.

The declaration is attached to the class from this module (imported by the package), next
to the weights it needs.
"""

from __future__ import annotations

import math

import numpy as np

from ._settings import exponential_weights
from .recommended import BoxLeastSquares

__all__ = ["box_least_squares_weights"]


def box_least_squares_weights(est: BoxLeastSquares, state: np.ndarray, samples: int,
                              sample_period: float) -> np.ndarray:
    """Weights of the last ``samples`` samples in the problem ``est``'s final estimate
    solves (see the module docs)."""
    h = float(sample_period)
    q = 1.0 if math.isinf(est.memory) else math.exp(-h / est.memory)
    W = float(est.information(state)[2])
    if q == 1.0:
        K = W / h
    else:
        inner = 1.0 - W * (1.0 - q) / h
        K = math.inf if inner <= 0.0 else math.log(inner) / math.log(q)
    K = int(min(samples, max(0, round(K))))
    w = np.zeros(int(samples))
    if K:
        w[samples - K:] = exponential_weights(q, K)
    return w


BoxLeastSquares.covariance_meaning = "least_squares"
BoxLeastSquares.least_squares_weights = box_least_squares_weights  # type: ignore[method-assign]
