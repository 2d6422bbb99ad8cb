"""Robots on the one interface (issue 14, phase 2): records through replay, OnlineEstimator,
robot files and named robots, estimate with a robot file, the panda scenario of compare,
and ``example panda --quick`` against its own targets."""

from __future__ import annotations

import importlib.metadata
import json
from pathlib import Path

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")
try:  # the example-robot-data wheel has URDF files but no importable module
    importlib.metadata.distribution("example-robot-data")
except importlib.metadata.PackageNotFoundError:
    pytest.skip("example-robot-data is not installed", allow_module_level=True)

from _robot_urdfs import ARM2_URDF  # noqa: E402
from hopfield_id.cli import main  # noqa: E402
from hopfield_id.control import ComputedTorque  # noqa: E402
from hopfield_id.data.derivatives import StateVariableFilter  # noqa: E402
from hopfield_id.data.robot_files import (  # noqa: E402
    is_robot_reference,
    load_robot_file,
    resolve_robot,
    robot_spec_from_toml_text,
)
from hopfield_id.errors import DataError, ModelFileError, SettingError  # noqa: E402
from hopfield_id.estimators import RecursiveLeastSquares  # noqa: E402
from hopfield_id.robots import RobotModel, optimise_excitation  # noqa: E402
from hopfield_id.simulation import OnlineEstimator, replay  # noqa: E402
from hopfield_id.simulation.robot_plant import RobotPlant, simulate_robot  # noqa: E402
from hopfield_id.simulation.robot_record import robot_record  # noqa: E402

TS = 1e-3


@pytest.fixture(scope="module")
def arm2_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("urdf") / "arm2.urdf"
    path.write_text(ARM2_URDF)
    return path


def _run(model: RobotModel, plant: RobotPlant, t_end: float = 4.0):
    ex = optimise_excitation(model, harmonics=3, period=4.0, seed=1, max_iterations=30)
    traj = ex.trajectory
    return simulate_robot(plant, t_end=t_end, sample_period=TS, substeps=1,
                          q0=traj.evaluate(0.0)[0],
                          controller=ComputedTorque(model, traj, kp=400.0, kd=40.0,
                                                    theta=model.theta_full_nominal))


@pytest.fixture(scope="module")
def arm2_coulomb(arm2_path: Path):
    """Viscous, Coulomb (with stiction at reversals) and offset friction, noise free."""
    model = RobotModel.from_urdf(arm2_path, margin=0.5)
    plant = RobotPlant(model, viscous=[0.12, 0.06], coulomb=[0.25, 0.15],
                       offset=[0.05, -0.03])
    return model, plant, _run(model, plant)


@pytest.fixture(scope="module")
def arm2_smooth(arm2_path: Path):
    """Viscous and offset friction only: no stiction, every sample consistent (a stream)."""
    model = RobotModel.from_urdf(arm2_path, margin=0.5, friction=("viscous", "offset"))
    plant = RobotPlant(model, viscous=[0.12, 0.06], offset=[0.05, -0.03])
    return model, plant, _run(model, plant)


def _rls(model: RobotModel) -> RecursiveLeastSquares:
    return RecursiveLeastSquares(forgetting_factor=1.0, initial_covariance=1e4,
                                 covariance_bound=None, theta0=model.theta_nominal)


