"""python-control interoperability: the estimator as a discrete-time NonlinearIOSystem,
interconnected with a python-control plant and controller, gives the closed-loop
simulator's estimates to 1e-9."""

from __future__ import annotations

import numpy as np
import pytest

from hopfield_id import Gradient, Hopfield, PiecewiseConstant, RecursiveLeastSquares, SettingError
from hopfield_id.control import (
    ComputedTorque,
    MultisineReference,
    SlotineLi,
    controller_system,
    estimator_system,
    system_initial_state,
    system_response,
)
from hopfield_id.simulation.closed_loop import GrayBoxPlant, simulate_closed_loop
from hopfield_id.simulation.measure import draw_noise
from hopfield_id.studies.scenarios import ManipulatorSetup

ct = pytest.importorskip("control")

SETUP = ManipulatorSetup()
MODEL = SETUP.model()
BEFORE, AFTER, _ = SETUP.true_parameters()
REF = MultisineReference(frequencies_hz=(0.15, 0.4, 0.9), amplitudes=(0.6, 0.3, 0.15),
                         phases=(0.0, 1.0, 2.0))
Q0, QD0, _ = REF.evaluate(0.0)
X0 = [float(Q0[0]), float(QD0[0])]
TS, T_END, SUBSTEPS = 1e-3, 2.0, 4
# The load changes at a sample instant, so the true parameters are constant on every
# sample interval: the plant's update below takes them at the interval's midpoint.
SCHEDULE = PiecewiseConstant((1.0,), (tuple(BEFORE), tuple(AFTER)))
NOISE = {"x": 1e-3, "xdot": 1e-2, "xddot": 0.1}


def python_control_plant() -> object:
    """The manipulator as a python-control discrete-time system, written here: RK4 with
    the input held over the sample, the same maths as GrayBoxPlant, and measured outputs
    x, xdot, xddot with noise as external inputs."""
    f = MODEL.rhs.scalar

    def deriv(x: np.ndarray, u: float, th: np.ndarray) -> np.ndarray:
        out = np.empty(2)
        f(np.array([x[0], x[1], u, *th]), out)
        return out

    def update(t: float, x: np.ndarray, v: np.ndarray, params: object) -> np.ndarray:
        h, th, u = TS / SUBSTEPS, SCHEDULE(t + 0.5 * TS), float(v[0])
        for _ in range(SUBSTEPS):
            k1 = deriv(x, u, th)
            k2 = deriv(x + 0.5 * h * k1, u, th)
            k3 = deriv(x + 0.5 * h * k2, u, th)
            k4 = deriv(x + h * k3, u, th)
            x = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return x

    def output(t: float, x: np.ndarray, v: np.ndarray, params: object) -> np.ndarray:
        a = deriv(x, float(v[0]), SCHEDULE(t))[1]
        return np.array([x[0] + v[1], x[1] + v[2], a + v[3]])

    return ct.nlsys(update, output, inputs=["u", "n_x", "n_xdot", "n_xddot"],
                    outputs=["x", "xdot", "xddot"], states=["q", "qdot"], dt=TS,
                    name="plant")


def diagram(est: object, controller: object) -> object:
    names = list(MODEL.parameter_names)
    return ct.interconnect(
        [python_control_plant(), estimator_system(est, MODEL, TS),
         controller_system(controller, TS, parameter_names=names)],
        inplist=["plant.n_x", "plant.n_xdot", "plant.n_xddot"],
        inputs=["n_x", "n_xdot", "n_xddot"],
        outlist=[*(f"{est.label}.{p}" for p in names), "plant.x"],
        outputs=[*names, "x_measured"])


@pytest.mark.parametrize("make", [
    lambda: Hopfield(beta=1.0, lower=SETUP.lower, upper=SETUP.upper,
                     theta0=SETUP.theta_nominal),
    lambda: Gradient(gain=100.0, theta0=SETUP.theta_nominal),
    lambda: RecursiveLeastSquares(forgetting_factor=0.999, initial_covariance=10.0,
                                  covariance_bound=1e4, theta0=SETUP.theta_nominal),
], ids=["hopfield", "gradient", "rls"])
def test_input_output_response_equals_the_closed_loop_simulator(make) -> None:
    est = make()
    ce = ComputedTorque(model=MODEL, trajectory=REF, bandwidth=10.0, damping=1.0)
    ours = simulate_closed_loop(GrayBoxPlant(MODEL, theta=SCHEDULE, substeps=SUBSTEPS), ce,
                                est, x0=X0, t_end=T_END, sample_period=TS, noise_std=NOISE,
                                seed=2)
    noise = draw_noise(MODEL.signals, ours.t.size, NOISE, 2)  # the same noise samples
    sig = list(MODEL.signals)
    U = noise[:, [sig.index("x"), sig.index("xdot"), sig.index("xddot")]].T
    resp = ct.input_output_response(diagram(est, ce), ours.t, U,
                                    initial_state=np.concatenate([X0, est.init()]))
    theta = resp.outputs[:3].T
    assert np.max(np.abs(theta - ours.estimates.theta)) < 1e-9
    assert np.max(np.abs(resp.states[:2].T - ours.states)) < 1e-9
    np.testing.assert_allclose(resp.outputs[3], ours.record.signal("x"), rtol=0, atol=1e-9)
    # The parameter change at 1 s did move the estimates (the test is not trivial).
    assert np.max(np.abs(theta[-1] - theta[999])) > 1e-3


