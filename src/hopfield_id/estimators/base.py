"""The estimator interface shared by every regression estimator.

An estimator is a frozen set of hyperparameters. Its state is an explicit 1-D float
array, created by :meth:`AbstractEstimator.init` and advanced by
:meth:`AbstractEstimator.update` (one sample) or :meth:`AbstractEstimator.run` (a whole
record). Both call the same compiled step (:mod:`hopfield_id.estimators._engine`), so
streaming, replay and batches cannot drift apart.
"""

from __future__ import annotations

import abc
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import pandas as pd

from ..errors import DataError, SettingError
from . import _engine

__all__ = ["AbstractEstimator", "EstimatorRun", "check_samples", "sample_periods"]

_F64 = np.dtype(np.float64)


@dataclass(frozen=True)
class EstimatorRun:
    """An estimator replayed over a record.

    Attributes
    ----------
    name : str
        Label of the estimator.
    theta : ndarray, shape (N, n)
        Estimate available at each sample, before the sample is used.
    prediction_error : ndarray, shape (N, m)
        :math:`e_k = A_k\\hat\\theta_k - y_k`.
    final_state : ndarray
        State after the last sample; pass it to :meth:`AbstractEstimator.run` to continue.
    """

    name: str
    theta: np.ndarray
    prediction_error: np.ndarray
    final_state: np.ndarray

    def to_dataframe(self, time: np.ndarray | None = None) -> pd.DataFrame:
        """Estimates and prediction errors as a table (one row per sample)."""
        data: dict[str, np.ndarray] = {}
        if time is not None:
            data["t"] = np.asarray(time)
        for j in range(self.theta.shape[1]):
            data[f"theta_{j + 1}"] = self.theta[:, j]
        for i in range(self.prediction_error.shape[1]):
            data[f"prediction_error_{i + 1}"] = self.prediction_error[:, i]
        return pd.DataFrame(data)


def _as_float_array(value: Any, name: str) -> np.ndarray:
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise DataError(f"{name} must be numeric, got {type(value).__name__}") from exc


def _nonfinite_sample_error(label: str, k: int) -> DataError:
    return DataError(
        f"{label} holds a non-finite value (NaN or inf) at sample {k}; "
        "drop or repair such samples before estimating"
    )


def _nonfinite_update_error() -> DataError:
    return DataError(
        "update received a non-finite sample (NaN or inf in A or y) or the state "
        "became non-finite; the state was left unchanged"
    )


