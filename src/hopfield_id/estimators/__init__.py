"""Online parameter estimators on one interface (see `base`).

Regression family (fed $(A_k, y_k)$): [`Hopfield`][hopfield_id.estimators.Hopfield],
[`Gradient`][hopfield_id.estimators.Gradient],
[`RecursiveLeastSquares`][hopfield_id.estimators.RecursiveLeastSquares],
[`KalmanFilter`][hopfield_id.estimators.KalmanFilter],
[`NormalizedGradient`][hopfield_id.estimators.NormalizedGradient],
[`SlidingWindowLS`][hopfield_id.estimators.SlidingWindowLS],
[`ContinuousLS`][hopfield_id.estimators.ContinuousLS],
[`BoundedGainLS`][hopfield_id.estimators.BoundedGainLS],
[`FilteredHopfield`][hopfield_id.estimators.FilteredHopfield], the recommended
[`BoxLeastSquares`][hopfield_id.estimators.BoxLeastSquares] (made by
[`recommended_estimator`][hopfield_id.estimators.recommended_estimator]) and its competitor
[`ProjectedRLS`][hopfield_id.estimators.ProjectedRLS]. Signal family
(fed the measured signals, for models not affine in their parameters):
[`HighOrderHopfield`][hopfield_id.estimators.HighOrderHopfield],
[`NonlinearGradient`][hopfield_id.estimators.NonlinearGradient],
[`ExtendedKalmanFilter`][hopfield_id.estimators.ExtendedKalmanFilter].
[`ESTIMATORS`][hopfield_id.estimators.registry.ESTIMATORS] lists them by name.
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
