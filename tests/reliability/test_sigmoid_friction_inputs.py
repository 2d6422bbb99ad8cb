"""Hostile inputs to the sigmoid friction second stage (`hopfield_id.studies.real_robot_friction`).

A setting of the wrong type or range, a non-finite or overflowing sample, a time step
<= 0 or a joint that never moves (the sigmoid is then unidentifiable) is one
``SettingError`` or ``DataError`` naming the argument and the fix, raised before any
estimator runs; velocities of a fast joint give finite estimates (the model's sigmoid is
written with ``tanh``, whose derivatives do not overflow).
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hopfield_id.errors import DataError, SettingError
from hopfield_id.studies import real_robot_friction as F

DATA = Path(__file__).resolve().parents[2] / "data" / "panda_gaz2019"
RECORD = ("exciting_traj_time.txt", "exciting_traj_positions.txt",
          "exciting_traj_velocity.txt", "exciting_traj_torques.txt")
N = 300


def _samples(amplitude: float = 1.0, truth: tuple[float, ...] = (2.0, 10.0, 0.01)
             ) -> dict[str, Any]:
    rng = np.random.default_rng(0)
    qd = rng.uniform(-amplitude, amplitude, N)
    r = F.sigmoid_friction(qd, truth) + 0.05 * rng.normal(size=N)
    lower, upper, nominal = F.sigmoid_box(r, 1.0)
    return {"qd": qd, "r": r, "dt": np.full(N, 1e-3), "lower": lower, "upper": upper,
            "nominal": nominal, "measurement_noise": 0.01, "estimators": ("ekf",)}


def _fit(**edits: Any) -> Any:
    args = _samples()
    args.update(edits)
    return F.fit_sigmoid_friction(args.pop("qd"), args.pop("r"), args.pop("dt"), **args)


_NAN_FIRST = np.r_[np.nan, np.ones(N - 1)]

#: id -> (edit of fit_sigmoid_friction's arguments, error class, text the message holds)
FIT_CASES: dict[str, tuple[dict[str, Any], type[Exception], str]] = {
    "a joint that never moves": ({"qd": np.zeros(N)}, DataError,
                                 "qd: the velocity takes 0 distinct nonzero value(s)"),
    "two velocities only": ({"qd": np.tile([0.5, -0.5], N // 2)}, DataError,
                            "unidentifiable"),
    "NaN velocity": ({"qd": _NAN_FIRST}, DataError, "qd: 1 of 300 values are not finite"),
    "inf residual": ({"r": -np.inf * _NAN_FIRST ** 0}, DataError, "r: 300 of 300"),
    "zero time steps": ({"dt": np.zeros(N)}, DataError, "dt: 300 hold times are <= 0"),
    "negative time steps": ({"dt": np.full(N, -1e-3)}, DataError, "hold times are <= 0"),
    "NaN time steps": ({"dt": np.full(N, np.nan)}, DataError, "dt: 300 of 300"),
    "velocities whose squares overflow": ({"qd": np.full(N, 1e300) * np.arange(N)},
                                          DataError, "sum of squares overflows"),
    "residuals whose squares overflow": ({"r": np.full(N, 1e300)}, DataError,
                                         "r: values up to 1e+300"),
    "text beta_scale": ({"beta_scale": "2"}, SettingError,
                        "beta_scale must be a real number; got str"),
    "zero beta_scale": ({"beta_scale": 0.0}, SettingError, "beta_scale must be a finite"),
    "NaN ekf_prior_scale": ({"ekf_prior_scale": float("nan")}, SettingError,
                            "ekf_prior_scale must be a finite number > 0"),
    "huge ekf_prior_scale": ({"ekf_prior_scale": 1e300}, SettingError,
                             "ekf_prior_scale = 1e+300 is outside [1e-06, 1e+06]"),
    "tiny beta_scale": ({"beta_scale": 1e-300}, SettingError, "is outside [1e-06, 1e+06]"),
    "a box of two numbers": ({"lower": np.zeros(2)}, SettingError,
                             "lower must be three finite numbers"),
    "a nominal outside the box": ({"nominal": np.array([1e6, 10.0, 0.0])}, SettingError,
                                  "must lie strictly inside the box"),
    "unknown estimator": ({"estimators": ("kalman",)}, SettingError,
                          "estimators: unknown ['kalman']"),
}


@pytest.mark.parametrize("case", list(FIT_CASES))
def test_a_bad_fit_input_is_one_named_error(case: str) -> None:
    edits, error, expected = FIT_CASES[case]
    with pytest.raises(error) as info:
        _fit(**edits)
    assert expected in str(info.value) and "\n" not in str(info.value), str(info.value)


@pytest.mark.parametrize(("tau", "coulomb", "expected"), [
    (np.array([1.0, np.nan, 2.0]), 1.0, "tau: 1 of the joint's identification torques are "
                                        "not finite"),
    (np.array([-1e308, 1e308]), 1.0, "tau: the torque range overflows (-1e+308 to 1e+308)"),
    (np.ones(4), 1.0, "constant (or empty)"),
    (np.array([0.0, 1.0]), float("nan"), "coulomb must be a finite Coulomb level"),
])
def test_a_bad_box_input_is_one_named_error(tau: np.ndarray, coulomb: float,
                                            expected: str) -> None:
    with pytest.raises((DataError, SettingError), match=None) as info:
        F.sigmoid_box(tau, coulomb)
    assert expected in str(info.value), str(info.value)


@pytest.mark.parametrize("phi", [(1.0, 2.0), ("a", 2.0, 3.0), None])
def test_a_bad_phi_is_a_setting_error(phi: Any) -> None:
    with pytest.raises(SettingError, match="phi must be three real numbers"):
        F.sigmoid_friction([0.1], phi)


@pytest.mark.parametrize("joints", [(), (0,), (8,), (1, 1), ("a",), (1.5,), (True,), 3,
                                    ("2",), None])
def test_bad_joints_are_refused_before_the_folder_is_read(joints: Any) -> None:
    with pytest.raises(SettingError, match="joints must be"):
        F.run_panda_sigmoid_friction("/nonexistent", joints=joints)


@pytest.mark.parametrize(("setting", "value"), [("beta_scale", float("nan")),
                                                ("ekf_prior_scale", 0.0),
                                                ("cutoff", float("inf"))])
def test_bad_scales_are_refused_before_the_folder_is_read(setting: str, value: float
                                                          ) -> None:
    with pytest.raises(SettingError, match=f"{setting} must be a finite number > 0"):
        F.run_panda_sigmoid_friction("/nonexistent", joints=(1,), **{setting: value})


def test_fast_joint_velocities_give_finite_estimates_inside_the_box() -> None:
    # |phi2 qd| reaches 1000: exp(x)**2 of the exp form overflows there (NaN after one
    # sample of the network); tanh's derivatives stay finite.
    args = _samples(amplitude=10.0, truth=(2.0, 90.0, 0.01))
    args["nominal"] = np.array([args["nominal"][0], 95.0, 0.0])
    args["estimators"] = ("hopfield_exact", "hopfield_order1_moving")
    phi, _, _ = F.fit_sigmoid_friction(args.pop("qd"), args.pop("r"), args.pop("dt"),
                                       **args)
    for name, value in phi.items():
        assert np.all(np.isfinite(value)), name
        assert value[0] == pytest.approx(2.0, rel=0.01), (name, value)


@pytest.mark.skipif(not (DATA / RECORD[0]).is_file(),
                    reason="the record of Gaz et al. 2019 is not in this checkout")
def test_a_record_whose_joint_never_moves_names_the_joint(tmp_path: Path) -> None:
    rows = 3000
    for name in RECORD:
        lines = (DATA / name).read_text().splitlines()
        keep = lines[:rows] if name == RECORD[0] else lines[:7 * rows]
        if name == "exciting_traj_velocity.txt":
            keep = ["0" if k % 7 == 6 else v for k, v in enumerate(keep)]
        (tmp_path / name).write_text("\n".join(keep) + "\n")
    shutil.copy(DATA / "bounds_gM_friction.csv", tmp_path)
    with pytest.raises(DataError, match="joint 7's velocity takes 0 distinct nonzero "
                                        "value"):
        F.run_panda_sigmoid_friction(tmp_path, joints=(7,), estimators=("ekf",))