def test_adaptive_controller_as_a_system_with_state() -> None:
    # Slotine-Li keeps its estimate in its own state: as a python-control system it has
    # three states and no estimate inputs; a lone update equals command()'s second value.
    sl = SlotineLi(model=MODEL, trajectory=REF, bandwidth=10.0, damping=1.0,
                   adaptation_gain=(100.0, 10.0, 10.0), theta0=SETUP.theta_nominal)
    sys = controller_system(sl, TS)
    assert sys.nstates == 3 and sys.ninputs == 2 and sys.noutputs == 1 and sys.dt == TS
    x = np.array([0.2, 0.1])
    u, new = sl.command(sl.init(), 0.5, x, None, TS)
    np.testing.assert_array_equal(sys._rhs(0.5, sl.init(), x), new)
    np.testing.assert_array_equal(sys._out(0.5, sl.init(), x), u)


def test_estimator_system_names_and_checks() -> None:
    est = Gradient(gain=10.0, theta0=SETUP.theta_nominal, label="g")
    sys = estimator_system(est, MODEL, TS)
    assert sys.input_labels == ["x", "xdot", "u", "xddot"]
    assert sys.output_labels == ["theta1", "theta2", "theta3"]
    assert sys.nstates == est.state_size and sys.dt == TS and sys.name == "g"
    with pytest.raises(SettingError, match="sample_period"):
        estimator_system(est, MODEL, 0.0)
    with pytest.raises(SettingError, match="parameters"):
        estimator_system(Gradient(gain=1.0, theta0=[0.0]), MODEL, TS)
    ce = ComputedTorque(model=MODEL, trajectory=REF, bandwidth=10.0, damping=1.0)
    with pytest.raises(SettingError, match="parameter_names"):
        controller_system(ce, TS)


# -- the initial state ----------------------------------------------------------------------
def _rls() -> RecursiveLeastSquares:
    return RecursiveLeastSquares(forgetting_factor=0.999, initial_covariance=10.0,
                                 covariance_bound=1e4, theta0=SETUP.theta_nominal)


def test_python_control_pads_a_short_initial_state_silently() -> None:
    # The behaviour system_response guards against: the estimator's 12 states given as
    # its 3 parameters (the last one 0) start from a zero covariance, with no word.
    import warnings

    est = _rls()
    system = estimator_system(est, MODEL, TS)
    t = np.arange(5) * TS
    U = np.ones((4, t.size))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        resp = ct.input_output_response(system, t, U, [1.0, 2.0, 0.0], return_states=True)
    assert resp.states.shape == (est.state_size, t.size)
    np.testing.assert_array_equal(resp.states[3:, 0], 0.0)


def test_system_response_refuses_a_short_or_long_initial_state() -> None:
    est = _rls()
    system = estimator_system(est, MODEL, TS)
    t = np.arange(5) * TS
    U = np.ones((4, t.size))
    for wrong in ([1.0, 2.0, 0.0], np.zeros(est.state_size + 1)):
        n = np.size(wrong)
        with pytest.raises(SettingError, match=(
                rf"^initial_state \(python-control's X0\) has {n} values; the system has "
                rf"{est.state_size} states \(by block: rls {est.state_size}\)")):
            system_response(system, t, U, wrong)
    with pytest.raises(SettingError, match=r"one value per state, got the scalar 0\.0"):
        system_response(system, t, U, 0.0)
    # The estimator alone starts at init() by default: what the raw call gives with it.
    ours = system_response(system, t, U)
    raw = ct.input_output_response(system, t, U, est.init())
    np.testing.assert_array_equal(ours.outputs, raw.outputs)


def test_a_diagrams_initial_state_is_built_block_by_block() -> None:
    est = _rls()
    ce = ComputedTorque(model=MODEL, trajectory=REF, bandwidth=10.0, damping=1.0)
    loop = diagram(est, ce)
    t = np.arange(50) * TS
    U = np.zeros((3, t.size))
    # The plant has no default; the estimator and the controller do.
    with pytest.raises(SettingError, match=r"give the 2 initial value\(s\) of subsystem "
                                           r"'plant'"):
        system_response(loop, t, U)
    with pytest.raises(SettingError, match="the initial state of 'plant' has 1 values; "
                                           "subsystem 'plant' has 2 states"):
        system_response(loop, t, U, {"plant": [0.1]})
    with pytest.raises(SettingError, match=r"no subsystem 'plnat'; .* plant 2, rls 12, ce 0"):
        system_response(loop, t, U, {"plnat": X0})
    ours = system_response(loop, t, U, {"plant": X0})
    raw = ct.input_output_response(loop, t, U, np.concatenate([X0, est.init()]))
    np.testing.assert_array_equal(ours.outputs, raw.outputs)
    np.testing.assert_array_equal(system_initial_state(loop, {"plant": X0}),
                                  np.concatenate([X0, est.init()]))
