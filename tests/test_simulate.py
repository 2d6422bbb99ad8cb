"""Plant simulation and co-simulation: accuracy, noise, bad settings."""

from __future__ import annotations

import numpy as np
import pytest
import sympy

from hopfield_id import Gradient, GrayBoxModel, Parameter, SettingError, cosimulate
from hopfield_id.signals import Constant, PiecewiseConstant, Sine
from hopfield_id.simulation.measure import noise_std_for_snr
from hopfield_id.simulation.plant import simulate_plant


def _decay_model() -> GrayBoxModel:
    x, a, b, u = sympy.symbols("x a b u")
    return GrayBoxModel(name="decay", states=["x"], inputs=["u"],
                        parameters=[Parameter("a", -1.0, -3.0, 0.0), Parameter("b", 1.0, 0.0, 2.0)],
                        equations={"x": a * x + b * u})


def test_plant_matches_analytic_solution_across_a_parameter_change() -> None:
    # x' = a x + b u with u = 1: x(t) = -b/a + (x0 + b/a) e^{a t}, restarted at the change.
    model = _decay_model()
    sched = PiecewiseConstant(times=(2.0,), values=((-1.0, 1.0), (-2.0, 3.0)))
    rec = simulate_plant(model, theta=sched, inputs={"u": Constant(1.0)}, x0=[0.5], t_end=4.0,
                         sample_period=0.01)
    t = rec.t
    first = t < 2.0
    x1 = 1.0 + (0.5 - 1.0) * np.exp(-t[first])
    np.testing.assert_allclose(rec.states[first, 0], x1, rtol=1e-9, atol=1e-11)
    x_switch = 1.0 - 0.5 * np.exp(-2.0)
    x2 = 1.5 + (x_switch - 1.5) * np.exp(-2.0 * (t[~first] - 2.0))
    np.testing.assert_allclose(rec.states[~first, 0], x2, rtol=1e-9, atol=1e-11)
    # Derivatives are the model's right-hand side at the samples.
    np.testing.assert_allclose(rec.derivatives[:, 0],
                               rec.theta[:, 0] * rec.states[:, 0] + rec.theta[:, 1], atol=1e-12)


def test_noise_is_seeded_and_has_the_requested_level() -> None:
    model = _decay_model()
    kwargs = dict(theta=PiecewiseConstant(times=(), values=((-1.0, 1.0),)),
                  inputs={"u": Sine(frequency=0.5)}, x0=[0.0], t_end=200.0, sample_period=0.01)
    est = {"g": Gradient(gain=1.0, theta0=[-1.0, 1.0])}
    r1 = cosimulate(model, est, noise_std={"xdot": 0.1}, seed=3, **kwargs)
    r2 = cosimulate(model, est, noise_std={"xdot": 0.1}, seed=3, **kwargs)
    clean = cosimulate(model, est, **kwargs)
    np.testing.assert_array_equal(r1.signals, r2.signals)
    noise = r1.measured("xdot") - clean.measured("xdot")
    assert np.std(noise) == pytest.approx(0.1, rel=0.02)
    np.testing.assert_array_equal(r1.measured("x"), clean.measured("x"))
    assert noise_std_for_snr(np.ones(10) * 2.0, 20.0) == pytest.approx(0.2)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"sample_period": 0.0}, "sample_period must be finite and > 0"),
        ({"sample_period": -1e-3}, "sample_period must be finite and > 0"),
        ({"t_end": 0.0}, "t_end"),
        ({"x0": [0.0, 1.0]}, r"x0 must have shape \(1,\)"),
        ({"inputs": {}}, "missing"),
    ],
)
def test_bad_simulation_settings(kwargs: dict, match: str) -> None:
    base = dict(theta=PiecewiseConstant(times=(), values=((-1.0, 1.0),)),
                inputs={"u": Constant(1.0)}, x0=[0.0], t_end=1.0, sample_period=0.01)
    base.update(kwargs)
    with pytest.raises(SettingError, match=match):
        simulate_plant(_decay_model(), **base)


def test_noise_needs_a_seed_and_known_signals() -> None:
    model = _decay_model()
    kwargs = dict(theta=PiecewiseConstant(times=(), values=((-1.0, 1.0),)),
                  inputs={"u": Constant(1.0)}, x0=[0.0], t_end=1.0, sample_period=0.01)
    est = {"g": Gradient(gain=1.0, theta0=[-1.0, 1.0])}
    with pytest.raises(SettingError, match="seed is required"):
        cosimulate(model, est, noise_std={"xdot": 0.1}, **kwargs)
    with pytest.raises(SettingError, match="noise names signal 'q'"):
        cosimulate(model, est, noise_std={"q": 0.1}, seed=1, **kwargs)


def test_result_table_columns() -> None:
    model = _decay_model()
    res = cosimulate(model, {"g": Gradient(gain=1.0, theta0=[-1.0, 1.0])},
                     theta=PiecewiseConstant(times=(), values=((-1.0, 1.0),)),
                     inputs={"u": Constant(1.0)}, x0=[0.0], t_end=1.0, sample_period=0.01)
    df = res.to_dataframe()
    assert list(df.columns) == ["t", "x", "u", "xdot", "true.a", "true.b",
                                "g.a", "g.b", "g.prediction_error.xdot"]
    assert len(df) == 101


@pytest.mark.parametrize("solver", ["DOP853", "rk4"])
def test_a_bare_array_or_number_as_a_signal_is_refused_with_the_accepted_forms(
        solver: str) -> None:
    # A constant theta as an array failed inside the integrator with "TypeError:
    # 'numpy.ndarray' object is not callable"; like the closed loop (and like a bare
    # number for an input), it is refused up front with the spelling that works.
    model = _decay_model()
    sched = PiecewiseConstant(times=(), values=((-1.0, 1.0),))
    common = dict(x0=[0.5], t_end=0.1, sample_period=0.01, solver=solver)
    with pytest.raises(SettingError, match=r"theta must be a signal of time: a Signal "
                       r"\(e\.g\. PiecewiseConstant\(times=\(\), values=\(\(<a>, <b>\),\)\).*"
                       r"or a callable t -> value; got ndarray"):
        simulate_plant(model, theta=np.array([-1.0, 1.0]), inputs={"u": Constant(1.0)},
                       **common)
    with pytest.raises(SettingError, match=r"inputs\['u'\] must be a signal of time.*"
                       r"Constant\(<value>\).*got float 1\.0"):
        simulate_plant(model, theta=sched, inputs={"u": 1.0}, **common)
    rec = simulate_plant(model, theta=sched, inputs={"u": Constant(1.0)}, **common)
    np.testing.assert_allclose(rec.theta, [[-1.0, 1.0]] * len(rec.t))