# -- the record and replay ------------------------------------------------------------------
def test_two_joint_robot_through_replay_to_one_percent(arm2_coulomb) -> None:
    """robot_record -> replay: every base parameter within 1 % (noise free); the equations of
    stuck joints are exactly the inconsistent ones and are zero-weighted."""
    model, plant, run = arm2_coulomb
    rec = robot_record(run, model)
    truth = model.to_base(plant.theta_full())
    np.testing.assert_array_equal(rec.theta, np.broadcast_to(truth, rec.theta.shape))
    assert rec.sample_period == pytest.approx(TS, rel=1e-12)
    assert rec.signal_names == model.signals
    # Zero-weighted rows: exactly the stuck joints' equations, which Y theta does not fit.
    raw = model.linear_regression().samples(run.signals())
    residual = raw.y - np.einsum("kmn,n->km", raw.A, truth)
    assert rec.info["zero_weighted_rows"] == int(run.stuck.sum()) > 0
    assert np.abs(residual[~run.stuck]).max() < 1e-10
    assert np.abs(residual[run.stuck]).max() > 1e-3
    assert np.all(rec.regression.A[run.stuck] == 0) and np.all(rec.regression.y[run.stuck] == 0)
    result = replay({"rls": _rls(model)}, rec)
    final = _rls(model).theta(result.estimates["rls"].final_state)
    assert np.max(np.abs(final - truth) / np.abs(truth)) < 0.01
    # The pipeline's named table knows the robot's names.
    df = result.to_dataframe()
    assert f"rls.{model.parameter_names[0]}" in df and "rls.prediction_error.tau2" in df
    # Scaling each joint's equation changes nothing for exact data.
    scaled = robot_record(run, model, torque_scale="rms")
    final_s = _rls(model).theta(_rls(model).run(scaled.A, scaled.y, TS).final_state)
    assert np.max(np.abs(final_s - truth) / np.abs(truth)) < 0.01
    np.testing.assert_allclose(scaled.y * np.array(scaled.info["torque_scale"]), rec.y,
                               rtol=1e-13, atol=1e-13)


def test_two_joint_robot_through_the_online_estimator(arm2_smooth, tmp_path: Path) -> None:
    """OnlineEstimator on a RobotModel: within 1 % noise free, bit-identical to the batch run
    row by row, checkpoints resume bit for bit, and another robot's checkpoint is refused."""
    model, plant, run = arm2_smooth
    truth = model.to_base(plant.theta_full())
    Z = run.signals()
    samples = model.linear_regression().samples(Z)
    est = _rls(model)
    batch = est.run(samples.A, samples.y, TS).theta
    online = OnlineEstimator(model, est)
    assert online.required == model.signals
    got = []
    for k, (tk, row) in enumerate(zip(run.t, Z, strict=True)):
        if k == 1700:
            online.save(tmp_path / "ck.npz")
            online = OnlineEstimator.load(tmp_path / "ck.npz", model, est)
        got.append(online.update(tk, row))
    got = np.array(got)
    assert np.array_equal(got, batch)  # bit-identical, not approximately equal
    assert np.max(np.abs(got[-1] - truth) / np.abs(truth)) < 0.01
    # A mapping sample gives the same estimate as an array sample.
    by_name = OnlineEstimator(model, est)
    for tk, row in zip(run.t[:50], Z[:50], strict=True):
        by_name.update(tk, dict(zip(model.signals, row, strict=True)))
    assert np.array_equal(by_name.theta, batch[49])  # sample 49 waits for the next time
    # The fingerprint covers the robot's regression: another margin is another model.
    other = RobotModel.from_urdf(_urdf_of(tmp_path), margin=0.6,
                                 friction=("viscous", "offset"))
    with pytest.raises(DataError, match="different model"):
        OnlineEstimator.load(tmp_path / "ck.npz", other, _rls(other))


def _urdf_of(tmp_path: Path) -> Path:
    path = tmp_path / "arm2.urdf"
    path.write_text(ARM2_URDF)
    return path


def test_online_estimator_refuses_the_filter_path_and_non_models(arm2_smooth) -> None:
    model, _, _ = arm2_smooth
    svf = StateVariableFilter(order=2, cutoff=50.0, sample_period=TS)
    with pytest.raises(SettingError, match=r"signal_filter.*numeric.*signal_filter=None"):
        OnlineEstimator(model, _rls(model), signal_filter=svf)
    with pytest.raises(SettingError, match="model must be a GrayBoxModel or a model with a "
                                           "numeric regression"):
        OnlineEstimator(object(), _rls(model))  # type: ignore[arg-type]


# -- robot files ---------------------------------------------------------------------------
GOOD = """# a robot file
[robot]
urdf = "arm2.urdf"
margin = 0.5
friction = ["viscous", "offset"]

[robot.friction_bounds]
viscous = [0.0, [1.0, 0.5]]

[robot.payload]
mass = 1.0
radius = 0.1

[channels]
tau1 = "torque_shoulder"
"""


