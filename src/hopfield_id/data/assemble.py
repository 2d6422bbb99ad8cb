"""From a recorded data file to the measured [`Record`][hopfield_id.data.Record] of a model.

The measured record is the same object a simulated plant gives
(`hopfield_id.simulation.measure`), so real data go through the same replay.
Columns are mapped to model signals (``channels``: model signal -> file column, then
identical names). Derivatives of the regressed states that are not in the file are
obtained by one of [`DerivativeSettings`][hopfield_id.data.assemble.DerivativeSettings]' methods:

* ``butterworth`` — zero-phase Butterworth low-pass + central differences (offline);
* ``savgol`` — Savitzky-Golay (offline);
* ``svf`` — a causal state-variable filter applied to *both sides* of the regression
  (`FilteredRegression`, the same maths as the streaming
  [`OnlineEstimator`][hopfield_id.simulation.OnlineEstimator]); the default when a derivative is
  missing and the model is affine in its parameters (``butterworth`` is the default otherwise:
  the filtered regression needs an affine model).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from ..errors import Arg, DataError, SettingError
from ..model.graybox import GrayBoxModel, RegressionSamples
from ..model.nonfinite import first_nonfinite_sample
from .derivatives import StateVariableFilter, butterworth_derivatives, savgol_derivatives
from .record import Record
from .recordings import (
    SAMPLING_RTOL,
    NanPolicy,
    Recording,
    Resample,
    column_names,
    load_recording,
)

__all__ = ["TIME_UNITS", "DerivativeSettings", "FilteredRegression", "derivative_chains",
           "record_from_file", "record_from_recording"]

DerivativeMethod = Literal["butterworth", "savgol", "svf"]
#: Units a time column may be given in, with their length in seconds.
TIME_UNITS: dict[str, float] = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "min": 60.0, "h": 3600.0}


@dataclass(frozen=True)
class DerivativeSettings:
    """How missing derivatives are obtained (see the module docs).

    Parameters
    ----------
    method : {"butterworth", "savgol", "svf"} or None
        None: the file's own columns; when a derivative is missing, ``svf`` for a model
        affine in its parameters and ``butterworth`` for one that is not (the filtered
        regression exists only for an affine model). With an offline method, the
        regressed derivatives are computed even when the file has a column for them (the
        user asked for filtered derivatives, not the raw column).
    cutoff_hz : float, optional
        Butterworth cut-off in Hz (default a tenth of the sampling rate).
    butterworth_order : int
        Butterworth order.
    svf_cutoff : float, optional
        State-variable-filter pole in rad/s (default ``0.05 / Ts``: the filtered regression
        is exact up to $O((\\omega T_s)^2)$, a 0.13 % bias at 0.13, 3 % at 0.63).
    svf_order : int
        State-variable-filter order (>= 2 for first derivatives).
    window : int, optional
        Savitzky-Golay window in samples (odd; default 21).
    filter_all : bool
        With an offline method, pass *every* signal of the regression (states, inputs,
        measured outputs) through the same low-pass as the differentiated one (default).
        A derivative filtered while its regressors are not disagrees with them at every
        step, which biases the estimate (14 % on R/L of a DC motor driven by voltage steps;
        ``tests/test_assemble.py``); a linear filter applied to both sides keeps the
        regression exact. False differentiates only, as the published EMPS recipe does.
    """

    method: DerivativeMethod | None = None
    cutoff_hz: float | None = None
    butterworth_order: int = 4
    svf_cutoff: float | None = None
    svf_order: int = 2
    window: int | None = None
    filter_all: bool = True


class FilteredRegression:
    r"""The derivative-free regression $F[A]\,\theta = sF[x] - F[b]$.

    Every regressor column $A_{ij}(x, u)$, the known part $b_i(x, u)$ and
    each regressed state $x_i$ go through the *same* linear time-invariant filter
    $F$ (a [`StateVariableFilter`][hopfield_id.data.StateVariableFilter]), so the
    regression holds exactly up to the filter's start-up transient, with no measured
    derivative. Whole records go through `samples` (`filter_inputs`, the filter, then
    `from_outputs`); a stream takes the same maths one sample at a time in one compiled
    call (``hopfield_id.data._filtered_step.FilteredStep``).

    Raises
    ------
    SettingError
        The filter's order is below 2, or the regressor itself uses a measured
        derivative (then no filter can remove it).
    """

    def __init__(self, model: GrayBoxModel, svf: StateVariableFilter) -> None:
        if svf.order < 2:
            raise SettingError(
                "the state-variable filter must have order >= 2 to give the first "
                f"derivative of the regressed states; got order {svf.order}")
        outputs = [r for r in model.regressed if r not in model.states]
        if outputs:
            raise SettingError(
                f"model {model.name!r} regresses the output equation(s) "
                f"{', '.join(outputs)}; the derivative-free (filtered) regression needs "
                "state equations: measure the derivatives or compute them (butterworth, "
                "savgol)")
        reg = model.linear_regression()
        measured = list(model.measured_derivatives)
        used = {str(s) for s in reg.A_symbolic.free_symbols | reg.b_symbolic.free_symbols}
        bad = sorted(used & set(measured))
        if bad:
            raise SettingError(
                f"model {model.name!r}: the regressor uses the derivative(s) "
                f"{', '.join(bad)}; the derivative-free path needs A and b to depend on "
                "states and inputs only")
        self.model = model
        self.svf = svf
        self.regression = reg
        self.measured_derivatives = tuple(measured)
        self._zero = [model.signals.index(d) for d in measured]
        self._states = [model.signals.index(s) for s in model.regressed]

    @property
    def required(self) -> tuple[str, ...]:
        """The signals the filtered regression needs (no measured derivatives)."""
        return tuple(s for s in self.model.signals if s not in self.measured_derivatives)

    @property
    def warmup(self) -> int:
        """Samples until the start-up transient has decayed: five time constants per pole,
        $\\lceil 5k/(\\omega T_s)\\rceil$."""
        svf = self.svf
        return math.ceil(5 * svf.order / (svf.cutoff * svf.sample_period))

    def filter_inputs(self, Z: np.ndarray) -> np.ndarray:
        """The columns fed to the filter for signal rows ``Z`` (N, p): the regressed states,
        the entries of $A$ and $-b$, shape (N, m + m n + m)."""
        raw = np.array(Z, dtype=float, copy=True)
        raw[:, self._zero] = 0.0
        out = self.regression.compiled(raw)
        mn = self.regression.m * self.regression.n
        # With the derivative set to zero, y = d - b evaluates to -b.
        return np.column_stack([Z[:, self._states], out[:, :mn], -out[:, mn:]])

    def from_outputs(self, filtered: np.ndarray) -> RegressionSamples:
        """Regression samples from filter outputs of shape (N, m + m n + m, order)."""
        m, n = self.regression.m, self.regression.n
        mn = m * n
        A = np.ascontiguousarray(filtered[:, m:m + mn, 0].reshape(-1, m, n))
        y = np.ascontiguousarray(filtered[:, :m, 1] - filtered[:, m + mn:, 0])
        return RegressionSamples(A=A, y=y)

    def samples(self, Z: np.ndarray) -> RegressionSamples:
        """The filtered regression of a whole record, the filter started at its first
        sample (as the streaming path starts)."""
        values = self.filter_inputs(Z)
        return self.from_outputs(self.svf.filter(values, initial=values[0]))


def derivative_chains(model: GrayBoxModel, available: set[str], column: Mapping[str, str],
                      compute: set[str]) -> dict[str, tuple[str, int]]:
    """For each signal to differentiate (no file column, or in ``compute``) that is a
    repeated derivative of a measured state: its root state and the derivative order
    (``qddot -> ("q", 2)``)."""
    parent = {model.derivative_names[s]: s for s in model.states}
    chains: dict[str, tuple[str, int]] = {}
    for name in model.signals:
        if (column[name] in available and name not in compute) or name not in parent:
            continue
        k, root = 1, parent[name]
        while root in parent and column.get(root, root) not in available:
            root = parent[root]
            k += 1
        if column.get(root, root) in available:
            chains[name] = (root, k)
    return chains


def record_from_file(
    model: GrayBoxModel,
    path: str | Path,
    *,
    channels: Mapping[str, str] | None = None,
    time: str | None = "t",
    sample_period: float | None = None,
    nan_policy: NanPolicy = "error",
    sampling_rtol: float = SAMPLING_RTOL,
    resample: Resample | None = None,
    derivatives: DerivativeSettings | None = None,
    time_unit: str = "s",
) -> Record:
    """The measured record of ``model`` in a data file.

    Parameters
    ----------
    model : GrayBoxModel
        Any model; when it is affine in its parameters the record carries its regression
        samples (the regression family's input), otherwise only the signals.
    path : str or Path
        A ``.csv``, ``.parquet`` or ``.mat`` recording.
    channels : mapping of str to str, optional
        Model signal -> file column, for signals whose column has another name.
    time, sample_period, nan_policy, sampling_rtol, resample
        See [`load_recording`][hopfield_id.data.load_recording].
    derivatives : DerivativeSettings, optional
        How missing derivatives are obtained (default: see
        [`DerivativeSettings`][hopfield_id.data.assemble.DerivativeSettings]).
    time_unit : {"s", "ms", "us", "min", "h"}
        Unit of the time column (and of ``sample_period``); converted to seconds, the unit
        of every model. When the file also has a measured derivative of a state, the two
        are checked against each other, so a time column in milliseconds read as seconds
        is reported instead of giving estimates pinned to the box.

    Returns
    -------
    Record
        ``info`` says how each signal was obtained; ``warmup`` is the filter's start-up
        (its samples carry zero regressors: no information, nothing is learnt from them).

    Raises
    ------
    DataError
        A model signal has no column (the message lists the file's columns), or a
        derivative cannot be computed from any measured state.
    """
    settings = derivatives or DerivativeSettings()
    if time_unit not in TIME_UNITS:
        raise SettingError(f"time unit must be one of {', '.join(TIME_UNITS)}; "
                           f"got {time_unit!r}")
    channels = dict(channels or {})
    file_columns = [c for c in column_names(path) if c != time]
    plan = _plan(model, set(file_columns), channels, settings, str(path), file_columns)
    mapping = {plan.column[s]: s for s in plan.direct}
    unit = TIME_UNITS[time_unit]
    rec = load_recording(path, time=time, sample_period=sample_period, nan_policy=nan_policy,
                         channels=list(mapping), sampling_rtol=sampling_rtol,
                         resample=resample).select(mapping)
    if unit != 1.0:
        rec = rec.rescaled_time(unit)
    _check_time_scale(model, rec, plan.column, path, time_unit)
    return _assemble(model, rec, plan, settings, str(path))


def record_from_recording(
    model: GrayBoxModel,
    recording: Recording,
    *,
    channels: Mapping[str, str] | None = None,
    derivatives: DerivativeSettings | None = None,
) -> Record:
    """[`record_from_file`][hopfield_id.data.assemble.record_from_file] for an already loaded
    [`Recording`][hopfield_id.data.Recording]
    (its channels play the file's columns)."""
    settings = derivatives or DerivativeSettings()
    names = list(recording.channels)
    plan = _plan(model, set(names), dict(channels or {}), settings, recording.source, names)
    mapping = {plan.column[s]: s for s in plan.direct}
    return _assemble(model, recording.select(mapping), plan, settings, recording.source)


@dataclass(frozen=True)
class _Plan:
    """Which model signals come straight from columns, which are differentiated."""

    column: dict[str, str]
    direct: list[str]
    chains: dict[str, tuple[str, int]]
    method: str | None


def _plan(model: GrayBoxModel, available: set[str], channels: Mapping[str, str],
          settings: DerivativeSettings, source: str, file_columns: list[str]) -> _Plan:
    unknown = sorted(set(channels) - set(model.signals))
    if unknown:
        raise SettingError(
            f"channels name unknown model signal(s) {', '.join(unknown)}; model "
            f"{model.name!r} has signals {', '.join(model.signals)}")
    column = {s: channels.get(s, s) for s in model.signals}
    by_column: dict[str, list[str]] = {}
    for s, c in column.items():
        by_column.setdefault(c, []).append(s)
    shared = {c: ss for c, ss in by_column.items() if len(ss) > 1}
    if shared:
        c, ss = next(iter(shared.items()))
        raise SettingError(
            f"model signals {', '.join(map(repr, ss))} all read file column {c!r}; each signal "
            "needs its own column (check the channel map and the model file's [channels])")
    derivs = model.measured_derivatives
    missing_derivs = [d for d in derivs if column[d] not in available]
    method = settings.method
    if method is None and missing_derivs:
        # The state-variable filter filters the regressor, which only an affine model has;
        # the estimators of the other models take the signals, so they get differentiated
        # ones.
        method = "svf" if model.is_affine else "butterworth"
    computed = set(derivs)
    offline = method in ("butterworth", "savgol")
    chains = derivative_chains(model, available, column, computed) if offline else {}
    if offline:
        lost = sorted(computed - set(chains))
        if lost:
            raise DataError(
                f"{source}: cannot compute {', '.join(lost)} with derivatives {method!r}: "
                "no state it is a derivative of has a column in the file")
    direct = [s for s in model.signals if s not in chains and not (method and s in derivs)]
    absent = [s for s in direct if column[s] not in available]
    if absent:
        raise DataError(
            f"{source}: no column for model signal(s) "
            f"{', '.join(f'{s!r} (column {column[s]!r})' for s in absent)}; available "
            f"columns: {', '.join(map(repr, file_columns)) or '(none)'}; map a signal to a "
            "column" + ("" if method else " or compute the derivatives"))
    return _Plan(column=column, direct=direct, chains=chains, method=method)


def _assemble(model: GrayBoxModel, rec: Recording, plan: _Plan, settings: DerivativeSettings,
              source: str) -> Record:
    """The record from the selected, renamed recording: derivatives, filters, samples."""
    path = source
    chains, method = plan.chains, plan.method
    offline = method in ("butterworth", "savgol")
    ts = rec.sample_period
    Z = np.zeros((rec.n_samples, len(model.signals)))
    for j, s in enumerate(model.signals):
        if s in rec.channels:
            Z[:, j] = rec.channel(s)
    info: dict[str, Any] = {"derivatives": method or "measured", "sample_period": ts,
                            "source": source}
    warmup = 0
    if offline:
        _differentiate(Z, model, rec, chains, method, settings, ts, info)
        if settings.filter_all:
            _low_pass_all(Z, model, chains, method, settings, ts)
            info["filtered_signals"] = [s for s in model.signals if s not in chains]
    _refuse_nonfinite(model, Z, rec.time, info, path)
    if offline:
        samples = model.linear_regression().samples(Z) if model.is_affine else None
    elif method == "svf":
        if not model.is_affine:
            raise DataError(
                f"{path}: model {model.name!r} is not affine in its parameters, so the "
                "derivative-free (state-variable filter) regression does not exist; give "
                "the derivative columns or compute them with ",
                Arg("derivatives.method", "butterworth", "savgol"))
        cutoff = settings.svf_cutoff if settings.svf_cutoff is not None else 0.05 / ts
        svf = StateVariableFilter(order=settings.svf_order, cutoff=cutoff, sample_period=ts)
        filtered = FilteredRegression(model, svf)
        info.update(cutoff_rad_s=cutoff, order=settings.svf_order)
        samples = filtered.samples(Z)
        # The filter starts at rest: its output is not a valid regression until the
        # start-up transient has decayed. Zero samples carry no information.
        warmup = min(samples.A.shape[0], filtered.warmup)
        samples.A[:warmup] = 0.0
        samples.y[:warmup] = 0.0
        info["warmup_samples"] = warmup
    else:
        samples = model.linear_regression().samples(Z) if model.is_affine else None
    return Record(model=model, t=np.array(rec.time), signals=Z, sample_period=ts,
                  regression=samples, warmup=warmup, info=info)


def _refuse_nonfinite(model: GrayBoxModel, Z: np.ndarray, t: np.ndarray,
                      info: Mapping[str, Any], source: str) -> None:
    """Refuse a record on which a part of the model's regression that no parameter can
    change is NaN or infinite (a square root of a negative level), naming the
    sub-expression, the sample and the signal values: an estimator would only report a
    non-finite value at that sample."""
    found = first_nonfinite_sample(model, Z)
    if found is None:
        return
    k = found.sample
    given = ", ".join(f"{name} = {value:.6g}" for name, value in found.arguments)
    processed = {*info.get("filtered_signals", ()), *info.get("differentiated", {})}
    touched = [n for n, _ in found.arguments if n in processed]
    parts: list[str | Arg] = [
        f"{source}: at sample {k} (t = {float(t[k]):.6g} s), {found.expression} = "
        f"{found.value}" + (f" for {given}" if given else "")]
    if touched:
        # A zero-phase low-pass overshoots near a limit: a level that never goes below
        # zero in the file can after filtering.
        parts += [f" ({', '.join(touched)} as filtered by ",
                  Arg("derivatives.method", info.get("derivatives")), ")"]
    parts.append(
        f", in {found.entry}; the data leave the domain of the equation there: repair or "
        "drop those samples, or write the equation so that it is defined for such values")
    if found.expression.startswith("sqrt(") and len(found.arguments) == 1:
        name = found.arguments[0][0]
        if found.expression == f"sqrt({name})":
            parts.append(f" (e.g. sqrt(max({name}, 0)))")
    raise DataError(*parts)


def _differentiate(Z: np.ndarray, model: GrayBoxModel, rec: Any,
                   chains: dict[str, tuple[str, int]], method: str,
                   settings: DerivativeSettings, ts: float, info: dict[str, Any]) -> None:
    """Fill the columns of ``Z`` that are derivatives of a measured root, differentiating
    each root once to the highest order needed."""
    roots: dict[str, int] = {}
    for root, order_needed in chains.values():
        roots[root] = max(roots.get(root, 0), order_needed)
    computed: dict[tuple[str, int], np.ndarray] = {}
    for root, k in roots.items():
        x = rec.channel(root)
        if method == "butterworth":
            cutoff = settings.cutoff_hz if settings.cutoff_hz is not None else 0.1 / ts
            out = butterworth_derivatives(x, ts, cutoff=cutoff,
                                          order=settings.butterworth_order, n_derivatives=k)
            info.update(cutoff_hz=cutoff, order=settings.butterworth_order)
        else:
            window = settings.window or 21
            out = savgol_derivatives(x, ts, window=window, polyorder=max(3, k + 1),
                                     n_derivatives=k)
            info.update(window=window, polyorder=max(3, k + 1))
        for j in range(1, k + 1):
            computed[(root, j)] = out[j]
    for name, (root, k) in chains.items():
        Z[:, model.signals.index(name)] = computed[(root, k)]
    info["differentiated"] = {name: {"of": root, "order": k}
                              for name, (root, k) in chains.items()}


def _low_pass_all(Z: np.ndarray, model: GrayBoxModel, chains: dict[str, tuple[str, int]],
                  method: str, settings: DerivativeSettings, ts: float) -> None:
    """Pass every signal that was not differentiated through the same low-pass (zero-phase
    Butterworth, or the Savitzky-Golay smoother), so both sides of the regression are
    filtered alike."""
    for j, s in enumerate(model.signals):
        if s in chains:
            continue
        if method == "butterworth":
            cutoff = settings.cutoff_hz if settings.cutoff_hz is not None else 0.1 / ts
            Z[:, j] = butterworth_derivatives(Z[:, j], ts, cutoff=cutoff,
                                              order=settings.butterworth_order,
                                              n_derivatives=0)[0]
        else:
            window = settings.window or 21
            k = max(chains.values(), key=lambda c: c[1], default=("", 1))[1]
            Z[:, j] = savgol_derivatives(Z[:, j], ts, window=window, polyorder=max(3, k + 1),
                                         n_derivatives=0)[0]


# A measured derivative agrees with the finite difference of its state within this factor
# when the time unit is right; the smallest ratio between two time units is 60 (min/s), so
# any unit slip lands far outside it.
_TIME_SCALE_TOLERANCE = 5.0
# A scale this close (as a factor) to the ratio of two time units is read as that unit slip;
# the two nearest ratios (1000 and 3600) are a factor 3.6 apart, so 1.5 names at most one.
_UNIT_RATIO_TOLERANCE = 1.5


def _time_scale(t: np.ndarray, x: np.ndarray, xd: np.ndarray) -> tuple[float, float] | None:
    """Least-squares scale between the increments of a state and of its measured derivative.

    Parameters
    ----------
    t : ndarray
        Sample times, in the unit under test.
    x, xd : ndarray
        A state and its measured derivative at ``t``.

    Returns
    -------
    tuple of float or None
        ``(c, se)``: the ``c`` minimising ``sum((dx - c * ix)**2)`` over the record and its
        standard error, where ``dx`` are the increments of ``x`` over consecutive windows
        and ``ix`` the trapezoidal integrals of ``xd`` over the same windows; ``c`` is 1
        when the time unit is right, ``1/1000`` for milliseconds read as seconds.
        None when the record cannot tell (fewer than three finite windows, or a
        derivative that integrates to zero). ``c`` or ``se`` may be non-finite when the
        arithmetic fails (time steps of 5e-324 s): the caller must refuse that.

    Notes
    -----
    Measurement noise in ``x`` dominates its one-sample difference, so a ratio of RMS
    values (finite difference over derivative) is inflated by the noise and not by the
    unit. The least-squares ``c`` is not: the noise of ``x`` is uncorrelated with ``xd``,
    so it adds variance to ``c`` (reported as ``se``) but no bias. Noise in ``xd`` only
    shrinks ``c`` towards 0 by ``SNR / (1 + SNR)``, a factor 2 even at 0 dB, far from any
    unit ratio. The windows are about 1/64 of the record rather than one sample: the
    increment grows with the window while the noise of its two end points does not, so
    the variance falls, and disjoint windows keep the residuals independent, so ``se`` is
    honest. The trapezoidal integral of a sampled derivative is exact to O(dt**2) whatever
    the window, so a long window adds no bias.
    """
    n = t.size
    if n < 4:
        return None
    with np.errstate(all="ignore"):  # a failed computation is reported by the caller
        return _scale_of(t, x, xd, n)


def _scale_of(t: np.ndarray, x: np.ndarray, xd: np.ndarray, n: int
              ) -> tuple[float, float] | None:
    m = max(1, (n - 1) // 64)
    steps = 0.5 * (xd[1:] + xd[:-1]) * np.diff(t)
    edges = np.arange(0, n - 1 - m + 1, m)
    ix = np.add.reduceat(steps, edges)[: edges.size]
    # The last window may be short (reduceat runs to the end); its integral still matches
    # the increment to its end.
    ends = np.minimum(edges + m, n - 1)
    dx = x[ends] - x[edges]
    ok = np.isfinite(dx) & np.isfinite(ix)
    dx, ix = dx[ok], ix[ok]
    # Scaled by the largest integral so that the sums neither overflow nor underflow.
    peak = float(np.max(np.abs(ix))) if ix.size else 0.0
    if ix.size < 3 or peak == 0.0:
        return None
    if not np.isfinite(peak):
        return math.nan, math.nan
    r = ix / peak
    sxx = float(np.dot(r, r))
    c = float(np.dot(r, dx / peak)) / sxx
    resid = dx / peak - c * r
    se = float(np.sqrt(np.dot(resid, resid) / (r.size - 1) / sxx))
    return c, se


def _check_time_scale(model: GrayBoxModel, rec: Any, column: Mapping[str, str],
                      path: str | Path, time_unit: str) -> None:
    """Where the file measures a state and its derivative, the least-squares scale between
    their increments (`_time_scale`) must be about 1: a factor near 1000 means the time
    column is in milliseconds, not in ``time_unit``."""
    for s in model.states:
        d = model.derivative_names[s]
        if s not in rec.channels or d not in rec.channels:
            continue
        scale = _time_scale(rec.time, rec.channel(s), rec.channel(d))
        if scale is None:
            continue  # too short, or a derivative integrating to zero: nothing to compare
        c, se = scale
        if not (math.isfinite(c) and math.isfinite(se)):
            # Fail closed: a comparison that cannot be computed proves nothing.
            raise DataError(
                f"{path}: the time column cannot be checked against the measured "
                f"derivative {column[d]!r}: the scale between the increments of "
                f"{column[s]!r} and its integral over time is {c!r} (the smallest time "
                f"step, {float(np.min(np.diff(rec.time))):.3g} {time_unit}, is beyond the "
                "float range of the check); check the time column and its unit")
        # Consistent with 1 within the noise (a short or quiet record cannot tell), or
        # within the tolerance: nothing to say. Written so that NaN fails both tests.
        if abs(c - 1.0) <= 4.0 * se or 1.0 / _TIME_SCALE_TOLERANCE < c < _TIME_SCALE_TOLERANCE:
            continue
        where = (f"{path}: the time column does not match the measured derivative: the "
                 f"increments of column {column[s]!r} are {c:.3g} times those of column "
                 f"{column[d]!r} integrated over time in {time_unit!r}")
        # The unit the time column would have to be in for c to be 1; only units other
        # than the one in use are candidates, so the advice can never be the unit given.
        others = [u for u in TIME_UNITS if u != time_unit]
        guess = min(others, key=lambda u: abs(np.log(
            TIME_UNITS[u] / (abs(c) * TIME_UNITS[time_unit]))))
        miss = abs(np.log(TIME_UNITS[guess] / (abs(c) * TIME_UNITS[time_unit])))
        if c > 0 and miss <= np.log(_UNIT_RATIO_TOLERANCE):
            raise DataError(f"{where}; the time looks like it is in {guess!r}, not "
                            f"{time_unit!r}; ", Arg("time_unit", guess, verb=True))
        raise DataError(f"{where}; no time unit explains a factor {c:.3g}: check that the "
                        f"two columns are the state and its derivative, in matching units")
