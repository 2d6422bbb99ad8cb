"""The true plant: integrate $\\dot x = f(x, u, \\theta(t))$ accurately and sample it.

First stage of the pipeline ``simulate_plant -> measure -> replay``. The plant is open
loop here (estimates do not act on it), so it is integrated once, at tight tolerances,
and every estimator later replays the same measurements.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from ..errors import DataError, SettingError
from ..model.graybox import GrayBoxModel
from ..signals import breakpoints_of

__all__ = ["SOLVERS", "PlantRecord", "sample_times", "simulate_plant"]

SignalLike = Callable[[Any], Any]

#: Integrators accepted by ``simulate_plant``: ``"auto"``, SciPy's ``solve_ivp``
#: methods, and ``"rk4"`` (fixed-step classical Runge-Kutta, compiled).
SOLVERS = ("auto", "rk4", "DOP853", "RK45", "Radau", "BDF", "LSODA")
#: Sub-steps per sample of ``"rk4"`` when ``max_step`` does not set them.
RK4_SUBSTEPS = 10


@dataclass(frozen=True)
class PlantRecord:
    """A sampled noise-free trajectory of the true plant.

    Attributes
    ----------
    model : GrayBoxModel
    t : ndarray (N,)
    states, derivatives : ndarray (N, n_states)
        States and their exact time derivatives at the samples.
    inputs : ndarray (N, n_inputs)
    theta : ndarray (N, n_parameters)
        True parameters at the samples.
    """

    model: GrayBoxModel
    t: np.ndarray
    states: np.ndarray
    derivatives: np.ndarray
    inputs: np.ndarray
    theta: np.ndarray

    @property
    def sample_period(self) -> float:
        """Seconds between samples."""
        return float(self.t[1] - self.t[0]) if self.t.size > 1 else float("nan")

    def signals(self) -> np.ndarray:
        """Measured signals, columns in ``model.signals`` order (noise free)."""
        m = self.model
        cols: dict[str, np.ndarray] = {}
        for i, s in enumerate(m.states):
            cols[s] = self.states[:, i]
        for i, s in enumerate(m.inputs):
            cols[s] = self.inputs[:, i]
        for i, s in enumerate(m.states):
            d = m.derivative_names[s]
            # A derivative that is itself a state (x' = xdot) is the same signal.
            cols.setdefault(d, self.derivatives[:, i])
        if m.output_function is not None:
            values = m.output_function(np.column_stack(
                [self.states, self.inputs, self.derivatives, self.theta]))
            for j, o in enumerate(m.outputs):
                # An output predicting an input is measured as that input (the same signal).
                cols.setdefault(o, values[:, j])
        return np.column_stack([cols[s] for s in m.signals])


#: Most samples one simulation holds (800 MB for the times alone): beyond it NumPy would
#: fail with a MemoryError, or the machine thrash, long after the mistake.
MAX_SAMPLES = 100_000_000


def sample_times(t_end: float, sample_period: float) -> np.ndarray:
    """Sample times ``k * sample_period <= t_end`` (checked: both finite and > 0, and at
    most `MAX_SAMPLES` of them)."""
    if not (np.isfinite(sample_period) and sample_period > 0):
        raise SettingError(f"sample_period must be finite and > 0, got {sample_period!r}")
    if not (np.isfinite(t_end) and t_end > 0):
        raise SettingError(f"t_end must be finite and > 0, got {t_end!r}")
    n_samples = int(np.floor(t_end / sample_period + 1e-9)) + 1
    if n_samples > MAX_SAMPLES:
        raise SettingError(f"t_end / sample_period = {t_end:g} / {sample_period:g} gives "
                           f"{n_samples:,} samples, more than the {MAX_SAMPLES:,} one "
                           "simulation holds; shorten t_end or lengthen sample_period")
    return np.arange(n_samples) * sample_period


def check_signal(name: str, signal: Any, example: str) -> None:
    """Refuse a signal that is not a function of time.

    Parameters
    ----------
    name : str
        What the signal is, for the message (``"theta"``, ``"inputs['F']"``).
    signal : object
        The value given.
    example : str
        How its constant would be written as a signal.

    Raises
    ------
    SettingError
        ``signal`` is not callable (a number or an array, which used to fail later with
        "object is not callable" from inside the integrator).
    """
    if not callable(signal):
        raise SettingError(
            f"{name} must be a signal of time: a Signal (e.g. {example}) or a callable "
            f"t -> value; got {type(signal).__name__} {signal!r}")


def check_plant_inputs(model: GrayBoxModel, inputs: Mapping[str, Any], x0: Any,
                       theta: Any = None) -> np.ndarray:
    """Validate the input signals, the parameter signal (when given) and the initial state
    of a plant simulation."""
    if theta is not None:
        # Like the closed loop's check: constants are signals too, so one spelling
        # (PiecewiseConstant) serves a constant theta and one that changes.
        check_signal("theta", theta, "PiecewiseConstant(times=(), values=((" + ", ".join(
            f"<{p}>" for p in model.parameter_names) + "),)) for a constant vector")
    missing = [u for u in model.inputs if u not in inputs]
    if missing:
        raise SettingError(f"inputs must give a signal for every model input; missing {missing}")
    unknown = sorted(set(inputs) - set(model.inputs))
    if unknown:
        raise SettingError(f"inputs names {unknown}, which are not inputs of model "
                           f"{model.name!r} (inputs: {list(model.inputs)})")
    for u in model.inputs:
        check_signal(f"inputs[{u!r}]", inputs[u], "Constant(<value>) for a constant")
    x0 = np.asarray(x0, dtype=float)
    ns = len(model.states)
    if x0.shape != (ns,):
        raise SettingError(f"x0 must have shape ({ns},) for states {model.states}; got {x0.shape}")
    if not np.all(np.isfinite(x0)):
        raise SettingError(f"x0 must be finite, got {x0.tolist()}")
    return x0


def simulate_plant(
    model: GrayBoxModel,
    *,
    theta: SignalLike,
    inputs: Mapping[str, SignalLike],
    x0: Sequence[float],
    t_end: float,
    sample_period: float,
    solver: str = "auto",
    rtol: float = 1e-10,
    atol: float = 1e-12,
    max_step: float = np.inf,
) -> PlantRecord:
    """Integrate the true plant and sample it every ``sample_period``.

    Parameters
    ----------
    model : GrayBoxModel
    theta : Signal or callable
        ``theta(t)`` returns the true parameter vector (full values). Abrupt changes are
        declared by a [`Signal`][hopfield_id.signals.Signal]'s ``breakpoints`` (e.g.
        [`PiecewiseConstant`][hopfield_id.signals.PiecewiseConstant]); integration restarts there. A
        constant vector is ``PiecewiseConstant(times=(), values=((...),))``; a bare array
        is refused ([`SettingError`][hopfield_id.errors.SettingError]), as a bare number is for an
        input.
    inputs : mapping of str to Signal or callable
        One signal per model input; their breakpoints restart the integration too.
    x0 : sequence of float
        Initial state.
    t_end, sample_period : float
        Horizon and sample period, both > 0; samples at ``k * sample_period <= t_end``.
    solver : str
        One of `SOLVERS`. ``"auto"`` (default): ``"rk4"`` when the equations hold a
        discontinuous function (``model.discontinuities``: ``sign`` friction, ``Abs``,
        ``Min``/``Max``, ...), whose crossings and sticking points adaptive error control
        cannot pass (it shrinks its step without end), else ``"DOP853"`` (explicit, 8th
        order, for smooth plants). ``"Radau"`` or ``"BDF"`` suit stiff plants; ``"rk4"`` is
        fixed-step classical Runge-Kutta compiled per model (`_rk4`).
    rtol, atol : float
        Tolerances of the adaptive methods.
    max_step : float
        Largest step (s). For ``"rk4"`` the step is ``sample_period / ceil(sample_period /
        max_step)`` (default ten steps per sample).
    """
    t = sample_times(t_end, sample_period)
    if solver not in SOLVERS:
        raise SettingError(f"solver must be one of {', '.join(SOLVERS)}; got {solver!r}")
    for name, value in (("rtol", rtol), ("atol", atol), ("max_step", max_step)):
        if not (value > 0):
            raise SettingError(f"{name} must be > 0, got {value!r}")
    x0 = check_plant_inputs(model, inputs, x0, theta)
    if solver == "auto":
        solver = "rk4" if model.discontinuities else "DOP853"
    if solver == "rk4":
        return _simulate_rk4(model, theta, inputs, x0, t, max_step)
    n_samples = t.size
    ns = len(model.states)
    input_fns = [inputs[u] for u in model.inputs]
    theta_t = np.asarray(theta(t), dtype=float).reshape(n_samples, -1)
    if theta_t.shape[1] != model.n_parameters:
        raise SettingError(
            f"theta(t) must return {model.n_parameters} values; got {theta_t.shape[1]}"
        )
    f = model.rhs.scalar
    ni = len(input_fns)
    arg = np.empty(ns + ni + model.n_parameters)
    out = np.empty(ns)

    def rhs(tt: float, x: np.ndarray) -> np.ndarray:
        arg[:ns] = x
        for i, fn in enumerate(input_fns):
            arg[ns + i] = fn(tt)
        arg[ns + ni :] = theta(tt)
        f(arg, out)
        return out.copy()

    breaks = sorted({b for s in (theta, *input_fns) for b in breakpoints_of(s)})
    edges = [0.0, *[b for b in breaks if 0 < b < t[-1]], t[-1]]
    states = np.empty((n_samples, ns))
    x = x0
    for a, b in itertools.pairwise(edges):
        last = b == edges[-1]
        sel = (t >= a) & ((t <= b) if last else (t < b))
        sol = solve_ivp(rhs, (a, b), x, method=solver, t_eval=t[sel], rtol=rtol, atol=atol,
                        max_step=max_step, dense_output=True)
        if not sol.success:
            raise DataError(f"plant integration failed on [{a}, {b}]: {sol.message}")
        states[sel] = sol.y.T
        x = sol.sol(b)
    u = np.column_stack([np.asarray(fn(t), dtype=float) for fn in input_fns]) if ni else (
        np.empty((n_samples, 0))
    )
    Z = np.column_stack([states, u, theta_t])
    derivatives = model.rhs(Z)
    if not np.all(np.isfinite(states)):
        raise DataError("the plant trajectory became non-finite; check x0, inputs and theta")
    return PlantRecord(model, t, states, derivatives, u, theta_t)


def _simulate_rk4(model: GrayBoxModel, theta: SignalLike, inputs: Mapping[str, SignalLike],
                  x0: np.ndarray, t: np.ndarray, max_step: float) -> PlantRecord:
    """The plant by fixed-step RK4 (see `_rk4`)."""
    from ._rk4 import rk4_module, stage_samples

    h = float(t[1] - t[0]) if t.size > 1 else 1.0
    substeps = RK4_SUBSTEPS if not np.isfinite(max_step) else max(1, math.ceil(h / max_step))
    u_grid, th_samples, th_stage = stage_samples(model, theta, inputs, t, substeps)
    states = np.empty((t.size, len(model.states)))
    bad = rk4_module(model).integrate(x0, u_grid, th_stage, substeps, h / substeps, states)
    if bad >= 0:
        raise DataError(f"the plant trajectory became non-finite at t = {t[bad]:.6g}; check "
                        "x0, inputs and theta, or take smaller steps (max_step)")
    u = np.ascontiguousarray(u_grid[:: 2 * substeps]) if model.inputs else np.empty(
        (t.size, 0))
    derivatives = model.rhs(np.column_stack([states, u, th_samples]))
    return PlantRecord(model, t, states, derivatives, u, th_samples)
