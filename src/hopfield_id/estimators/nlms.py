"""Normalised gradient (MATLAB ``recursiveLS``, ``EstimationMethod='NormalizedGradient'``)."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from ..errors import SettingError
from . import _engine
from ._settings import estimate_size
from .base import AbstractEstimator, parameter_vector, positive_float

__all__ = ["NormalizedGradient"]


class NormalizedGradient(AbstractEstimator):
    r"""Normalised least-mean-squares (NLMS) update.

    .. math::

        \hat\theta \leftarrow \hat\theta + \gamma\,\frac{A^\top (y - A\hat\theta)}
        {b + \|A\|_F^2} .

    For one output the a-posteriori error is :math:`(1 - \gamma\|A\|^2/(b + \|A\|^2))` times
    the a-priori one, so the update is stable for :math:`0 < \gamma < 2`; the bias
    :math:`b > 0` keeps the step finite when the regressor vanishes (no excitation: no
    change, no windup). Several outputs are applied one row after the other, each row with
    the error after the previous rows (the sequential form, which for rows
    :math:`a_i` with disjoint support equals the joint step on the stacked sample).

    Discrete time: ``dt`` is ignored. Unlike :class:`~hopfield_id.estimators.Gradient`
    (continuous time, ``gain`` in 1/s), ``adaptation_gain`` is dimensionless.

    Parameters
    ----------
    adaptation_gain : float
        :math:`\gamma \in (0, 2)`.
    normalization_bias : float
        :math:`b > 0`, in the units of :math:`\|A\|^2`.
    theta0 : array_like (n,)
        Default initial estimate.
    label : str, optional
    """

    kind: ClassVar[int] = _engine.NLMS
    label: ClassVar[str] = "nlms"

    def __init__(
        self,
        *,
        adaptation_gain: float,
        normalization_bias: float,
        theta0: Any,
        label: str | None = None,
    ) -> None:
        n, th0 = estimate_size(theta0)
        gamma = positive_float(adaptation_gain, "adaptation_gain")
        if not gamma < 2.0:
            raise SettingError(
                f"adaptation_gain must be in (0, 2) for a stable normalised gradient; "
                f"got {adaptation_gain!r}"
            )
        self.n = n
        self.adaptation_gain = gamma
        self.normalization_bias = positive_float(normalization_bias, "normalization_bias")
        self.theta0 = th0
        if label is not None:
            self.label = label  # type: ignore[misc]
        self._hp = np.array([gamma, self.normalization_bias])
        self._freeze()

    def init(self, theta0: Any = None) -> np.ndarray:
        """State = estimate."""
        return parameter_vector(self.theta0 if theta0 is None else theta0, self.n, "theta0")

    def hyperparameters(self) -> dict[str, Any]:
        """Every setting."""
        return {
            "method": "nlms",
            "adaptation_gain": self.adaptation_gain,
            "normalization_bias": self.normalization_bias,
            "theta0": self.theta0.tolist(),
        }
