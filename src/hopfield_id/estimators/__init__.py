"""Online parameter estimators on one interface (see :mod:`.base`).

Regression family (fed :math:`(A_k, y_k)`): :class:`Hopfield`, :class:`Gradient`,
:class:`RecursiveLeastSquares`, :class:`KalmanFilter`, :class:`NormalizedGradient`,
:class:`SlidingWindowLS`, :class:`ContinuousLS`, :class:`BoundedGainLS`,
:class:`FilteredHopfield`, the recommended :class:`BoxLeastSquares` (made by
:func:`recommended_estimator`) and its competitor :class:`ProjectedRLS`. Signal family
(fed the measured signals, for models not affine in their parameters):
:class:`HighOrderHopfield`, :class:`NonlinearGradient`, :class:`ExtendedKalmanFilter`.
:data:`~.registry.ESTIMATORS` lists them by name.
"""

from ._stream import Stream
from .base import AbstractEstimator, AbstractSignalEstimator, EstimatorRun, StateView
from .batch import BatchRun, run_batch
from .continuous_ls import BoundedGainLS, ContinuousLS
from .ekf import ExtendedKalmanFilter
from .filtered_hopfield import FilteredHopfield
from .gradient import Gradient
from .highorder import HighOrderHopfield, NonlinearGradient
from .hopfield import Hopfield
from .kalman import KalmanFilter
from .nlms import NormalizedGradient
from .projected_rls import ProjectedRLS
from .recommended import BoxLeastSquares, recommended_estimator
from .rls import RecursiveLeastSquares
from .sliding_window import SlidingWindowLS

__all__ = [
    "AbstractEstimator",
    "AbstractSignalEstimator",
    "BatchRun",
    "BoundedGainLS",
    "BoxLeastSquares",
    "ContinuousLS",
    "EstimatorRun",
    "ExtendedKalmanFilter",
    "FilteredHopfield",
    "Gradient",
    "HighOrderHopfield",
    "Hopfield",
    "KalmanFilter",
    "NonlinearGradient",
    "NormalizedGradient",
    "ProjectedRLS",
    "RecursiveLeastSquares",
    "SlidingWindowLS",
    "StateView",
    "Stream",
    "recommended_estimator",
    "run_batch",
]
