"""Online parameter estimators on one interface (see :class:`AbstractEstimator`)."""

from .base import AbstractEstimator, EstimatorRun
from .gradient import Gradient
from .hopfield import Hopfield

__all__ = ["AbstractEstimator", "EstimatorRun", "Gradient", "Hopfield"]
