"""Robots from URDF (issue 14, phase 1): regressor, base parameters, boxes, simulator,
exciting trajectories, and estimation through the package's own estimators."""

from __future__ import annotations

import importlib.metadata
import math
import time
from pathlib import Path

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")
try:  # the example-robot-data wheel has URDF files but no importable module
    importlib.metadata.distribution("example-robot-data")
except importlib.metadata.PackageNotFoundError:
    pytest.skip("example-robot-data is not installed", allow_module_level=True)

from _robot_urdfs import ARM2_URDF  # noqa: E402
from hopfield_id.control import ComputedTorque  # noqa: E402
from hopfield_id.errors import DataError, ModelError, SettingError  # noqa: E402
from hopfield_id.estimators import RecursiveLeastSquares  # noqa: E402
from hopfield_id.robots import (  # noqa: E402
    JointLimits,
    PayloadBounds,
    RobotModel,
    example_robot_urdf,
)
from hopfield_id.robots.trajectories import FourierTrajectory, optimise_excitation  # noqa: E402
from hopfield_id.simulation.closed_loop import simulate_closed_loop  # noqa: E402
from hopfield_id.simulation.measure import MeasurementNoise, draw_noise  # noqa: E402
from hopfield_id.simulation.robot_plant import (  # noqa: E402
    PayloadChange,
    RobotPlant,
    simulate_robot,
)

PANDA_ARM = [f"panda_joint{i}" for i in range(1, 8)]


# A single rotor about the vertical axis: no gravity torque, inertia about the axis known.
ROTOR_URDF = """<?xml version="1.0"?>
<robot name="rotor">
  <link name="base"/>
  <link name="disc">
    <inertial><origin xyz="0.05 0.0 0.0" rpy="0 0 0"/><mass value="2.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.02"/>
    </inertial>
  </link>
  <joint name="spin" type="revolute">
    <parent link="base"/><child link="disc"/><origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-100" upper="100" velocity="50" effort="10"/>
    <dynamics damping="0.0" friction="0.5"/>
  </joint>
</robot>
"""


def _write(tmp_path_factory: pytest.TempPathFactory, name: str, text: str) -> Path:
    path = tmp_path_factory.mktemp("urdf") / f"{name}.urdf"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def arm2_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _write(tmp_path_factory, "arm2", ARM2_URDF)


@pytest.fixture(scope="module")
def arm2(arm2_path: Path) -> RobotModel:
    return RobotModel.from_urdf(arm2_path, margin=0.5, payload=PayloadBounds(mass=1.0,
                                                                            radius=0.1))


@pytest.fixture(scope="module")
def panda() -> RobotModel:
    return RobotModel.from_urdf(example_robot_urdf("panda"), joints=PANDA_ARM, margin=0.5,
                                payload=PayloadBounds(mass=3.0, radius=0.2))


def _rnea(model: RobotModel, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    pm = model.pinocchio_model
    return pin.rnea(pm, pm.createData(), model.pin_configuration(q), qd, qdd)


# -- the regressor ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("robot", "variant", "joints"),
    [
        # 8 joints: 7 revolute and a prismatic finger (the other finger is a mimic joint,
        # refused unless locked)
        ("panda", None, [*PANDA_ARM, "panda_finger_joint1"]),
        ("panda", None, PANDA_ARM),  # fingers locked: their bodies merged into link 7
        ("double_pendulum", "double_pendulum_continuous", None),  # unbounded revolute joints
        ("ur", "ur5_robot", None),
    ],
)
def test_regressor_times_urdf_parameters_equals_rnea(robot, variant, joints) -> None:
    """Y(q, qd, qdd) theta_URDF = pinocchio.rnea + friction, to 1e-10, at random states:
    the column order is Pinocchio's toDynamicParameters order, link by link."""
    model = RobotModel.from_urdf(example_robot_urdf(robot, variant), joints=joints, margin=0.5)
    rng = np.random.default_rng(7)
    theta = model.theta_full_nominal
    fv, fc = model.friction_nominal["viscous"], model.friction_nominal["coulomb"]
    q, qd, qdd = model.random_states(20, rng)
    worst = 0.0
    for k in range(20):
        Y = model.full_regressor(q[k], qd[k], qdd[k])
        expected = _rnea(model, q[k], qd[k], qdd[k]) + fv * qd[k] + fc * np.sign(qd[k])
        worst = max(worst, float(np.abs(Y @ theta - expected).max()))
    assert worst < 1e-10


