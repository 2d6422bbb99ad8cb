"""The estimators of the suite: one default setting each, plus the tuned RLS and KF.

Defaults are the project's documented ones (``hopfield_id.studies.comparison.ESTIMATORS``,
``docs/baselines.md``), the same for every system; the Hopfield network at the issue's
beta = 1. ``projected_rls`` has the settings of ``rls``. Only ``rls_tuned`` and
``kf_tuned`` change per system: their main setting is chosen on a separate record (seed 1:
other excitation phases, other noise) by the project's tuning objective, the mean over
parameters of the RMS error in units of the box width, taken from the last 20 % of the
first segment on (the start-up transient excluded, see :func:`tuning_objective`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from systems import System

from hopfield_id.estimators import (
    AbstractEstimator,
    FilteredHopfield,
    Gradient,
    Hopfield,
    KalmanFilter,
    ProjectedRLS,
    RecursiveLeastSquares,
    recommended_estimator,
)

__all__ = ["DEFAULTS", "KF_GRID", "RLS_GRID", "build_kf", "build_rls", "defaults"]

P0 = 10.0
TRACE_BOUND = 1e4
RLS_FORGETTING = 0.999
KF_PROCESS_NOISE = 1e-6
KF_MEASUREMENT_NOISE = 1.0
HOPFIELD_BETA = 1.0
FILTERED = {"beta": 0.03, "forgetting_rate": 1.0, "normalization_bias": 1.0, "substeps": 2}
GRADIENT_GAIN = 10.0

RLS_GRID = (0.9, 0.95, 0.98, 0.99, 0.995, 0.999, 0.9995, 0.9999, 0.99999, 1.0)
KF_GRID = tuple(10.0**k for k in range(-12, 1))

DEFAULTS: dict[str, str] = {
    "recommended": "recommended_estimator(system, sample_period=h) (memory None)",
    "hopfield": f"Hopfield(beta={HOPFIELD_BETA})",
    "filtered_hopfield": "FilteredHopfield(beta=0.03, forgetting_rate=1, "
                         "normalization_bias=1, substeps=2)",
    "projected_rls": f"ProjectedRLS(forgetting_factor={RLS_FORGETTING}, P0={P0}, "
                     f"covariance_bound={TRACE_BOUND:g})",
    "rls": f"RecursiveLeastSquares(forgetting_factor={RLS_FORGETTING}, P0={P0}, "
           f"covariance_bound={TRACE_BOUND:g})",
    "kf": f"KalmanFilter(process_noise={KF_PROCESS_NOISE:g}, measurement_noise="
          f"{KF_MEASUREMENT_NOISE:g}, P0={P0})",
    "gradient": f"Gradient(gain={GRADIENT_GAIN})",
}


def build_rls(system: System, forgetting: float, label: str = "rls") -> RecursiveLeastSquares:
    return RecursiveLeastSquares(forgetting_factor=forgetting, initial_covariance=P0,
                                 covariance_bound=TRACE_BOUND, theta0=system.theta_nominal,
                                 label=label)


def build_kf(system: System, process_noise: float, label: str = "kf") -> KalmanFilter:
    return KalmanFilter(process_noise=process_noise, measurement_noise=KF_MEASUREMENT_NOISE,
                        initial_covariance=P0, theta0=system.theta_nominal, label=label)


def defaults(system: System) -> dict[str, Callable[[], AbstractEstimator]]:
    """Builders of the default-setting estimators for ``system``."""
    lo, hi, th0 = system.lower, system.upper, system.theta_nominal
    return {
        "recommended": lambda: recommended_estimator(system,
                                                     sample_period=system.sample_period),
        "hopfield": lambda: Hopfield(beta=HOPFIELD_BETA, lower=lo, upper=hi, theta0=th0),
        "filtered_hopfield": lambda: FilteredHopfield(lower=lo, upper=hi, theta0=th0,
                                                      **FILTERED),
        "projected_rls": lambda: ProjectedRLS(forgetting_factor=RLS_FORGETTING,
                                              initial_covariance=P0,
                                              covariance_bound=TRACE_BOUND, lower=lo,
                                              upper=hi, theta0=th0),
        "rls": lambda: build_rls(system, RLS_FORGETTING),
        "kf": lambda: build_kf(system, KF_PROCESS_NOISE),
        "gradient": lambda: Gradient(gain=GRADIENT_GAIN, theta0=th0),
    }


def tuning_objective(theta: np.ndarray, truth: np.ndarray, width: np.ndarray,
                     start: int = 0) -> float:
    """Mean over parameters of RMS(theta - truth)/width from sample ``start`` on (inf if
    not finite). The suite starts where the scores start, at the last 20 % of the first
    segment, so that the start-up from the box centre (where a large P0 makes RLS swing
    far out) does not decide the memory."""
    err = (theta[start:] - truth[start:]) / width
    if not np.all(np.isfinite(err)):
        return float("inf")
    return float(np.mean(np.sqrt(np.mean(err**2, axis=0))))