def test_robot_file_builds_the_model_it_describes(arm2_path: Path, tmp_path: Path) -> None:
    (tmp_path / "arm2.urdf").write_text(ARM2_URDF)
    path = tmp_path / "arm.toml"
    path.write_text(GOOD)
    assert is_robot_reference(path) and is_robot_reference("robot:panda")
    assert not is_robot_reference("manipulator")
    robot = load_robot_file(path)
    direct = RobotModel.from_urdf(arm2_path, margin=0.5, friction=("viscous", "offset"),
                                  friction_bounds={"viscous": (0.0, [1.0, 0.5])},
                                  payload=robot.model.payload)
    assert robot.model.parameter_names == direct.parameter_names
    np.testing.assert_array_equal(robot.model.box.upper, direct.box.upper)
    assert robot.channels == {"tau1": "torque_shoulder"}
    assert robot.model.payload.mass == 1.0 and robot.model.payload.radius == 0.1
    assert robot.spec.describe()["friction_bounds"] == {"viscous": [0.0, [1.0, 0.5]]}
    assert resolve_robot(path).model.regression_description() == \
        robot.model.regression_description()


@pytest.mark.parametrize(("text", "line", "message"), [
    ("[robot]\nexample = 'panda'\nmargn = 0.5\n", 3,
     "unknown key 'margn' in [robot] (did you mean 'margin'?)"),
    ("[robot]\nexample = 'panda'\n", 1, "needs margin"),
    ("[robot]\nexample = 'panda'\nurdf = 'x.urdf'\nmargin = 0.5\n", 1,
     "exactly one of example"),
    ("[robot]\nexample = 'pandaa'\nmargin = 0.5\n", 2, "did you mean 'panda'"),
    ("[robot]\nexample = 'panda'\nmargin = -1\n", 3, "robot.margin must be > 0"),
    ("[robot]\nexample = 'panda'\nmargin = 0.5\njoints = 'panda_joint1'\n", 4,
     "robot.joints must be a list of strings"),
    ("[robot]\nexample = 'panda'\nmargin = 0.5\n[robot.friction_bounds]\ncoulom = [0, 1]\n",
     5, "unknown key 'coulom' in [robot.friction_bounds] (did you mean 'coulomb'?)"),
    ("[robot]\nexample = 'panda'\nmargin = 0.5\n[robot.friction_bounds]\ncoulomb = [0]\n",
     5, "must be [lower, upper]"),
    ("[robot]\nexample = 'panda'\nmargin = 0.5\n[robot.payload]\nmass = 3.0\n", 4,
     "needs radius"),
    ("[robot]\nexample = 'panda'\nmargin = 0.5\n[robot.payload]\nmass = 3\nradius = 0.2\n"
     "colour = 'red'\n", 7, "unknown key 'colour' in [robot.payload]"),
    ("[robot]\nexample = 'panda'\nmargin = 0.5\nseed = 1.5\n", 4,
     "robot.seed must be a non-negative integer"),
    ("[robots]\nexample = 'panda'\n", 1, "unknown key 'robots' in the top level (did you "
                                         "mean 'robot'?)"),
    ("[robot]\nurdf = 'missing.urdf'\nmargin = 0.5\n", 2, "does not exist"),
    ("[robot\nmargin = 0.5\n", 1, "invalid TOML"),
    ("[robot]\nexample = 'panda'\nmargin = 0.5\nlocked = 3\n", 4,
     "robot.locked must be a table"),
])
def test_robot_file_errors_are_located(text: str, line: int, message: str,
                                       tmp_path: Path) -> None:
    with pytest.raises(ModelFileError) as info:
        robot_spec_from_toml_text(text, source="r.toml", base_dir=tmp_path)
    assert info.value.line == line, str(info.value)
    assert message in str(info.value)
    assert str(info.value).startswith(f"r.toml:{line}:")


