"""Streaming estimation with checkpoints:
[`OnlineEstimator`][hopfield_id.simulation.online.OnlineEstimator].

An [`OnlineEstimator`][hopfield_id.simulation.online.OnlineEstimator] couples a model affine in its
parameters (a
[`GrayBoxModel`][hopfield_id.model.GrayBoxModel], or any
[`RegressionModel`][hopfield_id.simulation.online.RegressionModel] such as a
[`RobotModel`][hopfield_id.robots.RobotModel]), a regression estimator and (optionally, for
gray-box models) a causal state-variable filter, and consumes one measurement at a time::

    online = OnlineEstimator(model, Hopfield(beta=..., lower=..., upper=..., theta0=...))
    for t, row in stream:                       # e.g. inside a control loop
        theta_hat = online.update(t, row)       # row: {"x": .., "xdot": .., "u": .., ...}
        if time_to_checkpoint:
            online.save("estimator.npz")
    ...
    online = OnlineEstimator.load("estimator.npz", model, estimator)   # after a restart

Timing convention, the same as
[`AbstractEstimator.run`][hopfield_id.estimators.AbstractEstimator.run]: sample $k$ is held
over $[t_k, t_{k+1})$, so it is integrated when $t_{k+1}$ arrives, and the
estimate returned at $t_k$ is the one available then (row $k$ of ``run``).
With a filter, the first ``warmup`` samples only feed the filter.

Derivative-free path (gray-box models only: it filters the symbolic regressor's entries): with
``signal_filter`` (a
[`StateVariableFilter`][hopfield_id.data.StateVariableFilter] of order >= 2), the derivatives of the
regressed states are not measured. Every regressor column $A_{ij}(x, u)$, the known
part $b_i(x, u)$ and each regressed state $x_i$ go through the *same* filter
$F$; the estimator sees $F[A]\\,\\theta = sF[x_i] - F[b_i]$, which holds exactly
(up to the filter's start-up transient) because $F$ is linear and time-invariant.

Irregular streams: a step of any length (timestamp jitter, a dropped sample) is integrated
exactly, by the estimator (it takes each sample's hold time) and by the filter (discretised
for that step); with a nominal ``sample_period`` a step that differs from it only by the
rounding of the time stamps is that period exactly, so a regular stream is bit-identical
to ``run`` / [`replay`][hopfield_id.simulation.replay] at that period. A bad sample (NaN, not
a real number, or a finite value so large that the estimator refuses to integrate it) is
refused, skipped or replaced by the last good value (``bad_samples``), and later samples
go on normally either way.

The complete state (estimator state, filter state, last time, sample count) is saved with
`numpy.savez`, exactly (no text round-trip), with a fingerprint of the model (its
parameter names, signals and regression: the symbolic regressor of a gray-box model, the
model's own `RegressionModel.regression_description` otherwise), the estimator
hyperparameters and the filter, so a checkpoint cannot be loaded into a different
setup, and a checksum over every field, so an edited one is refused. Resuming from a
checkpoint gives bit-identical estimates to an uninterrupted run.
"""

from __future__ import annotations

import hashlib
import json
import math
import numbers
import operator
import os
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np

from .._safe_write import open_output, remove_stale_temporaries
from ..data._filtered_step import LARGEST_INPUT, FilteredStep
from ..data.assemble import FilteredRegression
from ..data.derivatives import StateVariableFilter
from ..errors import DataError, SettingError
from ..estimators import Stream
from ..estimators.base import AbstractEstimator
from ..model.graybox import GrayBoxModel, LinearRegression

__all__ = ["OnlineEstimator", "RegressionModel"]

_FORMAT = "hopfield-id-online-v3"
BadSamplePolicy = Literal["raise", "skip", "hold"]
_POLICIES = ("raise", "skip", "hold")
# The types whose sum of a dict sample's values the fast path of update takes as is (every
# value a real number); any other (a complex, a Fraction, an array...) goes through _row,
# which converts and checks each value.
_FAST_TOTALS = frozenset({float, int, np.float64})
# Value types the sum does not reveal (booleans add up as 0 and 1, a 0-d array as its
# value): such a sample goes to _row, which refuses a flag where a measurement belongs.
_SLOW_VALUES = frozenset({bool, np.bool_, np.ndarray})
# Rule for the hold time: with a nominal period Ts, a step t_{k+1} - t_k within
# 2**-50 * max(|t_k|, |t_{k+1}|) of Ts is Ts exactly. Why that bound: a time stamp
# t_k = t_0 + k Ts computed in floating point (k * Ts, t0 + k * Ts, an accumulated clock)
# is within 1 ulp of the exact value, the subtraction adds at most 1/2 ulp(dt) <= 1/2
# ulp(max|t|), so |dt - Ts| <= 2.5 ulp(max|t|) from rounding alone; and 2**-50 * x is
# between 4 and 8 ulp(x). Any larger deviation is genuine jitter or a dropped sample and is
# integrated exactly as measured.
_STAMP_ROUNDING = 2.0**-50


@runtime_checkable
class RegressionModel(Protocol):
    """A model with a numeric regression but no symbolic one (e.g.
    [`RobotModel`][hopfield_id.robots.RobotModel]): what
    [`OnlineEstimator`][hopfield_id.simulation.online.OnlineEstimator] needs of it.

    ``linear_regression()`` returns an object with ``signals`` and ``samples(Z)`` giving
    [`RegressionSamples`][hopfield_id.model.RegressionSamples]; ``regression_description()`` a
    JSON-serialisable description that changes whenever the regressor does (it enters the
    checkpoint fingerprint in place of a gray-box model's symbolic regressor).
    """

    name: str

    @property
    def parameter_names(self) -> tuple[str, ...]: ...

    @property
    def n_parameters(self) -> int: ...

    @property
    def signals(self) -> tuple[str, ...]: ...

    def linear_regression(self) -> Any: ...

    def regression_description(self) -> dict[str, Any]: ...