def test_payload_columns_are_the_last_links_and_match_rnea(arm2: RobotModel) -> None:
    """A payload attached to the last link: full regressor with payload parameters equals
    rnea of the model whose last inertia includes the payload."""
    pay = PayloadChange(time=0.0, mass=0.7, com=[0.05, -0.02, 0.03],
                        inertia=np.diag([1e-3, 2e-3, 1.5e-3]))
    theta = arm2.full_parameters(payload=pay.parameters())
    pm = pin.Model(arm2.pinocchio_model)
    pm.inertias[2] = pm.inertias[2] + pay.spatial_inertia()
    rng = np.random.default_rng(3)
    q, qd, qdd = arm2.random_states(10, rng)
    for k in range(10):
        Y = arm2.full_regressor(q[k], qd[k], qdd[k])
        np.testing.assert_array_equal(Y[:, -10:], Y[:, 10:20])
        tau = pin.rnea(pm, pm.createData(), q[k], qd[k], qdd[k])
        friction = Y[:, 20:26] @ theta[20:26]
        assert np.abs(Y @ theta - tau - friction).max() < 1e-10


# -- base parameters --------------------------------------------------------------------------
def test_panda_base_parameters_rank_and_equal_torques(panda: RobotModel) -> None:
    """Rank 43 + 21: the regrouping count 7n - 6 of a revolute chain whose first axis is
    vertical (link 1 keeps only its inertia about the axis, every later link 7 of 10),
    plus 3 friction parameters per joint. The payload adds no base parameter."""
    assert panda.n_joints == 7 and panda.n_full == 70 + 21 + 10
    assert panda.rank == 7 * 7 - 6 + 21 == panda.n_parameters
    assert panda.rank_gap > 1e10  # the kept and dropped R_ii are 10 orders apart
    # An SVD of a fresh stacked regressor agrees with the QR's rank.
    rng = np.random.default_rng(99)
    q, qd, qdd = panda.random_states(60, rng)
    W = panda.regressors(q, qd, qdd, full=True).reshape(-1, panda.n_full)
    assert np.linalg.matrix_rank(W) == panda.rank
    # Y theta = Y_b K theta at fresh states for arbitrary theta, to machine precision.
    Wb = panda.regressors(q, qd, qdd).reshape(-1, panda.rank)
    for theta in rng.standard_normal((5, panda.n_full)):
        lhs, rhs = W @ theta, Wb @ panda.to_base(theta)
        assert np.abs(lhs - rhs).max() <= 1e-13 * np.abs(lhs).max() * math.sqrt(W.shape[1])
    # The map is structural: another seed and state count give the same one.
    other = RobotModel.from_urdf(example_robot_urdf("panda"), joints=PANDA_ARM, margin=0.5,
                                 identification_states=150, seed=5)
    np.testing.assert_array_equal(other.base_columns, panda.base_columns)
    np.testing.assert_allclose(other.base_map, panda.base_map[:, : other.n_full], atol=1e-9)


def test_planar_arm_base_parameters_are_the_textbook_regrouping(arm2: RobotModel) -> None:
    """Two parallel horizontal axes, link 2 at a = 0.3 m along x of link 1: six inertial base
    parameters, mx1 + a m2, mz1, Iyy1 + a^2 m2, mx2, mz2, Iyy2 (+ payload on link 2)."""
    names = arm2.parameter_names
    assert names[:6] == ("mx1R", "mz1", "Iyy1R", "mx2", "mz2", "Iyy2")
    full = arm2.full_parameter_names
    K = arm2.base_map

    def row(name: str) -> dict[str, float]:
        r = K[names.index(name)]
        return {full[j]: float(r[j]) for j in np.flatnonzero(r)}

    a = 0.3
    expected = {
        "mx1R": {"mx1": 1.0, "m2": a, "m_p": a},
        "Iyy1R": {"Iyy1": 1.0, "m2": a**2, "m_p": a**2},
        "mx2": {"mx2": 1.0, "mx_p": 1.0},
        "Iyy2": {"Iyy2": 1.0, "Iyy_p": 1.0},
    }
    for name, coefs in expected.items():
        got = row(name)
        assert got.keys() == coefs.keys(), name
        for k, v in coefs.items():
            assert got[k] == pytest.approx(v, abs=1e-12), (name, k)
    assert arm2.payload_identifiable == ("m", "mx", "mz", "Iyy")


