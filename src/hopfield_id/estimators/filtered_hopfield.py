"""Hopfield network on filtered weights (the integral adaptive law through tanh)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from . import _engine
from .base import AbstractEstimator, integer_setting, parameter_vector, positive_float, setting

__all__ = ["FilteredHopfield"]


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class FilteredHopfield(AbstractEstimator):
    r"""Hopfield network whose weights are low-pass filtered normal equations.

    The Ioannou & Sun integral adaptive law, passed through the network's tanh:

    $$
    \dot R = -\lambda R + \frac{A^\top A}{m^2}, \qquad
    \dot r = -\lambda r + \frac{A^\top y}{m^2}, \qquad m^2 = b + \|A\|_F^2, \\
    \dot\mu = W s - I,\quad W = -D R D,\quad I = D(Rc - r),\quad
    s = \tanh(\mu/\beta),\quad \theta = c + D s ,
    $$

    i.e. $\dot\mu = -D(R\theta - r)$. For exact data and constant
    $\theta^*$, $r = R\theta^*$ and the network descends
    $\tfrac12(\theta - \theta^*)^\top R(\theta - \theta^*)$, a memory of the recent
    data rather than the current sample, so it keeps converging while the regressor passes
    through directions that are momentarily unexcited, and when excitation stops
    $R, r \to 0$ and the estimate freezes instead of drifting. Estimates stay in the
    box. With the instantaneous weights ([`Hopfield`][hopfield_id.estimators.Hopfield]) the
    gain scale is $\|A\|^2$; here it is about $\|A\|^2/(\lambda m^2)$, so a
    comparable $\beta$ is smaller.

    Integration: filters exactly, network by exponential Rosenbrock-Euler sub-steps on a
    virtual regressor $\tilde A = \Lambda^{1/2}Q^\top$ of $R = Q\Lambda Q^\top$
    (see `hopfield_id.estimators._kernels_filtered`).

    Parameters
    ----------
    beta : float
        Slope parameter $\beta > 0$.
    forgetting_rate : float
        $\lambda \ge 0$ in 1/s, the filters' forgetting rate (as in
        [`ContinuousLS`][hopfield_id.estimators.ContinuousLS]).
    normalization_bias : float
        $b > 0$ in $m^2 = b + \|A\|^2$ (as in
        [`NormalizedGradient`][hopfield_id.estimators.NormalizedGradient]).
    lower, upper : array_like (n,)
        The box (full values).
    theta0 : array_like (n,)
        Default initial estimate, strictly inside the box.
    substeps : int
        Integration sub-steps per sample (>= 1).
    label : str, optional
    """

    name: ClassVar[str] = "filtered_hopfield"
    kernel: ClassVar[_engine.Kernel] = _engine.kernel("filtered_hopfield")
    notes: ClassVar[dict[str, str]] = {
        "integration": "exact filters, exponential Rosenbrock-Euler network"}

    beta: float = setting(doc="slope parameter beta of tanh(mu/beta)")
    forgetting_rate: float = setting(doc="forgetting rate lambda >= 0 of the filters",
                                     unit="1/s")
    normalization_bias: float = setting(doc="bias b > 0 of m^2 = b + |A|^2")
    lower: Any = setting(doc="lower bounds of the box")
    upper: Any = setting(doc="upper bounds of the box")
    theta0: Any = setting(doc="default initial estimate, inside the box")
    substeps: int = setting(default=2, doc="integration sub-steps per sample")

    def _validate(self) -> int:
        n = self._set_bounded_start(self.lower, self.upper, self.theta0)
        self._set("beta", positive_float(self.beta, "beta"))
        self._set("forgetting_rate", positive_float(self.forgetting_rate, "forgetting_rate",
                                                    allow_zero=True))
        self._set("normalization_bias",
                  positive_float(self.normalization_bias, "normalization_bias"))
        self._set("substeps", integer_setting(self.substeps, "substeps", 1))
        return n

    def _pack(self) -> np.ndarray:
        box = self.box
        assert box is not None
        return np.concatenate([
            [self.beta, float(self.substeps), self.forgetting_rate, self.normalization_bias],
            box.center, box.half_width,
        ])

    def init(self, theta0: Any = None) -> np.ndarray:
        """State ``[mu, R.ravel(), r]`` with empty filters ($R = 0$, $r = 0$)."""
        box = self.box
        assert box is not None
        theta = parameter_vector(self.theta0 if theta0 is None else theta0, self.n, "theta0")
        box.require_inside(theta, "theta0")
        mu = box.network_state(theta, self.beta)
        return np.concatenate([mu, np.zeros(self.n * self.n + self.n)])