@dataclass(slots=True)
class _Progress:
    """What an [`OnlineEstimator`][hopfield_id.simulation.online.OnlineEstimator] has consumed:
    everything [`update`][hopfield_id.simulation.online.OnlineEstimator.update]
    changes (the settings stay on the estimator itself); a new one on reset.

    Attributes
    ----------
    stream : Stream
        The estimator's state in one preallocated buffer, updated in place
        (bit-identical to ``AbstractEstimator.update``, without its per-call state checks
        and copies).
    filter_state, filter_input : ndarray or None
        The filter state at the last time stamp and the filter input of that sample,
        which is held until the next time stamp (exact for any step length); both
        advanced in place by the compiled filter step.
    t_last : float
        The last time stamp (NaN before the first sample).
    count : int
        Samples taken.
    pending : tuple of ndarray or None
        The last sample ``(A, y)``, waiting for the next time stamp: sample k is held over
        ``[t_k, t_{k+1}]``, as in ``AbstractEstimator.run``, so it is integrated when
        ``t_{k+1}`` arrives and the estimate returned at ``t_k`` is the one available at
        ``t_k``.
    before : tuple of ndarray or None
        The sample used before the pending one (what ``"hold"`` integrates in place of a
        pending sample the estimator refuses).
    free : int
        The buffer of the regression slots the next sample is written to: never the
        pending one's.
    pending_row : tuple of ndarray or None
        The pending sample's row ``A[0]`` and ``y`` when it is in a one-output slot (None
        after a reset or a load: the general path reads `pending`).
    last_row : ndarray or None
        The last signal row (what ``"hold"`` fills bad values from).
    predicted : tuple of ndarray or None
        The last used sample ``(A, y)``: its prediction is computed when asked for (most
        control loops never read it), with the estimate update returned with it.
    prediction : ndarray or None
        That prediction, once computed.
    """

    stream: Stream
    filter_state: np.ndarray | None = None
    filter_input: np.ndarray | None = None
    t_last: float = math.nan
    count: int = 0
    pending: tuple[np.ndarray, np.ndarray] | None = None
    before: tuple[np.ndarray, np.ndarray] | None = None
    free: int = 0
    pending_row: tuple[np.ndarray, np.ndarray] | None = None
    last_row: np.ndarray | None = None
    predicted: tuple[np.ndarray, np.ndarray] | None = None
    prediction: np.ndarray | None = None