def test_errors_of_the_model_itself_point_at_the_key(tmp_path: Path) -> None:
    (tmp_path / "arm2.urdf").write_text(ARM2_URDF)
    path = tmp_path / "bad.toml"
    path.write_text("[robot]\nurdf = 'arm2.urdf'\nmargin = 0.5\njoints = ['shouldr']\n")
    with pytest.raises(ModelFileError, match=r"bad.toml:4: joints: 'shouldr'.*did you mean "
                                             "'shoulder'"):
        load_robot_file(path)
    path.write_text(GOOD.replace('tau1 = "torque_shoulder"', 'tau9 = "x"'))
    with pytest.raises(ModelFileError, match=r"bad.toml:15: \[channels\] names unknown "
                                             "signal 'tau9'"):
        load_robot_file(path)
    with pytest.raises(SettingError, match="unknown robot 'robot:pandaa' \\(did you mean "
                                           "'robot:panda'"):
        resolve_robot("robot:pandaa")


# -- estimate with a robot file ----------------------------------------------------------------
def test_estimate_command_with_a_robot_file(arm2_smooth, tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    """``hopfield-id estimate ROBOT.toml DATA.csv --method rls``: a recorded run of the arm
    (a file with the columns the robot file maps) estimated to 1 %."""
    model, plant, run = arm2_smooth
    (tmp_path / "arm2.urdf").write_text(ARM2_URDF)
    robot = tmp_path / "arm.toml"
    robot.write_text("[robot]\nurdf = 'arm2.urdf'\nmargin = 0.5\n"
                     "friction = ['viscous', 'offset']\n[channels]\ntau1 = 'torque_shoulder'\n")
    df = run.to_dataframe().rename(columns={"tau1": "torque_shoulder"})
    df.to_csv(tmp_path / "run.csv", index=False, float_format="%.17g")
    out = tmp_path / "out"
    code = main(["estimate", str(robot), str(tmp_path / "run.csv"), "--method", "rls",
                 "--forgetting-factor", "1.0", "--out", str(out), "--no-progress"])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    truth = dict(zip(model.parameter_names, model.to_base(plant.theta_full()), strict=True))
    rel = [abs(summary["final"][p] - v) / abs(v) for p, v in truth.items()]
    assert max(rel) < 0.01
    # Velocities missing from the file: a clear error naming the fix.
    df.drop(columns=["qd1"]).to_csv(tmp_path / "noqd.csv", index=False)
    capsys.readouterr()
    code = main(["estimate", str(robot), str(tmp_path / "noqd.csv"), "--method", "rls",
                 "--forgetting-factor", "1.0", "--out", str(tmp_path / "out2"),
                 "--no-progress"])
    assert code != 0
    err = capsys.readouterr().err
    assert "no column for qd1" in err and "derivatives" in err


# -- compare and example on the Panda ----------------------------------------------------------
@pytest.fixture(scope="module")
def panda_quick(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    """``hopfield-id example panda --quick`` once, in this process."""
    out = tmp_path_factory.mktemp("panda")
    assert main(["example", "panda", "--quick", "--out", str(out), "--no-progress"]) == 0
    return out, json.loads((out / "summary.json").read_text())


def test_example_panda_quick_meets_its_targets(panda_quick) -> None:
    """The targets that hold in the quick run are asserted; the others are checked to be
    reported as missed (summary and report.md), by the numbers that miss them.

    Quick run (12 s at 500 Hz, payload at 5 s), measured: RLS validation error at most
    0.6 % noise free (target 2 %), payload mass within 5 % after 3.75 s at both noise levels
    (target 5 s); its error at 1 % noise is 1.25 x the noise floor (target 1.2: missed in the
    quick run, met at 1.01 in the full one, where 10 s follow the grasp instead of 7). The
    Hopfield network and the gradient law miss every target (validation errors of tens of
    per cent: cond(D R D) ~ 1e7, see docs/robots.md); the Kalman filter misses the
    validation targets.
    """
    out, s = panda_quick
    for name in ("summary.json", "report.md", "parameter_errors.png", "payload_mass.png",
                 "validation_torques.png", "validation_torques_noise.png"):
        assert (out / name).stat().st_size > 0
    rb, rc, tg = s["robot"], s["records"], s["targets"]
    assert rb["base_parameters"] == 64 and rb["full_parameters"] == 101
    assert rb["payload_identifiable"][0] == "m"
    # Invariants of the setup: the truth predicts the validation torques exactly, and the
    # payload mass comes back from the true base-parameter change.
    assert max(rc["validation_error_of_the_truth"]) < 1e-10
    assert rc["payload_mass_from_true_base_change"] == pytest.approx(2.0, rel=1e-9)
    assert rc["zero_weighted_rows"] > 0
    # beta is the stated rule, Ts tr(D R D) / (2 M m).
    dz = s["design"]
    assert dz["beta"] == pytest.approx(rc["sample_period"] * dz["trace_DRD"] / (2 * 0.1 * 7))
    rls = s["estimators"]["rls"]
    assert rls["noise_free"]["validation_relative_error_max"] <= tg["validation_relative"]
    for level in ("noise_free", "noise_1pct"):
        assert rls[level]["payload_mass_settling_s"] <= tg["payload_seconds"]
        assert abs(rls[level]["payload_mass_at_window"] - 2.0) <= 0.05 * 2.0
    assert s["meets"]["rls"]["validation_noise_free"]
    assert s["meets"]["rls"]["payload_mass_noise_1pct"]
    # The default estimator meets every target of the example (measured: validation error
    # 1.4e-5 noise free and 1.009 x the noise floor at 1 %, the payload mass within 5 %
    # 1.91 s (noise free) and 1.97 s (1 %) after the grasp).
    rec = s["estimators"]["recommended"]
    assert all(s["meets"]["recommended"].values()), s["meets"]["recommended"]
    for level in ("noise_free", "noise_1pct"):
        assert rec[level]["payload_mass_settling_s"] <= tg["payload_seconds"]
        assert abs(rec[level]["payload_mass_at_window"] - 2.0) <= 0.05 * 2.0
    assert rec["noise_free"]["validation_relative_error_max"] <= tg["validation_relative"]
    assert rec["noise_1pct"]["validation_floor_ratio_max"] <= tg["validation_floor_ratio"]
    # Every verdict agrees with its number, and every miss is reported in report.md.
    report = (out / "report.md").read_text()
    for name, meets in s["meets"].items():
        e = s["estimators"][name]
        assert meets["validation_noise_free"] == (
            e["noise_free"]["validation_relative_error_max"] <= tg["validation_relative"])
        assert meets["validation_noise_floor"] == (
            e["noise_1pct"]["validation_floor_ratio_max"] <= tg["validation_floor_ratio"])
        if not meets["validation_noise_free"]:
            assert f"- {name}: validation error" in report
    for name in ("hopfield", "gradient"):
        assert not s["meets"][name]["validation_noise_free"]
        assert s["estimators"][name]["noise_free"]["validation_relative_error_max"] > 0.02


def test_compare_runs_the_panda_scenario() -> None:
    """``compare`` on the registered robot scenario (its record from the robot simulator):
    the regression family only, and a clear refusal of the signal family."""
    from hopfield_id.studies.comparison import compare
    from hopfield_id.studies.scenarios import SCENARIOS, get_scenario

    assert "panda" in SCENARIOS
    scenario = get_scenario("panda", quick=True)
    result = compare(scenario, ["rls"], timing_repeats=0)
    rec = result.record
    assert rec.model is scenario.model and rec.theta.shape == (len(rec), 64)
    assert np.all(scenario.model.box.contains(rec.theta))
    assert result.metrics[0].estimator == "rls"
    assert np.isfinite(result.runs["rls"].theta).all()
    assert scenario.describe()["events"] == [5.0]
    with pytest.raises(SettingError, match=r"estimator\(s\) ekf need a gray-box model's "
                                           r"symbolic equations, and scenario 'panda' has a "
                                           r"numeric regression only \(a robot\); "
                                           "choose from recommended, hopfield"):
        compare(scenario, ["ekf"], timing_repeats=0)
    # Built anyway, a signal-family estimator says why it cannot run on a robot.
    from hopfield_id.estimators.registry import ESTIMATORS

    with pytest.raises(SettingError, match="signal-family estimators"):
        ESTIMATORS["ekf"].build(scenario.problem())
