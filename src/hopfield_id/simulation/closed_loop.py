r"""The estimator inside a sampled feedback loop:
[`simulate_closed_loop`][hopfield_id.simulation.closed_loop.simulate_closed_loop].

Open loop (``simulate_plant -> measure -> replay``) the plant never sees the estimates,
so it is integrated once and every estimator replays the same record. Closed loop the
input depends on the estimate, so plant, measurement, estimator and controller advance
together, one sample at a time, as on a digital controller:

at each sample $t_k = k T_s$

1. the measured states $\tilde x_k = x(t_k) + n_k$ are read (noise from
   [`draw_noise`][hopfield_id.simulation.measure.draw_noise], the project's one convention);
2. the controller computes $u_k$ from the reference, $\tilde x_k$ and the
   estimate available at $t_k$ ($\hat\theta_k$, before sample $k$ is
   used, the row-$k$ convention of every ``run``); actuator limits clip it;
3. the measured signals of the model (states, the applied input, the measured
   derivatives $f(x_k, u_k, \theta(t_k))$ plus noise) form a row of the
   [`Record`][hopfield_id.data.Record]; the model's compiled regression
   (``model.linear_regression()``) turns it into $(A_k, y_k)$, and the estimator
   takes its ``update(state, A_k, y_k, T_s)`` (signal-family estimators get the row);
4. the plant is integrated from $t_k$ to $t_{k+1}$ with $u_k$ held
   (zero-order hold): classical Runge-Kutta 4 with ``substeps`` steps per sample
   (global error $O((T_s/\text{substeps})^4)$, fitted slope 4 in
   ``tests/test_closed_loop.py``), sub-steps split at the true parameters' breakpoints.

Nothing here re-implements a step: the estimator's ``update`` is the compiled step of
``run``, so replaying `ClosedLoopResult.record` through the same estimator gives
the loop's estimates again (tested to the bit), and noise comes from ``draw_noise``.

The loop itself is Python: per sample it costs a few microseconds on top of the
estimator's step, the controller and one compiled call for the plant
(``benchmarks/closed_loop_bench.py``); a compiled loop would save little while tying
controllers to Numba.

Controllers and plants are on two small interfaces,
[`AbstractController`][hopfield_id.simulation.closed_loop.AbstractController] and
[`AbstractPlant`][hopfield_id.simulation.closed_loop.AbstractPlant], so a robot computed-torque
controller or a robot plant fit the
same loop: a controller maps ``(state, t, measured states, estimate, dt)`` to
``(input, new state)``.
"""

from __future__ import annotations

import abc
import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
import pandas as pd

from ..data.record import Record
from ..errors import DataError, SettingError
from ..estimators.base import AbstractEstimator, AbstractSignalEstimator, EstimatorRun
from ..model.graybox import GrayBoxModel, LinearRegression, RegressionSamples
from ..signals import breakpoints_of
from ._rk4 import advance_for
from .measure import draw_noise
from .plant import SignalLike, sample_times
from .results import output_names, predicted_outputs, warn_if_outside_boxes

__all__ = [
    "AbstractController",
    "AbstractPlant",
    "AbstractSampledPlant",
    "ClosedLoopResult",
    "GrayBoxPlant",
    "ModelSignalNames",
    "simulate_closed_loop",
]

Estimator = AbstractEstimator | AbstractSignalEstimator

#: Fraction of a sub-step by which the stage times of its end points stay inside it, so
#: a parameter jump on a sub-step edge is integrated exactly (as in ``_fused``).
_EDGE = 1e-9


# -- interfaces ---------------------------------------------------------------------------