class OnlineEstimator:
    """A model + estimator (+ filter) consuming one measurement at a time.

    Parameters
    ----------
    model : GrayBoxModel or RegressionModel
        A model affine in its parameters: a gray-box model
        ([`GrayBoxModel.linear_regression`][hopfield_id.model.GrayBoxModel.linear_regression] must
        succeed), or a model with a numeric
        regression such as [`RobotModel`][hopfield_id.robots.RobotModel] (its ``signals``, e.g.
        ``q1..qN, qd1..qN, qdd1..qN, tau1..tauN``, are all measured; no filter).
    estimator : AbstractEstimator
        Any estimator of this package with ``n`` equal to the model's parameter count.
    signal_filter : StateVariableFilter, optional
        Gray-box models only. Enables the derivative-free path (order >= 2; its
        ``sample_period`` is the nominal
        sampling of the stream: a step of another length, from timestamp jitter or a
        dropped sample, is discretised exactly for that step). Without it, every signal of
        ``model.signals``, including derivatives, must be measured.
    theta0 : array_like, optional
        Initial estimate (default: the estimator's own default).
    warmup : int, optional
        With a filter: number of first samples that only feed the filter, not the
        estimator, because the filter starts at rest (filtered derivatives zero) and its output
        is not a valid regression until the start-up transient has decayed. Default
        ``ceil(5 * order / (cutoff * sample_period))`` (five time constants per pole);
        0 without a filter.
    bad_samples : {"raise", "skip", "hold"}
        A sample with a non-finite or non-numeric value (a str, bytes, a complex, an
        array that is not a scalar): ``"raise"`` (default) raises a
        [`DataError`][hopfield_id.errors.DataError] and changes nothing; ``"skip"`` ignores it the
        same way but
        returns the current estimate (the next step spans the gap, the previous sample
        held over it); ``"hold"`` replaces each bad value by the last good value of that
        channel and uses the sample. A sample whose values are finite but which the
        estimator refuses when its hold interval ends (the step overflows, e.g. a value
        of 1e200) is found at the next time stamp: ``"raise"`` drops it, takes the new
        sample and raises a [`DataError`][hopfield_id.errors.DataError] naming the refused sample's
        time;
        ``"skip"`` drops it (the estimate is held over its interval); ``"hold"`` uses the
        previous sample in its place. With a filter, a sample whose filter inputs (the
        regressed states, the entries of $A$ and $b$) are not finite or exceed
        $\\sqrt{1.8\\times 10^{308}} = 1.34\\times 10^{154}$ in magnitude is refused before
        it enters the filter state, which would keep it for $\\ln|v|/(\\omega T_s)$
        samples: ``"raise"`` raises, ``"skip"`` ignores it, ``"hold"`` filters the
        previous row in its place. In every case later samples go on normally.
    sample_period : float, optional
        Nominal sampling period $T_s$ of the stream (default: the filter's
        ``sample_period``, else the estimator's own ``sample_period`` if it has one, as
        [`recommended_estimator`][hopfield_id.estimators.recommended_estimator] does; otherwise
        none). A step
        $t_{k+1} - t_k$ that differs from it by no more than the rounding of the time stamps
        ($2^{-50}\\max(|t_k|, |t_{k+1}|)$, 4 to 8 ulp) is taken as $T_s$
        exactly, so streaming time stamps such as ``k * 1e-3`` gives, bit for bit, what
        ``run`` / [`replay`][hopfield_id.simulation.replay] give at that period; a larger
        deviation (jitter, a dropped sample) is integrated as measured.

    Attributes
    ----------
    required : tuple of str
        Measurement names [`update`][hopfield_id.simulation.online.OnlineEstimator.update] needs, in
        the order an array sample uses.

    Examples
    --------
    Inside a control loop: a pendulum $\\ddot x = \\theta_1\\sin x + \\theta_2\\dot x +
    \\theta_3 u$ under a PD controller, estimated from $x, \\dot x, u$ only (no
    acceleration, thanks to the state-variable filter), checkpointed and resumed halfway:

    >>> import numpy as np, tempfile, os
    >>> from hopfield_id.model import get_model
    >>> from hopfield_id.estimators import Hopfield
    >>> model = get_model("manipulator")
    >>> make = lambda: OnlineEstimator(
    ...     model,
    ...     Hopfield(beta=2.0, lower=model.box.lower, upper=model.box.upper,
    ...              theta0=model.theta_nominal),
    ...     signal_filter=StateVariableFilter(order=2, cutoff=50.0, sample_period=1e-3))
    >>> online, true = make(), np.array([-9.0, -0.5, 1.3])
    >>> x, v, ts = 0.0, 0.0, 1e-3
    >>> path = os.path.join(tempfile.mkdtemp(), "estimator.npz")
    >>> for k in range(20000):
    ...     t = k * ts
    ...     ref = np.sin(2 * t) + 0.5 * np.sin(5.1 * t)
    ...     u = 40 * (ref - x) - 8 * v                        # the controller
    ...     theta = online.update(t, {"x": x, "xdot": v, "u": u})
    ...     if k == 10000:                                     # e.g. before a restart
    ...         online.save(path)
    ...         online = OnlineEstimator.load(path, model, online.estimator,
    ...                                       signal_filter=online.signal_filter)
    ...     a = true @ [np.sin(x), v, u]                       # the plant (Euler)
    ...     x, v = x + ts * v, v + ts * a
    >>> bool(np.allclose(theta, true, rtol=0.05, atol=0.05))
    True
    """

    def __init__(
        self,
        model: GrayBoxModel | RegressionModel,
        estimator: AbstractEstimator,
        *,
        signal_filter: StateVariableFilter | None = None,
        theta0: Any = None,
        warmup: int | None = None,
        bad_samples: BadSamplePolicy = "raise",
        sample_period: float | None = None,
    ) -> None:
        if not isinstance(model, GrayBoxModel | RegressionModel):
            raise SettingError(
                f"model must be a GrayBoxModel or a model with a numeric regression "
                f"(name, parameter_names, n_parameters, signals, linear_regression(), "
                f"regression_description(), e.g. a RobotModel); got {type(model).__name__}")
        if signal_filter is not None and not isinstance(model, GrayBoxModel):
            raise SettingError(
                f"signal_filter: the derivative-free path filters the entries of a symbolic "
                f"regressor, and model {model.name!r} ({type(model).__name__}) has a numeric "
                f"one; measure every signal it needs ({', '.join(model.signals)}), e.g. "
                "differentiate the positions offline, and pass signal_filter=None")
        if not isinstance(estimator, AbstractEstimator):
            raise SettingError(f"estimator must be a regression-family estimator "
                               f"(AbstractEstimator), got {estimator!r}")
        if estimator.n != model.n_parameters:
            raise SettingError(
                f"estimator has {estimator.n} parameters, model {model.name!r} has "
                f"{model.n_parameters} ({', '.join(model.parameter_names)})"
            )
        if bad_samples not in _POLICIES:
            raise SettingError(f"bad_samples must be one of {_POLICIES}, got {bad_samples!r}")
        self.model = model
        self.estimator = estimator
        self.signal_filter = signal_filter
        self.bad_samples = bad_samples
        if sample_period is not None and not (
                isinstance(sample_period, numbers.Real) and not isinstance(sample_period, bool)
                and 0.0 < float(sample_period) < math.inf):
            raise SettingError(f"sample_period must be a finite number > 0, got "
                               f"{sample_period!r}")
        # An estimator that is built for a period (the recommended one) states it too.
        own = getattr(estimator, "sample_period", None)
        self.sample_period: float | None = (
            float(sample_period) if sample_period is not None
            else float(signal_filter.sample_period) if signal_filter is not None
            else float(own) if isinstance(own, numbers.Real) and own > 0 else None)
        # 0.0: no nominal period (update tests it for truth, the cheapest test).
        self._nominal = 0.0 if self.sample_period is None else self.sample_period
        self.regression = model.linear_regression()
        signals = self.regression.signals
        self._filtered: FilteredRegression | None = None
        self._filter_step: FilteredStep | None = None
        if signal_filter is None:
            self.required = tuple(signals)
        else:
            if not isinstance(signal_filter, StateVariableFilter):
                raise SettingError(
                    f"signal_filter must be a StateVariableFilter, got {signal_filter!r}"
                )
            self._filtered = FilteredRegression(model, signal_filter)
            self._filter_step = FilteredStep(self._filtered)
            self.required = self._filtered.required
        self._index = {name: i for i, name in enumerate(signals)}
        self._columns = np.array([self._index[s] for s in self.required], dtype=np.int64)
        # Per-sample work hoisted here (update runs in control loops; see the B2 figures
        # online_update_us / online_over_update in docs/performance.md):
        # * without a filter the required channels are every signal in order, so the
        #   measured values are the signal row itself;
        # * the values of a dict sample are fetched by one C-level itemgetter call;
        # * a gray-box regression is evaluated by its compiled ``row`` function, the one
        #   ``LinearRegression.samples`` loops over a record with, so the stream stays
        #   bit-identical to ``run`` over ``samples`` of the record; it writes into one of
        #   three preallocated buffers, in turn (the others hold the pending sample and
        #   the one before it, which bad_samples="hold" uses in place of a pending sample
        #   the estimator refuses), whose (A, y) views are made here once;
        # * with a filter, the filter advance and the filtered sample are one compiled
        #   call (FilteredStep) writing into such buffers, and the filter state is
        #   advanced in place.
        self._identity_columns = self.required == tuple(signals)
        names = self.required
        self._getter = (operator.itemgetter(*names) if len(names) > 1
                        else lambda mapping: (mapping[names[0]],))
        self._width = len(signals)
        self._row_shape = (len(names),)  # the values fetched from a dict sample
        self._row_fn = (self.regression.compiled.row
                        if self._filtered is None and isinstance(self.regression,
                                                                 LinearRegression)
                        else None)
        # Each slot: (buffer, A, y, the one-output row A[0] or None).
        self._slots: tuple[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None],
                           ...] = ()
        if self._row_fn is not None or self._filter_step is not None:
            reg = self.regression
            mn = reg.m * reg.n
            buffers = [np.empty(len(reg.compiled.expressions)) for _ in range(3)]
            self._slots = tuple((b, b[:mn].reshape(reg.m, reg.n), b[mn:],
                                 b[:reg.n] if reg.m == 1 else None) for b in buffers)
        self._theta0 = None if theta0 is None else np.asarray(theta0, dtype=float).copy()
        if warmup is None:
            warmup = 0 if self._filtered is None else self._filtered.warmup
        if isinstance(warmup, bool) or int(warmup) != warmup or warmup < 0:
            raise SettingError(f"warmup must be an integer >= 0, got {warmup!r}")
        self.warmup = int(warmup)
        self.reset()

    # -- state --------------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to the initial estimate, before any sample."""
        self._now = _Progress(self.estimator.stream(self.estimator.init(self._theta0)))

    @property
    def _state(self) -> np.ndarray:
        """A copy of the estimator's state (what checkpoints store)."""
        return self._now.stream.state

    @_state.setter
    def _state(self, state: np.ndarray) -> None:
        self._now.stream = self.estimator.stream(state)

    @property
    def theta(self) -> np.ndarray:
        """Current estimate (full parameter values, in the model's parameter order)."""
        return self._now.stream.theta

    @property
    def estimate(self) -> dict[str, float]:
        """Current estimate by parameter name."""
        return dict(zip(self.model.parameter_names, map(float, self.theta), strict=True))

    def _predict(self) -> np.ndarray | None:
        """$A_k\\hat\\theta_k$ of the last used sample, computed once."""
        # The state has not moved since that sample was taken (only update moves it, and
        # update replaces _predicted), so this is the estimate update returned with it.
        if self._now.prediction is None and self._now.predicted is not None:
            self._now.prediction = self._now.predicted[0] @ self.theta
        return self._now.prediction

    @property
    def prediction(self) -> np.ndarray | None:
        """Predicted output $A_k\\hat\\theta_k$ of the last sample (None before one
        was used, e.g. during the filter's warm-up)."""
        prediction = self._predict()
        return None if prediction is None else prediction.copy()

    @property
    def residual(self) -> np.ndarray | None:
        """A-priori prediction error of the last sample, predicted minus measured
        ($A_k\\hat\\theta_k - y_k$), or None."""
        prediction = self._predict()
        if prediction is None or self._now.predicted is None:
            return None
        return prediction - self._now.predicted[1]

    @property
    def covariance(self) -> np.ndarray | None:
        """The estimator's covariance matrix P where it has one (RLS, KF, continuous LS),
        else None."""
        method = getattr(type(self.estimator), "covariance", None)
        return None if method is None else method(self.estimator, self._state)

    @property
    def samples(self) -> int:
        """Number of samples consumed."""
        return self._now.count

    @property
    def time(self) -> float:
        """Time of the last sample (NaN before the first)."""
        return self._now.t_last

    # -- streaming ----------------------------------------------------------------------------
    def _row(self, t: float, measurements: Mapping[str, float] | np.ndarray | Sequence[float]
             ) -> tuple[np.ndarray, dict[str, str]]:
        """The signal row and its bad values: name -> why (not finite, not a real number,
        not a scalar)."""
        # The common dict sample was tried in update (its fast path); here every value is
        # converted and each bad one named.
        row = np.zeros(len(self.regression.signals))
        bad: dict[str, str] = {}
        if isinstance(measurements, Mapping):
            missing = [s for s in self.required if s not in measurements]
            if missing:
                raise DataError(
                    f"measurement at t = {t!r} is missing channel(s) "
                    f"{', '.join(map(repr, missing))}; model {self.model.name!r} needs "
                    f"{', '.join(self.required)}")
            values = [measurements[name] for name in self.required]
        elif isinstance(measurements, np.ndarray) and measurements.dtype.kind in "biuf":
            values = measurements.astype(float)
            if values.shape != (len(self.required),):
                raise DataError(
                    f"an array measurement needs shape ({len(self.required)},), in the "
                    f"order {', '.join(self.required)}; got shape {values.shape}")
            row[self._columns] = values
            # Value by value: a sum or a dot product of large values would overflow and
            # warn, which `python -W error` turns into an exception out of update.
            if all(map(math.isfinite, values)):
                return row, {}
            return row, {s: "not finite" for s, v in zip(self.required, values, strict=True)
                         if not math.isfinite(v)}
        else:
            arr = (measurements if isinstance(measurements, np.ndarray)
                   else None if isinstance(measurements, str | bytes | bytearray)
                   or not isinstance(measurements, Sequence)
                   else np.empty(len(measurements), dtype=object))
            if arr is None or arr.ndim != 1:
                raise DataError(
                    f"measurements at t = {t!r} must be a mapping signal -> value or "
                    f"{len(self.required)} numbers in the order of `required` "
                    f"({', '.join(self.required)}); got {type(measurements).__name__}"
                    + ("" if arr is None else f" of shape {arr.shape}"))
            if arr.shape != (len(self.required),):
                raise DataError(
                    f"an array measurement needs shape ({len(self.required)},), in the "
                    f"order {', '.join(self.required)}; got shape {arr.shape}")
            values = list(measurements)
        for name, raw in zip(self.required, values, strict=True):
            value, why = _real_value(raw)
            if why is not None:
                bad[name] = why
            row[self._index[name]] = value
        return row, bad

    def _check_time(self, t: Any) -> float:
        """``t`` as a float, finite and after the previous time stamp, or a DataError."""
        if (isinstance(t, bool | np.bool_)
                or not (isinstance(t, numbers.Real)
                        or (isinstance(t, np.ndarray) and t.shape == ()
                            and t.dtype.kind in "iuf"))):
            raise DataError(
                f"time stamp t must be a real number (int, float, a NumPy real scalar or "
                f"0-d array, a Fraction), got {type(t).__name__} {t!r} at sample "
                f"{self._now.count}" + (" (convert a Decimal with float(t))"
                                    if type(t).__name__ == "Decimal" else ""))
        try:
            t = float(t)
        except (TypeError, ValueError, OverflowError):
            raise DataError(f"time stamp t must be a real number, got {t!r}") from None
        if not math.isfinite(t):
            raise DataError(f"time t = {t} is not finite (sample {self._now.count})")
        if self._now.count and not t > self._now.t_last:
            raise DataError(
                f"time must be strictly increasing: t = {t!r} at sample {self._now.count} is not "
                f"after the previous t = {self._now.t_last!r}"
            )
        return t

    def _step_overflows(self, t: float) -> DataError:
        """The error for two time stamps so far apart that their difference overflows."""
        return DataError(
            f"time stamps t = {self._now.t_last!r} then t = {t!r} (sample {self._now.count}): the "
            "step between them overflows to inf; the estimator state is unchanged")

    def _refused(self, t: float, dt: float, exc: DataError) -> str | None:
        """Apply the bad-sample policy to the pending sample, which the estimator refused
        over ``[t_last, t]`` (state unchanged); return the message to raise, if any, once
        the sample at ``t`` is taken."""
        t_refused = self._now.t_last
        before = self._now.before
        why = f"the estimator refused the sample at t = {t_refused!r} ({exc})"
        if self.bad_samples == "hold" and before is not None:
            A_b, y_b = before
            try:
                if A_b.shape[0] == 1:
                    self._now.stream.update_theta(A_b[0], y_b[0], dt)
                else:
                    self._now.stream.update(A_b, y_b, dt)
            except DataError as again:
                why += f"; the previous sample held in its place was refused too ({again})"
            else:
                why = ""
        # The pending sample is dropped; the one before it stays the last used one, copied
        # out of the buffers that are reused.
        self._now.pending = None if before is None else (before[0].copy(), before[1].copy())
        if not why:
            return None
        if self.bad_samples == "skip":
            return None
        return (f"{why}; it was dropped (bad_samples={self.bad_samples!r}"
                + (", nothing to hold" if self.bad_samples == "hold" else "")
                + f"), and the sample at t = {t!r} was taken: later samples go on normally")

    def update(self, t: float, measurements: Mapping[str, float] | np.ndarray | Sequence[float]
               ) -> np.ndarray:
        """Consume the measurement taken at time ``t``; return the new estimate.

        Parameters
        ----------
        t : float
            Sample time in seconds, strictly increasing across calls: an int, a float, a
            NumPy real scalar, a 0-d real array or a Fraction (not a bool, a str or a
            Decimal: convert it with ``float``).
        measurements : mapping of str to float, or array_like
            Values of every name in `required` (a mapping may hold extra keys), or
            an array of them in the order of `required`. Each value is a real scalar
            (int, float, a NumPy real scalar or 0-d array, a Fraction or a Decimal); a
            str, bytes, a complex or an array of another shape is a bad value.

        Returns
        -------
        numpy.ndarray, shape (n,)
            The estimate available at ``t``: every earlier sample integrated over its hold
            interval $[t_j, t_{j+1}]$, the same row as ``run`` gives for this
            sample (bit for bit when the stream is regular at `sample_period`). The
            sample at ``t`` is integrated when the next time stamp arrives.
            [`prediction`][hopfield_id.simulation.online.OnlineEstimator.prediction] and
            [`residual`][hopfield_id.simulation.online.OnlineEstimator.residual] then hold this
            sample's a-priori
            prediction and error.

        Raises
        ------
        DataError
            Missing channel, a time stamp that is not a real number, not increasing or
            too far from the previous one (the step overflows), or (with
            ``bad_samples="raise"``) a non-finite or non-numeric value. The state is left
            unchanged, and later samples go on normally. Also (``"raise"``, or ``"hold"``
            with nothing to hold) when the estimator refuses the previous sample: that one
            is dropped and this one taken.
        """
        now = self._now
        # The common time stamp (a float, finite, after the previous one) with the
        # cheapest tests; _check_time converts anything else and gives the precise error.
        if not (type(t) is float and -math.inf < t < math.inf
                and (t > now.t_last or not now.count)):
            t = self._check_time(t)
        dt = t - now.t_last if now.count else math.nan
        if dt == math.inf:
            raise self._step_overflows(t)
        ts = self._nominal
        if ts and dt != ts and abs(dt - ts) <= _STAMP_ROUNDING * max(-t, t, abs(now.t_last)):
            dt = ts  # the nominal period, up to the rounding of the time stamps
        # The common sample, inline (a method call is a twentieth of the per-sample
        # budget): a dict holding every channel, real values (their sum a float, an int or
        # a float64) with a finite sum (a NaN or an infinity makes it non-finite), one
        # float each. Anything else, a missing channel, a string, a boolean, a complex, a NaN, an
        # overflowing sum or an array value, goes to _row, which converts each value and
        # names each bad one.
        row = None
        if type(measurements) is dict:
            try:
                values = self._getter(measurements)
                total = sum(values)
                if (type(total) in _FAST_TOTALS and -math.inf < total < math.inf
                        and _SLOW_VALUES.isdisjoint(map(type, values))):
                    row = np.array(values, dtype=float)
                    if row.shape != self._row_shape:
                        row = None
                    elif not self._identity_columns:
                        full = np.zeros(self._width)
                        full[self._columns] = row
                        row = full
            # A sum of NumPy scalars that overflows (1e308 + 1e308) or meets +inf and -inf
            # warns; under `-W error` the warning is raised here, and the sample takes
            # the checked path like any other bad one.
            except (KeyError, TypeError, ValueError, OverflowError, RuntimeWarning):
                row = None
        bad: dict[str, str] = {}
        if row is None:
            row, bad = self._row(t, measurements)
        if bad:
            if self.bad_samples == "raise":
                why = "; ".join(f"{name!r}: {reason}" for name, reason in bad.items())
                raise DataError(
                    f"channel(s) {', '.join(map(repr, bad))} at t = {t!r} not finite or not a "
                    f"number ({why}); the estimator state is unchanged ("
                    + ("bad_samples='skip' or 'hold' go on instead)" if now.last_row is not None
                       else "bad_samples='skip' goes on instead; 'hold' has nothing to "
                            "hold at the first sample)"))
            if self.bad_samples == "skip" or now.last_row is None:
                if self.bad_samples == "hold":
                    raise DataError(f"channel(s) {', '.join(map(repr, bad))} at t = {t!r} "
                                    "bad on the first sample: nothing to hold")
                return self.theta
            for name in bad:
                j = self._index[name]
                row[j] = now.last_row[j]
        if self._filter_step is not None:
            free = now.free
            out, A, y, a0 = self._slots[free]
            filter_state, filter_input = now.filter_state, now.filter_input
            first = filter_state is None or filter_input is None
            if first:
                filter_state, filter_input = self._filter_step.init()
            try:
                self._filter_step(row, filter_state, filter_input, out, dt, first)
            except DataError as exc:  # refused, the filter state unchanged
                # A filter input out of range is a bad value of the sample: the policy of
                # a bad channel applies.
                if self.bad_samples == "raise" or now.last_row is None:
                    if self.bad_samples == "skip":
                        return self.theta
                    raise DataError(
                        f"sample at t = {t!r}: {exc}"
                        + ("; nothing to hold" if self.bad_samples == "hold"
                           else "; bad_samples='skip' or 'hold' go on instead"
                           if now.last_row is not None
                           else "; bad_samples='skip' goes on instead ('hold' has nothing "
                                "to hold at the first sample)")) from None
                if self.bad_samples == "skip":
                    return self.theta
                row = now.last_row
                self._filter_step(row, filter_state, filter_input, out, dt, first)
        elif self._row_fn is not None:
            # What LinearRegression.samples computes for this one row (its record checks
            # are the row's, done above), by the same compiled function.
            free = now.free
            out, A, y, a0 = self._slots[free]
            self._row_fn(row, out)
        else:
            samples = self.regression.samples(row[None, :])
            A, y = samples.A[0], samples.y[0]
        theta = None
        refusal = None
        pending_row = now.pending_row
        if pending_row is not None:  # a float64 row of length n from a buffer made here
            try:
                theta = now.stream.update_row(pending_row[0], pending_row[1][0], dt)
            except DataError as exc:  # refused, the state unchanged
                refusal = self._refused(t, dt, exc)
        elif now.pending is not None:
            A_p, y_p = now.pending
            try:
                if A_p.shape[0] == 1:  # the stream's one-output path: a row and a float
                    theta = now.stream.update_theta(A_p[0], y_p[0], dt)
                else:
                    now.stream.update(A_p, y_p, dt)
            except DataError as exc:
                refusal = self._refused(t, dt, exc)
        # With a filter, samples before the end of its start-up transient are not used.
        if now.count >= self.warmup:
            now.before = now.pending
            now.pending = (A, y)
            now.predicted = (A, y)
            now.prediction = None
            if self._slots:
                now.free = (1, 2, 0)[free]
                now.pending_row = None if a0 is None else (a0, y)
        else:
            now.pending = None
            now.pending_row = None
        if self._filtered is not None:
            now.filter_state, now.filter_input = filter_state, filter_input
        now.last_row = row
        now.t_last = t
        now.count += 1
        if refusal is not None:
            raise DataError(refusal)
        return now.stream.theta if theta is None else theta

    # -- checkpoints --------------------------------------------------------------------------
    def fingerprint(self) -> str:
        """Hash of the model (parameter names, signals and the regression), the estimator
        hyperparameters and the filter settings."""
        reg = self.regression
        model_spec: dict[str, Any] = {
            "name": self.model.name,
            "signals": list(reg.signals),
            "parameters": list(self.model.parameter_names),
        }
        if isinstance(self.model, GrayBoxModel):
            model_spec.update(A=str(reg.A_symbolic), y=str(reg.y_symbolic))
        else:
            model_spec["description"] = self.model.regression_description()
        spec = {
            "model": model_spec,
            "estimator": [type(self.estimator).__name__, self.estimator.hyperparameters()],
            "filter": None
            if self.signal_filter is None
            else [
                self.signal_filter.order,
                self.signal_filter.cutoff.hex(),
                self.signal_filter.sample_period.hex(),
            ],
            "theta0": None if self._theta0 is None else [float(v).hex() for v in self._theta0],
            "warmup": self.warmup,
            "bad_samples": self.bad_samples,
            "sample_period": None if self.sample_period is None else self.sample_period.hex(),
        }
        text = json.dumps(spec, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()

    def _arrays(self) -> dict[str, np.ndarray]:
        fs, fi = self._now.filter_state, self._now.filter_input
        none2, none1 = np.zeros((0, 0)), np.zeros(0)
        return {
            "format": np.array(_FORMAT),
            "fingerprint": np.array(self.fingerprint()),
            "estimator_state": np.asarray(self._state, dtype=float),
            "has_filter_state": np.array(fs is not None),
            "filter_state": none2 if fs is None else fs,
            "filter_input": none1 if fi is None else fi,
            "t_last": np.array(self._now.t_last),
            "count": np.array(self._now.count, dtype=np.int64),
            "has_pending": np.array(self._now.pending is not None),
            "pending_A": none2 if self._now.pending is None else self._now.pending[0],
            "pending_y": none1 if self._now.pending is None else self._now.pending[1],
            "has_last_row": np.array(self._now.last_row is not None),
            "last_row": none1 if self._now.last_row is None else self._now.last_row,
        }

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the complete state to ``path`` (NumPy ``.npz``), atomically, with a
        SHA-256 checksum over every field (an edited checkpoint is refused on load).

        The file is written to a fresh temporary file of an unpredictable name in the same
        folder (created exclusively, never through a link) and renamed over ``path`` once
        on disk; temporary files left by a process that was killed mid-write are removed
        here. A ``path`` that is a symbolic link or a special file is refused.

        Raises
        ------
        DataError
            ``path`` cannot be written (named, with the reason).
        """
        path = os.fspath(path)
        remove_stale_temporaries(path)
        arrays = self._arrays()
        arrays["checksum"] = np.array(_checksum(arrays))
        try:
            with open_output(path, "wb", durable=True, what="checkpoint") as fh:
                np.savez(fh, **arrays)
        except OSError as exc:
            raise DataError(f"{path}: cannot write the checkpoint "
                            f"({getattr(exc, 'strerror', None) or exc})") from None

    @classmethod
    def load(
        cls,
        path: str | os.PathLike[str],
        model: GrayBoxModel | RegressionModel,
        estimator: AbstractEstimator,
        *,
        signal_filter: StateVariableFilter | None = None,
        theta0: Any = None,
        warmup: int | None = None,
        bad_samples: BadSamplePolicy = "raise",
        sample_period: float | None = None,
    ) -> OnlineEstimator:
        """Rebuild an online estimator from
        [`save`][hopfield_id.simulation.online.OnlineEstimator.save] output.

        The model, estimator, filter, ``theta0``, policies and ``sample_period`` must be
        the ones the checkpoint was written with (checked by
        [`fingerprint`][hopfield_id.simulation.online.OnlineEstimator.fingerprint]).

        Raises
        ------
        DataError
            The file is missing, corrupt, edited (checksum), of another format, or was
            written for a different model, estimator or filter.
        """
        online = cls(model, estimator, signal_filter=signal_filter, theta0=theta0,
                     warmup=warmup, bad_samples=bad_samples, sample_period=sample_period)
        where = os.fspath(path)
        expected = set(online._arrays()) | {"checksum"}
        try:
            arrays = _read_checkpoint(where, expected, online)
        except DataError:
            raise
        except Exception as exc:  # zip, format and EOF errors of a corrupt file all land here
            raise DataError(
                f"{where}: not a readable online-estimator checkpoint "
                f"({type(exc).__name__}: {exc})") from None
        if set(arrays) != expected:
            raise DataError(f"{where}: not an online-estimator checkpoint of format {_FORMAT} "
                            f"(fields {sorted(arrays)})")
        for key in ("format", "fingerprint", "checksum"):
            if arrays[key].shape != () or arrays[key].dtype.kind != "U":
                raise DataError(f"{where}: field {key!r} is not a text (dtype "
                                f"{arrays[key].dtype}, shape {arrays[key].shape})")
        if str(arrays["format"]) != _FORMAT:
            raise DataError(f"{where}: unknown checkpoint format {str(arrays['format'])!r}")
        stored = str(arrays.pop("checksum"))
        if stored != _checksum(arrays):
            raise DataError(f"{where}: checksum mismatch: the checkpoint was edited or "
                            "damaged; refusing to resume from it")
        if str(arrays["fingerprint"]) != online.fingerprint():
            raise DataError(
                f"{where}: checkpoint was written for a different model, estimator "
                "hyperparameters, filter, theta0 or policy; refusing to load it into this setup"
            )
        # The checksum only says the fields are the ones written, not by whom: each value
        # is checked against what this setup can have produced.
        _check_checkpoint_values(where, arrays, online)
        online._state = np.array(arrays["estimator_state"], dtype=float)
        if bool(arrays["has_filter_state"]):
            online._now.filter_state = np.array(arrays["filter_state"], dtype=float,
                                                order="C")
            online._now.filter_input = np.array(arrays["filter_input"], dtype=float,
                                                order="C")
        online._now.t_last = float(arrays["t_last"])
        online._now.count = int(arrays["count"])
        if bool(arrays["has_pending"]):
            online._now.pending = (np.array(arrays["pending_A"], dtype=float),
                               np.array(arrays["pending_y"], dtype=float))
        if bool(arrays["has_last_row"]):
            online._now.last_row = np.array(arrays["last_row"], dtype=float)
        return online


#: Largest uncompressed member of a checkpoint beyond its estimator state's own size.
_MEMBER_ALLOWANCE = 1 << 20


def _read_checkpoint(where: str, expected: set[str], online: OnlineEstimator
                     ) -> dict[str, np.ndarray]:
    """The fields of the ``.npz`` at ``where``, after checking its members' names and
    declared sizes (a member decompressing to gigabytes is refused unread)."""
    state_bytes = 8 * online._state.size
    limit = _MEMBER_ALLOWANCE + 8 * state_bytes
    with zipfile.ZipFile(where) as zf:
        infos = zf.infolist()
        for info in infos:
            if info.file_size > limit:
                raise DataError(f"{where}: member {info.filename!r} declares "
                                f"{info.file_size} bytes uncompressed, more than a "
                                f"checkpoint of this setup holds ({limit}); refusing to "
                                "read it")
        if len(infos) > len(expected):
            raise DataError(f"{where}: {len(infos)} members; an online-estimator checkpoint "
                            f"has {len(expected)}: refusing to read it")
        for info in infos:
            if not info.filename.endswith(".npy") or info.filename[:-4] not in expected:
                raise DataError(f"{where}: unknown member {info.filename!r}; not an "
                                f"online-estimator checkpoint of format {_FORMAT}")
    with np.load(where, allow_pickle=False) as data:
        return {k: np.array(data[k]) for k in data.files}


def _check_checkpoint_values(where: str, arrays: Mapping[str, np.ndarray],
                             online: OnlineEstimator) -> None:
    """Refuse (``DataError``) a field of the wrong type, shape or range."""
    def bad(key: str, why: str) -> DataError:
        return DataError(f"{where}: field {key!r} {why}; refusing to resume from it")

    def real(key: str, ndim: int) -> np.ndarray:
        value = arrays[key]
        if value.dtype.kind != "f" or value.ndim != ndim:
            raise bad(key, f"must be a {ndim}-d float array, not dtype {value.dtype} and "
                           f"shape {value.shape}")
        if not np.all(np.isfinite(value)):
            raise bad(key, "holds a non-finite value")
        return value

    for key in ("has_filter_state", "has_pending", "has_last_row"):
        if arrays[key].dtype.kind != "b" or arrays[key].shape != ():
            raise bad(key, f"must be a boolean, not dtype {arrays[key].dtype} and shape "
                           f"{arrays[key].shape}")
    state = real("estimator_state", online._state.ndim)
    if state.shape != online._state.shape:
        raise bad("estimator_state", f"has shape {state.shape}, this setup's "
                                     f"{online._state.shape}")
    count = arrays["count"]
    if count.dtype.kind not in "iu" or count.shape != () or int(count) < 0:
        raise bad("count", f"must be an integer >= 0, not {count!r}")
    t_last = arrays["t_last"]
    if t_last.dtype.kind != "f" or t_last.shape != ():
        raise bad("t_last", f"must be a float, not dtype {t_last.dtype}")
    # NaN before the first sample only; a finite time stamp afterwards.
    if int(count) > 0 and not math.isfinite(float(t_last)):
        raise bad("t_last", f"is {float(t_last)!r} after {int(count)} samples")
    # A filter state, a pending sample and a last row exist only once a sample was taken.
    held = [key for key in ("has_filter_state", "has_pending", "has_last_row")
            if bool(arrays[key])]
    if int(count) == 0 and held:
        raise bad("count", f"is 0 but {', '.join(held)} is set (only a taken sample sets "
                           "it)")
    # Every taken sample of a filtered setup leaves its filter state: without it the filter
    # would restart at rest and the estimates differ from the stream's.
    if int(count) > 0 and online._filtered is not None and not bool(
            arrays["has_filter_state"]):
        raise bad("has_filter_state", f"is not set after {int(count)} samples of a "
                                      "filtered setup")
    if bool(arrays["has_filter_state"]):
        if online._filtered is None:
            raise bad("has_filter_state", "is set but this setup has no filter")
        state, held = real("filter_state", 2), real("filter_input", 1)
        # The compiled filter step indexes these by the setup's shapes.
        shape = online._filter_step.init()[0].shape if online._filter_step else None
        if state.shape != shape or held.shape != (state.shape[0],):
            raise bad("filter_state", f"has shape {state.shape} (with filter_input "
                                      f"{held.shape}); this setup's filter state is {shape}")
        # Every held input passed the compiled step's range check.
        if not np.all(np.abs(held) <= LARGEST_INPUT):
            raise bad("filter_input", f"holds a value beyond {LARGEST_INPUT:.3g} in magnitude "
                                      "(this setup refuses such a sample)")
    if bool(arrays["has_pending"]):
        n = np.asarray(online.theta).size
        A, y = real("pending_A", 2), real("pending_y", 1)
        # Outputs per sample, where the regression states them (a RegressionModel's
        # regression need not).
        m = getattr(online.regression, "m", None)
        m = A.shape[0] if m is None else int(m)
        if A.shape != (m, n) or y.shape != (m,) or not y.size:
            raise bad("pending_A", f"has shape {A.shape} (with pending_y {y.shape}); this "
                                   f"setup's samples are ({m}, {n}) with ({m},)")
    if bool(arrays["has_last_row"]):
        row = real("last_row", 1)
        # "hold" fills from it, and the compiled regression reads it by the setup's
        # signal indices: a shorter row would be read past its end.
        width = len(online.regression.signals)
        if row.shape != (width,):
            raise bad("last_row", f"has shape {row.shape}; this setup's signal row is "
                                  f"({width},)")
        step = online._filter_step
        if step is not None and step.refuses(np.ascontiguousarray(row, dtype=float)):
            raise bad("last_row", f"gives a filter input that is not finite or beyond "
                                  f"{LARGEST_INPUT:.3g} in magnitude (this setup refuses "
                                  "such a sample)")


def _real_value(value: Any) -> tuple[float, str | None]:
    """``value`` as a float and None, or (NaN or the value) and why it is a bad value."""
    if isinstance(value, str | bytes | bytearray):
        return math.nan, f"a {type(value).__name__}, not a real number"
    # float(True) is 1.0: a flag where a measurement belongs is a wiring mistake.
    if isinstance(value, bool | np.bool_) or (isinstance(value, np.ndarray)
                                              and value.dtype.kind == "b"):
        return math.nan, f"a boolean ({value!r}), not a measurement"
    if isinstance(value, complex | np.complexfloating):
        return math.nan, f"a complex ({type(value).__name__}), not a real number"
    if isinstance(value, np.ndarray):
        if value.shape != ():
            return math.nan, f"an array of shape {value.shape}: it must be a scalar"
        if value.dtype.kind not in "biuf":
            return math.nan, f"a 0-d array of dtype {value.dtype}, not a real number"
    try:
        number = float(value)
    except OverflowError:
        return math.nan, "too large for a float"
    except (TypeError, ValueError):
        return math.nan, f"a {type(value).__name__}, not a number"
    if not math.isfinite(number):
        return number, "not finite"
    return number, None


def _checksum(arrays: Mapping[str, np.ndarray]) -> str:
    """SHA-256 over the names, dtypes, shapes and bytes of every field."""
    h = hashlib.sha256()
    for key in sorted(arrays):
        value = np.ascontiguousarray(arrays[key])
        h.update(key.encode())
        h.update(str(value.dtype).encode())
        h.update(str(value.shape).encode())
        h.update(value.tobytes())
    return h.hexdigest()