def test_base_box_is_the_interval_image_of_the_full_box(panda: RobotModel) -> None:
    """Sound (every K theta of a full-box theta is inside) and tight per coordinate (the
    vertex c + h sign(K_i) attains the upper bound); signs and floors as documented."""
    K, box = panda.base_map, panda.box
    lo, hi = panda.full_lower, panda.full_upper
    rng = np.random.default_rng(1)
    theta = rng.uniform(lo, hi, size=(2000, panda.n_full))
    tb = panda.to_base(theta)
    assert np.all(tb >= box.lower - 1e-12) and np.all(tb <= box.upper + 1e-12)
    c, h = 0.5 * (lo + hi), 0.5 * (hi - lo)
    for i in range(panda.rank):
        vertex = c + h * np.sign(K[i])
        assert K[i] @ vertex == pytest.approx(box.upper[i], rel=1e-12, abs=1e-14)
    names = panda.full_parameter_names
    nominal = panda.theta_full_nominal
    for j, name in enumerate(names):
        if name.startswith(("m", "Ixx", "Iyy", "Izz", "fv", "fc")) and not name.startswith(
                ("mx", "my", "mz")):
            assert lo[j] >= 0.0, name  # masses, diagonal inertias, friction are >= 0
    # The URDF's Coulomb friction is 0: the box is [0, margin * RMS torque of the joint].
    fc = [j for j, n in enumerate(names) if n.startswith("fc")]
    assert np.all(nominal[fc] == 0) and np.all(lo[fc] == 0) and np.all(hi[fc] > 0)
    # Payload box from PayloadBounds(3 kg, 0.2 m): m in [0, 3], |m c| <= 0.6, Ixx <= 0.12.
    p = names.index("m_p")
    np.testing.assert_allclose(hi[p : p + 5], [3.0, 0.6, 0.6, 0.6, 0.12])
    # Estimators start strictly inside the base box.
    assert np.all(box.contains(panda.theta_nominal))


def test_friction_bounds_replace_the_friction_boxes(arm2_path: Path) -> None:
    """Explicit friction boxes: used as given; the URDF nominal kept where strictly inside,
    the midpoint where not (arm2's URDF: damping 0.1, 0.05 and friction 0.3, 0.2)."""
    model = RobotModel.from_urdf(arm2_path, margin=0.5, friction_bounds={
        "viscous": (0.0, [0.08, 1.0]), "coulomb": (0.0, 2.0), "offset": (-1.0, 1.0)})
    names = model.full_parameter_names
    col = {n: names.index(n) for n in ("fv1", "fv2", "fc1", "fc2", "off1", "off2")}
    lo, hi, nom = model.full_lower, model.full_upper, model.theta_full_nominal
    assert [hi[col[n]] for n in ("fv1", "fv2", "fc1", "fc2", "off1")] == [0.08, 1.0, 2.0, 2.0,
                                                                          1.0]
    assert lo[col["off2"]] == -1.0 and lo[col["fc1"]] == 0.0
    assert nom[col["fv1"]] == 0.04 and nom[col["fv2"]] == 0.05  # 0.1 is outside (0, 0.08)
    assert nom[col["fc1"]] == 0.3 and nom[col["off1"]] == 0.0
    with pytest.raises(SettingError, match="coulomb friction is >= 0"):
        RobotModel.from_urdf(arm2_path, margin=0.5, friction_bounds={"coulomb": (-1.0, 1.0)})


def test_payload_mass_is_recovered_from_the_base_change(panda: RobotModel) -> None:
    """All ten payload parameters of the Panda are identifiable from K_p theta_p; the mass
    enters e.g. mx6R with the 0.088 m offset of joint 7."""
    assert panda.payload_identifiable == ("m", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz",
                                          "Iyz", "Izz")
    pay = PayloadChange(time=0.0, mass=2.0, com=[0.01, 0.0, 0.15],
                        inertia=np.diag([2e-3, 2e-3, 1e-3]))
    before, after = panda.full_parameters(), panda.full_parameters(payload=pay.parameters())
    est = panda.payload_from_base_change(panda.to_base(after) - panda.to_base(before))
    np.testing.assert_allclose(est, pay.parameters(), rtol=1e-9, atol=1e-12)


