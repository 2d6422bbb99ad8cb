"""Normalised gradient (MATLAB ``recursiveLS``, ``EstimationMethod='NormalizedGradient'``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ..errors import SettingError
from . import _engine
from ._settings import estimate_size
from .base import AbstractEstimator, parameter_vector, positive_float, setting

__all__ = ["NormalizedGradient"]


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class NormalizedGradient(AbstractEstimator):
    r"""Normalised least-mean-squares (NLMS) update.

    $$
    \hat\theta \leftarrow \hat\theta + \gamma\,\frac{A^\top (y - A\hat\theta)}
    {b + \|A\|_F^2} .
    $$

    For one output the a-posteriori error is $(1 - \gamma\|A\|^2/(b + \|A\|^2))$ times
    the a-priori one, so the update is stable for $0 < \gamma < 2$; the bias
    $b > 0$ keeps the step finite when the regressor vanishes (no excitation: no
    change, no windup). Several outputs are applied one row after the other, each row with
    the error after the previous rows (the sequential form, which for rows
    $a_i$ with disjoint support equals the joint step on the stacked sample).

    Discrete time: ``dt`` is ignored. Unlike [`Gradient`][hopfield_id.estimators.Gradient]
    (continuous time, ``gain`` in 1/s), ``adaptation_gain`` is dimensionless.

    Parameters
    ----------
    adaptation_gain : float
        $\gamma \in (0, 2)$.
    normalization_bias : float
        $b > 0$, in the units of $\|A\|^2$.
    theta0 : array_like (n,)
        Default initial estimate.
    label : str, optional
    """

    name: ClassVar[str] = "nlms"
    kernel: ClassVar[_engine.Kernel] = _engine.kernel("nlms")

    adaptation_gain: float = setting(doc="step gamma in (0, 2), dimensionless")
    normalization_bias: float = setting(doc="bias b > 0 of the normalisation b + |A|^2")
    theta0: Any = setting(doc="default initial estimate")

    def _validate(self) -> int:
        n, th0 = estimate_size(self.theta0)
        gamma = positive_float(self.adaptation_gain, "adaptation_gain")
        if not gamma < 2.0:
            raise SettingError(
                f"adaptation_gain must be in (0, 2) for a stable normalised gradient; "
                f"got {self.adaptation_gain!r}"
            )
        self._set("adaptation_gain", gamma)
        self._set("normalization_bias",
                  positive_float(self.normalization_bias, "normalization_bias"))
        self._set("theta0", th0)
        return n

    def _pack(self) -> np.ndarray:
        return np.array([self.adaptation_gain, self.normalization_bias])

    def init(self, theta0: Any = None) -> np.ndarray:
        """State = estimate."""
        return parameter_vector(self.theta0 if theta0 is None else theta0, self.n, "theta0")