class AbstractController(abc.ABC):
    r"""A digital controller with an explicit state.

    At each sample the loop calls
    [`command`][hopfield_id.simulation.closed_loop.AbstractController.command] with the controller's
    state, the time,
    the measured states and the estimate available then; it returns the input to hold
    until the next sample and the controller's next state (an adaptive controller keeps
    its own parameter estimate there; a static law returns its empty state unchanged).
    Implementations are immutable: all that changes is the state they return.
    """

    #: Name used in results (a dataclass controller takes None for its default name and
    #: replaces it while it is built).
    label: str | None

    @property
    @abc.abstractmethod
    def state_names(self) -> tuple[str, ...]:
        """The plant states the controller reads, in the plant's order."""

    @property
    @abc.abstractmethod
    def input_names(self) -> tuple[str, ...]:
        """The plant inputs the controller writes."""

    @property
    @abc.abstractmethod
    def tracked(self) -> tuple[str, ...]:
        """The states that follow the reference (tracking errors are reported for these)."""

    @property
    @abc.abstractmethod
    def needs_estimate(self) -> bool:
        """Whether [`command`][hopfield_id.simulation.closed_loop.AbstractController.command] uses
        the loop's estimate (certainty equivalence)."""

    @abc.abstractmethod
    def reference(self, t: float | np.ndarray) -> np.ndarray:
        """Desired values of
        [`tracked`][hopfield_id.simulation.closed_loop.AbstractController.tracked] at ``t``: shape
        ``(len(tracked),)`` for a
        scalar, ``(T, len(tracked))`` for an array of T times."""

    @abc.abstractmethod
    def init(self) -> np.ndarray:
        """Initial controller state (a 1-D float array, possibly empty)."""

    @abc.abstractmethod
    def command(self, state: np.ndarray, t: float, x: np.ndarray,
                theta_hat: np.ndarray | None, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Input at sample time ``t`` and the next controller state.

        Parameters
        ----------
        state : ndarray
            Controller state (not modified).
        t : float
            Sample time.
        x : ndarray, shape (len(state_names),)
            Measured states.
        theta_hat : ndarray or None
            The estimate available at ``t`` (None when the loop runs no estimator).
        dt : float
            Sample period: the input is held that long, and an adaptation law advances
            its state by it.
        """

    def estimate(self, state: np.ndarray) -> np.ndarray | None:
        """The controller's own parameter estimate in the model's parameters (direct
        adaptive controllers), or None."""
        return None

    def fixed_parameters(self) -> np.ndarray | None:
        """The parameters a controller on fixed values commands with (a robot's full
        parameters), or None (an estimate, a schedule or no model). A simulator compares
        them with its plant's to name a mismatch when the loop is lost."""
        return None

    def describe(self) -> dict[str, Any]:
        """Settings, JSON-serialisable (default: the dataclass fields)."""
        if dataclasses.is_dataclass(self):
            out: dict[str, Any] = {"controller": type(self).__name__}
            for f in dataclasses.fields(self):
                v = getattr(self, f.name)
                if isinstance(v, np.ndarray):
                    v = v.tolist()
                elif hasattr(v, "describe"):
                    v = v.describe()
                elif not isinstance(v, (int, float, str, bool, type(None), list, tuple)):
                    v = repr(v)
                out[f.name] = v
            return out
        return {"controller": type(self).__name__}


class AbstractSampledPlant(abc.ABC):
    """A plant bound to the sample times of one run (made by
    [`AbstractPlant.sample`][hopfield_id.simulation.closed_loop.AbstractPlant.sample]).

    Attributes
    ----------
    theta : ndarray (N, n)
        True parameters at the samples.
    """

    theta: np.ndarray

    @abc.abstractmethod
    def signals(self, k: int, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Noise-free measured signals at sample ``k`` (columns ``model.signals``) for the
        state ``x`` and the applied input ``u``."""

    @abc.abstractmethod
    def advance(self, k: int, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The state at sample ``k + 1`` from ``x`` at sample ``k`` with ``u`` held."""


class ModelSignalNames:
    """``state_names`` and ``input_names`` read from ``self.model`` (a plant, or a
    controller that reads every state and writes every input of its model)."""

    model: Any

    @property
    def state_names(self) -> tuple[str, ...]:
        """The model's states, in the order of ``x``."""
        return tuple(self.model.states)

    @property
    def input_names(self) -> tuple[str, ...]:
        """The model's inputs, in the order of ``u``."""
        return tuple(self.model.inputs)


class AbstractPlant(ModelSignalNames, abc.ABC):
    """The true system of a closed loop: dynamics, true parameters, integrator.

    Attributes
    ----------
    model : GrayBoxModel or a model with the same regression interface
        Names of the states, inputs, signals and parameters; its compiled regression
        builds what regression estimators see.
    """

    model: Any

    @abc.abstractmethod
    def sample(self, t: np.ndarray) -> AbstractSampledPlant:
        """Bind the plant to the sample times ``t`` (precompute what the run needs)."""

    @abc.abstractmethod
    def regression_sample(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """The regression sample ``(A (m, n), y (m,))`` of one measured row ``z``, or None
        when the model is not affine in its parameters."""

    def describe(self) -> dict[str, Any]:
        """Settings, JSON-serialisable."""
        return {"plant": type(self).__name__, "model": getattr(self.model, "name", "")}


# -- the gray-box plant ------------------------------------------------------------------


def _signal_sources(model: GrayBoxModel) -> np.ndarray:
    """Index of every measured signal in ``concatenate((x, u, xdot))``."""
    ns, ni = len(model.states), len(model.inputs)
    derivative_of = {d: i for i, d in enumerate(model.derivative_names[s]
                                                 for s in model.states)}
    idx = []
    for name in model.signals:
        if name in model.states:
            idx.append(model.states.index(name))
        elif name in model.inputs:
            idx.append(ns + model.inputs.index(name))
        else:
            idx.append(ns + ni + derivative_of[name])
    return np.array(idx, dtype=np.int64)


def _vector_values(signal: SignalLike, t: np.ndarray, width: int, what: str) -> np.ndarray:
    v = np.asarray(signal(t), dtype=float).reshape(t.size, -1)
    if v.shape[1] != width:
        raise SettingError(f"{what} must return {width} values per time; got {v.shape[1]}")
    if not np.all(np.isfinite(v)):
        raise SettingError(f"{what} returned a non-finite value")
    return np.ascontiguousarray(v)


@dataclass(frozen=True, eq=False)
class _SampledGrayBox(AbstractSampledPlant):
    rhs: Any
    advance_fn: Any
    sources: np.ndarray
    theta: np.ndarray
    h: np.ndarray
    stage_theta: np.ndarray
    first: np.ndarray  # first sub-step of each sample interval (length N)
    arg: np.ndarray = field(repr=False)
    f: np.ndarray = field(repr=False)
    xu: np.ndarray = field(repr=False)

    def signals(self, k: int, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        ns, ni = x.shape[0], u.shape[0]
        arg = self.arg
        arg[:ns] = x
        arg[ns:ns + ni] = u
        arg[ns + ni:] = self.theta[k]
        self.rhs(arg, self.f)
        xu = self.xu
        xu[:ns] = x
        xu[ns:ns + ni] = u
        xu[ns + ni:] = self.f
        return xu[self.sources]

    def advance(self, k: int, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        out = np.empty_like(x)
        self.advance_fn(x, u, self.h, self.stage_theta, int(self.first[k]),
                        int(self.first[k + 1]), out)
        return out


@dataclass(frozen=True, eq=False)
class GrayBoxPlant(AbstractPlant):
    r"""A [`GrayBoxModel`][hopfield_id.model.GrayBoxModel] with true parameters
    $\theta(t)$, integrated by classical RK4 with the input held between samples.

    Parameters
    ----------
    model : GrayBoxModel
    theta : Signal or callable
        ``theta(t)`` returns the true parameters (vectorised over an array of times).
        Its declared breakpoints split the RK4 sub-steps, so a jump is integrated
        exactly.
    substeps : int
        RK4 steps per sample period (>= 1). No default: it sets the plant's accuracy,
        global error $O((T_s/\text{substeps})^4)$.

    Examples
    --------
    >>> import numpy as np
    >>> from hopfield_id.model import get_model
    >>> from hopfield_id.signals import PiecewiseConstant
    >>> plant = GrayBoxPlant(get_model("manipulator"),
    ...                      theta=PiecewiseConstant((), ((-9.81, -1.0, 1.0),)), substeps=4)
    >>> x1 = plant.step([0.1, 0.0], [0.0], 0.0, 1e-3)   # one held sample
    >>> bool(abs(x1[1] - (-9.81 * np.sin(0.1) * 1e-3)) < 1e-6)
    True
    """

    model: GrayBoxModel
    theta: SignalLike
    substeps: int

    def __post_init__(self) -> None:
        if not isinstance(self.model, GrayBoxModel):
            raise SettingError(f"model must be a GrayBoxModel, got {type(self.model).__name__}")
        if not callable(self.theta):
            raise SettingError(f"theta must be a callable theta(t), got {self.theta!r}")
        s = self.substeps
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 1:
            raise SettingError(f"substeps must be an integer >= 1, got {s!r}")
        object.__setattr__(self, "substeps", int(s))

    def _grid(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Sub-step edges (sample times included exactly) and each sample's first sub-step."""
        S = self.substeps
        h = np.diff(t)
        edges = (t[:-1, None] + h[:, None] * (np.arange(S)[None, :] / S)).ravel()
        edges = np.append(edges, t[-1])
        hs = np.min(h) / S if h.size else 0.0
        extra = []
        for b in breakpoints_of(self.theta):
            if t[0] < b < t[-1]:
                j = np.searchsorted(edges, b)
                if min(abs(edges[j] - b), abs(b - edges[j - 1])) > _EDGE * hs:
                    extra.append(b)
        if extra:
            edges = np.sort(np.concatenate([edges, extra]))
        first = np.searchsorted(edges, t)
        return edges, first

    def sample(self, t: np.ndarray) -> AbstractSampledPlant:
        """Precompute the sub-step grid and the true parameters on its stage times."""
        t = np.asarray(t, dtype=float)
        if t.ndim != 1 or t.size < 1 or np.any(np.diff(t) <= 0):
            raise SettingError("sample times must be a 1-D increasing array")
        model = self.model
        n = model.n_parameters
        edges, first = self._grid(t)
        a, b = edges[:-1], edges[1:]
        h = np.ascontiguousarray(b - a)
        stage_t = np.stack([a + _EDGE * h, 0.5 * (a + b), b - _EDGE * h], axis=1)
        stage = _vector_values(self.theta, stage_t.ravel(), n, "theta(t)").reshape(-1, 3, n)
        theta_k = _vector_values(self.theta, t, n, "theta(t)")
        ns, ni = len(model.states), len(model.inputs)
        return _SampledGrayBox(
            rhs=model.rhs.scalar, advance_fn=advance_for(model.rhs.scalar),
            sources=_signal_sources(model), theta=theta_k, h=h,
            stage_theta=np.ascontiguousarray(stage), first=first,
            arg=np.empty(ns + ni + n), f=np.empty(ns), xu=np.empty(2 * ns + ni))

    @cached_property
    def _regression(self) -> LinearRegression | None:
        # Extracting the regression is symbolic work: once per plant, never per sample.
        return self.model.linear_regression() if self.model.is_affine else None

    def regression_sample(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """``(A_k, y_k)`` from the model's compiled regression (the same expressions
        [`samples`][hopfield_id.model.LinearRegression.samples] evaluates on a record), or
        None for a model not affine in its parameters."""
        reg = self._regression
        if reg is None:
            return None
        out = np.empty(reg.m * reg.n + reg.m)
        reg.compiled.scalar(z, out)
        return out[: reg.m * reg.n].reshape(reg.m, reg.n), out[reg.m * reg.n:]

    def step(self, x: Any, u: Any, t0: float, t1: float) -> np.ndarray:
        """The state at ``t1`` from ``x`` at ``t0`` with the input ``u`` held (one sample
        interval; the same sub-steps
        [`simulate_closed_loop`][hopfield_id.simulation.closed_loop.simulate_closed_loop] takes)."""
        x = np.asarray(x, dtype=float).reshape(-1)
        u = np.asarray(u, dtype=float).reshape(-1)
        if x.shape != (len(self.model.states),) or u.shape != (len(self.model.inputs),):
            raise SettingError(f"x must have {len(self.model.states)} entries and u "
                               f"{len(self.model.inputs)}; got {x.shape} and {u.shape}")
        return self.sample(np.array([float(t0), float(t1)])).advance(0, x, u)

    def describe(self) -> dict[str, Any]:
        """Settings, JSON-serialisable."""
        th = self.theta
        return {"plant": "GrayBoxPlant", "model": self.model.name, "substeps": self.substeps,
                "integrator": "classical RK4, input held between samples",
                "theta": th.describe() if hasattr(th, "describe") else repr(th)}


# -- results ------------------------------------------------------------------------------


@dataclass(frozen=True)
class ClosedLoopResult:
    """One closed-loop run.

    Attributes
    ----------
    t : ndarray (N,)
        Sample times (fewer than asked for when the loop was lost or diverged).
    reference : ndarray (N, r)
        Desired values of the tracked states.
    states : ndarray (N, n_states)
        True plant states at the samples.
    inputs : ndarray (N, n_inputs)
        Inputs applied to the plant (after actuator limits).
    commands : ndarray (N, n_inputs)
        Inputs the controller asked for (equal to ``inputs`` without limits).
    tracking_error : ndarray (N, r)
        True tracked states minus the reference.
    record : Record
        What the estimator saw: measured signals (noise included, the applied input), the
        regression samples it was fed, the true parameters.
    estimates : EstimatorRun or None
        The estimate the controller used at each sample (the estimator's, or an adaptive
        controller's own), its prediction errors $A_k\\hat\\theta_k - y_k$, and the
        final estimator state; None for a fixed controller without an estimator.
    controller_states : ndarray (N, n_c)
        Controller state at each sample (before its command).
    status : str
        ``"completed"``, ``"lost"`` (the tracking error exceeded ``abort_error``) or
        ``"diverged"`` (a non-finite input, state or estimate).
    message : str
        What happened, in words.
    controller, estimator : str
        Labels (``estimator`` is ``""`` without one).
    tracked : tuple of str
        Names of the tracked states.
    settings : dict
        The loop's settings (sample period, limits, noise), for configs.
    """

    t: np.ndarray
    reference: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    commands: np.ndarray
    tracking_error: np.ndarray
    record: Record
    estimates: EstimatorRun | None
    controller_states: np.ndarray
    status: str
    message: str
    controller: str
    estimator: str
    tracked: tuple[str, ...]
    settings: dict[str, Any] = field(default_factory=dict)

    @property
    def success(self) -> bool:
        """Whether the loop ran to the end of the horizon."""
        return self.status == "completed"

    @property
    def model(self) -> Any:
        """The plant's model."""
        return self.record.model

    @property
    def theta_true(self) -> np.ndarray:
        """True parameters at the samples."""
        assert self.record.theta is not None
        return self.record.theta

    @property
    def label(self) -> str:
        """``controller+estimator`` (or the controller alone)."""
        return f"{self.controller}+{self.estimator}" if self.estimator else self.controller

    def to_dataframe(self) -> pd.DataFrame:
        """One row per sample, every column named.

        Columns: ``t``; ``reference.<tracked>``; the true states by name;
        ``tracking_error.<tracked>``; the applied inputs by name (and
        ``command.<input>`` with actuator limits); ``measured.<signal>`` for every
        measured signal; ``true.<parameter>``; ``estimate.<parameter>`` and
        ``prediction_error.<output>`` when there is an estimate.
        """
        model = self.model
        data: dict[str, np.ndarray] = {"t": self.t}
        for j, s in enumerate(self.tracked):
            data[f"reference.{s}"] = self.reference[:, j]
        for i, s in enumerate(model.states):
            data[s] = self.states[:, i]
        for j, s in enumerate(self.tracked):
            data[f"tracking_error.{s}"] = self.tracking_error[:, j]
        for i, u in enumerate(model.inputs):
            data[u] = self.inputs[:, i]
        if self.settings.get("input_limits") is not None:
            for i, u in enumerate(model.inputs):
                data[f"command.{u}"] = self.commands[:, i]
        for i, s in enumerate(model.signals):
            data[f"measured.{s}"] = self.record.signals[:, i]
        for j, p in enumerate(model.parameter_names):
            data[f"true.{p}"] = self.theta_true[:, j]
        if self.estimates is not None:
            for j, p in enumerate(model.parameter_names):
                data[f"estimate.{p}"] = self.estimates.theta[:, j]
            for i, o in enumerate(output_names(model)):
                data[f"prediction_error.{o}"] = self.estimates.prediction_error[:, i]
        return pd.DataFrame(data)

    to_pandas = to_dataframe


# -- the loop -----------------------------------------------------------------------------


def _input_limits(limits: Any, ni: int) -> tuple[np.ndarray, np.ndarray] | None:
    if limits is None:
        return None
    if isinstance(limits, tuple) and len(limits) == 2:
        lo, hi = (np.broadcast_to(np.asarray(v, dtype=float), (ni,)).copy() for v in limits)
    else:
        hi = np.broadcast_to(np.asarray(limits, dtype=float), (ni,)).copy()
        lo = -hi
    if not (np.all(lo < hi) and not np.any(np.isnan(lo)) and not np.any(np.isnan(hi))):
        raise SettingError(f"input_limits must give lower < upper for every input; got "
                           f"lower {lo.tolist()}, upper {hi.tolist()}")
    return lo, hi


def _estimate_of(estimator: Estimator | None, controller: AbstractController) -> str:
    if estimator is not None:
        return "estimator"
    if controller.estimate(controller.init()) is not None:
        return "controller"
    return "none"


def simulate_closed_loop(
    plant: AbstractPlant,
    controller: AbstractController,
    estimator: Estimator | None = None,
    *,
    x0: Sequence[float],
    t_end: float,
    sample_period: float,
    noise_std: Mapping[str, float] | None = None,
    seed: int | None = None,
    input_limits: Any = None,
    abort_error: float | None = None,
    estimator_state: np.ndarray | None = None,
) -> ClosedLoopResult:
    r"""Run ``controller`` on ``plant`` with ``estimator`` in the loop (module docs).

    Parameters
    ----------
    plant : AbstractPlant
        E.g. [`GrayBoxPlant`][hopfield_id.simulation.closed_loop.GrayBoxPlant].
    controller : AbstractController
        E.g. [`hopfield_id.control.ComputedTorque`][] (certainty equivalence: its
        estimate comes from ``estimator``), [`hopfield_id.control.SlotineLi`][]
        (its own adaptation law) or a computed-torque law on fixed parameters.
    estimator : estimator, optional
        Any estimator on the standard interface, fed the loop's measurements. Required
        when the controller ``needs_estimate``; with another controller it runs alongside
        (its estimate is recorded, not used).
    x0 : sequence of float
        Initial plant state.
    t_end, sample_period : float
        Horizon and sample period $T_s$ (s), both > 0.
    noise_std : mapping of str to float, optional
        Standard deviation of white noise on named measured signals (the project's
        convention, [`draw_noise`][hopfield_id.simulation.measure.draw_noise]). Noise on a state
        is seen by the controller and the estimator; on an input or a measured derivative
        only by the estimator (the plant gets the exact input).
    seed : int, optional
        Seed of the noise; required with noise.
    input_limits : float, or (lower, upper), optional
        Actuator limits: the applied input is the command clipped to them.
    abort_error : float, optional
        The loop is declared lost, and the run stops, when the absolute tracking error of
        a tracked state exceeds this.
    estimator_state : ndarray, optional
        Start state of the estimator (default its ``init()``).

    Returns
    -------
    ClosedLoopResult
        ``status`` says whether the run completed, was lost or diverged; arrays end at
        the last sample computed.

    Warns
    -----
    BoxWarning
        When a true parameter leaves the box of a bounded estimator.
    """
    if not isinstance(plant, AbstractPlant):
        raise SettingError(f"plant must be an AbstractPlant (e.g. GrayBoxPlant), got "
                           f"{type(plant).__name__}")
    if not isinstance(controller, AbstractController):
        raise SettingError(f"controller must be an AbstractController, got "
                           f"{type(controller).__name__}")
    model = plant.model
    states, inputs = plant.state_names, plant.input_names
    if tuple(controller.state_names) != states or tuple(controller.input_names) != inputs:
        raise SettingError(
            f"controller {controller.label!r} reads states {controller.state_names} and writes "
            f"inputs {controller.input_names}; the plant has states {states} and inputs "
            f"{inputs}")
    if controller.needs_estimate and estimator is None:
        raise SettingError(f"controller {controller.label!r} is a certainty-equivalence law: "
                           "give an estimator")
    n = model.n_parameters
    if estimator is not None:
        if not isinstance(estimator, (AbstractEstimator, AbstractSignalEstimator)):
            raise SettingError(f"estimator must be an estimator of this package, got "
                               f"{type(estimator).__name__}")
        if estimator.n != n:
            raise SettingError(f"estimator {estimator.label!r} has {estimator.n} parameters; "
                               f"the model {model.name!r} has {n}")
    t = sample_times(t_end, sample_period)
    Ts = float(sample_period)
    ns, ni, N = len(states), len(inputs), t.size
    x = np.asarray(x0, dtype=float).reshape(-1)
    if x.shape != (ns,) or not np.all(np.isfinite(x)):
        raise SettingError(f"x0 must be {ns} finite numbers (states {states}); got "
                           f"{np.asarray(x0).tolist()}")
    limits = _input_limits(input_limits, ni)
    if abort_error is not None and not (abort_error > 0 and math.isfinite(abort_error)):
        raise SettingError(f"abort_error must be finite and > 0, got {abort_error!r}")
    signal_names = tuple(model.signals)
    stds = {k: float(v) for k, v in (noise_std or {}).items()}
    noise = draw_noise(signal_names, N, stds, seed)
    state_cols = np.array([signal_names.index(s) for s in states], dtype=np.int64)
    tracked = tuple(controller.tracked)
    unknown = [s for s in tracked if s not in states]
    if unknown:
        raise SettingError(f"controller tracks {unknown}, which are not plant states {states}")
    tr_idx = np.array([states.index(s) for s in tracked], dtype=np.int64)

    sampled = plant.sample(t)
    probe = plant.regression_sample(np.zeros(len(signal_names)))
    regression_ok = probe is not None
    if estimator is not None and estimator.family == "regression" and not regression_ok:
        raise SettingError(f"estimator {estimator.label!r} needs regression samples, but the "
                           f"model {model.name!r} is not affine in its parameters")
    m = probe[0].shape[0] if probe is not None else len(output_names(model))

    p = len(signal_names)
    Z = np.empty((N, p))
    # Empty when the model gives no regression samples (nothing is recorded then).
    A_rec = np.empty((N if regression_ok else 0, m, n))
    y_rec = np.empty((N if regression_ok else 0, m))
    X = np.empty((N, ns))
    U = np.empty((N, ni))
    Ucmd = np.empty((N, ni))
    R = np.asarray(controller.reference(t), dtype=float).reshape(N, len(tracked))
    c_state = np.asarray(controller.init(), dtype=float)
    C = np.empty((N, c_state.size))
    source = _estimate_of(estimator, controller)
    TH = np.empty((N, n)) if source != "none" else None
    z_est = np.empty(0)  # the estimator's state (none without an estimator)
    if estimator is not None:
        z_est = estimator.init() if estimator_state is None else np.asarray(
            estimator_state, dtype=float).copy()
    status, message, last = "completed", "the loop ran to the end of the horizon", N - 1
    noisy = bool(stds)
    state_noise = np.ascontiguousarray(noise[:, state_cols])
    # The hot loop binds what it calls once and skips conversions of arrays that already
    # have the right type: it runs once per sample, and each attribute look-up or NumPy
    # function-call wrapper costs 0.05-1 us against a few us for a whole sample.
    command = controller.command
    signals_at, advance = sampled.signals, sampled.advance
    reg_sample = plant.regression_sample
    theta_of = estimator.theta if estimator is not None else None
    # One of the two per family (their samples differ: (A, y) or the measured row).
    regression_update = estimator.update if isinstance(estimator, AbstractEstimator) else None
    signal_update = (estimator.update if isinstance(estimator, AbstractSignalEstimator)
                     else None)
    estimator_label = estimator.label if estimator is not None else None
    estimate_of = controller.estimate
    isfinite = math.isfinite
    has_state = c_state.size > 0
    for k in range(N):
        tk = float(t[k])
        X[k] = x
        if has_state:
            C[k] = c_state
        x_meas = x + state_noise[k] if noisy else x
        theta_hat = theta_of(z_est) if theta_of is not None else None
        theta_hat_rec = estimate_of(c_state) if source == "controller" else theta_hat
        u_cmd, c_next = command(c_state, tk, x_meas, theta_hat, Ts)
        if type(u_cmd) is not np.ndarray or u_cmd.shape != (ni,):
            u_cmd = np.asarray(u_cmd, dtype=float).reshape(-1)
            if u_cmd.shape != (ni,):
                raise DataError(f"controller {controller.label!r} returned an input of shape "
                                f"{u_cmd.shape}; the plant has {ni} inputs")
        if not all(map(isfinite, u_cmd.tolist())):
            status, last = "diverged", k - 1
            message = (f"controller {controller.label!r} returned a non-finite input at "
                       f"t = {tk:.6g} s (estimate "
                       f"{None if theta_hat_rec is None else np.asarray(theta_hat_rec).tolist()})")
            break
        u = u_cmd if limits is None else np.clip(u_cmd, limits[0], limits[1])
        Ucmd[k] = u_cmd
        U[k] = u
        z = signals_at(k, x, u)
        if noisy:
            z = z + noise[k]
        Z[k] = z
        if TH is not None:
            TH[k] = theta_hat_rec
        if regression_ok:
            sample = reg_sample(z)
            assert sample is not None  # the probe above: the model is affine in theta
            A_k, y_k = sample
            A_rec[k] = A_k
            y_rec[k] = y_k
        try:
            if regression_update is not None:
                if m == 1:
                    # The estimators' per-sample fast path: one row and a Python float.
                    z_est = regression_update(z_est, A_k[0], float(y_k[0]), Ts)
                else:
                    z_est = regression_update(z_est, A_k, y_k, Ts)
            elif signal_update is not None:
                z_est = signal_update(z_est, z, Ts)
        except DataError as exc:
            status, last = "diverged", k
            message = f"estimator {estimator_label!r} failed at t = {tk:.6g} s: {exc}"
            break
        c_state = c_next if type(c_next) is np.ndarray else np.asarray(c_next, dtype=float)
        if abort_error is not None:
            err = float(np.max(np.abs(x[tr_idx] - R[k])))
            if err > abort_error:
                status, last = "lost", k
                message = (f"the tracking error reached {err:.4g} > abort_error = "
                           f"{abort_error:g} at t = {tk:.6g} s")
                break
        if k == N - 1:
            break
        x = advance(k, x, u)
        if not all(map(isfinite, x.tolist())):
            status, last = "diverged", k
            message = f"the plant state became non-finite after t = {tk:.6g} s"
            break
    K = last + 1
    t_out = t[:K]
    Zk = Z[:K]
    regression = (RegressionSamples(A=A_rec[:K], y=y_rec[:K])
                  if regression_ok else None)
    record = Record(model=model, t=t_out, signals=Zk, sample_period=Ts,
                    regression=regression, theta=sampled.theta[:K].copy(), noise_std=stds,
                    info={"source": "closed loop", "controller": controller.label})
    estimates = None
    if TH is not None and K > 0:
        th = TH[:K]
        if regression is not None:
            err = np.einsum("kmn,kn->km", regression.A, th) - regression.y
        else:
            sig = list(signal_names)
            meas = np.column_stack([Zk[:, sig.index(model.derivative_names[s])]
                                    for s in model.regressed])
            err = predicted_outputs(model, Zk, th) - meas
        final = z_est if estimator is not None else c_state
        name = estimator.label if estimator is not None else controller.label
        estimates = EstimatorRun(str(name), th, err, np.asarray(final).copy())
    if estimator is not None:
        warn_if_outside_boxes(record, {str(estimator.label): estimator})
    settings = {"sample_period": Ts, "t_end": float(t_end), "x0": np.asarray(x0).tolist(),
                "noise_std": stds, "seed": seed,
                "input_limits": None if limits is None else [limits[0].tolist(),
                                                             limits[1].tolist()],
                "abort_error": abort_error, "plant": plant.describe(),
                "controller": controller.describe(),
                "estimator": None if estimator is None else estimator.hyperparameters(),
                "estimate_source": source}
    return ClosedLoopResult(
        t=t_out, reference=R[:K], states=X[:K], inputs=U[:K], commands=Ucmd[:K],
        tracking_error=X[:K][:, tr_idx] - R[:K], record=record, estimates=estimates,
        controller_states=C[:K], status=status, message=message,
        controller=str(controller.label),
        estimator="" if estimator is None else str(estimator.label), tracked=tracked,
        settings=settings)