# -- simulator -----------------------------------------------------------------------------------
def test_rk4_with_friction_events_converges_at_fourth_order() -> None:
    """Error against a 64-substep reference, with Coulomb reversals and stiction events on
    the way: the fitted slope of log error against log step is 4."""
    model = RobotModel.from_urdf(example_robot_urdf("double_pendulum"), margin=0.5)
    plant = RobotPlant(model, viscous=0.02, coulomb=[0.05, 0.03], offset=[0.01, -0.01])

    def torque(t: float) -> np.ndarray:
        return np.array([0.3 * np.sin(2 * t), 0.1 * np.cos(3 * t)])

    def run(sub: int):
        return simulate_robot(plant, t_end=2.0, sample_period=0.02, substeps=sub, q0=[0.3, -0.2],
                        torque=torque)

    ref = run(64)
    assert ref.stuck.any() and (np.diff(np.sign(ref.qd[:, 1])) != 0).any()  # events happened
    subs = np.array([2, 4, 8, 16])
    errors = []
    for sub in subs:
        r = run(int(sub))
        errors.append(np.abs(np.c_[r.q - ref.q, r.qd - ref.qd]).max())
    slope = np.polyfit(np.log(0.02 / subs), np.log(errors), 1)[0]
    assert 3.7 < slope < 4.6, (slope, errors)
    # Every sample not flagged stuck satisfies tau = Y(q, qd, qdd) theta exactly.
    Y = model.regressors(ref.q, ref.qd, ref.qdd, full=True)
    residual = np.einsum("snp,p->sn", Y, plant.theta_full()) - ref.tau
    ok = ~ref.stuck
    assert np.abs(residual[ok]).max() < 1e-12
    assert np.abs(residual[~ok]).max() > 1e-3  # flagged samples really differ


def test_stiction_holds_then_breaks_away_exactly(tmp_path_factory) -> None:
    """A rotor under a torque ramp k t with Coulomb friction F: stuck until t_b = F/k, then
    I qd = k (t - t_b)^2 / 2 exactly (RK4 is exact on this cubic, the event is located)."""
    model = RobotModel.from_urdf(_write(tmp_path_factory, "rotor", ROTOR_URDF), margin=0.5,
                                 friction=("viscous", "coulomb"))
    plant = RobotPlant(model, viscous=0.0, coulomb=0.5)
    I_axis = 0.02 + 2.0 * 0.05**2
    k, F = 2.0, 0.5
    rec = simulate_robot(plant, t_end=1.0, sample_period=0.01, substeps=1, q0=[0.0],
                   torque=lambda t: np.array([k * t]))
    t_b = F / k
    before = rec.t <= t_b - 1e-12
    assert np.all(rec.stuck[before, 0]) and np.all(rec.qd[before, 0] == 0.0)
    assert not rec.stuck[rec.t > t_b + 1e-9, 0].any()
    after = rec.t > t_b
    np.testing.assert_allclose(rec.qd[after, 0], k * (rec.t[after] - t_b) ** 2 / (2 * I_axis),
                               rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(rec.q[after, 0], k * (rec.t[after] - t_b) ** 3 / (6 * I_axis),
                               rtol=1e-10, atol=1e-13)


def test_payload_change_mid_step_and_noise(arm2: RobotModel) -> None:
    """The payload attaches at t_c inside a step: samples before satisfy tau = Y theta_before,
    samples after tau = Y theta_after; the noise is seeded, of the asked size, quantised."""
    plant = RobotPlant(arm2, viscous=[0.12, 0.06], coulomb=[0.25, 0.15], offset=[0.05, -0.03])
    pay = PayloadChange(time=0.5037, mass=0.6, com=[0.03, 0.0, 0.02],
                        inertia=np.diag([5e-4, 6e-4, 4e-4]))
    noise = MeasurementNoise(seed=11, torque_relative=0.01, position_std=1e-4,
                             position_quantum=2 * np.pi / 2**18)

    def torque(t: float) -> np.ndarray:
        return np.array([6.0 + 3 * np.sin(3 * t), 1.5 * np.sin(5 * t + 1)])

    rec = simulate_robot(plant, t_end=1.0, sample_period=1e-3, substeps=1, q0=[0.2, 0.3],
                   torque=torque, payload=pay, noise=noise)
    attached = rec.t >= pay.time
    assert attached.any() and not attached.all()
    assert np.all(rec.theta_full[~attached] == plant.theta_full())
    assert np.all(rec.theta_full[attached] == plant.theta_full(pay))
    Y = arm2.regressors(rec.q, rec.qd, rec.qdd, full=True)
    residual = np.einsum("snp,sp->sn", Y, rec.theta_full) - rec.tau
    assert np.abs(residual[~rec.stuck]).max() < 1e-11
    # Noise: 1 % of each joint's RMS torque, positions on the encoder grid, reproducible.
    rel = np.std(rec.tau_measured - rec.tau, axis=0) / np.sqrt(np.mean(rec.tau**2, axis=0))
    np.testing.assert_allclose(rel, 0.01, rtol=0.08)
    counts = rec.q_measured / noise.position_quantum
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)
    q_m, tau_m = noise.apply(rec.q, rec.tau)
    np.testing.assert_array_equal(tau_m, rec.tau_measured)
    np.testing.assert_array_equal(q_m, rec.q_measured)


