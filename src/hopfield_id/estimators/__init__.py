"""Online parameter estimators on one interface (see :class:`AbstractEstimator`)."""

from .base import AbstractEstimator, EstimatorRun
from .continuous_ls import BoundedGainLS, ContinuousLS
from .filtered_hopfield import FilteredHopfield
from .gradient import Gradient
from .hopfield import Hopfield
from .kalman import KalmanFilter
from .nlms import NormalizedGradient
from .rls import RecursiveLeastSquares
from .sliding_window import SlidingWindowLS

__all__ = [
    "AbstractEstimator",
    "BoundedGainLS",
    "ContinuousLS",
    "EstimatorRun",
    "FilteredHopfield",
    "Gradient",
    "Hopfield",
    "KalmanFilter",
    "NormalizedGradient",
    "RecursiveLeastSquares",
    "SlidingWindowLS",
]
