"""Signals declare their discontinuities, and the plant integrator restarts there
(issue 11: never silently wrong numbers). An adaptive solver stepping across the jump of
a :class:`~hopfield_id.signals.Step` is off by the jump times its step; restarted at the
breakpoint it integrates two smooth pieces and matches the analytic solution."""

from __future__ import annotations

import numpy as np
import pytest

from hopfield_id.model.modelfile import model_from_toml_text
from hopfield_id.signals import Ramp, Step, Sum
from hopfield_id.simulation.plant import simulate_plant

#: x' = -a x + u with a = 1: x(t) = sum over steps of h (1 - exp(-(t - t_i))) for t >= t_i.
LAG = model_from_toml_text("""name = "lag"
states = ["x"]
inputs = ["u"]
[parameters.a]
nominal = 1.0
lower = 0.5
upper = 2.0
[equations]
x = "-a*x + u"
""")
T1, T2 = 0.50037, 1.25031  # off the sample grid, as a real step is


def _theta(t: np.ndarray | float) -> np.ndarray:
    return np.ones((np.size(t), 1)) if np.ndim(t) else np.ones(1)


def _step_response(t: np.ndarray, time: float, height: float) -> np.ndarray:
    return np.where(t < time, 0.0, height * -np.expm1(-(t - time)))


def _error(u: object, exact: object, rtol: float) -> float:
    record = simulate_plant(LAG, theta=_theta, inputs={"u": u}, x0=[0.0], t_end=2.0,
                            sample_period=0.01, solver="RK45", rtol=rtol, atol=1e-12)
    return float(np.max(np.abs(record.states[:, 0] - exact(record.t))))  # type: ignore[operator]


def test_signals_declare_their_breakpoints() -> None:
    step = Step(time=T1, before=0.0, after=1.0)
    ramp = Ramp(start=0.2, end=0.7, start_value=0.0, end_value=2.0)
    assert step.breakpoints == (T1,)
    assert ramp.breakpoints == (0.2, 0.7)
    assert Sum((step, ramp, Step(time=0.2))).breakpoints == (0.2, T1, 0.7)
    assert Sum((np.sin,)).breakpoints == ()  # a plain callable declares none


@pytest.mark.parametrize("rtol", [1e-3, 1e-8])
def test_the_plant_restarts_at_a_step(rtol: float) -> None:
    step = Step(time=T1, before=0.0, after=1.0)

    def exact(t: np.ndarray) -> np.ndarray:
        return _step_response(t, T1, 1.0)

    restarted = _error(step, exact, rtol)
    assert restarted < rtol  # two smooth pieces, each within the tolerance
    if rtol == 1e-3:
        # The same values as a plain callable (no breakpoints): the solver steps across
        # the jump, and its error estimate misses most of it.
        stepped_over = _error(lambda t: step(t), exact, rtol)
        assert stepped_over > 20 * restarted and stepped_over > 1e-3


def test_the_plant_restarts_at_every_breakpoint_of_a_sum() -> None:
    u = Sum((Step(time=T1, before=0.0, after=1.0), Step(time=T2, before=0.0, after=-0.5)))

    def exact(t: np.ndarray) -> np.ndarray:
        return _step_response(t, T1, 1.0) + _step_response(t, T2, -0.5)

    # Restarted at both steps, the global error stays at the tolerance (RK45 accumulates
    # about 2 rtol over the record). What stepping over them costs depends on where the
    # solver's own steps happen to fall (0.4 to more than 10 times that, by SciPy
    # version), so only the restarted run is held to the tolerance, and the plain
    # function to the same order.
    restarted = _error(u, exact, 1e-10)
    assert restarted < 1e-9
    assert _error(lambda t: u(t), exact, 1e-10) < 1e-6