def check_samples(A: Any, y: Any, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Validate the shapes of a record of regression samples.

    Values are not scanned here: every compiled step refuses a non-finite sample and
    reports its index (see :meth:`AbstractEstimator.run`).

    Parameters
    ----------
    A : array_like, shape (N, m, n) or (N, n) for one output
    y : array_like, shape (N, m) or (N,)
    n : int
        Number of parameters expected.

    Returns
    -------
    A, y : C-contiguous float arrays of shapes (N, m, n) and (N, m).
    """
    A = _as_float_array(A, "A")
    y = _as_float_array(y, "y")
    if A.ndim == 2:
        A = A[:, None, :]
    if y.ndim == 1:
        y = y[:, None]
    if A.ndim != 3 or A.shape[2] != n:
        raise DataError(f"A must have shape (N, m, {n}) or (N, {n}); got {A.shape}")
    if y.shape != A.shape[:2]:
        raise DataError(f"y must have shape {A.shape[:2]} to match A {A.shape}; got {y.shape}")
    if A.shape[0] == 0:
        raise DataError("the record is empty: A and y need at least one sample")
    return np.ascontiguousarray(A), np.ascontiguousarray(y)


def sample_periods(dt: float | Sequence[float] | np.ndarray, N: int) -> np.ndarray:
    """Per-sample hold times from a scalar period or an array of periods."""
    arr = _as_float_array(dt, "dt")
    if arr.ndim == 0:
        arr = np.full(N, float(arr))
    if arr.shape != (N,):
        raise DataError(f"dt must be a scalar or have shape ({N},); got {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise SettingError(
            "dt (the sample period) must be finite and > 0; "
            f"got min {np.nanmin(arr) if arr.size else 'n/a'}"
        )
    return np.ascontiguousarray(arr)


class FrozenSettings:
    """Attributes can be set while ``__init__`` builds the object, never after
    :meth:`_freeze`; the packed numeric settings become read-only too."""

    def __setattr__(self, name: str, value: Any) -> None:
        if getattr(self, "_frozen", False):
            raise AttributeError(f"{type(self).__name__} is frozen; build a new estimator")
        object.__setattr__(self, name, value)

    def _freeze(self, *arrays: np.ndarray) -> None:
        for arr in (self._hp, *arrays):  # type: ignore[attr-defined]
            arr.flags.writeable = False
        # The compiled steps trust the state's length (no bounds checks): remember it.
        size = int(np.asarray(self.init()).size)  # type: ignore[attr-defined]
        object.__setattr__(self, "_state_size", size)
        object.__setattr__(self, "_frozen", True)

    @property
    def state_size(self) -> int:
        """Length of this estimator's state vector (as made by ``init``)."""
        return self._state_size  # type: ignore[attr-defined]

    def _checked_state(self, state: Any) -> np.ndarray:
        if type(state) is not np.ndarray or state.dtype != _F64:
            state = np.asarray(state, dtype=_F64)
        if state.shape != (self._state_size,):  # type: ignore[attr-defined]
            raise DataError(
                f"state must be a 1-D array of {self._state_size} floats, as made by "  # type: ignore[attr-defined]
                f"init(); got shape {state.shape}"
            )
        return state


class AbstractEstimator(FrozenSettings, abc.ABC):
    """Frozen hyperparameters plus an explicit state vector.

    Subclasses set :attr:`kind` (the compiled step to use), build :attr:`_hp` (the packed
    hyperparameters) and implement :meth:`init` and :meth:`hyperparameters`.
    """

    kind: ClassVar[int]
    label: ClassVar[str]
    n: int
    _hp: np.ndarray

    @abc.abstractmethod
    def init(self, theta0: Any = None) -> np.ndarray:
        """Initial state whose estimate is ``theta0`` (full parameter values)."""

    @abc.abstractmethod
    def hyperparameters(self) -> dict[str, Any]:
        """Every setting, JSON-serialisable, for reports and configs."""

    def theta(self, state: np.ndarray) -> np.ndarray:
        """Parameter estimate held in ``state``."""
        out = np.empty(self.n)
        _engine.readout(self.kind, self._hp, self._checked_state(state), out)
        return out

    def update(self, state: np.ndarray, A: Any, y: Any, dt: float) -> np.ndarray:
        """Advance ``state`` by one sample held for ``dt``; returns the new state.

        Parameters
        ----------
        state : ndarray
            Current state (not modified).
        A : array_like, shape (m, n) or (n,)
        y : array_like, shape (m,) or scalar
        dt : float
            Time the sample is held (the sample period), > 0.
        """
        if not 0.0 < dt < math.inf:
            raise SettingError(f"dt must be finite and > 0, got {dt!r}")
        # The per-sample path is called in control loops: conversions are skipped when
        # the inputs already are float64 arrays (each costs about 0.1-0.3 us), and one
        # output given as a row and a scalar goes to a compiled entry that needs no 2-D
        # arrays built in Python.
        if (
            type(A) is np.ndarray
            and A.dtype == _F64
            and A.ndim == 1
            and A.shape[0] == self.n
            and isinstance(y, float)
            and type(state) is np.ndarray
            and state.dtype == _F64
            and state.shape == (self._state_size,)  # type: ignore[attr-defined]
        ):
            new = state.copy()
            if _engine.step_one_output(self.kind, self._hp, new, A, y, float(dt)) != 0:
                raise _nonfinite_update_error()
            return new
        if type(A) is not np.ndarray or A.dtype != _F64:
            A = np.asarray(A, dtype=_F64)
        if A.ndim == 1:
            A = A.reshape(1, A.shape[0])
        if type(y) is not np.ndarray or y.dtype != _F64 or y.ndim != 1:
            # np.float64 is a float subclass: the common scalar case takes the short path.
            y = np.array((y,), dtype=_F64) if isinstance(y, float) else np.asarray(
                y, dtype=_F64).reshape(-1)
        if A.ndim != 2 or A.shape[1] != self.n or y.shape[0] != A.shape[0]:
            raise DataError(
                f"update expects A of shape (m, {self.n}) and y of shape (m,); "
                f"got A {A.shape} and y {y.shape}"
            )
        new = self._checked_state(state).copy()
        if _engine.step(self.kind, self._hp, new, A, y, float(dt)) != 0:
            raise _nonfinite_update_error()
        return new

    def run(
        self,
        A: Any,
        y: Any,
        dt: float | Sequence[float] | np.ndarray,
        *,
        state: np.ndarray | None = None,
    ) -> EstimatorRun:
        """Replay a record of samples.

        Parameters
        ----------
        A : array_like, shape (N, m, n)
        y : array_like, shape (N, m)
        dt : float or array of shape (N,)
            Hold time of each sample.
        state : ndarray, optional
            Start state; default :meth:`init` at its default estimate.

        Returns
        -------
        EstimatorRun
        """
        # The compiled steps refuse a non-finite sample and report where; the message is
        # made precise afterwards, so the record is not scanned twice.
        A, y = check_samples(A, y, self.n)
        dts = sample_periods(dt, A.shape[0])
        z = (self.init() if state is None else self._checked_state(state)).copy()
        N, m, n = A.shape
        thetas = np.empty((N, n))
        errors = np.empty((N, m))
        failed = _engine.run(self.kind, self._hp, z, A, y, dts, thetas, errors)
        if failed >= 0:
            for arr, label in ((A, "A"), (y, "y")):
                if not np.all(np.isfinite(arr[failed])):
                    raise _nonfinite_sample_error(label, failed)
            raise DataError(f"{self.label}: the state became non-finite at sample {failed}")
        return EstimatorRun(self.label, thetas, errors, z)

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.hyperparameters().items())
        return f"{type(self).__name__}({args})"


def positive_float(value: Any, name: str, *, allow_zero: bool = False) -> float:
    """Validate a scalar setting."""
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise SettingError(f"{name} must be a number, got {value!r}") from exc
    ok = v >= 0 if allow_zero else v > 0
    if not (np.isfinite(v) and ok):
        bound = ">= 0" if allow_zero else "> 0"
        raise SettingError(f"{name} must be finite and {bound}, got {value!r}")
    return v


def parameter_vector(value: Any, n: int, name: str) -> np.ndarray:
    """A length-``n`` vector from a scalar or a sequence, validated finite."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise SettingError(f"{name} must be a scalar or have length {n}; got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise SettingError(f"{name} must be finite, got {arr}")
    return arr.copy()