def test_measurement_noise_is_draw_noise_by_sample(arm2: RobotModel) -> None:
    """MeasurementNoise is the project's draw_noise: torques then positions drawn sample by
    sample from one generator, scaled per joint, then quantised."""
    rng = np.random.default_rng(3)
    q, tau = rng.normal(size=(50, 2)), rng.normal(size=(50, 2))
    noise = MeasurementNoise(seed=5, torque_std=[0.1, 0.2], position_std=1e-3,
                             torque_quantum=1e-3)
    q_m, tau_m = noise.apply(q, tau)
    g = np.random.default_rng(5)
    e_tau, e_q = g.standard_normal((50, 2)), g.standard_normal((50, 2))
    np.testing.assert_array_equal(tau_m, 1e-3 * np.round((tau + [0.1, 0.2] * e_tau) / 1e-3))
    np.testing.assert_array_equal(q_m, q + 1e-3 * e_q)
    by_rows = draw_noise(["a", "b", "c"], 4, {"c": 2.0, "a": 0.5}, 9, by="sample")
    e = np.random.default_rng(9).standard_normal((4, 2))
    np.testing.assert_array_equal(by_rows, np.column_stack([0.5 * e[:, 1], np.zeros(4),
                                                            2.0 * e[:, 0]]))


def test_robot_plant_runs_in_simulate_closed_loop(arm2: RobotModel) -> None:
    """RobotPlant is an AbstractPlant: simulate_closed_loop with a fixed computed-torque
    controller gives simulate_robot's run bit for bit (payload attached mid-step), and the
    one ComputedTorque's certainty-equivalence mode is its fixed mode on full_from_base."""
    traj = FourierTrajectory(base_frequency=2 * np.pi / 2.0, q0=np.array([0.2, -0.3]),
                             a=np.array([[0.4, -0.2], [0.3, 0.1]]),
                             b=np.array([[0.1, 0.2], [-0.3, 0.2]]))
    pay = PayloadChange(time=0.3037, mass=0.6, com=[0.03, 0.0, 0.02],
                        inertia=np.diag([5e-4, 6e-4, 4e-4]))
    fixed = ComputedTorque(arm2, traj, kp=400.0, kd=40.0, theta=arm2.theta_full_nominal)
    plant = RobotPlant(arm2, viscous=[0.12, 0.06], coulomb=[0.25, 0.15], offset=0.05,
                       substeps=2, payload=pay)
    q0, qd0, _ = traj.evaluate(0.0)
    rec = simulate_robot(plant, t_end=0.6, sample_period=1e-3, substeps=2, q0=q0, qd0=qd0,
                         controller=fixed, payload=pay)
    loop = simulate_closed_loop(plant, fixed, x0=np.concatenate((q0, qd0)), t_end=0.6,
                                sample_period=1e-3)
    assert loop.status == "completed"
    np.testing.assert_array_equal(loop.states, np.hstack((rec.q, rec.qd)))
    np.testing.assert_array_equal(loop.inputs, rec.tau)
    np.testing.assert_array_equal(loop.record.signals, rec.signals())
    np.testing.assert_array_equal(loop.record.theta, arm2.to_base(rec.theta_full))
    ce = ComputedTorque(arm2, traj, kp=400.0, kd=40.0)
    theta_b = arm2.to_base(plant.theta_full(pay))
    x = np.concatenate((q0 + 0.01, qd0 - 0.02))
    same = ComputedTorque(arm2, traj, kp=400.0, kd=40.0, theta=arm2.full_from_base(theta_b))
    np.testing.assert_array_equal(ce.command(np.empty(0), 0.1, x, theta_b, 1e-3)[0],
                                  same.command(np.empty(0), 0.1, x, None, 1e-3)[0])
    # With no estimator in simulate_robot, the certainty-equivalence controller runs on the
    # plant's own parameters of each sample: the true schedule, bit for bit.
    before, after = arm2.to_base(plant.theta_full()), theta_b

    def truth(t: float) -> np.ndarray:
        return arm2.full_from_base(after if t >= pay.time else before)

    scheduled = ComputedTorque(arm2, traj, kp=400.0, kd=40.0, theta=truth)
    runs = [simulate_robot(plant, t_end=0.6, sample_period=1e-3, substeps=2, q0=q0, qd0=qd0,
                           controller=c, payload=pay) for c in (ce, scheduled)]
    np.testing.assert_array_equal(runs[0].q, runs[1].q)
    np.testing.assert_array_equal(runs[0].tau, runs[1].tau)


