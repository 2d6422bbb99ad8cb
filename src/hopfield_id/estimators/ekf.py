r"""Extended Kalman filter on random-walk parameters, for nonlinear parameterisations.

The parameters are the filter's state with random-walk dynamics and the measured
derivatives are its measurements,

$$
\theta_{k+1} = \theta_k + w_k,\quad w_k \sim \mathcal N(0, Q), \qquad
\dot x_k = f(x_k, u_k, \theta_k) + v_k,\quad v_k \sim \mathcal N(0, R),
$$

with $Q$ the ``process_noise`` covariance (per sample) and $R$ the
``measurement_noise`` covariance. With $H_k = \partial f/\partial\theta$ at
$\hat\theta_k$ (compiled once from the symbolic model) and
$e_k = f(x_k, u_k, \hat\theta_k) - \dot x_k$, one sample performs

$$
S = H P H^\top + R, \quad K = P H^\top S^{-1}, \quad
\hat\theta \leftarrow \hat\theta - K e, \\
P \leftarrow (I - KH) P (I - KH)^\top + K R K^\top + Q ,
$$

the Joseph form, then symmetrised, so $P$ stays symmetric positive definite under
rounding. For an affine model this is exactly the Kalman filter with random-walk
parameters of REFERENCE §3. The filter is discrete: the hold time ``dt`` passed to
``update``/``run`` is not used (``process_noise`` is per sample). Estimates are not
bounded.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np

from ..errors import SettingError
from ..model.nonlinear import model_functions
from . import _signal_kernels
from .base import AbstractSignalEstimator, parameter_vector, setting

__all__ = ["ExtendedKalmanFilter"]


def _covariance(value: Any, size: int, name: str, *, strict: bool) -> np.ndarray:
    """A symmetric PSD (``strict``: PD) matrix from a scalar, a diagonal or a matrix."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = float(arr) * np.eye(size)
    elif arr.ndim == 1:
        if arr.shape != (size,):
            raise SettingError(f"{name} diagonal must have length {size}; got {arr.shape}")
        arr = np.diag(arr)
    if arr.shape != (size, size) or not np.all(np.isfinite(arr)):
        raise SettingError(f"{name} must be a finite ({size}, {size}) matrix; got {arr.shape}")
    if not np.allclose(arr, arr.T, rtol=1e-12, atol=0.0):
        raise SettingError(f"{name} must be symmetric")
    lam = np.linalg.eigvalsh(arr)
    if (lam.min() <= 0) if strict else (lam.min() < 0):
        kind = "positive definite" if strict else "positive semi-definite"
        raise SettingError(f"{name} must be {kind}; its smallest eigenvalue is {lam.min():.3g}")
    return 0.5 * (arr + arr.T)


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class ExtendedKalmanFilter(AbstractSignalEstimator):
    """Extended Kalman filter on random-walk parameters (see the module docs).

    Parameters
    ----------
    model : GrayBoxModel
        Any model; $\\partial f/\\partial\\theta$ is compiled once from it
        (`hopfield_id.model.nonlinear`).
    process_noise : float, array_like (n,) or (n, n)
        $Q$, covariance of the parameter random walk per sample (PSD). A scalar
        means $qI$.
    measurement_noise : float, array_like (m,) or (m, m)
        $R$, covariance of the measured derivatives (PD).
    initial_covariance : float, array_like (n,) or (n, n)
        $P_0$ (PD).
    theta0 : array_like, optional
        Default initial estimate (default nominal).
    label : str, optional
    """

    name: ClassVar[str] = "ekf"
    covariance_meaning: ClassVar[Literal["filter_covariance"]] = "filter_covariance"
    notes: ClassVar[dict[str, str]] = {"covariance_update": "Joseph form, symmetrised"}

    process_noise: Any = setting(doc="random-walk covariance Q per sample")
    measurement_noise: Any = setting(doc="covariance R of the measured derivatives")
    initial_covariance: Any = setting(doc="initial covariance P0")
    theta0: Any = setting(default=None, doc="default initial estimate (default nominal)")

    def _validate(self) -> int:
        model = self.model
        n, m = model.n_parameters, len(model.regressed)
        self._set("process_noise",
                  _covariance(self.process_noise, n, "process_noise", strict=False))
        self._set("measurement_noise",
                  _covariance(self.measurement_noise, m, "measurement_noise", strict=True))
        self._set("initial_covariance",
                  _covariance(self.initial_covariance, n, "initial_covariance", strict=True))
        self._set("theta0", parameter_vector(
            model.theta_nominal if self.theta0 is None else self.theta0, n, "theta0"))
        self._set("_module", _signal_kernels.loop_module(
            "ekf", model_functions(model)))
        self._set("_expo", np.zeros((0, n), dtype=np.int64))
        return n

    def _pack(self) -> np.ndarray:
        return np.concatenate([self.process_noise.ravel(), self.measurement_noise.ravel()])

    def init(self, theta0: Any = None, covariance: Any = None) -> np.ndarray:
        """State ``[theta, P.ravel()]`` with $P = P_0$ unless ``covariance`` is given."""
        theta = parameter_vector(self.theta0 if theta0 is None else theta0, self.n, "theta0")
        P = self.initial_covariance if covariance is None else _covariance(
            covariance, self.n, "covariance", strict=True)
        return np.concatenate([theta, P.ravel()])

    def covariance(self, state: np.ndarray) -> np.ndarray:
        """$P$ held in ``state``."""
        return np.asarray(state, dtype=float)[self.n:].reshape(self.n, self.n).copy()