# -- trajectories and estimation ------------------------------------------------------------------
def test_fourier_trajectory_derivatives_and_rest_start() -> None:
    traj = FourierTrajectory(base_frequency=2 * np.pi / 5, q0=[0.1, -0.2],
                             a=[[0.3, -0.2, 0.1], [0.5, 0.1, -0.4]],
                             b=[[0.2, 0.1, -0.3], [-0.1, 0.3, 0.2]])
    t = np.linspace(0, 10, 401)
    q, qd, qdd = traj.evaluate(t)
    h = 1e-5
    qp, qdp, _ = traj.evaluate(t + h)
    qm, qdm, _ = traj.evaluate(t - h)
    np.testing.assert_allclose((qp - qm) / (2 * h), qd, atol=1e-8)
    np.testing.assert_allclose((qdp - qdm) / (2 * h), qdd, atol=1e-8)
    np.testing.assert_allclose(traj.evaluate(t + traj.period)[0], q, atol=1e-12)  # periodic


def test_two_joint_robot_estimated_to_one_percent(arm2_path: Path) -> None:
    """Noise-free closed loop (computed torque tracking an optimised trajectory), RLS on the
    samples of linear_regression().samples(Z): every base parameter within 1 %."""
    model = RobotModel.from_urdf(arm2_path, margin=0.5)
    ex = optimise_excitation(model, harmonics=3, period=4.0, seed=1, max_iterations=30)
    assert ex.condition_number < ex.condition_number_initial
    table = ex.to_pandas()
    assert table.loc[0, "condition_number"] == ex.condition_number
    assert table.loc[0, "limit_use.torque"] == ex.limit_use["torque"]
    plant = RobotPlant(model, viscous=[0.12, 0.06], coulomb=[0.25, 0.15],
                       offset=[0.05, -0.03])
    truth = model.to_base(plant.theta_full())
    assert np.all(model.box.contains(truth))
    traj = ex.trajectory
    q0 = traj.evaluate(0.0)[0]
    rec = simulate_robot(plant, t_end=4.0, sample_period=1e-3, substeps=1, q0=q0,
                   controller=ComputedTorque(model, traj, kp=400.0, kd=40.0,
                                             theta=model.theta_full_nominal))
    reg = model.linear_regression()
    assert (reg.m, reg.n, reg.signals) == (2, 12, model.signals)
    samples = reg.samples(rec.signals())
    np.testing.assert_array_equal(samples.A[123], model.regressor(rec.q[123], rec.qd[123],
                                                                  rec.qdd[123]))
    keep = rec.consistent
    rls = RecursiveLeastSquares(forgetting_factor=1.0, initial_covariance=1e4,
                                covariance_bound=None, theta0=model.theta_nominal)
    run = rls.run(samples.A[keep], samples.y[keep], 1e-3)
    rel = np.abs(rls.theta(run.final_state) - truth) / np.abs(truth)
    assert rel.max() < 0.01
    # Exactly consistent data: the only error left is the prior's pull, ~1/(p0 lambda_min).
    assert rel.max() < 1e-5


def test_panda_rank_and_condition_at_an_optimised_trajectory(panda: RobotModel) -> None:
    """The Panda (7 arm joints, fingers locked) at a short optimisation budget: the condition
    number drops, the dense-grid check agrees, and every limit is respected."""
    t0 = time.perf_counter()
    # Bounded by iterations, not time, so the result does not depend on the machine load.
    ex = optimise_excitation(panda, harmonics=5, period=10.0, seed=0, max_iterations=15,
                             max_seconds=60.0)
    seconds = time.perf_counter() - t0
    print(f"\nPanda: rank {panda.rank} (full {panda.n_full}), cond at random states "
          f"{panda.condition_number:.1f}, optimised trajectory cond {ex.condition_number:.1f} "
          f"(dense {ex.condition_number_dense:.1f}, start {ex.condition_number_initial:.0f}), "
          f"{seconds:.1f} s, limit use {ex.limit_use}")
    assert ex.condition_number < 0.5 * ex.condition_number_initial
    assert ex.condition_number_dense == pytest.approx(ex.condition_number, rel=0.2)
    assert ex.limit_use["position"] <= 1.0 and ex.limit_use["velocity"] <= 1.0
    assert ex.limit_use["torque"] <= 1.0
    _, qd, qdd = ex.trajectory.evaluate(0.0)
    np.testing.assert_allclose(np.r_[qd, qdd], 0.0, atol=1e-9)  # starts at rest


def test_docstring_examples_run() -> None:
    import doctest

    import hopfield_id.robots.model

    result = doctest.testmod(hopfield_id.robots.model, verbose=False)
    assert result.attempted >= 5 and result.failed == 0


# -- errors ----------------------------------------------------------------------------------------
def test_bad_inputs_raise_clear_errors(arm2_path: Path, arm2: RobotModel) -> None:
    cases = [
        (lambda: RobotModel.from_urdf(arm2_path, margin=0.5, joints=["shouldr"]), ModelError,
         "did you mean 'shoulder'"),
        (lambda: RobotModel.from_urdf(arm2_path, margin=0.5, friction=("viscus",)),
         SettingError, "did you mean 'viscous'"),
        (lambda: RobotModel.from_urdf(arm2_path, margin=0.0), SettingError, "margin"),
        (lambda: RobotModel.from_urdf(arm2_path.with_name("missing.urdf"), margin=0.5),
         ModelError, "does not exist"),
        (lambda: RobotModel.from_urdf(arm2_path, margin=0.5, payload=True), SettingError,
         "PayloadBounds"),
        (lambda: example_robot_urdf("pand"), ModelError, "did you mean 'panda'"),
        (lambda: arm2.regressor([0.0], [0.0], [0.0]), DataError, "shape (2,)"),
        (lambda: arm2.linear_regression().samples(np.zeros((3, 5))), DataError, "tau2"),
        (lambda: optimise_excitation(
            RobotModel.from_urdf(example_robot_urdf("double_pendulum"), margin=0.5),
            harmonics=2, period=2.0, seed=0), SettingError, "no velocity limit"),
        (lambda: RobotPlant(RobotModel.from_urdf(arm2_path, margin=0.5, friction=("viscous",)),
                            offset=0.1), SettingError, "no offset friction"),
        (lambda: PayloadChange(time=1.0, mass=1.0, com=[0, 0, 0],
                               inertia=np.diag([1.0, 0.1, 0.1])), SettingError,
         "principal moments"),
        (lambda: simulate_robot(RobotPlant(arm2), t_end=1.0, sample_period=1e-3, substeps=1,
                          q0=[0, 0]), SettingError, "exactly one of"),
        (lambda: JointLimits(lower=[0.0], upper=[-1.0], velocity=[1.0], effort=[1.0]),
         SettingError, "lower[0]"),
    ]
    for make, error, fragment in cases:
        with pytest.raises(error) as info:
            make()
        assert fragment in str(info.value), (fragment, str(info.value))
